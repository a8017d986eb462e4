"""The pressure models of docs/method.md §7, each alone and bundled, against the paper's scheme
(the noise study): pressure noise (eq. 36), Lobovský's first-impact peaks and front, the still tank.

    python tools/pressure_remedies.py [--jobs 2] [--only lobovsky,still] [--variants paper,hl] [--rerun]

Tasks: lobovsky (H = 0.3 m, H/60: noise, peaks, front), push (the push target at 8 ms), front_h300_15 / front_h300_30 /
front_h600_60 (the front at the lobovsky check's other spacings), noise_h300_30 / noise_h300_90
(lobovsky's noise at H/30 and H/90), dambreak_3d, bend (A1, B1, C1 to 4 s), bend_8s (the same to 8 s: C1 wet), still,
still_square, stability_a60 / stability_a90 (the 2D dam break to T = 8 with dt ∝ l0), ensemble-0.003 …
ensemble+0.003 (lobovsky's run with the gate ±0.1–0.3 % faster: the table *Ensemble*).

Each (task, variant) run is stored in runs/pressure_remedies/ (a finished one is reused; delete
it, or pass --rerun, to rerun; a fresh checkout's folder is seeded from docs/notes/pressure/remedies.json) and the tables are written to docs/notes/pressure/remedies.md and remedies.json. Runs go
in parallel, one thread each. Nothing here is timed: the cost of the models is
benchmarks/pressure_models.py's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "pressure_remedies"
DOC = ROOT / "docs" / "notes" / "pressure"

VARIANTS = {
    "paper": [],
    "hs": ['method.divergence="hs"'],
    "ecs": ['method.source="ecs"'],
    "hs+ecs": ['method.divergence="hs"', 'method.source="ecs"'],
    "hl": ['method.laplacian="hl"'],
    "gc": ['method.pressure_gradient="corrected"'],
    "hs+ecs+hl+gc": ['method.divergence="hs"', 'method.source="ecs"', 'method.laplacian="hl"',
                     'method.pressure_gradient="corrected"'],
    "shift": ['method.shifting="fickian"'],
    "hs+shift": ['method.divergence="hs"', 'method.shifting="fickian"'],
    "shift6": ['method.shifting="fickian"', "method.shifting_coefficient=6.0"],
    "minimum": ['method.pressure_gradient="minimum"'],
    "gc+shift": ['method.pressure_gradient="corrected"', 'method.shifting="fickian"'],
    "hs+gc+shift": ['method.divergence="hs"', 'method.pressure_gradient="corrected"', 'method.shifting="fickian"'],
    "hs+ecs+hl+gc+shift": ['method.divergence="hs"', 'method.source="ecs"', 'method.laplacian="hl"',
                           'method.pressure_gradient="corrected"', 'method.shifting="fickian"'],
    "ds": ["method.dynamic_stabilisation=true"],
    "difference+ds": ['method.pressure_gradient="difference"', "method.dynamic_stabilisation=true"],
    "difference+ds0.9": ['method.pressure_gradient="difference"', "method.dynamic_stabilisation=true",
                         "method.ds_distance=0.9"],
    "difference+ds0.95": ['method.pressure_gradient="difference"', "method.dynamic_stabilisation=true",
                          "method.ds_distance=0.95"],
    "difference+ds0.95+shift": ['method.pressure_gradient="difference"', "method.dynamic_stabilisation=true",
                                "method.ds_distance=0.95", 'method.shifting="fickian"'],
    "gc+ds0.9": ['method.pressure_gradient="corrected"', "method.dynamic_stabilisation=true", "method.ds_distance=0.9"],
    "difference": ['method.pressure_gradient="difference"'],
    "memory0.8": ["method.repulsion_memory=0.8"],
    "memory0.8+shift": ["method.repulsion_memory=0.8", 'method.shifting="fickian"'],
    "cdiv": ['method.divergence="corrected"'],
    "cdiv+g0.003": ['method.divergence="corrected"', "method.gamma=0.003"],
    "cdiv+g0": ['method.divergence="corrected"', "method.gamma=0.0"],
    "cwall": ['method.divergence="corrected_walls"'],
    "cwall+g0": ['method.divergence="corrected_walls"', "method.gamma=0.0"],
    "call": ['method.divergence="corrected_all"'],
    "call+g0": ['method.divergence="corrected_all"', "method.gamma=0.0"],
    "cwall+ecs": ['method.divergence="corrected_walls"', 'method.source="ecs"'],
    "call+ecs": ['method.divergence="corrected_all"', 'method.source="ecs"'],
    "cdiv+ecs": ['method.divergence="corrected"', 'method.source="ecs"'],
    "mb": ['method.source="mixed_bulk"'],
    "cwall+mb": ['method.divergence="corrected_walls"', 'method.source="mixed_bulk"'],
    "call+mb": ['method.divergence="corrected_all"', 'method.source="mixed_bulk"'],
    "cdiv+mb": ['method.divergence="corrected"', 'method.source="mixed_bulk"'],
    "wn": ['method.divergence="wall_normal"'],
    "wn+mb": ['method.divergence="wall_normal"', 'method.source="mixed_bulk"'],
    "wnc": ['method.divergence="wall_normal_corrected"'],
    "wnc+mb": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk"'],
    "wnc+mb+ds": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk"',
                  "method.dynamic_stabilisation=true"],
    "wnc+mb+memory0.8": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk"',
                         "method.repulsion_memory=0.8"],
    "wnc+mbs": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"'],
    "wnc+mbs+memory0.8": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"',
                          "method.repulsion_memory=0.8"],
    "c20": ["method.sound_speed=20.0"],
    "c40": ["method.sound_speed=40.0"],
    "c80": ["method.sound_speed=80.0"],
    "c160": ["method.sound_speed=160.0"],
    "c320": ["method.sound_speed=320.0"],
    "memory0.8+c40": ["method.repulsion_memory=0.8", "method.sound_speed=40.0"],
    "c40+hl": ["method.sound_speed=40.0", 'method.laplacian="hl"'],
    "c40+gc": ["method.sound_speed=40.0", 'method.pressure_gradient="corrected"'],
    "c40+hs+ecs+hl+gc": ["method.sound_speed=40.0", 'method.divergence="hs"', 'method.source="ecs"',
                         'method.laplacian="hl"', 'method.pressure_gradient="corrected"'],
    "c40+difference+ds0.95": ["method.sound_speed=40.0", 'method.pressure_gradient="difference"',
                              "method.dynamic_stabilisation=true", "method.ds_distance=0.95"],
    "c20+shift": ["method.sound_speed=20.0", 'method.shifting="fickian"'],
    "c40+shift": ["method.sound_speed=40.0", 'method.shifting="fickian"'],
    "c80+shift": ["method.sound_speed=80.0", 'method.shifting="fickian"'],
    "wnc+mbs+c40": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"',
                    "method.sound_speed=40.0"],
    "wnc+mbs+memory0.8+c40": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"',
                              "method.repulsion_memory=0.8", "method.sound_speed=40.0"],
    **{f"c{c}+bv{b}": [f"method.sound_speed={c}.0", f"method.bulk_viscosity={b}"]
       for c in (20, 40, 80) for b in ("0.1", "0.3", "1", "3")},
    "c20+bv0.3+proj": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.initial_pressure="projected"'],
    "c20+hs": ["method.sound_speed=20.0", 'method.divergence="hs"'],
    "c20+bv0.3+hs": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.divergence="hs"'],
    "c20+bv1+hs": ["method.sound_speed=20.0", "method.bulk_viscosity=1", 'method.divergence="hs"'],
    "mirror": ['method.free_surface="mirror"'],
    "c20+mirror": ["method.sound_speed=20.0", 'method.free_surface="mirror"'],
    "c40+mirror": ["method.sound_speed=40.0", 'method.free_surface="mirror"'],
    "dry": ['method.dry_walls="insulated"'],
    "hs+dry": ['method.divergence="hs"', 'method.dry_walls="insulated"'],
    "c20+bv0.3+dry": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.dry_walls="insulated"'],
    "c20+bv0.3+proj+dry": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.initial_pressure="projected"',
                           'method.dry_walls="insulated"'],
    "c20+bv0.3+hs+dry": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.divergence="hs"',
                         'method.dry_walls="insulated"'],
    "c20+bv0.3+g0": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.0"],
    "c20+bv0.3+g0.003": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003"],
    "c20+bv0.3+g0.001": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.001"],
    "c20+bv0.3+g0.003+dry": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003",
                             'method.dry_walls="insulated"'],
    "c20+bv0.3+g0.003+hs+dry": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003",
                                'method.divergence="hs"', 'method.dry_walls="insulated"'],
    "c20+bv0.3+g0.003+hs+dry+mirror": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003",
                                       'method.divergence="hs"', 'method.dry_walls="insulated"',
                                       'method.free_surface="mirror"'],
    # the same bundle at half and twice the sound speed, ν_b with c² (the same β = ν_b / (c² dt) of eq. 52)
    "c10+bv0.075+g0.003+hs+dry": ["method.sound_speed=10.0", "method.bulk_viscosity=0.075", "method.gamma=0.003",
                                  'method.divergence="hs"', 'method.dry_walls="insulated"'],
    "c40+bv1.2+g0.003+hs+dry": ["method.sound_speed=40.0", "method.bulk_viscosity=1.2", "method.gamma=0.003",
                                'method.divergence="hs"', 'method.dry_walls="insulated"'],
    # the quietest bundle with the divergence that cures the push (eq. 49), with eq. (50)'s source or without it
    "c20+bv0.3+g0.003+wnc": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003",
                             'method.divergence="wall_normal_corrected"'],
    "c20+bv0.3+g0.003+wnc+mbs": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003",
                                 'method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"'],
    "c20+bv0.3+wnc+mbs": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3",
                          'method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"'],
    "c20+bv0.3+g0.003+wn": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.gamma=0.003",
                            'method.divergence="wall_normal"'],
    "c20+bv0.3+shift": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.shifting="fickian"'],
    "c20+bv0.3+mirror": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", 'method.free_surface="mirror"'],
    "c20+bv0.3-nocollision": ["method.sound_speed=20.0", "method.bulk_viscosity=0.3", "method.collision=false"],
    "paper-noclip": ["method.clip_negative_pressure=false"],
    "paper-nocollision": ["method.collision=false"],
}
#: Every variant above is the paper's scheme with its keys on top; 'loads' is the default scheme as shipped.
VARIANTS = {k: ['method.scheme="paper"', *v] for k, v in VARIANTS.items()}
VARIANTS["loads"] = ['method.scheme="loads"']
#: Variants of the default scheme's constants (docs/method.md eq. 55: (K_C, K_B)), set in the worker.
SOUND_VARIANTS = {"loads-kb3": (12.0, 3.0), "loads-kb10": (12.0, 10.0), "loads-kb1": (12.0, 1.0),
                  "loads-kb3+ds": (12.0, 3.0)}
VARIANTS.update({v: ['method.scheme="loads"'] for v in SOUND_VARIANTS})
VARIANTS["loads-kb3+ds"] = ['method.scheme="loads"', "method.dynamic_stabilisation=true"]
WINDOW = 0.01  # [s] the noise measure's moving mean (10 ms at lab scale)
LOBOVSKY_DIVISIONS = 60  # l0 = H/60, the quick report's spacing
T_STAR_END = 7.0
FRONT_T_STAR_END = 4.0  # the fronts' tasks: past the end wall at both depths (t* ≈ 2.4 at 0.3 m)


def lobovsky_case(variant: str, depth_mm: int, divisions: int, extra: tuple = ()):
    """``cases/lobovsky_h<depth_mm>_2d.toml`` at l0 = H/divisions (dt ∝ l0), its gate 3 l0 thick,
    with the variant's method keys (and ``extra`` overrides after them)."""
    from mpsflow.config import load_case
    from mpsflow.validation.checks.lobovsky import X_GATE

    l0 = depth_mm / 1000.0 / divisions
    path = ROOT / "cases" / f"lobovsky_h{depth_mm}_2d.toml"
    top = load_case(path).obstacle[0]["max"][1]
    return load_case(path, spacing=l0, overrides=[f"obstacle.0.max=[{X_GATE + 3 * l0!r}, {top!r}]", *VARIANTS[variant],
                                                  *extra])


def _arrival(T, X, H: float, l0: float) -> float:
    """The t* at which the front (x/H against t*) reaches the end wall, half a spacing off it."""
    from mpsflow.validation.checks.lobovsky import END_WALL, X_GATE

    return float(np.interp((END_WALL - X_GATE) / H - 0.5 * l0 / H, X, T))


def _lobovsky(variant: str, depth_mm: int = 300, divisions: int = LOBOVSKY_DIVISIONS, sensors: bool | None = None,
              threads: int = 1, gate_speed: float = 1.0) -> dict:
    """Lobovský's dam break at H = depth_mm, l0 = H/divisions; with ``sensors`` (default: H = 0.3 m
    at H/60) to t* = T_STAR_END, the sensors' peaks against the 100-run band and their noise, else
    to FRONT_T_STAR_END for the front alone. ``threads`` > 1 (NUMBA_NUM_THREADS at least that): the
    same run with its sums in another order, the chaotic flow's run-to-run scatter. ``gate_speed``:
    the gate lifted that many times as fast (to the same height), an ensemble member."""
    from mpsflow.runner import check_stability, make_simulation
    from mpsflow.signals import pressure_noise
    from mpsflow.validation.analysis import (first_impact_peak, front_error_from, gate_dambreak_history,
                                             lobovsky_front, lobovsky_peaks)
    from mpsflow.validation.checks.lobovsky import FRONT_FROM, IMPACT_WINDOW, SENSORS, X_GATE

    if threads != 1:
        import numba

        numba.set_num_threads(threads)
    H = depth_mm / 1000.0
    l0 = H / divisions
    case = lobovsky_case(variant, depth_mm, divisions)
    if gate_speed != 1.0:
        gate = case.obstacle[0]
        case = lobovsky_case(variant, depth_mm, divisions,
                             (f"obstacle.0.velocity=[0.0, {gate['velocity'][1] * gate_speed!r}]",
                              f"obstacle.0.stop_time={gate['stop_time'] / gate_speed!r}"))
    sim = make_simulation(case, "cpu", "float64")
    out = {"l0": l0, "dt": case.time["dt"], "status": "done", "gate_speed": gate_speed}
    if sensors is None:
        sensors = (depth_mm, divisions) == (300, LOBOVSKY_DIVISIONS)
    t_end = (T_STAR_END if sensors else FRONT_T_STAR_END) * math.sqrt(H / 9.81)
    try:
        T, X, TP, P = gate_dambreak_history(sim, H, X_GATE, t_end, check=lambda st: check_stability(sim, st))
    except Exception as e:  # an unstable variant is a result
        return {**out, "status": f"unstable at t = {sim.time:.4g} s: {e}"}
    tr, xr = lobovsky_front(H)
    out["front_rms"] = front_error_from(T, X, tr, xr, FRONT_FROM)
    if not sensors:
        return out  # the fronts' task: no band to compare with at 0.6 m, the sensors at H/60
    tag = (("" if divisions == LOBOVSKY_DIVISIONS else f"h{divisions}_") + ("" if threads == 1 else f"t{threads}_")
           + ("" if gate_speed == 1.0 else f"gate{gate_speed:g}_"))
    np.savez_compressed(RUNS / f"lobovsky_{tag}{variant.replace('+', '_')}.npz", T=T, X=X, TP=TP, **P)
    t_arr = _arrival(T, X, H, l0)
    out["t_star_arrival"] = t_arr
    scale = math.sqrt(9.81 / H)
    band = lobovsky_peaks()
    out["sensors"] = {}
    for z, name in SENSORS.items():
        peak, tp = first_impact_peak(TP, P[name], t_arr, IMPACT_WINDOW)
        lo, med, hi = band[z]
        nz = pressure_noise(TP / scale, P[name], WINDOW, t0=t_arr / scale)
        out["sensors"][name] = {"peak_pa": peak, "band": [lo, med, hi], "in_band": bool(lo <= peak <= hi),
                                "band_position": (peak - lo) / (hi - lo), "noise": nz["noise"],
                                "level_pa": nz["level"], **_alternation(TP / scale, P[name], t_arr / scale),
                                **_after_impact(TP / scale, P[name], t_arr / scale)}
    return out


#: The ensemble's members beside the ``lobovsky`` task's run: the gate lifted this much faster
#: (relative; the same height), far inside what the experiment's gate varies by, so that each
#: member's chaotic impact differs while its physics is the same (the ``ensemble…`` tasks).
ENSEMBLE = (-0.003, -0.002, -0.001, 0.001, 0.002, 0.003)

#: The probe radii of the ``radius`` task (l0): the probes' definition, then wider ones.
RADII = (2.1, 3.0, 4.2, 6.0)
#: The frequency bands [Hz] of the ``radius`` task's spectrum of p − p̄.
BANDS = ((0.0, 100.0), (100.0, 200.0), (200.0, 400.0), (400.0, float("inf")))


def _radius(variant: str, divisions: int = 30) -> dict:
    """What the noise is made of: Lobovský H = 0.3 m at l0 = H/divisions sampled every step with
    pressure probes of each radius in RADII at 30 and 80 mm; per probe the noise (36) from the end
    of the first impact, and for the 2.1 l0 ones the share of p − p̄'s power (Hann window) in each
    band of BANDS. A noise that wider probes do not take out is coherent over the wall, not the
    particles' scatter; where its power lies tells what rings."""
    from mpsflow.runner import check_stability, make_simulation
    from mpsflow.signals import moving_mean, pressure_noise
    from mpsflow.validation.analysis import gate_dambreak_history
    from mpsflow.validation.checks.lobovsky import END_WALL, IMPACT_WINDOW, X_GATE

    H = 0.3
    case = lobovsky_case(variant, 300, divisions)
    case.pressure_probe = [{"name": f"z{z}_r{r:g}", "position": [END_WALL, z / 1000.0], "radius": r}
                           for z in (30, 80) for r in RADII]
    sim = make_simulation(case, "cpu", "float64")
    out = {"l0": case.l0, "dt": case.time["dt"], "status": "done"}
    scale = math.sqrt(9.81 / H)
    try:
        T, X, TP, P = gate_dambreak_history(sim, H, X_GATE, T_STAR_END / scale, check=lambda st: check_stability(sim, st))
    except Exception as e:
        return {**out, "status": f"unstable at t = {sim.time:.4g} s: {e}"}
    t0 = (_arrival(T, X, H, case.l0) + IMPACT_WINDOW) / scale
    t = TP / scale
    out["probes"] = {}
    for name, p in P.items():
        res = {"noise_after_impact": pressure_noise(t, p, WINDOW, t0=t0)["noise"]}
        if name.endswith("_r2.1"):
            mean = moving_mean(t, p, WINDOW)
            keep = np.isfinite(mean) & (t >= t0)
            r = (p - mean)[keep]
            f = np.fft.rfftfreq(r.size, case.time["dt"])
            power = np.abs(np.fft.rfft(r * np.hanning(r.size))) ** 2
            res["band_share"] = [float(power[(f >= lo) & (f < hi)].sum() / power.sum()) for lo, hi in BANDS]
        out["probes"][name] = res
    return out


#: The still tank as shipped (close-packed, P = 0 beyond the surface) and as the stability
#: target asks: the square lattice with the paper's surface condition.
STILL = {"still": [], "still_square": ['case.fluid_lattice="square"', 'method.free_surface="particles"']}


DAMBREAK_3D_SPACING = 0.02  # [m]: coarse, a few minutes a run
#: the noise target judges the 3D end-wall probe after the first impact: from the wetting plus this many
#: t* = t √(g/H) (the lobovsky check's IMPACT_WINDOW), the impact itself left out.
DAMBREAK_3D_IMPACT = 1.0


def _probe_series(case, names, t_end: float):
    """Run ``case`` (CPU, float64) to ``t_end`` with the named probes sampled every step, t = 0
    included. Returns (out, t, p): ``out`` the run's l0, dt, particles and status ('done' or
    'unstable at …', then t and p are None), p of shape (samples, len(names)) [Pa]."""
    from mpsflow.probes import Probes
    from mpsflow.runner import check_stability, make_simulation

    sim = make_simulation(case, "cpu", "float64")
    probes = Probes(case, sim.params.consts.n0)
    ks = [probes.names.index(n) for n in names]
    out = {"l0": case.l0, "dt": case.time["dt"], "particles": int(sim.particles.n), "status": "done"}
    t, p = [0.0], [np.asarray(probes.sample_on(sim.backend, sim.state))[ks]]
    try:
        while sim.time < t_end - 0.5 * sim.params.dt:
            check_stability(sim, sim.step())
            t.append(sim.time)
            p.append(np.asarray(probes.sample_on(sim.backend, sim.state))[ks])
    except Exception as e:
        return {**out, "status": f"unstable at t = {sim.time:.4g} s: {e}"}, None, None
    return out, np.array(t), np.array(p)


def _dambreak_3d(variant: str, spacing: float | None = None, span: float | None = None) -> dict:
    """cases/dambreak_3d.toml at a coarse spacing to t = 1 s, the end-wall probe every step: its noise
    from the time it is wet (p̄ first above a tenth of its largest value), the impact included, and
    after the first impact (from 1 t* later: the noise target), and its largest value."""
    from mpsflow.config import load_case
    from mpsflow.signals import pressure_noise, wet_from

    spacing = spacing or DAMBREAK_3D_SPACING
    case = load_case(ROOT / "cases" / "dambreak_3d.toml", spacing=spacing, overrides=VARIANTS[variant])
    out, t, p = _probe_series(case, ("p_end_wall",), 1.0)
    if p is None:
        return out
    p = p[:, 0]
    tag = "" if spacing == DAMBREAK_3D_SPACING else f"{spacing * 1000:g}mm_"
    np.savez_compressed(RUNS / f"dambreak_3d_{tag}{variant.replace('+', '_')}.npz", t=t, p=p)
    t0 = wet_from(t, p, WINDOW)
    nz = pressure_noise(t, p, WINDOW, t0=t0)
    up = case.dim - 1
    H = case.fluid[0]["max"][up] - case.fluid[0]["min"][up]  # the column's height
    t1 = t0 + DAMBREAK_3D_IMPACT * math.sqrt(H / 9.81)  # the first impact's end (as Lobovský's)
    after = pressure_noise(t, p, WINDOW, t0=t1, t1=None if span is None else t1 + span)
    return {**out, "wet_from_s": t0, "noise": nz["noise"], "level_pa": nz["level"], "peak_pa": float(p.max()),
            "impact_end_s": t1, "noise_after_impact": after["noise"], "level_after_impact_pa": after["level"],
            **_alternation(t, p, t0)}


BEND_SPACING = 0.058  # the quick report's bend spacing (0.58 m deep)
BEND_END = 4.0  # [s] the quick report's end time: past the bend wall's first wetting
BEND_END_LONG = 8.0  # [s] task bend_8s: past C1's largest pressure (7.4 s, docs/bend/README.md), so C1 is wet too
BEND_PROBES = ("A1", "B1", "C1")  # the noise study: the bend's A1/B1/C1 while wet


def _bend(variant: str, end: float = BEND_END, task: str = "bend") -> dict:
    """cases/bend/h058.toml at the quick report's spacing to ``end`` [s], the probes every step: A1, B1
    and C1's noise from the time each is wet (p̄ first above a tenth of its largest value), and that time."""
    from mpsflow.config import load_case
    from mpsflow.signals import pressure_noise, wet_from

    case = load_case(ROOT / "cases" / "bend" / "h058.toml", spacing=BEND_SPACING, overrides=VARIANTS[variant])
    out, t, p = _probe_series(case, BEND_PROBES, end)
    if p is None:
        return out
    np.savez_compressed(RUNS / f"{task}_{variant.replace('+', '_')}.npz", t=t,
                        **{n: p[:, j] for j, n in enumerate(BEND_PROBES)})
    for j, n in enumerate(BEND_PROBES):
        t0 = wet_from(t, p[:, j], WINDOW)
        if t0 is None:
            out[n] = {"wet_from_s": None}
            continue
        nz = pressure_noise(t, p[:, j], WINDOW, t0=t0)
        out[n] = {"wet_from_s": t0, "noise": nz["noise"], "level_pa": nz["level"], **_alternation(t, p[:, j], t0)}
    return out


def _alternation(t, p, t0) -> dict:
    """How the noise looks after t0: the lag-1 autocorrelation of p − p̄ (−1: p alternates step to
    step) and the fraction of samples that are exactly 0 (every particle near the probe at P = 0:
    clipped or free surface)."""
    from mpsflow.signals import moving_mean

    m = (t >= t0) & np.isfinite(moving_mean(t, p, WINDOW))
    x = (p - moving_mean(t, p, WINDOW))[m]
    ac = float(np.corrcoef(x[:-1], x[1:])[0, 1]) if x.size > 3 and x.std() > 0 else float("nan")
    return {"lag1_autocorrelation": ac, "zero_fraction": float((p[t >= t0] == 0.0).mean())}


def _after_impact(t, p, t_arrival) -> dict:
    """The noise (36) from the end of the first impact (IMPACT_WINDOW t* after the arrival) on:
    the noise study's measure "after the first impact", without the impact's own rise and fall."""
    from mpsflow.signals import pressure_noise
    from mpsflow.validation.checks.lobovsky import IMPACT_WINDOW

    scale = math.sqrt(9.81 / 0.3)
    t0 = t_arrival + IMPACT_WINDOW / scale
    return {"noise_after_impact": pressure_noise(t, p, WINDOW, t0=t0)["noise"],
            "noise_windows": [pressure_noise(t, p, WINDOW, t0=t0 + k / scale, t1=t0 + (k + 1) / scale)["noise"]
                              for k in range(NOISE_WINDOWS)]}


#: the noise after the first impact is also read in this many successive windows of 1 t* each
#: (Lobovský, H = 0.3 m): where in time it lies.
NOISE_WINDOWS = 4


def _with_alternation(res: dict, series: Path) -> dict:
    """A Lobovský result stored before :func:`_alternation` or :func:`_after_impact` existed gets
    them from its saved series."""
    if "sensors" not in res or not series.exists() or all(
            "zero_fraction" in v and "noise_windows" in v for v in res["sensors"].values()):
        return res
    d = np.load(series)
    scale = math.sqrt(9.81 / 0.3)
    for name, v in res["sensors"].items():
        v.update(_alternation(d["TP"] / scale, d[name], res["t_star_arrival"] / scale))
        v.update(_after_impact(d["TP"] / scale, d[name], res["t_star_arrival"] / scale))
    return res


def _still(variant: str, task: str = "still") -> dict:
    from mpsflow.config import load_case
    from mpsflow.runner import check_stability
    from mpsflow.validation.analysis import hydrostatic_run

    from mpsflow.config import CaseError

    try:
        case = load_case(ROOT / "cases" / "hydrostatic_2d.toml", overrides=STILL[task] + VARIANTS[variant])
    except CaseError as e:  # a model the lattice refuses (the projected start on the close-packed one)
        return {"status": "refused: " + str(e).split(": ", 1)[-1]}
    try:
        r = hydrostatic_run(case, t_end=1.0, check=check_stability)
    except Exception as e:
        return {"status": f"unstable: {e}"}
    return {"status": "done", "l0": case.l0, "lattice": case.data["case"]["fluid_lattice"],
            "free_surface": case.method["free_surface"],
            "hydrostatic_error": r["error"], "max_displacement_l0": float(r["displacement"].max()),
            "lost": r["lost"]}


STABILITY_T_END = 8.0  # the noise study: the 2D dam break at a/60 and a/90 runs to T = 8 with dt ∝ l0


def _stability(variant: str, divisions: int) -> dict:
    """The 2D dam break (``cases/dambreak_2d.toml``, a = 0.15 m) at l0 = a/divisions with the dt
    that ``--spacing`` gives (dt ∝ l0), to T = t √(2g/a) = 8: done, or where it went unstable;
    the T it reached."""
    from mpsflow.config import load_case
    from mpsflow.runner import check_stability, make_simulation
    from mpsflow.validation.analysis import dambreak_history

    a = 0.15
    case = load_case(ROOT / "cases" / "dambreak_2d.toml", spacing=a / divisions, overrides=VARIANTS[variant])
    sim = make_simulation(case, "cpu", "float64")
    out = {"l0": case.l0, "dt": case.time["dt"], "status": "done"}
    try:
        dambreak_history(sim, a, STABILITY_T_END, check=lambda st: check_stability(sim, st))
    except Exception as e:  # an unstable variant is a result
        out["status"] = f"unstable at T = {sim.time * math.sqrt(2 * 9.81 / a):.3g}: {e}"
    out["T_reached"] = sim.time * math.sqrt(2 * 9.81 / a)
    return out


PUSH_DIVISIONS = (30, 60)  # the release study: the push within 2 % at a/30 and a/60


def _push(variant: str) -> dict:
    """The push: the 2D column's mean horizontal acceleration at 8 ms over its t = 0+
    potential-flow value, minus 1 (``validation.column_onset_run``), at a/30 and a/60."""
    from mpsflow.config import load_case
    from mpsflow.runner import check_stability
    from mpsflow.validation.analysis import column_onset_run

    a = 0.15
    out = {"status": "done", "push": {}}
    for n in PUSH_DIVISIONS:
        case = load_case(ROOT / "cases" / "dambreak_2d.toml", spacing=a / n, overrides=VARIANTS[variant])
        try:
            q = column_onset_run(case, 0.002, 0.008, check=check_stability)
        except Exception as e:
            return {"status": f"unstable at a/{n}: {e}"}
        out["push"][str(n)] = q["mean_later"][0] / q["mean_exact"][0] - 1.0
    return out


TASKS = {"lobovsky": _lobovsky, "push": _push, "still": _still, "still_square": lambda v: _still(v, "still_square"),
         "front_h300_15": lambda v: _lobovsky(v, 300, 15), "front_h300_30": lambda v: _lobovsky(v, 300, 30),
         "front_h600_60": lambda v: _lobovsky(v, 600, 60),
         "noise_h300_30": lambda v: _lobovsky(v, 300, 30, sensors=True),
         "noise_h300_90": lambda v: _lobovsky(v, 300, 90, sensors=True),
         "lobovsky_2threads": lambda v: _lobovsky(v, threads=2),
         "dambreak_3d": _dambreak_3d, "bend": _bend,
         "bend_8s": lambda v: _bend(v, BEND_END_LONG, "bend_8s"), "stability_a60": lambda v: _stability(v, 60),
         "stability_a90": lambda v: _stability(v, 90), "radius": _radius,
         **{f"ensemble{e:+g}": (lambda v, e=e: _lobovsky(v, gate_speed=1.0 + e)) for e in ENSEMBLE},
         **{f"ensemble_h600{e:+g}": (lambda v, e=e: _lobovsky(v, 600, 60, gate_speed=1.0 + e)) for e in ENSEMBLE},
         "dambreak_3d_15": lambda v: _dambreak_3d(v, 0.015, 0.3)}


def _job(task: str, variant: str) -> tuple[str, str, dict]:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import numba

    numba.set_num_threads(1)
    if variant in SOUND_VARIANTS:
        from mpsflow import config

        config.SOUND["loads"] = SOUND_VARIANTS[variant]
    t0 = time.perf_counter()
    res = TASKS[task](variant)
    res["wall_s"] = time.perf_counter() - t0
    res["commit"] = _commit()
    path = RUNS / f"{task}_{variant.replace('+', '_')}.json"
    path.write_text(json.dumps(res, indent=1) + "\n")
    return task, variant, res


def _commit() -> str:
    import subprocess

    r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "src"], cwd=ROOT).returncode != 0
    return r.stdout.strip() + ("+" if dirty else "")


def _fmt(x, f="{:.3f}"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f.format(x)


def _unfinished(v: str, r: dict, cells: int) -> str | None:
    """The table row of a run that did not finish (its status up to the first '; '), else None."""
    if r.get("status") == "done":
        return None
    return f"| {v} | {r.get('status').split('; ')[0]} |" + " |" * cells + f" {_fmt(r.get('wall_s'), '{:.0f}')} |"


def _ensembles(results: dict) -> dict:
    """{variant: ([the lobovsky task's run, then each ensemble member's that ran through], the
    members' count, the unstable ones' statuses)} for the variants whose every member has run."""
    out = {}
    for v, base in results.get("lobovsky", {}).items():
        runs = [base, *(results.get(f"ensemble{e:+g}", {}).get(v) for e in ENSEMBLE)]
        if all(r is not None for r in runs):
            out[v] = ([r for r in runs if r.get("status") == "done"], len(runs),
                      [r["status"].split(":")[0] for r in runs if r.get("status") != "done"])
    return out


#: The default scheme's candidates (docs/method.md, *The scheme for loads*): the measured bundle with
#: lab constants and the scale-free variants of eq. (55), (K_C, K_B) as SOUND_VARIANTS says.
CANDIDATES = ("c20+bv0.3+g0.003+wnc", "loads-kb3", "loads-kb10", "loads-kb1", "loads-kb3+ds")


def _default_candidates(results: dict) -> list[str]:
    """The table the default was chosen by (rule: stable everywhere, the 3D noise, the push)."""
    def stable(tasks, v):
        runs = [results.get(t, {}).get(v) for t in tasks]
        done = [r for r in runs if r is not None]
        ok = sum(r["status"] == "done" for r in done)
        return f"{ok} / {len(done)}" + ("" if len(done) == len(tasks) else f" (of {len(tasks)})")

    h300 = ["lobovsky", *(f"ensemble{e:+g}" for e in ENSEMBLE)]
    h600 = ["front_h600_60", *(f"ensemble_h600{e:+g}" for e in ENSEMBLE)]
    rows = []
    for v in CANDIDATES:
        if not any(v in results.get(t, {}) for t in h300):
            continue
        def get(task, *keys):
            r = results.get(task, {}).get(v)
            for k in keys:
                r = None if r is None else r.get(k)
            return r

        def cell(task):
            r = results.get(task, {}).get(v)
            return "—" if r is None else ("done" if r["status"] == "done" else "**unstable**")

        push = get("push", "push")
        nz = get("dambreak_3d_15", "noise_after_impact")
        consts = SOUND_VARIANTS.get(v)
        rows.append(f"| `{v}` | {'lab: c = 20 m/s, ν_b = 0.3 m²/s' if consts is None else f'K_C = {consts[0]:g}, K_B = {consts[1]:g}'} "
                    f"| {stable(h300, v)} | {stable(h600, v)} | {cell('stability_a60')} | {cell('stability_a90')} | "
                    + ("—" if push is None else f"{100 * push['30']:+.1f} / {100 * push['60']:+.1f} %") + " | "
                    + ("—" if nz is None else f"{nz:.3f}") + " |")
    if not rows:
        return []
    return ["## The default scheme's candidates", "",
            "The rule (docs/method.md, *The scheme for loads*): stable in every run below, the push within 2 % "
            "at a/30 and a/60, the 3D end-wall noise after the impact ≤ 0.05 (`cases/dambreak_3d.toml` at "
            "l0 = 1.5 cm, every step, the 0.3 s after the first impact: task `dambreak_3d_15`). Lobovský's "
            "ensembles: the case's gate and six members with the gate 0.1–0.3 % faster (H = 0.3 m at H/60 to "
            "t* = 7, H = 0.6 m at H/60 to t* = 4); the 2D dam break at a/60 and a/90 to T = 8 with dt ∝ l0.", "",
            "| variant | constants (eq. 55) | H = 0.3 m ensemble stable | H = 0.6 m ensemble stable | a/60 | a/90 | "
            "push a/30 / a/60 | 3D noise after impact |", "|---|---|---|---|---|---|---|---|", *rows, ""]


def write_doc(results: dict) -> None:
    DOC.mkdir(parents=True, exist_ok=True)
    (DOC / "remedies.json").write_text(json.dumps(results, indent=1) + "\n")
    lines = ["# Pressure models against the paper's scheme", "",
             "<!-- generated by tools/pressure_remedies.py from runs/pressure_remedies/; do not edit -->", "",
             "Made by `python tools/pressure_remedies.py` (the numbers: `docs/notes/pressure/remedies.json`). The "
             "models are docs/method.md §7: `hs` the divergence (31), `ecs` the source (32), `hl` the "
             "Laplacian (33), `gc` the gradient (34), `hs+ecs+hl+gc` Khayyer & Gotoh's four together, `shift` "
             "the particle shifting (37), (38) (`method.scheme = \"shifted\"`), `shift6` with A = 6, `minimum` "
             "Koshizuka & Oka's gradient (P_j − P_min), `difference` the gradient (39), `ds` the dynamic "
             "stabilisation (40) (`ds0.9`: d = 0.9 l0; else 0.8 l0), `memory0.8` the paper's gradient with "
             "its P_i term from the filtered pressure (41), α = 0.8, `paper-noclip` the paper's scheme with "
             "negative pressures kept (`method.clip_negative_pressure = false`), `paper-nocollision` without "
             "the collision model; `cdiv` the corrected divergence (26) (`method.divergence = \"corrected\"`; "
             "it, `cwall` and `call` have left the product, superseded by `wnc`: their rows are stored measurements, "
             "and the git branch tried/corrected-divergences keeps the code), "
             "`cwall` (26) at the wall particles only (`\"corrected_walls\"`), `call` (26) at the walls and "
             "(44) at the fluid (`\"corrected_all\"`), `mb` the source (45) (`method.source = \"mixed_bulk\"`), `mbs` the source (50) "
             "(`\"mixed_bulk_surface\"`: (45) with the density term kept beside the free surface), "
             "`wn` the divergence (48) (`method.divergence = \"wall_normal\"`: a fluid–wall pair's relative "
             "velocity along the wall's normal), `wnc` (48) at the walls and (49) at the fluid "
             "(`\"wall_normal_corrected\"`), `g0` γ = 0 (`g0.003`: γ = 0.003), `c<c>` the compressibility term (51) "
             "with the sound speed c in m/s (`method.sound_speed`), `bv<ν>` with it the bulk viscosity (52), ν in m²/s "
             "(`method.bulk_viscosity`), `mirror` P = 0 half a spacing beyond the surface particles "
             "(`method.free_surface = \"mirror\"`). "
             f"Noise: eq. (36), a {WINDOW * 1e3:g} ms window, the probe sampled every step, from the "
             "front's arrival at the end wall to the end, and (Lobovský) from the end of the first impact "
             "(1 t* after the arrival) to the end; the target is ≤ 0.05. Peaks: the largest "
             "value within 1 t* of the arrival against the 100-run 2.5–97.5 % band "
             "(0 = 2.5 %, 1 = 97.5 %).", ""]
    lines += _default_candidates(results)
    lob = results.get("lobovsky", {})
    if lob:
        any_ = next(iter(lob.values()))
        lines += [f"## Lobovský H = 0.3 m, 2D, l0 = H/{LOBOVSKY_DIVISIONS}, gate modelled, to t* = {T_STAR_END:g}",
                  "", f"l0 = {_fmt(any_.get('l0', float('nan')) * 1e3, '{:g}')} mm, dt = {_fmt(any_.get('dt'), '{:g}')} s.",
                  "", "| variant | status | front RMS | noise 30 mm | noise 80 mm | after the first impact: 30 / 80 mm "
                  "| 30 mm: lag-1 autocorrelation, zero samples "
                  "| peak 3 / 15 / 30 / 80 mm [Pa] | where in the band (3 / 15 / 30 / 80) | wall [s] |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for v, r in lob.items():
            if _unfinished(v, r, 7):
                lines.append(_unfinished(v, r, 7))
                continue
            s = r["sensors"]
            names = list(s)
            lines.append(f"| {v} | done | {_fmt(r['front_rms'])} | {_fmt(s['P3_30mm']['noise'])} | "
                         f"{_fmt(s['P4_80mm']['noise'])} | {_fmt(s['P3_30mm'].get('noise_after_impact'))} / "
                         f"{_fmt(s['P4_80mm'].get('noise_after_impact'))} | "
                         f"{_fmt(s['P3_30mm'].get('lag1_autocorrelation'), '{:.2f}')}, "
                         f"{_fmt(s['P3_30mm'].get('zero_fraction'), '{:.0%}')} | "
                         + " / ".join(_fmt(s[n]['peak_pa'], '{:.0f}') for n in names) + " | "
                         + " / ".join(_fmt(s[n]['band_position'], '{:.2f}') for n in names)
                         + f" | {_fmt(r.get('wall_s'), '{:.0f}')} |")
        lines.append("")
    d3 = results.get("dambreak_3d", {})
    if d3:
        any_ = next(iter(d3.values()))
        lines += [f"## 3D dam break (`cases/dambreak_3d.toml`) at l0 = {DAMBREAK_3D_SPACING:g} m, to t = 1 s: the "
                  "end-wall probe (0.02 m above the floor)", "",
                  f"dt = {_fmt(any_.get('dt'), '{:g}')} s. Noise from the time the probe is wet (the first impact "
                  f"included), and after the first impact (the noise target): from {DAMBREAK_3D_IMPACT:g} t* = "
                  f"{_fmt((any_.get('impact_end_s', math.nan) - any_.get('wet_from_s', math.nan)) * 1e3, '{:.0f}')} ms "
                  "after the wetting (t* = t √(g/H), H the column's height: the Lobovský rows' rule) to the end.", "",
                  "| variant | status | noise from wet | noise after the first impact | lag-1 autocorrelation, zero samples "
                  "| level [Pa] | largest p [Pa] | wall [s] |",
                  "|---|---|---|---|---|---|---|---|"]
        for v, r in d3.items():
            if _unfinished(v, r, 5):
                lines.append(_unfinished(v, r, 5))
                continue
            lines.append(f"| {v} | done | {_fmt(r['noise'])} | {_fmt(r.get('noise_after_impact'))} | "
                         f"{_fmt(r['lag1_autocorrelation'], '{:.2f}')}, "
                         f"{_fmt(r['zero_fraction'], '{:.0%}')} | {_fmt(r['level_pa'], '{:.0f}')} | "
                         f"{_fmt(r['peak_pa'], '{:.0f}')} | {_fmt(r.get('wall_s'), '{:.0f}')} |")
        lines.append("")
    for task, end in (("bend", BEND_END), ("bend_8s", BEND_END_LONG)):
        bd = results.get(task, {})
        if not bd:
            continue
        any_ = next(iter(bd.values()))
        lines += [f"## The bend (`cases/bend/h058.toml`) at l0 = {BEND_SPACING:g} m (the quick report's), to "
                  f"t = {end:g} s: the wall probes {', '.join(BEND_PROBES)}", "",
                  f"dt = {_fmt(any_.get('dt'), '{:g}')} s, the probes sampled every step. Noise from the time each "
                  "probe is wet (p̄ first above a tenth of its largest value) to the end.", "",
                  "| variant | status | " + " | ".join(f"{n}: wet from [s], noise, lag-1 autocorrelation" for n in BEND_PROBES)
                  + " | wall [s] |", "|---|---|" + "---|" * len(BEND_PROBES) + "---|"]
        for v, r in bd.items():
            if _unfinished(v, r, len(BEND_PROBES)):
                lines.append(_unfinished(v, r, len(BEND_PROBES)))
                continue
            cells = []
            for n in BEND_PROBES:
                q = r.get(n, {})
                cells.append("dry" if q.get("wet_from_s") is None else
                             f"{q['wet_from_s']:.2f}, {_fmt(q['noise'])}, {_fmt(q['lag1_autocorrelation'], '{:.2f}')}")
            lines.append(f"| {v} | done | " + " | ".join(cells) + f" | {_fmt(r.get('wall_s'), '{:.0f}')} |")
        lines.append("")
    for task, title in (("still", "as shipped: close-packed lattice, P = 0 half a spacing beyond the surface"),
                        ("still_square", "the square lattice, P = 0 on the surface particles (the paper's)")):
        st = results.get(task, {})
        if not st:
            continue
        lines += [f"## Still tank, 2D (`cases/hydrostatic_2d.toml`), 1 s: {title}", "",
                  "| variant | status | hydrostatic error | largest displacement [l0] | lost |", "|---|---|---|---|---|"]
        for v, r in st.items():
            if r.get("status") != "done":
                lines.append(f"| {v} | {r.get('status').split('; ')[0]} | | | |")
                continue
            lines.append(f"| {v} | done | {_fmt(100 * r['hydrostatic_error'], '{:.2f} %')} | "
                         f"{_fmt(r['max_displacement_l0'], '{:.2f}')} | {r['lost']} |")
        lines.append("")
    push = results.get("push", {})
    if push:
        lines += ["## The push after the start: the 2D column's mean x-acceleration at 8 ms ÷ its "
                  "t = 0+ value − 1", "",
                  "`validation.column_onset_run` on `cases/dambreak_2d.toml`; the target is within ±2 % at a/30 "
                  "and a/60. Beside it the still tank as shipped (the table above): the cure of the push must "
                  "not cost the still water.", "",
                  "| variant | a/30 | a/60 | still tank: error, largest displacement [l0] |", "|---|---|---|---|"]
        for v, r in push.items():
            st = results.get("still", {}).get(v)
            still = "" if st is None else (f"{_fmt(100 * st['hydrostatic_error'], '{:.2f} %')}, "
                                           f"{_fmt(st['max_displacement_l0'], '{:.2f}')}" if st.get("status") == "done"
                                           else st["status"].split(": ")[0])
            if r.get("status") != "done":
                lines.append(f"| {v} | {r['status'].split(': ')[0]} | | {still} |")
                continue
            lines.append(f"| {v} | " + " | ".join(_fmt(100 * r["push"][str(n)], "{:+.1f} %") for n in PUSH_DIVISIONS)
                         + f" | {still} |")
        lines.append("")
    fronts = {k: results.get(k, {}) for k in ("front_h300_15", "front_h300_30", "lobovsky", "front_h600_60")}
    if any(fronts[k] for k in ("front_h300_15", "front_h300_30", "front_h600_60")):
        lines += ["## Lobovský's front, no shift, gate modelled: H = 0.3 m at three spacings, H = 0.6 m at H/60", "",
                  "RMS relative error of x/H over the measured points from x/H = 0.1 to the end wall (the "
                  "`lobovsky` check's measure; the release target ≤ 0.05 at both depths, converging with l0).", "",
                  "| variant | 0.3 m, H/15 | 0.3 m, H/30 | 0.3 m, H/60 | 0.6 m, H/60 |", "|---|---|---|---|---|"]
        for v in VARIANTS:
            rs = [fronts[k].get(v) for k in fronts]
            if any(r is not None for r in rs[:2] + rs[3:]):
                lines.append(f"| {v} | " + " | ".join(
                    "" if r is None else (_fmt(r.get("front_rms")) if r["status"] == "done" else "unstable")
                    for r in rs) + " |")
        lines.append("")
    noise = {n: results.get(k, {}) for n, k in ((30, "noise_h300_30"), (60, "lobovsky"), (90, "noise_h300_90"))}
    if noise[30] or noise[90]:
        lines += ["## Noise against the spacing: Lobovský H = 0.3 m, after the first impact", "",
                  "The noise (36) from the end of the first impact to t* = 7 at the 30 mm and 80 mm sensors, "
                  "l0 = H/30, H/60 (the table above) and H/90, dt ∝ l0. A noise that the spacing does not "
                  "take out is the scheme's, not the resolution's.", "",
                  "| variant | H/30: 30 / 80 mm | H/60: 30 / 80 mm | H/90: 30 / 80 mm |", "|---|---|---|---|"]
        for v in VARIANTS:
            rs = [noise[n].get(v) for n in (30, 60, 90)]
            if rs[0] is None and rs[2] is None:
                continue
            cells = []
            for r in rs:
                if r is None:
                    cells.append("")
                elif r.get("status") != "done":
                    cells.append(r["status"].split(": ")[0])
                else:
                    s_ = r["sensors"]
                    cells.append(f"{_fmt(s_['P3_30mm'].get('noise_after_impact'))} / {_fmt(s_['P4_80mm'].get('noise_after_impact'))}")
            lines.append(f"| {v} | " + " | ".join(cells) + " |")
        lines.append("")
    lob = results.get("lobovsky", {})
    timed = {v: r for v, r in lob.items() if r.get("status") == "done"
             and all("noise_windows" in q for q in r.get("sensors", {}).values())}
    if timed:
        heads = [f"+{k}–{k + 1} t*" for k in range(NOISE_WINDOWS)]
        lines += ["## Noise in time: Lobovský H = 0.3 m, l0 = H/60, after the first impact", "",
                  "The noise (36) at the 30 and 80 mm sensors in successive windows of 1 t* from the end of the "
                  "first impact (1 t* after the front reaches the end wall; the last window ends at t* = 7 or "
                  "before): where in time what is left lies. The runs of the first table whose series are kept.", "",
                  "| variant | 30 mm: " + " / ".join(heads) + " | 80 mm: " + " / ".join(heads) + " |", "|---|---|---|"]
        for v, r in timed.items():
            s_ = r["sensors"]
            lines.append(f"| {v} | " + " / ".join(_fmt(x) for x in s_["P3_30mm"]["noise_windows"]) + " | "
                         + " / ".join(_fmt(x) for x in s_["P4_80mm"]["noise_windows"]) + " |")
        lines.append("")
    again = {v: (lob[v], r) for v, r in results.get("lobovsky_2threads", {}).items()
             if r.get("status") == "done" and lob.get(v, {}).get("status") == "done"}
    if again:
        lines += ["## Run to run: Lobovský H = 0.3 m, l0 = H/60, the same run on 2 threads", "",
                  "The first table's run again with its sums in another order (2 threads instead of 1: "
                  "`NUMBA_NUM_THREADS=2 python tools/pressure_remedies.py --only lobovsky_2threads`). The flow "
                  "after the impact is chaotic, so the two differ by what a difference between two rows of the "
                  "first table has to exceed to mean anything.", "",
                  "| variant | front RMS: 1 / 2 threads | noise after the first impact, 30 mm: 1 / 2 threads | "
                  "80 mm: 1 / 2 threads | where in the band (3 / 15 / 30 / 80), 1 thread | 2 threads |",
                  "|---|---|---|---|---|---|"]
        for v, (a, b) in again.items():
            sa, sb = a["sensors"], b["sensors"]
            lines.append(f"| {v} | {_fmt(a['front_rms'])} / {_fmt(b['front_rms'])} | "
                         + " | ".join(f"{_fmt(sa[k].get('noise_after_impact'))} / {_fmt(sb[k].get('noise_after_impact'))}"
                                      for k in ("P3_30mm", "P4_80mm"))
                         + " | " + " / ".join(_fmt(sa[k]["band_position"], "{:.2f}") for k in sa)
                         + " | " + " / ".join(_fmt(sb[k]["band_position"], "{:.2f}") for k in sb) + " |")
        lines.append("")
    members = _ensembles(results)
    if members:
        lines += ["## Ensemble: Lobovský H = 0.3 m, l0 = H/60, the gate's speed varied by up to ±0.3 %", "",
                  f"The first table's run and {len(ENSEMBLE)} more, each with the gate lifted "
                  + ", ".join(f"{e:+.1%}" for e in ENSEMBLE) + " faster (to the same height; "
                  "`python tools/pressure_remedies.py --only " + ",".join(f"ensemble{e:+g}" for e in ENSEMBLE)
                  + "`). That is far inside what the experiment's gate varies by, so the members' physics is the "
                  "same and what differs between them is the chaotic impact: a peak's place in the band as the "
                  "median of the members and their range, how many members have it inside the band, and the "
                  "same for the noise after the first impact (over the members that ran through; an unstable "
                  "member is named with the time it stopped).", "",
                  "| variant | members | front RMS: median [min, max] | where in the band: median [min, max] 3 / 15 / 30 / 80 mm "
                  "| inside the band (of the members) 3 / 15 / 30 / 80 mm | median peak ÷ the 100 runs' median "
                  "3 / 15 / 30 / 80 mm | noise after the first impact, 30 / 80 mm: median [min, max] |",
                  "|---|---|---|---|---|---|---|"]
        for v, (runs, count, unstable) in members.items():
            if not runs:
                lines.append(f"| {v} | {count}, none ran through | | | | | |")
                continue
            names = list(runs[0]["sensors"])
            pos = {k: np.array([r["sensors"][k]["band_position"] for r in runs]) for k in names}
            ratio = {k: float(np.median([r["sensors"][k]["peak_pa"] for r in runs])) / runs[0]["sensors"][k]["band"][1]
                     for k in names}
            inside = {k: sum(bool(r["sensors"][k]["in_band"]) for r in runs) for k in names}
            noise = {k: np.array([r["sensors"][k].get("noise_after_impact", float("nan")) for r in runs])
                     for k in ("P3_30mm", "P4_80mm")}
            fr = [r["front_rms"] for r in runs]
            ran = f"{count}" if not unstable else f"{count}, {len(unstable)} of them " + "; ".join(unstable)
            lines.append(f"| {v} | {ran} | {np.median(fr):.3f} [{min(fr):.3f}, {max(fr):.3f}] | "
                         + " / ".join(f"{np.median(pos[k]):.2f} [{pos[k].min():.2f}, {pos[k].max():.2f}]" for k in names)
                         + " | " + " / ".join(str(inside[k]) for k in names)
                         + " | " + " / ".join(f"{ratio[k]:.2f}" for k in names)
                         + " | " + " / ".join(f"{np.median(noise[k]):.3f} [{noise[k].min():.3f}, {noise[k].max():.3f}]"
                                              for k in noise) + " |")
        lines.append("")
    rad = results.get("radius", {})
    if rad:
        any_ = next(iter(rad.values()))
        band_names = [f"{lo:g}–{hi:g} Hz" if hi != float("inf") else f"> {lo:g} Hz" for lo, hi in BANDS]
        lines += ["## What the noise is made of: Lobovský H = 0.3 m at l0 = H/30, probes of four radii", "",
                  f"l0 = {_fmt(any_.get('l0', float('nan')) * 1e3, '{:g}')} mm, dt = {_fmt(any_.get('dt'), '{:g}')} s, "
                  "every step. The noise (36) after the first impact at the 30 and 80 mm sensors with probes of "
                  "radius " + ", ".join(f"{r:g}" for r in RADII) + " l0 (2.1 l0 is the probes' definition; the wider "
                  "ones are a diagnosis, not a remedy: the measure keeps its definition). A noise that the wider "
                  "probes do not take out is coherent over the wall, not the particles' scatter. Then the share "
                  "of p − p̄'s power (2.1 l0, Hann window) in each band: the 10 ms mean passes part of what lies "
                  "below 100 Hz, so ringing there still counts.", "",
                  "| variant | status | 30 mm: noise at " + " / ".join(f"{r:g}" for r in RADII) + " l0 | 80 mm: noise at "
                  + " / ".join(f"{r:g}" for r in RADII) + " l0 | 30 mm: power " + " / ".join(band_names) + " | wall [s] |",
                  "|---|---|---|---|---|---|"]
        for v, r in rad.items():
            if _unfinished(v, r, 3):
                lines.append(_unfinished(v, r, 3))
                continue
            pr = r["probes"]
            cells = [" / ".join(_fmt(pr[f"z{z}_r{x:g}"]["noise_after_impact"]) for x in RADII) for z in (30, 80)]
            cells.append(" / ".join(_fmt(b, "{:.0%}") for b in pr["z30_r2.1"]["band_share"]))
            lines.append(f"| {v} | done | " + " | ".join(cells) + f" | {_fmt(r.get('wall_s'), '{:.0f}')} |")
        lines.append("")
    stab = {n: results.get(f"stability_a{n}", {}) for n in (60, 90)}
    if any(stab.values()):
        lines += [f"## Stability: the 2D dam break (`cases/dambreak_2d.toml`, a = 0.15 m) to T = {STABILITY_T_END:g} "
                  "with dt ∝ l0 (`--spacing`), one thread (the result depends on the summation order)", "", "| variant | a/60 | a/90 |", "|---|---|---|"]
        for v in VARIANTS:
            cells = []
            for n in (60, 90):
                r = stab[n].get(v)
                cells.append("" if r is None else ("done" if r["status"] == "done" else r["status"].split("; ")[0])
                             + f" (l0 {r['l0'] * 1e3:.3g} mm, dt {r['dt'] * 1e6:.3g} µs, {r['wall_s']:.0f} s)")
            if any(cells):
                lines.append(f"| {v} | {cells[0]} | {cells[1]} |")
        lines.append("")
    (DOC / "remedies.md").write_text("\n".join(lines))


#: variants of divergences that left the product (the git branch tried/corrected-divergences keeps
#: them): their stored measurements stay on the page; they are not run again
LEFT_THE_PRODUCT = {v for v, ov in VARIANTS.items()
                    if any(o in ('method.divergence="corrected"', 'method.divergence="corrected_walls"',
                                 'method.divergence="corrected_all"') for o in ov)}

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default=",".join(TASKS))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--doc-only", action="store_true", help="only write the page from the stored runs")
    ap.add_argument("--rerun", action="store_true", help="run the chosen tasks and variants again, stored or not")
    a = ap.parse_args(argv)
    RUNS.mkdir(parents=True, exist_ok=True)
    if (DOC / "remedies.json").exists():  # a fresh checkout keeps the committed page's runs
        for t, by_variant in json.loads((DOC / "remedies.json").read_text()).items():
            for v, res in by_variant.items():
                f = RUNS / f"{t}_{v.replace('+', '_')}.json"
                if not f.exists():
                    f.write_text(json.dumps(res, indent=1))
    tasks, variants = a.only.split(","), a.variants.split(",")
    todo = [(t, v) for t in tasks for v in variants
            if not a.doc_only and v not in LEFT_THE_PRODUCT
            and (a.rerun or not (RUNS / f"{t}_{v.replace('+', '_')}.json").exists())]
    if todo:
        with ProcessPoolExecutor(a.jobs) as ex:
            for task, variant, res in ex.map(_job, *zip(*todo)):
                print(task, variant, res.get("status"), f"{res['wall_s']:.0f} s", flush=True)
    results = {}
    for t in TASKS:
        for v in VARIANTS:
            f = RUNS / f"{t}_{v.replace('+', '_')}.json"
            if f.exists():
                results.setdefault(t, {})[v] = _with_alternation(json.loads(f.read_text()), f.with_suffix(".npz"))
    write_doc(results)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    sys.exit(main())
