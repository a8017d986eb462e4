"""CUDA backend: ``cuda.jit`` kernels around the same per-particle physics as the CPU backend.

Arrays live on the GPU for the whole run; the host sees per-step scalars (reductions) and the
particles only when it asks for output. Layout differences from the CPU, all in loop code:

* neighbour list: fixed-width column-major table (entry k of particle i at ``i + k N``), so
  that neighbouring threads read neighbouring addresses; its width grows if a particle overflows;
* cell sort: atomic counting, a prefix sum, an atomic scatter, then a per-cell insertion sort
  by particle index — the same order as the CPU's stable counting sort;
* reductions (PCG dot products, maxima): shared-memory block reductions + one atomic per block.

Runs on the real GPU or, with ``NUMBA_ENABLE_CUDASIM=1``, in Numba's CUDA simulator (tests).
"""

from __future__ import annotations

import math
import os

import numpy as np
from numba import cuda, float64, int64

from . import multigrid as mg
from . import neighbours as nb
from . import operators as op
from .multigrid import CellMultigrid
from .particles import FLUID, ParticleSet, normal_or_placeholder
from .stages import LOOPS, StageSequence

SIM = os.environ.get("NUMBA_ENABLE_CUDASIM", "0") == "1"
# The simulator runs each thread as a Python thread: it uses small blocks and plain atomics unless
# MPSFLOW_SIM_GPU_CONFIG=1 asks it for a real GPU's block sizes and shared-memory reductions (tests).
GPU_CONFIG = not SIM or os.environ.get("MPSFLOW_SIM_GPU_CONFIG", "0") == "1"
TPB = 256 if GPU_CONFIG else 32  # threads per block
SCAN_THREADS = 1024 if GPU_CONFIG else 32
# The neighbour-list width per particle, as a multiple of the lattice neighbours in the search
# radius; a list that overflows regrows (build_neighbours). MPSFLOW_LIST_WIDTH_FACTOR sets it (tests).
LIST_WIDTH_FACTOR = float(os.environ.get("MPSFLOW_LIST_WIDTH_FACTOR", "1.6"))


def _blocks(n):
    return max(1, (n + TPB - 1) // TPB)


@cuda.jit(device=True)
def block_sum_shared(value, out, slot):
    """Add ``value`` of every thread of the block into out[slot]: a shared-memory tree, then one
    atomic per block (all threads of the block must call it)."""
    sm = cuda.shared.array(TPB, float64)
    t = cuda.threadIdx.x
    sm[t] = value
    cuda.syncthreads()
    step = TPB // 2
    while step > 0:
        if t < step:
            sm[t] += sm[t + step]
        cuda.syncthreads()
        step //= 2
    if t == 0:
        cuda.atomic.add(out, slot, sm[0])


@cuda.jit(device=True)
def block_max_shared(value, out, slot):
    """Maximum of ``value`` over the block into out[slot], like block_sum_shared. A NaN counts as
    +inf (CUDA's max and atomic max drop a NaN; here it reaches the host as a non-finite maximum)."""
    sm = cuda.shared.array(TPB, float64)
    t = cuda.threadIdx.x
    sm[t] = math.inf if value != value else value
    cuda.syncthreads()
    step = TPB // 2
    while step > 0:
        if t < step:
            sm[t] = max(sm[t], sm[t + step])
        cuda.syncthreads()
        step //= 2
    if t == 0:
        cuda.atomic.max(out, slot, sm[0])


@cuda.jit(device=True)
def sum_atomic(value, out, slot):
    cuda.atomic.add(out, slot, value)


@cuda.jit(device=True)
def max_atomic(value, out, slot):
    """As block_max_shared, a NaN counted as +inf."""
    cuda.atomic.max(out, slot, math.inf if value != value else value)


# The simulator runs threads as Python threads: its barriers are slow, its atomics fast.
_block_sum = block_sum_shared if GPU_CONFIG else sum_atomic
_block_max = block_max_shared if GPU_CONFIG else max_atomic


# ---------------------------------------------------------------- neighbour search
@cuda.jit(cache=True)
def k_cell_count(pos, ptype, ox, oy, oz, inv_w, nx, ny, nz, cell, counts):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        c = nb.particle_cell(i, pos, ptype, ox, oy, oz, inv_w, nx, ny, nz)
        cell[i] = c
        cuda.atomic.add(counts, c, 1)


@cuda.jit(cache=True)
def k_exclusive_scan(src, dst, n):
    """dst[i] = sum(src[:i]) for i <= n, in one block: chunked serial sums + a scan of chunk sums."""
    sm = cuda.shared.array(SCAN_THREADS, int64)
    t = cuda.threadIdx.x
    chunk = (n + SCAN_THREADS - 1) // SCAN_THREADS
    lo = t * chunk
    hi = min(n, lo + chunk)
    s = 0
    for k in range(lo, hi):
        s += src[k]
    sm[t] = s
    cuda.syncthreads()
    if t == 0:
        acc = 0
        for k in range(SCAN_THREADS):
            v = sm[k]
            sm[k] = acc
            acc += v
        dst[n] = acc
    cuda.syncthreads()
    acc = sm[t]
    for k in range(lo, hi):
        dst[k] = acc
        acc += src[k]


@cuda.jit(cache=True)
def k_cell_scatter(cell, fill, sorted_idx):
    i = cuda.grid(1)
    if i < cell.shape[0]:
        k = cuda.atomic.add(fill, cell[i], 1)
        sorted_idx[k] = i


@cuda.jit(cache=True)
def k_sort_cells(cell_start, sorted_idx, ncells):
    """Insertion sort of each cell's particle indices: the CPU's (stable) order."""
    c = cuda.grid(1)
    if c <= ncells:
        a = cell_start[c]
        b = cell_start[c + 1]
        for k in range(a + 1, b):
            v = sorted_idx[k]
            m = k - 1
            while m >= a and sorted_idx[m] > v:
                sorted_idx[m + 1] = sorted_idx[m]
                m -= 1
            sorted_idx[m + 1] = v


@cuda.jit(cache=True)
def k_neighbours(pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2, nbr, nbr_count,
                 capacity, overflow):
    i = cuda.grid(1)
    n = ptype.shape[0]
    if i < n:
        c = nb.scan_neighbours(i, pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2,
                               nbr, i, n, capacity)
        nbr_count[i] = min(c, capacity)
        if c > capacity:
            cuda.atomic.max(overflow, 0, c)


# ---------------------------------------------------------------- explicit stages
@cuda.jit(cache=True)
def k_viscosity_gravity(pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re_lap, lap_coef, nu, dt, gx, gy, gz, vel_star):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        u, v, w = op.viscosity_gravity(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re_lap, lap_coef, nu, dt, gx, gy, gz)
        vel_star[0, i] = u
        vel_star[1, i] = v
        vel_star[2, i] = w


@cuda.jit(cache=True)
def k_move(pos, vel, ptype, dt, out):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        x, y, z = op.advance(i, pos, vel, ptype, dt)
        out[0, i] = x
        out[1, i] = y
        out[2, i] = z


@cuda.jit(cache=True)
def k_move_walls(pos, body, shift, vwall, pos_out, vel_out):
    i = cuda.grid(1)
    if i < body.shape[0]:
        moves, x, y, z, u, v, w = op.moved_wall(i, pos, body, shift, vwall)
        if moves:
            pos_out[0, i] = x
            pos_out[1, i] = y
            pos_out[2, i] = z
            vel_out[0, i] = u
            vel_out[1, i] = v
            vel_out[2, i] = w


@cuda.jit(cache=True)
def k_collision(pos, vel, ptype, nbr, nbr_base, nbr_count, stride, dist, restitution, vel_out):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        u, v, w = op.collision(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, dist, restitution)
        vel_out[0, i] = u
        vel_out[1, i] = v
        vel_out[2, i] = w


@cuda.jit(cache=True)
def k_collision_move(pos, vel_old, vel_new, dt):
    i = cuda.grid(1)
    if i < pos.shape[1]:
        pos[0, i] += dt * (vel_new[0, i] - vel_old[0, i])
        pos[1, i] += dt * (vel_new[1, i] - vel_old[1, i])
        pos[2, i] += dt * (vel_new[2, i] - vel_old[2, i])


@cuda.jit(cache=True)
def k_number_density_and_surface(pos, ptype, nbr, nbr_base, nbr_count, stride, re, n0, d_over_n0, low, high, alpha_f0,
                                 solve_surface, ndens, surface, bc):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        n, fx, fy, fz = op.number_density_and_asymmetry(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re)
        ndens[i] = n
        role = op.boundary_condition(ptype[i], n, fx, fy, fz, n0, d_over_n0, low, high, alpha_f0)
        surface[i] = 1 if role == op.SURFACE else 0
        bc[i] = op.pressure_role(ptype[i], role, solve_surface)


@cuda.jit(cache=True)
def k_ppe_system(pos, vel, ptype, bc, surface, ndens, normal, p_old, nbr, nbr_base, nbr_count, stride, m, b, row_len,
                 col, val, diag):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        b[i], cnt, d = op.ppe_equation(i, pos, vel, ptype, bc, surface, ndens, normal, p_old, nbr, nbr_base,
                                        nbr_count, stride, col, val, m)
        row_len[i] = cnt
        diag[i] = d


@cuda.jit(cache=True)
def k_relax_memory(pressure, memory, w):
    i = cuda.grid(1)
    if i < pressure.shape[0]:
        op.relax_memory(i, pressure, memory, w)


@cuda.jit(cache=True)
def k_clip_and_zero(pressure, bc, clip):
    i = cuda.grid(1)
    if i < pressure.shape[0]:
        if bc[i] != op.INNER or (clip and pressure[i] < 0.0):
            pressure[i] = 0.0


@cuda.jit(cache=True)
def k_gradient_correction(pos, vel_star, pressure, ptype, memory, nbr, nbr_base, nbr_count, stride, m, vel):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        u, v, w = op.new_velocity(i, pos, vel_star, pressure, ptype, memory, nbr, nbr_base, nbr_count, stride, m)
        vel[0, i] = u
        vel[1, i] = v
        vel[2, i] = w


@cuda.jit(cache=True)
def k_shift(pos, vel, ptype, surface, nbr, nbr_base, nbr_count, stride, re, n0, coef, cap, out):
    i = cuda.grid(1)
    if i < ptype.shape[0]:
        dx, dy, dz = op.shifting_displacement(i, pos, vel, ptype, surface, nbr, nbr_base, nbr_count, stride, re, n0,
                                              coef, cap)
        out[0, i] = pos[0, i] + dx
        out[1, i] = pos[1, i] + dy
        out[2, i] = pos[2, i] + dz


@cuda.jit(cache=True)
def k_remove_escaped(pos, vel, ptype, lo0, lo1, lo2, hi0, hi1, hi2, solid, so0, so1, so2, inv_l0, out):
    i = cuda.grid(1)
    lost = 0.0
    if i < ptype.shape[0]:
        lost = float(nb.take_out_if_escaped(i, pos, vel, ptype, lo0, lo1, lo2, hi0, hi1, hi2, solid, so0, so1, so2, inv_l0))
    _block_sum(lost, out, 0)


@cuda.jit(cache=True)
def k_fluid_stats(pos_a, pos_b, vel, ptype, surface, out):
    """out[0] = max |V|², out[1] = max |pos_a - pos_b|², out[2] += surface count (fluid only)."""
    i = cuda.grid(1)
    v2 = 0.0
    d2 = 0.0
    surf = 0.0
    if i < ptype.shape[0] and ptype[i] == FLUID:
        v2 = vel[0, i] ** 2 + vel[1, i] ** 2 + vel[2, i] ** 2
        d2 = (pos_a[0, i] - pos_b[0, i]) ** 2 + (pos_a[1, i] - pos_b[1, i]) ** 2 + (pos_a[2, i] - pos_b[2, i]) ** 2
        if surface[i] != 0:
            surf = 1.0
    _block_max(v2, out, 0)
    _block_max(d2, out, 1)
    _block_sum(surf, out, 2)


@cuda.jit(cache=True)
def k_probe_sums(pos, ptype, pressure, points, radii, out):
    """out[2k] += Σ W, out[2k + 1] += Σ W P of pressure probe k (docs/method.md eq. 42)."""
    i = cuda.grid(1)
    for k in range(radii.shape[0]):
        w = 0.0
        wp = 0.0
        if i < ptype.shape[0]:
            w = op.probe_weight(pos, ptype, i, points[0, k], points[1, k], points[2, k], radii[k])
            wp = w * pressure[i]
        _block_sum(w, out, 2 * k)
        _block_sum(wp, out, 2 * k + 1)


@cuda.jit(cache=True)
def k_gauge_tops(pos, ptype, ndens, points, radii, up, n_min, out):
    """out[k] = max(out[k], the highest fluid particle at level gauge k) (docs/method.md eq. 43)."""
    i = cuda.grid(1)
    for k in range(radii.shape[0]):
        h = -math.inf
        if i < ptype.shape[0]:
            h = op.gauge_height(pos, ptype, ndens, i, points[0, k], points[1, k], radii[k], up, n_min)
        _block_max(h, out, k)


@cuda.jit(cache=True)
def k_gather(src, dst, order):
    i = cuda.grid(1)
    if i < order.shape[0]:
        dst[i] = src[order[i]]


@cuda.jit(cache=True)
def k_gather3(src, dst, order):
    i = cuda.grid(1)
    if i < order.shape[0]:
        j = order[i]
        dst[0, i] = src[0, j]
        dst[1, i] = src[1, j]
        dst[2, i] = src[2, j]


# ---------------------------------------------------------------- PCG loops
# The PCG's scalars stay on the device (one float64 vector ``sc``): b·b, then per iteration parity
# k = it % 2 the r·r and r·z it starts from (RR[k], RZ[k]) and forms for the next (RR[1 - k],
# RZ[1 - k]), p·q (PQ[k]), and the solve's end (STOPPED = 1, ITERS). Each kernel reads only what an
# earlier kernel finished, and zeroes the sums that a later kernel fills, so the host neither sends
# nor reads a scalar inside the loop: it reads ``sc`` once every few iterations to see if it is done.
SC_BB = 0
SC_RR = (1, 3)
SC_RZ = (2, 4)
SC_PQ = (5, 6)
SC_JUNK = 7  # where a general M's loops put the sums it forms itself
SC_STOPPED = 8
SC_ITERS = 9
SC_SIZE = 10


@cuda.jit(cache=True)
def k_pcg_reset(sc):
    i = cuda.grid(1)
    if i < sc.shape[0]:
        sc[i] = 0.0


@cuda.jit(cache=True)
def k_pcg_residual(row_base, row_len, stride, col, val, diag, x, b, r, p, precondition, general, sc):
    """r = b - A x, p = M^-1 r; sc: b·b, r·r and r·z of iteration 0 (a ``general`` M: the third
    sum goes to SC_JUNK, as that M's r·z comes from its own loop)."""
    i = cuda.grid(1)
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    if i < x.shape[0]:
        ri = b[i] - op.row_times(i, row_base, row_len, stride, col, val, diag, x)
        r[i] = ri
        zi = ri / diag[i] if precondition else ri
        p[i] = zi
        s0 = b[i] * b[i]
        s1 = ri * ri
        s2 = ri * zi
    _block_sum(s0, sc, SC_BB)
    _block_sum(s1, sc, SC_RR[0])
    _block_sum(s2, sc, SC_JUNK if general else SC_RZ[0])


@cuda.jit(cache=True)
def k_pcg_matvec_dot(row_base, row_len, stride, col, val, diag, p, q, x, tol2, it, sc):
    """Iteration ``it`` starts if the solve has not stopped and r·r > tol² b·b; else it records the
    stop. q = A p, PQ[k] = p·q; RR[1 - k], RZ[1 - k] zeroed for this iteration's sums. b = 0: x = 0."""
    i = cuda.grid(1)
    k = it % 2
    bb = sc[SC_BB]
    if it == 0 and bb == 0.0 and i < x.shape[0]:
        x[i] = 0.0
    if sc[SC_STOPPED] != 0.0 or not (bb > 0.0 and sc[SC_RR[k]] > tol2 * bb):  # the same in every thread
        if i == 0 and sc[SC_STOPPED] == 0.0:
            sc[SC_ITERS] = it
            sc[SC_STOPPED] = 1.0
        return
    if i == 0:
        sc[SC_RR[1 - k]] = 0.0
        sc[SC_RZ[1 - k]] = 0.0
    s = 0.0
    if i < p.shape[0]:
        qi = op.row_times(i, row_base, row_len, stride, col, val, diag, p)
        q[i] = qi
        s = p[i] * qi
    _block_sum(s, sc, SC_PQ[k])


@cuda.jit(cache=True)
def k_pcg_update(x, r, p, q, diag, precondition, general, it, sc):
    """alpha = RZ[k] / PQ[k]; x += alpha p, r -= alpha q; RR[1 - k] = r·r, RZ[1 - k] = r·z (M the
    diagonal or the identity; a ``general`` M: r·z from M's own loop). A breakdown (p·q not > 0,
    with a general M r·z too, or NaN) stops the solve at ``it`` iterations."""
    i = cuda.grid(1)
    if sc[SC_STOPPED] != 0.0:
        return
    k = it % 2
    pq = sc[SC_PQ[k]]
    rz = sc[SC_RZ[k]]
    if not (pq > 0.0 and (rz > 0.0 or not general)):
        if i == 0:
            sc[SC_ITERS] = it
            sc[SC_STOPPED] = 1.0
        return
    alpha = rz / pq
    if i == 0:
        sc[SC_PQ[1 - k]] = 0.0
    a = 0.0
    c = 0.0
    if i < x.shape[0]:
        x[i] += alpha * p[i]
        ri = r[i] - alpha * q[i]
        r[i] = ri
        a = ri * ri
        c = ri * ri / diag[i] if precondition else ri * ri
    _block_sum(a, sc, SC_RR[1 - k])
    _block_sum(c, sc, SC_JUNK if general else SC_RZ[1 - k])


@cuda.jit(cache=True)
def k_pcg_direction(p, r, diag, precondition, it, sc):
    """p = M^-1 r + beta p, beta = RZ[1 - k] / RZ[k] (M the diagonal or the identity)."""
    i = cuda.grid(1)
    if sc[SC_STOPPED] != 0.0:
        return
    k = it % 2
    beta = sc[SC_RZ[1 - k]] / sc[SC_RZ[k]]
    if i < p.shape[0]:
        z = r[i] / diag[i] if precondition else r[i]
        p[i] = z + beta * p[i]


@cuda.jit(cache=True)
def k_pcg_direction_z(p, z, it, sc):
    """p = z + beta p, beta = RZ[1 - k] / RZ[k] (z = M r from a general M)."""
    i = cuda.grid(1)
    if sc[SC_STOPPED] != 0.0:
        return
    k = it % 2
    beta = sc[SC_RZ[1 - k]] / sc[SC_RZ[k]]
    if i < p.shape[0]:
        p[i] = z[i] + beta * p[i]


@cuda.jit(cache=True)
def k_direction_z(p, z, beta):
    i = cuda.grid(1)
    if i < p.shape[0]:
        p[i] = z[i] + beta * p[i]


@cuda.jit(cache=True)
def k_dot_into(a, b, sc, slot):
    i = cuda.grid(1)
    s = 0.0
    if i < a.shape[0]:
        s = a[i] * b[i]
    _block_sum(s, sc, slot)


class DevicePcg:
    """:func:`mpsflow.pressure.solve_pcg` and :func:`~mpsflow.pressure.solve_pcg_preconditioned`
    with their scalars on the GPU: the same arithmetic and stopping rule (iterations and answers
    as the host-driven loop gives), the host reading the scalars once every few iterations.

    ``reads`` counts those reads (the loop's only device-to-host copies)."""

    FIRST_CHECK = 4  # iterations before the first look
    MAX_BATCH = 16  # at most this many iterations between two looks

    def __init__(self):
        self.sc = cuda.device_array(SC_SIZE, dtype=np.float64)
        self.reads = 0

    def _look(self):
        self.reads += 1
        return self.sc.copy_to_host()

    def _run(self, iteration, tol, max_iter):
        """Launch ``iteration(it)`` in batches; the batch after a look is the iterations that the
        residual's rate since the last look predicts are left (at least 1)."""
        it, batch, seen = 0, self.FIRST_CHECK, None
        h = None
        while it < max_iter:
            for j in range(min(batch, max_iter - it)):
                iteration(it + j)
            it = min(it + batch, max_iter)
            h = self._look()
            if h[SC_STOPPED] != 0.0:
                break
            rr, stop = h[SC_RR[it % 2]], tol * tol * h[SC_BB]
            batch = self.FIRST_CHECK
            if seen is not None and 0.0 < rr < seen[1] and stop > 0.0:
                rate = math.log(rr / seen[1]) / (it - seen[0])
                batch = min(self.MAX_BATCH, max(1, math.ceil(math.log(stop / rr) / rate)))
            seen = (it, rr)
        if h is None:
            h = self._look()
        iters = int(h[SC_ITERS]) if h[SC_STOPPED] != 0.0 else max_iter
        if h[SC_BB] == 0.0:
            return 0, 0.0
        return iters, math.sqrt(h[SC_RR[iters % 2]] / h[SC_BB])

    def solve(self, matrix, b, x, tol, max_iter, precondition, work):
        """CG with M = diag(A) (``precondition``) or the identity; ``work`` = r, p, q."""
        r, p, q = work
        nb_, sc, tol2 = _blocks(x.shape[0]), self.sc, tol * tol
        k_pcg_reset[1, 32](sc)
        k_pcg_residual[nb_, TPB](*matrix, x, b, r, p, precondition, False, sc)

        def iteration(it):
            k_pcg_matvec_dot[nb_, TPB](*matrix, p, q, x, tol2, it, sc)
            k_pcg_update[nb_, TPB](x, r, p, q, matrix[5], precondition, False, it, sc)
            k_pcg_direction[nb_, TPB](p, r, matrix[5], precondition, it, sc)

        return self._run(iteration, tol, max_iter)

    def solve_preconditioned(self, matrix, b, x, tol, max_iter, apply_m, work):
        """PCG with a general M: ``apply_m(r, z, dot)`` sets z = M r and adds r·z into
        ``dot`` = (sc, slot) if its last loop forms it (returns True), else returns False."""
        r, p, q, z = work
        nb_, sc, tol2 = _blocks(x.shape[0]), self.sc, tol * tol

        def m_times(slot):
            if not apply_m(r, z, (sc, slot)):
                k_dot_into[nb_, TPB](r, z, sc, slot)

        k_pcg_reset[1, 32](sc)
        k_pcg_residual[nb_, TPB](*matrix, x, b, r, p, False, True, sc)
        m_times(SC_RZ[0])
        k_direction_z[nb_, TPB](p, z, 0.0)

        def iteration(it):
            k = it % 2
            k_pcg_matvec_dot[nb_, TPB](*matrix, p, q, x, tol2, it, sc)
            k_pcg_update[nb_, TPB](x, r, p, q, matrix[5], False, True, it, sc)
            m_times(SC_RZ[1 - k])
            k_pcg_direction_z[nb_, TPB](p, z, it, sc)

        return self._run(iteration, tol, max_iter)


# ---------------------------------------------------------------- multigrid preconditioner loops
@cuda.jit(cache=True)
def k_mg_cell_codes(cell, nx, ny, code):
    i = cuda.grid(1)
    if i < cell.shape[0]:
        code[i] = mg.cell_code(cell[i], nx, ny)


@cuda.jit(cache=True)
def k_mg_galerkin_particles(cell_start, sorted_idx, code, bc, row_base, row_len, stride, col, val, diag,
                            nx, ny, nz, A, active):
    c = cuda.grid(1)
    if c < nx * ny * nz:
        mg.galerkin_particle_cell(c, cell_start, sorted_idx, code, bc, row_base, row_len, stride, col, val, diag,
                                  1.0, nx, ny, A, active)


@cuda.jit(cache=True)
def k_mg_galerkin_coarsen(Af, activef, nxf, nyf, nzf, Ac, activec, nxc, nyc):
    c = cuda.grid(1)
    if c < Ac.shape[0]:
        mg.galerkin_coarse_cell(c, Af, activef, nxf, nyf, nzf, Ac, activec, nxc, nyc)


@cuda.jit(cache=True)
def k_mg_restrict_particles(cell_start, sorted_idx, bc, r, rc, act):
    a = cuda.grid(1)
    if a < act.shape[0]:
        rc[act[a]] = mg.restrict_particle_cell(act[a], cell_start, sorted_idx, bc, r)


@cuda.jit(cache=True)
def k_mg_prolong_particles(cell, bc, ec, x):
    i = cuda.grid(1)
    if i < x.shape[0] and bc[i] == op.INNER:
        x[i] += ec[cell[i]]


@cuda.jit(cache=True)
def k_mg_restrict_coarsen(rf, activef, nxf, nyf, nzf, rc, act, nxc, nyc):
    a = cuda.grid(1)
    if a < act.shape[0]:
        rc[act[a]] = mg.restrict_coarse_cell(act[a], rf, activef, nxf, nyf, nzf, nxc, nyc)


@cuda.jit(cache=True)
def k_mg_prolong_coarsen(ec, act, nxc, nyc, xf, activef, nxf, nyf, nzf):
    a = cuda.grid(1)
    if a < act.shape[0]:
        mg.prolong_coarse_cell(act[a], ec, xf, activef, nxf, nyf, nzf, nxc, nyc)


@cuda.jit(cache=True)
def k_mg_stencil_smooth_first(A, b, x, act, omega):
    a = cuda.grid(1)
    if a < act.shape[0]:
        c = act[a]
        x[c] = omega * b[c] / A[c, mg.SELF]


@cuda.jit(cache=True)
def k_mg_stencil_residual(A, b, x, r, act, nx, ny):
    a = cuda.grid(1)
    if a < act.shape[0]:
        c = act[a]
        r[c] = b[c] - mg.stencil_row(A, x, c, nx, ny)


@cuda.jit(cache=True)
def k_mg_stencil_correct(A, r, x, act, omega):
    a = cuda.grid(1)
    if a < act.shape[0]:
        c = act[a]
        x[c] += omega * r[c] / A[c, mg.SELF]


@cuda.jit(cache=True)
def k_mg_coarsest(inv, idx, b, x):
    a = cuda.grid(1)
    if a < idx.shape[0]:
        s = 0.0
        for e in range(idx.shape[0]):
            s += inv[a, e] * b[idx[e]]
        x[idx[a]] = s


@cuda.jit(cache=True)
def k_mg_particle_smooth_first(b, diag, bc, x, omega):
    i = cuda.grid(1)
    if i < b.shape[0]:
        x[i] = omega * b[i] / diag[i] if bc[i] == op.INNER else 0.0


@cuda.jit(cache=True)
def k_mg_particle_combine(r, diag, bc, cell, ec, omega, z, sums, slot):
    i = cuda.grid(1)
    s = 0.0
    if i < r.shape[0]:
        zi = omega * r[i] / diag[i] + ec[cell[i]] if bc[i] == op.INNER else 0.0
        z[i] = zi
        s = r[i] * zi
    _block_sum(s, sums, slot)


@cuda.jit(cache=True)
def k_mg_particle_residual(row_base, row_len, stride, col, val, diag, b, x, r):
    i = cuda.grid(1)
    if i < b.shape[0]:
        r[i] = b[i] - op.row_times(i, row_base, row_len, stride, col, val, diag, x)


@cuda.jit(cache=True)
def k_mg_particle_correct(diag, bc, r, x, omega):
    i = cuda.grid(1)
    if i < x.shape[0] and bc[i] == op.INNER:
        x[i] += omega * r[i] / diag[i]


class CudaMgKernels:
    """The loops of :class:`mpsflow.multigrid.CellMultigrid` on the GPU (same per-cell functions
    as the CPU's ``MgKernels``). Only the list of active cells and the smallest level's dense
    inverse (at most ``multigrid.COARSEST`` cells) pass through the host, once per step."""

    @staticmethod
    def zeros(shape, dtype=np.float64):
        return cuda.to_device(np.zeros(shape, dtype=dtype))

    @staticmethod
    def to_host(a):
        return a.copy_to_host()

    @staticmethod
    def to_device(a):
        return cuda.to_device(np.ascontiguousarray(a))

    @staticmethod
    def active_cells(active):
        idx = np.flatnonzero(active.copy_to_host())  # once per level and step: a few kB
        return cuda.to_device(idx), int(idx.shape[0])

    @staticmethod
    def galerkin_particles(cell_start, sorted_idx, cell, bc, matrix, L, upper=None):
        row_base, row_len, stride, col, val, diag = matrix
        nx, ny, nz = L.shape
        n = cell.shape[0]
        if L.code is None or L.code.shape[0] != n:
            L.code = cuda.device_array(n, dtype=np.int64)
        k_mg_cell_codes[_blocks(n), TPB](cell, nx, ny, L.code)
        k_mg_galerkin_particles[_blocks(nx * ny * nz), TPB](cell_start, sorted_idx, L.code, bc, row_base, row_len,
                                                            stride, col, val, diag, nx, ny, nz, L.A, L.active)

    @staticmethod
    def galerkin_coarsen(F, C):
        k_mg_galerkin_coarsen[_blocks(C.A.shape[0]), TPB](F.A, F.active, *F.shape, C.A, C.active, C.shape[0],
                                                          C.shape[1])

    @staticmethod
    def restrict_particles(cell_start, sorted_idx, bc, r, L):
        if L.n_act:
            k_mg_restrict_particles[_blocks(L.n_act), TPB](cell_start, sorted_idx, bc, r, L.b, L.act)

    @staticmethod
    def prolong_particles(cell, bc, L, x):
        k_mg_prolong_particles[_blocks(x.shape[0]), TPB](cell, bc, L.x, x)

    @staticmethod
    def restrict_coarsen(F, C):
        if C.n_act:
            k_mg_restrict_coarsen[_blocks(C.n_act), TPB](F.r, F.active, *F.shape, C.b, C.act, C.shape[0], C.shape[1])

    @staticmethod
    def prolong_coarsen(C, F):
        if C.n_act:
            k_mg_prolong_coarsen[_blocks(C.n_act), TPB](C.x, C.act, C.shape[0], C.shape[1], F.x, F.active, *F.shape)

    @staticmethod
    def stencil_smooth_first(L, omega):
        if L.n_act:
            k_mg_stencil_smooth_first[_blocks(L.n_act), TPB](L.A, L.b, L.x, L.act, omega)

    @staticmethod
    def stencil_residual(L):
        if L.n_act:
            k_mg_stencil_residual[_blocks(L.n_act), TPB](L.A, L.b, L.x, L.r, L.act, L.shape[0], L.shape[1])

    @staticmethod
    def stencil_correct(L, omega):
        if L.n_act:
            k_mg_stencil_correct[_blocks(L.n_act), TPB](L.A, L.r, L.x, L.act, omega)

    @staticmethod
    def coarsest_solve(inv, idx, b, x):
        if idx.shape[0]:
            k_mg_coarsest[_blocks(idx.shape[0]), TPB](inv, idx, b, x)

    @staticmethod
    def particle_smooth_first(r, matrix, bc, z, omega):
        k_mg_particle_smooth_first[_blocks(r.shape[0]), TPB](r, matrix[5], bc, z, omega)

    @staticmethod
    def particle_combine(r, matrix, bc, cell, L, z, omega, dot):
        """z = ω D^-1 r + the coarse correction; r·z added into dot = (device scalars, slot)."""
        k_mg_particle_combine[_blocks(r.shape[0]), TPB](r, matrix[5], bc, cell, L.x, omega, z, *dot)

    @staticmethod
    def particle_residual(matrix, b, x, r):
        k_mg_particle_residual[_blocks(b.shape[0]), TPB](*matrix, b, x, r)

    @staticmethod
    def particle_correct(matrix, bc, r, x, omega):
        k_mg_particle_correct[_blocks(x.shape[0]), TPB](matrix[5], bc, r, x, omega)


class CudaState:
    """Device arrays of a run (names as in the CPU state)."""


class CudaBackend(StageSequence):
    """One GPU (numba-cuda); float64 or float32 storage (sums and reductions in float64)."""

    name = "cuda"

    def __init__(self, precision="float64"):
        if precision not in ("float64", "float32"):
            raise ValueError(f"unknown precision {precision!r}")
        self.precision = precision
        self.dtype = np.float64 if precision == "float64" else np.float32
        self.pcg = DevicePcg()
        self.stats = cuda.device_array(4, dtype=np.float64)
        self.device_name = "CUDA simulator" if SIM else cuda.get_current_device().name
        if isinstance(self.device_name, bytes):
            self.device_name = self.device_name.decode()

    # -------------------------------------------------------------- memory
    def upload(self, particles: ParticleSet, params, grid, domain) -> CudaState:
        s = CudaState()
        n = particles.n
        f = self.dtype
        s.n, s.params, s.grid, s.domain = n, params, grid, domain
        s.solid = cuda.to_device(domain.solid)
        s.pos = cuda.to_device(particles.pos.astype(f))
        s.vel = cuda.to_device(particles.vel.astype(f))
        s.pressure = cuda.to_device(particles.pressure.astype(f))
        s.pmem = cuda.to_device(particles.pressure_memory.astype(f))
        s.ndens = cuda.to_device(particles.number_density.astype(f))
        s.ptype = cuda.to_device(particles.ptype)
        s.id = cuda.to_device(particles.id)
        s.body = cuda.to_device(particles.body)
        s.normal = cuda.to_device(normal_or_placeholder(particles))  # eq. (48)'s normals, or (3, 1)
        s.pos_star = cuda.to_device(particles.pos.astype(f))
        s.vel_star = cuda.device_array((3, n), dtype=f)
        s.vel_tmp = cuda.device_array((3, n), dtype=f)
        s.bc = cuda.to_device(np.full(n, op.EXCLUDED, dtype=np.uint8))
        s.surface = cuda.to_device(particles.free_surface.astype(np.uint8))
        s.b = cuda.device_array(n, dtype=f)
        s.diag = cuda.to_device(np.ones(n, dtype=f))
        s.row_len = cuda.to_device(np.zeros(n, dtype=np.uint32))
        s.work = tuple(cuda.device_array(n, dtype=f) for _ in range(4))
        s.multigrid = None
        s.nbr_base = cuda.to_device(np.arange(n, dtype=np.uint32))
        s.nbr_count = cuda.device_array(n, dtype=np.uint32)
        s.stride = n
        s.cell = cuda.device_array(n, dtype=np.uint32)
        s.sorted_idx = cuda.device_array(n, dtype=np.uint32)
        ncells = grid.ncells
        s.cell_counts = cuda.device_array(ncells + 2, dtype=np.uint32)
        s.cell_start = cuda.device_array(ncells + 2, dtype=np.uint32)
        s.fill = cuda.device_array(ncells + 2, dtype=np.uint32)
        s.overflow = cuda.device_array(1, dtype=np.int64)
        # capacity: lattice neighbours within the search radius, with room for compression
        r = params.search_radius / params.l0
        lattice = (4.0 / 3.0 * math.pi * r**3) if params.dim == 3 else math.pi * r * r
        s.capacity = max(1, int(lattice * LIST_WIDTH_FACTOR) + (8 if LIST_WIDTH_FACTOR >= 1.0 else 0))
        s.list_regrowths = 0
        self._alloc_lists(s)
        s.have_sort = False
        return s

    def _alloc_lists(self, s):
        m = s.capacity * s.n
        s.nbr = cuda.device_array(m, dtype=np.uint32)
        s.col = cuda.device_array(m, dtype=np.uint32)
        # PPE off-diagonals (method.matrix_precision); float32 runs store everything in float32
        s.val = cuda.device_array(m, dtype=np.float32 if self.dtype == np.float32 else np.dtype(s.params.matrix_dtype))

    def synchronize(self):
        """Wait for the kernels launched so far (launches return at once: a stage's time is its
        work only once the device has finished it)."""
        cuda.synchronize()

    def download(self, s) -> ParticleSet:
        p = ParticleSet(pos=s.pos.copy_to_host().astype(np.float64), vel=s.vel.copy_to_host().astype(np.float64),
                        pressure=s.pressure.copy_to_host().astype(np.float64),
                        number_density=s.ndens.copy_to_host().astype(np.float64),
                        ptype=s.ptype.copy_to_host(), free_surface=s.surface.copy_to_host(), id=s.id.copy_to_host(),
                        body=s.body.copy_to_host(), pressure_memory=s.pmem.copy_to_host().astype(np.float64),
                        normal=s.normal.copy_to_host() if s.normal.shape[1] == s.n else None)
        return p

    def probe_sums(self, s, points, radii):
        """(Σ W, Σ W P) of each pressure probe (docs/method.md eq. 42), summed on the GPU."""
        m = len(radii)
        out = cuda.to_device(np.zeros(2 * m))
        if m:
            k_probe_sums[_blocks(s.n), TPB](s.pos, s.ptype, s.pressure, cuda.to_device(np.ascontiguousarray(points)),
                                            cuda.to_device(np.asarray(radii, dtype=np.float64)), out)
        h = out.copy_to_host()
        return h[0::2], h[1::2]

    def gauge_tops(self, s, points, radii, up, n_min):
        """The highest fluid particle at each level gauge (docs/method.md eq. 43), -inf where none."""
        m = len(radii)
        out = cuda.to_device(np.full(m, -np.inf))
        if m:
            k_gauge_tops[_blocks(s.n), TPB](s.pos, s.ptype, s.ndens, cuda.to_device(np.ascontiguousarray(points)),
                                            cuda.to_device(np.asarray(radii, dtype=np.float64)), up, float(n_min), out)
        return out.copy_to_host()

    # -------------------------------------------------------------- the shared stages' primitives
    def launch(self, name: str, s, *args):
        KERNELS[name][_blocks(s.n), TPB](*args)

    # -------------------------------------------------------------- stages
    def build_neighbours(self, s, reorder=False, at_star=False, radius=None):
        pm, g = s.params, s.grid
        if reorder and s.have_sort:
            self._reorder(s)
        pos = s.pos_star if at_star else s.pos
        ox, oy, oz = g.origin
        nx, ny, nz = g.shape
        inv_w = 1.0 / g.width
        nb_, ncells = _blocks(s.n), g.ncells
        s.cell_counts.copy_to_device(np.zeros(ncells + 2, dtype=np.uint32))
        k_cell_count[nb_, TPB](pos, s.ptype, ox, oy, oz, inv_w, nx, ny, nz, s.cell, s.cell_counts)
        k_exclusive_scan[1, SCAN_THREADS](s.cell_counts, s.cell_start, ncells + 1)
        s.fill.copy_to_device(s.cell_start)
        k_cell_scatter[nb_, TPB](s.cell, s.fill, s.sorted_idx)
        k_sort_cells[_blocks(ncells + 1), TPB](s.cell_start, s.sorted_idx, ncells)
        s.have_sort = True
        r2 = (radius or pm.search_radius) ** 2
        while True:
            s.overflow.copy_to_device(np.zeros(1, dtype=np.int64))
            k_neighbours[nb_, TPB](pos, s.ptype, s.cell_start, s.sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2,
                                   s.nbr, s.nbr_count, s.capacity, s.overflow)
            need = int(s.overflow.copy_to_host()[0])
            if need == 0:
                break
            s.capacity = int(need * 1.25) + 4
            s.list_regrowths += 1
            self._alloc_lists(s)
        if getattr(s, "pos_build", None) is None or s.pos_build.shape != pos.shape:
            s.pos_build = cuda.device_array_like(pos)
        s.pos_build.copy_to_device(pos)  # the positions this list was built at

    def _reorder(self, s):
        order = s.sorted_idx
        nb_ = _blocks(s.n)
        for name in ("pos", "vel", "pos_star") + (("normal",) if s.normal.shape[1] == s.n else ()):
            src = getattr(s, name)
            dst = cuda.device_array_like(src)
            k_gather3[nb_, TPB](src, dst, order)
            setattr(s, name, dst)
        for name in ("pressure", "pmem", "ndens", "ptype", "id", "body", "bc", "surface", "b", "diag", "row_len"):
            src = getattr(s, name)
            dst = cuda.device_array_like(src)
            k_gather[nb_, TPB](src, dst, order)
            setattr(s, name, dst)

    def neighbour_list(self, s) -> tuple:
        return s.nbr, s.nbr_base, s.nbr_count, s.stride

    def fluid_stats(self, s, pos_a, pos_b, vel) -> tuple[float, float, int]:
        self.stats.copy_to_device(np.zeros(4))
        k_fluid_stats[_blocks(s.n), TPB](pos_a, pos_b, vel, s.ptype, s.surface, self.stats)
        h = self.stats.copy_to_host()
        return math.sqrt(h[0]), math.sqrt(h[1]), int(round(h[2]))

    def _walls_on_device(self, s, walls):
        """The step's (shift, velocity) on the device: copied once per step (the stages reuse it)."""
        if getattr(s, "walls_src", None) is not walls:
            s.walls_src = walls
            s.walls_dev = tuple(cuda.to_device(np.ascontiguousarray(a, dtype=np.float64)) for a in walls)
            s.walls_zero = cuda.to_device(np.zeros_like(walls[0], dtype=np.float64))
        return s.walls_dev

    def move_walls(self, s, walls, pos_out, vel_out):
        shift, vwall = self._walls_on_device(s, walls)
        k_move_walls[_blocks(s.n), TPB](s.pos, s.body, shift, vwall, pos_out, vel_out)

    def set_wall_velocity(self, s, walls):
        """Moving walls carry their step's velocity from the step's start (``walls``: the bodies'
        (shift, velocity), :meth:`mpsflow.motion.WallMotions.step`)."""
        _, vwall = self._walls_on_device(s, walls)
        k_move_walls[_blocks(s.n), TPB](s.pos, s.body, s.walls_zero, vwall, s.pos, s.vel)

    def predict_positions(self, s, walls=None) -> float:
        pm = s.params
        nb_ = _blocks(s.n)
        k_move[nb_, TPB](s.pos, s.vel_star, s.ptype, pm.dt, s.pos_star)
        if walls is not None:
            self.move_walls(s, walls, s.pos_star, s.vel_star)
        if pm.collision:
            k_collision[nb_, TPB](s.pos_star, s.vel_star, s.ptype, *self.neighbour_list(s), pm.collision_dist,
                                  pm.restitution, s.vel_tmp)
            k_collision_move[nb_, TPB](s.pos_star, s.vel_star, s.vel_tmp, pm.dt)
            s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star
        return self.fluid_stats(s, s.pos_star, s.pos_build, s.vel_star)[1]

    def solve_pressure(self, s):
        pm = s.params
        nb_ = _blocks(s.n)
        k_clip_and_zero[nb_, TPB](s.pressure, s.bc, False)
        matrix = (s.nbr_base, s.row_len, s.stride, s.col, s.val, s.diag)
        if pm.solver == "mg_cg":
            if s.multigrid is None:
                s.multigrid = CellMultigrid(s.grid.shape, CudaMgKernels, pm.mg_particle_level)
            s.multigrid.setup(s.cell_start, s.sorted_idx, s.cell, s.bc, matrix)
            it, res = self.pcg.solve_preconditioned(matrix, s.b, s.pressure, pm.tol, pm.max_iter,
                                                    s.multigrid.apply, s.work)
        else:
            it, res = self.pcg.solve(matrix, s.b, s.pressure, pm.tol, pm.max_iter, pm.precondition, s.work[:3])
        k_clip_and_zero[nb_, TPB](s.pressure, s.bc, pm.clip)
        return it, res

    def remember_pressure(self, s):
        """P~ of docs/method.md eq. (41) set to the pressure (the start of a run)."""
        s.pmem.copy_to_device(s.pressure)

    def pressure_to_host(self, s) -> np.ndarray:
        """A float64 copy of the pressure."""
        return s.pressure.copy_to_host().astype(np.float64)

    def source_to_host(self, s) -> np.ndarray:
        """A float64 copy of the assembled PPE's right-hand side."""
        return s.b.copy_to_host().astype(np.float64)

    def pressure_from_host(self, s, values):
        s.pressure.copy_to_device(np.ascontiguousarray(values, dtype=self.dtype))

    def clip_pressure(self, s):
        """The solve's last stage on the present pressure: 0 off the unknowns, negatives clipped if
        the case clips."""
        k_clip_and_zero[_blocks(s.n), TPB](s.pressure, s.bc, s.params.clip)

    def remove_escaped_particles(self, s, offset=None) -> int:
        lo, hi = s.domain.lo, s.domain.hi
        self.stats.copy_to_device(np.zeros(4))
        so = s.domain.solid_origin if offset is None else s.domain.solid_origin + offset
        k_remove_escaped[_blocks(s.n), TPB](s.pos, s.vel, s.ptype, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2],
                                             s.solid, so[0], so[1], so[2], 1.0 / s.domain.l0, self.stats)
        return int(round(self.stats.copy_to_host()[0]))

    def build_positions(self, s) -> np.ndarray:
        """The positions the current neighbour list was built at (host copy)."""
        return s.pos_build.copy_to_host()

    def rebuild_at(self, s, pos_build, radius):
        """Build the neighbour list at ``pos_build`` (no reordering): a resumed run's list."""
        s.pos_star.copy_to_device(np.ascontiguousarray(pos_build, dtype=s.pos_star.dtype))
        self.build_neighbours(s, reorder=False, at_star=True, radius=radius)

    def cell_order(self, s):
        return s.sorted_idx.copy_to_host() if s.have_sort else None

    def set_cell_order(self, s, order):
        if order is not None:
            s.sorted_idx = cuda.to_device(np.ascontiguousarray(order, dtype=np.uint32))
            s.have_sort = True

    def initial_state(self, s):
        self.build_neighbours(s)
        s.pos_star.copy_to_device(s.pos)
        self.number_density_and_free_surface(s)


#: The kernels the shared stages launch by name (mpsflow.stages.LOOPS): ``k_<name>`` for each CPU loop.
KERNELS = {name: globals()[f"k_{name}"] for name in LOOPS}
