"""Summarise a run of benchmarks/gpu_check.sh: every parity line judged, the timing table, one JSON.

    python benchmarks/gpu_check_summary.py OUT

Reads OUT/parity.jsonl (the JSON lines of ``tests/helpers/cuda_parity.py all``), OUT/env.txt and
the bench files OUT/bench_*.json; writes OUT/gpu_check.json (the card's name, each parity line
with its verdict, the bench rows) and prints the verdicts and the table. Exit 1 when a parity
line is missing or off its tolerance (those of tests/test_cuda_parity.py).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "helpers"))


def judge(d: dict) -> list[str]:
    """The tolerances a line misses (empty: within them)."""
    name, bad = d.get("line", "?"), []

    def need(ok, what):
        if not ok:
            bad.append(what)

    if name == "reductions":
        need(d["sum_error"] < 1e-12 and d["max_error"] == 0.0, "block sum / max")
        need(all(math.isinf(v) for v in d["nan_max"]), "a NaN dropped by the block max")
    elif name == "probes":
        need(d["counted"] == 5 and d["sum_rel_error"] < 1e-12 and d["tops_equal"], "probe sums / gauge tops")
        need(d.get("case2d_max_abs", 1.0) <= 1e-9, "the tiny case's probes")
    elif name == "coincident":
        need(d["finite_cpu"] and d["finite_cuda"], "inf or NaN")
        need(d["max_abs_p"] <= 1e-6 * max(d["p_scale"], 1e-300), "pressure")
    elif name == "transfers":
        for solver in ("mg_cg", "jacobi_cg"):
            need(d[solver]["solve_to_host_per_iteration"] <= 0.4, f"{solver}: reads per PCG iteration")
    else:
        need(d["types_equal"], "particle types")
        if d["precision"] == "float32":
            need(d["max_abs_pos"] <= 1e-6, "positions")
            need(d["max_abs_vel"] <= 1e-4 * max(d["v_scale"], 1e-3) + 1e-6, "velocities")
            need(d["max_abs_p"] <= 1e-3 * d["p_scale"], "pressure")
        else:
            need(d["max_abs_pos"] <= 1e-9, "positions")
            need(d["max_abs_vel"] <= 1e-7, "velocities")
            need(d["max_abs_p"] <= 1e-6 * max(d["p_scale"], 1e-300), "pressure")
            need(d["ppe_iterations_cpu"] == d["ppe_iterations_cuda"], "PPE iterations")
    return bad


def parity(path: Path) -> dict:
    from cuda_parity import ALL

    lines = []
    text = path.read_text() if path.is_file() else ""
    for ln in text.splitlines():
        if ln.startswith("{"):
            try:
                lines.append(json.loads(ln))
            except json.JSONDecodeError:
                pass
    got = {d.get("line"): d for d in lines}
    rows = []
    for name, _ in ALL:
        if name not in got:
            rows.append({"line": name, "verdict": "missing"})
            continue
        bad = judge(got[name])
        rows.append({"line": name, "verdict": "ok" if not bad else "off: " + ", ".join(bad), "values": got[name]})
    return {"expected": len(ALL), "parsed": len(lines), "ok": sum(r["verdict"] == "ok" for r in rows), "lines": rows}


def main() -> int:
    out = Path(sys.argv[1])
    env = (out / "env.txt").read_text() if (out / "env.txt").is_file() else ""
    card = next((ln.split(",")[0].strip() for ln in env.splitlines()[1:] if "," in ln and "name" not in ln), None)
    par = parity(out / "parity.jsonl")
    bench = {}
    for f in sorted(out.glob("bench_*.json")):
        try:
            bench[f.stem] = json.loads(f.read_text())
        except json.JSONDecodeError:
            bench[f.stem] = {"absent": "unreadable"}
    summary = {"card": card, "parity": par, "bench": bench}
    (out / "gpu_check.json").write_text(json.dumps(summary, indent=1))
    print(f"card: {card}")
    print(f"parity: {par['ok']} of {par['expected']} lines within tolerance ({par['parsed']} parsed)")
    for r in par["lines"]:
        if r["verdict"] != "ok":
            print(f"  {r['line']}: {r['verdict']}")
    for name, b in bench.items():
        for row in b.get("results", []):
            if "us_per_particle_step" in row:
                print(f"{name}: {row.get('device')} {row.get('hardware')}: {row['us_per_particle_step']:.4g} µs per "
                      f"particle-step, {row.get('particles')} particles, PPE {row.get('ppe_iterations_mean', 0):.1f}")
    return 0 if par["ok"] == par["expected"] else 1


if __name__ == "__main__":
    sys.exit(main())
