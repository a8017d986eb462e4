"""Options that had no test: bench on the CPU, solver = 'cg', plot --figdir,
and the setup of validate --full (its cases at its spacings, without the hour of runs)."""

import json

import numpy as np
import pytest

from mpsflow import validate as V
from mpsflow.cli import main
from mpsflow.config import load_case
from mpsflow.geometry import build_particles
from mpsflow.runner import make_simulation

from conftest import CASES, TINY_CASE


@pytest.fixture
def case_file(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(TINY_CASE)
    return path


def test_bench_on_the_cpu_times_the_case(case_file, tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", str(case_file), "--devices", "cpu1,cpu", "--steps", "2", "--warmup", "1",
                 "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    rows = {r["device"]: r for r in doc["results"]}
    n = build_particles(load_case(case_file))[0].n
    for dev, threads in (("cpu1", 1), ("cpu", None)):
        r = rows[dev]
        assert r["particles"] == n and r["steps"] == 2 and r["precision"] == "float64"
        assert r["seconds_per_step"] > 0 and r["us_per_particle_step"] == pytest.approx(r["seconds_per_step"] / n * 1e6)
        assert r["ppe_iterations_mean"] >= 1
        if threads:
            assert r["threads"] == threads


def test_plain_cg_solves_the_same_pressure(case_file):
    """method.solver = 'cg' (no preconditioner): the same pressure as the default solver to the
    tolerance's order, in more iterations."""
    res = {}
    for solver in ("cg", "jacobi_cg", "mg_cg"):
        sim = make_simulation(load_case(case_file, overrides=[f'method.solver="{solver}"', "method.tolerance=1e-10"]))
        st = sim.step()
        res[solver] = (sim.fetch().pressure.copy(), st.ppe_iterations)
    p_ref = res["mg_cg"][0]
    scale = np.abs(p_ref).max()
    assert scale > 100.0
    for solver in ("cg", "jacobi_cg"):
        assert np.abs(res[solver][0] - p_ref).max() <= 1e-6 * scale, solver
    assert res["cg"][1] > res["mg_cg"][1]


def test_plot_figdir_writes_there_only(case_file, tmp_path):
    out, figs = tmp_path / "run", tmp_path / "figs"
    assert main(["run", str(case_file), "--out", str(out), "--steps", "5", "--no-progress"]) == 0
    assert main(["plot", str(out), "--figdir", str(figs)]) == 0
    made = sorted(p.name for p in figs.iterdir())
    assert "probes.png" in made and "probe_maxima.csv" in made
    assert (figs / "probes.png").read_bytes()[:4] == b"\x89PNG"
    assert not (out / "figures").exists()


class _Stop(Exception):
    pass


def test_validate_full_reaches_every_check_with_its_settings(tmp_path, monkeypatch):
    """Every check of the full mode starts: its settings are there and its first case loads and
    builds at the full spacing (the run itself is stopped before it steps)."""
    import mpsflow.runner
    import mpsflow.validation.analysis

    seen = {}

    def stop(*a, **k):
        raise _Stop

    for mod, name in ((mpsflow.runner, "make_simulation"), (mpsflow.runner, "run_case"),
                      (mpsflow.validation.analysis, "column_onset_run"), (mpsflow.validation.analysis, "hydrostatic_run")):
        monkeypatch.setattr(mod, name, stop)
    real_case = V.Suite.case

    def case(self, name, spacing=None, overrides=()):
        c = real_case(self, name, spacing, overrides)
        seen.setdefault(self._check, []).append((name, c.l0, build_particles(c)[0].n))
        return c

    monkeypatch.setattr(V.Suite, "case", case)
    suite = V.Suite(tmp_path / "report", mode="full", log=lambda *a: None)
    for check in V.Suite.CHECKS:
        suite._check = check
        with pytest.raises(_Stop):
            suite.check_function(check)()
        assert seen.get(check), check
    assert {n for runs in seen.values() for n, _, _ in runs} >= {"hydrostatic_2d", "hydrostatic_3d", "dambreak_2d",
                                                                 "ritter_2d", "bend/h058", "lobovsky_h300_2d"}


def test_validate_full_cases_all_build():
    """Every case and spacing the full mode names builds (geometry, memory), the finest included."""
    s = V.MODES["full"]
    runs = [(f"hydrostatic_{d}d", s["hydrostatic"][f"spacing_{d}d"]) for d in (2, 3)]
    runs += [("dambreak_2d", 0.15 / n) for n in s["collapse_onset"]["divisions"] + s["convergence"]["divisions_2d"]]
    runs += [("dambreak_3d", 0.45 / n) for n in s["collapse_onset"]["divisions_3d"] + s["convergence"]["divisions_3d"]]
    runs += [("dambreak_2d", 0.15 / s["dambreak_2d"]["divisions"]), ("ritter_2d", s["ritter"]["spacing"])]
    runs += [(f"bend/h{d.replace('0.', '0')}", l0) for d, l0 in s["bend"]["depths"].items()]
    runs += [(f"lobovsky_{d}_2d", H / n) for d, H in (("h300", 0.3), ("h600", 0.6)) for n in s["lobovsky"]["divisions"]]
    for name, l0 in sorted(set(runs)):
        p, _ = build_particles(load_case(CASES / f"{name}.toml", spacing=l0))
        assert p.counts()["fluid"] > 100, name
