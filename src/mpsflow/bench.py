"""``mpsflow bench``: the paper's Table 3 (CPU against GPU) on the present hardware.

Each device runs in its own process (Numba's CPU thread pool is fixed per process): ``cpu1`` one
core, ``cpu`` all cores, ``cuda`` the GPU. A device that is absent is reported as absent, with
the reason. Timed: ``--steps`` steps after ``--warmup`` steps (JIT compilation excluded).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

PAPER = {  # Lu, Zhao & Wan (2021), Tables 2-3: 1000 steps of the 0.58 m bend case, 1,386,321 particles
    "particles": 1_386_321,
    "cpu1": ("1 core, Intel E5-2670 (MLParticle-SJTU)", 40.17),
    "cpu": ("10 cores, Intel E5-2670", 5.00),
    "cuda": ("NVIDIA Tesla K40 (MPSGPU-SJTU, CUDA 7.0)", 1.17),
}


def measure(case_path, device, spacing=None, steps=20, warmup=5, precision="float64", sets=()) -> dict:
    """Time ``steps`` steps of a case on one device (in this process)."""
    import numba
    import numpy as np

    from .config import load_case
    from .runner import make_simulation

    case = load_case(case_path, overrides=list(sets), spacing=spacing)
    sim = make_simulation(case, device="cuda" if device == "cuda" else "cpu", precision=precision)
    for _ in range(warmup):
        sim.step()
    for k in sim.stage_seconds:
        sim.stage_seconds[k] = 0.0
    iters, reused = [], 0
    t0 = time.perf_counter()
    for _ in range(steps):
        st = sim.step()
        iters.append(st.ppe_iterations)
        reused += st.neighbour_list_reused
    wall = time.perf_counter() - t0
    n = sim.particles.n
    from .runner import cpu_model

    hw = getattr(sim.backend, "device_name", None) or cpu_model()
    return {"device": device, "hardware": hw, "threads": numba.get_num_threads() if device != "cuda" else None,
            "particles": n, "steps": steps, "warmup": warmup, "precision": precision,
            "seconds_per_step": wall / steps, "us_per_particle_step": wall / steps / n * 1e6,
            "ppe_iterations_mean": float(np.mean(iters)),
            "hours_per_1000_steps": wall / steps * 1000 / 3600,
            "hours_per_1000_steps_at_paper_size": wall / steps * 1000 / 3600 * PAPER["particles"] / n,
            "ppe_iterations_max": int(np.max(iters)), "counts": sim.particles.counts(),
            "us_per_particle_ppe_iteration": sim.stage_seconds["ppe_solve"] / max(sum(iters), 1) / n * 1e6,
            "stage_share": {k: v / total for k, v in sim.stage_seconds.items()} if (total := sum(sim.stage_seconds.values())) else {},
            "neighbour_list_reused_share": reused / max(steps, 1), "max_speed_end": sim.last.max_speed,
            "sim_time_reached": sim.time}


def _child(args) -> dict:
    env = dict(os.environ)
    precision = args.precision if args.device_one == "cuda" else "float64"  # the CPU computes in float64
    cmd = [sys.executable, "-m", "mpsflow.bench", "--child", args.case, "--device", args.device_one,
           "--steps", str(args.steps), "--warmup", str(args.warmup), "--precision", precision]
    if args.spacing:
        cmd += ["--spacing", str(args.spacing)]
    for s in args.set:
        cmd += ["--set", s]
    if args.device_one == "cpu1":
        env["NUMBA_NUM_THREADS"] = "1"
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["failed"])[-1]
        return {"device": args.device_one, "absent": last}
    return json.loads(r.stdout.strip().splitlines()[-1])


def table(rows: list[dict]) -> str:
    out = ["| device | hardware | particles | s / step | µs / particle-step | PPE it / step | 1000 steps [h] | at 1.39 M particles [h] | paper [h] |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        paper_hw, paper_h = PAPER.get(r["device"], ("", float("nan")))
        paper = f"{paper_h:.2f} ({paper_hw})"
        if "absent" in r:
            out.append(f"| {r['device']} | absent: {r['absent']} | | | | | | | {paper} |")
            continue
        hw = r["hardware"] + (f", {r['threads']} thread(s)" if r.get("threads") else "")
        out.append(f"| {r['device']} | {hw} | {r['particles']:,} | {r['seconds_per_step']:.3f} | "
                   f"{r['us_per_particle_step']:.3f} | {r['ppe_iterations_mean']:.1f} | {r['hours_per_1000_steps']:.3f} | "
                   f"{r['hours_per_1000_steps_at_paper_size']:.3f} | {paper} |")
    return "\n".join(out)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="mpsflow bench", description=__doc__.split("\n")[0])
    add_arguments(ap)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--device", dest="device_one", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.case, args.device_one, args.spacing, args.steps, args.warmup, args.precision, args.set)))
        return 0
    return run_bench(args)


def add_arguments(ap):
    ap.add_argument("case", help="case file (TOML)")
    ap.add_argument("--steps", type=int, default=20, help="timed steps per device (default 20)")
    ap.add_argument("--warmup", type=int, default=5, help="untimed steps first (JIT compilation; default 5)")
    ap.add_argument("--spacing", type=float, help="particle spacing l0 [m] (dt scaled with it)")
    ap.add_argument("--devices", default="cpu1,cpu,cuda", help="comma list of cpu1 (one core), cpu (all cores), cuda")
    ap.add_argument("--precision", default="float64", choices=("float64", "float32"), help="CUDA precision")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a case value")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON to FILE (default: none)")


def run_bench(args) -> int:
    from .backends import cuda_available
    from .config import CaseError, load_case
    from .runner import git_commit, machine_info

    try:
        if args.steps < 1 or args.warmup < 0:
            raise CaseError(f"--steps/--warmup: [steps] at least 1 timed step and 0 or more warm-up steps, got "
                            f"--steps {args.steps} --warmup {args.warmup}")
        load_case(args.case, overrides=args.set, spacing=args.spacing)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = []
    for dev in [d.strip() for d in args.devices.split(",") if d.strip()]:
        if dev not in ("cpu1", "cpu", "cuda"):
            print(f"error: [--devices] unknown device {dev!r}; use cpu1, cpu, cuda", file=sys.stderr)
            return 2
        if dev == "cuda" and not cuda_available():
            rows.append({"device": "cuda", "absent": "no usable CUDA GPU (numba.cuda.is_available() is False)"})
        else:
            args.device_one = dev
            rows.append(_child(args))
        print(f"{dev}: " + ("absent: " + rows[-1]["absent"] if "absent" in rows[-1] else
                            f"{rows[-1]['seconds_per_step']:.3f} s/step"), file=sys.stderr, flush=True)
    text = table(rows)
    print(text)
    doc = {"case": args.case, "spacing": args.spacing, "date": time.strftime("%Y-%m-%d %H:%M:%S"),
           "command": "mpsflow " + " ".join(sys.argv[1:]), "commit": git_commit(), "machine": machine_info(), "paper": PAPER, "results": rows, "markdown": text}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
