"""Which PPE solver? The default (multigrid CG) against Jacobi-PCG, plain CG and two other preconditioners.

Takes the PPE system of a running case (after ``--steps`` steps, so the particles are disordered
and the warm start is the previous step's pressure), and solves it to the case's tolerance with:

* ``mg_cg``       — mpsflow's default: CG with the cell multigrid, additive particle level, the
                    products from the upper triangle (all cores; setup timed);
* ``mg_vcycle_cg`` — the same with the multiplicative V-cycle on the particle level;
* ``jacobi_cg``   — mpsflow's own Numba PCG (all cores), warm start;
* ``cg``          — the same without preconditioner;
* ``amg_cg``      — CG preconditioned by a smoothed-aggregation AMG V-cycle (pyamg; setup timed);
* ``ic0_cg``      — CG preconditioned by incomplete Cholesky IC(0) (serial Numba triangular solves).

    python benchmarks/solver_compare.py [--case cases/dambreak_3d.toml] [--spacing 0.01] [--steps 30]

pyamg is needed only for this benchmark (``pip install pyamg``). JSON in benchmarks/results/.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numba import njit

HERE = Path(__file__).resolve().parent


def ppe_csr(state, n):
    """The CPU state's PPE matrix (diagonal + compressed rows) as a SciPy CSR matrix."""
    lens = state.row_len.astype(np.int64)
    base = state.nbr_base.astype(np.int64)
    rows = np.repeat(np.arange(n), lens)
    starts = np.repeat(base, lens)
    offs = np.arange(lens.sum()) - np.repeat(np.cumsum(lens) - lens, lens)
    addr = starts + offs
    A = sp.csr_matrix((state.val[addr], (rows, state.col[addr].astype(np.int64))), shape=(n, n))
    return (A + sp.diags(state.diag)).tocsr()


@njit(cache=True)
def _ic0(indptr, indices, data, n):
    """IC(0) of a symmetric CSR matrix (lower triangle, sorted columns): returns L's data."""
    L = data.copy()
    for i in range(n):
        for kk in range(indptr[i], indptr[i + 1]):
            k = indices[kk]
            if k > i:
                break
            s = L[kk]
            # s -= sum_{m<k} L[i,m] L[k,m]
            a, b = indptr[i], indptr[k]
            while a < indptr[i + 1] and b < indptr[k + 1]:
                ca, cb = indices[a], indices[b]
                if ca >= k or cb >= k:
                    break
                if ca == cb:
                    s -= L[a] * L[b]
                    a += 1
                    b += 1
                elif ca < cb:
                    a += 1
                else:
                    b += 1
            if k == i:
                L[kk] = np.sqrt(max(s, 1e-300))
            else:
                dk = indptr[k + 1] - 1
                L[kk] = s / L[dk]
    return L


@njit(cache=True)
def _ic0_apply(indptr, indices, L, r, n):
    """Solve L L^T z = r (L lower, CSR, diagonal last in each row)."""
    y = np.empty(n)
    for i in range(n):
        s = r[i]
        for kk in range(indptr[i], indptr[i + 1] - 1):
            s -= L[kk] * y[indices[kk]]
        y[i] = s / L[indptr[i + 1] - 1]
    z = y.copy()
    for i in range(n - 1, -1, -1):
        z[i] /= L[indptr[i + 1] - 1]
        zi = z[i]
        for kk in range(indptr[i], indptr[i + 1] - 1):
            z[indices[kk]] -= L[kk] * zi
    return z


def pcg_scipy(A, b, x0, tol, M=None, maxiter=5000):
    """Textbook PCG with the same stopping rule as mpsflow (||r|| <= tol ||b||)."""
    x = x0.copy()
    r = b - A @ x
    z = M(r) if M else r
    p = z.copy()
    rz = r @ z
    bb = np.sqrt(b @ b)
    it = 0
    while np.sqrt(r @ r) > tol * bb and it < maxiter:
        q = A @ p
        a = rz / (p @ q)
        x += a * p
        r -= a * q
        z = M(r) if M else r
        rz_new = r @ z
        p = z + rz_new / rz * p
        rz = rz_new
        it += 1
    return x, it


def main():
    from mpsflow import backend_cpu as k
    from mpsflow.config import load_case
    from mpsflow.pressure import solve_pcg
    from mpsflow.runner import machine_info, make_simulation

    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=str(HERE.parent / "cases" / "dambreak_3d.toml"))
    ap.add_argument("--spacing", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--json", default=str(HERE / "results" / "solver_compare.json"))
    a = ap.parse_args()
    case = load_case(a.case, spacing=a.spacing)
    sim = make_simulation(case)
    for _ in range(a.steps):
        sim.step()
    s, pm = sim.state, sim.params
    warm = s.p.pressure.copy()
    sim.build_neighbours()
    sim.viscosity_and_gravity()
    sim.backend.predict_positions(s)
    sim.number_density_and_free_surface()
    sim.assemble_pressure_equation()
    n = s.p.n
    k.clip_and_zero(warm, s.bc, False)
    A = ppe_csr(s, n)
    b = s.b.copy()
    tol = pm.tol
    res = {"case": a.case, "spacing": a.spacing, "after_steps": a.steps, "unknowns": int((s.bc == 0).sum()),
           "rows": n, "nnz": int(A.nnz), "tolerance": tol, "machine": machine_info(), "solvers": {}}

    def record(name, t_setup, t_solve, it, x):
        rel = float(np.linalg.norm(b - A @ x) / np.linalg.norm(b))
        res["solvers"][name] = {"setup_s": t_setup, "solve_s": t_solve, "total_s": t_setup + t_solve,
                                "iterations": it, "relative_residual": rel}
        print(f"{name:10s} setup {t_setup:7.3f} s  solve {t_solve:7.3f} s  iterations {it:5d}  residual {rel:.1e}")

    work = tuple(np.empty(n) for _ in range(3))
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    for name, pre in (("jacobi_cg", True), ("cg", False)):
        x = warm.copy()
        solve_pcg(k.PcgKernels, matrix, b, x.copy(), tol, 10, pre, work)  # compile
        t0 = time.perf_counter()
        it, _ = solve_pcg(k.PcgKernels, matrix, b, x, tol, 20000, pre, work)
        record(name, 0.0, time.perf_counter() - t0, it, x)
    from mpsflow.multigrid import CellMultigrid
    from mpsflow.pressure import solve_pcg_preconditioned

    work4 = tuple(np.empty(n) for _ in range(4))
    upper = k.UpperTriangle()
    for name, level in (("mg_cg", "additive"), ("mg_vcycle_cg", "v_cycle")):
        mg = CellMultigrid(s.grid.shape, k.MgKernels, level)
        mg.setup(s.cell_start, s.sorted_idx, s.cell, s.bc, matrix)  # compile
        upper.build(matrix, n)
        kernels = k.SymmetricPcgKernels(upper)  # as backend_cpu.CpuBackend.solve_pressure
        solve_pcg_preconditioned(kernels, matrix, b, warm.copy(), tol, 2, mg.apply, work4)
        x = warm.copy()
        t0 = time.perf_counter()
        upper.build(matrix, n)
        mg.setup(s.cell_start, s.sorted_idx, s.cell, s.bc, matrix)
        t1 = time.perf_counter()
        it, _ = solve_pcg_preconditioned(kernels, matrix, b, x, tol, 20000, mg.apply, work4)
        record(name, t1 - t0, time.perf_counter() - t1, it, x)
    try:
        import pyamg

        t0 = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=500)
        M = ml.aspreconditioner(cycle="V")
        t1 = time.perf_counter()
        x, it = pcg_scipy(A, b, warm, tol, M=lambda r: M @ r)
        record("amg_cg", t1 - t0, time.perf_counter() - t1, it, x)
    except ImportError:
        res["solvers"]["amg_cg"] = "pyamg not installed"
    Lt = sp.tril(A).tocsr()
    Lt.sort_indices()
    ip, ix = Lt.indptr.astype(np.int64), Lt.indices.astype(np.int64)
    t0 = time.perf_counter()
    L = _ic0(ip, ix, Lt.data, n)
    t1 = time.perf_counter()
    x, it = pcg_scipy(A, b, warm, tol, M=lambda r: _ic0_apply(ip, ix, L, r, n))
    record("ic0_cg", t1 - t0, time.perf_counter() - t1, it, x)
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
