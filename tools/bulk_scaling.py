"""Which length the bulk viscosity of the scheme 'loads' scales with (docs/method.md eq. 55): the
water's height H or the spacing l0, chosen by the damping per acoustic period across spacings.

    python tools/bulk_scaling.py [--divisions 25,50]

The shipped 2D still tank (H = 0.25 m) started with P = 0 instead of the hydrostatic pressure
falls onto its own compression and rings at its acoustic period (about 4 H / c). At each spacing
l0 = H / divisions (dt ∝ l0, the case's dt at H / 25) it runs with c = 12 sqrt(g H) and
  - no bulk viscosity (the implicit step's own damping),
  - nu_b = 0.05 c H (the same at every spacing),
  - nu_b = K c l0 with K matched to the H form at the coarsest spacing,
and measures the bottom probe's decay per period: the logarithmic decrement of the swing over its
first four maxima. The form whose decrement stays the same as l0 falls is the scale-free one.
Writes docs/notes/pressure/bulk_scaling.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mpsflow.config import SOUND, load_case  # noqa: E402
from mpsflow.probes import Probes  # noqa: E402
from mpsflow.runner import make_simulation  # noqa: E402

H = 0.25  # the shipped still tank's depth [m]
T_END = 0.3  # [s]
K_H = 0.05  # the H form's constant: nu_b = 0.3 m²/s at Lobovský's H = 0.3 m with c = 20 m/s


def ringing(divisions: int, nu_b: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, p_bottom / ρ g H) every step of the tank at l0 = H / divisions started with P = 0."""
    l0 = H / divisions
    keys = ['method.scheme="paper"', f"method.sound_speed={c!r}", f"method.bulk_viscosity={nu_b!r}",
            f"time.dt={0.001 * 25 / divisions!r}", f"time.end_time={T_END!r}"]
    case = load_case(ROOT / "cases" / "hydrostatic_2d.toml", spacing=l0, overrides=keys)
    for pr in case.pressure_probe:  # the bottom probe half a spacing above the floor at every l0
        if pr["name"] == "p_bottom":
            pr["position"] = [0.15, 0.5 * l0]
    sim = make_simulation(case, "cpu", "float64")
    sim.particles.pressure[:] = 0.0
    sim.particles.pressure_memory[:] = 0.0
    probes = Probes(case, sim.params.consts.n0)
    k = probes.names.index("p_bottom")
    t, p = [], []
    while sim.time < T_END - 0.5 * sim.params.dt:
        sim.step()
        t.append(sim.time)
        p.append(probes.sample(sim.fetch())[k] / (1000.0 * 9.81 * H))
    return np.array(t), np.array(p)


def decrement(t, p) -> dict:
    """The swing's logarithmic decrement per period over its first four periods, and the period:
    the swing of period k is its maximum less the minimum after it (no equilibrium level assumed)."""
    from scipy.signal import find_peaks

    dist = max(3, int(0.02 / (t[1] - t[0])))
    hi, _ = find_peaks(p, distance=dist)
    lo, _ = find_peaks(-p, distance=dist)
    swings, when = [], []
    for k in hi[:5]:
        after = lo[lo > k]
        if after.size:
            swings.append(p[k] - p[after[0]])
            when.append(t[k])
    if len(swings) < 4:
        return {"decrement": float("nan"), "period_s": float("nan")}
    swings, when = np.array(swings[:4]), np.array(when[:4])
    rate = -np.polyfit(when, np.log(swings), 1)[0]
    period = float(np.diff(when).mean())
    return {"decrement": float(rate * period), "period_s": period, "first_swing": float(swings[0])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--divisions", default="25,50")
    a = ap.parse_args(argv)
    divs = [int(x) for x in a.divisions.split(",")]
    k_c = SOUND["loads"][0]
    c = k_c * math.sqrt(9.81 * H)
    nu_h = K_H * c * H
    k_l = nu_h / (c * H / divs[0])  # matched at the coarsest spacing
    rows = []
    for n in divs:
        l0 = H / n
        for form, nu in (("none", 0.0), ("c H", nu_h), ("c l0", k_l * c * l0)):
            t, p = ringing(n, nu, c)
            r = {"divisions": n, "l0": l0, "form": form, "nu_b": nu, **decrement(t, p)}
            rows.append(r)
            print(f"H/{n:<3d} {form:5s} nu_b = {nu:.4f} m²/s: decrement {r['decrement']:.3f} per period, "
                  f"period {1e3 * r['period_s']:.1f} ms (4 H / c = {1e3 * 4 * H / c:.1f} ms)", flush=True)
    out = {"command": "python tools/bulk_scaling.py --divisions " + a.divisions, "c": c, "H": H,
           "K_H": K_H, "K_l0": k_l, "rows": rows}
    (ROOT / "docs" / "notes" / "pressure" / "bulk_scaling.json").write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
