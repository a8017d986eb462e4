"""Martin & Moyce's two tables on one clock? The shift that fits the front (Table 2) alone against
the one that fits the residual column (Table 6) alone, for the 2D dam break under changes of the
spacing, the step, the viscosity, the divergence and the release (a gate lifted from the floor).

    python tools/mm_clocks.py [--only LABEL,LABEL] [--jobs 2] [--doc-only]

Runs ``cases/dambreak_2d.toml`` (a = 0.15 m, column 2a = 0.3 m tall: Lobovský's H = 0.3 m) to
T = 4.5, as the ``dambreak_2d`` check does, and reads it with
:func:`mpsflow.validation.analysis.martin_moyce_clocks` (the check's own metrics). Every row's
tank is 0.75 m tall (the case's 0.45 m would stop a lifted gate), so its first row differs from the
quick report's run by the sums' order only. A gate (the ``@gate`` rows) is a slab 3 l0 thick with
its water face at x = a, 0.05 m taller than the water, lifted at the speed given from t = 0 by
0.32 m, as Lobovský's (``cases/lobovsky_h300_2d.toml``; 3.46 m/s is theirs for this height).
Each row is kept in runs/mm_clocks/ (seeded from docs/notes/martin_moyce/clocks.json in a fresh
checkout; delete one, or change its row, to rerun it); the page is docs/notes/martin_moyce/clocks.md. Nothing is timed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
RUNS = ROOT / "runs" / "mm_clocks"
DOC = ROOT / "docs" / "notes" / "martin_moyce"

A = 0.15  # the column's width [m]; its height is 2a
T_END = 4.5  # the dambreak_2d check's
WN = 'method.divergence="wall_normal"'
#: label: (divisions, dt [s] or None for the case's dt ∝ l0, gate speed [m/s] or 0, overrides, what it tests)
ROWS = {
    "paper": (30, None, 0.0, (), "the check's run"),
    "paper@dt0.5": (30, 1e-4, 0.0, (), "the step"),
    "paper@a60": (60, 5e-5, 0.0, (), "the spacing (dt ∝ l0², as the convergence check's)"),
    "paper@nu4.3e-6": (30, None, 0.0, ("physics.viscosity=4.3e-6",),
                          "Martin & Moyce's a = 2.25 in Reynolds number √(g a) a / ν"),
    "paper@nu1e-4": (30, None, 0.0, ("physics.viscosity=1e-4",), "a viscous floor (100 × water)"),
    "wn@dt0.5": (30, 1e-4, 0.0, (WN,), "the divergence (48): no slip read at the walls"),
    "wn@a60": (60, 5e-5, 0.0, (WN,), "the spacing under (48)"),
    "wn@dt0.5@gate6.92": (30, 1e-4, 6.92, (WN,), "a gate twice Lobovský's speed"),
    "wn@dt0.5@gate3.46": (30, 1e-4, 3.46, (WN,), "a gate at Lobovský's speed"),
    "wn@dt0.5@gate1.73": (30, 1e-4, 1.73, (WN,), "a gate at half Lobovský's speed"),
    "paper@dt0.5@gate3.46": (30, 1e-4, 3.46, (), "the gate under the paper's divergence (16), which reads its "
                                                   "sliding as compression"),
}


def _case(divisions: int, dt, gate: float, overrides):
    from mpsflow.config import apply_override, load_raw, validate

    l0 = A / divisions
    path = ROOT / "cases" / "dambreak_2d.toml"
    raw = load_raw(path)
    raw["time"]["dt"] = dt if dt is not None else raw["time"]["dt"] * l0 / raw["case"]["spacing"]  # dt ∝ l0
    raw["case"]["spacing"] = l0
    raw["tank"]["inner_max"] = [0.6, 0.75]
    if gate > 0:
        raw["obstacle"] = [{"min": [A, 0.0], "max": [A + 3 * l0, 2 * A + 0.05], "motion": "linear",
                            "velocity": [0.0, gate], "stop_time": 0.32 / gate}]
    for ov in overrides:
        apply_override(raw, ov)
    return validate(raw, path=str(path), overrides=list(overrides))


def run(label: str) -> dict:
    from mpsflow.runner import check_stability, make_simulation
    from mpsflow.validation.analysis import dambreak_history, martin_moyce_clocks

    divisions, dt, gate, overrides, _ = ROWS[label]
    case = _case(divisions, dt, gate, overrides)
    sim = make_simulation(case, "cpu", "float64")
    out = {"label": label, "spec": _spec(label), "l0": case.l0, "dt": case.time["dt"], "gate": gate,
           "overrides": list(overrides)}
    try:
        T, Z, H = dambreak_history(sim, A, T_END, check=lambda st: check_stability(sim, st))
    except Exception as e:  # an unstable row is a result
        return {**out, "status": f"unstable at t = {sim.time:.4g} s: {e}"}
    c = martin_moyce_clocks(T, Z, H)
    return {**out, "status": "done", **{k: ({str(w): x for w, x in v.items()} if isinstance(v, dict) else v)
                                        for k, v in c.items()}}


def _run_one(label: str) -> dict:
    import numba

    numba.set_num_threads(1)
    return run(label)


def _spec(label: str) -> list:
    """What a row's run is made of: a kept run whose spec differs is stale and runs again."""
    divisions, dt, gate, overrides, _ = ROWS[label]
    return [divisions, dt, gate, list(overrides)]


def _kept(label: str) -> dict | None:
    f = _file(label)
    if not f.exists():
        return None
    r = json.loads(f.read_text())
    return r if r.get("spec") == _spec(label) else None


def _file(label: str) -> Path:
    return RUNS / ("".join(ch if ch.isalnum() else "_" for ch in label) + ".json")


def write_doc(results: dict) -> None:
    ms = lambda d: d * math.sqrt(2.25 * 0.0254 / 19.62) * 1e3  # ΔT at a = 2.25 in [ms]  # noqa: E731
    lines = ["# Martin & Moyce's two tables on one clock?", "",
             "<!-- generated by tools/mm_clocks.py; do not edit -->", "",
             "Made by `python tools/mm_clocks.py` (the numbers: `docs/notes/martin_moyce/clocks.json`). The 2D dam break "
             "(`cases/dambreak_2d.toml`, a = 0.15 m, the column 2a tall) to T = 4.5, one thread, read as the "
             "`dambreak_2d` check reads it (`validation.analysis.martin_moyce_clocks`): the shift ΔT of eq. (25) "
             "that puts its front at Z = 1.44 when T = 1.19 (Martin & Moyce's Table 2 footnote), the front (a = 1.125 "
             "/ 2.25 in, T ≤ 3) and the residual column (Table 6, n² = 2) on that clock, the column unshifted, and the "
             "shift that fits each table alone (a grid search of the RMS over ΔT; > 0: the run is late). The gap is "
             "the front's fitting shift (2.25 in) minus the column's, in T and in ms at a = 2.25 in: how far apart "
             "the two tables' clocks are for this run. Every tank is 0.75 m tall, so that a gate can be lifted "
             "out of the water (the case's 0.45 m; the first row is the quick report's run with its sums in "
             "another order). `wn`: `method.divergence = \"wall_normal\"` (eq. 48); `@dt0.5`: half the case's step; "
             "`@a60`: l0 = a/60 (dt 50 µs); `@nu…`: the kinematic viscosity [m²/s] (water: 1e-6); `@gate U`: a gate 3 l0 "
             "thick, its water face at x = a, lifted from t = 0 at U m/s (Lobovský's for this height: 3.46 m/s).", "",
             "| row | what it tests | l0 | dt [µs] | ΔT (25) | front on the clock, 1.125 / 2.25 in | column on the "
             "clock | column unshifted | ΔT fitting the front, 1.125 / 2.25 in | ΔT fitting the column | gap: T; ms "
             "at 2.25 in |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, (div, _, _, _, what) in ROWS.items():
        r = results.get(label)
        if r is None:
            continue
        head = f"| {label} | {what} | a/{div} | {r['dt'] * 1e6:.0f} |"
        if r["status"] != "done":
            lines.append(head + f" {r['status'].split(':')[0]} |" + " |" * 6)
            continue
        ff, cf = r["front_fit"], r["column_fit"]
        gap = ff["2.25"][0] - cf[0]
        lines.append(head + f" {r['shift']:+.3f} | {r['front']['1.125']:.3f} / {r['front']['2.25']:.3f} | "
                     f"{r['column']:.3f} | {r['column_unshifted']:.3f} | {ff['1.125'][0]:+.3f} / "
                     f"{ff['2.25'][0]:+.3f} | {cf[0]:+.3f} | {gap:+.3f}; {ms(gap):+.0f} |")
    DOC.mkdir(parents=True, exist_ok=True)
    (DOC / "clocks.md").write_text("\n".join(lines) + "\n")
    (DOC / "clocks.json").write_text(json.dumps(results, indent=1, ensure_ascii=False) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(ROWS), help="row labels, comma-separated")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--doc-only", action="store_true", help="write the page from the kept rows")
    a = ap.parse_args(argv)
    RUNS.mkdir(parents=True, exist_ok=True)
    seed = DOC / "clocks.json"
    if seed.exists():  # a fresh checkout: the rows the page was made from
        for label, r in json.loads(seed.read_text()).items():
            if label in ROWS and r.get("spec") == _spec(label) and _kept(label) is None:
                _file(label).write_text(json.dumps(r))
    want = [s for s in a.only.split(",") if s]
    unknown = [s for s in want if s not in ROWS]
    if unknown:
        print(f"mm_clocks: unknown row(s) {unknown}; rows: {list(ROWS)}", file=sys.stderr)
        return 2
    todo = [s for s in want if _kept(s) is None and not a.doc_only]
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as ex:
        for label, r in zip(todo, ex.map(_run_one, todo)):
            _file(label).write_text(json.dumps(r))
            print(label, r["status"], r.get("column"), r.get("front_fit"), r.get("column_fit"), flush=True)
    results = {s: _kept(s) for s in ROWS if _kept(s) is not None}
    write_doc(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
