"""Cell-aggregation multigrid: a preconditioner for the PPE's conjugate gradients (SPEC §4 step 3).

The aggregates are the cells of the neighbour search, which the step has already built: every
inner particle of a cell belongs to that cell's aggregate, the prolongation is piecewise constant
(unsmoothed aggregation) and the coarse matrix is the Galerkin product P^T A P. Because a cell is
as wide as the neighbour-search radius, two particles that share a matrix entry lie in the same or
in adjacent cells, so the coarse matrix is a 27-point stencil on the cell grid. Coarser levels
merge 2 x 2 x 2 cells and stay 27-point stencils. The smallest level is solved exactly (dense
inverse of its active cells, computed once per step).

One V-cycle (damped Jacobi, one sweep before and one after the coarse correction; the sweep
before starts from zero) is a fixed symmetric positive operator M, so CG with M converges like CG.
The setup is one pass over the matrix per step plus the small coarse products, in parallel.
Measured on the 3D dam break: 21 instead of 121 iterations (l0 = 1 cm), docs/performance.md.

Stencil slots: s = 9 (dz + 1) + 3 (dy + 1) + (dx + 1) for the neighbour cell at offset
(dx, dy, dz); slot 13 is the cell itself. Inactive cells (no inner particle) are identity rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .operators import INNER, row_times

SELF = 13
OMEGA = 2.0 / 3.0  # damping of the Jacobi sweeps
COARSEST = 100  # active cells at or below which a level is solved exactly (dense inverse)


@njit(parallel=True, cache=True)
def galerkin_from_particles(cell_start, sorted_idx, cell, bc, row_base, row_len, col, val, diag, nx, ny, nz,
                            A, active):
    """A[I, s] = sum of the particle matrix entries a_ij with i in cell I, j in the cell at slot s."""
    ncell = nx * ny * nz
    for c in prange(ncell):
        for s in range(27):
            A[c, s] = 0.0
        cx = c % nx
        cy = (c // nx) % ny
        cz = c // (nx * ny)
        any_inner = False
        for k in range(cell_start[c], cell_start[c + 1]):
            i = sorted_idx[k]
            if bc[i] != INNER:
                continue
            any_inner = True
            A[c, SELF] += diag[i]
            base = row_base[i]
            for m in range(row_len[i]):
                j = col[base + m]
                d = cell[j]
                dx = d % nx - cx
                dy = (d // nx) % ny - cy
                dz = d // (nx * ny) - cz
                A[c, 9 * (dz + 1) + 3 * (dy + 1) + dx + 1] += val[base + m]
        active[c] = 1 if any_inner else 0
        if not any_inner:
            A[c, SELF] = 1.0


@njit(parallel=True, cache=True)
def galerkin_coarsen(Af, activef, nxf, nyf, nzf, Ac, activec, nxc, nyc, nzc):
    """The stencil of the level that merges 2 x 2 x 2 cells of the level below."""
    for c in prange(nxc * nyc * nzc):
        for s in range(27):
            Ac[c, s] = 0.0
        kx = c % nxc
        ky = (c // nxc) % nyc
        kz = c // (nxc * nyc)
        any_active = False
        for ez in range(2):
            iz = 2 * kz + ez
            if iz >= nzf:
                continue
            for ey in range(2):
                iy = 2 * ky + ey
                if iy >= nyf:
                    continue
                for ex in range(2):
                    ix = 2 * kx + ex
                    if ix >= nxf:
                        continue
                    f = (iz * nyf + iy) * nxf + ix
                    if activef[f] == 0:
                        continue
                    any_active = True
                    for s in range(27):
                        a = Af[f, s]
                        if a == 0.0:
                            continue
                        dx = (ix + s % 3 - 1) // 2 - kx
                        dy = (iy + (s // 3) % 3 - 1) // 2 - ky
                        dz = (iz + s // 9 - 1) // 2 - kz
                        Ac[c, 9 * (dz + 1) + 3 * (dy + 1) + dx + 1] += a
        activec[c] = 1 if any_active else 0
        if not any_active:
            Ac[c, SELF] = 1.0


@njit(parallel=True, cache=True)
def restrict_from_particles(cell_start, sorted_idx, bc, r, rc, act):
    """rc[c] = sum of r over the inner particles of cell c (active cells ``act``)."""
    for a in prange(act.shape[0]):
        c = act[a]
        s = 0.0
        for k in range(cell_start[c], cell_start[c + 1]):
            i = sorted_idx[k]
            if bc[i] == INNER:
                s += r[i]
        rc[c] = s


@njit(parallel=True, cache=True)
def prolong_to_particles(cell, bc, ec, x):
    for i in prange(x.shape[0]):
        if bc[i] == INNER:
            x[i] += ec[cell[i]]


@njit(parallel=True, cache=True)
def restrict_coarsen(rf, activef, nxf, nyf, nzf, rc, act, nxc, nyc):
    """rc[c] = sum of rf over the active children of each active coarse cell c."""
    for a in prange(act.shape[0]):
        c = act[a]
        kx = c % nxc
        ky = (c // nxc) % nyc
        kz = c // (nxc * nyc)
        s = 0.0
        for ez in range(2):
            iz = 2 * kz + ez
            if iz >= nzf:
                continue
            for ey in range(2):
                iy = 2 * ky + ey
                if iy >= nyf:
                    continue
                for ex in range(2):
                    ix = 2 * kx + ex
                    if ix < nxf and activef[(iz * nyf + iy) * nxf + ix]:
                        s += rf[(iz * nyf + iy) * nxf + ix]
        rc[c] = s


@njit(parallel=True, cache=True)
def prolong_coarsen(ec, nxc, nyc, xf, act, nxf, nyf):
    """xf[f] += ec[parent of f] for the active fine cells ``act``."""
    for a in prange(act.shape[0]):
        f = act[a]
        ix = f % nxf
        iy = (f // nxf) % nyf
        iz = f // (nxf * nyf)
        xf[f] += ec[((iz // 2) * nyc + iy // 2) * nxc + ix // 2]


@njit(cache=True)
def _stencil_row(A, x, c, nx, ny, nz):
    cx = c % nx
    cy = (c // nx) % ny
    cz = c // (nx * ny)
    s = 0.0
    for k in range(27):
        a = A[c, k]
        if a == 0.0:
            continue
        jx = cx + k % 3 - 1
        jy = cy + (k // 3) % 3 - 1
        jz = cz + k // 9 - 1
        s += a * x[(jz * ny + jy) * nx + jx]
    return s


@njit(parallel=True, cache=True)
def stencil_smooth(A, b, x, r, act, nx, ny, nz, omega, first):
    """Damped Jacobi on the active cells of a stencil level: x = omega b / diag (first sweep,
    from zero) or x += omega (b - A x) / diag (r holds b - A x afterwards, of the input x)."""
    if first:
        for a in prange(act.shape[0]):
            c = act[a]
            x[c] = omega * b[c] / A[c, SELF]
        return
    for a in prange(act.shape[0]):
        c = act[a]
        r[c] = b[c] - _stencil_row(A, x, c, nx, ny, nz)
    for a in prange(act.shape[0]):
        c = act[a]
        x[c] += omega * r[c] / A[c, SELF]


@njit(parallel=True, cache=True)
def stencil_residual(A, b, x, r, act, nx, ny, nz):
    for a in prange(act.shape[0]):
        c = act[a]
        r[c] = b[c] - _stencil_row(A, x, c, nx, ny, nz)


@njit(parallel=True, cache=True)
def particle_smooth_first(b, diag, bc, x, omega):
    for i in prange(b.shape[0]):
        x[i] = omega * b[i] / diag[i] if bc[i] == INNER else 0.0


@njit(parallel=True, cache=True)
def particle_residual(row_base, row_len, col, val, diag, b, x, r):
    for i in prange(b.shape[0]):
        r[i] = b[i] - row_times(i, row_base, row_len, 1, col, val, diag, x)


@njit(parallel=True, cache=True)
def particle_correct(diag, bc, r, x, omega):
    for i in prange(x.shape[0]):
        if bc[i] == INNER:
            x[i] += omega * r[i] / diag[i]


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
        cx = c % nx
        cy = (c // nx) % ny
        cz = c // (nx * ny)
        for k in range(27):
            if A[c, k] == 0.0:
                continue
            j = ((cz + k // 9 - 1) * ny + cy + (k // 3) % 3 - 1) * nx + cx + k % 3 - 1
            D[a, pos[j]] += A[c, k]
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
    A: np.ndarray
    active: np.ndarray
    b: np.ndarray
    x: np.ndarray
    r: np.ndarray
    act: np.ndarray = None  # indices of the active cells


class CellMultigrid:
    """The hierarchy for one PPE (rebuilt every step by :meth:`setup`) and its V-cycle."""

    def __init__(self, grid_shape):
        self.levels = []
        shape = tuple(int(s) for s in grid_shape)
        while True:
            n = shape[0] * shape[1] * shape[2]
            self.levels.append(Level(shape, np.zeros((n, 27)), np.zeros(n, dtype=np.uint8), np.zeros(n),
                                     np.zeros(n), np.zeros(n)))
            if n <= COARSEST or shape == (1, 1, 1):
                break
            shape = tuple((s + 1) // 2 for s in shape)
        self.coarse_inv = None
        self.coarse_idx = None
        self.fine_r = None

    def setup(self, cell_start, sorted_idx, cell, bc, matrix):
        row_base, row_len, _, col, val, diag = matrix
        self.cell_start, self.sorted_idx, self.cell, self.bc = cell_start, sorted_idx, cell, bc
        self.matrix = (row_base, row_len, col, val, diag)
        L0 = self.levels[0]
        galerkin_from_particles(cell_start, sorted_idx, cell, bc, row_base, row_len, col, val, diag,
                                *L0.shape, L0.A, L0.active)
        L0.act = np.flatnonzero(L0.active)
        self.depth = 1
        while self.depth < len(self.levels) and self.levels[self.depth - 1].act.shape[0] > COARSEST:
            f, c = self.levels[self.depth - 1], self.levels[self.depth]
            galerkin_coarsen(f.A, f.active, *f.shape, c.A, c.active, *c.shape)
            c.act = np.flatnonzero(c.active)
            self.depth += 1
        last = self.levels[self.depth - 1]
        D, idx = dense_of_stencil(last.A, last.active, *last.shape)
        self.coarse_idx = idx
        inv, ok = spd_inverse(D)
        if not ok:  # a cluster without a free-surface neighbour: singular (rare)
            inv = np.linalg.pinv(D, hermitian=True)
            inv = 0.5 * (inv + inv.T)
        self.coarse_inv = inv

    def _cycle(self, lv, b, x):
        """x = M_lv b on stencil level lv (levels[lv].b is b)."""
        L = self.levels[lv]
        if lv == self.depth - 1:
            coarsest_solve(self.coarse_inv, self.coarse_idx, b, x)
            return
        nx, ny, nz = L.shape
        stencil_smooth(L.A, b, x, L.r, L.act, nx, ny, nz, OMEGA, True)
        stencil_residual(L.A, b, x, L.r, L.act, nx, ny, nz)
        C = self.levels[lv + 1]
        restrict_coarsen(L.r, L.active, nx, ny, nz, C.b, C.act, C.shape[0], C.shape[1])
        self._cycle(lv + 1, C.b, C.x)
        prolong_coarsen(C.x, C.shape[0], C.shape[1], x, L.act, nx, ny)
        stencil_smooth(L.A, b, x, L.r, L.act, nx, ny, nz, OMEGA, False)

    def apply(self, r, z):
        """z = M r for a particle vector r (zero off the inner particles)."""
        row_base, row_len, col, val, diag = self.matrix
        if self.fine_r is None or self.fine_r.shape[0] != r.shape[0]:
            self.fine_r = np.empty_like(r)
        t = self.fine_r
        particle_smooth_first(r, diag, self.bc, z, OMEGA)
        particle_residual(row_base, row_len, col, val, diag, r, z, t)
        L0 = self.levels[0]
        restrict_from_particles(self.cell_start, self.sorted_idx, self.bc, t, L0.b, L0.act)
        self._cycle(0, L0.b, L0.x)
        prolong_to_particles(self.cell, self.bc, L0.x, z)
        particle_residual(row_base, row_len, col, val, diag, r, z, t)
        particle_correct(diag, self.bc, t, z, OMEGA)
