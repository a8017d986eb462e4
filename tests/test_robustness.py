"""Runs that survive: checkpoints and resume, signals, blow-up detection, lost particles."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mpsflow import checkpoint
from mpsflow.cli import main
from mpsflow.output import read_vtu


def _final_state(out):
    root = sorted((out / "vtk").glob("*.vtu"))[-1]
    d = read_vtu(root)
    order = np.argsort(d["id"])
    return d["Points"][order], d["velocity"][order], d["pressure"][order]


def test_resume_equals_uninterrupted_run_bitwise(cases_dir, tmp_path):
    """With method.repulsion_memory (docs/method.md eq. 41): its per-particle filtered pressure is
    part of the state, checkpointed and reordered with the particles (the default scheme's resume
    is checked by the tests below and in test_motion.py)."""
    case = str(cases_dir / "dambreak_2d.toml")
    common = ["--set", "time.checkpoint_interval=0.004", "--set", "time.output_interval=0.004",
              "--set", "method.reorder_interval=7", "--set", 'method.scheme="paper"',
              "--set", "method.repulsion_memory=0.8", "--no-progress",
              "--threads", "2"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", case, "--out", str(full), "--steps", "50", *common]) == 0
    assert main(["run", case, "--out", str(part), "--steps", "30", *common]) == 0
    assert checkpoint.latest(part).name == "step_00000030.npz"
    assert main(["run", "--resume", str(part), "--steps", "50", "--no-progress", "--threads", "2"]) == 0
    a, b = _final_state(full), _final_state(part)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    pa = (full / "probes.csv").read_text()
    pb = (part / "probes.csv").read_text()
    assert pa == pb
    s = json.loads((part / "summary.json").read_text())
    assert s["steps"] == 50 and s["status"] == "finished"
    # only the last K = 2 checkpoints are kept
    assert len(list((part / "checkpoints").glob("step_*.npz"))) == 2


def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    (tmp_path / "empty").mkdir()
    assert main(["run", "--resume", str(tmp_path / "empty")]) == 3


def test_sigint_writes_checkpoint_and_says_how_to_resume(cases_dir, tmp_path):
    out = tmp_path / "sig"
    p = subprocess.Popen([sys.executable, "-m", "mpsflow.cli", "run", str(cases_dir / "dambreak_2d.toml"),
                          "--out", str(out), "--no-progress", "--set", "time.checkpoint_interval=100"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "vtk" / "particles_00001.vtu").exists():
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGINT
    assert "mpsflow run --resume" in err
    ck = checkpoint.latest(out)
    assert ck is not None
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and 0 < s["steps"] < 2000


def test_blow_up_stops_with_message_and_keeps_checkpoint(cases_dir, tmp_path):
    """A time step far too large for the flow: the Courant check stops the run."""
    out = tmp_path / "boom"
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(cases_dir / "dambreak_2d.toml"),
                        "--out", str(out), "--no-progress", "--set", "time.dt=0.002",
                        "--set", "time.checkpoint_interval=0.02", "--end-time", "0.4"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 4, r.stderr
    msg = r.stderr.strip().splitlines()[-1]
    assert "step" in msg and "t =" in msg and "particle id" in msg
    assert "Courant" in msg or "speed" in msg or "NaN" in msg
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "unstable"
    assert checkpoint.latest(out) is not None and (out / "particles.pvd").exists()


def test_lost_particles_are_counted_not_fatal(tmp_path):
    """Water thrown over the rim of a low tank leaves the domain: counted in summary.json."""
    case = tmp_path / "spill.toml"
    case.write_text("""
[case]
dimension = 2
spacing = 0.01
[time]
dt = 0.0005
end_time = 0.3
output_interval = 0.1
[tank]
inner_min = [0.0, 0.0]
inner_max = [0.3, 0.04]
[[fluid]]
min = [0.0, 0.0]
max = [0.1, 0.04]
""")
    out = tmp_path / "spill"
    # a strong sideways gravity throws the water out of the low tank over its right rim
    rc = main(["run", str(case), "--out", str(out), "--no-progress", "--set", "physics.gravity=[30.0, -9.81]",
               "--set", "method.speed_limit=100.0", "--set", "method.courant_limit=5.0"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and s["status"] == "finished"
    assert s["lost_particles"] > 0
    assert s["particles"]["fluid"] == 40


def test_particle_inside_a_wall_is_taken_out(cases_dir):
    """A fluid particle pushed into the dummy layers of the floor is flagged lost (type 3)."""
    from mpsflow.config import load_case
    from mpsflow.particles import FLUID, GHOST
    from mpsflow.runner import make_simulation

    case = load_case(cases_dir / "hydrostatic_2d.toml")
    sim = make_simulation(case)
    p = sim.particles
    fluid = np.flatnonzero(p.ptype == FLUID)
    a, b = fluid[0], fluid[1]
    p.pos[1, a] = -1.5 * case.l0  # into the first dummy layer under the floor
    p.pos[1, b] = -0.4 * case.l0  # into the wall layer only: still in the computation
    lost = sim.backend.remove_escaped_particles(sim.state)
    assert lost == 1 and p.ptype[a] == GHOST and p.ptype[b] == FLUID
    st = sim.step()  # the neighbour search and the sums skip it
    assert st.lost_particles == 1 and np.isfinite(st.max_speed)


def test_ppe_not_converged_stops_the_run(cases_dir, tmp_path):
    out = tmp_path / "ppe"
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(cases_dir / "hydrostatic_2d.toml"),
                        "--out", str(out), "--no-progress", "--steps", "5", "--set", "method.max_iterations=3"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 4
    assert "PPE not converged in 3 iterations" in r.stderr and "step 0 (t = 0 s)" in r.stderr  # the t = 0 solve


def test_unstable_speed_message_names_the_remedies(cases_dir):
    """A speed blow-up under the paper's gradient: the message says what to change (docs/method.md)."""
    from mpsflow.config import load_case
    from mpsflow.runner import Unstable, check_stability, make_simulation
    from mpsflow.timestep import StepStats

    sim = make_simulation(load_case(cases_dir / "hydrostatic_2d.toml"))
    with pytest.raises(Unstable) as e:
        check_stability(sim, StepStats(step=7, time=0.007, max_speed=1e3))
    msg = str(e.value)
    assert "speed" in msg and "time.dt" in msg and "method.gamma" in msg and 'pressure_gradient = "minimum"' in msg


def test_cg_breakdown_returns_unconverged_and_stops_the_run(cases_dir):
    """CG on an indefinite matrix stops early (p.Ap <= 0) with a finite residual above the
    tolerance, below the iteration cap: the run must stop as a non-converged PPE."""
    from mpsflow import backend_cpu as k
    from mpsflow.config import load_case
    from mpsflow.pressure import solve_pcg
    from mpsflow.runner import Unstable, check_stability, make_simulation
    from mpsflow.timestep import StepStats

    n = 2  # A = diag(1, -1), b = (1, 1): p.Ap = 0 at the first iteration
    matrix = (np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.uint32), 1, np.zeros(1, dtype=np.uint32),
              np.zeros(1, dtype=np.float32), np.array([1.0, -1.0]))
    x = np.zeros(n)
    it, res = solve_pcg(k.PcgKernels, matrix, np.ones(n), x, 1e-7, 100, False, tuple(np.empty(n) for _ in range(3)))
    assert it < 100 and np.isfinite(res) and res > 1e-7
    sim = make_simulation(load_case(cases_dir / "hydrostatic_2d.toml"))
    with pytest.raises(Unstable) as e:
        check_stability(sim, StepStats(step=3, time=0.003, ppe_iterations=it, ppe_residual=res))
    assert "PPE not converged" in str(e.value) and "broke down" in str(e.value)


def test_output_zero_carries_the_initial_pressure(cases_dir, tmp_path):
    """Frame 0 and probe row 0 hold the pressure of the t = 0 PPE, not P = 0: in the
    still tank, rho g H at the bottom probe within 5 %."""
    out = tmp_path / "t0"
    assert main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "1",
                 "--no-progress"]) == 0
    lines = (out / "probes.csv").read_text().splitlines()
    head, row0 = lines[0].split(","), [float(v) for v in lines[1].split(",")]
    assert row0[0] == 0.0
    p_bottom = row0[head.index("p_bottom")]
    from mpsflow.config import load_case

    case = load_case(cases_dir / "hydrostatic_2d.toml")
    probe = next(p for p in case.pressure_probe if p["name"] == "p_bottom")
    depth = case.fluid[0]["max"][1] - probe["position"][1]
    assert p_bottom == pytest.approx(1000.0 * 9.81 * depth, rel=0.05)
    frame0 = read_vtu(out / "vtk" / "particles_00000.vtu")
    fluid = frame0["type"] == 0
    assert frame0["pressure"][fluid].max() > 0.9 * 1000.0 * 9.81 * depth


def test_resume_is_bitwise_without_a_checkpoint_at_that_step_in_the_straight_run(cases_dir, tmp_path):
    """dambreak_2d 40 steps straight against 20 + --resume to 40 (the straight run wrote no
    checkpoint at step 20): the resumed run rebuilds the same neighbour list at the
    same positions (checkpoint.py), so it is bitwise equal on the CPU with the same threads."""
    case = str(cases_dir / "dambreak_2d.toml")
    common = ["--no-progress", "--threads", "1", "--set", "time.output_interval=0.002"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", case, "--out", str(full), "--steps", "40", *common]) == 0
    assert main(["run", case, "--out", str(part), "--steps", "20", *common]) == 0
    assert main(["run", "--resume", str(part), "--steps", "40", "--no-progress", "--threads", "1"]) == 0
    assert not (full / "checkpoints" / "step_00000020.npz").exists()
    for x, y in zip(_final_state(full), _final_state(part)):
        np.testing.assert_array_equal(x, y)
    assert (full / "probes.csv").read_text() == (part / "probes.csv").read_text()


def test_resume_keeps_the_runs_device_and_precision(cases_dir, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "2",
                 "--no-progress"]) == 0
    before = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert main(["run", "--resume", str(out), "--steps", "4", "--precision", "float32", "--no-progress"]) == 2
    assert "[--precision]" in capsys.readouterr().err
    assert main(["run", "--resume", str(out), "--steps", "4", "--device", "cuda", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[--device]" in err[0]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == before
    assert main(["run", "--resume", str(out), "--steps", "4", "--device", "cpu", "--no-progress"]) == 0
