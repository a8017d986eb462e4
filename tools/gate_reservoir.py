"""The pressure on the floor of Lobovský's reservoir behind its gate, from t = 0 through the lift.

    python tools/gate_reservoir.py [--depth 600] [--divisions 60] [--variants paper,dry]
                                   [--fixed-gate] [--end 0.3]

Runs ``cases/lobovsky_h<depth>_2d.toml`` at l0 = H/divisions (the gate 3 l0 thick, as
``mpsflow validate`` sets it; variants as in ``tools/pressure_remedies.py``; ``--fixed-gate``:
the gate does not move) and prints the fluid's mean pressure within l0 of four stations on the
floor (the lowest 3 l0), ÷ the hydrostatic pressure there: beside the gate, 5 l0 and 0.25 m
upstream of it, and 0.05 m from the back wall; at t = 0 and as window means (with the least value)
to t* = ``--end``. The reading behind docs/method.md, *Dry walls*.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "src"))
from pressure_remedies import lobovsky_case  # noqa: E402  (the variants' cases)

WINDOWS = ((0.0, 0.02), (0.02, 0.05), (0.05, 0.1), (0.1, 0.2), (0.2, 0.3))


def floor_pressures(variant: str, depth_mm: int, divisions: int, fixed: bool, end: float):
    """Rows (t*, p ÷ hydrostatic at each station) for every step to t* = ``end``; the stations' x."""
    from mpsflow.particles import FLUID
    from mpsflow.runner import make_simulation
    from mpsflow.validation.checks.lobovsky import X_GATE

    H = depth_mm / 1000.0
    l0 = H / divisions
    case = lobovsky_case(variant, depth_mm, divisions, ("obstacle.0.velocity=[0.0, 0.0]",) if fixed else ())
    sim = make_simulation(case, "cpu", "float64")
    g = float(np.linalg.norm(case.physics["gravity"]))
    hydro = case.physics["density"] * g * (H - 1.5 * l0)  # at the lowest 3 l0's middle
    stations = (X_GATE - 1.5 * l0, X_GATE - 5.0 * l0, X_GATE - 0.25, 0.05)

    def sample():
        p = sim.fetch()
        near_floor = (p.ptype == FLUID) & (p.pos[1] < 3.0 * l0)
        out = []
        for xc in stations:
            m = near_floor & (np.abs(p.pos[0] - xc) < l0)
            out.append(p.pressure[m].mean() / hydro if m.any() else np.nan)
        return out

    scale = math.sqrt(g / H)
    rows = [(0.0, *sample())]
    while sim.time * scale < end:
        sim.step()
        rows.append((sim.time * scale, *sample()))
    return np.array(rows), [(x - X_GATE) / l0 for x in stations]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--depth", type=int, default=600)
    ap.add_argument("--divisions", type=int, default=60)
    ap.add_argument("--variants", default="paper,dry")
    ap.add_argument("--fixed-gate", action="store_true")
    ap.add_argument("--end", type=float, default=0.3)
    args = ap.parse_args(argv)
    for variant in args.variants.split(","):
        r, where = floor_pressures(variant, args.depth, args.divisions, args.fixed_gate, args.end)
        print(f"\n{variant}, H = {args.depth} mm, l0 = H/{args.divisions}, gate {'fixed' if args.fixed_gate else 'lifted'}: "
              "floor pressure ÷ hydrostatic at x − x_gate = " + ", ".join(f"{x:.1f} l0" for x in where))
        print("| t* | " + " | ".join(f"{x:.1f} l0" for x in where) + " |")
        print("|---|" + "---|" * len(where))
        print("| 0 | " + " | ".join(f"{v:.3f}" for v in r[0, 1:]) + " |")
        for t0, t1 in WINDOWS:
            m = (r[:, 0] > t0) & (r[:, 0] <= t1)
            if m.any():
                print(f"| {t0:g}–{t1:g} | " + " | ".join(f"{np.nanmean(r[m, k]):.3f} (least {np.nanmin(r[m, k]):.2f})"
                                                     for k in range(1, r.shape[1])) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
