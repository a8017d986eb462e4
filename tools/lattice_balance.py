"""Does the step's gradient hold still water up? The still tanks' fluid acceleration g − ⟨∇P⟩/ρ
under hydrostatic pressure, per lattice, surface condition and region.

    python tools/lattice_balance.py [--cases hydrostatic_2d,hydrostatic_3d] [--set KEY=VALUE ...]

For each still tank (``cases/NAME.toml``), each fluid lattice (``case.fluid_lattice``), each surface
condition (``method.free_surface``: ``"mirror"``, P = 0 half a layer above the top layer, and
``"particles"``, the paper's P = 0 on the surface particles) and each pressure field — the exact
hydrostatic one for that surface condition and the one the flow starts with
(``method.initial_pressure``) — prints the mean and the largest |g − ⟨∇P⟩/ρ| ÷ g of the first
step's gradient (docs/method.md eq. 5) near the surface, the floor, the side walls and in the
interior (:func:`mpsflow.validation.analysis.hydrostatic_imbalance`). Where the exact hydrostatic
field does not balance, the pressure that does (the projected start, eq. 53) is not hydrostatic:
docs/method.md, *The pressure at t = 0*.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mpsflow.config import load_case  # noqa: E402
from mpsflow.validation.analysis import hydrostatic_imbalance  # noqa: E402

REGIONS = ("interior", "side walls", "floor", "surface")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="hydrostatic_2d,hydrostatic_3d")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case key, e.g. method.sound_speed=20")
    args = ap.parse_args(argv)
    print("| case | lattice | surface | pressure | " + " | ".join(f"{r}: mean / largest [g]" for r in REGIONS) + " |")
    print("|---|---|---|---|" + "---|" * len(REGIONS))
    for name in args.cases.split(","):
        for lattice in ("close_packed", "square"):
            for surface in ("mirror", "particles"):
                case = load_case(ROOT / "cases" / f"{name}.toml", overrides=[
                    'method.scheme="paper"', *args.set, f'case.fluid_lattice="{lattice}"', f'method.free_surface="{surface}"'])
                for field in ("hydrostatic", "start"):
                    got = hydrostatic_imbalance(case, field)
                    cells = [f"{got[r][0]:.3f} / {got[r][1]:.3f}" if r in got else "—" for r in REGIONS]
                    print(f"| {name} | {lattice} | {surface} | {field} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
