"""Device backends: where the arrays live and which loops run the stages.

``CpuBackend`` runs the Numba-parallel loops of :mod:`mpsflow.backend_cpu`; ``CudaBackend``
(:mod:`mpsflow.backend_cuda`) the CUDA kernels built from the same per-particle functions.
Both expose the stage methods the time step calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import backend_cpu as k
from .errors import CaseError
from .particles import ParticleSet, normal_or_placeholder
from .multigrid import CellMultigrid
from .pressure import solve_pcg, solve_pcg_preconditioned


def cuda_available() -> bool:
    """True when numba-cuda finds a usable GPU (or the simulator is enabled)."""
    try:
        from numba import cuda

        return bool(cuda.is_available())
    except Exception:  # no driver, no toolkit, import failure
        return False




def make_backend(device: str = "cpu", precision: str = "float64"):
    """``cpu``, ``cuda`` or ``auto`` (CUDA when usable, else CPU)."""
    if device == "auto":
        device = "cuda" if cuda_available() else "cpu"
    if device == "cpu":
        return CpuBackend(precision=precision)
    if device == "cuda":
        if not cuda_available():
            raise RuntimeError("--device cuda: no usable CUDA GPU found (numba.cuda.is_available() is False)")
        from .backend_cuda import CudaBackend

        return CudaBackend(precision=precision)
    raise ValueError(f"unknown device {device!r}: use cpu, cuda or auto")


@dataclass
class CpuState:
    p: ParticleSet
    params: object
    grid: object
    domain: object
    pos_star: np.ndarray
    vel_star: np.ndarray
    vel_tmp: np.ndarray
    bc: np.ndarray
    b: np.ndarray
    diag: np.ndarray
    row_len: np.ndarray
    nbr: np.ndarray = None
    nbr_base: np.ndarray = None
    nbr_count: np.ndarray = None
    stride: int = 1
    sorted_idx: np.ndarray = None
    col: np.ndarray = None
    val: np.ndarray = None
    work: tuple = None
    cell_start: np.ndarray = None
    cell: np.ndarray = None
    multigrid: object = None
    upper: object = None  # backend_cpu.UpperTriangle: the PPE matrix's upper half for CG's products
    pos_build: np.ndarray = None  # positions the neighbour list was built at


class CpuBackend:
    """All CPU cores through Numba ``parallel=True`` (thread count: ``numba.set_num_threads``)."""

    name = "cpu"

    def __init__(self, precision="float64"):
        if precision != "float64":
            raise ValueError("the CPU backend runs in float64; float32 is a CUDA option")
        self.precision = precision

    def synchronize(self):
        """Wait for the work launched so far (the CPU's loops return when done: nothing to wait for)."""

    # -------------------------------------------------------------- memory
    def upload(self, particles: ParticleSet, params, grid, domain) -> CpuState:
        n = particles.n
        return CpuState(
            p=particles, params=params, grid=grid, domain=domain,
            pos_star=particles.pos.copy(), vel_star=np.zeros((3, n)), vel_tmp=np.zeros((3, n)),
            bc=np.full(n, 2, dtype=np.uint8), b=np.zeros(n), diag=np.ones(n),
            row_len=np.zeros(n, dtype=np.uint32),
        )

    def download(self, s: CpuState) -> ParticleSet:
        return s.p

    def probe_sums(self, s: CpuState, points, radii):
        """(Σ W, Σ W P) of each pressure probe (docs/method.md eq. 42)."""
        from .probes import probe_sums

        return probe_sums(s.p.pos, s.p.ptype, s.p.pressure, points, radii)

    def gauge_tops(self, s: CpuState, points, radii, up, n_min):
        """The highest fluid particle at each level gauge (docs/method.md eq. 43), -inf where none."""
        from .probes import gauge_tops

        return gauge_tops(s.p.pos, s.p.ptype, s.p.number_density, points, radii, up, n_min)

    # -------------------------------------------------------------- stages
    def build_neighbours(self, s: CpuState, reorder=False, at_star=False, radius=None):
        pm = s.params
        if reorder and s.sorted_idx is not None:
            self._reorder(s, s.sorted_idx)
        pos = s.pos_star if at_star else s.p.pos
        (s.nbr, s.nbr_base, s.nbr_count, s.sorted_idx, s.cell_start,
         s.cell) = k.neighbour_list(pos, s.p.ptype, s.grid, radius or pm.search_radius, s.nbr,
                                    s.nbr_count)
        if s.pos_build is None or s.pos_build.shape != pos.shape:
            s.pos_build = np.empty_like(pos)
        np.copyto(s.pos_build, pos)
        if s.col is None or s.col.shape[0] < s.nbr.shape[0]:
            size = int(s.nbr.shape[0] * 1.2) + 16
            s.col = np.zeros(size, dtype=np.uint32)
            s.val = np.zeros(size, dtype=np.dtype(pm.matrix_dtype))  # PPE off-diagonals (method.matrix_precision)

    def _reorder(self, s: CpuState, order):
        s.p.permute(order)
        for name in ("b", "diag", "bc"):
            setattr(s, name, getattr(s, name)[order].copy())
        s.row_len = s.row_len[order].copy()
        if s.nbr_count is not None:  # the capacities of the next neighbour list
            s.nbr_count = s.nbr_count[order].copy()
        s.pos_star = s.p.pos.copy()

    def set_wall_velocity(self, s: CpuState, walls):
        """Moving walls carry their step's velocity from the step's start (``walls``: the bodies'
        (shift, velocity), :meth:`mpsflow.motion.WallMotions.step`)."""
        k.move_walls(s.p.pos, s.p.body, np.zeros_like(walls[1]), walls[1], s.p.pos, s.p.vel)

    def viscosity_and_gravity(self, s: CpuState):
        pm = s.params
        gx, gy, gz = pm.gravity
        k.viscosity_gravity(s.p.pos, s.p.vel, s.p.ptype, s.nbr, s.nbr_base, s.nbr_count, 1, pm.re_lap, pm.lap_coef,
                            pm.nu, pm.dt, gx, gy, gz, s.vel_star)

    def predict_positions(self, s: CpuState, walls=None) -> float:
        """r* = r + dt V*, moving walls to the step's end (``walls``: the bodies' (shift,
        velocity), :meth:`mpsflow.motion.WallMotions.step`), then collisions; returns the largest
        fluid displacement since the neighbour list was built."""
        pm = s.params
        k.move(s.p.pos, s.vel_star, s.p.ptype, pm.dt, s.pos_star)
        if walls is not None:
            k.move_walls(s.p.pos, s.p.body, walls[0], walls[1], s.pos_star, s.vel_star)
        if pm.collision:
            k.collision(s.pos_star, s.vel_star, s.p.ptype, s.nbr, s.nbr_base, s.nbr_count, 1, pm.collision_dist,
                        pm.restitution, pm.dt, s.vel_tmp, s.pos_star)
            s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star
        _, moved, _ = k.fluid_stats(s.pos_star, s.pos_build, s.vel_star, s.p.ptype, s.p.free_surface)
        return float(moved)

    def drift_since_build(self, s: CpuState) -> float:
        """Largest fluid displacement since the neighbour list was built."""
        return float(k.fluid_stats(s.p.pos, s.pos_build, s.p.vel, s.p.ptype, s.p.free_surface)[1])

    def number_density_and_free_surface(self, s: CpuState, at_star=True):
        pm = s.params
        pos = s.pos_star if at_star else s.p.pos
        k.number_density_and_surface(pos, s.p.ptype, s.nbr, s.nbr_base, s.nbr_count, 1, pm.re_n, pm.consts.n0,
                                     pm.d_over_n0, pm.low, pm.high, pm.alpha_f0, pm.solve_surface,
                                     s.p.number_density, s.p.free_surface, s.bc)

    def assemble_pressure_equation(self, s: CpuState):
        pm = s.params
        k.ppe_system(s.pos_star, s.vel_star, s.p.ptype, s.bc, s.p.free_surface, s.p.number_density, s.nbr, s.nbr_base,
                     s.nbr_count, 1, pm.re_n, pm.d_over_n0, pm.consts.n0, pm.gamma, pm.rho, pm.dt, pm.re_lap,
                     pm.ppe_lap_coef, pm.ppe_n0_lap, pm.divergence_form, pm.dim, pm.source_form, pm.laplacian_form,
                     normal_or_placeholder(s.p), pm.compressibility,
                     s.p.pressure_memory if pm.bulk_relaxation > 0.0 else s.p.pressure, pm.insulate_dry_walls, s.b,
                     s.row_len, s.col, s.val, s.diag)

    def solve_pressure(self, s: CpuState):
        pm = s.params
        k.clip_and_zero(s.p.pressure, s.bc, False)  # warm start: last pressure on the unknowns
        if s.work is None or s.work[0].shape[0] != s.p.n:
            s.work = tuple(np.empty(s.p.n) for _ in range(4))
        matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
        if s.upper is None:
            s.upper = k.UpperTriangle()
        symmetric = s.upper.build(matrix, s.p.n)
        kernels = k.SymmetricPcgKernels(s.upper) if symmetric else k.PcgKernels
        if pm.solver == "mg_cg":
            if s.multigrid is None:
                s.multigrid = CellMultigrid(s.grid.shape, k.MgKernels, pm.mg_particle_level)
            s.multigrid.setup(s.cell_start, s.sorted_idx, s.cell, s.bc, matrix, s.upper if symmetric else None)
            it, res = solve_pcg_preconditioned(kernels, matrix, s.b, s.p.pressure, pm.tol, pm.max_iter,
                                               s.multigrid.apply, s.work)
        else:
            it, res = solve_pcg(kernels, matrix, s.b, s.p.pressure, pm.tol, pm.max_iter, pm.precondition,
                                s.work[:3])
        k.clip_and_zero(s.p.pressure, s.bc, pm.clip)
        return it, res

    def remember_pressure(self, s: CpuState):
        """P~ of docs/method.md eq. (41) set to the pressure (the start of a run)."""
        s.p.pressure_memory[:] = s.p.pressure

    def pressure_to_host(self, s: CpuState) -> np.ndarray:
        """A float64 copy of the pressure."""
        return s.p.pressure.astype(np.float64)

    def source_to_host(self, s: CpuState) -> np.ndarray:
        """A float64 copy of the assembled PPE's right-hand side."""
        return s.b.astype(np.float64)

    def pressure_from_host(self, s: CpuState, values: np.ndarray):
        s.p.pressure[:] = values

    def clip_pressure(self, s: CpuState):
        """The solve's last stage on the present pressure: 0 off the unknowns, negatives clipped if
        the case clips."""
        k.clip_and_zero(s.p.pressure, s.bc, s.params.clip)

    def correct_predicted_velocity(self, s: CpuState):
        """V* - dt/rho <grad P> (eq. 14, at r*) in place of V* for the next PPE assembly; V* kept
        aside until :meth:`restore_predicted_velocity` (docs/method.md eq. 53)."""
        pm = s.params
        k.gradient_correction(s.pos_star, s.vel_star, s.p.pressure, s.p.ptype, s.nbr, s.nbr_base, s.nbr_count,
                              1, pm.re_n, pm.d_over_n0, pm.gradient_form, pm.consts.n0, pm.dim, pm.dt, pm.rho, pm.ds_dist,
                              s.p.pressure_memory, pm.repulsion_memory, s.vel_tmp)
        s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star

    def restore_predicted_velocity(self, s: CpuState):
        s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star

    def relax_pressure_memory(self, s: CpuState):
        """docs/method.md eq. (52): the bulk viscosity's remembered pressure follows the solved one."""
        k.relax_memory(s.p.pressure, s.p.pressure_memory, s.params.bulk_relaxation)

    def correct_velocity_and_position(self, s: CpuState, walls=None):
        pm = s.params
        k.gradient_correction(s.pos_star, s.vel_star, s.p.pressure, s.p.ptype, s.nbr, s.nbr_base, s.nbr_count,
                              1, pm.re_n, pm.d_over_n0, pm.gradient_form, pm.consts.n0, pm.dim, pm.dt, pm.rho, pm.ds_dist,
                              s.p.pressure_memory, pm.repulsion_memory, s.p.vel)
        k.move(s.p.pos, s.p.vel, s.p.ptype, pm.dt, s.pos_star)  # r^{n+1} = r^n + dt V^{n+1}
        if walls is not None:  # the same positions as predict_positions gave them
            k.move_walls(s.p.pos, s.p.body, walls[0], walls[1], s.pos_star, s.p.vel)
        s.p.pos, s.pos_star = s.pos_star, s.p.pos
        vmax, _, surf = k.fluid_stats(s.p.pos, s.p.pos, s.p.vel, s.p.ptype, s.p.free_surface)
        return float(vmax), int(surf)

    def shift_particles(self, s: CpuState):
        """docs/method.md eqs. (37), (38) at r^{n+1}: the fluid particles shifted."""
        pm = s.params
        k.shift(s.p.pos, s.p.vel, s.p.ptype, s.p.free_surface, s.nbr, s.nbr_base, s.nbr_count, 1, pm.re_n,
                pm.consts.n0, pm.shifting_coef, pm.shifting_cap, s.pos_star)
        s.p.pos, s.pos_star = s.pos_star, s.p.pos

    def remove_escaped_particles(self, s: CpuState, offset=None) -> int:
        """Fluid out of the domain or inside a solid; ``offset``: the tank's displacement (its
        solid grid moves with it)."""
        d = s.domain
        lo, hi, so = d.lo, d.hi, d.solid_origin if offset is None else d.solid_origin + offset
        return int(k.remove_escaped(s.p.pos, s.p.vel, s.p.ptype, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2],
                                    d.solid, so[0], so[1], so[2], 1.0 / d.l0))

    def build_positions(self, s: CpuState) -> np.ndarray:
        """The positions the current neighbour list was built at (a copy)."""
        return s.pos_build.copy()

    def rebuild_at(self, s: CpuState, pos_build, radius):
        """Build the neighbour list at ``pos_build`` (no reordering): a resumed run's list."""
        np.copyto(s.pos_star, pos_build)
        self.build_neighbours(s, reorder=False, at_star=True, radius=radius)

    def cell_order(self, s: CpuState):
        return s.sorted_idx

    def set_cell_order(self, s: CpuState, order):
        s.sorted_idx = order

    def initial_state(self, s: CpuState):
        self.build_neighbours(s)
        s.pos_star[:] = s.p.pos
        self.number_density_and_free_surface(s)


def check_device(device, precision) -> None:
    """``--device`` / ``--precision``: float32 is a CUDA option; cuda needs a usable GPU
    (:class:`CaseError` otherwise). ``auto`` falls back to the CPU, but not in float32."""
    if device is None and precision is None:
        return
    gpu = device in ("cuda", "auto") and cuda_available()
    if device == "cuda" and not gpu:
        raise CaseError("--device: [device] cuda: no usable CUDA GPU found (numba.cuda.is_available() is False); "
                        "use --device cpu or auto")
    if precision == "float32" and not gpu:
        raise CaseError("--precision: [precision] float32 runs on CUDA only and no GPU is in use; the CPU computes "
                        "in float64: drop --precision (or use --device cuda on a machine with a GPU)")
