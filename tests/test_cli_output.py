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


def test_steps_zero_counts_only(cases_dir, tmp_path):
    out = tmp_path / "count"
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(cases_dir / "dambreak_3d.toml"),
                        "--out", str(out), "--steps", "0", "--spacing", "0.04"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 0 and s["particles"]["fluid"] > 0
    assert f"{s['particles']['fluid']:,} fluid" in r.stdout
    assert not (out / "vtk").exists() or not any((out / "vtk").iterdir())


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
