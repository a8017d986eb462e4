"""The pressure models of docs/method.md §7 on analytic fields, the noise measure (eqs. 35, 36)
and method.scheme.

Each model is checked against the property that defines it: the corrected gradient (34) is exact
for a linear pressure on a disordered lattice, at the walls and the free surface too; the HS
divergence (31) is the rate of change of the number density; the higher-order Laplacian (33) is
exact for a quadratic on the lattice; the ECS source (32) adds compression where the particle is
compressed and compressing.
"""

import dataclasses

import numpy as np
import pytest

from mpsflow import backend_cpu as k
from mpsflow.config import CaseError
from paper_scheme import load_case, validate
from mpsflow.operators import INNER
from mpsflow.particles import FLUID
from mpsflow.runner import make_simulation
from mpsflow.signals import moving_mean, pressure_noise, wet_from
from conftest import CASES


def _block(dim, overrides=None):
    raw = {
        "case": {"dimension": dim, "spacing": 0.01},
        "time": {"dt": 0.001, "end_time": 0.01},
        "method": {"matrix_precision": "float64", **(overrides or {})},  # the matrix exact to round-off
        "tank": {"inner_min": [0.0] * dim, "inner_max": [0.3, 0.3] if dim == 2 else [0.12, 0.12, 0.2]},
        "fluid": [{"min": [0.0] * dim, "max": [0.3, 0.2] if dim == 2 else [0.12, 0.12, 0.12]}],
    }
    return make_simulation(validate(raw))


def _jitter(sim, amount, seed=1):
    p = sim.particles
    rng = np.random.default_rng(seed)
    fl = p.ptype == FLUID
    p.pos[:sim.case.dim, fl] += rng.uniform(-amount, amount, size=(sim.case.dim, fl.sum())) * sim.case.l0
    sim.backend.build_neighbours(sim.state)


def _gradient(sim, P, form):
    s, pm, p = sim.state, sim.params, sim.particles
    out = np.zeros((3, p.n))  # V = V* - (dt/rho) grad P with dt = 1, rho = -1: V = grad P
    k.gradient_correction(p.pos, np.zeros((3, p.n)), P, p.ptype, np.zeros(p.n), s.nbr, s.nbr_base, s.nbr_count, 1,
                          pm.correction(form=form, dt=1.0, rho=-1.0, ds_dist=0.0, alpha=0.0), out)
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_corrected_gradient_is_exact_for_linear_pressure_everywhere(dim):
    """Eq. (34) on a lattice jittered by ±0.1 l0: exact (round-off) at every fluid particle —
    the interior, beside the walls, on the free surface, in the corners — where the paper's (5)
    is off by more than the gradient itself."""
    sim = _block(dim)
    _jitter(sim, 0.1)
    p = sim.particles
    coeff = np.array([3.0, -5.0, 7.0])[:dim, None]
    P = (coeff * p.pos[:dim]).sum(axis=0) + 1000.0
    fl = p.ptype == FLUID
    g2 = _gradient(sim, P, 2)[:dim, fl]
    g0 = _gradient(sim, P, 0)[:dim, fl]
    err2 = np.abs(g2 - coeff).max() / np.abs(coeff).max()
    err0 = np.abs(g0 - coeff).max() / np.abs(coeff).max()
    print(f"{dim}D linear pressure, jittered: corrected {err2:.2e}, paper {err0:.2e}")
    assert err2 < 1e-9
    assert err0 > 1.0


def _system(sim, **forms):
    """The PPE row of every particle at r* = r, V* = V with the given forms (Parameters fields)."""
    s = sim.state
    s.params = dataclasses.replace(s.params, **forms)
    p = sim.particles
    s.pos_star[:] = p.pos
    s.vel_star[:] = p.vel
    sim.backend.number_density_and_free_surface(s)
    sim.backend.assemble_pressure_equation(s)
    return s


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("lap_form", [0, 1])
def test_laplacian_of_a_quadratic_in_the_ppe_matrix(dim, lap_form):
    """The PPE matrix A = -<lap> applied to x² + y² (+ z²) gives -2D at the rows whose whole
    neighbourhood is inner: eq. (6) (the paper's, lap_form 0) and eq. (33) (HL, lap_form 1), each
    with its lattice constant."""
    sim = _block(dim)
    s = _system(sim, laplacian_form=lap_form)
    p = sim.particles
    assert s.params.ppe_lap_coef == (sim.params.consts.hl_coef if lap_form else sim.params.lap_coef)
    phi = (p.pos[:dim] ** 2).sum(axis=0)
    q = np.zeros(p.n)
    k._matvec_dot(s.nbr_base, s.row_len, 1, s.col, s.val, s.diag, phi, q)
    full = np.array([s.bc[i] == INNER and all(s.bc[j] == INNER for j in
                                              s.nbr[s.nbr_base[i]:s.nbr_base[i] + s.nbr_count[i]]
                                              if np.linalg.norm(p.pos[:, j] - p.pos[:, i]) < sim.params.re_lap)
                     for i in range(p.n)])
    assert full.sum() > 10
    np.testing.assert_allclose(q[full], -2.0 * dim, rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_laplacian_kernel_is_the_kernels_derivatives(dim):
    """Eq. (33)'s K = W'' + (D - 3) W' / r and eq. (31)'s -W', against central differences of the
    kernel (3) itself (the lattice constant alone would hide a wrong K: any K is calibrated)."""
    from mpsflow.operators import laplacian_weight, weight, weight_slope

    re, h = 0.031, 1e-6
    for r in np.linspace(0.2, 3.0, 15) * 0.01:
        d1 = (weight(r + h, re) - weight(r - h, re)) / (2 * h)
        d2 = (weight(r + h, re) - 2 * weight(r, re) + weight(r - h, re)) / h ** 2
        assert weight_slope(r, re) == pytest.approx(-d1, rel=1e-6)
        assert laplacian_weight(r, re, dim) == pytest.approx(d2 + (dim - 3) * d1 / r, rel=1e-4)
    assert laplacian_weight(re, re, dim) == 0.0 and weight_slope(re, re) == 0.0


def test_hs_divergence_is_the_rate_of_the_number_density():
    """Eq. (31): with the HS divergence and γ = 0 the source is (ρ/Δt)(1/n0) dn/dt, the exact time
    derivative of eq. (4) under the particles' velocities: checked against a central difference
    of n along the velocity field on a jittered lattice (walls at rest)."""
    sim = _block(2)
    _jitter(sim, 0.1)
    p = sim.particles
    rng = np.random.default_rng(3)
    fl = p.ptype == FLUID
    p.vel[:2, fl] = rng.normal(size=(2, fl.sum()))
    s = _system(sim, divergence_form=2, gamma=0.0)
    pm = s.params
    b = s.b.copy()
    eps = 1e-9  # [s]: small enough that no pair crosses r = re, where dW/dr jumps (one did at 1e-7)
    dens = []
    for sign in (1.0, -1.0):
        s.pos_star[:] = p.pos + sign * eps * p.vel
        sim.backend.number_density_and_free_surface(s)
        dens.append(p.number_density.copy())
    rate = (dens[0] - dens[1]) / (2 * eps)
    inner = s.bc == INNER
    s.pos_star[:] = p.pos
    sim.backend.number_density_and_free_surface(s)
    inner &= s.bc == INNER
    assert inner.sum() > 100
    expected = pm.rho / pm.dt * rate / pm.consts.n0
    np.testing.assert_allclose(b[inner], expected[inner], rtol=1e-5, atol=1e-6 * np.abs(expected).max())


def test_ecs_source_compensates_compression():
    """Eq. (32): a compressed particle (n* > n0) that is still compressing (div < 0) gets a source
    above the divergence alone's, by (ρ/Δt)|dev| |div| + (ρ/Δt²)|Δt div| dev; with n* = n0 the two
    agree."""
    sim = _block(2)
    _jitter(sim, 0.05)
    p = sim.particles
    fl = p.ptype == FLUID
    centre = p.pos[:2, fl].mean(axis=1)
    p.vel[:2, fl] = -0.1 * (p.pos[:2, fl] - centre[:, None])  # uniform compression: div = -0.2 / s
    s = _system(sim, divergence_form=2, gamma=0.0, source_form=0)
    b0 = s.b.copy()
    s = _system(sim, divergence_form=2, source_form=1)
    b1 = s.b.copy()
    pm = s.params
    inner = s.bc == INNER
    div = -b0 * pm.dt / pm.rho
    dev = (p.number_density - pm.consts.n0) / pm.consts.n0
    want = -pm.rho / pm.dt * (1 + np.abs(dev)) * div + pm.rho / pm.dt ** 2 * np.abs(pm.dt * div) * dev
    np.testing.assert_allclose(b1[inner], want[inner], rtol=1e-12, atol=1e-9)
    squeezed = inner & (dev > 1e-3) & (div < 0)
    assert squeezed.sum() > 5
    assert np.all(b1[squeezed] > b0[squeezed])


def test_scheme_sets_the_models_and_a_given_key_wins():
    keys = ("pressure_gradient", "divergence", "source", "laplacian", "shifting")
    c = load_case(CASES / "dambreak_2d.toml")
    assert c.method["scheme"] == "paper"
    assert [c.method[x] for x in keys] == ["symmetric", "paper", "mixed", "paper", "none"]
    assert c.method["repulsion_memory"] == 0.0 and c.method["dynamic_stabilisation"] is False
    c = load_case(CASES / "dambreak_2d.toml", overrides=['method.scheme="shifted"', 'method.divergence="hs"'])
    assert [c.method[x] for x in keys] == ["symmetric", "hs", "mixed", "paper", "fickian"]
    c = load_case(CASES / "dambreak_2d.toml", overrides=['method.scheme="filtered"'])
    assert [c.method[x] for x in keys] == ["symmetric", "paper", "mixed", "paper", "fickian"]
    assert c.method["repulsion_memory"] == 0.8
    c = load_case(CASES / "dambreak_2d.toml", overrides=['method.scheme="filtered"', "method.repulsion_memory=0.5"])
    assert c.method["repulsion_memory"] == 0.5
    with pytest.raises(CaseError, match="method.repulsion_memory"):
        load_case(CASES / "dambreak_2d.toml", overrides=["method.repulsion_memory=1.0"])
    with pytest.raises(CaseError, match="method.scheme"):
        load_case(CASES / "dambreak_2d.toml", overrides=['method.scheme="best"'])


@pytest.mark.parametrize("scheme", ["shifted", "filtered", "sound_speed=20", "sound_speed=20,bulk_viscosity=1.0"])
def test_the_schemes_keep_the_still_tank_hydrostatic(scheme):
    """method.scheme = 'shifted' and 'filtered', method.sound_speed = 20 m/s, alone and with
    method.bulk_viscosity = 1 m²/s, on the shipped 2D still tank for 0.3 s: the mean pressure error
    of the particles deeper than 3 l0 within 1 % of ρ g (H - z) (no loss on
    hydrostatics), and no particle moves more than 0.5 l0 (a particle at rest does not shift,
    eq. 37; a steady pressure reaches (41)'s P_i term whole; where P does not change, the terms of
    eqs. 51 and 52 vanish)."""
    from mpsflow.validation.analysis import hydrostatic_run

    keys = [f"method.{k}" for k in scheme.split(",")] if "=" in scheme else [f'method.scheme="{scheme}"']
    case = load_case(CASES / "hydrostatic_2d.toml", overrides=keys)
    r = hydrostatic_run(case, t_end=0.3, t_avg=0.05)
    print(f"{scheme} still tank: error {r['error']:.4f}, largest displacement {r['displacement'].max():.3f} l0")
    assert r["error"] < 0.01
    assert r["displacement"].max() < 0.5
    assert r["lost"] == 0


@pytest.mark.parametrize("initial", ["ppe", "projected"])
def test_the_projected_start_gives_the_released_column_its_push_under_the_sound_speed(initial):
    """The 2D dam break's column (a = 0.15 m, H = 2a) at l0 = a/20 with c = 20 m/s (eq. 51), read
    at 2 ms like the collapse-onset check: its mean x-acceleration within 2 % of potential flow's
    t = 0+ value with the t = 0 pressure projected (eq. 53). From the plain t = 0 solve it is
    about 6 % short and stays so, since under (51) the pressure remembers the start: asserted
    too, as the measured reason for the option."""
    from mpsflow.runner import check_stability
    from mpsflow.validation.analysis import column_onset_run

    case = load_case(CASES / "dambreak_2d.toml", spacing=0.15 / 20,
                     overrides=["method.sound_speed=20.0", f'method.initial_pressure="{initial}"'])
    r = column_onset_run(case, 0.002, check=check_stability)
    err = abs(r["mean"][0] / r["mean_exact"][0] - 1.0)
    print(f"{initial}: mean x-acceleration at 2 ms off by {err:.4f}, pressure RMS {r['error']:.4f} ρgH")
    if initial == "projected":
        assert err < 0.02
        assert r["error"] < 0.01
    else:
        assert err > 0.04


def test_hydrostatic_pressure_balances_the_gradient_on_the_square_lattice_not_the_close_packed():
    """The step's gradient (eq. 5) with the exact hydrostatic pressure on the shipped 2D still tank
    (P = 0 half a layer above the top layer): on the square lattice it holds the water up,
    g − ⟨∇P⟩/ρ within 0.1 g everywhere and within
    0.005 g in the interior; on the close-packed lattice the columns beside the side walls, which
    alternate between nearer and farther than l0 from the wall layer, are pushed by more than g on average
   : the measured reason why the projected start, which finds the
    pressure that balances (5), is refused there (docs/method.md, 'The pressure at t = 0')."""
    from mpsflow.validation.analysis import hydrostatic_imbalance

    square = hydrostatic_imbalance(load_case(CASES / "hydrostatic_2d.toml", overrides=['case.fluid_lattice="square"']))
    packed = hydrostatic_imbalance(load_case(CASES / "hydrostatic_2d.toml"))
    print(f"square lattice: {square}\nclose-packed lattice: {packed}")
    assert set(square) == {"interior", "side walls", "floor", "surface"}
    assert max(worst for _, worst in square.values()) < 0.1
    assert square["interior"][1] < 0.005
    assert packed["interior"][1] < 0.005
    assert packed["side walls"][0] > 1.0


@pytest.mark.parametrize("dim", [2, 3])
def test_the_projected_start_of_still_water_on_the_square_lattice_is_hydrostatic(dim):
    """The shipped still tanks on the square lattice with c = 20 m/s: the projected t = 0 pressure
    (eq. 53) within 1 % of ρ g (h - z) on average below 3 l0, and the
    close-packed lattice, where the projection leaves still water far from hydrostatic, refused
    naming the key."""
    from mpsflow.validation.analysis import start_pressure_error

    def start_error(start):
        case = load_case(CASES / f"hydrostatic_{dim}d.toml", overrides=[
            'case.fluid_lattice="square"', "method.sound_speed=20.0", f'method.initial_pressure="{start}"'])
        mean, _, st = start_pressure_error(case)
        return mean, st

    projected, st = start_error("projected")
    plain, _ = start_error("ppe")
    print(f"{dim}D square-lattice still tank at t = 0: projected {projected:.4f}, plain {plain:.4f} ρgh "
          f"({st.projection_passes} passes)")
    assert projected < 0.01
    assert plain > 0.01
    assert 0 < st.projection_passes < 40
    with pytest.raises(CaseError, match=r"\[method.initial_pressure\].*close-packed"):
        load_case(CASES / "hydrostatic_2d.toml", overrides=['method.initial_pressure="projected"'])


def _ringing_tank(bulk_viscosity: float):
    """The shipped 2D still tank (H = 0.25 m) with c = 20 m/s, started with P = 0 instead of the
    hydrostatic pressure: the water column falls onto its own compression and rings at its
    acoustic period about 4 H / c. Returns (t, p_bottom / ρ g H) over 0.3 s, every step."""
    from mpsflow.probes import Probes

    keys = ["method.sound_speed=20.0", "time.end_time=0.3"]
    if bulk_viscosity > 0.0:
        keys.append(f"method.bulk_viscosity={bulk_viscosity!r}")
    case = load_case(CASES / "hydrostatic_2d.toml", overrides=keys)
    sim = make_simulation(case, "cpu", "float64")
    sim.particles.pressure[:] = 0.0
    sim.particles.pressure_memory[:] = 0.0
    probes = Probes(case, sim.params.consts.n0)
    t, p = [], []
    while sim.time < 0.3 - 0.5 * sim.params.dt:
        sim.step()
        t.append(sim.time)
        p.append(probes.sample(sim.fetch())[0] / (1000.0 * 9.81 * 0.25))
    return np.array(t), np.array(p)


def _ringing_decay(t, p) -> tuple[float, float]:
    """(decay rate [1/s] of the swing's amplitude over its first four maxima, the mean period [s])."""
    from scipy.signal import find_peaks

    peaks, _ = find_peaks(p, distance=20)
    peaks = peaks[:4]
    assert len(peaks) == 4, "the tank must ring"
    return -np.polyfit(t[peaks], np.log(p[peaks] - 1.0), 1)[0], float(np.diff(t[peaks]).mean())


def test_the_bulk_viscosity_damps_the_ringing_of_the_artificial_sound():
    """docs/method.md eq. (52): a water column started out of balance rings at its acoustic period
    4 H / c (the depth's quarter wave, k = π / 2H); a bulk viscosity nu_b adds the decay rate
    nu_b k² / 2 of a damped sound wave. On the shipped still tank (c = 20 m/s, dt = 1 ms):
    the period within 15 % of 4 H / c = 50 ms with and without it; the decay added by
    nu_b = 1 m²/s between 0.5 and 1.2 times nu_b k² / 2 = 19.7 /s, and the column settles back to the
    hydrostatic pressure. Break-checked: with (52)'s coefficient but the last pressure in place of
    the remembered one the water is only stiffer (a shorter period) and the test fails."""
    t0, p0 = _ringing_tank(0.0)
    t1, p1 = _ringing_tank(1.0)
    rate0, period0 = _ringing_decay(t0, p0)
    rate1, period1 = _ringing_decay(t1, p1)
    k = np.pi / (2 * 0.25)
    added = (rate1 - rate0) / (1.0 * k * k / 2.0)
    print(f"period {period0 * 1e3:.1f} / {period1 * 1e3:.1f} ms, decay {rate0:.2f} / {rate1:.2f} 1/s, "
          f"added ÷ nu_b k²/2 = {added:.2f}, late mean {p1[t1 > 0.2].mean():.3f}")
    assert period0 == pytest.approx(4 * 0.25 / 20.0, rel=0.15)
    assert period1 == pytest.approx(4 * 0.25 / 20.0, rel=0.15)
    assert 0.5 <= added <= 1.2
    assert p1[t1 > 0.2].mean() == pytest.approx(1.0, abs=0.03)  # the bottom probe sits l0 / 2 above the floor


def test_the_bulk_viscosity_needs_the_sound_speed_and_not_the_memory():
    """method.bulk_viscosity damps eq. (51)'s artificial sound and keeps the remembered pressure that
    method.repulsion_memory keeps too: without a sound speed, or beside the memory, it is an error
    naming the key."""
    with pytest.raises(CaseError, match=r"\[method.bulk_viscosity\].*method.sound_speed"):
        load_case(CASES / "dambreak_2d.toml", overrides=["method.bulk_viscosity=1.0"])
    with pytest.raises(CaseError, match=r"\[method.bulk_viscosity\].*method.repulsion_memory"):
        load_case(CASES / "dambreak_2d.toml", overrides=["method.bulk_viscosity=1.0", "method.sound_speed=20.0",
                                                          "method.repulsion_memory=0.8"])
    with pytest.raises(CaseError, match=r"method.bulk_viscosity"):
        load_case(CASES / "dambreak_2d.toml", overrides=["method.bulk_viscosity=-1.0", "method.sound_speed=20.0"])
    assert load_case(CASES / "dambreak_2d.toml", overrides=["method.bulk_viscosity=1.0", "method.sound_speed=20.0"]
                     ).method["bulk_viscosity"] == 1.0


# ---------------------------------------------------------------- the noise measure
def test_moving_mean_and_noise_of_a_known_signal():
    """p = 100 + 10 sin(2π 1000 t) sampled at 20 kHz: a 10 ms window holds 10 whole periods, so
    p̄ = 100 and the noise is 10/√2 / 100 = 0.0707; a slow ramp alone has no noise."""
    t = np.arange(0.0, 0.2, 5e-5)
    p = 100.0 + 10.0 * np.sin(2 * np.pi * 1000.0 * t)
    m = moving_mean(t, p, 0.01)
    assert np.isnan(m[0]) and np.isnan(m[-1])  # the window reaches past the ends there
    np.testing.assert_allclose(m[np.isfinite(m)], 100.0, atol=0.06)
    r = pressure_noise(t, p, 0.01)
    assert r["noise"] == pytest.approx(10.0 / np.sqrt(2.0) / 100.0, rel=0.01)
    assert r["level"] == pytest.approx(100.0, rel=1e-3)
    ramp = pressure_noise(t, 50.0 + 1000.0 * t, 0.01)
    assert ramp["noise"] < 1e-3  # (window edges on the sample grid)
    assert wet_from(t, np.where(t > 0.1, p, 0.0), 0.01) == pytest.approx(0.1, abs=0.006)
    assert wet_from(t, np.zeros_like(t), 0.01) is None


def test_run_summary_reports_the_noise(tmp_path):
    """mpsflow run: summary.json carries each pressure probe's noise (eq. 36) from its wet time."""
    import json

    from mpsflow.runner import run_case

    case = load_case(CASES / "hydrostatic_2d.toml", overrides=["time.probe_interval=0.001", "time.noise_window=0.01"])
    run_case(case, tmp_path / "out", end_time=0.06, progress=False, log=lambda *_: None)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    pn = s["pressure_noise"]
    assert pn["window_s"] == 0.01 and pn["sample_interval_s"] == pytest.approx(0.001)
    b = pn["probes"]["p_bottom"]
    assert b["level_pa"] == pytest.approx(1000 * 9.81 * (0.25 - 0.005), rel=0.05)
    assert 0.0 <= b["noise"] < 0.05


# ---------------------------------------------------------------- particle shifting
def _shift(sim):
    s, pm, p = sim.state, sim.params, sim.particles
    out = np.zeros_like(p.pos)
    k.shift(p.pos, p.vel, p.ptype, p.free_surface, s.nbr, s.nbr_base, s.nbr_count, 1, pm.re_n, pm.consts.n0,
            pm.shifting_coef, pm.shifting_cap, out)
    return out - p.pos


def test_shifting_moves_a_crowded_particle_apart_and_keeps_the_surface():
    """Eqs. (37), (38) with every fluid particle moving at 1 m/s: on the perfect lattice the interior
    does not shift (∇C = 0) and the flat free surface does not shift across itself; a particle
    pushed 0.3 l0 towards its right neighbour shifts back, away from it, by at most the cap."""
    sim = _block(2, {"shifting": "fickian"})
    p, l0 = sim.particles, sim.case.l0
    fl = p.ptype == FLUID
    p.vel[0, fl] = 1.0
    sim.backend.number_density_and_free_surface(sim.state, at_star=False)
    d = _shift(sim)
    interior = fl & (p.pos[0] > 0.05) & (p.pos[0] < 0.25) & (p.pos[1] > 0.05) & (p.pos[1] < 0.15)
    assert interior.sum() > 100
    assert np.abs(d[:, interior]).max() < 1e-12 * l0
    top = fl & (p.free_surface != 0) & (p.pos[1] > 0.19) & (p.pos[0] > 0.05) & (p.pos[0] < 0.25)
    assert top.sum() > 10
    assert np.abs(d[1, top]).max() < 1e-12 * l0  # along the surface only
    i = int(np.flatnonzero(interior)[len(np.flatnonzero(interior)) // 2])
    p.pos[0, i] += 0.3 * l0
    sim.backend.build_neighbours(sim.state)
    d = _shift(sim)
    print(f"crowded particle shifted by {d[0, i] / l0:.4f} l0")
    assert -sim.params.shifting_cap - 1e-15 <= d[0, i] < -1e-3 * l0
    assert abs(d[1, i]) < 1e-12 * l0
    p.vel[:, i] = 0.0  # a particle at rest does not shift (D ∝ |V|, eq. 37)
    assert np.abs(_shift(sim)[:, i]).max() == 0.0


def test_the_paper_gradient_overshoots_the_projection_on_a_disordered_lattice():
    """Why the paper's pressure alternates step to step (docs/method.md §7, tools/projection_transfer.py):
    on a lattice jittered by ±0.1 l0, one projection with the symmetric gradient (5) multiplies
    some divergence modes by less than −1; with
    the corrected gradient (34) every mode is damped or flipped by at most 0.5,
    and on the perfect lattice the paper's does not overshoot (−0.005)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("projection_transfer", CASES.parent / "tools" / "projection_transfer.py")
    pt = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pt)
    paper = pt.transfer(0.1, "symmetric").real.min()
    corrected = pt.transfer(0.1, "corrected").real.min()
    lattice = pt.transfer(0.0, "symmetric").real.min()
    print(f"lowest eigenvalue of T: symmetric {paper:.3f}, corrected {corrected:.3f}, symmetric on the lattice {lattice:.3f}")
    assert paper < -1.0
    assert corrected > -0.5
    assert lattice > -0.05


def test_difference_gradient_is_consistent_and_blind_to_a_constant():
    """Eq. (39), (P_j - P_i): exact for a linear pressure inside the lattice like (5), and zero for
    a constant pressure at every fluid particle of a disordered lattice, free surface and walls
    included, where the paper's (5) pushes apart (its P_i term)."""
    sim = _block(2)
    p = sim.particles
    fl = p.ptype == FLUID
    coeff = np.array([3.0, -5.0])[:, None]
    P = (coeff * p.pos[:2]).sum(axis=0) + 1000.0
    x, y = p.pos[0], p.pos[1]
    inner = fl & (x > 0.04) & (x < 0.26) & (y > 0.04) & (y < 0.16)
    g3 = _gradient(sim, P, 3)[:2, inner]
    assert inner.sum() > 100
    assert np.abs(g3 - coeff).max() < 1e-9 * 1000.0
    _jitter(sim, 0.1)
    const = np.full(p.n, 1000.0)
    g3 = _gradient(sim, const, 3)[:2, fl]
    g0 = _gradient(sim, const, 0)[:2, fl]
    print(f"constant pressure, jittered: difference {np.abs(g3).max():.2e}, paper {np.abs(g0).max():.2e} Pa/m")
    assert np.abs(g3).max() == 0.0
    assert np.abs(g0).max() > 1e4


def test_dynamic_stabilisation_parts_a_close_pair_and_conserves_momentum():
    """Eq. (40): one fluid pair pushed to 0.7 l0 gets Δu_i = -(D/n0) (d - r)² / Δt (r_j - r_i) / r² W(r)
    and the opposite Δu_j; every other particle (all farther than d = 0.9 l0 apart) none."""
    sim = _block(2)
    p, pm, s = sim.particles, sim.params, sim.state
    l0, dt, d = sim.case.l0, 1e-3, 0.9 * sim.case.l0
    fl = np.flatnonzero(p.ptype == FLUID)
    centre = np.array([0.15, 0.1])
    i = fl[np.argmin(((p.pos[:2, fl] - centre[:, None]) ** 2).sum(axis=0))]
    right = (np.abs(p.pos[1] - p.pos[1, i]) < 1e-9) & (np.abs(p.pos[0] - p.pos[0, i] - l0) < 1e-9)
    j = int(np.flatnonzero(right)[0])
    p.pos[0, j] -= 0.3 * l0
    sim.backend.build_neighbours(s)
    out = np.zeros((3, p.n))
    k.gradient_correction(p.pos, np.zeros((3, p.n)), np.zeros(p.n), p.ptype, np.zeros(p.n), s.nbr, s.nbr_base, s.nbr_count, 1,
                          pm.correction(form=0, dt=dt, rho=1000.0, ds_dist=d, alpha=0.0), out)
    r = 0.7 * l0
    w = pm.re_n / (0.85 * r + 0.15 * pm.re_n) - 1.0
    expect = -pm.d_over_n0 * (d - r) ** 2 / dt * w / r  # x-component at i: (r_j - r_i) = +r x
    assert out[0, i] == pytest.approx(expect, rel=1e-12)
    assert out[0, j] == pytest.approx(-expect, rel=1e-12)
    others = np.ones(p.n, bool)
    others[[i, j]] = False
    assert np.abs(out[:, others]).max() == 0.0 and np.abs(out[1:, [i, j]]).max() < 1e-15
    off = np.zeros((3, p.n))
    k.gradient_correction(p.pos, np.zeros((3, p.n)), np.zeros(p.n), p.ptype, np.zeros(p.n), s.nbr, s.nbr_base, s.nbr_count, 1,
                          pm.correction(form=0, dt=dt, rho=1000.0, ds_dist=0.0, alpha=0.0), off)
    assert np.abs(off).max() == 0.0


def test_repulsion_memory_filters_only_the_p_i_term():
    """Eq. (41): with alpha = 0.8 and P~ = 0 the gradient is (39) plus a fifth of (5)'s P_i term,
    g = g(39) + 0.2 (g(5) - g(39)), and P~ becomes 0.2 P (fluid); with P~ = P it is (5) itself
    (steady pressure: still water feels the paper's gradient); alpha = 0 is (5) bit for bit."""
    sim = _block(2)
    _jitter(sim, 0.1)
    s, pm, p = sim.state, sim.params, sim.particles
    fl = p.ptype == FLUID
    P = 1000.0 + 9810.0 * (0.2 - p.pos[1]) + 50.0 * np.random.default_rng(2).uniform(size=p.n)

    def grad(memory, alpha):
        out = np.zeros((3, p.n))
        k.gradient_correction(p.pos, np.zeros((3, p.n)), P, p.ptype, memory, s.nbr, s.nbr_base, s.nbr_count, 1,
                              pm.correction(form=0, dt=1.0, rho=-1.0, ds_dist=0.0, alpha=alpha), out)
        return out[:2, fl]

    g5, g39 = _gradient(sim, P, 0)[:2, fl], _gradient(sim, P, 3)[:2, fl]
    mem = np.zeros(p.n)
    g = grad(mem, 0.8)
    scale = np.abs(g5).max()
    assert np.abs(g - (g39 + 0.2 * (g5 - g39))).max() < 1e-12 * scale
    assert np.abs(g - g5).max() > 0.1 * scale  # the filter really changed the gradient
    np.testing.assert_allclose(mem[fl], 0.2 * P[fl], rtol=1e-12)
    assert np.all(mem[~fl] == 0.0)
    assert np.abs(grad(P.copy(), 0.8) - g5).max() < 1e-12 * scale
    assert np.array_equal(grad(np.zeros(p.n), 0.0), g5)
