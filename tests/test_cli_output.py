"""`mpsflow run`: outputs a user opens (PVD/VTU, probes CSV, summary JSON), --steps 0, --set."""

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np

from mpsflow.cli import main
from mpsflow.output import read_vtu


def test_run_writes_paraview_probes_summary(cases_dir, tmp_path):
    out = tmp_path / "run"
    rc = main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "40",
               "--output-interval", "0.02", "--no-progress", "--set", "method.gamma=0.02"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("particles", "steps", "sim_time", "wall_time_s", "us_per_particle_step",
                "ppe_iterations_mean", "threads", "device", "precision"):
        assert key in summary
    assert summary["steps"] == 40 and summary["device"] == "cpu"
    assert summary["particles"]["total"] == sum(summary["particles"][k] for k in ("fluid", "wall", "dummy"))
    assert summary["us_per_particle_step"] > 0 and summary["ppe_iterations_mean"] > 0
    # ParaView time series: the PVD lists every VTU with its time.
    root = ET.parse(out / "particles.pvd").getroot()
    sets = [s for s in root.findall("./Collection/DataSet") if s.get("part") == "0"]
    assert [float(s.get("timestep")) for s in sets] == [0.0, 0.02, 0.04]
    walls = [s.get("file") for s in root.findall("./Collection/DataSet") if s.get("part") == "1"]
    assert walls == ["geometry/solids.vtu"] * 3 and (out / walls[0]).is_file()  # the tank, written once
    vtu = read_vtu(out / sets[-1].get("file"))
    n = summary["particles"]["total"]
    assert vtu["Points"].shape == (n, 3) and vtu["velocity"].shape == (n, 3)
    for name in ("id", "pressure", "number_density", "type", "free_surface", "body"):
        assert vtu[name].shape == (n,)
    assert np.array_equal(vtu["body"] == -1, vtu["type"] == 0)  # fluid has no body; the tank's walls are 0
    assert np.array_equal(np.sort(vtu["id"]), np.arange(n))
    assert set(np.unique(vtu["type"])) <= {0, 1, 2}
    assert np.all(vtu["Points"][:, 2] == 0.0)  # 2D: z = 0
    assert vtu["pressure"][vtu["type"] == 0].max() > 1000.0  # hydrostatic pressure builds up
    # probes: header, one row per probe interval, bottom pressure near rho g H
    lines = (out / "probes.csv").read_text().splitlines()
    assert lines[0] == "time,p_bottom,p_mid,h_centre"
    last = [float(x) for x in lines[-1].split(",")]
    assert abs(last[3] - 0.25) < 0.5 * 0.01
    assert "gamma = 0.02" in (out / "case.toml").read_text()
    assert (out / "log.txt").exists()


def test_steps_zero_writes_the_geometry_to_check_before_a_run(cases_dir, tmp_path):
    """--steps 0 builds the case and writes its particles at t = 0 and the solids' surfaces, listed
    in particles.pvd (a geometry to open in ParaView before a run), and no step; the start-up line
    names the particles, dt, the steps and the scheme's values."""
    out = tmp_path / "count"
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(cases_dir / "pier_dambreak_3d.toml"),
                        "--out", str(out), "--steps", "0", "--spacing", "0.04"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 0 and s["particles"]["fluid"] > 0
    assert f"{s['particles']['fluid']:,} fluid" in r.stdout and f"dt = {s['dt']:g} s, 0 steps" in r.stdout
    assert f"sound speed {s['scheme']['sound_speed']:.4g} m/s" in r.stdout
    root = ET.parse(out / "particles.pvd").getroot()
    files = {d.get("part"): d.get("file") for d in root.findall("./Collection/DataSet")}
    assert files == {"0": "vtk/particles_00000.vtu", "1": "geometry/solids.vtu"}
    assert read_vtu(out / files["0"])["Points"].shape == (s["particles"]["total"], 3)
    assert (out / files["1"]).stat().st_size > 0
    assert not (out / "probes.csv").exists() and not (out / "checkpoints").exists()


def test_an_out_that_cannot_be_made_is_one_line(cases_dir, tmp_path, capsys):
    """--out under a file or where no folder can be made: one line naming it, exit 3, no traceback."""
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "file" / "sub", "/proc/mpsflow-test"):
        rc = main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "1", "--no-progress"])
        err = capsys.readouterr().err.strip()
        assert rc == 3 and err.count("\n") == 0 and str(out) in err and "choose another --out" in err, err


def test_plot_of_no_run_writes_nothing(cases_dir, tmp_path, capsys):
    """mpsflow plot on a folder that is no run fails before writing; on a run with nothing to plot
    (its frames removed) it says so and exits 2."""
    missing = tmp_path / "MISSING"
    assert main(["plot", str(missing)]) == 2
    assert not missing.exists()
    out = tmp_path / "r"
    assert main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "0", "--no-progress"]) == 0
    (out / "particles.pvd").unlink()
    capsys.readouterr()
    assert main(["plot", str(out)]) == 2
    assert "nothing to plot" in capsys.readouterr().err
    assert not (out / "figures").exists()


def test_an_unknown_key_gets_the_nearest_name(cases_dir, tmp_path, capsys):
    assert main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(tmp_path / "x"),
                 "--set", "method.sound_sped=3"]) == 2
    assert "did you mean 'sound_speed'?" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_existing_output_folder_is_not_overwritten(cases_dir, tmp_path):
    out = tmp_path / "keep"
    out.mkdir()
    (out / "precious.txt").write_text("x")
    rc = main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "1", "--no-progress"])
    assert rc == 3 and (out / "precious.txt").exists()


def test_help_documents_options():
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", "--help"], capture_output=True, text=True)
    for opt in ("--steps", "--end-time", "--spacing", "--output-interval", "--threads", "--set", "--device",
                "--precision"):
        assert opt in r.stdout
