"""Where Lobovský's front error lies: the 2D gate-released dam breaks (cases/lobovsky_h*_2d.toml)
against the measured front, no shift, per variant and spacing — the time lag at given distances
from the gate and the RMS relative error before and after x/H = 1. Writes docs/notes/lobovsky/front.md
and front.json; runs are kept in runs/lobovsky_front/ (delete one to rerun it).

    python tools/lobovsky_front.py [--variants paper,wn,paper@gatex3,paper@gatenone,paper@dtx0.5]
                                   [--divisions 30,60] [--depths 300,600]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "src"))
from pressure_remedies import ENSEMBLE as GATE_SPEEDS, lobovsky_case  # noqa: E402  (one definition for both pages)

RUNS = ROOT / "runs" / "lobovsky_front"
DOC = ROOT / "docs" / "notes" / "lobovsky"
AT = (0.1, 0.25, 0.5, 1.0, 2.0, 3.0)  # x/H at which the lag is read
SPLIT = 1.0  # the RMS is split at this x/H


def _gate(name: str, depth_mm: int, divisions: int) -> tuple[list, float]:
    """The overrides of a gate variant ('' the case's own; 'x<f>' lifted f times as fast, the step
    cut so it moves at most 0.2 l0 a step; 'thick<k>' k l0 thick; 'none' no gate: the column
    released at once) and dt."""
    base = lobovsky_case("paper", depth_mm, divisions)  # at l0, with --spacing's dt
    l0, dt = base.l0, base.time["dt"]
    if not name:
        return [], dt
    if name.startswith("thick"):  # the case's gate, k l0 thick instead of 3 l0 (its water face kept)
        from mpsflow.validation.checks.lobovsky import X_GATE

        top = base.obstacle[0]["max"][1]
        return [f"obstacle.0.max=[{X_GATE + float(name[5:]) * l0!r}, {top!r}]"], dt
    if name == "none":  # the slab parked in the tank's far top corner, at rest
        return ["obstacle.0.min=[1.5, 0.5]", f"obstacle.0.max=[{1.5 + 3 * l0!r}, 0.55]",
                "obstacle.0.velocity=[0.0, 0.0]"], dt
    f = float(name[1:])
    o = base.obstacle[0]
    speed = f * o["velocity"][1]
    dt = min(dt, 0.2 * l0 / speed)
    return [f"obstacle.0.velocity=[0.0, {speed!r}]", f"obstacle.0.stop_time={o['stop_time'] / f!r}",
            f"time.dt={dt!r}"], dt


def _modified(mod: str, depth_mm: int, divisions: int) -> tuple[list, float]:
    """The overrides and dt of a variant's '@' part: a gate variant (see _gate) or 'dtx<f>', the
    case's own gate with the step f times --spacing's dt."""
    if mod.startswith("dtx"):
        dt = float(mod[3:]) * lobovsky_case("paper", depth_mm, divisions).time["dt"]
        return [f"time.dt={dt!r}"], dt
    return _gate(mod.removeprefix("gate"), depth_mm, divisions)


def _run(variant: str, depth_mm: int, divisions: int) -> dict:
    from mpsflow import __version__
    from mpsflow.runner import check_stability, make_simulation
    from mpsflow.validation.analysis import gate_dambreak_history, lobovsky_front, rms_relative_error
    from mpsflow.validation.checks.lobovsky import FRONT_FROM, X_GATE

    H = depth_mm / 1000.0
    l0 = H / divisions
    method, _, mod = variant.partition("@")
    extra, dt = _modified(mod, depth_mm, divisions)
    case = lobovsky_case(method, depth_mm, divisions, tuple(extra))
    tr, xr = lobovsky_front(H)
    t0 = time.perf_counter()
    out = {"variant": variant, "H": H, "l0": l0, "dt": dt, "version": __version__}
    try:
        sim = make_simulation(case, "cpu", "float64")
        T, X, _, _ = gate_dambreak_history(sim, H, X_GATE, (tr[-1] + 0.05) * math.sqrt(H / 9.81),
                                           check=lambda st: check_stability(sim, st))
    except Exception as e:  # an unstable run is a result
        return out | {"status": f"unstable: {e}", "wall_s": time.perf_counter() - t0}
    reach = np.maximum.accumulate(X)  # the front's first arrival at each distance
    near, far = (xr >= FRONT_FROM) & (xr < SPLIT), xr >= SPLIT
    out |= {
        "status": "done", "wall_s": time.perf_counter() - t0,
        "rms": rms_relative_error(T, X, tr[xr >= FRONT_FROM], xr[xr >= FRONT_FROM]),
        "rms_near": rms_relative_error(T, X, tr[near], xr[near]),
        "rms_far": rms_relative_error(T, X, tr[far], xr[far]),
        "lag": {str(x): float(np.interp(x, reach, T) - np.interp(x, xr, tr)) for x in AT if x <= xr.max()},
    }
    return out


def _dt_summary(rows: list) -> list[str]:
    """A paragraph on the step's effect: each '@dtx' run against the same method at --spacing's dt."""
    done = {(r["H"], round(r["H"] / r["l0"]), r["variant"]): r for r in rows if r["status"] == "done"}
    pairs = [(r, done.get((H, n, v.partition("@")[0]))) for (H, n, v), r in done.items() if "@dtx" in v]
    pairs = [(r, b) for r, b in pairs if b is not None]
    if not pairs:
        return []
    d_rms = max(abs(r["rms"] - b["rms"]) for r, b in pairs)
    d_near = max(abs(r["lag"][k] - b["lag"][k]) for r, b in pairs for k in r["lag"] if float(k) < SPLIT and k in b["lag"])
    d_far = max(abs(r["lag"][k] - b["lag"][k]) for r, b in pairs for k in r["lag"] if float(k) >= SPLIT and k in b["lag"])
    return ["", "**The step's share** (the `@dtx` rows against the same method at `--spacing`'s dt, "
            f"{len(pairs)} runs): the RMS moves by up to {d_rms:.3f}, the lag by up to {d_near:.3f} before "
            f"x/H = {SPLIT:g} and by up to {d_far:.3f} after it. Differences between rows smaller than these "
            "are within what a change of the step alone makes (the front's tip is a thin wedge a few particles "
            "deep, and where it runs depends on the sums' history)."]


def _convergence_summary(rows: list) -> list[str]:
    """A line per depth and method run at three or more spacings (the case's own gate and dt): the
    RMS at each, and its first-order extrapolation to l0 → 0 from the two finest."""
    out = []
    for H in sorted({r["H"] for r in rows}):
        for v in dict.fromkeys(r["variant"] for r in rows if "@" not in r["variant"]):
            runs = sorted((round(r["H"] / r["l0"]), r) for r in rows if r["H"] == H and r["variant"] == v)
            if len(runs) < 3:
                continue
            done = [(n, r) for n, r in runs if r["status"] == "done"]
            cells = ", ".join(f"H/{n}: " + (f"{r['rms']:.3f}" if r["status"] == "done" else "unstable")
                              for n, r in runs)
            line = f"- H = {H:g} m, `{v}`: RMS {cells}"
            if len(done) >= 2 and done[-1][0] == runs[-1][0]:
                (n1, r1), (n2, r2) = done[-2], done[-1]
                h1, h2 = 1.0 / n1, 1.0 / n2
                x = r2["rms"] - (r1["rms"] - r2["rms"]) * h2 / (h1 - h2)
                line += (f"; extrapolated to l0 → 0 at first order from H/{n1} and H/{n2}: {x:.3f}" if x >= 0.0 else
                         f"; from H/{n1} to H/{n2} it falls faster than first order (that extrapolation passes 0)")
            out.append(line + ".")
    if not out:
        return []
    return ["", "**Against the spacing** (the check's RMS at the spacings run; an unstable run is one that "
            "stopped before the front reached the end wall):", ""] + out


def _clock_offset(H: float, rms: float, x_min: float) -> float:
    """The clock offset [ms] at which the measured front read against itself shifted gives ``rms``
    (the smallest on a 0.1 ms grid to 40 ms; inf beyond)."""
    from mpsflow.validation.analysis import lobovsky_front_shifted_error

    for ms in np.arange(0.0, 40.05, 0.1):
        if lobovsky_front_shifted_error(H, ms * 1e-3, x_min) >= rms:
            return float(ms)
    return math.inf


def _scatter_summary(rows: list) -> list[str]:
    """A paragraph on the experiment's own scale: the check's measure on the measured front against
    itself on a clock off by half and all of the 100 runs' impact-time scatter, and each depth's best
    run as the clock offset that reads the same."""
    from mpsflow.validation.analysis import LOBOVSKY_TIMING_SCATTER as S, lobovsky_front_shifted_error
    from mpsflow.validation.checks.lobovsky import FRONT_FROM

    out = ["", "**The experiment's own scale** (`mpsflow.validation.analysis.lobovsky_front_shifted_error`: "
           "the measure applied to the measured front against itself with its clock moved; Lobovský et al.'s "
           f"impact times scatter by {S * 1e3:g} ms over their 100 runs):", ""]
    for H in sorted({r["H"] for r in rows}):
        cells = "; ".join(f"{f * S * 1e3:g} ms: {lobovsky_front_shifted_error(H, f * S, FRONT_FROM):.3f} "
                          f"(x/H ≥ {SPLIT:g}: {lobovsky_front_shifted_error(H, f * S, SPLIT):.3f})" for f in (0.25, 0.5, 1.0))
        done = [r for r in rows if r["H"] == H and r["status"] == "done" and "@" not in r["variant"]]
        line = f"- H = {H:g} m, the measurement on a clock off by {cells}"
        if done:
            b = min(done, key=lambda r: r["rms"])
            line += (f". The best run here (`{b['variant']}` at H/{round(H / b['l0'])}, RMS {b['rms']:.3f}) reads "
                     f"as the measurement on a clock {_clock_offset(H, b['rms'], FRONT_FROM):.1f} ms off")
        out.append(line + ".")
    return out


#: The gate-speed ensemble: the '@gatex' factors that, with the case's own gate, make a variant's
#: members, the same as the pressure page's ensemble (far inside what the experiment's gate varies by).
ENSEMBLE = tuple(1.0 + e for e in GATE_SPEEDS)


def _ensemble_summary(rows: list) -> list[str]:
    """A line per depth, spacing and method whose gate-speed ensemble has run: its RMS over the
    members (the case's gate and the '@gatex' rows of ENSEMBLE), median and range, and how many
    are within the check's 0.05."""
    done = {(r["H"], round(r["H"] / r["l0"]), r["variant"]): r for r in rows if r["status"] == "done"}
    out = []
    for (H, n, v), base in done.items():
        if "@" in v:
            continue
        members = [base] + [done.get((H, n, f"{v}@gatex{f:g}")) for f in ENSEMBLE]
        if any(m is None for m in members):
            continue
        rms = np.array([m["rms"] for m in members])
        out.append(f"- H = {H:g} m, H/{n}, `{v}`: RMS median {np.median(rms):.3f}, {rms.min():.3f}–{rms.max():.3f}, "
                   f"{int((rms <= 0.05).sum())} of {len(rms)} ≤ 0.05.")
    if not out:
        return []
    return ["", "**The gate-speed ensemble** (the case's run and the rows `@gatex" + "`, `@gatex".join(f"{f:g}" for f in ENSEMBLE)
            + "`: the gate ±0.1–0.3 % as fast, far inside what the experiment's gate varies by; the spread is what one "
            "run's RMS is known to):", ""] + out


def _start_summary(rows: list) -> list[str]:
    """A paragraph on the start under the gate: the measured front's mean speed from the gate to
    x/H = 0.1 against Torricelli's through the gap and the gap's height then, and the same speed
    of the case's gate runs (the lag at 0.1 added to the measured time)."""
    from mpsflow.config import load_case
    from mpsflow.validation.analysis import lobovsky_front

    out = ["", "**The start under the gate** (the mean speed from the gate to x/H = 0.1, ÷ √(gH): 0.1 over the "
           "t* at which the front first reaches it; Torricelli's jet through the gap would leave at √2 = 1.41):", ""]
    for H in sorted({r["H"] for r in rows}):
        tr, xr = lobovsky_front(H)
        t01 = float(np.interp(0.1, np.maximum.accumulate(xr), tr))
        speed = load_case(ROOT / "cases" / f"lobovsky_h{round(H * 1000)}_2d.toml").obstacle[0]["velocity"][1]
        gap = speed * t01 * math.sqrt(H / 9.81)  # the gate's lower edge above the floor then [m]
        runs = [r for r in rows if r["H"] == H and r["status"] == "done" and "@" not in r["variant"]
                and "0.1" in r["lag"]]
        cells = ", ".join(f"`{r['variant']}` H/{round(H / r['l0'])} {0.1 / (t01 + r['lag']['0.1']):.2f}"
                          for r in sorted(runs, key=lambda r: (r["variant"] != "paper", r["variant"], -r["l0"]))
                          if r["variant"] in ("paper", "c20+bv0.3+g0.003+hs+dry"))
        out.append(f"- H = {H:g} m: measured {0.1 / t01:.2f} (x/H = 0.1 at t* = {t01:.3f}, the gap then "
                   f"{gap * 1e3:.0f} mm high, {gap / H * 60:.1f} spacings at H/60); runs: {cells}.")
    return out


def _run_file(depth_mm: int, divisions: int, variant: str) -> str:
    return f"h{depth_mm}_{divisions}_{variant.replace('+', '_')}.json"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="paper,wn")
    ap.add_argument("--divisions", default="30,60")
    ap.add_argument("--depths", default="300,600")
    a = ap.parse_args(argv)
    RUNS.mkdir(parents=True, exist_ok=True)
    DOC.mkdir(parents=True, exist_ok=True)
    if (DOC / "front.json").exists():  # a fresh checkout keeps the committed page's runs
        for r in json.loads((DOC / "front.json").read_text()):
            f = RUNS / _run_file(round(r["H"] * 1000), round(r["H"] / r["l0"]), r["variant"])
            if not f.exists():
                f.write_text(json.dumps(r, indent=1))
    for depth in map(int, a.depths.split(",")):
        for n in map(int, a.divisions.split(",")):
            for v in a.variants.split(","):
                f = RUNS / _run_file(depth, n, v)
                if not f.exists():
                    f.write_text(json.dumps(_run(v, depth, n), indent=1))
                    print(f.name, json.loads(f.read_text())["status"], flush=True)
    # the page shows every stored run: depth, spacing, then the paper's scheme, the methods, their variants
    rows = sorted((json.loads(f.read_text()) for f in RUNS.glob("h*_*.json")),
                  key=lambda r: (r["H"], round(r["H"] / r["l0"]), r["variant"] != "paper", "@" in r["variant"],
                                 r["variant"]))
    (DOC / "front.json").write_text(json.dumps(rows, indent=1))
    lines = ["# Lobovský's front: where its error lies", "",
             "Each row is made by `python tools/lobovsky_front.py --variants VARIANT --divisions n --depths H` (H in "
             "mm; the run is kept in `runs/lobovsky_front/`, seeded from `docs/notes/lobovsky/front.json` in a fresh "
             "checkout, and not run again; the page shows every kept run; the numbers: `docs/notes/lobovsky/front.json`). The 2D cases "
             "`cases/lobovsky_h300_2d.toml` and `cases/lobovsky_h600_2d.toml` at l0 = H/n, the gate 3 l0 thick "
             "and lifted at the measured speed, against the measured front with no shift (t* = t √(g/H), "
             "t = 0 at the gate's first motion). Lag: the run's t* when its front first reaches x/H minus the "
             "measurement's (> 0: late). RMS: the relative error of x/H over the measured points from x/H = 0.1 "
             f"(the `lobovsky` check's measure, the release target ≤ 0.05), split at x/H = {SPLIT:g}. Variants "
             "as in `docs/notes/pressure/remedies.md` (`wn`: `method.divergence = \"wall_normal\"`, docs/method.md "
             "eq. 48); `@gatex<f>`: the gate lifted f times as fast, the step cut so that it moves at most 0.2 l0 a "
             "step (`--spacing`'s dt otherwise); `@gatethick<k>`: the gate k l0 thick (the case's 3 l0: a wall layer on each face, a dummy layer between); `@gatenone`: no gate, the column released at once at t = 0; `@dtx<f>`: "
             "the case's gate, the step f times `--spacing`'s dt.", "",
             "| H | l0 | dt [µs] | variant | RMS | RMS, x/H < 1 | RMS, x/H ≥ 1 | " + " | ".join(f"lag at {x:g}" for x in AT)
             + " | wall [s] |", "|---|---|---|---|---|---|---|" + "---|" * len(AT) + "---|"]
    for r in rows:
        n = round(r["H"] / r["l0"])
        dt = r.get("dt") or _gate("", round(r["H"] * 1000), n)[1]  # runs stored before the column: the case's dt
        head = f"| {r['H']:g} m | H/{n} | {dt * 1e6:.3g} | {r['variant']} | "
        if r["status"] != "done":
            lines.append(head + r["status"].split(":")[0] + " |" + " |" * (3 + len(AT)) + f" {r['wall_s']:.0f} |")
            continue
        lags = [f"{r['lag'][str(x)]:+.3f}" if str(x) in r["lag"] else "" for x in AT]
        lines.append(head + f"{r['rms']:.3f} | {r['rms_near']:.3f} | {r['rms_far']:.3f} | " + " | ".join(lags)
                     + f" | {r['wall_s']:.0f} |")
    lines += (_dt_summary(rows) + _convergence_summary(rows) + _ensemble_summary(rows) + _start_summary(rows)
              + _scatter_summary(rows))
    (DOC / "front.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
