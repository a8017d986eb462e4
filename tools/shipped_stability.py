"""Every shipped case under the default scheme, to its own end time: does it run through?

    python tools/shipped_stability.py [--jobs 2] [--only NAME,...]

Each case in cases/ and cases/meshes/ that names no scheme (so it runs the default) is run on the
CPU, one thread a run, at its own spacing, or at COARSE's where the shipped one is a benchmark
resolution (stated in the table; none now), to its time.end_time with the stability checks of a run
(``run.check_stability``). Writes docs/notes/pressure/shipped_stability.json: per case the spacing,
particles, steps, status ('done' or where it went unstable), the largest speed and the wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "notes" / "pressure" / "shipped_stability.json"
#: Cases whose shipped spacing is a benchmark's (hundreds of thousands of particles): run at this l0 [m].
COARSE: dict[str, float] = {}
#: Cases run elsewhere to their end time under the default: not repeated here.
ELSEWHERE = {"dambreak_3d": "tools/pressure_remedies.py, task dambreak_3d_15 (l0 = 1.5 cm to its end time, 1 s)"}


def cases() -> list[Path]:
    import tomllib

    out = []
    for p in sorted((ROOT / "cases").glob("*.toml")) + sorted((ROOT / "cases" / "meshes").glob("*.toml")):
        if "scheme" not in tomllib.loads(p.read_text()).get("method", {}):
            out.append(p)
    return out


def one(path: str) -> dict:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    sys.path.insert(0, str(ROOT / "src"))
    import numba

    numba.set_num_threads(1)
    from mpsflow.config import load_case
    from mpsflow.runner import check_stability, make_simulation

    name = Path(path).stem
    case = load_case(path, spacing=COARSE.get(name))
    t0 = time.perf_counter()
    sim = make_simulation(case, "cpu", "float64")
    res = {"case": str(Path(path).relative_to(ROOT)), "l0": case.l0, "dt": case.time["dt"],
           "end_time": case.time["end_time"], "particles": int(sim.particles.n), "scheme": case.method["scheme"],
           "sound_speed": case.method["sound_speed"], "bulk_viscosity": case.method["bulk_viscosity"],
           "status": "done", "max_speed": 0.0}
    end = case.time["end_time"]
    try:
        while sim.time < end - 0.5 * sim.params.dt:
            st = sim.step()
            check_stability(sim, st)
            res["max_speed"] = max(res["max_speed"], float(st.max_speed))
    except Exception as e:  # an unstable case is a result
        res["status"] = f"unstable at t = {sim.time:.4g} s: {e}"
    res["steps"], res["t_reached"], res["wall_s"] = sim.step_count, sim.time, time.perf_counter() - t0
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only")
    a = ap.parse_args(argv)
    todo = [str(p) for p in cases() if (not a.only or p.stem in a.only.split(",")) and p.stem not in ELSEWHERE]
    have = json.loads(OUT.read_text())["runs"] if OUT.exists() else {}
    with ProcessPoolExecutor(a.jobs) as ex:
        for r in ex.map(one, todo):
            have[Path(r["case"]).stem] = r
            print(f"{r['case']}: {r['status'][:100]} ({r['steps']} steps, {r['particles']} particles, "
                  f"{r['wall_s']:.0f} s)", flush=True)
    OUT.write_text(json.dumps({"command": "python tools/shipped_stability.py", "runs": have, "elsewhere": ELSEWHERE},
                              indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
