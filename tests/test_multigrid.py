"""The cell-aggregation multigrid preconditioner of the PPE (src/mpsflow/multigrid.py)."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mpsflow import backend_cpu as k
from paper_scheme import load_case, validate
from mpsflow.multigrid import CellMultigrid
from mpsflow.operators import INNER
from mpsflow.particles import FLUID
from mpsflow.pressure import solve_pcg, solve_pcg_preconditioned
from mpsflow.runner import make_simulation

from test_operators import _matrix
from test_operators import ppe_state as _ppe_state
from conftest import CASES


@pytest.fixture(scope="module")
def state_2d():
    return _ppe_state(validate({
        "case": {"dimension": 2, "spacing": 0.01},
        "time": {"dt": 0.0005, "end_time": 0.05},
        "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.4, 0.3]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.15, 0.24]}],
    }), 20)


@pytest.fixture(scope="module")
def state_3d():
    return _ppe_state(load_case(CASES / "dambreak_3d.toml", spacing=0.02), 10)


def _hierarchy(sim, particle_level="additive", from_upper=False):
    s = sim.state
    mg = CellMultigrid(s.grid.shape, k.MgKernels, particle_level)
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    upper = None
    if from_upper:
        upper = k.UpperTriangle()
        assert upper.build(matrix, s.p.n)
    mg.setup(s.cell_start, s.sorted_idx, s.cell, s.bc, matrix, upper)
    return mg


@pytest.mark.parametrize("from_upper", [False, True])
@pytest.mark.parametrize("which", ["state_2d", "state_3d"])
def test_coarse_matrix_is_the_galerkin_product(which, from_upper, request):
    """Level 1 = P^T A P with P the piecewise-constant prolongation onto the neighbour cells, summed
    from the full rows (CUDA) or from the upper triangle and mirrored (CPU)."""
    sim = request.getfixturevalue(which)
    s = sim.state
    mg = _hierarchy(sim, from_upper=from_upper)
    inner = np.flatnonzero(s.bc == INNER)
    A = _matrix(sim)[inner][:, inner]
    L = mg.levels[0]
    ncell = L.A.shape[0]
    P = sp.csr_matrix((np.ones(inner.size), (np.arange(inner.size), s.cell[inner].astype(np.int64))),
                      shape=(inner.size, ncell))
    Ac = (P.T @ A @ P).toarray()
    act = np.flatnonzero(L.active)
    assert set(act) == set(np.unique(s.cell[inner]))
    nx, ny, nz = L.shape
    dense = np.zeros((ncell, ncell))
    for c in act:
        cx, cy, cz = c % nx, (c // nx) % ny, c // (nx * ny)
        for slot in range(27):
            if L.A[c, slot] != 0.0:
                j = ((cz + slot // 9 - 1) * ny + cy + (slot // 3) % 3 - 1) * nx + cx + slot % 3 - 1
                dense[c, j] += L.A[c, slot]
    np.testing.assert_allclose(dense[np.ix_(act, act)], Ac[np.ix_(act, act)], rtol=0,
                               atol=1e-9 * np.abs(Ac).max())
    assert mg.depth >= 2 if which == "state_3d" else mg.depth >= 1


@pytest.mark.parametrize("level", ["additive", "v_cycle"])
@pytest.mark.parametrize("which", ["state_2d", "state_3d"])
def test_preconditioner_is_symmetric_and_positive(which, level, request):
    """CG needs M symmetric positive definite: <v, M u> = <u, M v>, <u, M u> > 0."""
    sim = request.getfixturevalue(which)
    s = sim.state
    mg = _hierarchy(sim, level)
    inner = s.bc == INNER
    rng = np.random.default_rng(1)
    n = sim.particles.n
    for _ in range(3):
        u, v = rng.standard_normal(n) * inner, rng.standard_normal(n) * inner
        mu, mv = np.zeros(n), np.zeros(n)
        mg.apply(u, mu)
        mg.apply(v, mv)
        assert abs(v @ mu - u @ mv) <= 1e-11 * abs(v @ mu)
        assert u @ mu > 0 and v @ mv > 0
        assert np.all(mu[~inner] == 0.0)


@pytest.mark.parametrize("level", ["additive", "v_cycle"])
def test_mg_pcg_matches_direct_solve(state_2d, level):
    sim = state_2d
    s = sim.state
    A = _matrix(sim)
    x_direct = spla.spsolve(A.tocsc(), s.b)
    mg = _hierarchy(sim, level)
    x = np.zeros(sim.particles.n)
    work = tuple(np.empty(sim.particles.n) for _ in range(4))
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    it, res = solve_pcg_preconditioned(k.PcgKernels, matrix, s.b, x, 1e-10, 1000, mg.apply, work)
    assert res <= 1e-10
    np.testing.assert_allclose(x, x_direct, rtol=0, atol=1e-7 * np.abs(x_direct).max())


@pytest.mark.parametrize("level, factor", [("additive", 1.8), ("v_cycle", 2.5)])
def test_mg_pcg_needs_far_fewer_iterations_than_jacobi(state_3d, level, factor):
    """The reason for the multigrid: at l0 = 2 cm in the 3D dam break Jacobi-PCG needs 73
    iterations, the additive multigrid 34 (one matrix product each), the V-cycle about 15
    (three products each); measured."""
    sim = state_3d
    s = sim.state
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    n = sim.particles.n
    work = tuple(np.empty(n) for _ in range(4))
    x_j = np.zeros(n)
    it_j, res_j = solve_pcg(k.PcgKernels, matrix, s.b, x_j, 1e-7, 5000, True, work[:3])
    mg = _hierarchy(sim, level)
    x_m = np.zeros(n)
    it_m, res_m = solve_pcg_preconditioned(k.PcgKernels, matrix, s.b, x_m, 1e-7, 5000, mg.apply, work)
    assert res_j <= 1e-7 and res_m <= 1e-7
    assert it_m * factor <= it_j, (it_m, it_j)
    np.testing.assert_allclose(x_m, x_j, rtol=0, atol=1e-5 * np.abs(x_j).max())


def test_mg_run_follows_the_jacobi_run():
    """A whole run with method.solver = 'mg_cg' matches the default solver's to the solvers'
    tolerance (the 2D dam break, 100 steps)."""
    sims = [make_simulation(load_case(CASES / "dambreak_2d.toml", overrides=[f"method.solver={solver}"]))
            for solver in ("jacobi_cg", "mg_cg")]
    for _ in range(100):
        stats = [sim.step() for sim in sims]
    assert stats[1].ppe_iterations * 3 <= stats[0].ppe_iterations
    a, b = (sim.fetch() for sim in sims)
    fl = a.ptype == FLUID
    assert np.abs(a.pos - b.pos).max() <= 1e-8
    np.testing.assert_allclose(b.pressure[fl], a.pressure[fl], rtol=0, atol=1e-5 * a.pressure.max())
