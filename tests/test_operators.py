"""Operators on analytic fields in the interior of a lattice (docs/method.md eqs. 3–10, 13)."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mpsflow import backend_cpu as k
from paper_scheme import load_case, validate
from mpsflow.operators import INNER, SURFACE
from mpsflow.lattice import lattice_constants
from mpsflow.particles import FLUID, kernel_weight
from mpsflow.pressure import solve_pcg
from mpsflow.runner import make_simulation
from conftest import CASES


def test_kernel_values():
    re = 2.1
    assert kernel_weight(0.0, re) == pytest.approx(re / (0.15 * re) - 1.0)
    assert kernel_weight(1.0, re) == pytest.approx(2.1 / 1.165 - 1.0)
    assert kernel_weight(2.1, re) == 0.0 and kernel_weight(3.0, re) == 0.0
    # continuous at re
    assert kernel_weight(2.1 - 1e-9, re) == pytest.approx(0.0, abs=1e-8)


def test_lattice_constants_3d_match_reference():
    # PERFORMANCE-NOTES: re = 2.1 l0, 3D cubic lattice: n0 = 11.079, lambda = 1.7374 l0^2
    c = lattice_constants(3, 1.0, 2.1, 2.1)
    assert c.n0 == pytest.approx(11.079, abs=1e-3)
    assert c.lam == pytest.approx(1.7374, abs=1e-4)
    assert c.f0 > 0


def test_lattice_constants_2d_by_hand():
    w1, w2, w4 = (kernel_weight(r, 2.1) for r in (1.0, np.sqrt(2.0), 2.0))
    c = lattice_constants(2, 0.01, 0.021, 0.021)
    assert c.n0 == pytest.approx(4 * (w1 + w2 + w4))
    lam = (4 * w1 * 1 + 4 * w2 * 2 + 4 * w4 * 4) / (4 * (w1 + w2 + w4)) * 1e-4
    assert c.lam == pytest.approx(lam)


def _block_case(dim, jitter=0.0):
    up = [0.0] * dim
    raw = {
        "case": {"dimension": dim, "spacing": 0.01},
        "time": {"dt": 0.001, "end_time": 0.01},
        "tank": {"inner_min": [0.0] * dim, "inner_max": [0.3] * (dim - 1) + [0.3]},
        "fluid": [{"min": [0.0] * dim, "max": [0.3] * (dim - 1) + [0.2]}] if dim == 2 else
                 [{"min": [0.0] * dim, "max": [0.12, 0.12, 0.12]}],
    }
    if dim == 3:
        raw["tank"]["inner_max"] = [0.12, 0.12, 0.2]
    del up
    return validate(raw)


def _interior(sim, margin):
    p = sim.particles
    lo = np.array(sim.case.tank["inner_min"] + [0.0] * (3 - sim.case.dim))
    fmax = np.array(sim.case.fluid[0]["max"] + [0.0] * (3 - sim.case.dim))
    m = p.ptype == FLUID
    for a in range(sim.case.dim):
        m &= (p.pos[a] > lo[a] + margin) & (p.pos[a] < fmax[a] - margin)
    return m


@pytest.mark.parametrize("dim", [2, 3])
def test_gradient_of_linear_field_is_exact_on_lattice(dim):
    sim = make_simulation(_block_case(dim))
    s, pm, p = sim.state, sim.params, sim.particles
    coeff = np.array([3.0, -5.0, 7.0])[:, None]
    P = (coeff[:dim] * p.pos[:dim]).sum(axis=0) + 11.0
    out = np.zeros((3, p.n))
    # gradient_correction gives V = V* - (dt/rho) grad P; with dt = 1, rho = -1: V = grad P
    k.gradient_correction(p.pos, np.zeros((3, p.n)), P, p.ptype, np.zeros(p.n), s.nbr, s.nbr_base, s.nbr_count, 1,
                          pm.correction(form=0, dt=1.0, rho=-1.0, ds_dist=0.0, alpha=0.0), out)
    m = _interior(sim, 2.5 * sim.case.l0)
    assert m.sum() > 50
    err = np.abs(out[:dim, m] - coeff[:dim]).max()
    assert err < 1e-9  # exact on the lattice up to round-off


@pytest.mark.parametrize("dim", [2, 3])
def test_laplacian_of_quadratic_field(dim):
    """Eq. (6) with λ from eq. (7) is exact for x² + y² (+ z²) on the lattice: lap = 2D."""
    sim = make_simulation(_block_case(dim))
    s, pm, p = sim.state, sim.params, sim.particles
    phi = (p.pos[:dim] ** 2).sum(axis=0)
    vel = np.zeros((3, p.n))
    vel[0] = phi
    out = np.zeros((3, p.n))
    # viscosity_gravity: V* = V + dt nu lap V with dt = nu = 1, g = 0
    k.viscosity_gravity(p.pos, vel, p.ptype, s.nbr, s.nbr_base, s.nbr_count, 1, pm.re_lap, pm.lap_coef, 1.0, 1.0,
                        0.0, 0.0, 0.0, out)
    lap = out[0] - phi
    m = _interior(sim, (pm.re_lap / sim.case.l0 + 0.5) * sim.case.l0)
    assert m.sum() > 10
    np.testing.assert_allclose(lap[m], 2.0 * dim, rtol=1e-9)


def test_gradient_on_jittered_lattice():
    """Off the lattice eq. (5) is not exact. With ±0.05 l0 jitter and P = 3x + 5y + 1 on a 0.3 m block:
    the 'minimum' form (P_j - P_min) stays within 20 %; the paper's symmetric form
    (P_j + P_i) carries a zeroth-order term P_i Σ r W / r² that is large against the gradient
    — the reason the symmetric form is noisy in disordered flow (docs/method.md)."""
    sim = make_simulation(_block_case(2))
    s, pm, p = sim.state, sim.params, sim.particles
    rng = np.random.default_rng(1)
    fl = p.ptype == FLUID
    p.pos[:2, fl] += rng.uniform(-0.05, 0.05, size=(2, fl.sum())) * sim.case.l0
    sim.backend.build_neighbours(s)
    P = 3.0 * p.pos[0] + 5.0 * p.pos[1] + 1.0
    m = _interior(sim, 2.5 * sim.case.l0)
    errs = []
    for form in (0, 1):
        out = np.zeros((3, p.n))
        k.gradient_correction(p.pos, np.zeros((3, p.n)), P, p.ptype, np.zeros(p.n), s.nbr, s.nbr_base, s.nbr_count, 1,
                              pm.correction(form=form, dt=1.0, rho=-1.0, ds_dist=0.0, alpha=0.0), out)
        rel = np.sqrt(((out[:2, m] - np.array([[3.0], [5.0]])) ** 2).sum(0)) / np.hypot(3, 5)
        errs.append(rel.mean())
    symmetric, minimum = errs
    print(f'jittered gradient error: symmetric {symmetric:.3f}, minimum {minimum:.3f}')
    assert minimum < 0.20
    assert symmetric > 3 * minimum


@pytest.mark.parametrize("dim", [2, 3])
def test_free_surface_flags_of_a_block(dim):
    """A block resting on the floor of a wider tank: top and sides are surface, interior is not."""
    l0 = 0.01
    width = 0.1
    raw = {
        "case": {"dimension": dim, "spacing": l0},
        "time": {"dt": 0.001, "end_time": 0.01},
        "tank": {"inner_min": [0.0] * dim, "inner_max": [0.3] * (dim - 1) + [0.2]},
        "fluid": [{"min": [0.1] * (dim - 1) + [0.0], "max": [0.1 + width] * (dim - 1) + [0.08]}],
    }
    sim = make_simulation(validate(raw))
    p, bc = sim.particles, sim.state.bc
    fl = p.ptype == FLUID
    up = dim - 1
    top = fl & (p.pos[up] > 0.08 - l0)
    side = fl & np.zeros(p.n, bool)
    inner = fl.copy()
    for a in range(dim - 1):
        side |= fl & ((p.pos[a] < 0.1 + l0) | (p.pos[a] > 0.1 + width - l0))
        inner &= (p.pos[a] > 0.1 + 2 * l0) & (p.pos[a] < 0.1 + width - 2 * l0)
    inner &= p.pos[up] < 0.08 - 2 * l0
    assert np.all(bc[top] == SURFACE)
    assert np.all(bc[side] == SURFACE)
    assert inner.sum() > 10 and np.all(bc[inner] == INNER)


def ppe_state(case, steps):
    """A simulation of ``case`` stopped just after assembling the PPE of step ``steps + 1``."""
    sim = make_simulation(case)
    for _ in range(steps):
        sim.step()
    sim.build_neighbours()
    sim.viscosity_and_gravity()
    sim.backend.predict_positions(sim.state)
    sim.number_density_and_free_surface()
    sim.assemble_pressure_equation()
    return sim


def _matrix(sim):
    s = sim.state
    n = sim.particles.n
    rows, cols, vals = [np.arange(n)], [np.arange(n)], [s.diag.copy()]
    for i in range(n):
        a, L = int(s.nbr_base[i]), int(s.row_len[i])
        rows.append(np.full(L, i))
        cols.append(s.col[a:a + L].astype(np.int64))
        vals.append(s.val[a:a + L])
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def test_ppe_matrix_symmetric_and_solution_matches_direct_solve():
    case = validate({
        "case": {"dimension": 2, "spacing": 0.01},
        "time": {"dt": 0.0005, "end_time": 0.05},
        "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.2, 0.2]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.08, 0.12]}],
    })
    sim = ppe_state(case, 20)  # a disordered, moving state
    A = _matrix(sim)
    asym = abs(A - A.T).max()
    assert asym <= 1e-12 * abs(A).max()
    s = sim.state
    inner = s.bc == INNER
    assert inner.sum() > 20
    x_direct = spla.spsolve(A.tocsc(), s.b)
    x = np.zeros(sim.particles.n)
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    work = tuple(np.empty(sim.particles.n) for _ in range(3))
    it, res = solve_pcg(k.PcgKernels, matrix, s.b, x, 1e-10, 10_000, True, work)
    assert res <= 1e-10
    np.testing.assert_allclose(x, x_direct, rtol=0, atol=1e-7 * np.abs(x_direct).max())


def test_float32_matrix_storage_changes_the_pressure_by_rounding_only():
    """method.matrix_precision = float32 (the default) stores the PPE off-diagonals in float32.
    On one disordered state: the entries within float32 rounding (6e-8 relative) of the float64
    ones, the matrix still exactly symmetric, and the pressure within 1e-5 of the float64 matrix's."""
    raw = {
        "case": {"dimension": 2, "spacing": 0.01},
        "time": {"dt": 0.0005, "end_time": 0.05},
        "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.2, 0.2]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.08, 0.12]}],
    }
    assert make_simulation(validate(raw)).params.matrix_dtype == "float32"
    sim = ppe_state(validate(dict(raw, method={"matrix_precision": "float64"})), 20)
    s = sim.state
    assert s.val.dtype == np.float64
    A64 = _matrix(sim)
    val64 = s.val.copy()
    s.val = val64.astype(np.float32)
    A32 = _matrix(sim)
    assert abs(A32 - A32.T).max() == 0.0
    assert abs(A32 - A64).max() <= 6e-8 * abs(A64).max()
    xs = []
    for val in (val64, s.val):
        x = np.zeros(sim.particles.n)
        work = tuple(np.empty(sim.particles.n) for _ in range(3))
        _, res = solve_pcg(k.PcgKernels, (s.nbr_base, s.row_len, 1, s.col, val, s.diag), s.b, x, 1e-10, 10_000,
                           True, work)
        assert res <= 1e-10
        xs.append(x)
    assert np.abs(xs[1] - xs[0]).max() <= 1e-5 * np.abs(xs[0]).max()


@pytest.mark.parametrize("dim", [2, 3])
def test_upper_triangle_product_equals_the_full_rows(dim):
    """The CPU's CG products use the strict upper triangle (backend_cpu.UpperTriangle, two phases of
    alternate row chunks): q = A p and p·q as from the full rows to rounding, the same for any
    thread count; the initial residual likewise."""
    from numba import get_num_threads, set_num_threads

    case = (load_case(CASES / "dambreak_3d.toml", spacing=0.03) if dim == 3 else
            load_case(CASES / "dambreak_2d.toml"))
    sim = ppe_state(case, 15)
    s, n = sim.state, sim.particles.n
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    upper = k.UpperTriangle()
    assert upper.build(matrix, n)
    assert 2 * (upper.start[-1]) == int(s.row_len.sum())  # exactly half of the off-diagonals
    p = np.random.default_rng(3).standard_normal(n)
    q_full, q_sym = np.zeros(n), np.zeros(n)
    pq_full = k.PcgKernels.matvec_dot(*matrix, p, q_full)
    pq_sym = k.SymmetricPcgKernels(upper).matvec_dot(*matrix, p, q_sym)
    np.testing.assert_allclose(q_sym, q_full, rtol=0, atol=1e-12 * np.abs(q_full).max())
    assert pq_sym == pytest.approx(pq_full, rel=1e-12)
    threads = get_num_threads()
    try:
        set_num_threads(1)
        q_one = np.zeros(n)
        k.SymmetricPcgKernels(upper).matvec_dot(*matrix, p, q_one)
    finally:
        set_num_threads(threads)
    assert np.array_equal(q_one, q_sym)
    # the initial residual r = b - A x (and p = r / diag) from the upper triangle, too
    x, b = p, np.random.default_rng(4).standard_normal(n)
    out_full = [np.zeros(n), np.zeros(n)]
    out_sym = [np.zeros(n), np.zeros(n)]
    sums_full = k.PcgKernels.residual(*matrix, x, b, *out_full, True)
    sums_sym = k.SymmetricPcgKernels(upper).residual(*matrix, x, b, *out_sym, True)
    for a, c in zip(out_sym, out_full):
        np.testing.assert_allclose(a, c, rtol=0, atol=1e-12 * np.abs(c).max())
    np.testing.assert_allclose(sums_sym, sums_full, rtol=1e-12)


def _still_block(dim, surface):
    l0 = 0.01
    return validate({
        "case": {"dimension": dim, "spacing": l0, "fluid_lattice": "close_packed"},
        "time": {"dt": 0.001, "end_time": 0.01},
        "method": {"free_surface": surface},
        "tank": {"inner_min": [0.0] * dim, "inner_max": [0.1] * (dim - 1) + [0.12]},
        "fluid": [{"min": [0.0] * dim, "max": [0.1] * (dim - 1) + [0.06]}],
    })


@pytest.mark.parametrize("dim", [2, 3])
def test_mirror_free_surface_rows(dim):
    """method.free_surface = 'mirror': fluid surface particles are unknowns of the PPE with a zero
    source, and their missing neighbourhood (n0 at re_lap minus Σ W over every neighbour, dummies
    included) enters the diagonal twice: A_ii = c (Σ_{fluid, wall} W + 2 (n0_lap - Σ_all W)⁺).
    Checked against a sum written here over all particle pairs; the matrix stays symmetric and
    positive definite (the PCG solution equals a direct solve). Wall surface particles stay P = 0."""
    sim = ppe_state(_still_block(dim, "mirror"), 3)
    s, p, pm = sim.state, sim.particles, sim.params
    surf_fluid = (p.free_surface == 1) & (p.ptype == FLUID)
    assert surf_fluid.sum() >= 8
    assert np.all(s.bc[surf_fluid] == INNER) and np.all(s.b[surf_fluid] == 0.0)
    assert np.all(s.bc[(p.free_surface == 1) & (p.ptype != FLUID)] == SURFACE)
    pos = s.pos_star
    role = s.bc
    for i in np.flatnonzero(surf_fluid):
        r = np.sqrt(((pos - pos[:, [i]]) ** 2).sum(axis=0))
        r[i] = np.inf
        w = np.array([kernel_weight(x, pm.re_lap) for x in r])
        present = w.sum()
        in_ppe = w[role != 2].sum()  # fluid and wall neighbours (inner or surface)
        expected = pm.lap_coef * (in_ppe + 2.0 * max(pm.consts.n0_lap - present, 0.0))
        assert np.isclose(s.diag[i], expected, rtol=1e-12), (i, s.diag[i], expected)
        assert pm.consts.n0_lap - present > 0.2 * pm.consts.n0_lap  # a real deficit: the top layer
    A = _matrix(sim)
    assert abs(A - A.T).max() <= 1e-12 * abs(A).max()
    x_direct = spla.spsolve(A.tocsc(), s.b)
    x = np.zeros(p.n)
    matrix = (s.nbr_base, s.row_len, 1, s.col, s.val, s.diag)
    _, res = solve_pcg(k.PcgKernels, matrix, s.b, x, 1e-10, 10_000, True, tuple(np.empty(p.n) for _ in range(3)))
    assert res <= 1e-10
    np.testing.assert_allclose(x, x_direct, rtol=0, atol=1e-7 * np.abs(x_direct).max())
    assert np.abs(x_direct[surf_fluid]).max() > 0.0  # the surface particles carry a pressure now


@pytest.mark.parametrize("dim", [2, 3])
def test_surface_layer_pressure_hydrostatic_with_mirror(dim):
    """Still water, mean over 0.15-0.2 s of the particles that started in the top layer, in units of
    ρ g (H - z) = ρ g × half a layer spacing. With P = 0 on the surface particles (the paper's
    condition) it is near zero; with 'mirror', P = 0 half a spacing above the top layer, it is
    hydrostatic within 15 %."""
    out = {}
    for surface in ("particles", "mirror"):
        sim = make_simulation(_still_block(dim, surface))
        p = sim.particles
        up = dim - 1
        fl = p.ptype == FLUID
        levels = np.unique(np.round(p.pos[up, fl], 9))
        top_z, spacing = levels[-1], levels[-1] - levels[-2]
        top_ids = p.id[fl & (np.abs(p.pos[up] - top_z) < 1e-9)]
        acc, cnt = 0.0, 0
        for step in range(200):
            sim.step()
            if step >= 150:
                q = sim.fetch()
                acc += q.pressure[np.isin(q.id, top_ids)].mean()
                cnt += 1
        out[surface] = acc / cnt / (1000.0 * 9.81 * 0.5 * spacing)
    print(out)
    assert out["particles"] <= 0.4
    assert abs(out["mirror"] - 1.0) <= 0.15


@pytest.mark.parametrize("dim", [2, 3])
def test_corrected_divergence_is_exact_for_a_linear_field_beside_a_wall(dim):
    """docs/method.md eqs. (26), (27): at a wall particle (fluid on one side only) and at the face
    column (a half-empty neighbourhood) the corrected divergence of a linear velocity field is its
    exact divergence; the paper's (16) is not."""
    from mpsflow.operators import corrected_divergence
    from mpsflow.particles import WALL

    l0, re = 1.0, 2.1
    g = np.arange(-4, 5) + 0.0
    mesh = np.meshgrid(*([g] * dim), indexing="ij")
    pts = np.zeros((3, g.size ** dim))
    for a in range(dim):
        pts[a] = mesh[a].ravel() * l0
    wall = pts[0] <= 0.0  # walls at x <= 0, fluid beyond
    ptype = np.where(wall, WALL, FLUID).astype(np.uint8)
    grad = np.array([[0.7, -0.3, 0.2], [0.5, 0.4, -0.6], [0.1, 0.8, -0.25]])[:dim, :dim]
    vel = np.zeros_like(pts)
    vel[:dim] = grad @ pts[:dim]  # zero at the wall particle at the origin; the walls are at rest
    vel[:, wall] = 0.0
    exact = np.trace(grad)
    n0 = lattice_constants(dim, l0, re, re, "square").n0
    for x_at in (0.0, 4.0):  # the wall particle at x = 0; a fluid particle whose neighbourhood ends at x = 4
        i = int(np.argmin(((pts[:dim].T - np.r_[x_at, np.zeros(dim - 1)]) ** 2).sum(axis=1)))
        d = np.sqrt(((pts - pts[:, i:i + 1]) ** 2).sum(axis=0))
        nbr = np.nonzero((d < re) & (d > 0))[0].astype(np.uint32)
        args = (pts, vel, ptype, nbr, np.array([0] * len(pts[0]), dtype=np.uint32), None, 1, re, n0, dim, False,
                np.zeros((3, 1)), False)  # (26): the fluid neighbours, no wall normals
        count = np.zeros(pts.shape[1], dtype=np.uint32)
        count[i] = len(nbr)
        args = args[:5] + (count,) + args[6:]
        ok, div = corrected_divergence(i, *args)
        assert ok and div == pytest.approx(exact, abs=1e-10)
        w = np.array([kernel_weight(r, re) for r in d[nbr]])
        r = pts[:, nbr] - pts[:, i:i + 1]
        paper = dim / n0 * np.sum(((vel[:, nbr] - vel[:, i:i + 1]) * r).sum(axis=0) / d[nbr] ** 2 * w)
        assert abs(paper - exact) > 0.05 * abs(exact)  # the paper's divergence is off here


def _sliding_block_state():
    """A 2D block 20 steps after its release in a tank (a disordered, moving state, fluid sliding
    along the floor and leaving the back wall), stopped just after the PPE's assembly."""
    case = validate({
        "case": {"dimension": 2, "spacing": 0.01},
        "time": {"dt": 0.0005, "end_time": 0.05},
        "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.2, 0.2]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.08, 0.12]}],
    })
    return ppe_state(case, 20)


def _pairs(sim):
    """Every particle's neighbours within re as (i, j, r_ij) in NumPy, ghosts left out."""
    from mpsflow.particles import GHOST

    s, p, pm = sim.state, sim.particles, sim.params
    pos = s.pos_star[:pm.dim]
    d = pos[:, None, :] - pos[:, :, None]  # d[:, i, j] = r_j - r_i
    r = np.sqrt((d ** 2).sum(axis=0))
    near = (r < pm.re_n) & (r > 0.0) & (p.ptype[None, :] != GHOST) & (p.ptype[:, None] != GHOST)
    return d, r, near


def _source_rows(source_form: int):
    """The sliding block's PPE source under the mixed source (13) and under ``source_form``, with
    its pairs within re, the judged rows (inner, not surface) and (13)'s density term."""
    sim = _sliding_block_state()
    s, p, pm = sim.state, sim.particles, sim.params
    b_mixed = s.b.copy()
    pm.source_form = source_form
    sim.assemble_pressure_equation()
    _, _, near = _pairs(sim)
    rows = (s.bc == INNER) & (p.free_surface == 0)
    density = pm.gamma * pm.rho / pm.dt ** 2 * (p.number_density - pm.consts.n0) / pm.consts.n0
    return p, b_mixed, s.b.copy(), near, rows, density


def test_the_bulk_source_drops_the_density_term_beside_the_walls():
    """method.source = 'mixed_bulk' (docs/method.md eq. 45): the same row as the mixed source (13)
    but with γ_i = 0 at wall particles and at fluid particles with a wall particle within re; the
    same elsewhere — against (13) written out here."""
    from mpsflow.particles import WALL

    p, b_mixed, b_bulk, near, rows, density = _source_rows(2)
    beside = (p.ptype == WALL) | (near & (p.ptype[None, :] == WALL)).any(axis=1)
    expect = np.where(beside, b_mixed - density, b_mixed)
    assert (rows & beside & (p.ptype == FLUID)).sum() > 10 and (rows & (p.ptype == WALL)).sum() > 10
    assert (rows & ~beside).sum() > 30
    assert np.abs(density[rows & beside]).max() > 1e-3 * np.abs(b_mixed[rows]).max()  # the term is not nil there
    np.testing.assert_allclose(b_bulk[rows], expect[rows], rtol=1e-12, atol=1e-9 * np.abs(b_mixed[rows]).max())


def test_the_bulk_surface_source_keeps_the_density_term_beside_the_free_surface():
    """method.source = 'mixed_bulk_surface' (docs/method.md eq. 50): eq. (45)'s row, except at a
    fluid particle with a wall particle and a free-surface fluid particle within re, where the
    density term of (13) stays — against (13) written out here."""
    from mpsflow.particles import WALL

    p, b_mixed, b_new, near, rows, density = _source_rows(3)
    beside_wall = (near & (p.ptype[None, :] == WALL)).any(axis=1)
    beside_surface = (near & (p.ptype[None, :] == FLUID) & (p.free_surface[None, :] != 0)).any(axis=1)
    dropped = (p.ptype == WALL) | (beside_wall & ~beside_surface)
    expect = np.where(dropped, b_mixed - density, b_mixed)
    kept = rows & (p.ptype == FLUID) & beside_wall & beside_surface  # where (50) differs from (45)
    assert kept.sum() >= 3 and (rows & dropped & (p.ptype == FLUID)).sum() > 10
    assert np.abs(density[kept]).max() > 1e-3 * np.abs(b_mixed[rows]).max()  # the term is not nil there
    np.testing.assert_allclose(b_new[rows], expect[rows], rtol=1e-12, atol=1e-9 * np.abs(b_mixed[rows]).max())


def test_the_compressibility_term_adds_to_the_inner_rows_only():
    """method.sound_speed = c (docs/method.md eq. 51): the rows of inner particles that are not
    surface unknowns get 1/(c Δt)² on the diagonal and 1/(c Δt)² P^n in the source, P^n the
    pressure of the step before; every other row, and every off-diagonal entry, stays."""
    sim = _sliding_block_state()
    s, p, pm = sim.state, sim.particles, sim.params
    b0, diag0, val0 = s.b.copy(), s.diag.copy(), s.val.copy()
    pm.sound_speed = 20.0
    alpha = 1.0 / (20.0 * pm.dt) ** 2
    assert pm.compressibility == pytest.approx(alpha)
    sim.assemble_pressure_equation()
    rows = (s.bc == INNER) & (p.free_surface == 0)
    assert rows.sum() > 50 and np.abs(p.pressure[rows]).max() > 100.0  # P^n is there to be used
    assert alpha > 0.1 * diag0[rows].mean()  # the term is not negligible at this dt
    np.testing.assert_allclose(s.diag[rows], diag0[rows] + alpha, rtol=1e-12)
    np.testing.assert_allclose(s.b[rows], b0[rows] + alpha * p.pressure[rows], rtol=1e-12,
                               atol=1e-9 * np.abs(b0[rows]).max())
    assert np.array_equal(s.diag[~rows], diag0[~rows]) and np.array_equal(s.b[~rows], b0[~rows])
    assert np.array_equal(s.val, val0)


def test_the_bulk_viscosity_takes_the_remembered_pressure():
    """method.bulk_viscosity = nu_b with method.sound_speed = c (docs/method.md eq. 52): the same
    rows as (51) get 1/(dt (c² dt + nu_b)) on the diagonal and that times the remembered pressure
    P~ (not the last pressure) in the source; after the solve P~ moves by w (P - P~),
    w = c² dt / (c² dt + nu_b), on every particle."""
    sim = _sliding_block_state()
    s, p, pm = sim.state, sim.particles, sim.params
    b0, diag0, val0 = s.b.copy(), s.diag.copy(), s.val.copy()
    pm.sound_speed, pm.bulk_viscosity = 20.0, 0.3
    alpha = 1.0 / (pm.dt * (400.0 * pm.dt + 0.3))
    w = 400.0 * pm.dt / (400.0 * pm.dt + 0.3)
    assert pm.compressibility == pytest.approx(alpha) and pm.bulk_relaxation == pytest.approx(w)
    p.pressure_memory[:] = 0.5 * p.pressure + 7.0  # a remembered pressure unlike the last one
    sim.assemble_pressure_equation()
    rows = (s.bc == INNER) & (p.free_surface == 0)
    assert rows.sum() > 50 and np.abs(p.pressure[rows]).max() > 100.0
    np.testing.assert_allclose(s.diag[rows], diag0[rows] + alpha, rtol=1e-12)
    np.testing.assert_allclose(s.b[rows], b0[rows] + alpha * p.pressure_memory[rows], rtol=1e-12,
                               atol=1e-9 * np.abs(b0[rows]).max())
    assert np.array_equal(s.diag[~rows], diag0[~rows]) and np.array_equal(s.b[~rows], b0[~rows])
    assert np.array_equal(s.val, val0)
    before, solved = p.pressure_memory.copy(), p.pressure.copy()
    sim.backend.relax_pressure_memory(s)
    np.testing.assert_allclose(p.pressure_memory, before + w * (solved - before), rtol=1e-12, atol=1e-12)


def _wall_normal_state(form: int):
    """The sliding block's state with its wall normals (docs/method.md eqs. 46, 47), its PPE
    assembled with ``divergence_form`` = ``form``: (sim, the paper's source b, r_ij, |r_ij|, the
    pairs within re, V_j − V_i, W(r_ij) on those pairs)."""
    from mpsflow.normals import rigid_groups, solid_normals
    from mpsflow.operators import weight

    sim = _sliding_block_state()
    s, p, pm = sim.state, sim.particles, sim.params
    b_paper = s.b.copy()
    p.normal = solid_normals(p.pos, p.ptype, p.body, rigid_groups(sim.motions.motions), pm.l0, pm.re_n)
    pm.divergence_form = form
    sim.assemble_pressure_equation()
    d, r, near = _pairs(sim)
    vel = s.vel_star[:pm.dim]
    dv = vel[:, None, :] - vel[:, :, None]  # dv[:, i, j] = V_j - V_i
    return sim, b_paper, d, r, near, dv, np.vectorize(lambda x: weight(x, pm.re_n))(r) * near


def test_the_wall_normal_divergence_against_its_definition():
    """method.divergence = 'wall_normal' (docs/method.md eq. 48): the paper's divergence (16) with
    the relative velocity of every fluid–wall and fluid–dummy pair taken along the solid particle's
    normal (eqs. 46, 47), every other pair as in (16) — against that sum written out here, in the
    sliding block's state (fluid sliding along the floor and leaving the back wall)."""
    from mpsflow.particles import DUMMY, WALL

    sim, b_paper, d, r, near, dv, w = _wall_normal_state(5)
    s, p, pm = sim.state, sim.particles, sim.params
    phi = np.einsum("kij,kij->ij", dv, d)  # (16)'s (V_j - V_i)·r_ij
    solid = (p.ptype == WALL) | (p.ptype == DUMMY)
    nrm = p.normal[:pm.dim]
    along = np.einsum("kij,kj->ij", dv, nrm) * np.einsum("kij,kj->ij", d, nrm)  # n = the neighbour j's
    along_i = np.einsum("kij,ki->ij", dv, nrm) * np.einsum("kij,ki->ij", d, nrm)  # n = i's own
    fluid = p.ptype == FLUID
    phi = np.where(fluid[:, None] & solid[None, :], along, phi)
    phi = np.where((p.ptype == WALL)[:, None] & fluid[None, :], along_i, phi)
    div = pm.d_over_n0 * (phi * np.where(near, w / np.where(near, r, 1.0) ** 2, 0.0)).sum(axis=1)
    density = pm.gamma * pm.rho / pm.dt ** 2 * (p.number_density - pm.consts.n0) / pm.consts.n0
    expect = -(1.0 - pm.gamma) * pm.rho / pm.dt * div + density
    rows = (s.bc == INNER) & (p.free_surface == 0)
    assert (rows & (p.ptype == WALL)).sum() > 10 and (rows & fluid & (near & solid[None, :]).any(axis=1)).sum() > 10
    np.testing.assert_allclose(s.b[rows], expect[rows], rtol=1e-9, atol=1e-9 * np.abs(b_paper[rows]).max())
    assert np.abs(s.b[rows] - b_paper[rows]).max() > 1e-3 * np.abs(b_paper[rows]).max()  # it differs from (16)


def test_the_corrected_wall_normal_divergence_against_its_definition():
    """method.divergence = 'wall_normal_corrected' (docs/method.md eq. 49): at a fluid particle
    eq. (44) (the corrective matrix and the sum over every neighbour) with a wall or dummy
    neighbour's relative velocity taken along its normal, ((V_j − V_i)·n_j) n_j; (48) where the
    neighbours do not span the space and at a wall particle — against both written out here."""
    from mpsflow.particles import DUMMY, WALL

    sim, b_paper, d, r, near, dv, w = _wall_normal_state(6)
    s, p, pm = sim.state, sim.particles, sim.params
    nrm = p.normal[:pm.dim]
    solid = (p.ptype == WALL) | (p.ptype == DUMMY)
    fluid = p.ptype == FLUID
    dv_n = np.where(solid[None, None, :], np.einsum("kij,kj->ij", dv, nrm)[None] * nrm[:, None, :], dv)
    density = pm.gamma * pm.rho / pm.dt ** 2 * (p.number_density - pm.consts.n0) / pm.consts.n0
    rows = (s.bc == INNER) & (p.free_surface == 0)
    checked = {"corrected": 0, "wall": 0}
    for i in np.flatnonzero(rows & (fluid | (p.ptype == WALL))):
        js = near[i]
        f = w[i, js] / r[i, js] ** 2
        if fluid[i]:  # (48) at a fluid particle: its solid neighbours' normals
            phi48 = np.where(solid[js], np.einsum("kj,kj->j", dv[:, i, js], nrm[:, js])
                             * np.einsum("kj,kj->j", d[:, i, js], nrm[:, js]),
                             np.einsum("kj,kj->j", dv[:, i, js], d[:, i, js]))
        else:  # at a wall particle: its own normal for its fluid neighbours
            phi48 = np.where(fluid[js], np.einsum("kj,k->j", dv[:, i, js], nrm[:, i])
                             * np.einsum("kj,k->j", d[:, i, js], nrm[:, i]),
                             np.einsum("kj,kj->j", dv[:, i, js], d[:, i, js]))
        div = pm.d_over_n0 * (phi48 * f).sum()
        B = (d[:, i, js] * f) @ d[:, i, js].T / pm.consts.n0
        if fluid[i] and np.linalg.eigvalsh(B).min() >= 0.1 / pm.dim:
            div = (np.einsum("kj,kj->j", dv_n[:, i, js], np.linalg.solve(B, d[:, i, js])) * f).sum() / pm.consts.n0
            checked["corrected"] += 1
        elif not fluid[i]:
            checked["wall"] += 1
        expect = -(1.0 - pm.gamma) * pm.rho / pm.dt * div + density[i]
        assert s.b[i] == pytest.approx(expect, rel=1e-9, abs=1e-9 * np.abs(b_paper[rows]).max()), i
    assert checked["corrected"] > 50 and checked["wall"] > 10
    assert (rows & fluid & (near & solid[None, :]).any(axis=1)).sum() > 10
    assert np.abs(s.b[rows] - b_paper[rows]).max() > 1e-3 * np.abs(b_paper[rows]).max()  # it differs from (16)
