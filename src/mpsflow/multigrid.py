"""Cell-aggregation multigrid: a preconditioner for the PPE's conjugate gradients (docs/method.md §4 step 3).

The aggregates are the cells of the neighbour search, which the step has already built: every
inner particle of a cell belongs to that cell's aggregate, the prolongation is piecewise constant
(unsmoothed aggregation) and the coarse matrix is the Galerkin product P^T A P. Because a cell is
as wide as the neighbour-search radius, two particles that share a matrix entry lie in the same or
in adjacent cells, so the coarse matrix is a 27-point stencil on the cell grid. Coarser levels
merge 2 x 2 x 2 cells and stay 27-point stencils. The smallest level is solved exactly (dense
inverse of its active cells, computed once per step).

On the stencil levels one cycle (damped Jacobi, one sweep before and one after the coarse
correction; the sweep before starts from zero; two coarse corrections on the first stencil level,
``CORRECTIONS``). On the particle level either the same
('v_cycle') or, the default, 'additive': M = ω D^-1 + P M_c P^T, the Jacobi term and the coarse
correction of the same vector, which needs no product with the particle matrix. Either way M is a
fixed symmetric positive operator, so CG with M converges like CG. The setup is one pass over the
matrix per step plus the small coarse products, in parallel. docs/performance.md compares its
iterations and time per step with Jacobi-PCG's.

Stencil slots: s = 9 (dz + 1) + 3 (dy + 1) + (dx + 1) for the neighbour cell at offset
(dx, dy, dz); slot 13 is the cell itself. Inactive cells (no inner particle) are identity rows.

Layout as in the rest of the solver: the per-cell and per-particle work is in the
``register_jitable`` functions below (scalars and arrays only), the loops that run them are in
the backends — ``backend_cpu.MgKernels`` (Numba prange) and ``backend_cuda.CudaMgKernels``
(CUDA kernels) — and :class:`CellMultigrid` drives either through the same interface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.extending import register_jitable

from .operators import INNER

SELF = 13
# Damping of the Jacobi sweeps. A = -<lap> is diagonally dominant, so D^-1 A has its eigenvalues
# in (0, 2] and any ω < 1 keeps the smoother convergent and the V-cycle SPD; 0.9 took the fewest
# iterations of the values tried (docs/performance.md, "Multigrid smoother damping").
OMEGA = 0.9
# Weight of the Jacobi term of the additive particle level, M = ω D^-1 + P M_c P^T: the fastest
# solve of the values tried (docs/performance.md, "Five changes to the step").
OMEGA_ADDITIVE = 0.7
COARSEST = 100  # active cells at or below which a level is solved exactly (dense inverse)
# Coarse corrections per cycle on each stencil level, finest first (beyond the tuple: 1). Two on the
# first stencil level (a W-cycle there, V below): the coarse problem on the cells is solved more
# accurately for the price of a few cheap stencil products: fewer CG iterations and a faster solve
# than one (docs/performance.md).
CORRECTIONS = (2,)


@register_jitable
def cell_xyz(c, nx, ny):
    """Integer coordinates of the linear cell index c = (z ny + y) nx + x."""
    return c % nx, (c // nx) % ny, c // (nx * ny)


@register_jitable
def slot(dx, dy, dz):
    """Stencil slot (0..26) of the neighbour cell at offset (dx, dy, dz) in -1..1; SELF = slot(0, 0, 0)."""
    return 9 * (dz + 1) + 3 * (dy + 1) + dx + 1


@register_jitable
def slot_cell(cx, cy, cz, k, nx, ny):
    """Linear index of the cell at stencil slot k of cell (cx, cy, cz)."""
    return ((cz + k // 9 - 1) * ny + cy + (k // 3) % 3 - 1) * nx + cx + k % 3 - 1


CODE_BITS = 21  # cell coordinates packed into one int64: x | y << 21 | z << 42
CODE_MASK = (1 << CODE_BITS) - 1


@register_jitable
def cell_code(c, nx, ny):
    """The integer coordinates of cell c packed into one int64 (computed once per particle, so
    that the Galerkin product decodes a neighbour's cell with shifts instead of divisions)."""
    cx, cy, cz = cell_xyz(int(c), nx, ny)
    return cx | (cy << CODE_BITS) | (cz << (2 * CODE_BITS))


@register_jitable
def galerkin_particle_cell(c, cell_start, sorted_idx, code, bc, row_base, row_len, stride, col, val, diag,
                           diag_weight, nx, ny, A, active):
    """Row c of the first coarse level: A[c, s] = sum of the particle entries a_ij with i an inner
    particle of cell c and j in the cell at slot s (the diagonals counted ``diag_weight`` times);
    active[c] = 1 when c has an inner particle, else the identity row. ``code``:
    :func:`cell_code` of every particle's cell.

    From the full rows (diag_weight 1) this is the row. From the strict upper triangle (rows
    ``row_base`` = its starts, ``row_len`` its lengths, diag_weight 1/2) it is the half G[c, s]
    that :func:`galerkin_mirror_cell` completes."""
    for s in range(27):
        A[c, s] = 0.0
    cx, cy, cz = cell_xyz(c, nx, ny)
    any_inner = False
    for k in range(cell_start[c], cell_start[c + 1]):
        i = sorted_idx[k]
        if bc[i] != INNER:
            continue
        any_inner = True
        A[c, SELF] += diag_weight * diag[i]
        base = row_base[i]
        for m in range(row_len[i]):
            a = base + m * stride
            cj = code[col[a]]
            A[c, slot((cj & CODE_MASK) - cx, ((cj >> CODE_BITS) & CODE_MASK) - cy,
                      (cj >> (2 * CODE_BITS)) - cz)] += val[a]
    active[c] = 1 if any_inner else 0
    if not any_inner:
        A[c, SELF] = 1.0


@register_jitable
def galerkin_mirror_cell(c, G, active, nx, ny, nz, A):
    """Row c of the first coarse level from the halves G of :func:`galerkin_particle_cell` summed
    over the upper triangle: the pairs
    i < j with i in c and the pairs with j in c, gathered by the other cell, A[c, s] = G[c, s] +
    G[c', 26 - s] (c' the cell at slot s; slot 26 - s of c' points back at c). Inactive: identity."""
    if not active[c]:
        for s in range(27):
            A[c, s] = 0.0
        A[c, SELF] = 1.0
        return
    cx, cy, cz = cell_xyz(c, nx, ny)
    k = 0
    for dz in range(-1, 2):
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                a = G[c, k]
                x, y, z = cx + dx, cy + dy, cz + dz
                if x >= 0 and y >= 0 and z >= 0 and x < nx and y < ny and z < nz:
                    o = (z * ny + y) * nx + x
                    if active[o]:
                        a += G[o, 26 - k]
                A[c, k] = a
                k += 1


@register_jitable
def child_cell(c, e, nxf, nyf, nzf, nxc, nyc):
    """The e-th (0..7) of the 2 x 2 x 2 cells of the finer level inside coarse cell c, or -1
    where that child lies outside the finer grid."""
    kx, ky, kz = cell_xyz(c, nxc, nyc)
    ix = 2 * kx + e % 2
    iy = 2 * ky + (e // 2) % 2
    iz = 2 * kz + e // 4
    if ix >= nxf or iy >= nyf or iz >= nzf:
        return -1
    return (iz * nyf + iy) * nxf + ix


@register_jitable
def galerkin_coarse_cell(c, Af, activef, nxf, nyf, nzf, Ac, activec, nxc, nyc):
    """Row c of the level that merges 2 x 2 x 2 cells of the level below (Galerkin product)."""
    for s in range(27):
        Ac[c, s] = 0.0
    kx, ky, kz = cell_xyz(c, nxc, nyc)
    any_active = False
    for e in range(8):
        f = child_cell(c, e, nxf, nyf, nzf, nxc, nyc)
        if f < 0 or activef[f] == 0:
            continue
        any_active = True
        ix, iy, iz = cell_xyz(f, nxf, nyf)
        for s in range(27):
            a = Af[f, s]
            if a != 0.0:
                Ac[c, slot((ix + s % 3 - 1) // 2 - kx, (iy + (s // 3) % 3 - 1) // 2 - ky,
                           (iz + s // 9 - 1) // 2 - kz)] += a
    activec[c] = 1 if any_active else 0
    if not any_active:
        Ac[c, SELF] = 1.0


@register_jitable
def restrict_particle_cell(c, cell_start, sorted_idx, bc, r):
    """Restriction to the first coarse level: the sum of r over the inner particles of cell c."""
    s = 0.0
    for k in range(cell_start[c], cell_start[c + 1]):
        i = sorted_idx[k]
        if bc[i] == INNER:
            s += r[i]
    return s


@register_jitable
def restrict_coarse_cell(c, rf, activef, nxf, nyf, nzf, nxc, nyc):
    """Restriction between stencil levels: the sum of rf over the active children of c (in the
    order of :func:`child_cell`; one decoding of c, none per child)."""
    kx, ky, kz = cell_xyz(c, nxc, nyc)
    s = 0.0
    for ez in range(2):
        iz = 2 * kz + ez
        for ey in range(2):
            iy = 2 * ky + ey
            for ex in range(2):
                ix = 2 * kx + ex
                if ix < nxf and iy < nyf and iz < nzf:
                    f = (iz * nyf + iy) * nxf + ix
                    if activef[f]:
                        s += rf[f]
    return s


@register_jitable
def prolong_coarse_cell(c, ec, xf, activef, nxf, nyf, nzf, nxc, nyc):
    """Prolongation between stencil levels (piecewise constant): add ec[c] to every active child
    of coarse cell c (each fine cell has one parent, so coarse cells can run in parallel)."""
    kx, ky, kz = cell_xyz(c, nxc, nyc)
    e = ec[c]
    for ez in range(2):
        iz = 2 * kz + ez
        for ey in range(2):
            iy = 2 * ky + ey
            for ex in range(2):
                ix = 2 * kx + ex
                if ix < nxf and iy < nyf and iz < nzf:
                    f = (iz * nyf + iy) * nxf + ix
                    if activef[f]:
                        xf[f] += e


@register_jitable
def stencil_row(A, x, c, nx, ny):
    """(A x)_c on a stencil level. The neighbour cells' linear indices are c plus a fixed offset
    per slot (no division per entry); slots beyond the grid's edge hold 0 and are not read."""
    s = 0.0
    k = 0
    for dz in range(-1, 2):
        for dy in range(-1, 2):
            base = c + (dz * ny + dy) * nx
            for dx in range(-1, 2):
                a = A[c, k]
                if a != 0.0:
                    s += a * x[base + dx]
                k += 1
    return s


@njit(cache=True)
def dense_of_stencil(A, active, nx, ny, nz):
    """The active rows and columns of a stencil level as a dense matrix, and their cell indices."""
    idx = np.flatnonzero(active)
    m = idx.shape[0]
    pos = -np.ones(A.shape[0], dtype=np.int64)
    for a in range(m):
        pos[idx[a]] = a
    D = np.zeros((m, m))
    for a in range(m):
        c = idx[a]
        cx, cy, cz = cell_xyz(c, nx, ny)
        for k in range(27):
            if A[c, k] != 0.0:
                D[a, pos[slot_cell(cx, cy, cz, k, nx, ny)]] += A[c, k]
    return D, idx


@njit(cache=True)
def spd_inverse(D):
    """Inverse of a small symmetric positive definite matrix by Cholesky (serial Numba: no BLAS
    threads competing with Numba's). Returns (inverse, ok); ok is False when D is not SPD."""
    m = D.shape[0]
    L = np.zeros((m, m))
    for j in range(m):
        s = D[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            t = D[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    inv = np.zeros((m, m))
    for c in range(m):  # solve L L^T x = e_c
        y = np.zeros(m)
        for i in range(m):
            t = 1.0 if i == c else 0.0
            for k in range(i):
                t -= L[i, k] * y[k]
            y[i] = t / L[i, i]
        for i in range(m - 1, -1, -1):
            t = y[i]
            for k in range(i + 1, m):
                t -= L[k, i] * inv[k, c]
            inv[i, c] = t / L[i, i]
    for i in range(m):
        for j in range(i):
            a = 0.5 * (inv[i, j] + inv[j, i])
            inv[i, j] = a
            inv[j, i] = a
    return inv, True


@njit(cache=True)
def coarsest_solve(inv, idx, b, x):
    for c in range(x.shape[0]):
        x[c] = 0.0
    for a in range(idx.shape[0]):
        s = 0.0
        for e in range(idx.shape[0]):
            s += inv[a, e] * b[idx[e]]
        x[idx[a]] = s


@dataclass
class Level:
    shape: tuple
    A: object  # (cells, 27) stencil
    active: object  # uint8 per cell
    b: object
    x: object
    r: object
    act: object = None  # indices of the active cells (device array on CUDA)
    n_act: int = 0
    half: object = None  # level 0 on the CPU: the halves G summed over the upper triangle
    code: object = None  # level 0 only: cell_code of every particle's cell


class CellMultigrid:
    """The hierarchy of one PPE (rebuilt every step by :meth:`setup`) and its V-cycle.

    ``ops`` runs the loops: ``backend_cpu.MgKernels`` or ``backend_cuda.CudaMgKernels``."""

    def __init__(self, grid_shape, ops, particle_level="additive"):
        if particle_level not in ("additive", "v_cycle"):
            raise ValueError(f"particle_level must be 'additive' or 'v_cycle', not {particle_level!r}")
        self.ops = ops
        self.particle_level = particle_level
        self.levels = []
        shape = tuple(int(s) for s in grid_shape)
        while True:
            n = shape[0] * shape[1] * shape[2]
            self.levels.append(Level(shape, ops.zeros((n, 27)), ops.zeros(n, np.uint8), ops.zeros(n),
                                     ops.zeros(n), ops.zeros(n)))
            if n <= COARSEST or shape == (1, 1, 1):
                break
            shape = tuple((s + 1) // 2 for s in shape)
        self.fine_r = None

    def setup(self, cell_start, sorted_idx, cell, bc, matrix, upper=None):
        """Coarse matrices of this step's PPE ``matrix`` = (row_base, row_len, stride, col, val, diag);
        ``upper``: its strict upper triangle where the backend keeps one (CPU,
        ``backend_cpu.UpperTriangle``): the first coarse level is then summed from half the entries."""
        o = self.ops
        self.cell_start, self.sorted_idx, self.cell, self.bc, self.matrix = cell_start, sorted_idx, cell, bc, matrix
        L0 = self.levels[0]
        o.galerkin_particles(cell_start, sorted_idx, cell, bc, matrix, L0, upper)
        L0.act, L0.n_act = o.active_cells(L0.active)
        self.depth = 1
        while self.depth < len(self.levels) and self.levels[self.depth - 1].n_act > COARSEST:
            f, c = self.levels[self.depth - 1], self.levels[self.depth]
            o.galerkin_coarsen(f, c)
            c.act, c.n_act = o.active_cells(c.active)
            self.depth += 1
        last = self.levels[self.depth - 1]
        A, active = o.to_host(last.A), o.to_host(last.active)
        D, idx = dense_of_stencil(A, active, *last.shape)
        inv, ok = spd_inverse(D)
        if not ok:  # a cluster without a free-surface neighbour: singular (rare)
            inv = np.linalg.pinv(D, hermitian=True)
            inv = 0.5 * (inv + inv.T)
        self.coarse_inv, self.coarse_idx = o.to_device(inv), o.to_device(idx)

    def _cycle(self, lv):
        """levels[lv].x = M_lv levels[lv].b on stencil level lv."""
        o, L = self.ops, self.levels[lv]
        if lv == self.depth - 1:
            o.coarsest_solve(self.coarse_inv, self.coarse_idx, L.b, L.x)
            return
        C = self.levels[lv + 1]
        o.stencil_smooth_first(L, OMEGA)
        for _ in range(CORRECTIONS[lv] if lv < len(CORRECTIONS) else 1):
            o.stencil_residual(L)
            o.restrict_coarsen(L, C)
            self._cycle(lv + 1)
            o.prolong_coarsen(C, L)
        o.stencil_residual(L)
        o.stencil_correct(L, OMEGA)

    def apply(self, r, z, dot=None):
        """z = M r for a particle vector r (zero off the inner particles); returns r·z where the
        last loop computes it anyway ('additive'), else None. With ``dot`` (the GPU's device
        scalars and a slot: :class:`mpsflow.backend_cuda.DevicePcg`) r·z is added there instead, and
        the return says whether it was (True) or is left to the caller (False).

        'additive': z = ω D^-1 r + P M_c P^T r — the Jacobi term and the coarse correction of r,
        added in one loop with the dot product (no particle-matrix product); 'v_cycle': the
        multiplicative V-cycle, pre-smoothing, coarse correction of the residual, post-smoothing
        (two particle-matrix products)."""
        o = self.ops
        if self.particle_level == "additive":
            L0 = self.levels[0]
            o.restrict_particles(self.cell_start, self.sorted_idx, self.bc, r, L0)
            self._cycle(0)
            if dot is None:
                return o.particle_combine(r, self.matrix, self.bc, self.cell, L0, z, OMEGA_ADDITIVE)
            o.particle_combine(r, self.matrix, self.bc, self.cell, L0, z, OMEGA_ADDITIVE, dot)
            return True
        if self.fine_r is None or self.fine_r.shape[0] != r.shape[0]:
            self.fine_r = o.zeros(r.shape[0], r.dtype)
        t, L0 = self.fine_r, self.levels[0]
        o.particle_smooth_first(r, self.matrix, self.bc, z, OMEGA)
        o.particle_residual(self.matrix, r, z, t)
        o.restrict_particles(self.cell_start, self.sorted_idx, self.bc, t, L0)
        self._cycle(0)
        o.prolong_particles(self.cell, self.bc, L0, z)
        o.particle_residual(self.matrix, r, z, t)
        o.particle_correct(self.matrix, self.bc, t, z, OMEGA)
        return None if dot is None else False
