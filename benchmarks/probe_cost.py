"""Cost of sampling the probes every step: one probe row against one step.

    python benchmarks/probe_cost.py [--case cases/bend/h058.toml] [--spacing 0.0387] [--warmup 5]
                                    [--steps 30] [--json benchmarks/results/probe_cost.json]

One process, all cores. After the warm-up steps (JIT compilation), each timed step is followed by
one probe row (``Probes.sample_on``: the pressure probes, eq. 42, and the level gauges, eq. 43,
computed where the particles are), so step and row are timed interleaved under the same load.
Reported: the medians of both, their ratio, and the probes' count.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def measure(case_path: str, spacing: float | None, warmup: int, steps: int) -> dict:
    import numba

    from mpsflow.config import load_case
    from mpsflow.probes import Probes
    from mpsflow.runner import make_simulation

    case = load_case(case_path, spacing=spacing)
    sim = make_simulation(case, device="cpu", precision="float64")
    probes = Probes(case, sim.params.consts.n0)
    for _ in range(warmup):
        sim.step()
        probes.sample_on(sim.backend, sim.state)
    step_s, row_s = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        sim.step()
        t1 = time.perf_counter()
        probes.sample_on(sim.backend, sim.state)
        t2 = time.perf_counter()
        step_s.append(t1 - t0)
        row_s.append(t2 - t1)
    step, row = statistics.median(step_s), statistics.median(row_s)
    return {"case": str(Path(case_path).resolve().relative_to(ROOT)) if Path(case_path).resolve().is_relative_to(ROOT)
            else case_path, "l0": case.l0, "particles": sim.particles.n, "threads": numba.get_num_threads(),
            "pressure_probes": len(probes.pressure), "level_gauges": len(probes.levels), "steps": steps,
            "warmup": warmup, "step_s_median": step, "probe_row_s_median": row, "row_over_step": row / step,
            "us_per_particle_step": step / sim.particles.n * 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "bend" / "h058.toml"))
    ap.add_argument("--spacing", type=float, default=0.0387)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--json", default=str(HERE / "results" / "probe_cost.json"))
    a = ap.parse_args()
    from mpsflow.runner import git_commit, machine_info

    r = measure(a.case, a.spacing, a.warmup, a.steps)
    r.update(date=time.strftime("%Y-%m-%d"), commit=git_commit(), machine=machine_info(),
             command="python benchmarks/probe_cost.py" + (f" --spacing {a.spacing:g}" if a.spacing else "")
             + (f" --steps {a.steps}" if a.steps != 30 else ""))
    Path(a.json).write_text(json.dumps(r, indent=2) + "\n")
    print(json.dumps({k: r[k] for k in ("particles", "threads", "pressure_probes", "level_gauges", "step_s_median",
                                        "probe_row_s_median", "row_over_step")}))


if __name__ == "__main__":
    main()
