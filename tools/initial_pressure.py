"""The pressure a still-water case starts with, against hydrostatics, for each ``method.initial_pressure``.

    python tools/initial_pressure.py [--cases hydrostatic_2d,lobovsky_h300_2d,lobovsky_h600_2d]
                                     [--set method.sound_speed=20 ...]

For each case (``cases/NAME.toml`` as shipped) and each start (docs/method.md, *The pressure at
t = 0*: ``"ppe"``, the single solve, and ``"projected"``, eq. 53) prints the fluid's t = 0 pressure
against ρ g (h − z), h the top of the fluid, over the particles deeper than 3 l0: the mean and the
largest |error| ÷ ρ g h, the t = 0 solves' PPE iterations and the passes of (53). Every case here starts still, so
hydrostatics is its exact t = 0 pressure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mpsflow.config import CaseError, load_case  # noqa: E402
from mpsflow.validation.analysis import start_pressure_error  # noqa: E402


def start_error(name: str, start: str, overrides: list[str]) -> tuple[float, float, int, int]:
    """(mean, largest) |P - ρ g (h - z)| ÷ ρ g h deeper than 3 l0, the t = 0 solves' iterations
    and the passes of eq. (53)."""
    case = load_case(ROOT / "cases" / f"{name}.toml", overrides=['method.scheme="paper"', *overrides,
                                                                       f'method.initial_pressure="{start}"'])
    mean, worst, st = start_pressure_error(case)
    return mean, worst, st.ppe_iterations, st.projection_passes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="hydrostatic_2d,lobovsky_h300_2d,lobovsky_h600_2d")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case key, e.g. method.sound_speed=20")
    args = ap.parse_args(argv)
    print("| case | start | mean error ÷ ρ g h | largest | PPE iterations at t = 0 | passes (53) |")
    print("|---|---|---|---|---|---|")
    for name in args.cases.split(","):
        for start in ("ppe", "projected"):
            try:
                mean, worst, its, passes = start_error(name, start, args.set)
            except CaseError as e:  # the projected start on the close-packed lattice
                print(f"| {name} | {start} | refused: {str(e).split(': ', 1)[-1]} | | | |")
                continue
            print(f"| {name} | {start} | {mean:.4f} | {worst:.4f} | {its} | {passes} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
