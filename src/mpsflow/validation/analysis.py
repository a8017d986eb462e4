"""Measurements of validation runs: the surge front, errors against reference data."""

from __future__ import annotations

import math

import numpy as np

from ..particles import FLUID, ParticleSet
from ..refdata import load
from ..signals import moving_mean, pressure_noise, wet_from  # noqa: F401  (docs/method.md eqs. 35, 36)

#: RMS relative error allowed for the 2D dam-break front (Martin & Moyce, Koshizuka & Oka, T <= 3):
#: the report's tolerance, used by the tests too (the report's target).
FRONT_RMS_TOLERANCE = 0.10


def surge_front(p: ParticleSet, dim: int, floor: float, l0: float, layer: float = 4.0) -> float:
    """Leading edge along +x of the fluid within ``layer`` l0 of the floor: max x + l0/2."""
    up = dim - 1
    m = (p.ptype == FLUID) & (p.pos[up] < floor + layer * l0)
    return float(p.pos[0, m].max() + 0.5 * l0) if m.any() else float("nan")


def rms_relative_error(t_sim, z_sim, t_ref, z_ref) -> float:
    """RMS of (z_sim(t_ref) - z_ref) / z_ref, z_sim interpolated linearly in t."""
    zs = np.interp(t_ref, t_sim, z_sim)
    return float(np.sqrt(np.mean(((zs - z_ref) / z_ref) ** 2)))


def martin_moyce(t_max: float = 3.0) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """Martin & Moyce (1952) front, Z = x/a against T = t sqrt(2g/a), per column width (inch)."""
    d = load("martin_moyce_1952_surge_front_pysph")
    out = {}
    for a in np.unique(d["case_a_inch"]):
        m = (d["case_a_inch"] == a) & (d["T"] <= t_max)
        out[float(a)] = (d["T"][m], d["Z"][m])
    return out


def koshizuka_oka(t_max: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    d = load("koshizuka_oka_1996_surge_front_pysph")
    m = (d["T"] <= t_max) & (d["T"] > 0)
    return d["T"][m], d["Z"][m]


def residual_height(p: ParticleSet, probes, wall_x: float, l0: float, y_mid: float = 0.0) -> float:
    """Height of the water column at the back wall: a level gauge l0/2 from the wall (3D: at
    y = ``y_mid``)."""
    return float(probes.levels_at(p, [np.array([wall_x + 0.5 * l0, y_mid])], [l0])[0])


def dambreak_history(sim, column_width: float, t_nd_end: float, every: int = 10, check=None):
    """Step ``sim`` to T = t sqrt(2g/a) = t_nd_end, sampling the front and the column height at
    the back wall: returns (T, Z = x_front / a, h_wall / H0) with H0 the initial column height.
    ``check(stats)`` is called after every step (e.g. to stop an unstable run)."""
    from ..probes import Probes

    case = sim.case
    up = case.dim - 1
    g = float(np.sqrt(sum(x * x for x in sim.params.gravity)))
    scale = np.sqrt(2.0 * g / column_width)
    floor = case.tank["inner_min"][up]
    wall_x = case.tank["inner_min"][0]
    y_mid = 0.5 * (case.tank["inner_min"][1] + case.tank["inner_max"][1]) if case.dim == 3 else 0.0
    h0 = case.fluid[0]["max"][up] - case.fluid[0]["min"][up]
    probes = Probes(case, sim.params.consts.n0)

    def sample(T, Z, H):
        p = sim.fetch()
        T.append(sim.time * scale)
        Z.append(surge_front(p, case.dim, floor, case.l0) / column_width)
        H.append((residual_height(p, probes, wall_x, case.l0, y_mid) - floor) / h0)

    T, Z, H = [], [], []
    sample(T, Z, H)
    while sim.time * scale < t_nd_end:
        st = sim.step()
        if check is not None:
            check(st)
        if sim.step_count % every == 0:
            sample(T, Z, H)
    return np.array(T), np.array(Z), np.array(H)


def dambreak_front_history(sim, column_width: float, t_nd_end: float, every: int = 10):
    """(T, Z) of :func:`dambreak_history`."""
    T, Z, _ = dambreak_history(sim, column_width, t_nd_end, every)
    return T, Z


def ritter_depth(x, t: float, h0: float, g: float = 9.81) -> np.ndarray:
    """Ritter (1892) dry-bed depth h(x, t), dam at x = 0 (docs/validation/README.md; refdata/README.md)."""
    x = np.asarray(x, dtype=float)
    c0 = np.sqrt(g * h0)
    h = (2.0 * c0 - x / t) ** 2 / (9.0 * g)
    return np.where(x <= -c0 * t, h0, np.where(x >= 2.0 * c0 * t, 0.0, h))


def ritter_position_of_depth(h: float, t: float, h0: float, g: float = 9.81) -> float:
    """Where Ritter's depth equals ``h`` (inside the fan): x = t (2 c0 - 3 sqrt(g h))."""
    return t * (2.0 * np.sqrt(g * h0) - 3.0 * np.sqrt(g * h))


def self_convergence(T_grid, histories, ratio: float, resolution: float | None = None) -> dict:
    """Convergence of a quantity Z(T) from runs at three spacings l0, l0 / r, l0 / r^2 (coarse to
    fine; docs/method.md, "Convergence with the spacing"), each sampled on ``T_grid``:

    * differences d01, d12: RMS of Z_0 - Z_1 and Z_1 - Z_2;
    * observed order p = log(d01 / d12) / log(r);
    * for p > 0 the Richardson estimate Z_R = Z_2 + (Z_2 - Z_1) / (r^p - 1) and each run's RMS
      error against it (``errors``, coarse to fine);
    * ``resolved``: d01 is at least ``resolution`` (what a run can tell apart, e.g. one coarse
      spacing for a front known to a spacing): closer spacings show rounding, not a trend;
    * ``passed``: resolved, p > 0 and the errors fall with l0."""
    zs = [np.interp(T_grid, T, Z) for T, Z in histories]
    diffs = [float(np.sqrt(np.mean((a - b) ** 2))) for a, b in zip(zs, zs[1:])]
    order = float(np.log(diffs[0] / diffs[1]) / np.log(ratio)) if len(diffs) > 1 and diffs[1] > 0 and diffs[0] > 0 \
        else float("nan")
    out = {"differences": diffs, "observed_order": order, "errors": None, "resolved": None, "passed": False}
    if len(zs) == 3 and order > 0:
        z_r = zs[2] + (zs[2] - zs[1]) / (ratio ** order - 1.0)
        out["errors"] = [float(np.sqrt(np.mean((z - z_r) ** 2))) for z in zs]
    if resolution is not None:
        out["resolved"] = bool(diffs[0] >= resolution)
    errs = out["errors"]
    out["passed"] = bool(errs is not None and out["resolved"] is not False and errs[0] > errs[1] > errs[2])
    return out


class ColumnOnset:
    """The collapse of a rectangular column at t = 0+ (docs/method.md, "The collapse starts as
    potential flow says"): water at rest in 0 < x < a, 0 < y < H against a wall at x = 0 on a
    floor at y = 0, released at t = 0. Incompressible and at rest, its pressure is harmonic, with
    p = 0 on the top and the free face x = a, dp/dx = 0 at the wall and dp/dy = -rho g on the floor:

        p = rho g (H - y) - (2 rho g / H) sum_n cos(k y) cosh(k x) / (k^2 cosh(k a)),
        k = k_n = (2n + 1) pi / (2H),

    and the acceleration is g - grad p / rho. ``terms`` of the series are summed (the pressure's
    truncation error is about 0.2 rho g H / terms)."""

    def __init__(self, a: float, H: float, g: float = 9.81, rho: float = 1000.0, terms: int = 4000):
        self.a, self.H, self.g, self.rho = a, H, g, rho
        self.k = (2.0 * np.arange(terms) + 1.0) * np.pi / (2.0 * H)

    def _sum(self, x, y, fx, fy, power):
        """sum_n fy(k y) fx(k x) / cosh(k a) / k^power, in chunks of terms; fx(k x)/cosh(k a) is
        taken as exp(k (x - a)) times a bounded factor, so that no cosh overflows."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        out = np.zeros(np.broadcast(x, y).shape)
        for k in np.array_split(self.k, max(1, len(self.k) // 500)):
            k = k[:, None]
            ratio = np.exp(k * (x.ravel() - self.a)) * fx(np.exp(-2.0 * k * x.ravel())) / (1.0 + np.exp(-2.0 * k * self.a))
            out += np.sum(fy(k * y.ravel()) * ratio / k ** power, axis=0).reshape(out.shape)
        return out

    def pressure(self, x, y) -> np.ndarray:
        r, g, H = self.rho, self.g, self.H
        return r * g * (H - np.asarray(y, float)) - (2 * r * g / H) * self._sum(x, y, lambda e: 1 + e, np.cos, 2)

    def acceleration(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(a_x, a_y) = g - grad p / rho at (x, y)."""
        c = 2.0 * self.g / self.H
        return c * self._sum(x, y, lambda e: 1 - e, np.cos, 1), -c * self._sum(x, y, lambda e: 1 + e, np.sin, 1)

    def mean_acceleration(self) -> tuple[float, float]:
        """The column's mean acceleration: the wall's push and the floor's support over its mass,
        (int_0^H p(0, y) dy / (rho a H), -g + int_0^a p(x, 0) dx / (rho a H))."""
        k, a, H, g = self.k, self.a, self.H, self.g
        sign = np.where(np.arange(len(k)) % 2 == 0, 1.0, -1.0)  # sin(k_n H) = (-1)^n
        sech = 2.0 * np.exp(-k * a) / (1.0 + np.exp(-2.0 * k * a))
        wall = g * H * H / 2 - (2 * g / H) * np.sum(sign * sech / k ** 3)
        floor = g * H * a - (2 * g / H) * np.sum(np.tanh(k * a) / k ** 3)
        return float(wall / (a * H)), float(-g + floor / (a * H))


def column_onset_run(case, t_onset: float, t_later: float | None = None, check=None, device: str = "cpu",
                     precision: str = "float64") -> dict:
    """Step ``case`` (one fluid block on the square lattice, against the tank's back wall,
    standing on its floor) to ``t_onset`` and compare with :class:`ColumnOnset` for the column
    its particles fill (width ``a``, height ``H``): the fluid's pressure and its acceleration
    (velocity change of the last step / dt) at their present positions.

    Returns ``error`` (RMS of (P - p) / (rho g H) over the fluid), ``mean`` and ``mean_exact``
    (mean acceleration, x and up), ``x``, ``y``, ``pressure``, ``exact``, ``accel``, ``accel_exact``
    (per fluid particle, frame of the block: x from the wall, y up from the floor) and ``t``; with
    ``t_later``, also the mean acceleration there (``mean_later``, ``t_later``): the exact solution
    is for t = 0+ only, the fluid has moved g t_later² / 2 by then."""
    from ..runner import make_simulation

    if t_onset < case.time["dt"]:
        raise ValueError(f"t_onset = {t_onset} s is shorter than a step (dt = {case.time['dt']} s)")
    up = case.dim - 1
    g = float(np.linalg.norm(case.physics["gravity"]))
    sim = make_simulation(case, device, precision)
    dt = case.time["dt"]
    # the column the particles fill (square lattice, (i + 1/2) l0): the block's size rounded to
    # whole layers (at a / l0 = 67.5 the 0.15 m block is 67 columns wide)
    p0 = sim.fetch()
    f0 = p0.pos[:, p0.ptype == FLUID]
    lo = [f0[0].min() - 0.5 * case.l0, f0[up].min() - 0.5 * case.l0]
    a = f0[0].max() + 0.5 * case.l0 - lo[0]
    H = f0[up].max() + 0.5 * case.l0 - lo[1]
    onset = ColumnOnset(a, H, g, case.physics["density"])

    def step_to(t):
        """Step to t; the fluid's acceleration over the last step (creation order) and the particles."""
        v_before = None
        while sim.time < t - 0.5 * dt:
            if sim.time >= t - 1.5 * dt:
                p = sim.fetch()
                v_before = p.vel[:, np.argsort(p.id)].copy()
            st = sim.step()
            if check is not None:
                check(sim, st)
        p = sim.fetch()
        order = np.argsort(p.id)
        fl = p.ptype[order] == FLUID
        return ((p.vel[:, order] - v_before) / dt)[:, fl][[0, up]], p, order, fl

    accel, p, order, fl = step_to(t_onset)
    pos = p.pos[:, order][:, fl]
    x, y = pos[0] - lo[0], pos[up] - lo[1]
    exact = onset.pressure(x, y)
    pressure = p.pressure[order][fl]
    rho_g_H = case.physics["density"] * g * H
    out = {"t": sim.time, "a": a, "H": H, "l0": case.l0, "x": x, "y": y, "pressure": pressure, "exact": exact,
           "error": float(np.sqrt(np.mean(((pressure - exact) / rho_g_H) ** 2))),
           "accel": accel, "accel_exact": np.array(onset.acceleration(x, y)),
           "mean": accel.mean(axis=1), "mean_exact": np.array(onset.mean_acceleration()), "onset": onset}
    if t_later is not None:
        out["mean_later"] = step_to(t_later)[0].mean(axis=1)
        out["t_later"] = sim.time
    return out


def surface_height(z: np.ndarray) -> float:
    """Free surface of fluid at rest whose particles sit at heights ``z``: the top layer plus half
    the spacing of the top two layers (square lattice: the block's top, as (i + 1/2) l0 fills it)."""
    levels = np.unique(np.round(z, 9))
    return float(levels[-1] + 0.5 * (levels[-1] - levels[-2])) if len(levels) > 1 else float(levels[-1])


def _started_simulation(case):
    """``case`` on the CPU (float64) with its t = 0 pressure set (``Simulation.initialise_pressure``)
    and nothing stepped: (simulation, the initialisation's statistics)."""
    from ..backends import make_backend
    from ..runner import build_particles
    from ..timestep import Simulation

    particles, domain = build_particles(case)
    sim = Simulation(case, particles, domain, backend=make_backend("cpu", "float64"))
    return sim, sim.initialise_pressure()


def start_pressure_error(case) -> tuple[float, float, object]:
    """The t = 0 pressure of a still-water ``case`` (docs/method.md, "The pressure at t = 0") against
    rho g (h - z), h the top of the fluid: (mean, largest) |error| / rho g h over the fluid deeper than
    3 l0, and the initialisation's statistics (PPE iterations, passes of eq. 53)."""
    sim, st = _started_simulation(case)
    p = sim.fetch()
    up = case.dim - 1
    fluid = p.ptype == FLUID
    z = p.pos[up, fluid]
    top = z.max() + 0.5 * case.l0
    scale = case.physics["density"] * float(np.linalg.norm(case.physics["gravity"])) * top
    err = np.abs(p.pressure[fluid] - scale * (top - z) / top)[(top - z) > 3.0 * case.l0] / scale
    return float(err.mean()), float(err.max()), st


#: the regions of :func:`hydrostatic_imbalance`, each within this many l0 of its boundary
IMBALANCE_BAND = 2.5


def hydrostatic_imbalance(case, field: str = "hydrostatic") -> dict[str, tuple[float, float]]:
    """How far the step's gradient (docs/method.md eq. 5, as ``method.pressure_gradient`` sets it)
    is from holding a still-water ``case`` up: each fluid particle's acceleration g − ⟨∇P⟩/ρ at the
    first step's r*, in units of g, with ``field`` = 'hydrostatic' (P = ρ g (h − z) on the fluid and
    wall particles; h half a layer above the top layer for ``method.free_surface = "mirror"``, the
    top layer itself for the paper's P = 0 on the surface particles) or 'start' (the pressure the
    flow starts with, ``method.initial_pressure``). Returns {region: (mean, largest) |a| / g} for
    the fluid within :data:`IMBALANCE_BAND` l0 of the top layer ('surface'), else of the floor
    ('floor'), else of a side wall ('side walls'), and the rest ('interior')."""
    from ..config import tank_floor

    sim, _ = _started_simulation(case)  # leaves V* = V^0 + dt g and r* = r^0 + dt V* of the first step
    s, be = sim.state, sim.backend
    p = sim.fetch()
    up, l0 = case.dim - 1, case.l0
    g = float(np.linalg.norm(case.physics["gravity"]))
    fluid = p.ptype == FLUID
    z = p.pos[up]
    top = float(z[fluid].max())
    if field == "hydrostatic":
        h = surface_height(z[fluid]) if case.method["free_surface"] == "mirror" else top
        solved = p.ptype <= 1  # fluid and wall; a dummy takes its particle's own P in (5)
        be.pressure_from_host(s, np.where(solved, np.maximum(case.physics["density"] * g * (h - z), 0.0), 0.0))
    elif field != "start":
        raise ValueError(f"field must be 'hydrostatic' or 'start', got {field!r}")
    be.remember_pressure(s)
    be.correct_predicted_velocity(s)
    try:
        a = np.linalg.norm(np.asarray(s.vel_star)[:case.dim, fluid], axis=0) / (case.time["dt"] * g)
    finally:
        be.restore_predicted_velocity(s)
    x = p.pos[:, fluid]
    band = IMBALANCE_BAND * l0
    surface = x[up] > top - band
    floor = ~surface & (x[up] < tank_floor(case) + band)
    side = np.zeros_like(surface)
    for k in range(up):
        side |= (x[k] < case.tank["inner_min"][k] + band) | (x[k] > case.tank["inner_max"][k] - band)
    side &= ~surface & ~floor
    regions = {"interior": ~surface & ~floor & ~side, "side walls": side, "floor": floor, "surface": surface}
    return {name: (float(a[m].mean()), float(a[m].max())) for name, m in regions.items() if m.any()}


def hydrostatic_run(case, t_end: float = 1.0, t_avg: float = 0.1, check=None, device: str = "cpu",
                    precision: str = "float64") -> dict:
    """Run a still tank to ``t_end``; each particle's pressure averaged over the last ``t_avg`` s.

    Returns the fluid particles deeper than 3 l0 (``depth``, ``pressure``, ``reference`` =
    rho g (H - z), H from :func:`surface_height`), their mean relative pressure error ``error``, every fluid particle's
    displacement in l0 (``displacement``) with its starting depth below H in l0 (``start_depth``)
    and position (``start_position``)
    and the active fluid particles before and after (``fluid_start``, ``fluid_end``; ``lost``
    those taken out)."""
    from ..runner import make_simulation

    sim = make_simulation(case, device, precision)
    p0 = sim.fetch()  # on the CPU the live arrays: what is needed of t = 0 is copied now
    order0 = np.argsort(p0.id)  # creation (id) order
    pos0 = p0.pos[:, order0].copy()
    fluid_start = int((p0.ptype == FLUID).sum())
    H = surface_height(pos0[case.dim - 1, p0.ptype[order0] == FLUID])
    acc, cnt = np.zeros(sim.particles.n), 0
    while sim.time < t_end - 1e-9:
        st = sim.step()
        if check is not None:
            check(sim, st)
        if sim.time > t_end - t_avg:
            p = sim.fetch()
            acc += p.pressure[np.argsort(p.id)]
            cnt += 1
    p = sim.fetch()
    order = np.argsort(p.id)
    pos, ptype = p.pos[:, order], p.ptype[order]
    up = case.dim - 1
    fl = ptype == FLUID
    deep = fl & (pos[up] < H - 3 * case.l0)
    ref = case.physics["density"] * float(np.linalg.norm(case.physics["gravity"])) * (H - pos[up, deep])
    pm = acc[deep] / max(cnt, 1)
    return {"error": float(np.mean(np.abs(pm - ref) / ref)), "depth": H - pos[up, deep], "pressure": pm,
            "reference": ref, "displacement": np.sqrt(((pos - pos0) ** 2).sum(axis=0))[fl] / case.l0,
            "start_depth": (H - pos0[up, fl]) / case.l0, "start_position": pos0[:, fl],
            "particles": p.n, "fluid_start": fluid_start, "fluid_end": int(fl.sum()),
            "lost": sim.last.lost_particles, "H": H}


# ---------------------------------------------------------------- Martin & Moyce's own clock
#: Martin & Moyce's time origin (docs/method.md eq. 25): their times are normalised so that the
#: front passes Z = 1.44 at T = 1.19 (the footnote of their Table 2).
MM_ORIGIN_Z, MM_ORIGIN_T = 1.44, 1.19


def crossing_time(T, Z, level: float) -> float:
    """The first T at which Z reaches ``level`` (linear between samples); NaN if it never does."""
    T, Z = np.asarray(T), np.asarray(Z)
    k = int(np.argmax(Z >= level))
    if Z[k] < level:
        return float("nan")
    if k == 0:
        return float(T[0])
    return float(T[k - 1] + (level - Z[k - 1]) * (T[k] - T[k - 1]) / (Z[k] - Z[k - 1]))


def martin_moyce_shift(T, Z) -> float:
    """ΔT (eq. 25) that puts a run on Martin & Moyce's clock: T_MM = T − ΔT, so that the run's
    front passes Z = 1.44 at T_MM = 1.19. ΔT > 0: the run is late on its own release clock."""
    return crossing_time(T, Z, MM_ORIGIN_Z) - MM_ORIGIN_T


def best_shift(error, lo: float = -1.0, hi: float = 1.0, step: float = 0.002) -> tuple[float, float]:
    """The shift s in [lo, hi] (on a grid of ``step``) that makes ``error(s)`` least, and that least
    error: which clock a run would need to match a table best (a diagnosis, not a fit to judge by)."""
    grid = np.arange(lo, hi + 0.5 * step, step)
    errs = np.array([error(s) for s in grid])
    i = int(np.argmin(errs))
    return float(grid[i]), float(errs[i])


def residual_height_table6() -> tuple[np.ndarray, np.ndarray]:
    """Martin & Moyce's Table 6 (n² = 2, a = 2.25 in): residual column height H = h / (2a) at the
    back wall against τ = t √(g/a), on their clock."""
    d = load("martin_moyce_1952_tables_universe_status")
    m = d["series"] == "MM2_table6"
    return d["time_value"][m], d["value"][m]


def martin_moyce_clocks(T, Z, H, t_max: float = 3.0) -> dict:
    """A 2D n² = 2 dam break's (T = t √(2g/a), Z = x_front / a, H = h_back_wall / 2a) against Martin &
    Moyce's fronts (Table 2, T ≤ ``t_max``) and residual column (Table 6) on their clock (eq. 25) and
    unshifted, with the shift that fits each table alone (:func:`best_shift`): ``shift``, ``front``
    {a_in: error on the clock}, ``column``, ``front_unshifted`` {a_in: error}, ``column_unshifted``,
    ``front_fit`` {a_in: (ΔT, error)}, ``column_fit`` (ΔT, error)."""
    T, Z, H = np.asarray(T), np.asarray(Z), np.asarray(H)
    mm = martin_moyce(t_max)
    tau6, h6 = residual_height_table6()
    shift = martin_moyce_shift(T, Z)

    def front_error(d, t, z):  # the front against Martin & Moyce (t, z) with the run's clock moved by ΔT = d
        tm = T - d
        f = tm <= t_max + 1e-9
        return rms_relative_error(tm[f], Z[f], t, z)

    def column_error(d):  # the residual column against Table 6, the clock moved by ΔT = d (τ = T / n, n² = 2)
        tm = (T - d) / math.sqrt(2.0)
        k = tau6 <= tm[-1]
        return rms_relative_error(tm, H, tau6[k], h6[k])

    return {"shift": shift,
            "front": {w: front_error(shift, t, z) for w, (t, z) in mm.items()},
            "column": column_error(shift),
            "front_unshifted": {w: front_error(0.0, t, z) for w, (t, z) in mm.items()},
            "column_unshifted": column_error(0.0),
            "front_fit": {w: best_shift(lambda d, t=t, z=z: front_error(d, t, z)) for w, (t, z) in mm.items()},
            "column_fit": best_shift(column_error)}


# ---------------------------------------------------------------- Lobovský et al. (2014)
def lobovsky_front(H: float) -> tuple[np.ndarray, np.ndarray]:
    """Measured front, t* = t √(g/H) against x/H from the gate, before it reaches the end wall."""
    d = load("lobovsky2014_front_position_H300_H600")
    m = (d["H_m"] == H) & (d["at_wall"] == 0)
    return d["t_star"][m], d["x_over_H"][m]


def lobovsky_peaks() -> dict[float, tuple[float, float, float]]:
    """First-impact peak pressure over 100 runs, H = 0.3 m: {z_mm: (2.5 %, median, 97.5 %)} [Pa]."""
    d = load("lobovsky2014_peak_pressure_percentiles_H300_warpsph")
    return {float(z): (lo * 100.0, med * 100.0, hi * 100.0)
            for z, lo, med, hi in zip(d["z_mm"], d["p2_5_mbar"], d["median_mbar"], d["p97_5_mbar"])}


def lobovsky_pressure() -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """Digitised end-wall pressure histories, H = 0.3 m: {z_mm: (t*, p / (ρ g H))}."""
    d = load("lobovsky2014_wall_pressure_H300_pysph")
    return {float(z): (d["t_star"][d["z_mm"] == z], d["p_over_rho_g_H"][d["z_mm"] == z])
            for z in np.unique(d["z_mm"])}


def front_error_from(t_sim, x_sim, t_ref, x_ref, x_min: float) -> float:
    """RMS of (x_sim − x_ref) / x_ref over the reference points with x_ref ≥ ``x_min`` (a relative
    error is meaningless at the gate, where x_ref → 0)."""
    m = x_ref >= x_min
    return rms_relative_error(t_sim, x_sim, t_ref[m], x_ref[m])


#: Lobovský et al.'s impact times scatter by this much over their 100 repeated runs [s] (the data's
#: README); half of it is the scale of a run-to-run timing difference.
LOBOVSKY_TIMING_SCATTER = 0.012


def lobovsky_front_shifted_error(H: float, shift: float, x_min: float) -> float:
    """The front measure of :func:`front_error_from` applied to the measurement against itself moved
    ``shift`` seconds later and earlier (the larger of the two): what a run reads that follows the
    measured front exactly but on a clock off by ``shift``, the scale of the experiment's own
    repeatability on this measure."""
    t, x = lobovsky_front(H)
    d = shift * np.sqrt(9.81 / H)
    return max(front_error_from(t + d, x, t, x, x_min), front_error_from(t - d, x, t, x, x_min))


def first_impact_peak(t, p, t_arrival: float, window: float) -> tuple[float, float]:
    """(peak, time of it): the largest p in [t_arrival, t_arrival + window]."""
    t, p = np.asarray(t), np.asarray(p)
    m = (t >= t_arrival) & (t <= t_arrival + window)
    if not m.any():
        return float("nan"), float("nan")
    k = int(np.argmax(np.where(m, p, -np.inf)))
    return float(p[k]), float(t[k])


def gate_dambreak_history(sim, H: float, x_gate: float, t_end: float, front_every: int = 10, check=None):
    """Step a gate-released dam break (``sim``) to ``t_end`` [s]: the front (x − x_gate) / H
    against t* = t √(g/H) every ``front_every`` steps, and every probe at every step. Returns
    (t*, x/H, probe t*, {name: p [Pa]})."""
    from ..probes import Probes

    case = sim.case
    g = float(np.sqrt(sum(x * x for x in sim.params.gravity)))
    scale = np.sqrt(g / H)
    probes = Probes(case, sim.params.consts.n0)
    floor = case.tank["inner_min"][case.dim - 1]
    T, X, TP, P = [], [], [], []

    def sample(front: bool):
        TP.append(sim.time * scale)
        P.append(probes.sample_on(sim.backend, sim.state))  # on the device: no download every step
        if front:
            p = sim.fetch()
            T.append(sim.time * scale)
            X.append((surge_front(p, case.dim, floor, case.l0) - x_gate) / H)

    sample(True)
    while sim.time < t_end - 0.5 * sim.params.dt:
        st = sim.step()
        if check is not None:
            check(st)
        sample(sim.step_count % front_every == 0)
    P = np.array(P)
    return np.array(T), np.array(X), np.array(TP), {n: P[:, k] for k, n in enumerate(probes.names)}
