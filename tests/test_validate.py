"""`mpsflow validate`: the reference solutions it uses, and a part of the quick suite end to end."""

import json

import numpy as np
import pytest

from mpsflow.cli import main
from mpsflow.refdata import load
from mpsflow.validation import (best_shift, crossing_time, first_impact_peak, front_error_from, lobovsky_front,
                                lobovsky_peaks, lobovsky_pressure, martin_moyce, martin_moyce_clocks, martin_moyce_shift,
                                residual_height_table6, ritter_depth,
                                ritter_position_of_depth, rms_relative_error, self_convergence)


def test_ritter_formula_matches_the_data_file():
    d = load("ritter1892_dry_dambreak_checkpoints")
    assert len(d["h_m"]) >= 12
    for h0, t, x, h in zip(d["h0_m"], d["t_s"], d["x_m"], d["h_m"]):
        assert abs(float(ritter_depth(x, t, h0)) - h) <= 1e-5 * h0 + 1e-6, (h0, t, x)
    # the dam site is critical: h = 4 h0 / 9 at every time; the depth-l0 front lies inside the fan
    assert np.isclose(float(ritter_depth(0.0, 0.37, 0.25)), 4 * 0.25 / 9)
    x = ritter_position_of_depth(0.01, 0.5, 0.25)
    assert np.isclose(float(ritter_depth(x, 0.5, 0.25)), 0.01)


def test_self_convergence_recovers_a_known_order():
    T = np.linspace(0, 3, 200)
    exact = 1 + T ** 2 / 2
    hs = [0.04, 0.02, 0.01]
    hist = [(T, exact + 3.0 * h ** 1.5 * np.sin(T)) for h in hs]
    sc = self_convergence(np.linspace(0.2, 3, 50), hist, ratio=2.0, resolution=0.01)
    assert abs(sc["observed_order"] - 1.5) < 1e-6
    assert sc["differences"][1] < sc["differences"][0]
    # the Richardson estimate is the exact history here: each error is the run's own error term
    for h, e in zip(hs, sc["errors"]):
        T_g = np.linspace(0.2, 3, 50)
        assert e == pytest.approx(np.sqrt(np.mean((3.0 * h ** 1.5 * np.sin(T_g)) ** 2)), rel=1e-4)  # interpolation
    assert sc["resolved"] and sc["passed"]


def test_self_convergence_fails_a_diverging_or_unresolved_sequence():
    """The rule of the convergence check: differences that grow (p < 0) fail;
    differences that fall but are below what a run can resolve fail too (spacings too close)."""
    T = np.linspace(0, 3, 200)
    grow = [(T, 1 + T + 3.0 * h ** -0.5 * 1e-3 * np.sin(T)) for h in (0.04, 0.02, 0.01)]
    sc = self_convergence(np.linspace(0.2, 3, 50), grow, ratio=2.0, resolution=1e-4)
    assert sc["observed_order"] < 0 and sc["errors"] is None and not sc["passed"]
    tiny = [(T, 1 + T + 1e-4 * h * np.sin(T)) for h in (0.04, 0.02, 0.01)]
    sc = self_convergence(np.linspace(0.2, 3, 50), tiny, ratio=2.0, resolution=1.0 / 15)
    assert sc["observed_order"] == pytest.approx(1.0) and not sc["resolved"] and not sc["passed"]


def test_martin_moyce_clock_puts_the_front_at_z_1_44_when_t_is_1_19():
    """docs/method.md eq. (25): a front Z = 1 + T/2 crosses 1.44 at T = 0.88, so it is 0.31 early
    on Martin & Moyce's clock (ΔT = -0.31); shifted, it passes 1.44 at 1.19."""
    T = np.linspace(0.0, 4.0, 81)
    Z = 1.0 + 0.5 * T
    assert crossing_time(T, Z, 1.44) == pytest.approx(0.88)
    shift = martin_moyce_shift(T, Z)
    assert shift == pytest.approx(0.88 - 1.19)
    assert np.interp(1.19, T - shift, Z) == pytest.approx(1.44)
    assert np.isnan(crossing_time(T, Z, 10.0))


def test_best_shift_recovers_the_clock_of_a_shifted_copy_of_table6():
    """The `dambreak_2d` check's reported best-fit shifts (docs/method.md, Martin & Moyce's clock):
    a run whose column is Table 6 read 0.3 late in T is put back by ΔT = +0.3 to its least error."""
    tau6, h6 = residual_height_table6()
    T = np.linspace(0.0, 8.0, 801)
    H = np.interp(T / np.sqrt(2.0) - 0.3 / np.sqrt(2.0), tau6, h6)  # the column 0.3 late in T

    def error(d):
        tm = (T - d) / np.sqrt(2.0)
        k = (tau6 <= tm[-1]) & (tau6 >= tm[0])
        return rms_relative_error(tm, H, tau6[k], h6[k])

    d, e = best_shift(error, -1.0, 1.0)
    assert d == pytest.approx(0.3, abs=0.003) and e < 1e-3
    assert error(0.0) > 0.05  # unshifted it is visibly off: the search is not returning its start


def test_martin_moyce_clocks_tell_one_clock_from_two():
    """The `dambreak_2d` check's reading (`validation.analysis.martin_moyce_clocks`, docs/method.md,
    Martin & Moyce's clock): a run that is Martin & Moyce's own front (a = 2.25 in) and Table 6 both
    0.2 late in T is put back by ΔT = 0.2 by either table, and on that clock both errors vanish; a
    run whose front alone is 0.3 late needs clocks 0.3 apart (docs/notes/martin_moyce/clocks.md's gap)."""
    t2, z2 = martin_moyce(3.5)[2.25]
    tau6, h6 = residual_height_table6()
    T = np.linspace(0.0, 4.5, 901)

    def run(front_late, column_late):
        Z = np.interp(T - front_late, np.r_[0.0, t2], np.r_[1.0, z2])
        H = np.interp((T - column_late) / np.sqrt(2.0), np.r_[0.0, tau6], np.r_[1.0, h6])
        return martin_moyce_clocks(T, Z, H)

    c = run(0.2, 0.2)
    assert c["front_fit"][2.25][0] == pytest.approx(0.2, abs=0.005)
    assert c["column_fit"][0] == pytest.approx(0.2, abs=0.005) and c["column_fit"][1] < 1e-3
    assert c["shift"] == pytest.approx(0.2 + martin_moyce_shift(t2, z2), abs=1e-9)  # the data's own Z = 1.44 crossing
    assert c["column_unshifted"] > 0.05  # unshifted the column is visibly off
    c = run(0.3, 0.0)
    gap = c["front_fit"][2.25][0] - c["column_fit"][0]
    assert gap == pytest.approx(0.3, abs=0.01) and c["column_unshifted"] < 1e-3


def test_table6_is_the_n2_2_column_and_lobovsky_data_are_in_si():
    tau, h = residual_height_table6()
    assert len(tau) == 16 and tau[0] == 0.56 and h[0] == 0.94 and np.all(np.diff(h) < 0)
    peaks = lobovsky_peaks()
    assert sorted(peaks) == [3.0, 15.0, 30.0, 80.0]
    assert peaks[3.0] == pytest.approx((7506.0, 9144.0, 13098.0))  # mbar -> Pa
    t, x = lobovsky_front(0.3)
    assert len(t) == 117 and x.max() < 1.01 / 0.3  # before the end wall
    t, x = lobovsky_front(0.6)
    assert len(t) == 108  # the last three points are at the wall
    hist = lobovsky_pressure()
    assert sorted(hist) == [3.0, 30.0, 80.0] and hist[3.0][1].max() == pytest.approx(2.843)


def test_first_impact_peak_and_the_front_error_away_from_the_gate():
    t = np.linspace(0, 5, 501)
    p = np.exp(-((t - 1.0) / 0.05) ** 2) + 3.0 * np.exp(-((t - 4.0) / 0.05) ** 2)  # a later, larger peak
    peak, tp = first_impact_peak(t, p, 0.9, 1.0)
    assert peak == pytest.approx(1.0) and tp == pytest.approx(1.0)
    tr = np.array([0.0, 0.1, 1.0, 2.0])
    xr = np.array([0.0, 0.05, 0.5, 1.0])
    # the run is 10 % ahead everywhere; the points at the gate (x < 0.1) are left out
    assert front_error_from(tr, 1.1 * xr, tr, xr, 0.1) == pytest.approx(0.1)


def test_the_measured_front_against_itself_on_a_moved_clock():
    """The experiment's own scale on the front measure: nothing at no shift, growing with the shift,
    and past x/H = 1, where the measured front runs at a near-constant speed, the relative error of
    a clock off by d is the speed times d over x."""
    from mpsflow.validation.analysis import lobovsky_front_shifted_error

    assert lobovsky_front_shifted_error(0.3, 0.0, 0.1) == 0.0
    e = [lobovsky_front_shifted_error(0.3, ms * 1e-3, 0.1) for ms in (2, 4, 8)]
    assert e[0] < e[1] < e[2]
    t, x = lobovsky_front(0.3)
    far = (x >= 1.0) & (t >= 1.0)
    speed = np.polyfit(t[far], x[far], 1)[0]  # x/H per t*, about 1.54 (the data's header)
    d = 0.004 * np.sqrt(9.81 / 0.3)
    expect = np.sqrt(np.mean((speed * d / x[x >= 1.0]) ** 2))
    assert lobovsky_front_shifted_error(0.3, 0.004, 1.0) == pytest.approx(expect, rel=0.15)


def test_validate_rejects_an_unknown_check(tmp_path, capsys):
    assert main(["validate", "--only", "ritter,nonsense", "--out", str(tmp_path / "r")]) == 2
    assert "nonsense" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("kv,says", [("method.foo=1", "[method.foo] unknown key"),
                                     ("method.gamma=-1", "[method.gamma] must lie in [0, 1]"),
                                     ("time.dt=0.1", "method keys only"), ("method.gamma", "method keys only")])
def test_validate_set_takes_method_keys_checked_before_anything_is_written(tmp_path, capsys, kv, says):
    assert main(["validate", "--only", "ritter", "--set", kv, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"error: --set {kv}: ") and says in err
    assert not (tmp_path / "r").exists()


def test_validate_set_reaches_every_case_and_a_checks_own_key_wins(tmp_path, monkeypatch, cases_dir):
    from mpsflow.validation.report import comparison_markdown, report_dict, report_markdown
    from mpsflow.validate import Suite

    monkeypatch.chdir(cases_dir.parent)
    suite = Suite(tmp_path, "quick", scheme="filtered", method=("method.gamma=0.0", "method.divergence='hs'"))
    for name in ("dambreak_2d", "hydrostatic_3d", "lobovsky_h300_2d"):
        m = suite.case(name).data["method"]
        assert m["gamma"] == 0.0 and m["divergence"] == "hs" and m["repulsion_memory"] == 0.8  # the scheme's too
    assert suite.case("dambreak_2d", overrides=["method.gamma=0.02"]).data["method"]["gamma"] == 0.02
    rep = report_dict(suite, "now", 1.0, True, 1)
    assert rep["method"] == ["method.gamma=0.0", "method.divergence='hs'"]
    md = report_markdown(rep)
    assert "scheme filtered, method.gamma=0.0, method.divergence='hs';" in md
    assert "--scheme filtered --set method.gamma=0.0 --set method.divergence='hs'`" in md
    assert "| filtered, method.gamma=0.0, method.divergence='hs' (quick" in comparison_markdown([rep, rep], ["a", "b"])


@pytest.mark.physics
def test_validate_quick_part_writes_a_report_from_its_runs(tmp_path, monkeypatch, cases_dir):
    """The CI part of `mpsflow validate --quick`: hydrostatics 2D and Ritter's dry bed, under the
    paper's scheme (the default's thin front is past Ritter's tolerance: its committed report).

    Ritter (l0 = h0/25, 0.5 s <= t <= 1 s) must pass its tolerances; the still tank must pass
    (pressure 0.98 %, every particle within 0.40 l0), and its comparison run with the paper's P = 0
    on the surface particles is reported without a verdict."""
    monkeypatch.chdir(cases_dir.parent)
    out = tmp_path / "report"
    rc = main(["validate", "--quick", "--only", "hydrostatic_2d,ritter", "--out", str(out), "--scheme", "paper"])
    rep = json.loads((out / "report.json").read_text())
    assert rep["complete"] and rep["mode"] == "quick" and rep["machine"]["cpus"] >= 1
    checks = {c["name"]: c for c in rep["checks"]}
    assert set(checks) == {"hydrostatic_2d", "ritter"}
    ritter = checks["ritter"]
    assert ritter["passed"], [m for m in ritter["metrics"] if m["passed"] is False]
    by_name = {m["name"]: m for m in ritter["metrics"]}
    prof = next(m for n, m in by_name.items() if n.startswith("depth profile"))
    assert 0 < prof["value"] <= 0.05
    assert len(ritter["details"]["checkpoints"]) >= 3  # the shared data's check points were used
    hyd = {m["name"]: m for m in checks["hydrostatic_2d"]["metrics"]}
    assert checks["hydrostatic_2d"]["passed"], [m for m in hyd.values() if m["passed"] is False]
    assert hyd["largest fluid displacement"]["value"] <= 0.5
    paper = hyd["the paper's P = 0 on the surface particles: largest fluid displacement"]
    assert paper["passed"] is None and paper["value"] > 0.5
    # the verdict and exit status follow the metrics, not the other way round
    for c in rep["checks"]:
        verdicts = [m["passed"] for m in c["metrics"] if m["passed"] is not None]
        assert c["passed"] == all(verdicts)
        for m in c["metrics"]:
            if m["tolerance"] is not None:
                assert m["passed"] == (m["value"] <= m["tolerance"] if m["compare"] == "<=" else m["value"] >= m["tolerance"])
    assert rc == (0 if rep["failed"] == 0 else 1)
    page = (out / "report.html").read_text()
    for c in rep["checks"]:
        for f in c["figures"]:
            png = out / f
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
            assert f"src='{f}'" in page
    assert f"{prof['value']:.4g}" in page
    # --compare: this report beside a copy that says it ran another scheme and lacks a check
    other = tmp_path / "other"
    other.mkdir()
    rep2 = json.loads(json.dumps(rep))
    rep2["scheme"] = "filtered"
    rep2["checks"] = [c for c in rep2["checks"] if c["name"] == "ritter"]
    changed = next(m for m in rep2["checks"][0]["metrics"] if m["name"] == prof["name"])
    changed["value"], changed["name"] = 0.0123, prof["name"] + "; here 9.99"  # a name carrying its own value
    (other / "report.json").write_text(json.dumps(rep2))
    side = tmp_path / "side"
    assert main(["validate", "--compare", str(out), str(other), "--out", str(side)]) == 0
    page = (side / "report.md").read_text()
    row = next(ln for ln in page.splitlines() if ln.startswith(f"| {prof['name']} |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2].startswith(f"{prof['value']:.4g}") and cells[3].startswith("0.0123") and "(here 9.99)" in cells[3]
    hrow = next(ln for ln in page.splitlines() if ln.startswith("| largest fluid displacement |"))
    assert hrow.rstrip().endswith("| — |")  # the check the second report lacks
    assert "paper (quick" in page and "filtered (quick" in page
    assert main(["validate", "--compare", str(out), str(tmp_path), "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_validate_quick_whole_suite(tmp_path, monkeypatch, cases_dir):
    """The whole `--quick` suite under the default scheme (`python -m pytest -m slow`, run by .ci/run):
    every check reports; what the default is known to pass does (hydrostatic pressure, the push within
    2 % at a/30 and a/60, the fronts' convergence order, the bend's mass; the committed report,
    docs/validation/, has the rest)."""
    monkeypatch.chdir(cases_dir.parent)
    out = tmp_path / "report"
    main(["validate", "--quick", "--out", str(out)])
    rep = json.loads((out / "report.json").read_text())
    checks = {c["name"]: c for c in rep["checks"]}
    assert set(checks) == {"hydrostatic_2d", "hydrostatic_3d", "collapse_onset", "dambreak_2d", "lobovsky",
                           "ritter", "convergence", "bend"}
    push = [m for m in checks["collapse_onset"]["metrics"] if m["name"].startswith("push: |") and "this report" in m["name"]]
    assert len(push) == 2 and all(m["passed"] for m in push)
    # convergence: both fronts converge (order > 0, errors against Richardson fall); the resolution
    # rule (the coarse pair's difference above one coarse spacing) fails today and is not asserted
    conv = {m["name"]: m for m in checks["convergence"]["metrics"]}
    for dim in ("2D", "3D"):
        assert conv[f"{dim} front: observed order of convergence"]["passed"]
        assert conv[f"{dim} front: the error against the Richardson estimate falls with l0 (1 = yes)"]["passed"]
    for name in ("hydrostatic_2d", "hydrostatic_3d"):
        assert checks[name]["metrics"][0]["passed"]
    bend = {m["name"]: m for m in checks["bend"]["metrics"]}
    assert bend["0.58 m: fluid particles lost / fluid"]["passed"]
    assert sum("pressure noise at" in n for n in bend) == 2  # A1 and B1 wet by 4 s and judged (A1 sits at the target)


def test_convergence_check_reports_an_unstable_spacing_and_goes_on(tmp_path, monkeypatch, cases_dir):
    """A spacing that goes unstable fails its dimension's convergence; the other is still measured."""
    from mpsflow.runner import Unstable
    from mpsflow.validate import Suite

    monkeypatch.chdir(cases_dir.parent)
    suite = Suite(tmp_path, "quick")

    def fake(name, a, divisions, T_end, dt_power=1):
        if name == "dambreak_2d" and divisions == suite.settings["convergence"]["divisions_2d"][-1]:
            raise Unstable("step 9 (t = 0.1 s): speed 13 m/s above method.speed_limit")
        T = np.linspace(0, T_end, 100)
        return T, 1 + T ** 2 / 3 + 0.5 / divisions * np.sin(T), np.ones_like(T)

    monkeypatch.setattr(suite, "dambreak", fake)
    rec = suite.run_check("convergence")
    assert rec["passed"] is False and "UNSTABLE" in rec["notes"] and "speed 13 m/s" in rec["notes"]
    by = {m["name"]: m for m in rec["metrics"]}
    assert by["2D front: every spacing ran to the end"]["passed"] is False
    order = next(m for n, m in by.items() if n.startswith("3D front: observed order"))
    assert abs(order["value"] - 1.0) < 1e-6  # differences ~ 1/divisions: first order
    assert order["passed"] and by["3D front: the error against the Richardson estimate falls with l0 (1 = yes)"]["passed"]
    # but these differences (0.5 l0 amplitude) are below the front's resolution: not shown, not passed
    resolved = next(m for n, m in by.items() if n.startswith("3D front: RMS |Z(a/8) − Z(a/16)|"))
    assert resolved["value"] < 1.0 and resolved["passed"] is False
    assert (tmp_path / rec["figures"][0]).stat().st_size > 5000


def test_validate_device_cuda_without_a_gpu_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import mpsflow.backends as backends

    monkeypatch.setattr(backends, "cuda_available", lambda: False)
    assert main(["validate", "--device", "cuda", "--only", "ritter", "--out", str(tmp_path / "r")]) == 2
    assert "no usable CUDA GPU" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("check", ["lobovsky", "bend", "convergence", "collapse_onset"])
def test_a_check_module_imports_on_its_own(check):
    """A check's module imported first (as tools do) must not trip over the registry that its
    own import of validation.suite builds."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", f"import mpsflow.validation.checks.{check} as m; print(m.__name__)"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_validate_set_checks_its_method_keys_together(tmp_path, capsys):
    """``mpsflow validate --set``: the method keys are checked together on a shipped case, so a key
    that needs another (method.bulk_viscosity needs method.sound_speed, eq. 52) is taken in either
    order; a bad one is one line naming its --set and key, exit 2, nothing written."""
    from mpsflow.config import CaseError
    from mpsflow.validate import check_method_settings

    both = ["method.bulk_viscosity=0.3", "method.sound_speed=20"]
    assert check_method_settings(both, "paper") == tuple(both)
    assert check_method_settings(both[::-1], "paper") == tuple(both[::-1])
    assert check_method_settings(both[:1]) == tuple(both[:1])  # the default scheme has a sound speed
    with pytest.raises(CaseError, match=r"^--set method.bulk_viscosity=0.3: \[method.bulk_viscosity\] .*sound_speed"):
        check_method_settings(both[:1], "paper")
    with pytest.raises(CaseError, match=r"^--set method.nosuch=1: \[method.nosuch\] unknown key"):
        check_method_settings(["method.sound_speed=20", "method.nosuch=1"])
    out = tmp_path / "rep"
    capsys.readouterr()
    assert main(["validate", "--quick", "--out", str(out), "--scheme", "paper", "--set", "method.bulk_viscosity=0.3"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--set method.bulk_viscosity=0.3" in err
    assert "Traceback" not in err and not out.exists()


def test_a_check_whose_case_refuses_the_report_settings_fails_and_the_suite_goes_on(tmp_path):
    """``mpsflow validate --set`` with a setting one check's case refuses (the projected start on
    the still tank's close-packed lattice, docs/method.md eq. 53): that check fails with the refusal
    as its note, one line in the log, no traceback."""
    from mpsflow.validation.suite import Suite

    lines = []
    suite = Suite(tmp_path, "quick", method=('method.initial_pressure="projected"',))
    suite.log = lines.append
    rec = suite.run_check("hydrostatic_2d")
    assert rec["passed"] is False
    assert "[method.initial_pressure]" in rec["notes"] and "close-packed" in rec["notes"]
    assert any("hydrostatic_2d: refused:" in line for line in lines)
