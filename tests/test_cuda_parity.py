"""CUDA path against the CPU path, without a GPU: Numba's CUDA simulator (NUMBA_ENABLE_CUDASIM=1).

The simulator runs every CUDA thread as a Python thread, so the cases are tiny (a few hundred
particles) and short. Tolerances: float64 differs from the CPU only through the order of the
atomic block sums in the PCG dot products (positions within 1e-9 m, velocities 1e-7 m/s,
pressure 1e-6 of its maximum); float32 storage within 1e-4 relative.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import numba.cuda  # noqa: F401  (numba-cuda is in the test extra: a missing one fails, never skips)

HELPER = Path(__file__).parent / "helpers" / "cuda_parity.py"


pytestmark = pytest.mark.cudasim  # a tier of its own: `python -m pytest -m cudasim` (CI runs it)

#: every check below that runs in the simulator's default configuration: one process runs them all
#: (one import, one compilation), the first time a test asks for one of them
BATCH = [
    (2, 3), (3, 3),
    *[(d, 3, "float64", s) for d, s in [(2, "mg_cg"), (3, "mg_cg"), (2, "mg_cg:v_cycle"), (2, "mg_cg+mirror"),
                                         (3, "mg_cg+wnc+mem"), (2, "mg_cg+kg+shift"), (2, "mg_cg+mirror+wnc"),
                                         (2, "mg_cg+mirror+wnc+mb")]],
    *[(2, 3, "float64", f"mg_cg+moving+{v}") for v in ("diff+ds", "wn+comp", "wnc", "wn+bulk", "loads", "dry",
                                                        "bulk+proj")],
    (2, 3, "float64", "mg_cg+bulk+proj+kg"), (2, 1), (2, 2, "float32"), ("coincident",), ("transfers",), ("probes",),
]
_batch: dict = {}


def _subprocess(argv, env_extra=None) -> list[str]:
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1", **(env_extra or {}))
    r = subprocess.run([sys.executable, str(HELPER), *argv], env=env, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout.strip().splitlines()


def _run(*args, env_extra=None):
    if env_extra is None and args in BATCH:
        if not _batch:
            for line in _subprocess(["batch", json.dumps([list(map(str, a)) for a in BATCH])]):
                d = json.loads(line)
                _batch[tuple(d["spec"])] = d["result"]
        return _batch[tuple(map(str, args))]
    return json.loads(_subprocess(list(map(str, args)), env_extra)[-1])


@pytest.mark.parametrize("dim,steps", [(2, 3), (3, 3)])
def test_cuda_simulator_matches_cpu_float64(dim, steps):
    d = _run(dim, steps)
    print(d)
    assert d["backend"] == "cuda" and d["types_equal"]
    assert d["max_abs_pos"] <= 1e-9
    assert d["max_abs_vel"] <= 1e-7
    assert d["p_scale"] > 10.0  # the PPE had inner particles: pressure was really compared
    assert d["max_abs_p"] <= 1e-6 * d["p_scale"]


@pytest.mark.parametrize("dim,solver", [(2, "mg_cg"), (3, "mg_cg"), (2, "mg_cg:v_cycle"), (2, "mg_cg+mirror"),
                                        (3, "mg_cg+wnc+mem"), (2, "mg_cg+kg+shift"),
                                        (2, "mg_cg+mirror+wnc"), (2, "mg_cg+mirror+wnc+mb")])
def test_cuda_simulator_multigrid_matches_cpu(dim, solver):
    """method.solver = 'mg_cg' (the default; additive particle level, and the V-cycle): the same
    multigrid (backend_cuda.CudaMgKernels) as on the CPU (backend_cpu.MgKernels) — the same
    iteration counts, the same pressure. '+mirror': method.free_surface = 'mirror' (the surface
    particles' pressure solved), the same surface flags. '+wnc': method.divergence = 'wall_normal_corrected'
    (eq. 49: the corrective matrix's 3x3 inverse on both devices) with the source (50); '+mb' with
    the source (45) instead; '+mem': method.repulsion_memory = 0.8
    (eq. 41: the filtered pressure kept per particle, reordered with it). '+kg+shift': Khayyer & Gotoh's HS
    divergence, ECS source, HL Laplacian and corrected gradient with method.shifting = 'fickian'
    (the particles shifted after the correction); 3D in benchmarks/gpu_check.sh's list, which the
    simulator runs too slowly for the suite."""
    d = _run(dim, 3, "float64", solver)
    print(d)
    assert d["solver"] == solver and d["types_equal"] and d["surface_equal"]
    assert d["surface_particles"] > 10
    assert d["ppe_iterations_cuda"] == d["ppe_iterations_cpu"]
    assert d["max_abs_pos"] <= 1e-9
    assert d["max_abs_vel"] <= 1e-7
    assert d["p_scale"] > 10.0
    assert d["max_abs_p"] <= 1e-6 * d["p_scale"]


def test_cuda_simulator_moving_walls_match_cpu():
    """Moving walls (docs/method.md §6) on CUDA: a gate lifted at 1.5 m/s in a tank oscillating
    sideways — the same wall positions, the same PPE iterations and pressure as on the CPU. With
    the difference gradient (eq. 39) and dynamic stabilisation (eq. 40): the side wall swings into
    the water, so pairs come closer than its d = 0.95 l0 and the stabilisation acts."""
    d = _run(2, 3, "float64", "mg_cg+moving+diff+ds")
    print(d)
    assert d["types_equal"] and d["surface_equal"]
    assert d["wall_travel"] > 0.1 * 0.01  # the walls really moved (3 steps: 2.25 mm gate, the tank's swing)
    assert d["closest_pair_l0"] < 0.95  # eq. (40) had pairs to part
    assert d["ppe_iterations_cuda"] == d["ppe_iterations_cpu"]
    assert d["max_abs_pos"] <= 1e-9
    assert d["max_abs_vel"] <= 1e-7
    assert d["p_scale"] > 10.0
    assert d["max_abs_p"] <= 1e-6 * d["p_scale"]


@pytest.mark.parametrize("variant", ["wn+comp", "wnc", "wn+bulk", "loads"])
def test_cuda_simulator_wall_normal_divergence_on_moving_walls_matches_cpu(variant):
    """method.divergence = 'wall_normal' (docs/method.md eqs. 46-48) and 'wall_normal_corrected'
    with method.source = 'mixed_bulk_surface' (eqs. 49, 50; 'mixed_bulk', eq. 45, is the '+mb'
    case above) on CUDA, the first with the PPE's compressibility term (method.sound_speed, eq. 51), the third with it and
    the bulk viscosity (eq. 52, the remembered pressure relaxed on the device): the normals found on the host,
    uploaded and reordered with the particles; the gate lifted through the water and the swinging
    tank of the moving-walls case — the same PPE iterations and pressure as on the CPU. 'loads': the
    default scheme (docs/method.md eq. 55) as it composes them."""
    d = _run(2, 3, "float64", f"mg_cg+moving+{variant}")
    print(d)
    assert d["types_equal"] and d["surface_equal"]
    assert d["wall_travel"] > 0.1 * 0.01
    assert d["ppe_iterations_cuda"] == d["ppe_iterations_cpu"]
    assert d["max_abs_pos"] <= 1e-9
    assert d["max_abs_vel"] <= 1e-7
    assert d["p_scale"] > 10.0
    assert d["max_abs_p"] <= 1e-6 * d["p_scale"]


def _assert_same_run(d):
    """The float64 run on the device equals the CPU's: surface flags, PPE iterations, and positions,
    velocities and (a real, non-zero) pressure within the module's tolerances."""
    assert d["types_equal"] and d["surface_equal"]
    assert d["ppe_iterations_cuda"] == d["ppe_iterations_cpu"]
    assert d["max_abs_pos"] <= 1e-9
    assert d["max_abs_vel"] <= 1e-7
    assert d["p_scale"] > 10.0
    assert d["max_abs_p"] <= 1e-6 * d["p_scale"]


def test_cuda_simulator_insulated_dry_walls_match_cpu():
    """method.dry_walls = 'insulated' (docs/method.md eq. 54: wall rows of the PPE leave out their
    dry, surface-flagged wall neighbours) on CUDA: the moving-walls case, whose tank walls above the
    water and the lifted gate are dry (the option moves its pressures by up to 60 % of their
    largest on the CPU), the same PPE iterations, pressure and motion as on the CPU."""
    d = _run(2, 3, "float64", "mg_cg+moving+dry")
    print(d)
    _assert_same_run(d)


def test_cuda_simulator_projected_initial_pressure_matches_cpu():
    """method.initial_pressure = 'projected' (docs/method.md eq. 53: the t = 0 pressure corrected in
    passes with the step's own gradient, on the device, the pass arithmetic on the host; three passes
    here, every stage of one, as the simulator is slow) under the
    sound speed and the bulk viscosity (eqs. 51, 52), whose steps carry that pressure on: the
    moving-walls case, the same PPE iterations, pressure and motion as on the CPU."""
    d = _run(2, 3, "float64", "mg_cg+moving+bulk+proj")
    print(d)
    _assert_same_run(d)


def test_cuda_simulator_projected_start_with_a_partial_step_matches_cpu():
    """The projected start's step w < 1 (eq. 53: the pass that would overshoot the divergence is
    shortened; computed on the host from the device's PPE sources): Khayyer & Gotoh's models
    (eqs. 31-34), whose first passes on the tiny 2D block take w < 1, under the sound speed and
    the bulk viscosity: the same steps w, PPE iterations, pressure and motion as on the CPU."""
    d = _run(2, 3, "float64", "mg_cg+bulk+proj+kg")
    print(d)
    w_cpu, w_cuda = d["projection_steps_cpu"], d["projection_steps_cuda"]
    assert len(w_cpu) == len(w_cuda) > 0
    assert min(w_cpu) < 0.95  # a partial step was really taken
    assert max(abs(a - b) for a, b in zip(w_cpu, w_cuda)) <= 1e-9
    _assert_same_run(d)


def test_cuda_simulator_with_the_gpu_configuration_matches_cpu():
    """The real GPU's launch configuration in the simulator (MPSFLOW_SIM_GPU_CONFIG=1): 256 threads
    per block, a 1024-thread scan, shared-memory block reductions in the PCG dot products and maxima;
    and a neighbour list started too narrow (MPSFLOW_LIST_WIDTH_FACTOR=0.3) that must regrow.
    The simulator's barriers are slow (a PCG iteration takes seconds in 256-thread blocks), so
    this is one step of the tiny 2D case in one block, its idle threads included; the reductions
    across several 256-thread blocks are checked on their own below."""
    d = _run(2, 1, env_extra={"MPSFLOW_SIM_GPU_CONFIG": "1", "MPSFLOW_LIST_WIDTH_FACTOR": "0.3"})
    print(d)
    assert d["threads_per_block"] == 256 and d["scan_threads"] == 1024 and d["shared_memory_reductions"]
    assert d["particles"] < 256  # one block, with idle threads
    assert d["list_regrowths"] >= 1
    assert d["types_equal"]
    assert d["ppe_iterations_cuda"] == d["ppe_iterations_cpu"]
    assert d["max_abs_pos"] <= 1e-9
    assert d["max_abs_vel"] <= 1e-7
    assert d["p_scale"] > 10.0
    assert d["max_abs_p"] <= 1e-6 * d["p_scale"]


def test_cuda_simulator_default_configuration():
    """Without the switch the simulator keeps its small blocks and plain atomics, and the list its
    width (no regrowth in the tiny case): the GPU-configuration test above really changes both."""
    d = _run(2, 1)
    assert d["threads_per_block"] == 32 and not d["shared_memory_reductions"]
    assert d["list_regrowths"] == 0


def test_cuda_simulator_float32_close_to_cpu():
    d = _run(2, 2, "float32")
    print(d)
    assert d["max_abs_pos"] <= 1e-6
    assert d["max_abs_vel"] <= 1e-4 * max(d["v_scale"], 1e-3) + 1e-6
    assert d["max_abs_p"] <= 1e-3 * d["p_scale"]


@pytest.mark.parametrize("gpu_config", ["0", "1"])
def test_shared_memory_block_reductions(gpu_config):
    """Real GPUs reduce in shared memory (the simulator's runs use plain atomics, faster there):
    three blocks of 32 threads, and (MPSFLOW_SIM_GPU_CONFIG=1) three of the GPU's 256."""
    d = _run("reductions", env_extra={"MPSFLOW_SIM_GPU_CONFIG": gpu_config})
    assert d["threads_per_block"] == (256 if gpu_config == "1" else 32) and d["blocks"] == 3
    assert d["sum_error"] < 1e-12 and d["max_error"] == 0.0
    assert d["nan_max"] == [float("inf"), float("inf")]  # a NaN is never dropped by the maximum


def test_coincident_particles_give_the_same_finite_answer_on_both_devices():
    """Two fluid particles at one position: the pair sums skip it the same way on the CPU and in
    the simulator (docs/method.md §4, "Coincident particles"), no inf or NaN on either."""
    d = _run("coincident")
    assert d["finite_cpu"] and d["finite_cuda"]
    assert d["p_scale"] > 0.0 and d["max_abs_p"] <= 1e-6 * d["p_scale"]
    assert d["max_abs_pos"] <= 1e-9 and d["max_abs_vel"] <= 1e-7


def test_cuda_pcg_reads_its_scalars_once_every_few_iterations():
    """The CUDA PCG keeps alpha, beta and the residual on the device: inside the solve the host
    reads the scalars once every few iterations (backend_cuda.DevicePcg), and sends nothing
    but the multigrid's coarsest inverse."""
    d = _run("transfers")
    for solver in ("mg_cg", "jacobi_cg"):
        c = d[solver]
        assert c["pcg_iterations"] > 8 * c["steps"]
        assert c["solve_to_host_per_iteration"] <= 0.4, c  # the host-driven loop read 3 per iteration
    # the multigrid's set-up: its active cells per level and its coarsest level, once per solve
    assert d["jacobi_cg"]["solve_to_device_per_step"] == 0


@pytest.mark.parametrize("gpu_config", ["0", "1"])
def test_probes_and_gauges_on_the_gpu_match_the_cpu(gpu_config):
    """Pressure probes and level gauges computed on the GPU (eqs. 42, 43; backend_cuda.k_probe_sums,
    k_gauge_tops: no download for a probe row) against the CPU's: random particles over three
    blocks, with the simulator's atomics and (MPSFLOW_SIM_GPU_CONFIG=1) the GPU's shared-memory
    reductions; one gauge dry."""
    d = _run("probe_sums", env_extra={"MPSFLOW_SIM_GPU_CONFIG": gpu_config})
    assert d["threads_per_block"] == (256 if gpu_config == "1" else 32) and d["blocks"] == 3
    assert d["shared_memory_reductions"] == (gpu_config == "1")
    assert d["counted"] == 5 and d["sum_rel_error"] < 1e-12
    assert d["tops_equal"] and d["tops_dry"] == 1


def test_probe_rows_of_a_run_on_the_gpu_match_the_cpu():
    """The tiny 2D case after a step: Probes.sample_on (where the particles are) on CUDA equals
    the CPU's to round-off, and on the CPU it is bitwise the host path (Probes.sample of the
    fetched particles); a probe and a gauge in the dry read 0 and the floor."""
    d = _run("probes")
    assert d["case2d_names"] == ["floor", "dry", "h", "h_dry"]
    floor, dry, h, h_dry = d["case2d_values"]
    assert floor > 10.0 and dry == 0.0 and 0.06 < h < 0.09 and h_dry == 0.0
    assert d["case2d_cpu_host_equal"]
    assert d["case2d_max_abs"] <= 1e-9 and d["case2d_cuda_host_max_abs"] <= 1e-9


def test_cli_run_device_cuda_under_simulator(tmp_path):
    case = tmp_path / "tiny.toml"
    case.write_text("""
[case]
dimension = 2
spacing = 0.01
[time]
dt = 0.0005
end_time = 0.001
[tank]
inner_min = [0.0, 0.0]
inner_max = [0.12, 0.12]
[[fluid]]
min = [0.0, 0.0]
max = [0.05, 0.08]
""")
    out = tmp_path / "out"
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(case), "--out", str(out), "--device", "auto",
                        "--no-progress"], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "device: cuda" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["device"] == "cuda" and s["steps"] == 2 and s["ppe_iterations_mean"] > 0
    assert (out / "particles.pvd").exists()
