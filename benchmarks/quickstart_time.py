"""Time the README's main job (its first quick-start command, after the install): run + plot.

    python benchmarks/quickstart_time.py [--out runs/bend_h058] [--json benchmarks/results/quickstart.json]

Runs exactly the quick start's ``mpsflow run ... && mpsflow plot ...`` (the folder is replaced
only if an earlier quick start wrote it) and records the wall time, the particle count and the
time step the run used, for the README (tools/docs_numbers.py).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASE, SPACING, END = "cases/bend/h058.toml", 0.058, 8.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/bend_h058")
    ap.add_argument("--json", default=str(HERE / "results" / "quickstart.json"))
    a = ap.parse_args()
    run = ["mpsflow", "run", CASE, "--out", a.out, "--spacing", str(SPACING), "--end-time", f"{END:g}"]
    if (ROOT / a.out / ".mpsflow-run").exists():
        run.append("--overwrite")
    t0 = time.perf_counter()
    for cmd in (run, ["mpsflow", "plot", a.out]):
        print("$ " + shlex.join(cmd), flush=True)
        subprocess.run(cmd, cwd=ROOT, check=True)
    wall = time.perf_counter() - t0
    from mpsflow.config import load_case
    from mpsflow.runner import git_commit, machine_info

    summary = json.loads((ROOT / a.out / "summary.json").read_text())
    case = load_case(ROOT / a.out / "case.toml")
    doc = {"benchmark": "quickstart", "command": "python benchmarks/quickstart_time.py " + " ".join(sys.argv[1:]),
           "date": time.strftime("%Y-%m-%d"), "commit": git_commit(), "machine": machine_info(),
           "case": CASE, "spacing": SPACING, "end_time": END, "out": a.out, "dt": case.time["dt"],
           "particles": summary["particles"]["total"], "wall_seconds": wall, "wall_minutes": wall / 60.0,
           "run_wall_seconds": summary.get("wall_time_s")}
    Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"{wall / 60:.1f} minutes; wrote {a.json}")


if __name__ == "__main__":
    main()
