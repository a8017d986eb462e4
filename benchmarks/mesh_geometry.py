"""The geometry from meshes against the box path: the paper's bend at its spacing (1.4 M particles).

    python benchmarks/mesh_geometry.py [--repeat 3] [--spacing 0.015]
                                       [--json benchmarks/results/mesh_geometry.json]

Builds the particles of ``cases/bend/h058.toml`` ([bend], boxes) and of ``cases/meshes/bend_h058.toml``
(the same tank as one mesh, ``bend_tank.stl``), interleaved, ``--repeat`` times each in this
process (mesh loading included: the case is loaded each time), and reports the wall times
(median), the particle counts and the numba threads. The target: under 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASES = {"box path ([bend])": ROOT / "cases" / "bend" / "h058.toml",
         "mesh path (bend_tank.stl)": ROOT / "cases" / "meshes" / "bend_h058.toml"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--spacing", type=float, default=None, help="default: the cases' own (0.015 m)")
    ap.add_argument("--json", default=str(HERE / "results" / "mesh_geometry.json"))
    a = ap.parse_args()
    import numba

    from mpsflow.config import load_case
    from mpsflow.geometry import build_particles
    from mpsflow.runner import git_commit, machine_info

    times = {k: [] for k in CASES}
    counts = {}
    for _ in range(a.repeat):
        for label, path in CASES.items():
            t0 = time.perf_counter()
            case = load_case(path, spacing=a.spacing)
            particles, _ = build_particles(case)
            times[label].append(time.perf_counter() - t0)
            counts[label] = {k: int(v) for k, v in particles.counts().items()}
            print(f"{label}: {times[label][-1]:.2f} s, {counts[label]['total']:,} particles", flush=True)
    doc = {"benchmark": "mesh_geometry", "date": time.strftime("%Y-%m-%d"), "commit": git_commit(),
           "command": "python benchmarks/mesh_geometry.py" + (f" --spacing {a.spacing}" if a.spacing else ""),
           "spacing": load_case(CASES["box path ([bend])"], spacing=a.spacing).l0, "threads": numba.get_num_threads(),
           "machine": machine_info(),
           "results": [{"path": k, "cases_file": str(CASES[k].relative_to(ROOT)), "seconds": times[k],
                        "median_s": statistics.median(times[k]), "particles": counts[k]} for k in CASES]}
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
