"""Run a tiny case on the CPU and on the CUDA backend for a few steps; print the differences as JSON.

Run with NUMBA_ENABLE_CUDASIM=1 (no GPU needed) or on a real GPU.
    python tests/helpers/cuda_parity.py DIM STEPS [PRECISION [SOLVER]]
"""

import json
import os
import sys

import numpy as np
from numba import cuda

from mpsflow import backend_cuda
from mpsflow.backend_cuda import TPB, block_max_shared, block_sum_shared
from mpsflow.config import validate
from mpsflow.particles import FLUID
from mpsflow.runner import make_simulation


def tiny_case(dim: int, solver: str = "jacobi_cg"):
    """``solver``: a method.solver value, or 'mg_cg:LEVEL' with method.multigrid_particle_level,
    then any of these suffixes: '+mirror' method.free_surface = 'mirror'; '+kg' Khayyer & Gotoh's four models (eqs. 31-34); '+shift'
    method.shifting = 'fickian' (eqs. 37, 38); '+diff' method.pressure_gradient = 'difference' (eq. 39);
    '+wn' method.divergence = 'wall_normal' (eqs. 46-48); '+wnc'
    method.divergence = 'wall_normal_corrected' with method.source = 'mixed_bulk_surface' (eqs. 49, 50); '+mb' (after it)
    method.source = 'mixed_bulk' (eq. 45); '+comp' method.sound_speed = 20 m/s (eq. 51); '+bulk' that and method.bulk_viscosity = 0.3 m²/s (eq. 52); '+proj' method.initial_pressure = 'projected' (eq. 53); '+ds' method.dynamic_stabilisation with d = 0.95 l0 (eq. 40); '+mem' method.repulsion_memory = 0.8
    (eq. 41); '+dry' method.dry_walls = 'insulated' (eq. 54); '+moving' (2D) lifts a gate out of the water (an obstacle in linear motion) in a tank that
    oscillates sideways (harmonic); '+loads' the default scheme (docs/method.md eq. 55) in place of the paper's."""
    raw = _tiny_raw(dim)
    raw["method"]["scheme"] = "paper"  # the options below are each on top of the paper's scheme
    solver, *extras = solver.split("+")
    for extra in extras:
        if extra == "loads":
            raw["method"]["scheme"] = "loads"
        elif extra == "mirror":
            raw["method"]["free_surface"] = extra
        elif extra == "mb":
            raw["method"]["source"] = "mixed_bulk"
        elif extra == "wn":
            raw["method"]["divergence"] = "wall_normal"
        elif extra == "wnc":
            raw["method"] |= {"divergence": "wall_normal_corrected", "source": "mixed_bulk_surface"}
        elif extra == "comp":
            raw["method"]["sound_speed"] = 20.0
        elif extra == "bulk":
            raw["method"] |= {"sound_speed": 20.0, "bulk_viscosity": 0.3}
        elif extra == "proj":
            raw["method"]["initial_pressure"] = "projected"
        elif extra == "dry":
            raw["method"]["dry_walls"] = "insulated"
        elif extra == "kg":
            raw["method"] |= {"divergence": "hs", "source": "ecs", "laplacian": "hl", "pressure_gradient": "corrected"}
        elif extra == "shift":
            raw["method"]["shifting"] = "fickian"
        elif extra == "diff":
            raw["method"]["pressure_gradient"] = "difference"
        elif extra == "mem":
            raw["method"]["repulsion_memory"] = 0.8
        elif extra == "ds":
            raw["method"] |= {"dynamic_stabilisation": True, "ds_distance": 0.95}
        elif extra == "moving":
            raw["tank"] |= {"motion": "harmonic", "amplitude": 0.003, "period": 0.02, "axis": [1.0, 0.0]}
            raw["obstacle"] = [{"min": [0.05, 0.0], "max": [0.08, 0.10], "motion": "linear", "velocity": [0.0, 1.5]}]
        else:
            raise ValueError(f"unknown suffix +{extra}")
    solver, _, level = solver.partition(":")
    raw["method"]["solver"] = solver
    if level:
        raw["method"]["multigrid_particle_level"] = level
    return validate(raw)


def _tiny_raw(dim: int):
    if dim == 2:
        return {
            "case": {"dimension": 2, "spacing": 0.01, "name": "parity2d"},
            "time": {"dt": 0.0005, "end_time": 0.01},
            "method": {"reorder_interval": 2, "pressure_gradient": "minimum"},  # 3D: the default (symmetric)
            "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.12, 0.12]},
            "fluid": [{"min": [0.0, 0.0], "max": [0.05, 0.08]}],
        }
    return {
        "case": {"dimension": 3, "spacing": 0.01, "name": "parity3d"},
        "time": {"dt": 0.0005, "end_time": 0.01},
        "method": {"reorder_interval": 2},
        "tank": {"inner_min": [0.0, 0.0, 0.0], "inner_max": [0.05, 0.04, 0.05]},
        "fluid": [{"min": [0.0, 0.0, 0.0], "max": [0.04, 0.04, 0.04]}],
    }


#: What ``all`` prints, one JSON line each (benchmarks/gpu_check.sh keeps every one): a name, and
#: for a comparison (dim, precision, solver) run MPSFLOW_PARITY_STEPS steps (3) on both devices.
#: The mirror in 2D only: the 3D tiny block still has every pressure clipped to 0 at step 3.
ALL = [("reductions", ()), ("probes", ()), ("coincident", ()), ("transfers", ())] + [
    (f"{dim}d_{precision}_jacobi_cg", (dim, precision)) for precision in ("float64", "float32") for dim in (2, 3)] + [
    (f"{dim}d_{solver}", (dim, "float64", solver)) for dim in (2, 3) for solver in ("mg_cg", "mg_cg:v_cycle")] + [
    (f"{dim}d_{solver}", (dim, "float64", solver)) for dim, solver in (
        (2, "mg_cg+mirror"), (2, "mg_cg+moving+diff+ds"), (3, "mg_cg+wnc+mem"), (3, "mg_cg+kg+shift"),
        (2, "mg_cg+kg"), (2, "mg_cg+wnc+mb"), (3, "mg_cg+wnc"), (3, "mg_cg+wn"), (2, "mg_cg+moving+bulk+proj"),
        (2, "mg_cg+bulk+proj+kg"), (2, "mg_cg+moving+dry"), (2, "mg_cg+moving+loads"), (3, "mg_cg+loads"))]


def main():
    if sys.argv[1] == "reductions":
        print(json.dumps(check_block_reductions()))
        return
    if sys.argv[1] in ("probes", "probe_sums"):  # probe_sums: the random particles only
        print(json.dumps(check_probes(sys.argv[1] == "probes")))
        return
    if sys.argv[1] in ("coincident", "transfers"):
        print(json.dumps(check_coincident() if sys.argv[1] == "coincident" else check_transfers()))
        return
    if sys.argv[1] == "all":  # every check in one process (one JIT compilation): for real GPUs
        steps = int(os.environ.get("MPSFLOW_PARITY_STEPS", "3"))
        for name, args in ALL:
            d = {"reductions": check_block_reductions, "probes": check_probes, "coincident": check_coincident,
                 "transfers": check_transfers}[name]() if name in ("reductions", "probes", "coincident", "transfers") \
                else compare(args[0], steps, *args[1:])
            print(json.dumps({"line": name} | d), flush=True)
        return
    if sys.argv[1] == "batch":  # the suite's specs in one process (one import, one JIT): a JSON list of argv lists
        for spec in json.loads(sys.argv[2]):
            print(json.dumps({"spec": spec, "result": one(spec)}), flush=True)
        return
    print(json.dumps(one(sys.argv[1:])))


def one(argv):
    """The result of one check named as on the command line: a named check, or ``DIM STEPS
    [PRECISION [SOLVER]]``."""
    named = {"reductions": check_block_reductions, "coincident": check_coincident, "transfers": check_transfers,
             "probes": lambda: check_probes(True), "probe_sums": lambda: check_probes(False)}
    if argv[0] in named:
        return named[argv[0]]()
    dim, steps = int(argv[0]), int(argv[1])
    precision = argv[2] if len(argv) > 2 else "float64"
    solver = argv[3] if len(argv) > 3 else "jacobi_cg"
    return compare(dim, steps, precision, solver)


#: '+proj': the projected start's passes (eq. 53) on both devices are capped at this many; enough to run
#: every stage of a pass (the solve, both assemblies, the step w, the clipping) in the simulator
PARITY_PROJECTION_PASSES = 3


def compare(dim, steps, precision, solver="jacobi_cg"):
    from mpsflow.timestep import Simulation

    passes = Simulation.PROJECTION_PASSES
    if "+proj" in solver:
        Simulation.PROJECTION_PASSES = PARITY_PROJECTION_PASSES
    try:
        return _compare(dim, steps, precision, solver)
    finally:
        Simulation.PROJECTION_PASSES = passes


def _compare(dim, steps, precision, solver):
    case = tiny_case(dim, solver)
    out = {}
    results = {}
    for device in ("cpu", "cuda"):
        sim = make_simulation(case, device=device, precision=precision if device == "cuda" else "float64")
        start = sim.fetch()
        start_pos = start.pos[:, np.argsort(start.id)].copy()
        its = []
        for _ in range(steps):
            its.append(sim.step().ppe_iterations)
        p = sim.fetch()
        o = np.argsort(p.id)
        results[device] = (p.pos[:, o], p.vel[:, o], p.pressure[o], p.ptype[o], its, sim.backend.name,
                           p.free_surface[o])
        out[f"projection_steps_{device}"] = list(sim.projection_steps)
        if device == "cuda":
            moving = p.body[o] >= 0
            out["wall_travel"] = float(np.abs(p.pos[:, o][:, moving] - start_pos[:, moving]).max())
            out["list_regrowths"] = sim.state.list_regrowths
            out["list_width"] = sim.state.capacity
            fl = p.ptype[o] == 0
            sep = np.sqrt(((p.pos[:, o][:, fl, None] - p.pos[:, o][:, None, p.ptype[o] != 3]) ** 2).sum(axis=0))
            out["closest_pair_l0"] = float(np.where(sep > 0.0, sep, np.inf).min() / case.l0)
    (pc, vc, prc, tc, itc, _, fc), (pg, vg, prg, tg, itg, name, fg) = results["cpu"], results["cuda"]
    out |= {
        "threads_per_block": backend_cuda.TPB, "scan_threads": backend_cuda.SCAN_THREADS,
        "shared_memory_reductions": backend_cuda._block_sum is block_sum_shared,
        "particles": int(pc.shape[1]), "steps": steps, "backend": name, "precision": precision, "solver": solver,
        "max_abs_pos": float(np.abs(pc - pg).max()), "max_abs_vel": float(np.abs(vc - vg).max()),
        "max_abs_p": float(np.abs(prc - prg).max()), "p_scale": float(np.abs(prc).max()),
        "v_scale": float(np.abs(vc).max()), "types_equal": bool(np.array_equal(tc, tg)),
        "surface_equal": bool(np.array_equal(fc, fg)), "surface_particles": int(fc.sum()),
        "ppe_iterations_cpu": itc, "ppe_iterations_cuda": itg,
    }
    return out


@cuda.jit
def _reduce_kernel(x, out):
    i = cuda.grid(1)
    v = x[i] if i < x.shape[0] else 0.0
    block_sum_shared(v, out, 0)
    block_max_shared(v, out, 1)


def check_block_reductions():
    """The shared-memory block reductions used on real GPUs, run here in the simulator; a NaN in
    the middle of a block (and one at its first thread) must come out of the maximum as +inf."""
    x = np.random.default_rng(0).uniform(0, 1, 3 * TPB - 5)
    out = cuda.to_device(np.zeros(2))
    _reduce_kernel[3, TPB](cuda.to_device(x), out)
    s, m = out.copy_to_host()
    nan_max = []
    for at in (TPB + TPB // 2 + 1, TPB):
        y = x.copy()
        y[at] = np.nan
        out = cuda.to_device(np.zeros(2))
        _reduce_kernel[3, TPB](cuda.to_device(y), out)
        nan_max.append(float(out.copy_to_host()[1]))
    return {"sum_error": abs(s - x.sum()), "max_error": abs(m - x.max()), "nan_max": nan_max,
            "threads_per_block": TPB, "blocks": 3}


def check_coincident(dim=2, steps=1):
    """Two fluid particles at one position (the second moved onto the first, inside the water):
    the same finite answer on both devices (docs/method.md §4, "Coincident particles")."""
    from mpsflow.backends import make_backend
    from mpsflow.runner import build_particles
    from mpsflow.timestep import Simulation

    case = tiny_case(dim, "mg_cg")
    res = {}
    for device in ("cpu", "cuda"):
        particles, domain = build_particles(case)
        fl = np.flatnonzero(particles.ptype == FLUID)
        centre = particles.pos[:, fl].mean(axis=1)
        a = fl[np.argsort(((particles.pos[:, fl] - centre[:, None]) ** 2).sum(axis=0))[:2]]
        particles.pos[:, a[1]] = particles.pos[:, a[0]]
        sim = Simulation(case, particles, domain, backend=make_backend(device, "float64"))
        sim.initialise_pressure()
        for _ in range(steps):
            sim.step()
        p = sim.fetch()
        o = np.argsort(p.id)
        res[device] = (p.pos[:, o], p.vel[:, o], p.pressure[o])
    (pc, vc, prc), (pg, vg, prg) = res["cpu"], res["cuda"]
    return {"check": "coincident", "finite_cpu": bool(np.isfinite(pc).all() and np.isfinite(vc).all() and np.isfinite(prc).all()),
            "finite_cuda": bool(np.isfinite(pg).all() and np.isfinite(vg).all() and np.isfinite(prg).all()),
            "max_abs_pos": float(np.abs(pc - pg).max()), "max_abs_vel": float(np.abs(vc - vg).max()),
            "max_abs_p": float(np.abs(prc - prg).max()), "p_scale": float(np.abs(prc).max())}


def check_transfers(steps=2):
    """Host-device copies of a CUDA step of the tiny 2D case (each solver), counted by wrapping the
    device arrays' copies and ``cuda.to_device``: per step, and within the PPE solve per PCG
    iteration (device to host: the reads that make the host wait)."""
    import numba.cuda as nc

    from mpsflow.timestep import Simulation

    counts = {"to_host": 0, "to_device": 0}
    arr = type(cuda.device_array(1))
    originals = arr.copy_to_host, arr.copy_to_device, nc.to_device

    def to_host(self, *a, **k):
        counts["to_host"] += 1
        return originals[0](self, *a, **k)

    def copy_to_device(self, *a, **k):
        counts["to_device"] += 1
        return originals[1](self, *a, **k)

    def to_device(*a, **k):
        counts["to_device"] += 1
        return originals[2](*a, **k)

    out = {"check": "transfers"}
    arr.copy_to_host, arr.copy_to_device, nc.to_device = to_host, copy_to_device, to_device
    try:
        for solver in ("mg_cg", "jacobi_cg"):
            sim = make_simulation(tiny_case(2, solver), device="cuda")
            solve, inside = sim.backend.solve_pressure, {"to_host": 0, "to_device": 0}

            def counted_solve(s, solve=solve, inside=inside):
                before = dict(counts)
                r = solve(s)
                for key in inside:
                    inside[key] += counts[key] - before[key]
                return r

            sim.backend.solve_pressure = counted_solve
            before, its = dict(counts), 0
            for _ in range(steps):
                its += sim.step().ppe_iterations
            out[solver] = {"steps": steps, "pcg_iterations": its,
                           "to_host_per_step": (counts["to_host"] - before["to_host"]) / steps,
                           "to_device_per_step": (counts["to_device"] - before["to_device"]) / steps,
                           "solve_to_host_per_step": inside["to_host"] / steps,
                           "solve_to_device_per_step": inside["to_device"] / steps,
                           "solve_to_host_per_iteration": inside["to_host"] / max(its, 1)}
    finally:
        arr.copy_to_host, arr.copy_to_device, nc.to_device = originals
    return out


def check_probes(cases=True):
    """Pressure probes and level gauges (docs/method.md eqs. 42, 43) on the GPU against the CPU:
    random particles over three blocks (gauges in 3D: x and y), then (``cases``) the tiny 2D case
    after a step (gauges in 2D: x only)."""
    from types import SimpleNamespace

    from mpsflow.backend_cpu import CpuBackend
    from mpsflow.particles import ParticleSet
    from mpsflow.probes import Probes

    rng = np.random.default_rng(1)
    n = 3 * TPB - 7
    pos = rng.uniform(0.0, 0.1, (3, n))
    ptype = rng.integers(0, 3, n).astype(np.uint8)
    pressure = rng.uniform(0.0, 1000.0, n)
    ndens = rng.uniform(0.0, 2.0, n)
    points = rng.uniform(0.02, 0.08, (3, 5))
    radii = np.full(5, 0.021)
    gpoints, gradii = points[:2].copy(), np.array([0.03, 0.03, 0.03, 0.03, 1e-6])  # the last one dry
    host = SimpleNamespace(p=ParticleSet(pos=pos, vel=np.zeros((3, n)), pressure=pressure, number_density=ndens, free_surface=np.zeros(n, np.uint8), id=np.arange(n),
                                         ptype=ptype))
    dev = SimpleNamespace(n=n, pos=cuda.to_device(pos), ptype=cuda.to_device(ptype), pressure=cuda.to_device(pressure),
                          ndens=cuda.to_device(ndens))
    cpu, gpu = CpuBackend(), backend_cuda.CudaBackend()
    sw_c, swp_c = cpu.probe_sums(host, points, radii)
    sw_g, swp_g = gpu.probe_sums(dev, points, radii)
    top_c = cpu.gauge_tops(host, gpoints, gradii, 2, 1.0)
    top_g = gpu.gauge_tops(dev, gpoints, gradii, 2, 1.0)
    out = {"threads_per_block": TPB, "blocks": int((n + TPB - 1) // TPB), "counted": int((sw_c > 0).sum()),
           "sum_rel_error": float(max(np.abs(sw_g - sw_c).max() / sw_c.max(), np.abs(swp_g - swp_c).max() / swp_c.max())),
           "tops_equal": bool(np.array_equal(top_c, top_g)), "tops_dry": int(np.isinf(top_c).sum()),
           "shared_memory_reductions": backend_cuda._block_sum is block_sum_shared}
    for dim in ((2,) if cases else ()):
        raw = _tiny_raw(dim)
        if dim == 2:
            raw["pressure_probe"] = [{"name": "floor", "position": [0.025, 0.005]}, {"name": "dry", "position": [0.1, 0.1]}]
            raw["level_gauge"] = [{"name": "h", "position": [0.025]}, {"name": "h_dry", "position": [0.1]}]
        else:
            raw["pressure_probe"] = [{"name": "floor", "position": [0.02, 0.02, 0.005]}]
            raw["level_gauge"] = [{"name": "h", "position": [0.02, 0.02]}, {"name": "h_dry", "position": [0.045, 0.02]}]
        case = validate(raw)
        vals = {}
        for device in ("cpu", "cuda"):
            sim = make_simulation(case, device=device)
            sim.step()
            pr = Probes(case, sim.params.consts.n0)
            vals[device] = (pr.sample_on(sim.backend, sim.state), pr.sample(sim.fetch()), pr.names)
        c, g = np.array(vals["cpu"][0]), np.array(vals["cuda"][0])
        out[f"case{dim}d_names"] = vals["cpu"][2]
        out[f"case{dim}d_values"] = c.tolist()
        out[f"case{dim}d_max_abs"] = float(np.abs(c - g).max())
        out[f"case{dim}d_cpu_host_equal"] = bool(np.array_equal(c, np.array(vals["cpu"][1])))
        out[f"case{dim}d_cuda_host_max_abs"] = float(np.abs(g - np.array(vals["cuda"][1])).max())
    return out


if __name__ == "__main__":
    main()
