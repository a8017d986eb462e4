"""What writing particle files costs a run: frames written in the run's thread against frames
written by a second thread while the run goes on (output.RunWriter(background=True)), interleaved.

    python benchmarks/frame_writing.py [--case cases/dambreak_3d.toml] [--steps 40] [--every 5]
                                       [--threads 2] [--repeat 3]
                                       [--json benchmarks/results/frame_writing.json]

Each repeat runs, in one process (compiled once, untimed), three ``mpsflow run``s of ``--steps``
steps: no particle output but the first and last frames ("none"), a frame every ``--every``
steps written in the run's thread ("in the run's thread"), and the same frames written in the
background ("background"). Reported: each run's wall time, the medians, and the cost per frame
beyond "none" (the extra frames' share of the wall time). The files of the two writing modes
are compared byte for byte.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="cases/dambreak_3d.toml")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=str(HERE / "results" / "frame_writing.json"))
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT / "src"))
    import os

    os.environ["MPSFLOW_SHARE_THREADS"] = "0"
    from mpsflow.config import load_case
    from mpsflow.runner import git_commit, machine_info, run_case

    def once(mode: str, out: Path) -> float:
        case = load_case(ROOT / a.case)
        dt = case.time["dt"]
        every = a.steps * dt * 10 if mode == "none" else a.every * dt
        case.time["output_interval"] = every
        case.time["checkpoint_interval"] = a.steps * dt * 10  # the first and the last
        t0 = time.perf_counter()
        run_case(case, out, steps=a.steps, threads=a.threads, progress=False, log=lambda *x: None,
                 background_frames=(mode == "background"))
        return time.perf_counter() - t0

    modes = ["none", "in the run's thread", "background"]
    wall = {m: [] for m in modes}
    frames = {}
    same = None
    with tempfile.TemporaryDirectory() as tmp:
        once("none", Path(tmp) / "warm")  # compile
        for k in range(a.repeat):
            for m in modes:
                out = Path(tmp) / f"{k}_{modes.index(m)}"
                wall[m].append(once(m, out))
                frames[m] = len(list((out / "vtk").glob("*.vtu")))
                print(f"repeat {k + 1}: {m:20s} {wall[m][-1]:.2f} s, {frames[m]} frames", flush=True)
            a_dir, b_dir = Path(tmp) / f"{k}_1", Path(tmp) / f"{k}_2"
            names = sorted(p.name for p in (a_dir / "vtk").glob("*.vtu"))
            match = all(filecmp.cmp(a_dir / "vtk" / n, b_dir / "vtk" / n, shallow=False) for n in names) and \
                filecmp.cmp(a_dir / "particles.pvd", b_dir / "particles.pvd", shallow=False)
            same = match if same is None else same and match
    med = {m: statistics.median(v) for m, v in wall.items()}
    extra = frames["in the run's thread"] - frames["none"]
    doc = {"benchmark": "frame_writing", "date": time.strftime("%Y-%m-%d"), "commit": git_commit(),
           "command": "python benchmarks/frame_writing.py " + " ".join(sys.argv[1:]), "case": a.case,
           "steps": a.steps, "every": a.every, "threads": a.threads, "repeat": a.repeat, "machine": machine_info(),
           "files_identical": same,
           "modes": {m: {"wall_s": wall[m], "median_s": med[m], "frames": frames[m],
                         "per_extra_frame_s": None if m == "none" else (med[m] - med["none"]) / max(extra, 1)}
                     for m in modes}}
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    for m in modes:
        f = doc["modes"][m]["per_extra_frame_s"]
        print(f"{m:20s} median {med[m]:.2f} s" + ("" if f is None else f", {f:.2f} s per extra frame"))
    print(f"files identical: {same}; wrote {a.json}")


if __name__ == "__main__":
    main()
