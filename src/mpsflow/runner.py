"""A whole run: build (or restore) the particles, step to the end, write outputs, probes,
checkpoints and the summary; stop cleanly on a signal or when the simulation goes unstable."""

from __future__ import annotations

import json
import math
import platform
import signal
import sys
import time
from pathlib import Path

import numpy as np

from . import checkpoint
from ._version import __version__
from .threads import SHARE as thread_share
from .config import Case, CaseError, load_case, run_intervals
from .geometry import build_particles
from .motion import WallMotions
from .output import RunWriter, atomic_write
from .outdir import RunError, prepare as prepare_out_dir
from .particles import FLUID
from .probes import CentrelineProfiles, Probes
from .surfaces import solid_surfaces
from .timestep import STAGES, Simulation


class Unstable(RuntimeError):
    """The simulation went unstable; the message names step, time, particle and cause."""


class Interrupted(RuntimeError):
    """SIGINT/SIGTERM: the run stopped after a checkpoint."""

    def __init__(self, msg, signum):
        super().__init__(msg)
        self.signum = signum


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else what platform knows."""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def git_commit() -> str | None:
    """The commit of mpsflow's own checkout (with ``+`` when it has changes), or None when it is
    not run from a git checkout (an installed copy)."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                              timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return head.stdout.strip() + ("+" if dirty.stdout.strip() else "")


def machine_info() -> dict:
    import os

    import numba

    return {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__,
            "machine": platform.machine(), "cpu": cpu_model(), "cpus": os.cpu_count(),
            "platform": platform.platform()}


def make_simulation(case: Case, device: str = "cpu", precision: str = "float64") -> Simulation:
    """Particles of ``case`` on ``device``, with number density and surface flags at t = 0."""
    from .backends import make_backend

    particles, domain = build_particles(case)
    sim = Simulation(case, particles, domain, backend=make_backend(device, precision))
    sim.initialise_pressure()
    return sim


def copy_case_files(case: Case, out: Path) -> list:
    """The files a case names, motion tables (docs/method.md §6) into ``out/motion/`` and meshes
    into ``out/meshes/``, and the case's paths to those copies (relative to ``out``), so that the
    run folder's case.toml (a resumed run's case) holds all it needs. Returns (case entry, key,
    copy) triples."""
    import shutil

    from .motion import table_files

    entries = [(sec, j, "table", "motion") for sec, j in table_files(case.data)]
    if case.tank.get("enabled") and case.tank.get("mesh"):
        entries.append(("tank", None, "mesh", "meshes"))
    entries += [(sec, j, "mesh", "meshes") for sec in ("fluid", "solid")
                for j, e in enumerate(case.data[sec]) if e.get("mesh")]
    copies = []
    for section, j, key, folder in entries:
        entry = case.data[section] if j is None else case.data[section][j]
        src = Path(entry[key])
        if not src.is_absolute():
            src = Path(case.path).parent / src
        name = f"{section}{'' if j is None else j}_{src.name}"
        (out / folder).mkdir(exist_ok=True)
        shutil.copyfile(src, out / folder / name)
        entry[key] = f"{folder}/{name}"
        copies.append((entry, key, out / folder / name))
    return copies


def scheme_summary(case: Case) -> dict:
    """The pressure scheme as run: its name and the values it gave (docs/method.md §7, eq. 55)."""
    m = case.method
    keys = ("pressure_gradient", "divergence", "source", "laplacian", "shifting", "gamma", "sound_speed",
            "bulk_viscosity")
    return {"name": m["scheme"], **{k: m[k] for k in keys}}


def check_stability(sim: Simulation, st) -> None:
    """Raise :class:`Unstable` on NaN/Inf, a speed or Courant number over its limit, or a PPE solve
    that ended above its tolerance (iteration cap reached, or CG broke down)."""
    pm, m = sim.params, sim.case.method
    cause = None
    if not (math.isfinite(st.max_speed) and math.isfinite(st.ppe_residual)):
        cause = "non-finite velocity or pressure (NaN/Inf)"
    elif st.max_speed > m["speed_limit"]:
        cause = f"speed {st.max_speed:.3g} m/s above method.speed_limit = {m['speed_limit']:.3g} m/s"
    elif st.courant > m["courant_limit"]:
        cause = (f"Courant number {st.courant:.3g} above method.courant_limit = {m['courant_limit']:g} "
                 f"(reduce time.dt)")
    elif st.ppe_residual > pm.tol and st.ppe_iterations >= pm.max_iter:
        cause = (f"PPE not converged in {pm.max_iter} iterations (relative residual {st.ppe_residual:.2e} "
                 f"> {pm.tol:g})")
    elif st.ppe_residual > pm.tol:  # CG stopped early: p.Ap <= 0 or r.z <= 0 (pressure.py)
        cause = (f"PPE not converged: CG broke down after {st.ppe_iterations} iterations (relative residual "
                 f"{st.ppe_residual:.2e} > {pm.tol:g}; the pressure matrix is not positive definite)")
    if cause is None:
        return
    hint = ""
    if sim.case.method["pressure_gradient"] == "symmetric" and cause.startswith(("speed", "non-finite")):
        hint = (". The paper's symmetric gradient pumps the pressure at fine spacings (docs/method.md): try a "
                "smaller time.dt, a smaller method.gamma or method.pressure_gradient = \"minimum\"")
    p = sim.fetch()
    speed = np.sqrt((p.vel ** 2).sum(axis=0))
    speed[p.ptype != FLUID] = 0.0
    speed[~np.isfinite(speed)] = np.inf
    k = int(np.argmax(speed))
    raise Unstable(f"step {st.step} (t = {st.time:.6g} s): {cause}; fastest particle id {int(p.id[k])} at "
                   f"({', '.join(f'{x:.4g}' for x in p.pos[:sim.case.dim, k])}) m, |V| = {speed[k]:.4g} m/s{hint}")


def check_run_length(steps: int | None, end_time: float | None, names=("--steps", "--end-time")) -> None:
    """``steps`` >= 0 and ``end_time`` > 0 where given (:class:`CaseError` otherwise; ``names``:
    what the caller calls them, the CLI's flags or the API's arguments)."""
    if steps is not None and steps < 0:
        raise CaseError(f"{names[0]}: [steps] must be >= 0, got {steps}")
    if end_time is not None and not (math.isfinite(end_time) and end_time > 0):
        raise CaseError(f"{names[1]}: [end_time] must be > 0, got {end_time}")


def resumed_device(out: Path, meta: dict, device: str | None, precision: str | None) -> tuple[str, str]:
    """The device and precision a resumed run keeps: the run's own; a different one asked for is
    refused (:class:`CaseError`, exit 2)."""
    from .backends import cuda_available

    was_device, was_precision = meta.get("device", "cpu"), meta.get("precision", "float64")
    if precision is not None and precision != was_precision:
        raise CaseError(f"{out}: [--precision] the run was computed in {was_precision}; resume it without "
                        f"--precision (a resumed run keeps its precision)")
    if device is not None:
        asked = ("cuda" if cuda_available() else "cpu") if device == "auto" else device
        if asked != was_device:
            raise CaseError(f"{out}: [--device] the run was computed on {was_device}; resume it without --device "
                            f"(a resumed run keeps its device)")
    return was_device, was_precision


def run_case(case: Case | None, out: Path, steps: int | None = None, end_time: float | None = None,
             device: str | None = None, precision: str | None = None, threads: int | None = None,
             progress: bool = True, overwrite: bool = False, resume: bool = False, log=print,
             background_frames: bool = True) -> dict:
    """Simulate ``case`` (or resume the run in ``out``) and write its outputs. Returns the summary.

    ``steps`` / ``end_time`` limit the run, counted from t = 0 of the run (also when resuming).
    ``device`` / ``precision``: default cpu / float64; a resumed run keeps its own.
    ``background_frames``: particle files are written by a second thread while the run goes on
    (:class:`output.RunWriter`); the files are the same either way.
    """
    import numba

    from .backends import make_backend

    if threads:
        numba.set_num_threads(int(threads))
        thread_share.fix()
    changes_before = len(thread_share.changes)
    out = Path(out)
    case, restored, device, precision = _case_or_checkpoint(case, out, resume, device, precision, log)
    backend = make_backend(device, precision)
    particles, domain = build_particles(case)  # validates the geometry before anything is written
    dt = case.time["dt"]
    if steps is None:
        t_end = end_time if end_time is not None else case.time["end_time"]
        steps = int(math.floor(t_end / dt + 0.5))
    if not resume:
        _prepare_folder(case, out, steps, overwrite)
    counts = particles.counts()
    summary = _start_summary(case, backend, precision, counts, steps, numba.get_num_threads())
    _log_start(log, case, summary, counts, steps)
    writer = RunWriter(out, surfaces=lambda: solid_surfaces(case), motions=WallMotions(case),
                       background=background_frames)
    if steps == 0 and not resume:  # the geometry alone, to check in ParaView before a run
        writer.write_particles(particles, 0.0)
        writer.write_summary(summary)
        writer.close()
        return summary
    sim = _simulation(case, particles, domain, backend, restored)
    outputs = _Outputs(case, out, sim, writer, restored, backend.name, precision)
    status, error, signum, iters, first_step, t_start, t_first = _step_loop(
        sim, outputs, steps, progress, resume, summary["threads"])
    t_end_wall = time.perf_counter()
    if error is not None:
        summary["error"] = error
    summary.update(_final_summary(sim, outputs, status, iters, first_step, counts["total"], t_start, t_first,
                                  t_end_wall, thread_share.changes[changes_before:]))
    writer.write_probes()
    writer.write_summary(summary)
    if status == "unstable":
        ck = checkpoint.latest(out)
        raise Unstable(f"{summary['error']}. Outputs so far are in {out}"
                       + (f"; last good checkpoint: {ck}" if ck else ""))
    if status == "interrupted":
        raise Interrupted(f"interrupted by signal {signum} at step {sim.step_count} (t = {sim.time:.6g} s); "
                          f"checkpoint written. Resume with: mpsflow run --resume {out}", signum)
    done = sim.step_count - first_step
    log(f"done: {sim.step_count} steps to t = {sim.time:.4g} s in {summary['wall_time_s']:.1f} s; "
        + (f"{summary['us_per_particle_step']:.3f} µs per particle-step; " if done else "")
        + (f"PPE {summary['ppe_iterations_mean']:.1f} it/step; " if iters else "")
        + f"lost particles: {summary['lost_particles']}")
    return summary


def _case_or_checkpoint(case, out: Path, resume: bool, device, precision, log):
    """The case to run and, when resuming, the last checkpoint of ``out`` and the run's own
    device and precision."""
    restored = None
    if resume:
        ck = checkpoint.latest(out)
        if ck is None or not (out / "case.toml").exists():
            raise RunError(f"{out}: nothing to resume (no checkpoints/ or case.toml); start it with mpsflow run CASE --out {out}")
        case = load_case(out / "case.toml")
        restored = checkpoint.load(ck)
        device, precision = resumed_device(out, restored[2], device, precision)
        log(f"resuming {out} from {ck.name} (step {restored[2]['step']}, t = {restored[2]['time']:.6g} s)")
    return case, restored, device or "cpu", precision or "float64"


def _prepare_folder(case: Case, out: Path, steps: int, overwrite: bool) -> None:
    """A new run's folder: the intervals fixed, the folder made safe, the case's files copied and
    the case as run written (a resumed run reads it back)."""
    run_intervals(case, steps * case.time["dt"])  # written into case.toml: a resumed run keeps them
    prepare_out_dir(out, overwrite)
    copies = copy_case_files(case, out)
    atomic_write(out / "case.toml", f"# case as run (from {case.path}; overrides: {case.overrides})\n" + case.to_toml())
    for entry, key, copy in copies:  # this run reads the copies too
        entry[key] = str(copy.resolve())


def _start_summary(case: Case, backend, precision: str, counts: dict, steps: int, threads: int) -> dict:
    return {
        "case": case.case["name"], "version": __version__, "device": backend.name,
        "device_name": getattr(backend, "device_name", None) or cpu_model(),
        "precision": precision, "threads": threads,
        "particles": {k: counts[k] for k in ("fluid", "wall", "dummy", "total")},
        "status": "built", "steps": 0, "sim_time": 0.0, "wall_time_s": 0.0, "us_per_particle_step": None,
        "ppe_iterations_mean": None, "lost_particles": 0, "machine": machine_info(),
        "scheme": scheme_summary(case), "dt": case.time["dt"], "steps_planned": steps,
    }


def _log_start(log, case: Case, summary: dict, counts: dict, steps: int) -> None:
    """The start-up lines: the device, the particles, dt and the steps, the scheme's values."""
    log(f"device: {summary['device']} ({summary['device_name']}), precision {summary['precision']}, "
        f"threads {summary['threads']}")
    log(f"{case.case['name']}: {counts['fluid']:,} fluid, {counts['wall']:,} wall, {counts['dummy']:,} dummy, "
        f"{counts['total']:,} total particles (l0 = {case.l0:g} m); dt = {summary['dt']:g} s, {steps:,} steps")
    sc = summary["scheme"]
    log(f"scheme {sc['name']}: divergence {sc['divergence']}, gamma {sc['gamma']:g}"
        + (f", sound speed {sc['sound_speed']:.4g} m/s, bulk viscosity {sc['bulk_viscosity']:.4g} m^2/s"
           if sc["sound_speed"] > 0 else ", incompressible"))


def _simulation(case: Case, particles, domain, backend, restored) -> Simulation:
    """A new simulation with its t = 0 pressure, or the checkpoint's state restored."""
    if restored is None:
        sim = Simulation(case, particles, domain, backend=backend)
        check_stability(sim, sim.initialise_pressure())
        return sim
    p, order, meta = restored
    sim = Simulation(case, p, domain, backend=backend)
    sim.backend.set_cell_order(sim.state, order)
    sim.step_count, sim.time = int(meta["step"]), float(meta["time"])
    if "list" in meta:
        sim.restore_list_state(meta["list"], meta["pos_build"])
    return sim


class _Outputs:
    """What a run writes as it steps, on its schedules: particle frames, probe rows, the bend's
    centreline profiles, checkpoints (and the bookkeeping a resumed run needs to go on exactly)."""

    def __init__(self, case: Case, out: Path, sim: Simulation, writer: RunWriter, restored, device: str,
                 precision: str):
        self.case, self.out, self.sim, self.writer = case, out, sim, writer
        self.device, self.precision = device, precision
        self.probes = Probes(case, sim.params.consts.n0)
        writer.probe_names = self.probes.names
        self.profiles = CentrelineProfiles(case, self.probes) if case.bend.get("enabled") else None
        if self.profiles is not None and restored is not None:
            self.profiles.columns = {float(t): np.array(h, dtype=float) for t, h in restored[2].get("profiles", [])}
        self.t_out, self.t_probe, self.t_ckpt = (case.time[k] for k in ("output_interval", "probe_interval",
                                                                         "checkpoint_interval"))
        self.off_schedule = False  # the last frame was written only because the run stopped there
        if restored is None:
            writer.write_particles(sim.fetch(), 0.0)
            if self.probes.names:
                writer.add_probe_row(0.0, self.probes.sample_on(sim.backend, sim.state))
            self.next_out, self.next_probe, self.next_ckpt = self.t_out, self.t_probe, self.t_ckpt
            self.save_checkpoint()  # a last good state exists from the start
        else:
            meta = restored[2]
            writer.frames = [tuple(f) for f in meta["frames"]]
            if meta.get("last_frame_off_schedule") and writer.frames:
                # the frame the stopped run wrote at its last step is not on the output schedule: the
                # resumed run replaces it, so its outputs equal the uninterrupted run's
                (out / writer.frames.pop()[1]).unlink(missing_ok=True)
                writer.write_pvd()
            writer.probe_rows = meta["probe_rows"]
            self.next_out, self.next_probe, self.next_ckpt = meta["next_out"], meta["next_probe"], meta["next_ckpt"]

    def save_checkpoint(self) -> None:
        writer, sim, profiles = self.writer, self.sim, self.profiles
        writer.flush()  # the frames the checkpoint lists are on disk
        host = sim.fetch()
        list_meta, pos_build = sim.list_state()
        book = {"frames": writer.frames, "probe_rows": writer.probe_rows, "probe_names": writer.probe_names,
                "probe_width": 1 + len(writer.probe_names), "next_out": self.next_out, "next_probe": self.next_probe,
                "next_ckpt": self.next_ckpt, "last_frame_off_schedule": self.off_schedule, "device": self.device,
                "precision": self.precision, "list": list_meta,
                "profiles": [[t, [float(v) for v in h]] for t, h in profiles.columns.items()] if profiles else []}
        checkpoint.save(self.out, host, sim.backend.cell_order(sim.state), sim.step_count, sim.time, book,
                        self.case.time["checkpoint_keep"], pos_build=pos_build)

    def after_step(self, st, last: bool, stopping, logf) -> None:
        """The outputs due after step ``st`` (``last``: the run's last step; ``stopping()``: a signal
        came, so a checkpoint is written now)."""
        sim, writer, probes, profiles = self.sim, self.writer, self.probes, self.profiles
        dt = self.case.time["dt"]
        scheduled = st.time >= self.next_out - 0.5 * dt
        due_out = scheduled or last
        self.off_schedule = due_out and not scheduled
        due_probe = bool(probes.names) and st.time >= self.next_probe - 0.5 * dt
        due_profiles = profiles.due(st.time, dt) if profiles else []
        if due_probe:  # computed where the particles are (eqs. 42, 43): no download for a probe row
            writer.add_probe_row(st.time, probes.sample_on(sim.backend, sim.state))
            while self.next_probe <= st.time + 0.5 * dt:
                self.next_probe += self.t_probe
        if due_out or due_profiles:
            host = sim.fetch()
            for tp in due_profiles:
                profiles.sample(host, tp)
                atomic_write(self.out / "centreline_profiles.csv", profiles.csv())
            if due_out:
                writer.write_particles(host, st.time)
                writer.write_probes()
                while self.next_out <= st.time + 0.5 * dt:
                    self.next_out += self.t_out
                logf.write(json.dumps(st.__dict__) + "\n")
                logf.flush()
        if st.time >= self.next_ckpt - 0.5 * dt or last or stopping():
            while self.next_ckpt <= st.time + 0.5 * dt:
                self.next_ckpt += self.t_ckpt
            self.save_checkpoint()


def _step_loop(sim: Simulation, outputs: _Outputs, steps: int, progress: bool, resume: bool, threads: int):
    """Step to ``steps``, writing the outputs as they fall due; a signal stops the loop after a
    checkpoint, an instability ends it. Returns (status, error, signal, PPE iterations per step,
    the first step, the start time, the end of the first step)."""
    stop = {"signal": None}

    def on_signal(signum, frame):
        stop["signal"] = signum

    old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    iters, error = [], None
    first_step = sim.step_count
    todo = max(0, steps - sim.step_count)
    case = sim.case
    logf = open(outputs.out / "log.txt", "a")
    logf.write(f"mpsflow {__version__} {case.case['name']} device={outputs.device} threads={threads} "
               f"{'resume at step ' + str(sim.step_count) if resume else 'start'}\n")
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=steps, initial=sim.step_count, unit="step", dynamic_ncols=True, file=sys.stderr)
    t_start = time.perf_counter()
    t_first = None
    status = "finished"
    try:
        for n in range(todo):
            st = sim.step()
            if n == 0:
                t_first = time.perf_counter()  # the first step carries JIT compilation: timed apart
            iters.append(st.ppe_iterations)
            check_stability(sim, st)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"t={st.time:.4f}s ppe={st.ppe_iterations} C={st.courant:.3f}", refresh=False)
            outputs.after_step(st, n == todo - 1, lambda: stop["signal"] is not None, logf)
            if stop["signal"] is not None:
                status = "interrupted"
                break
    except Unstable as e:
        status, error = "unstable", str(e)
        logf.write(f"UNSTABLE: {e}\n")
    finally:
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        if bar is not None:
            bar.close()
        logf.close()
        outputs.writer.close()
    return status, error, stop["signal"], iters, first_step, t_start, t_first


def _final_summary(sim: Simulation, outputs: _Outputs, status: str, iters: list, first_step: int, n_tot: int,
                   t_start: float, t_first, t_end_wall: float, thread_changes) -> dict:
    """The summary's entries of a run that has stepped: status, times, cost, PPE, noise."""
    done = sim.step_count - first_step
    timed = (t_end_wall - t_first) / (done - 1) if done > 1 and t_first else ((t_end_wall - t_start) / max(done, 1))
    total_stage = sum(sim.stage_seconds.values()) or 1.0
    return {
        "status": status, "steps": sim.step_count, "sim_time": sim.time, "wall_time_s": t_end_wall - t_start,
        "first_step_s": (t_first or t_end_wall) - t_start, "steps_this_session": done,
        "us_per_particle_step": timed / n_tot * 1e6 if done else None,
        "ppe_iterations_mean": float(np.mean(iters)) if iters else None,
        "ppe_iterations_max": int(np.max(iters)) if iters else None,
        "lost_particles": sim.last.lost_particles,
        "thread_changes": [{"wall_s": t, "threads": n} for t, n in thread_changes],
        "stage_share": {s: sim.stage_seconds[s] / total_stage for s in STAGES},
        "pressure_noise": outputs.probes.noise_summary(outputs.writer.probe_rows, sim.case.time["noise_window"]),
    }
