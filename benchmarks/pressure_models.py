"""Step cost of the pressure models (docs/method.md §7) against the paper's scheme, interleaved.

    python benchmarks/pressure_models.py [--case cases/dambreak_3d.toml] [--threads 2]
                                         [--warmup 20] [--steps 40] [--repeat 5]
                                         [--json benchmarks/results/pressure_models.json]
                                         [--variants paper,sound_speed40]

Each repeat runs every variant once, in turn, each in a fresh process (same machine load for
all); reported: µs per particle-step and PPE iterations per step of every run, their medians and
each variant's ratio to the paper's median. The cost target: the default scheme ≤ 1.3× the
paper's on cases/dambreak_3d.toml with 2 threads.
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

VARIANTS = {
    "paper": [],
    "hs": ['method.divergence="hs"'],
    "ecs": ['method.source="ecs"'],
    "hl": ['method.laplacian="hl"'],
    "gc": ['method.pressure_gradient="corrected"'],
    "hs+ecs+hl+gc": ['method.divergence="hs"', 'method.source="ecs"', 'method.laplacian="hl"',
                     'method.pressure_gradient="corrected"'],
    "shifted": ['method.scheme="shifted"'],
    "difference+ds": ['method.pressure_gradient="difference"', 'method.dynamic_stabilisation=true'],
    "memory0.8": ['method.repulsion_memory=0.8'],
    "filtered": ['method.scheme="filtered"'],
    "sound_speed40": ['method.sound_speed=40.0'],
    "sound_speed20": ['method.sound_speed=20.0'],
    "sound_speed20_bulk0.3": ['method.sound_speed=20.0', 'method.bulk_viscosity=0.3'],
    "sound_speed20_bulk1": ['method.sound_speed=20.0', 'method.bulk_viscosity=1.0'],
    "c20+bv0.3+g0.003+wnc+mbs": ['method.sound_speed=20.0', 'method.bulk_viscosity=0.3', 'method.gamma=0.003',
                                 'method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"'],
    "loads": ['method.scheme="loads"'],
    "loads+ds": ['method.scheme="loads"', "method.dynamic_stabilisation=true"],
}
#: Every variant but the 'loads' ones is the paper's scheme with its keys on top ('loads' is the default).
VARIANTS = {k: (v if k.startswith("loads") else ['method.scheme="paper"', *v]) for k, v in VARIANTS.items()}

PROBE = """
import json, sys
import numba
numba.set_num_threads(int(sys.argv[4]))
from mpsflow.bench import measure
r = measure(sys.argv[1], "cpu", steps=int(sys.argv[2]), warmup=int(sys.argv[3]), sets=json.loads(sys.argv[5]))
print(json.dumps({"us": r["us_per_particle_step"], "ppe": r.get("ppe_iterations_mean"), "n": r["particles"]}))
"""


def run(case: str, steps: int, warmup: int, threads: int, sets: list) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPSFLOW_SHARE_THREADS="0")
    r = subprocess.run([sys.executable, "-c", PROBE, case, str(steps), str(warmup), str(threads), json.dumps(sets)],
                       env=env, capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="cases/dambreak_3d.toml")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default=str(HERE / "results" / "pressure_models.json"))
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated; 'paper' is always run")
    a = ap.parse_args()
    chosen = {v: VARIANTS[v] for v in VARIANTS if v == "paper" or v in a.variants.split(",")}
    sys.path.insert(0, str(ROOT / "src"))
    from mpsflow.runner import git_commit, machine_info

    for sets in chosen.values():  # compile every variant once (Numba's cache), untimed
        run(a.case, 1, 1, a.threads, sets)
    runs = {v: [] for v in chosen}
    for k in range(a.repeat):
        for v, sets in chosen.items():
            r = run(a.case, a.steps, a.warmup, a.threads, sets)
            runs[v].append(r)
            print(f"repeat {k + 1}: {v:14s} {r['us']:.3f} µs/particle-step, PPE {r['ppe']:.1f} it/step", flush=True)
    med = {v: statistics.median(r["us"] for r in rs) for v, rs in runs.items()}
    out = {
        "benchmark": "pressure_models", "date": time.strftime("%Y-%m-%d"),
        "command": "python benchmarks/pressure_models.py " + " ".join(sys.argv[1:]), "commit": git_commit(), "machine": machine_info(), "case": a.case,
        "threads": a.threads, "warmup": a.warmup, "steps": a.steps, "repeat": a.repeat,
        "particles": runs["paper"][0]["n"],
        "variants": {v: {"sets": VARIANTS[v], "us_per_particle_step": [r["us"] for r in rs],
                         "ppe_iterations": [r["ppe"] for r in rs], "median_us": med[v],
                         "median_ppe_iterations": statistics.median(r["ppe"] for r in rs),
                         "ratio_to_paper": med[v] / med["paper"]} for v, rs in runs.items()},
    }
    Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    for v in chosen:
        print(f"{v:14s} median {med[v]:.3f} µs/particle-step, ×{med[v] / med['paper']:.3f} of the paper's")


if __name__ == "__main__":
    main()
