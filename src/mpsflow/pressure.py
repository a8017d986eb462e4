"""The pressure Poisson equation solve: preconditioned conjugate gradients (docs/method.md §4 step 3).

A = -<lap> restricted to the inner particles is symmetric positive definite (surface particles
are Dirichlet P = 0 rows, dummies identity rows), so CG applies. The algorithm is written once
here; each backend supplies four fused loops (``kernels``):

    residual(A, x, b, r, p, pre)   -> (b·b, r·r, r·z)   r = b - A x, p = z = M^-1 r
    matvec_dot(A, p, q)            -> p·q               q = A p
    update(x, r, p, q, diag, a, pre) -> (r·r, r·z)      x += a p, r -= a q
    direction(p, r, diag, beta, pre)                    p = M^-1 r + beta p
    zero(x)                                             x = 0

M is the diagonal of A (Jacobi, ``pre`` = True) or the identity (plain CG). The general
:func:`solve_pcg_preconditioned` (multigrid M) uses the same loops with ``pre`` = False, plus
``dot(a, b)`` and ``direction_z(p, z, beta)`` (p = z + beta p).

This host-driven form is the CPU's. The CUDA backend runs the same algorithm with its scalars
kept on the device (:class:`mpsflow.backend_cuda.DevicePcg`), so that the GPU does not wait for
the host inside the loop.
"""

from __future__ import annotations

import math


def solve_pcg(kernels, matrix, b, x, tol, max_iter, precondition, work):
    """Solve A x = b from the warm start x (in place) to ||r|| <= tol ||b||.

    ``matrix`` = (row_base, row_len, stride, col, val, diag); ``work`` = three vectors r, p, q.
    Returns (iterations, relative residual).
    """
    row_base, row_len, stride, col, val, diag = matrix
    r, p, q = work
    bb, rr, rz = kernels.residual(row_base, row_len, stride, col, val, diag, x, b, r, p, precondition)
    if bb == 0.0:
        kernels.zero(x)
        return 0, 0.0
    stop = tol * tol * bb
    it = 0
    while rr > stop and it < max_iter:
        pq = kernels.matvec_dot(row_base, row_len, stride, col, val, diag, p, q)
        if not pq > 0.0:  # breakdown (singular cluster) or NaN
            break
        alpha = rz / pq
        rr, rz_new = kernels.update(x, r, p, q, diag, alpha, precondition)
        kernels.direction(p, r, diag, rz_new / rz, precondition)
        rz = rz_new
        it += 1
    return it, math.sqrt(rr / bb)


def _apply(apply_m, kernels, r, z):
    """z = M r; returns r·z (from ``apply_m`` when its last loop formed it, else one more loop)."""
    rz = apply_m(r, z)
    return kernels.dot(r, z) if rz is None else rz


def solve_pcg_preconditioned(kernels, matrix, b, x, tol, max_iter, apply_m, work):
    """PCG with a general symmetric positive preconditioner ``apply_m(r, z)`` (z = M r; it may
    return r·z, else None), e.g. the cell multigrid of :mod:`mpsflow.multigrid`; ``work`` = four
    vectors r, p, q, z.
    Same stopping rule as :func:`solve_pcg`. Returns (iterations, relative residual)."""
    row_base, row_len, stride, col, val, diag = matrix
    r, p, q, z = work
    bb, rr, _ = kernels.residual(row_base, row_len, stride, col, val, diag, x, b, r, p, False)
    if bb == 0.0:
        kernels.zero(x)
        return 0, 0.0
    stop = tol * tol * bb
    rz = _apply(apply_m, kernels, r, z)
    kernels.direction_z(p, z, 0.0)
    it = 0
    while rr > stop and it < max_iter:
        pq = kernels.matvec_dot(row_base, row_len, stride, col, val, diag, p, q)
        if not pq > 0.0 or not rz > 0.0:  # breakdown (singular cluster) or NaN
            break
        alpha = rz / pq
        rr, _ = kernels.update(x, r, p, q, diag, alpha, False)
        rz_new = _apply(apply_m, kernels, r, z)
        kernels.direction_z(p, z, rz_new / rz)
        rz = rz_new
        it += 1
    return it, math.sqrt(rr / bb)
