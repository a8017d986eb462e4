"""Particle files: the compressed VTU writer (meshio, zlib at output.ZLIB_LEVEL) against the hand-written one it replaced.

    python benchmarks/vtu_writer.py [--steps 200] [--repeat 3] [--base bf897f6]
                                    [--json benchmarks/results/vtu_writer.json]

Runs ``cases/dambreak_3d.toml`` (about 300 k particles) for ``--steps`` steps so that the frame
holds a flowing state (velocities, pressures, a free surface), then writes that frame with each
writer, interleaved, ``--repeat`` times: bytes per frame and seconds per frame (median). The old
writer is read from the commit ``--base`` (``git show``), not copied. The new file is read back
with VTK's own reader (``vtk``, when installed) and compared with the particles.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def old_writer(base: str):
    """``vtu_bytes`` of the output module at commit ``base`` (the inline base64 writer)."""
    src = subprocess.run(["git", "show", f"{base}:src/mpsflow/output.py"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    src = src.replace("from .particles import ParticleSet", "from mpsflow.particles import ParticleSet")
    ns: dict = {"__name__": "old_output"}
    exec(compile(src, f"{base}:output.py", "exec"), ns)
    return ns["vtu_bytes"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--base", default="bf897f6")
    ap.add_argument("--json", default=str(HERE / "results" / "vtu_writer.json"))
    a = ap.parse_args()
    from mpsflow.config import load_case
    from mpsflow.output import ZLIB_LEVEL, write_particles_vtu
    from mpsflow.runner import git_commit, machine_info, make_simulation

    case = load_case(ROOT / "cases" / "dambreak_3d.toml")
    sim = make_simulation(case)
    for _ in range(a.steps):
        sim.step()
    p = sim.fetch()
    vtu_bytes = old_writer(a.base)
    new = f"meshio (binary, zlib level {ZLIB_LEVEL})"
    res = {"hand-written (inline base64, uncompressed)": [], new: []}
    size = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            data = vtu_bytes(p)
            (Path(tmp) / "old.vtu").write_bytes(data)
            res["hand-written (inline base64, uncompressed)"].append(time.perf_counter() - t0)
            size["hand-written (inline base64, uncompressed)"] = (Path(tmp) / "old.vtu").stat().st_size
            t0 = time.perf_counter()
            write_particles_vtu(Path(tmp) / "new.vtu", p)
            res[new].append(time.perf_counter() - t0)
            size[new] = (Path(tmp) / "new.vtu").stat().st_size
        check = None
        try:
            from vtk import vtkXMLUnstructuredGridReader
            from vtk.util.numpy_support import vtk_to_numpy

            r = vtkXMLUnstructuredGridReader()
            r.SetFileName(str(Path(tmp) / "new.vtu"))
            r.Update()
            g = r.GetOutput()
            pts = vtk_to_numpy(g.GetPoints().GetData())
            pr = vtk_to_numpy(g.GetPointData().GetArray("pressure"))
            check = bool(np.array_equal(pts, p.pos.T) and np.array_equal(pr, p.pressure.astype(np.float32)))
        except ImportError:
            pass
    doc = {"benchmark": "vtu_writer", "date": time.strftime("%Y-%m-%d"), "commit": git_commit(),
           "command": "python benchmarks/vtu_writer.py " + " ".join(sys.argv[1:]), "case": "cases/dambreak_3d.toml", "steps": a.steps,
           "particles": int(p.n), "base": a.base, "machine": machine_info(), "vtk_reader_matches": check,
           "results": [{"writer": k, "bytes": size[k], "mb": size[k] / 1e6, "seconds": v, "median_s": statistics.median(v)}
                       for k, v in res.items()]}
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    for row in doc["results"]:
        print(f"{row['writer']}: {row['mb']:.1f} MB, {row['median_s']:.2f} s per frame")
    print(f"VTK's reader matches: {check}; wrote {a.json}")


if __name__ == "__main__":
    main()
