"""Cost of one MPS step on the CPU: µs per particle-step, PPE iterations, share of each stage.

    python benchmarks/step_cost.py [--case cases/dambreak_3d.toml] [--warmup 20] [--steps 50]
                                   [--threads 1,2] [--repeat 1] [--json benchmarks/results/step_cost.json]
                                   [--set KEY=VALUE ...] [--ab KEY=VALUE]

Each thread count runs in a fresh process (Numba's thread pool is fixed per process). The warm-up
steps (which include JIT compilation on a cold cache) are not timed. Reported per thread count:
median over repeats of the timed steps' wall time. ``--set`` overrides case values for every run;
``--ab KEY=VALUE`` also runs each repeat with that override, alternating with the plain run, so a
variant is compared with the baseline under the same machine load (results under ``"ab"``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def measure(case_path: str, warmup: int, steps: int, spacing: float | None, sets=()) -> dict:
    """One thread count, in this process (see mpsflow.bench.measure)."""
    from mpsflow.bench import measure as bench_measure

    r = bench_measure(case_path, "cpu", spacing=spacing, steps=steps, warmup=warmup, sets=sets)
    r["overrides"] = list(sets)
    r["particles"] = r.pop("counts")
    r["warmup_steps"] = r.pop("warmup")
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "dambreak_3d.toml"))
    ap.add_argument("--spacing", type=float)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", default=str(HERE / "results" / "step_cost.json"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="case override for every run")
    ap.add_argument("--ab", metavar="KEY=VALUE", help="also run each repeat with this override (interleaved)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(measure(a.case, a.warmup, a.steps, a.spacing, a.set)))
        return
    from mpsflow.runner import git_commit, machine_info

    def child(t, sets):
        env = dict(os.environ, NUMBA_NUM_THREADS=str(t))
        cmd = [sys.executable, __file__, "--child", "--case", a.case, "--warmup", str(a.warmup), "--steps", str(a.steps)]
        if a.spacing:
            cmd += ["--spacing", str(a.spacing)]
        for kv in sets:
            cmd += ["--set", kv]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    def median(runs, label):
        runs.sort(key=lambda r: r["us_per_particle_step"])
        med = runs[len(runs) // 2]
        med["repeats_us_per_particle_step"] = [r["us_per_particle_step"] for r in runs]
        print(f"{label}: {med['us_per_particle_step']:.3f} µs/particle-step, {med['seconds_per_step']:.3f} s/step, "
              f"PPE {med['ppe_iterations_mean']:.1f} it/step, particles {med['particles']['total']:,}", flush=True)
        return med

    results, ab = [], []
    for t in [int(x) for x in a.threads.split(",")]:
        runs, variant = [], []
        for rep in range(a.repeat):
            order = [False, True] if a.ab else [False]
            for with_ab in (order if rep % 2 == 0 else order[::-1]):
                (variant if with_ab else runs).append(child(t, a.set + ([a.ab] if with_ab else [])))
        results.append(median(runs, f"threads={t}"))
        if a.ab:
            ab.append(median(variant, f"threads={t} with {a.ab}"))
    doc = {"benchmark": "step_cost", "case": a.case, "date": time.strftime("%Y-%m-%d %H:%M:%S"),
           "command": "python benchmarks/step_cost.py " + " ".join(sys.argv[1:]),
           "commit": git_commit(), "machine": machine_info(), "overrides": a.set, "results": results}
    if a.ab:
        doc["ab"] = {"override": a.ab, "results": ab}
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
