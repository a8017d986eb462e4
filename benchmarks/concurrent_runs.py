"""Two runs at once: seconds per step of one run alone and of each of two started together.

    python benchmarks/concurrent_runs.py [--case cases/dambreak_3d.toml] [--spacing 0.015]
        [--warmup 10] [--steps 60] [--repeat 3] [--configs mpsflow,spin,passive,workqueue]
        [--json benchmarks/results/concurrent_runs.json]

A configuration is an environment for the run's process:

* ``mpsflow``: nothing set: what a user gets (runs share the cores, mpsflow/threads.py);
* ``spin``: as before the sharing (``MPSFLOW_SHARE_THREADS=0``): every run takes every core, and
  the OpenMP runtime's default wait policy spins its threads after each parallel region;
* ``passive``: no sharing, ``OMP_WAIT_POLICY=PASSIVE`` (idle threads sleep at once);
* ``workqueue``: no sharing, Numba's own ``workqueue`` threading layer instead of OpenMP;
* ``spin10k``, ``spin100k``: no sharing, GNU OpenMP's spin count before a thread sleeps
  (``GOMP_SPINCOUNT``; the default, with no wait policy set, is 300,000).

Every measurement is a fresh process per run that compiles (or loads its cache) and warms up,
then waits; the timed steps of the two runs of a pair start together (a go line on stdin), so
their timed windows overlap. Configurations are interleaved within each repeat, single and pair
alternating, so that the machine's load drifts alike over all; medians over repeats are reported.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

OFF = {"MPSFLOW_SHARE_THREADS": "0"}
CONFIGS = {
    "mpsflow": {},
    "spin": OFF,
    "passive": OFF | {"OMP_WAIT_POLICY": "PASSIVE"},
    "workqueue": OFF | {"NUMBA_THREADING_LAYER": "workqueue"},
    "spin10k": OFF | {"GOMP_SPINCOUNT": "10000"},
    "spin100k": OFF | {"GOMP_SPINCOUNT": "100000"},
}


def child(a) -> None:
    """Warm up, say 'ready', wait for 'go', time the steps, print one JSON line."""
    import numba

    from mpsflow import threads
    from mpsflow.config import load_case
    from mpsflow.runner import make_simulation

    sim = make_simulation(load_case(a.case, spacing=a.spacing), device="cpu")
    for _ in range(a.warmup):
        sim.step()
    print("ready", flush=True)
    sys.stdin.readline()
    t0 = time.perf_counter()
    for _ in range(a.steps):
        sim.step()
    wall = time.perf_counter() - t0
    print(json.dumps({"seconds_per_step": wall / a.steps, "particles": sim.particles.n,
                      "threading_layer": numba.threading_layer(), "threads": numba.get_num_threads(),
                      "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
                      "thread_changes": [n for _, n in threads.SHARE.changes]}), flush=True)


def runs_together(a, config: str, count: int) -> list[dict]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "NUMBA_THREADING_LAYER", "MPSFLOW_SHARE_THREADS")}
    env |= CONFIGS[config]
    cmd = [sys.executable, __file__, "--child", "--case", a.case, "--warmup", str(a.warmup), "--steps", str(a.steps)]
    if a.spacing:
        cmd += ["--spacing", str(a.spacing)]
    procs = [subprocess.Popen(cmd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
             for _ in range(count)]
    for p in procs:
        line = p.stdout.readline().strip()
        if line != "ready":
            raise SystemExit(f"{config}: a run did not start ({line!r}, exit {p.wait()})")
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    out = []
    for p in procs:
        stdout, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"{config}: a run failed (exit {p.returncode})")
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "dambreak_3d.toml"))
    ap.add_argument("--spacing", type=float, default=0.015)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--configs", default="mpsflow,spin,passive,workqueue")
    ap.add_argument("--json", default=str(HERE / "results" / "concurrent_runs.json"))
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a)
        return
    from mpsflow.runner import git_commit, machine_info

    configs = a.configs.split(",")
    single = {c: [] for c in configs}
    pair = {c: [] for c in configs}
    info = {}
    for rep in range(a.repeat):
        order = configs if rep % 2 == 0 else configs[::-1]
        for c in order:
            for what in (("single", "pair") if rep % 2 == 0 else ("pair", "single")):
                rows = runs_together(a, c, 1 if what == "single" else 2)
                info[c] = {k: rows[0][k] for k in ("threading_layer", "threads", "particles")}
                if what == "single":
                    single[c].append(rows[0]["seconds_per_step"])
                else:
                    pair[c].append(max(r["seconds_per_step"] for r in rows))
                print(f"repeat {rep + 1} {c:10s} {what:6s} " + " ".join(f"{r['seconds_per_step']:.3f}" for r in rows)
                      + " s/step", flush=True)
    results = []
    base = statistics.median(single[configs[0]])
    for c in configs:
        s, p = statistics.median(single[c]), statistics.median(pair[c])
        results.append({"config": c, "environment": CONFIGS[c], **info[c],
                        "single_seconds_per_step": s, "pair_seconds_per_step": p,
                        "pair_over_single": p / s, "single_over_first_config_single": s / base,
                        "single_repeats": single[c], "pair_repeats": pair[c]})
    print("| configuration | threading layer | alone [s/step] | each of two at once [s/step] | two / alone |")
    print("|---|---|---|---|---|")
    for r in results:
        print(f"| {r['config']} | {r['threading_layer']} | {r['single_seconds_per_step']:.3f} | "
              f"{r['pair_seconds_per_step']:.3f} | {r['pair_over_single']:.1f}× |")
    doc = {"benchmark": "concurrent_runs", "command": "python benchmarks/concurrent_runs.py " + " ".join(sys.argv[1:]),
           "commit": git_commit(), "case": a.case, "spacing": a.spacing, "steps": a.steps,
           "warmup": a.warmup, "repeat": a.repeat, "date": time.strftime("%Y-%m-%d %H:%M:%S"),
           "machine": machine_info(), "pair_statistic": "the slower of the two runs, median over repeats",
           "results": results}
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
