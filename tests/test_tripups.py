"""Small trip-ups a user hit: each behaves as the documentation says."""

import os
import subprocess
import sys

import pytest

from mpsflow.cli import main
from mpsflow.config import load_case
from mpsflow.plot import probe_columns

from conftest import TINY_CASE as CASE


@pytest.fixture
def case_file(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(CASE)
    return path


def test_probe_kind_comes_from_the_case_not_the_name(case_file):
    case = load_case(case_file)
    assert probe_columns(["time", "h_wall", "level"], case) == ([1], [2])


def test_default_intervals_follow_the_runs_end_not_the_cases(case_file, tmp_path):
    """time.end_time = 1 s, the run 20 steps (0.04 s): outputs every 0.04 / 20 s, checkpoints
    every 0.04 / 10 s (before: every 0.05 s and 0.1 s, so one frame and no checkpoint)."""
    out = tmp_path / "out"
    assert main(["run", str(case_file), "--out", str(out), "--steps", "20", "--no-progress"]) == 0
    assert len(list((out / "vtk").glob("*.vtu"))) == 21
    assert "output_interval = 0.002" in (out / "case.toml").read_text()
    ck = sorted(p.name for p in (out / "checkpoints").glob("*.npz"))
    assert ck == ["step_00000018.npz", "step_00000020.npz"]  # every 2 steps, the last 2 kept


def test_spacing_keeps_a_dt_given_with_set(case_file):
    assert load_case(case_file, spacing=0.01).time["dt"] == pytest.approx(0.001)  # scaled with l0
    assert load_case(case_file, overrides=["time.dt=0.0005"], spacing=0.01).time["dt"] == 0.0005


def test_bench_writes_no_file_unless_asked(case_file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", str(case_file), "--devices", "cuda", "--steps", "1"]) == 0  # cuda absent here: quick
    assert not (tmp_path / "bench.json").exists()
    assert main(["bench", str(case_file), "--devices", "cuda", "--steps", "1", "--json", "b.json"]) == 0
    assert (tmp_path / "b.json").exists()


def test_suite_passes_outside_the_repository_root(tmp_path):
    """Tests find cases/ and data from their own location, not from the working directory: a
    sample of the suite run from elsewhere."""
    tests = os.path.dirname(__file__)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x",
                        os.path.join(tests, "test_config.py"), os.path.join(tests, "test_neighbours.py")],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:]


def test_a_run_shares_the_cores_with_other_stepping_runs(tmp_path, monkeypatch):
    """Two runs at once: a stepping run takes cores ÷ (stepping runs) threads,
    counting other processes whose heartbeat in the registry is fresh; a stale heartbeat or a
    dead process does not count (and a dead one's file is removed); a user's --threads is kept.
    The speed is measured in benchmarks/concurrent_runs.py."""
    import time

    import numba

    from mpsflow import threads

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one core: nothing to share")
    monkeypatch.setenv("MPSFLOW_RUN_REGISTRY", str(tmp_path))
    share = threads.ThreadShare()
    share.enabled = True
    share.cores = 2
    other = tmp_path / str(os.getppid())  # a live process
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    gone = tmp_path / str(dead.pid)
    gone.touch()
    assert share.others() == 0 and not gone.exists()  # dead: not counted, removed
    before = numba.get_num_threads()
    numba.set_num_threads(2)  # as a run starts (an earlier test may have left 1)
    try:
        other.touch()
        share._next = 0.0
        share.adapt()
        assert numba.get_num_threads() == 1 and share.others() == 1
        assert (tmp_path / str(os.getpid())).exists()  # its own heartbeat
        old = time.time() - 2 * threads.ALIVE_S
        os.utime(other, (old, old))  # stale: an idle process
        share._next = 0.0
        share.adapt()
        assert numba.get_num_threads() == 2 and [n for _, n in share.changes] == [1, 2]
        share.fix()
        other.touch()
        share._next = 0.0
        share.adapt()
        assert numba.get_num_threads() == 2  # the user's choice is kept
    finally:
        numba.set_num_threads(before)
