"""Probes: pressure at points and water level at gauges (docs/method.md eqs. 42, 43), sampled
where the particles live (``Probes.sample_on``: the backend's pass, on the CPU's cores or the GPU)
or from particles on the host (``Probes.sample``).

* Pressure probe: the kernel-weighted mean (docs/method.md eq. 3 kernel, radius ``radius`` l0, default
  2.1 l0) of the pressures of fluid and wall particles around the point; 0 when none is near.
* Level gauge: the highest fluid particle within a horizontal radius (default 1 l0) of the gauge,
  plus l0/2 (a particle stands for the cell around it); isolated spray (n < n0/2) is ignored;
  the tank floor when the gauge is dry.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .config import tank_floor
from .operators import gauge_height, probe_weight
from .particles import ParticleSet

NBLOCKS = 64  # fixed reduction blocks: the same sums for any number of threads


@njit(parallel=True, cache=True)
def probe_sums(pos, ptype, pressure, points, radii):
    """(Σ W, Σ W P) of each pressure probe (docs/method.md eq. 42) in one pass over the particles,
    blocked so that the sums do not depend on the thread count (the CPU's; CUDA:
    ``backend_cuda.k_probe_sums``, the same :func:`operators.probe_weight`)."""
    n, m = ptype.shape[0], points.shape[1]
    sw = np.zeros((NBLOCKS, m))
    swp = np.zeros((NBLOCKS, m))
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        for i in range(blk * size, min(n, (blk + 1) * size)):
            for k in range(m):
                w = probe_weight(pos, ptype, i, points[0, k], points[1, k], points[2, k], radii[k])
                if w > 0.0:
                    sw[blk, k] += w
                    swp[blk, k] += w * pressure[i]
    return sw.sum(axis=0), swp.sum(axis=0)


@njit(parallel=True, cache=True)
def gauge_tops(pos, ptype, ndens, points, radii, up, n_min):
    """The highest fluid particle (n >= n_min) within each gauge's horizontal radius
    (docs/method.md eq. 43, before its + l0/2), -inf where none is; the CPU's (CUDA:
    ``backend_cuda.k_gauge_tops``, the same :func:`operators.gauge_height`)."""
    n, m = ptype.shape[0], radii.shape[0]
    top = np.full((NBLOCKS, m), -np.inf)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        for i in range(blk * size, min(n, (blk + 1) * size)):
            for k in range(m):
                h = gauge_height(pos, ptype, ndens, i, points[0, k], points[1, k], radii[k], up, n_min)
                if h > top[blk, k]:
                    top[blk, k] = h
    out = np.full(m, -np.inf)
    for k in range(m):
        for blk in range(NBLOCKS):
            out[k] = max(out[k], top[blk, k])
    return out


class Probes:
    def __init__(self, case, n0: float):
        self.dim, self.l0, self.n0 = case.dim, case.l0, n0
        self.floor = tank_floor(case)
        self.pressure = [(pr["name"], np.array(pr["position"] + [0.0] * (3 - case.dim)), pr["radius"] * case.l0)
                         for pr in case.pressure_probe]
        self.levels = [(g["name"], np.array(g["position"], dtype=float), g["radius"] * case.l0)
                       for g in case.level_gauge]
        # the probes' points (3, M) and radii, for the one pass of _probe_sums
        self._points = np.ascontiguousarray(np.stack([x for _, x, _ in self.pressure], axis=1)) if self.pressure \
            else np.zeros((3, 0))
        self._radii = np.array([re for _, _, re in self.pressure], dtype=float)
        gp = np.zeros((2, len(self.levels)))  # the gauges' horizontal points (x, y; y unused in 2D)
        for k, (_, x, _) in enumerate(self.levels):
            gp[:len(x), k] = x[:2]
        self._gauge_points = gp
        self._gauge_radii = np.array([r for _, _, r in self.levels], dtype=float)

    @property
    def names(self) -> list[str]:
        return [n for n, _, _ in self.pressure] + [n for n, _, _ in self.levels]

    def sample(self, p: ParticleSet) -> list[float]:
        """The probes' and gauges' values (eqs. 42, 43) from particles on the host."""
        sw, swp = probe_sums(p.pos, p.ptype, p.pressure, self._points, self._radii)
        tops = gauge_tops(p.pos, p.ptype, p.number_density, self._gauge_points, self._gauge_radii, self.dim - 1,
                          0.5 * self.n0)
        return self._values(sw, swp, tops)

    def sample_on(self, backend, state) -> list[float]:
        """The same values computed where the particles live (``backend.probe_sums``,
        ``backend.gauge_tops``): on CUDA nothing but the sums comes to the host."""
        sw, swp = backend.probe_sums(state, self._points, self._radii) if self.pressure else ((), ())
        tops = backend.gauge_tops(state, self._gauge_points, self._gauge_radii, self.dim - 1, 0.5 * self.n0) \
            if self.levels else ()
        return self._values(sw, swp, tops)

    def _values(self, sw, swp, tops, dry=None) -> list[float]:
        """Eq. (42) from the sums (0 where no particle counts), then eq. (43) from the tops
        (``dry``, default the tank floor, where none is)."""
        dry = float(self.floor) if dry is None else dry
        return ([float(b / a) if a > 0.0 else 0.0 for a, b in zip(sw, swp)]
                + [float(t) + 0.5 * self.l0 if np.isfinite(t) else dry for t in tops])

    def noise_summary(self, rows: list, window: float) -> dict:
        """docs/method.md eq. (36) for each pressure probe of the rows written so far (time first),
        from the time it is wet (:func:`mpsflow.signals.wet_from`) to the end; with the sampling
        interval, which should be dt for the measure to mean what it says."""
        from .signals import pressure_noise, wet_from

        out = {}
        if len(rows) < 3:
            return out
        a = np.asarray(rows, dtype=float)
        t = a[:, 0]
        for k, (name, _, _) in enumerate(self.pressure):
            p = a[:, 1 + k]
            t0 = wet_from(t, p, window)
            res = pressure_noise(t, p, window, t0) if t0 is not None else {"noise": None, "level": None}
            out[name] = {"noise": _finite(res["noise"]), "level_pa": _finite(res["level"]), "wet_from_s": t0}
        return {"window_s": window, "sample_interval_s": float(np.median(np.diff(t))), "probes": out}

    def levels_at(self, p: ParticleSet, points, radii, dry=None) -> np.ndarray:
        """Water level (eq. 43: top fluid particle + l0/2) at horizontal points; ``dry`` (default:
        the tank floor) where no fluid is within the radius."""
        gp = np.zeros((2, len(points)))
        for k, x in enumerate(points):
            gp[:self.dim - 1, k] = np.asarray(x, dtype=float)[:self.dim - 1]
        tops = gauge_tops(p.pos, p.ptype, p.number_density, gp, np.asarray(radii, dtype=float), self.dim - 1,
                          0.5 * self.n0)
        return np.array(self._values((), (), tops, dry), dtype=float)


def _finite(x):
    return None if x is None or not np.isfinite(x) else float(x)


class CentrelineProfiles:
    """Free-surface elevation along the bend channel's centreline at the case's profile times
    (stations every bend.profile_step, search radius max(l0, step/2)); NaN where dry."""

    def __init__(self, case, probes: Probes):
        from .bend import bend_centreline

        b = case.bend
        self.s, self.xy = bend_centreline(b, b["profile_step"])
        self.times = sorted(b["profile_times"])
        self.radius = max(case.l0, 0.5 * b["profile_step"])
        self.probes = probes
        self.columns: dict[float, np.ndarray] = {}

    def due(self, t: float, dt: float) -> list[float]:
        return [tp for tp in self.times if tp not in self.columns and t >= tp - 0.5 * dt]

    def sample(self, p: ParticleSet, tp: float) -> None:
        pts = [np.array([x, y]) for x, y in self.xy.T]
        self.columns[tp] = self.probes.levels_at(p, pts, [self.radius] * len(pts), dry=np.nan)

    def csv(self) -> str:
        names = ["s", "x", "y"] + [f"h_t{tp:g}" for tp in self.times if tp in self.columns]
        cols = [self.s, self.xy[0], self.xy[1]] + [self.columns[tp] for tp in self.times if tp in self.columns]
        rows = [",".join(f"{v:.6g}" for v in r) for r in zip(*cols)]
        return "# free-surface elevation z [m] above the reservoir floor along the channel centreline; s = distance from the reservoir back wall\n" + ",".join(names) + "\n" + "\n".join(rows) + "\n"
