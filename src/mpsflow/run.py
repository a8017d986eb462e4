"""A whole run: build the particles, step to the end, write outputs, probes and the summary."""

from __future__ import annotations

import json
import math
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .config import Case
from .geometry import build_tank
from .output import RunWriter, atomic_write
from .probes import Probes
from .timestep import STAGES, Simulation


class RunError(RuntimeError):
    """A run could not start or had to stop (bad output folder, unstable simulation)."""


def prepare_out_dir(out: Path, overwrite: bool) -> None:
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise RunError(f"{out}: output folder exists and is not empty; pass --overwrite to replace it")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def machine_info() -> dict:
    import numba

    return {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__,
            "machine": platform.machine(), "processor": platform.processor() or platform.machine(),
            "cpus": __import__("os").cpu_count(), "platform": platform.platform()}


def make_simulation(case: Case, device: str = "cpu", precision: str = "float64") -> Simulation:
    """Particles of ``case`` on ``device``, with number density and surface flags at t = 0."""
    from .backends import make_backend

    particles, domain = build_tank(case)
    sim = Simulation(case, particles, domain, backend=make_backend(device, precision))
    sim.initialise_pressure()
    return sim


def run_case(case: Case, out: Path, steps: int | None = None, end_time: float | None = None,
             device: str = "cpu", precision: str = "float64", threads: int | None = None,
             progress: bool = True, overwrite: bool = False, log=print) -> dict:
    """Simulate ``case`` and write its outputs under ``out``. Returns the summary dict."""
    import numba

    from .backends import make_backend

    if threads:
        numba.set_num_threads(int(threads))
    backend = make_backend(device, precision)
    particles, domain = build_tank(case)  # validation of geometry happens before anything is written
    out = Path(out)
    prepare_out_dir(out, overwrite)
    atomic_write(out / "case.toml", f"# case as run (from {case.path}; overrides: {case.overrides})\n" + case.to_toml())
    counts = particles.counts()
    summary = {
        "case": case.case["name"], "version": __version__, "device": backend.name, "precision": precision,
        "threads": numba.get_num_threads(),
        "particles": {k: counts[k] for k in ("fluid", "wall", "dummy", "total")},
        "steps": 0, "sim_time": 0.0, "wall_time_s": 0.0, "us_per_particle_step": None,
        "ppe_iterations_mean": None, "lost_particles": 0, "machine": machine_info(),
    }
    summary["device_name"] = getattr(backend, "device_name", platform.processor() or platform.machine())
    log(f"device: {backend.name} ({summary['device_name']}), precision {precision}, threads {summary['threads']}")
    log(f"{case.case['name']}: {counts['fluid']:,} fluid, {counts['wall']:,} wall, {counts['dummy']:,} dummy, "
        f"{counts['total']:,} total particles (l0 = {case.l0:g} m)")
    writer = RunWriter(out)
    dt = case.time["dt"]
    if steps is None:
        t_end = end_time if end_time is not None else case.time["end_time"]
        steps = int(math.floor(t_end / dt + 0.5))
    if steps == 0:
        writer.write_summary(summary)
        return summary

    sim = Simulation(case, particles, domain, backend=backend)
    sim.initialise_pressure()
    probes = Probes(case, sim.params.consts.n0)
    writer.probe_names = probes.names
    host = sim.fetch()
    writer.write_particles(host, 0.0)
    if probes.names:
        writer.add_probe_row(0.0, probes.sample(host))
    out_dt, probe_dt = case.time["output_interval"], case.time["probe_interval"]
    next_out, next_probe = out_dt, probe_dt
    iters = []
    logf = open(out / "log.txt", "w")
    logf.write(f"mpsflow {__version__} {case.case['name']} device={backend.name} threads={summary['threads']}\n")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", dynamic_ncols=True, file=sys.stderr)
    t_start = time.perf_counter()
    t_first = None
    try:
        for n in range(steps):
            st = sim.step()
            if n == 0:
                t_first = time.perf_counter()  # step 1 carries JIT compilation: timed apart
            iters.append(st.ppe_iterations)
            if not math.isfinite(st.max_speed):
                raise RunError(f"step {st.step} (t = {st.time:.6g} s): non-finite velocity; the run is unstable")
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"t={st.time:.4f}s ppe={st.ppe_iterations} C={st.courant:.3f}", refresh=False)
            due_out = st.time >= next_out - 0.5 * dt or n == steps - 1
            due_probe = probes.names and (st.time >= next_probe - 0.5 * dt or n == steps - 1)
            if due_out or due_probe:
                host = sim.fetch()
                if due_probe:
                    writer.add_probe_row(st.time, probes.sample(host))
                    while next_probe <= st.time + 0.5 * dt:
                        next_probe += probe_dt
                if due_out:
                    writer.write_particles(host, st.time)
                    writer.write_probes()
                    while next_out <= st.time + 0.5 * dt:
                        next_out += out_dt
                    logf.write(json.dumps(st.__dict__) + "\n")
                    logf.flush()
    finally:
        if bar is not None:
            bar.close()
        logf.close()
    t_end_wall = time.perf_counter()
    timed_steps = max(steps - 1, 1)
    timed = (t_end_wall - t_first) if steps > 1 else (t_end_wall - t_start)
    total_stage = sum(sim.stage_seconds.values()) or 1.0
    summary.update({
        "steps": steps, "sim_time": sim.time, "wall_time_s": t_end_wall - t_start,
        "first_step_s": (t_first or t_end_wall) - t_start,
        "us_per_particle_step": timed / (counts["total"] * timed_steps) * 1e6,
        "ppe_iterations_mean": float(np.mean(iters)), "ppe_iterations_max": int(np.max(iters)),
        "lost_particles": sim.last.lost_particles,
        "stage_share": {s: sim.stage_seconds[s] / total_stage for s in STAGES},
    })
    writer.write_probes()
    writer.write_summary(summary)
    log(f"done: {steps} steps to t = {sim.time:.4g} s in {summary['wall_time_s']:.1f} s; "
        f"{summary['us_per_particle_step']:.3f} µs per particle-step; PPE {summary['ppe_iterations_mean']:.1f} it/step; "
        f"lost particles: {summary['lost_particles']}")
    return summary
