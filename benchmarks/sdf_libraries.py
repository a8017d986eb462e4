"""Signed distance of a million points to a mesh: libigl (the one mpsflow uses) against trimesh.

    python benchmarks/sdf_libraries.py [--points 1000000] [--trimesh-points 20000]
                                       [--json benchmarks/results/sdf_libraries.json]

Three meshes (a box, 12 triangles; a cylinder, 512; a sphere, 20,480), random points in a cube
around them. libigl: the full signed distance (pseudonormal sign) and the banded query mpsflow
makes (exact within ±0.05 of the surface, the rest NaN); trimesh's ``proximity.signed_distance``
(needs rtree) on ``--trimesh-points`` points, scaled to ``--points``; the largest difference
between the two on those points is recorded.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--trimesh-points", type=int, default=20_000)
    ap.add_argument("--json", default=str(HERE / "results" / "sdf_libraries.json"))
    a = ap.parse_args()
    import igl
    import trimesh

    from mpsflow.runner import git_commit, machine_info

    rng = np.random.default_rng(0)
    rows = []
    for name, m in (("box", trimesh.creation.box(extents=(1, 1, 1))),
                    ("cylinder", trimesh.creation.cylinder(radius=0.3, height=1.0, sections=128)),
                    ("sphere", trimesh.creation.icosphere(subdivisions=5, radius=0.4))):
        V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
        P = rng.uniform(-0.7, 0.7, (a.points, 3))
        t0 = time.perf_counter()
        S = igl.signed_distance(P, V, F, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL)[0]
        t_full = time.perf_counter() - t0
        t0 = time.perf_counter()
        igl.signed_distance(P, V, F, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL, lower_bound=-0.05, upper_bound=0.05)
        t_band = time.perf_counter() - t0
        row = {"mesh": name, "triangles": len(F), "points": a.points, "libigl_full_s": t_full, "libigl_band_s": t_band}
        try:
            q = P[:a.trimesh_points]
            t0 = time.perf_counter()
            s_tm = trimesh.proximity.signed_distance(m, q)
            row["trimesh_s_scaled"] = (time.perf_counter() - t0) * a.points / len(q)
            row["max_difference"] = float(np.abs(-s_tm - S[:len(q)]).max())
        except ImportError as e:  # trimesh's proximity needs rtree
            row["trimesh_s_scaled"] = None
            row["trimesh_error"] = str(e)
        rows.append(row)
        print(row, flush=True)
    doc = {"benchmark": "sdf_libraries", "date": time.strftime("%Y-%m-%d"), "commit": git_commit(),
           "command": "python benchmarks/sdf_libraries.py", "machine": machine_info(), "results": rows}
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
