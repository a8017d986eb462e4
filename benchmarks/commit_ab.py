"""The same step benchmark on two commits, interleaved: is a change free for the cases it does not use?

    python benchmarks/commit_ab.py BASE_REV [--case cases/dambreak_3d.toml] [--threads 2]
                                   [--warmup 20] [--steps 50] [--repeat 5] [--spacing L0]
                                   [--set method.scheme=paper ...]
                                   [--json benchmarks/results/commit_ab.json]
    python benchmarks/commit_ab.py BASE_REV --compile [--case ...] [--spacing L0] [--repeat 3]

``--compile``: instead of the step, the time of the first step from an empty Numba cache (a fresh
cache folder per run: import, build, initial pressure and one step, compiling every kernel they
use), the compile cost a user pays after an upgrade.

BASE_REV is checked out (``git worktree``) into a temporary folder; each repeat runs the base and
the working tree (HEAD with its changes) one after the other, each in a fresh process with its own
``PYTHONPATH``, so both see the same machine load. Reported: µs per particle-step of every run, the
medians, and their ratio (working tree ÷ base), with the machine's description.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

PROBE = """
import json, sys
import numba
numba.set_num_threads(int(sys.argv[4]))
from mpsflow.bench import measure
overrides = json.loads(sys.argv[6])
spacing = None if sys.argv[5] == "-" else float(sys.argv[5])
r = measure(sys.argv[1], "cpu", steps=int(sys.argv[2]), warmup=int(sys.argv[3]), sets=overrides, spacing=spacing)
print(json.dumps({"us": r["us_per_particle_step"], "ppe": r.get("ppe_iterations_mean"), "n": r["particles"]}))
"""

COMPILE = """
import json, sys, time
t0 = time.perf_counter()
import numba
numba.set_num_threads(int(sys.argv[4]))
from mpsflow.config import load_case
from mpsflow.runner import make_simulation
case = load_case(sys.argv[1], overrides=json.loads(sys.argv[6]), spacing=None if sys.argv[5] == "-" else float(sys.argv[5]))
t1 = time.perf_counter()
sim = make_simulation(case)
sim.step()
t2 = time.perf_counter()
print(json.dumps({"us": t2 - t1, "import_s": t1 - t0, "ppe": None, "n": int(sim.particles.n)}))
"""


def run(src: Path, case: str, steps: int, warmup: int, threads: int, spacing=None, overrides=(),
        compile_time=False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), MPSFLOW_SHARE_THREADS="0")
    with tempfile.TemporaryDirectory() as cache:
        if compile_time:
            env["NUMBA_CACHE_DIR"] = cache  # empty: every kernel compiles
        r = subprocess.run([sys.executable, "-c", COMPILE if compile_time else PROBE, case, str(steps), str(warmup),
                            str(threads), "-" if spacing is None else str(spacing), json.dumps(list(overrides))],
                           env=env, capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("base")
    ap.add_argument("--case", default="cases/dambreak_3d.toml")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--spacing", type=float)
    ap.add_argument("--set", action="append", default=[], help="a case override for both sides (repeatable)")
    ap.add_argument("--compile", action="store_true", help="the first step's time from an empty Numba cache [s]")
    ap.add_argument("--json")
    a = ap.parse_args()
    if a.json is None:
        a.json = str(HERE / "results" / ("compile_ab.json" if a.compile else "commit_ab.json"))
    from mpsflow.runner import git_commit, machine_info

    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), a.base], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            rows = {"base": [], "head": []}
            for k in range(a.repeat):
                for name, src in (("base", tree / "src"), ("head", ROOT / "src")) if k % 2 == 0 else \
                        (("head", ROOT / "src"), ("base", tree / "src")):
                    rows[name].append(run(src, a.case, a.steps, a.warmup, a.threads, a.spacing, a.set, a.compile))
                    print(name, rows[name][-1], flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
    med = {k: statistics.median(r["us"] for r in v) for k, v in rows.items()}  # µs, or s with --compile
    from datetime import datetime

    out = {"date": datetime.now().strftime("%Y-%m-%d %H:%M:%S"), "commit": git_commit(),
           "command": "python benchmarks/commit_ab.py " + " ".join(sys.argv[1:]), "case": a.case,
           "threads": a.threads, "steps": a.steps, "warmup": a.warmup, "repeat": a.repeat, "spacing": a.spacing,
           "overrides": a.set, "measure": "first_step_s_cold_cache" if a.compile else "us_per_particle_step",
           "base": a.base, ("first_step_s" if a.compile else "us_per_particle_step"): {
               k: [r["us"] for r in v] for k, v in rows.items()},
           "ppe_iterations_mean": {k: [r["ppe"] for r in v] for k, v in rows.items()},
           "particles": rows["head"][0]["n"], "median_us": med, "ratio_head_over_base": med["head"] / med["base"],
           "machine": machine_info()}
    Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({"median_us": med, "ratio": out["ratio_head_over_base"]}))


if __name__ == "__main__":
    main()
