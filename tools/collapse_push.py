"""The released column's push, every step: its mean acceleration against potential flow's t = 0+ value.

    python tools/collapse_push.py [--case dambreak_2d] [--divisions 20] [--end-ms 12]
                                  [--set method.sound_speed=20 ...] [--every 1]

Runs the collapse-onset column (``cases/dambreak_2d.toml``: a = 0.15 m, H = 2a; ``dambreak_3d``:
a = H = 0.45 m) at l0 = a / divisions and prints, for each step, the fluid's mean acceleration
(velocity change over the step ÷ dt) along x and up, each as (value ÷ exact t = 0+ value − 1):
the series behind docs/method.md's *The pressure at t = 0* and the collapse onset's readings at
one instant (``mpsflow validate --only collapse_onset``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mpsflow.config import load_case  # noqa: E402
from mpsflow.particles import FLUID  # noqa: E402
from mpsflow.runner import check_stability, make_simulation  # noqa: E402
from mpsflow.validation.analysis import ColumnOnset  # noqa: E402

WIDTH = {"dambreak_2d": 0.15, "dambreak_3d": 0.45}


def series(case_name: str, divisions: float, end: float, overrides: list[str]) -> np.ndarray:
    """Rows (t [s], x-error, up-error) for every step to ``end``."""
    case = load_case(ROOT / "cases" / f"{case_name}.toml", overrides=['method.scheme="paper"', *overrides],
                     spacing=WIDTH[case_name] / divisions)
    up = case.dim - 1
    sim = make_simulation(case, "cpu", "float64")
    dt = case.time["dt"]
    p = sim.fetch()
    order = np.argsort(p.id)
    fluid = p.ptype[order] == FLUID
    block = p.pos[:, order][:, fluid]
    a = np.ptp(block[0]) + case.l0
    H = np.ptp(block[up]) + case.l0
    exact = np.array(ColumnOnset(a, H, float(np.linalg.norm(case.physics["gravity"])),
                                 case.physics["density"]).mean_acceleration())
    vel = p.vel[:, order][:, fluid][[0, up]].copy()
    rows = []
    while sim.time < end - 0.5 * dt:
        check_stability(sim, sim.step())
        p = sim.fetch()
        new = p.vel[:, np.argsort(p.id)][:, fluid][[0, up]]
        mean = ((new - vel) / dt).mean(axis=1)
        rows.append((sim.time, *(mean / exact - 1.0)))
        vel = new.copy()
    return np.array(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="dambreak_2d", choices=sorted(WIDTH))
    ap.add_argument("--divisions", type=float, default=20.0, help="a / l0")
    ap.add_argument("--end-ms", type=float, default=12.0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case key, e.g. method.sound_speed=20")
    ap.add_argument("--every", type=int, default=1, help="print every n-th step")
    args = ap.parse_args(argv)
    rows = series(args.case, args.divisions, args.end_ms * 1e-3, args.set)
    print(f"# {args.case}, l0 = a/{args.divisions:g}, {' '.join(args.set) or 'the case as it is'}")
    print("# t [ms]   mean a_x / exact - 1   mean a_up / exact - 1")
    for t, ex, eu in rows[args.every - 1::args.every]:
        print(f"{t * 1e3:8.2f}   {ex:+.4f}   {eu:+.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
