"""Short physics checks against analytic solutions and experiments (docs/validation/README.md).

The paper's scheme and its options, each on top of it: every case here is loaded with
method.scheme = "paper" (``load_case`` below); the default scheme's own checks name it
(``load_default``)."""

from pathlib import Path

import numpy as np
import pytest

from mpsflow.config import load_case as load_default
from mpsflow.runner import make_simulation
from mpsflow.validation import (ColumnOnset, column_onset_run, dambreak_front_history, hydrostatic_run,
                               koshizuka_oka, martin_moyce, rms_relative_error)


CASES = Path(__file__).resolve().parents[1] / "cases"


def load_case(path, overrides=(), spacing=None):
    """A case under the paper's scheme, the options given on top."""
    return load_default(path, overrides=['method.scheme="paper"', *overrides], spacing=spacing)


@pytest.mark.parametrize("name,tol", [("hydrostatic_2d", 0.03), ("hydrostatic_3d", 0.03)])
def test_hydrostatic_pressure(cases_dir, name, tol):
    """Still tank, 1 s, close-packed fluid lattice and P = 0 half a spacing above the top layer
    (method.free_surface = 'mirror'; the shipped cases): pressure of particles deeper than 3 l0
    (mean over 0.9–1 s) within 3 % of rho g (H - z); no particle moves more than 0.5 l0. (With the paper's P = 0
    on the surface particles the top two layers creep into each other and swap, up to 1.1 and
    1.5 l0: `mpsflow validate` reports both.)"""
    case = load_case(cases_dir / f"{name}.toml")
    assert case.data["case"]["fluid_lattice"] == "close_packed"
    assert case.data["method"]["free_surface"] == "mirror"
    r = hydrostatic_run(case)
    assert r["lost"] == 0 and r["fluid_end"] == r["fluid_start"]  # active fluid particles, not array size
    err, disp = r["error"], r["displacement"]
    deep = r["start_depth"] > 3.0
    print(f"{name}: mean relative pressure error {err:.4f}; displacement max {disp.max():.2f} l0 "
          f"(deeper than 3 l0: {disp[deep].max():.2f}), mean {disp.mean():.3f} l0")
    assert err <= tol
    assert disp.max() <= 0.5
    assert disp.mean() < 0.15


def test_square_lattice_still_tank_shears(cases_dir):
    """The same 2D tank started on the square lattice: the unstable lattice (test_lattice.py)
    rearranges — particles deeper than 3 l0 move more than 1 l0 within 1 s."""
    case = load_case(cases_dir / "hydrostatic_2d.toml", overrides=["case.fluid_lattice=square"])
    r = hydrostatic_run(case)
    assert r["displacement"][r["start_depth"] > 3.0].max() > 1.0


def test_column_onset_series_is_the_released_column():
    """The t = 0+ solution of the released column (validation.ColumnOnset): harmonic, p = 0 on the
    top and the free face, dp/dx = 0 at the wall, dp/dy = -rho g on the floor, and its mean
    acceleration (wall push, floor support) is the mean of its acceleration field."""
    a, H, rho, g = 0.15, 0.3, 1000.0, 9.81
    c = ColumnOnset(a, H, g, rho)
    h = 1e-4
    for x, y in ((0.05, 0.1), (0.12, 0.25), (0.14, 0.02)):
        lap = (c.pressure(x + h, y) + c.pressure(x - h, y) + c.pressure(x, y + h) + c.pressure(x, y - h)
               - 4 * c.pressure(x, y)) / h ** 2
        assert abs(lap) < 1e-3 * rho * g / H
    ys = np.linspace(0.02, 0.28, 7)
    assert np.abs(c.pressure(np.full_like(ys, a), ys)).max() < 1e-3 * rho * g * H
    assert np.abs(c.pressure(np.linspace(0, a, 7), np.full(7, H))).max() < 1e-6 * rho * g * H
    xs = np.linspace(0.01, 0.14, 6)
    dpdy = (c.pressure(xs, np.full_like(xs, 1e-6)) - c.pressure(xs, np.zeros_like(xs))) / 1e-6
    np.testing.assert_allclose(dpdy, -rho * g, rtol=1e-3)
    dpdx = (c.pressure(np.full_like(ys, 1e-6), ys) - c.pressure(np.zeros_like(ys), ys)) / 1e-6
    assert np.abs(dpdx).max() < 1e-3 * rho * g
    n = 60  # midpoint rule on cells of a/60; 1000 terms: the cell centres lie a/120 inside the face
    X, Y = np.meshgrid((np.arange(n) + 0.5) * a / n, (np.arange(2 * n) + 0.5) * H / (2 * n))
    ax, ay = ColumnOnset(a, H, g, rho, terms=1000).acceleration(X, Y)
    np.testing.assert_allclose([ax.mean(), ay.mean()], c.mean_acceleration(), rtol=1e-4)
    assert 0 < c.mean_acceleration()[0] < g and -g < c.mean_acceleration()[1] < 0


@pytest.mark.parametrize("name,a,H,divisions,t", [("dambreak_2d", 0.15, 0.3, 20, 0.002),
                                                  ("dambreak_3d", 0.45, 0.45, 18, 0.0075)])
def test_collapse_onset_against_potential_flow(cases_dir, name, a, H, divisions, t):
    """The dam break's first steps (2D: l0 = a/20, 2 ms, 7 steps; 3D, whose block spans the tank's
    width, so the same problem with a = H: a/18, 8 steps; the fluid has moved < 0.01 l0): the PPE's
    pressure against the exact t = 0+ field within 1 % of rho g H RMS,
    the column's mean acceleration within 2 %."""
    case = load_case(cases_dir / f"{name}.toml", spacing=a / divisions)
    r = column_onset_run(case, t)
    assert r["H"] == pytest.approx(H) and r["a"] == pytest.approx(a)
    rel = np.abs(r["mean"] / r["mean_exact"] - 1.0)
    print(f"pressure RMS {r['error']:.4f} rho g H; mean acceleration {r['mean']} exact {r['mean_exact']}")
    assert r["error"] <= 0.01
    assert rel.max() <= 0.02


@pytest.fixture(scope="module")
def dambreak_2d_front():
    """Front of the 2D column (a = 0.15 m, l0 = a/30) for T <= 3.5 and its RMS errors (T <= 3,
    unshifted)."""
    from mpsflow.particles import FLUID

    case = load_case(CASES / "dambreak_2d.toml")
    sim = make_simulation(case)
    fluid_start = int((sim.particles.ptype == FLUID).sum())
    T, Z = dambreak_front_history(sim, 0.15, 3.5)
    errors = {f"Martin & Moyce a = {a} in": rms_relative_error(T, Z, t, z) for a, (t, z) in martin_moyce(3.0).items()}
    errors["Koshizuka & Oka"] = rms_relative_error(T, Z, *koshizuka_oka(3.0))
    fluid_end = int((sim.fetch().ptype == FLUID).sum())
    return {"T": T, "Z": Z, "errors": errors, "fluid_start": fluid_start, "fluid_end": fluid_end,
            "lost": sim.last.lost_particles}


def test_dambreak_2d_front_advances_and_keeps_its_water(dambreak_2d_front):
    r = dambreak_2d_front
    print(f"front RMS relative error: {r['errors']}")
    assert r["lost"] == 0 and r["fluid_end"] == r["fluid_start"]
    assert np.all(np.diff(r["Z"]) >= -0.05)  # the front advances
    assert r["Z"][-1] > 3.0


def test_dambreak_2d_front_on_martin_moyce_clock(dambreak_2d_front):
    """The 2D front (a/30) against Martin & Moyce on their own clock (docs/method.md eq. 25: shifted
    so that it passes Z = 1.44 at T = 1.19), T <= 3, with the report's tolerance (5 %)."""
    from mpsflow.validation import martin_moyce_shift
    from mpsflow.validation.checks.dambreak_2d import MM_CLOCK_TOLERANCE

    T, Z = dambreak_2d_front["T"], dambreak_2d_front["Z"]
    shift = martin_moyce_shift(T, Z)
    Tm = T - shift
    assert Tm[-1] >= 3.0  # the run covers T <= 3 on their clock
    errors = {a: rms_relative_error(Tm, Z, t, z) for a, (t, z) in martin_moyce(3.0).items()}
    print(f"shift {shift:.4f}; errors on Martin & Moyce's clock {errors}")
    assert all(e <= MM_CLOCK_TOLERANCE for e in errors.values()), errors


@pytest.mark.xfail(strict=True, reason="the front runs 12 % RMS ahead of Koshizuka & Oka on the unshifted clock "
                                       "(their time origin is not documented either; tolerance 10 %); a pass here "
                                       "must update the README and this mark")
def test_dambreak_2d_front_within_the_reports_tolerance_of_koshizuka_oka(dambreak_2d_front):
    """The 2D front (a/30, T <= 3) against Koshizuka & Oka, unshifted, with the validation report's
    tolerance (``validation.FRONT_RMS_TOLERANCE``): a known failure today, kept visible."""
    from mpsflow.validation import FRONT_RMS_TOLERANCE

    e = dambreak_2d_front["errors"]["Koshizuka & Oka"]
    assert e <= FRONT_RMS_TOLERANCE, f"RMS relative error {e:.4f} above {FRONT_RMS_TOLERANCE}"


def test_run_is_deterministic(cases_dir):
    case = load_case(cases_dir / "dambreak_2d.toml")
    runs = []
    for _ in range(2):
        sim = make_simulation(case)
        for _ in range(60):
            sim.step()
        p = sim.fetch()
        order = np.argsort(p.id)
        runs.append((p.pos[:, order].copy(), p.pressure[order].copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def _push(cases_dir, divisions, ov):
    r = column_onset_run(load_case(cases_dir / "dambreak_2d.toml", spacing=0.15 / divisions, overrides=ov), 0.002, 0.008)
    return r["mean_later"][0] / r["mean_exact"][0] - 1.0, r


@pytest.mark.physics
def test_the_wall_normal_divergence_keeps_most_of_the_push_and_the_still_tank(cases_dir):
    """method.divergence = 'wall_normal' (eq. 48: no slip of the water along a wall read as
    compression): the push at 8 ms within 2 % at a/30, at a/60
    less than a third of the paper's deficit, and the shipped
    still tank within 3 % of hydrostatic with every particle within 0.5 l0."""
    ov = ['method.divergence="wall_normal"']
    rel, r = _push(cases_dir, 30, ov)
    fine, _ = _push(cases_dir, 60, ov)
    paper, _ = _push(cases_dir, 60, [])
    still = hydrostatic_run(load_case(cases_dir / "hydrostatic_2d.toml", overrides=ov))
    print(f"push {rel:+.4f}, a/60 {fine:+.4f} (paper {paper:+.4f}); still tank error {still['error']:.4f}, "
          f"displacement {still['displacement'].max():.2f} l0")
    assert abs(rel) <= 0.02 and r["error"] <= 0.01
    assert abs(fine) < abs(paper) / 3.0
    assert still["error"] <= 0.03 and still["displacement"].max() <= 0.5 and still["lost"] == 0


WALL_NORMAL_CURE = ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"']


@pytest.mark.physics
def test_the_bulk_surface_source_keeps_a_3d_still_tank_still(cases_dir):
    """method.source = 'mixed_bulk_surface' (docs/method.md eq. 50) with the wall-normal corrected
    divergence: a 3D still tank (close-packed, 0.1 m square, 0.08 m deep, l0 = 1 cm) keeps every
    particle within 0.5 l0 for 0.6 s and its pressure within 3 % of hydrostatic; with eq. (45),
    which drops the density term beside the walls up to the free surface, the surface layer slides
    along the walls."""
    W = 0.1
    tank = [f"tank.inner_max=[{W}, {W}, 0.2]", f"fluid.0.max=[{W}, {W}, 0.08]",
            f"pressure_probe.0.position=[{W / 2}, {W / 2}, 0.005]", f"level_gauge.0.position=[{W / 2}, {W / 2}]"]
    out = {}
    for src in ("mixed_bulk_surface", "mixed_bulk"):
        ov = ['method.divergence="wall_normal_corrected"', f'method.source="{src}"', *tank]
        out[src] = hydrostatic_run(load_case(cases_dir / "hydrostatic_3d.toml", overrides=ov, spacing=0.01), t_end=0.6)
        print(src, f"error {out[src]['error']:.4f}, displacement {out[src]['displacement'].max():.2f} l0")
    new = out["mixed_bulk_surface"]
    assert new["error"] <= 0.03 and new["displacement"].max() <= 0.5 and new["lost"] == 0
    assert out["mixed_bulk"]["displacement"].max() > 0.5  # what eq. (50) is for: (45) lets this tank move


def test_the_push_within_two_percent_at_a30_and_a60(cases_dir):
    """The push target: the push at 8 ms within 2 % at a/30 and a/60, with
    method.divergence = 'wall_normal_corrected' (eq. 49: (44) at the fluid, a wall's relative
    velocity along its normal) and method.source = 'mixed_bulk_surface' (eq. 50), as
    with 'mixed_bulk' (eq. 45) (docs/notes/pressure/remedies.md holds the measurements); the
    shipped still tank within 3 % of hydrostatic and 0.5 l0."""
    rel, r = _push(cases_dir, 30, WALL_NORMAL_CURE)
    fine, _ = _push(cases_dir, 60, WALL_NORMAL_CURE)
    still = hydrostatic_run(load_case(cases_dir / "hydrostatic_2d.toml", overrides=WALL_NORMAL_CURE))
    print(f"push {rel:+.4f}, a/60 {fine:+.4f}; still tank error {still['error']:.4f}, "
          f"displacement {still['displacement'].max():.2f} l0")
    assert abs(rel) <= 0.02 and abs(fine) <= 0.02 and r["error"] <= 0.01
    assert still["error"] <= 0.03 and still["displacement"].max() <= 0.5 and still["lost"] == 0


QUIET = ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003"]


@pytest.mark.physics
def test_the_quiet_bundle_meets_the_push_with_the_wall_normal_divergence(cases_dir):
    """The small compressibility with its bulk viscosity and γ = 0.003 (docs/method.md eqs. 51, 52;
    the quietest bundle of docs/notes/pressure/remedies.md) leaves the push at 8 ms short at a/60;
    with method.divergence = 'wall_normal_corrected' (eq. 49) it is within the 2 % target at a/30
    and a/60, with the shipped still tank within 3 % of hydrostatic and 0.5 l0. Either half of
    (49) does it here ((49)'s fluid rows reduced to (48), or (44) at the fluid and (16) at the
    walls with no normals); with neither, the paper's divergence, the test fails."""
    cure = [*QUIET, 'method.divergence="wall_normal_corrected"']
    rel, r = _push(cases_dir, 30, cure)
    fine, _ = _push(cases_dir, 60, cure)
    plain, _ = _push(cases_dir, 60, QUIET)
    still = hydrostatic_run(load_case(cases_dir / "hydrostatic_2d.toml", overrides=cure))
    print(f"push {rel:+.4f}, a/60 {fine:+.4f} (without eq. 49 {plain:+.4f}); still tank error {still['error']:.4f}, "
          f"displacement {still['displacement'].max():.2f} l0")
    assert abs(plain) > 0.02  # what eq. (49) is for in this bundle
    assert abs(rel) <= 0.02 and abs(fine) <= 0.02 and r["error"] <= 0.01
    assert still["error"] <= 0.03 and still["displacement"].max() <= 0.5 and still["lost"] == 0


def test_the_default_scheme_keeps_the_push_and_the_still_tank(cases_dir):
    """The default scheme ('loads', docs/method.md eq. 55: the divergence (49), gamma = 0.003, the
    artificial sound (51) with its bulk viscosity (52), c and nu_b from the case's H and l0): the
    push at 8 ms within 2 % at a/30 and a/60 (the rule for the default), the shipped still tank within
    3 % of hydrostatic and 0.5 l0. Its pressure at 2 ms is not the incompressible t = 0+ field (the
    artificial sound takes about 4 H / c to fill the column): reported, not judged."""
    def push(divisions):
        case = load_default(cases_dir / "dambreak_2d.toml", spacing=0.15 / divisions)
        assert case.method["scheme"] == "loads" and case.method["sound_speed"] > 0
        r = column_onset_run(case, 0.002, 0.008)
        return r["mean_later"][0] / r["mean_exact"][0] - 1.0, r

    rel, r = push(30)
    fine, _ = push(60)
    still = hydrostatic_run(load_default(cases_dir / "hydrostatic_2d.toml"))
    print(f"push {rel:+.4f}, a/60 {fine:+.4f}; pressure at 2 ms {r['error']:.4f} rho g H RMS; still tank error "
          f"{still['error']:.4f}, displacement {still['displacement'].max():.2f} l0")
    assert abs(rel) <= 0.02 and abs(fine) <= 0.02
    assert still["error"] <= 0.03 and still["displacement"].max() <= 0.5 and still["lost"] == 0
