"""Measurements of validation runs: the surge front, errors against reference data."""

from __future__ import annotations

import numpy as np

from .particles import FLUID, ParticleSet
from .refdata import load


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


def dambreak_front_history(sim, column_width: float, t_nd_end: float, every: int = 10):
    """Step ``sim`` to T = t sqrt(2g/a) = t_nd_end, sampling the front: returns (T, Z)."""
    g = float(np.sqrt(sum(x * x for x in sim.params.gravity)))
    scale = np.sqrt(2.0 * g / column_width)
    floor = sim.case.tank["inner_min"][sim.case.dim - 1]
    T, Z = [0.0], [surge_front(sim.fetch(), sim.case.dim, floor, sim.case.l0) / column_width]
    while sim.time * scale < t_nd_end:
        sim.step()
        if sim.step_count % every == 0:
            T.append(sim.time * scale)
            Z.append(surge_front(sim.fetch(), sim.case.dim, floor, sim.case.l0) / column_width)
    return np.array(T), np.array(Z)
