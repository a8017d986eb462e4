"""Probes: pressure at points and water level at gauges, sampled from the particles on the host.

* Pressure probe: the kernel-weighted mean (docs/method.md eq. 3 kernel, radius ``radius`` l0, default
  2.1 l0) of the pressures of fluid and wall particles around the point; 0 when none is near.
* Level gauge: the highest fluid particle within a horizontal radius (default 1 l0) of the gauge,
  plus l0/2 (a particle stands for the cell around it); isolated spray (n < n0/2) is ignored;
  the tank floor when the gauge is dry.
"""

from __future__ import annotations

import numpy as np

from .config import tank_floor
from .particles import FLUID, WALL, ParticleSet


class Probes:
    def __init__(self, case, n0: float):
        self.dim, self.l0, self.n0 = case.dim, case.l0, n0
        self.floor = tank_floor(case)
        self.pressure = [(pr["name"], np.array(pr["position"] + [0.0] * (3 - case.dim)), pr["radius"] * case.l0)
                         for pr in case.pressure_probe]
        self.levels = [(g["name"], np.array(g["position"], dtype=float), g["radius"] * case.l0)
                       for g in case.level_gauge]

    @property
    def names(self) -> list[str]:
        return [n for n, _, _ in self.pressure] + [n for n, _, _ in self.levels]

    def sample(self, p: ParticleSet) -> list[float]:
        out = []
        solid_or_fluid = (p.ptype == FLUID) | (p.ptype == WALL)
        for _, x, re in self.pressure:
            d = np.sqrt(((p.pos - x[:, None]) ** 2).sum(axis=0))
            m = solid_or_fluid & (d < re)
            w = re / (0.85 * d[m] + 0.15 * re) - 1.0
            out.append(float((w * p.pressure[m]).sum() / w.sum()) if m.any() else 0.0)
        out += list(self.levels_at(p, [x for _, x, _ in self.levels], [r for _, _, r in self.levels]))
        return out

    def levels_at(self, p: ParticleSet, points, radii, dry=None) -> np.ndarray:
        """Water level (top fluid particle + l0/2) at horizontal points; ``dry`` (default: the
        tank floor) where no fluid is within the radius."""
        up = self.dim - 1
        fluid = (p.ptype == FLUID) & (p.number_density >= 0.5 * self.n0)
        pos = p.pos[:, fluid]
        out = np.empty(len(points))
        for k, (x, rad) in enumerate(zip(points, radii)):
            d2 = ((pos[:up] - np.asarray(x)[:up, None]) ** 2).sum(axis=0)
            m = d2 < rad * rad
            out[k] = pos[up, m].max() + 0.5 * self.l0 if m.any() else (self.floor if dry is None else dry)
        return out


class CentrelineProfiles:
    """Free-surface elevation along the bend channel's centreline at the case's profile times
    (stations every bend.profile_step, search radius max(l0, step/2)); NaN where dry."""

    def __init__(self, case, probes: Probes):
        from .geometry import bend_centreline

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
