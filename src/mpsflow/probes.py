"""Probes: pressure at points and water level at gauges, sampled from the particles on the host.

* Pressure probe: the kernel-weighted mean (SPEC eq. 3 kernel, radius ``radius`` l0, default
  2.1 l0) of the pressures of fluid and wall particles around the point; 0 when none is near.
* Level gauge: the highest fluid particle within a horizontal radius (default 1 l0) of the gauge,
  plus l0/2 (a particle stands for the cell around it); isolated spray (n < n0/2) is ignored;
  the tank floor when the gauge is dry.
"""

from __future__ import annotations

import numpy as np

from .particles import FLUID, WALL, ParticleSet


class Probes:
    def __init__(self, case, n0: float):
        self.dim, self.l0, self.n0 = case.dim, case.l0, n0
        self.floor = case.tank["inner_min"][case.dim - 1]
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
        up = self.dim - 1
        fluid = (p.ptype == FLUID) & (p.number_density >= 0.5 * self.n0)
        for _, x, rad in self.levels:
            d2 = ((p.pos[:up] - x[:up, None]) ** 2).sum(axis=0)
            m = fluid & (d2 < rad * rad)
            out.append(float(p.pos[up, m].max() + 0.5 * self.l0) if m.any() else self.floor)
        return out
