"""CPU backend: Numba ``prange`` loops (all cores) around the per-particle physics, and
:class:`CpuBackend`, the stage methods the time step calls on them.

Only loop code lives here; the physics is in :mod:`mpsflow.operators` and
:mod:`mpsflow.neighbours`. Reductions are blocked in a fixed number of chunks so results do not
depend on the thread count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from . import multigrid as mg
from . import neighbours as nb
from . import operators as op
from .multigrid import CellMultigrid
from .particles import FLUID, ParticleSet, normal_or_placeholder
from .pressure import solve_pcg, solve_pcg_preconditioned
from .stages import LOOPS, StageSequence

NBLOCKS = 256  # fixed reduction blocks: deterministic sums for any number of threads


# ---------------------------------------------------------------- neighbour search
@njit(cache=True)
def cell_sort(pos, ptype, ox, oy, oz, inv_w, nx, ny, nz):
    """Counting sort of particles by cell: returns (cell_start, sorted_idx, cell_of_particle)."""
    n = ptype.shape[0]
    ncells = nx * ny * nz
    cell = np.empty(n, dtype=np.uint32)
    counts = np.zeros(ncells + 2, dtype=np.uint32)
    for i in range(n):
        c = nb.particle_cell(i, pos, ptype, ox, oy, oz, inv_w, nx, ny, nz)
        cell[i] = c
        counts[c + 1] += 1
    for c in range(ncells + 1):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    sorted_idx = np.empty(n, dtype=np.uint32)
    for i in range(n):
        c = cell[i]
        sorted_idx[fill[c]] = i
        fill[c] += 1
    return counts, sorted_idx, cell


@njit(parallel=True, cache=True)
def _count_neighbours(pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2, counts):
    dummy = np.empty(0, dtype=np.uint32)
    for i in prange(ptype.shape[0]):
        counts[i] = nb.scan_neighbours(i, pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w,
                                       nx, ny, nz, r2, dummy, -1, 1, 0)


@njit(parallel=True, cache=True)
def _fill_neighbours(pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2, nbr_base, capacity,
                     nbr, counts):
    """Write up to capacity[i] neighbours of i from nbr_base[i]; counts[i] = the full count."""
    for i in prange(ptype.shape[0]):
        counts[i] = nb.scan_neighbours(i, pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2,
                                       nbr, np.int64(nbr_base[i]), 1, capacity[i])


def neighbour_list(pos, ptype, grid, radius, buffer=None, previous_count=None):
    """Cell list + neighbour list within ``radius`` in compressed rows (stride 1).

    ``buffer``: the previous step's ``nbr`` array, reused when it is large enough (a fresh array
    of ~20 M entries costs a quarter of the search in page faults). ``previous_count``: the
    particles' neighbour counts of the previous list; then each row gets that count plus a margin
    (:func:`row_capacity`) and one fill pass both finds and writes the neighbours — a count pass
    and a second fill happen only when some row outgrew its margin (or without a previous list).
    Returns (nbr, nbr_base, nbr_count, sorted_idx, cell_start, cell); rows may have gaps between
    them and ``nbr`` may be longer than the list; the cell list (``cell_start``, ``sorted_idx``,
    ``cell``) also gives the multigrid its aggregates."""
    ox, oy, oz = grid.origin
    nx, ny, nz = grid.shape
    inv_w = 1.0 / grid.width
    cell_start, sorted_idx, cell = cell_sort(pos, ptype, ox, oy, oz, inv_w, nx, ny, nz)
    n = ptype.shape[0]
    r2 = radius * radius
    nbr_count = np.zeros(n, dtype=np.uint32)
    if previous_count is not None and previous_count.shape[0] == n:
        capacity = row_capacity(previous_count)
        nbr, nbr_base = _rows(capacity, buffer)
        _fill_neighbours(pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2, nbr_base,
                         capacity, nbr, nbr_count)
        if not _overflowed(capacity, nbr_count):
            return nbr, nbr_base, nbr_count, sorted_idx, cell_start, cell
    else:
        _count_neighbours(pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2, nbr_count)
    nbr, nbr_base = _rows(nbr_count, buffer)
    _fill_neighbours(pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz, r2, nbr_base, nbr_count,
                     nbr, nbr_count)
    return nbr, nbr_base, nbr_count, sorted_idx, cell_start, cell


@njit(parallel=True, cache=True)
def row_capacity(count):
    """Room for a particle's neighbours next step: its count now plus 6 plus 1/8 (a particle's
    count changes by a few per step; an overflow only costs the two-pass search)."""
    cap = np.empty(count.shape[0], dtype=np.uint32)
    for i in prange(count.shape[0]):
        cap[i] = count[i] + 6 + count[i] // 8
    return cap


def _rows(lengths, buffer):
    """Row starts for rows of the given lengths, and a list array that holds them (``buffer`` if
    large enough)."""
    ends = np.cumsum(lengths, dtype=np.uint64)
    total = int(ends[-1]) if lengths.shape[0] else 0
    if total >= 2**32:
        raise MemoryError("neighbour list exceeds 2^32 entries")
    base = (ends - lengths).astype(np.uint32)
    if buffer is not None and buffer.shape[0] >= max(total, 1):
        return buffer, base
    return np.empty(max(int(total * 1.2), 1), dtype=np.uint32), base  # headroom for the next steps


@njit(parallel=True, cache=True)
def _overflowed(capacity, count):
    """True when some row found more neighbours than its capacity."""
    bad = 0
    for i in prange(count.shape[0]):
        if count[i] > capacity[i]:
            bad += 1
    return bad > 0


# ---------------------------------------------------------------- explicit stages
@njit(parallel=True, cache=True)
def viscosity_gravity(pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re_lap, lap_coef, nu, dt, gx, gy, gz, vel_star):
    for i in prange(ptype.shape[0]):
        u, v, w = op.viscosity_gravity(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re_lap, lap_coef, nu, dt, gx, gy, gz)
        vel_star[0, i] = u
        vel_star[1, i] = v
        vel_star[2, i] = w


@njit(parallel=True, cache=True)
def move(pos, vel, ptype, dt, out):
    """out = pos + dt vel for fluid particles (docs/method.md eq. 12 and 15); others stay."""
    for i in prange(ptype.shape[0]):
        x, y, z = op.advance(i, pos, vel, ptype, dt)
        out[0, i] = x
        out[1, i] = y
        out[2, i] = z


@njit(parallel=True, cache=True)
def move_walls(pos, body, shift, vwall, pos_out, vel_out):
    """Wall and dummy particles of moving solids to the step's end, at its velocity (docs/method.md eq. 24)."""
    for i in prange(body.shape[0]):
        moves, x, y, z, u, v, w = op.moved_wall(i, pos, body, shift, vwall)
        if moves:
            pos_out[0, i] = x
            pos_out[1, i] = y
            pos_out[2, i] = z
            vel_out[0, i] = u
            vel_out[1, i] = v
            vel_out[2, i] = w


@njit(parallel=True, cache=True)
def collision(pos, vel, ptype, nbr, nbr_base, nbr_count, stride, dist, restitution, dt, vel_out, pos_inout):
    for i in prange(ptype.shape[0]):
        u, v, w = op.collision(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, dist, restitution)
        vel_out[0, i] = u
        vel_out[1, i] = v
        vel_out[2, i] = w
    for i in prange(ptype.shape[0]):
        pos_inout[0, i] += dt * (vel_out[0, i] - vel[0, i])
        pos_inout[1, i] += dt * (vel_out[1, i] - vel[1, i])
        pos_inout[2, i] += dt * (vel_out[2, i] - vel[2, i])


@njit(parallel=True, cache=True)
def number_density_and_surface(pos, ptype, nbr, nbr_base, nbr_count, stride, re, n0, d_over_n0, low, high, alpha_f0,
                               solve_surface, ndens, surface, bc):
    for i in prange(ptype.shape[0]):
        n, fx, fy, fz = op.number_density_and_asymmetry(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re)
        ndens[i] = n
        role = op.boundary_condition(ptype[i], n, fx, fy, fz, n0, d_over_n0, low, high, alpha_f0)
        surface[i] = 1 if role == op.SURFACE else 0
        bc[i] = op.pressure_role(ptype[i], role, solve_surface)


@njit(parallel=True, cache=True)
def ppe_system(pos, vel, ptype, bc, surface, ndens, normal, p_old, nbr, nbr_base, nbr_count, stride, m, b, row_len,
               col, val, diag):
    """Every row of the PPE (:func:`mpsflow.operators.ppe_equation`; ``m``: its PpeRow)."""
    for i in prange(ptype.shape[0]):
        b[i], cnt, d = op.ppe_equation(i, pos, vel, ptype, bc, surface, ndens, normal, p_old, nbr, nbr_base,
                                        nbr_count, stride, col, val, m)
        row_len[i] = cnt
        diag[i] = d


@njit(parallel=True, cache=True)
def gradient_correction(pos, vel_star, pressure, ptype, memory, nbr, nbr_base, nbr_count, stride, m, vel):
    """docs/method.md eq. (14): V^{n+1} = V* - (dt/rho) <grad P^{n+1}> (fluid), plus eq. (40) where
    ``m.ds_dist`` > 0 and eq. (41) where ``m.alpha`` > 0 (``memory`` updated); others at rest
    (``m``: an :data:`mpsflow.operators.Correction`)."""
    for i in prange(ptype.shape[0]):
        u, v, w = op.new_velocity(i, pos, vel_star, pressure, ptype, memory, nbr, nbr_base, nbr_count, stride, m)
        vel[0, i] = u
        vel[1, i] = v
        vel[2, i] = w


@njit(parallel=True, cache=True)
def shift(pos, vel, ptype, surface, nbr, nbr_base, nbr_count, stride, re, n0, coef, cap, out):
    """docs/method.md eqs. (37), (38): out = r + δr (fluid), r elsewhere (Jacobi: every shift
    from the same positions)."""
    for i in prange(ptype.shape[0]):
        dx, dy, dz = op.shifting_displacement(i, pos, vel, ptype, surface, nbr, nbr_base, nbr_count, stride, re, n0,
                                              coef, cap)
        out[0, i] = pos[0, i] + dx
        out[1, i] = pos[1, i] + dy
        out[2, i] = pos[2, i] + dz


@njit(parallel=True, cache=True)
def remove_escaped(pos, vel, ptype, lo0, lo1, lo2, hi0, hi1, hi2, solid, so0, so1, so2, inv_l0):
    """Fluid particles outside the domain box, inside a solid beyond its wall layer, or with a
    non-finite position become GHOST. Returns the number of lost particles (all so far)."""
    lost = 0
    for i in prange(ptype.shape[0]):
        lost += nb.take_out_if_escaped(i, pos, vel, ptype, lo0, lo1, lo2, hi0, hi1, hi2, solid, so0, so1, so2, inv_l0)
    return lost


@njit(parallel=True, cache=True)
def fluid_stats(pos_a, pos_b, vel, ptype, surface):
    """(max |V|, max |pos_a - pos_b|, surface count) over fluid particles."""
    n = ptype.shape[0]
    vmax = np.zeros(NBLOCKS)
    dmax = np.zeros(NBLOCKS)
    surf = np.zeros(NBLOCKS, dtype=np.int64)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        for i in range(blk * size, min(n, (blk + 1) * size)):
            if ptype[i] == FLUID:
                v2 = vel[0, i] ** 2 + vel[1, i] ** 2 + vel[2, i] ** 2
                d2 = (pos_a[0, i] - pos_b[0, i]) ** 2 + (pos_a[1, i] - pos_b[1, i]) ** 2 + (pos_a[2, i] - pos_b[2, i]) ** 2
                vmax[blk] = max(vmax[blk], v2)
                dmax[blk] = max(dmax[blk], d2)
                if surface[i] != 0:
                    surf[blk] += 1
    return np.sqrt(vmax.max()), np.sqrt(dmax.max()), surf.sum()


# ---------------------------------------------------------------- PPE solver (Jacobi PCG)
@njit(parallel=True, cache=True)
def _matvec_dot(row_base, row_len, stride, col, val, diag, p, q):
    """q = A p; returns p·q (blocked)."""
    n = p.shape[0]
    part = np.zeros(NBLOCKS)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        s = 0.0
        for i in range(blk * size, min(n, (blk + 1) * size)):
            qi = op.row_times(i, row_base, row_len, stride, col, val, diag, p)
            q[i] = qi
            s += p[i] * qi
        part[blk] = s
    return part.sum()


@njit(parallel=True, cache=True)
def _update(x, r, p, q, diag, alpha, precondition):
    """x += alpha p; r -= alpha q; returns (r·r, r·z) with z = r / diag (or r)."""
    n = x.shape[0]
    rr = np.zeros(NBLOCKS)
    rz = np.zeros(NBLOCKS)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        a = 0.0
        c = 0.0
        for i in range(blk * size, min(n, (blk + 1) * size)):
            x[i] += alpha * p[i]
            ri = r[i] - alpha * q[i]
            r[i] = ri
            a += ri * ri
            c += ri * ri / diag[i] if precondition else ri * ri
        rr[blk] = a
        rz[blk] = c
    return rr.sum(), rz.sum()


@njit(parallel=True, cache=True)
def _direction(p, r, diag, beta, precondition):
    for i in prange(p.shape[0]):
        z = r[i] / diag[i] if precondition else r[i]
        p[i] = z + beta * p[i]


@njit(parallel=True, cache=True)
def _residual(row_base, row_len, stride, col, val, diag, x, b, r, p, precondition, have_product=False):
    """r = b - A x, p = M^-1 r; returns (b·b, r·r, r·p). ``have_product``: r already holds A x
    (formed from the upper triangle, :class:`SymmetricPcgKernels`)."""
    n = x.shape[0]
    bb = np.zeros(NBLOCKS)
    rr = np.zeros(NBLOCKS)
    rz = np.zeros(NBLOCKS)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for i in range(blk * size, min(n, (blk + 1) * size)):
            ri = b[i] - (r[i] if have_product else op.row_times(i, row_base, row_len, stride, col, val, diag, x))
            r[i] = ri
            zi = ri / diag[i] if precondition else ri
            p[i] = zi
            s0 += b[i] * b[i]
            s1 += ri * ri
            s2 += ri * zi
        bb[blk] = s0
        rr[blk] = s1
        rz[blk] = s2
    return bb.sum(), rr.sum(), rz.sum()


@njit(parallel=True, cache=True)
def _dot(a, b):
    n = a.shape[0]
    part = np.zeros(NBLOCKS)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        s = 0.0
        for i in range(blk * size, min(n, (blk + 1) * size)):
            s += a[i] * b[i]
        part[blk] = s
    return part.sum()


@njit(parallel=True, cache=True)
def _direction_z(p, z, beta):
    for i in prange(p.shape[0]):
        p[i] = z[i] + beta * p[i]


# ---------------------------------------------------------------- symmetric matrix products
# The PPE matrix is symmetric and the CG loop is bound by the memory traffic of its product with
# the search direction, so the CPU stores the strict upper triangle once more (half the entries)
# and forms q = A p from it: row i adds a_ij p_j to q_i and a_ij p_i to q_j. j - i <= W (the
# matrix's bandwidth, small because particles are ordered by cell), so with the rows cut into
# chunks of at least W rows, row chunk t scatters only into chunks t and t + 1: the even chunks run
# in parallel, then the odd ones, each writing straight into q (no private buffers). The chunk count
# depends on n and W only (a multiple of 4, so each phase splits evenly over 2 threads), so the sums
# are the same for any thread count. docs/performance.md compares it with private buffers per
# chunk and with the full rows.
MAX_SYM_CHUNKS = 64


@njit(parallel=True, cache=True)
def _count_upper(row_base, row_len, col, cnt):
    for i in prange(row_len.shape[0]):
        c = 0
        a = row_base[i]
        for kk in range(row_len[i]):
            if col[a + kk] > i:
                c += 1
        cnt[i] = c


@njit(parallel=True, cache=True)
def _fill_upper(row_base, row_len, col, val, start, col_u, val_u):
    """Strict upper triangle into compressed rows start[i]..start[i+1]; returns the bandwidth W."""
    n = row_len.shape[0]
    wmax = np.zeros(NBLOCKS, dtype=np.int64)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        w = 0
        for i in range(blk * size, min(n, (blk + 1) * size)):
            a = row_base[i]
            c = start[i]
            for kk in range(row_len[i]):
                j = col[a + kk]
                if j > i:
                    col_u[c] = j
                    val_u[c] = val[a + kk]
                    c += 1
                    w = max(w, j - i)
        wmax[blk] = w
    return wmax.max()


def sym_chunks(n, width):
    """Row chunks of the two-phase product: a multiple of 4 (at most MAX_SYM_CHUNKS) whose chunks
    are at least ``width`` rows, else 2 (n >= 2 width), else 0 (use the full rows)."""
    w = max(int(width), 1)
    c = min(MAX_SYM_CHUNKS, 4 * (n // (4 * w)))
    return c if c >= 4 else (2 if n >= 2 * w else 0)


class UpperTriangle:
    """The strict upper triangle of one step's PPE matrix (compressed rows), buffers kept between
    steps; :meth:`build` returns False when the bandwidth is too large for the two-phase product
    (then the full rows are used)."""

    def __init__(self):
        self.start = self.length = self.col = self.val = None
        self.width = 0
        self.chunks = 0

    def build(self, matrix, n):
        row_base, row_len, _stride, col, val, _diag = matrix
        cnt = np.empty(n + 1, dtype=np.int64)
        cnt[0] = 0
        _count_upper(row_base, row_len, col, cnt[1:])
        start = np.cumsum(cnt)
        total = int(start[-1])
        if self.col is None or self.col.shape[0] < total or self.val.dtype != val.dtype:
            self.col = np.empty(int(total * 1.2) + 16, dtype=np.uint32)
            self.val = np.empty(self.col.shape[0], dtype=val.dtype)
        self.start, self.length = start, cnt[1:]  # row i: start[i] .. start[i] + length[i]
        self.width = int(_fill_upper(row_base, row_len, col, val, start, self.col, self.val))
        self.chunks = sym_chunks(n, self.width)
        return self.chunks > 0


@njit(cache=True)
def _sym_rows(a0, a1, start, col_u, val_u, p, q):
    """Rows a0..a1-1 of q = A p from the upper triangle: q_i += sum_j a_ij p_j, q_j += a_ij p_i."""
    for i in range(a0, a1):
        pi = p[i]
        s = 0.0
        for e in range(start[i], start[i + 1]):
            j = col_u[e]
            v = val_u[e]
            s += v * p[j]
            q[j] += v * pi
        q[i] += s


@njit(parallel=True, cache=True)
def _sym_matvec_dot(start, col_u, val_u, nchunks, diag, p, q):
    """q = A p from the diagonal and the strict upper triangle in two phases of alternate row
    chunks (each >= the bandwidth); returns p·q (summed per odd chunk, in a fixed order)."""
    n = p.shape[0]
    chunk = (n + nchunks - 1) // nchunks
    half = nchunks // 2
    for u in prange(half):  # even chunks; each first sets q = D p on its rows and the next chunk's
        a0 = 2 * u * chunk
        for i in range(a0, min(n, a0 + 2 * chunk)):
            q[i] = diag[i] * p[i]
        _sym_rows(a0, min(n, a0 + chunk), start, col_u, val_u, p, q)
    part = np.zeros(half)
    for u in prange(half):  # odd chunks; then q is final on this chunk and the next (even) one
        a0 = (2 * u + 1) * chunk
        _sym_rows(min(n, a0), min(n, a0 + chunk), start, col_u, val_u, p, q)
        acc = 0.0
        for i in range(0 if u == 0 else a0, min(n, a0 + 2 * chunk)):
            acc += p[i] * q[i]
        part[u] = acc
    return part.sum()


class PcgKernels:
    """The four fused loops of PCG on the CPU (see :func:`mpsflow.pressure.solve_pcg`)."""

    residual = staticmethod(_residual)
    matvec_dot = staticmethod(_matvec_dot)
    update = staticmethod(_update)
    direction = staticmethod(_direction)
    dot = staticmethod(_dot)
    direction_z = staticmethod(_direction_z)

    @staticmethod
    def zero(x):
        x[:] = 0.0


class SymmetricPcgKernels(PcgKernels):
    """PcgKernels whose matrix products (the initial residual's and CG's) use the upper triangle
    ``upper`` of the same matrix (:class:`UpperTriangle`)."""

    def __init__(self, upper):
        self.upper = upper

    def matvec_dot(self, row_base, row_len, stride, col, val, diag, p, q):
        u = self.upper
        return _sym_matvec_dot(u.start, u.col, u.val, u.chunks, diag, p, q)

    def residual(self, row_base, row_len, stride, col, val, diag, x, b, r, p, precondition):
        self.matvec_dot(row_base, row_len, stride, col, val, diag, x, r)
        return _residual(row_base, row_len, stride, col, val, diag, x, b, r, p, precondition, True)


@njit(parallel=True, cache=True)
def relax_memory(pressure, memory, w):
    """docs/method.md eq. (52) on every particle (:func:`operators.relax_memory`)."""
    for i in prange(pressure.shape[0]):
        op.relax_memory(i, pressure, memory, w)


@njit(parallel=True, cache=True)
def clip_and_zero(pressure, bc, clip):
    """P = 0 off the unknowns (surface, dummy, lost); optionally P = max(P, 0)."""
    for i in prange(pressure.shape[0]):
        if bc[i] != op.INNER or (clip and pressure[i] < 0.0):
            pressure[i] = 0.0


# ---------------------------------------------------------------- multigrid preconditioner loops
@njit(parallel=True, cache=True)
def _mg_galerkin_particles(cell_start, sorted_idx, cell, bc, row_base, row_len, stride, col, val, diag, nx, ny, nz,
                           A, active, code):
    for i in prange(cell.shape[0]):
        code[i] = mg.cell_code(cell[i], nx, ny)
    for c in prange(nx * ny * nz):
        mg.galerkin_particle_cell(c, cell_start, sorted_idx, code, bc, row_base, row_len, stride, col, val, diag,
                                  1.0, nx, ny, A, active)


@njit(parallel=True, cache=True)
def _mg_galerkin_upper(cell_start, sorted_idx, cell, bc, start, length, col_u, val_u, diag, nx, ny, nz, G, A, active,
                       code):
    for i in prange(cell.shape[0]):
        code[i] = mg.cell_code(cell[i], nx, ny)
    for c in prange(nx * ny * nz):
        if cell_start[c] < cell_start[c + 1]:
            mg.galerkin_particle_cell(c, cell_start, sorted_idx, code, bc, start, length, 1, col_u, val_u, diag, 0.5,
                                      nx, ny, G, active)
        else:
            active[c] = 0
    for c in prange(nx * ny * nz):
        mg.galerkin_mirror_cell(c, G, active, nx, ny, nz, A)


@njit(parallel=True, cache=True)
def _mg_galerkin_coarsen(Af, activef, nxf, nyf, nzf, Ac, activec, nxc, nyc):
    for c in prange(Ac.shape[0]):
        mg.galerkin_coarse_cell(c, Af, activef, nxf, nyf, nzf, Ac, activec, nxc, nyc)


@njit(parallel=True, cache=True)
def _mg_restrict_particles(cell_start, sorted_idx, bc, r, rc, act):
    for a in prange(act.shape[0]):
        rc[act[a]] = mg.restrict_particle_cell(act[a], cell_start, sorted_idx, bc, r)


@njit(parallel=True, cache=True)
def _mg_prolong_particles(cell, bc, ec, x):
    for i in prange(x.shape[0]):
        if bc[i] == op.INNER:
            x[i] += ec[cell[i]]


@njit(parallel=True, cache=True)
def _mg_restrict_coarsen(rf, activef, nxf, nyf, nzf, rc, act, nxc, nyc):
    for a in prange(act.shape[0]):
        rc[act[a]] = mg.restrict_coarse_cell(act[a], rf, activef, nxf, nyf, nzf, nxc, nyc)


@njit(parallel=True, cache=True)
def _mg_prolong_coarsen(ec, act, nxc, nyc, xf, activef, nxf, nyf, nzf):
    for a in prange(act.shape[0]):
        mg.prolong_coarse_cell(act[a], ec, xf, activef, nxf, nyf, nzf, nxc, nyc)


@njit(parallel=True, cache=True)
def _mg_stencil_smooth_first(A, b, x, act, omega):
    for a in prange(act.shape[0]):
        c = act[a]
        x[c] = omega * b[c] / A[c, mg.SELF]


@njit(parallel=True, cache=True)
def _mg_stencil_residual(A, b, x, r, act, nx, ny):
    for a in prange(act.shape[0]):
        c = act[a]
        r[c] = b[c] - mg.stencil_row(A, x, c, nx, ny)


@njit(parallel=True, cache=True)
def _mg_stencil_correct(A, r, x, act, omega):
    for a in prange(act.shape[0]):
        c = act[a]
        x[c] += omega * r[c] / A[c, mg.SELF]


@njit(parallel=True, cache=True)
def _mg_particle_smooth_first(b, diag, bc, x, omega):
    for i in prange(b.shape[0]):
        x[i] = omega * b[i] / diag[i] if bc[i] == op.INNER else 0.0


@njit(parallel=True, cache=True)
def _mg_particle_combine(r, diag, bc, cell, ec, omega, z):
    """z = omega r / diag + ec[cell] on the inner particles (0 elsewhere); returns r·z (blocked
    as :func:`_dot`)."""
    n = r.shape[0]
    part = np.zeros(NBLOCKS)
    size = (n + NBLOCKS - 1) // NBLOCKS
    for blk in prange(NBLOCKS):
        s = 0.0
        for i in range(blk * size, min(n, (blk + 1) * size)):
            zi = omega * r[i] / diag[i] + ec[cell[i]] if bc[i] == op.INNER else 0.0
            z[i] = zi
            s += r[i] * zi
        part[blk] = s
    return part.sum()


@njit(parallel=True, cache=True)
def _mg_particle_residual(row_base, row_len, stride, col, val, diag, b, x, r):
    for i in prange(b.shape[0]):
        r[i] = b[i] - op.row_times(i, row_base, row_len, stride, col, val, diag, x)


@njit(parallel=True, cache=True)
def _mg_particle_correct(diag, bc, r, x, omega):
    for i in prange(x.shape[0]):
        if bc[i] == op.INNER:
            x[i] += omega * r[i] / diag[i]


class MgKernels:
    """The loops of :class:`mpsflow.multigrid.CellMultigrid` on the CPU (Numba prange)."""

    @staticmethod
    def zeros(shape, dtype=np.float64):
        return np.zeros(shape, dtype=dtype)

    @staticmethod
    def to_host(a):
        return a

    @staticmethod
    def to_device(a):
        return a

    @staticmethod
    def active_cells(active):
        idx = np.flatnonzero(active)
        return idx, int(idx.shape[0])

    @staticmethod
    def galerkin_particles(cell_start, sorted_idx, cell, bc, matrix, L, upper=None):
        row_base, row_len, stride, col, val, diag = matrix
        if L.code is None or L.code.shape[0] != cell.shape[0]:
            L.code = np.empty(cell.shape[0], dtype=np.int64)
        if upper is not None:
            if L.half is None:
                L.half = np.empty_like(L.A)
            _mg_galerkin_upper(cell_start, sorted_idx, cell, bc, upper.start, upper.length, upper.col, upper.val, diag,
                               *L.shape, L.half, L.A, L.active, L.code)
            return
        _mg_galerkin_particles(cell_start, sorted_idx, cell, bc, row_base, row_len, stride, col, val, diag,
                               *L.shape, L.A, L.active, L.code)

    @staticmethod
    def galerkin_coarsen(F, C):
        _mg_galerkin_coarsen(F.A, F.active, *F.shape, C.A, C.active, C.shape[0], C.shape[1])

    @staticmethod
    def restrict_particles(cell_start, sorted_idx, bc, r, L):
        _mg_restrict_particles(cell_start, sorted_idx, bc, r, L.b, L.act)

    @staticmethod
    def prolong_particles(cell, bc, L, x):
        _mg_prolong_particles(cell, bc, L.x, x)

    @staticmethod
    def restrict_coarsen(F, C):
        _mg_restrict_coarsen(F.r, F.active, *F.shape, C.b, C.act, C.shape[0], C.shape[1])

    @staticmethod
    def prolong_coarsen(C, F):
        _mg_prolong_coarsen(C.x, C.act, C.shape[0], C.shape[1], F.x, F.active, *F.shape)

    @staticmethod
    def stencil_smooth_first(L, omega):
        _mg_stencil_smooth_first(L.A, L.b, L.x, L.act, omega)

    @staticmethod
    def stencil_residual(L):
        _mg_stencil_residual(L.A, L.b, L.x, L.r, L.act, L.shape[0], L.shape[1])

    @staticmethod
    def stencil_correct(L, omega):
        _mg_stencil_correct(L.A, L.r, L.x, L.act, omega)

    @staticmethod
    def coarsest_solve(inv, idx, b, x):
        mg.coarsest_solve(inv, idx, b, x)

    @staticmethod
    def particle_smooth_first(r, matrix, bc, z, omega):
        _mg_particle_smooth_first(r, matrix[5], bc, z, omega)

    @staticmethod
    def particle_combine(r, matrix, bc, cell, L, z, omega):
        return _mg_particle_combine(r, matrix[5], bc, cell, L.x, omega, z)

    @staticmethod
    def particle_residual(matrix, b, x, r):
        _mg_particle_residual(*matrix, b, x, r)

    @staticmethod
    def particle_correct(matrix, bc, r, x, omega):
        _mg_particle_correct(matrix[5], bc, r, x, omega)


# ---------------------------------------------------------------- the backend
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

    # The particle arrays under the names the shared stages use (mpsflow.stages), those of the CUDA state.
    n = property(lambda self: self.p.n)
    ptype = property(lambda self: self.p.ptype)
    pressure = property(lambda self: self.p.pressure)
    pmem = property(lambda self: self.p.pressure_memory)
    ndens = property(lambda self: self.p.number_density)
    surface = property(lambda self: self.p.free_surface)
    normal = property(lambda self: normal_or_placeholder(self.p))  # eq. (48)'s normals, or a (3, 1) placeholder
    pos = property(lambda self: self.p.pos, lambda self, v: setattr(self.p, "pos", v))
    vel = property(lambda self: self.p.vel, lambda self, v: setattr(self.p, "vel", v))


class CpuBackend(StageSequence):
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

    # -------------------------------------------------------------- the shared stages' primitives
    def launch(self, name: str, s: CpuState, *args):
        _LOOPS[name](*args)

    def neighbour_list(self, s: CpuState) -> tuple:
        return s.nbr, s.nbr_base, s.nbr_count, 1

    def move_walls(self, s: CpuState, walls, pos_out, vel_out):
        move_walls(s.p.pos, s.p.body, walls[0], walls[1], pos_out, vel_out)

    def fluid_stats(self, s: CpuState, pos_a, pos_b, vel) -> tuple[float, float, int]:
        vmax, moved, surf = fluid_stats(pos_a, pos_b, vel, s.p.ptype, s.p.free_surface)
        return float(vmax), float(moved), int(surf)

    # -------------------------------------------------------------- stages
    def build_neighbours(self, s: CpuState, reorder=False, at_star=False, radius=None):
        pm = s.params
        if reorder and s.sorted_idx is not None:
            self._reorder(s, s.sorted_idx)
        pos = s.pos_star if at_star else s.p.pos
        (s.nbr, s.nbr_base, s.nbr_count, s.sorted_idx, s.cell_start,
         s.cell) = neighbour_list(pos, s.p.ptype, s.grid, radius or pm.search_radius, s.nbr,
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
        move_walls(s.p.pos, s.p.body, np.zeros_like(walls[1]), walls[1], s.p.pos, s.p.vel)

    def predict_positions(self, s: CpuState, walls=None) -> float:
        """r* = r + dt V*, moving walls to the step's end (``walls``: the bodies' (shift,
        velocity), :meth:`mpsflow.motion.WallMotions.step`), then collisions; returns the largest
        fluid displacement since the neighbour list was built."""
        pm = s.params
        move(s.p.pos, s.vel_star, s.p.ptype, pm.dt, s.pos_star)
        if walls is not None:
            move_walls(s.p.pos, s.p.body, walls[0], walls[1], s.pos_star, s.vel_star)
        if pm.collision:
            collision(s.pos_star, s.vel_star, s.p.ptype, s.nbr, s.nbr_base, s.nbr_count, 1, pm.collision_dist,
                        pm.restitution, pm.dt, s.vel_tmp, s.pos_star)
            s.vel_star, s.vel_tmp = s.vel_tmp, s.vel_star
        return self.fluid_stats(s, s.pos_star, s.pos_build, s.vel_star)[1]

    def solve_pressure(self, s: CpuState):
        pm = s.params
        clip_and_zero(s.p.pressure, s.bc, False)  # warm start: last pressure on the unknowns
        if s.work is None or s.work[0].shape[0] != s.p.n:
            s.work = tuple(np.empty(s.p.n) for _ in range(4))
        matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
        if s.upper is None:
            s.upper = UpperTriangle()
        symmetric = s.upper.build(matrix, s.p.n)
        kernels = SymmetricPcgKernels(s.upper) if symmetric else PcgKernels
        if pm.solver == "mg_cg":
            if s.multigrid is None:
                s.multigrid = CellMultigrid(s.grid.shape, MgKernels, pm.mg_particle_level)
            s.multigrid.setup(s.cell_start, s.sorted_idx, s.cell, s.bc, matrix, s.upper if symmetric else None)
            it, res = solve_pcg_preconditioned(kernels, matrix, s.b, s.p.pressure, pm.tol, pm.max_iter,
                                               s.multigrid.apply, s.work)
        else:
            it, res = solve_pcg(kernels, matrix, s.b, s.p.pressure, pm.tol, pm.max_iter, pm.precondition,
                                s.work[:3])
        clip_and_zero(s.p.pressure, s.bc, pm.clip)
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
        clip_and_zero(s.p.pressure, s.bc, s.params.clip)

    def remove_escaped_particles(self, s: CpuState, offset=None) -> int:
        """Fluid out of the domain or inside a solid; ``offset``: the tank's displacement (its
        solid grid moves with it)."""
        d = s.domain
        lo, hi, so = d.lo, d.hi, d.solid_origin if offset is None else d.solid_origin + offset
        return int(remove_escaped(s.p.pos, s.p.vel, s.p.ptype, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2],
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


_LOOPS = {name: globals()[name] for name in LOOPS}  # the shared stages' loops (mpsflow.stages)
