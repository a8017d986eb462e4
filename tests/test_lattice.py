"""The close-packed fluid lattice: its fill, its constants and the stability analysis behind it."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mpsflow.config import load_case
from mpsflow.geometry import build_particles
from mpsflow.lattice import close_packed_fill, lattice_constants, pair_force_stability
from mpsflow.particles import FLUID


@pytest.mark.parametrize("dim,k", [(2, 32), (3, 12)])
def test_square_lattice_unstable_close_packed_stable(dim, k):
    """Under the pair forces of docs/method.md eq. (5) at uniform pressure (re = 2.1 l0) the square/cubic
    lattice has a growing mode (neighbouring columns shearing: growth rate² 0.21 (2D) / 0.18 (3D)
    in units of 2 D P / (ρ n0 l0²)); hexagonal and FCC have none (largest eigenvalue ≤ 0 up to
    the acoustic branch's round-off at k → 0)."""
    sq = pair_force_stability("square", dim, 2.1, k)
    cp = pair_force_stability("close_packed", dim, 2.1, k)
    assert sq > 0.1
    assert cp <= 1e-6


def test_column_shear_mode_by_hand():
    """Square 2D lattice, k = (π/l0, 0), displacement along y: M = Σ (1 - cos k·R) K_yy by hand:
    the ±x neighbours give 2·2·W(l0)/l0 (transverse), the four diagonals 4·2·(F'(√2) + F(√2)/√2)/2,
    (±2 l0, 0) nothing (cos 2π = 1): M_yy = 3.21 - 2.19 = +1.02 > 0, a growing mode; the analysis
    over the k grid returns at least this."""
    W = lambda r: 2.1 / (0.85 * r + 0.15 * 2.1) - 1.0
    dW = lambda r: -2.1 * 0.85 / (0.85 * r + 0.15 * 2.1) ** 2
    r2 = np.sqrt(2.0)
    f2, df2 = W(r2) / r2, dW(r2) / r2 - W(r2) / r2 ** 2
    m_yy = 2 * 2 * W(1.0) + 4 * 2 * 0.5 * (df2 + f2 / r2)
    n0 = lattice_constants(2, 1.0, 2.1, 2.1).n0
    assert m_yy > 0
    assert pair_force_stability("square", 2, 2.1, 33) >= m_yy / n0 - 1e-12  # k = π is on the 33-point grid


@pytest.mark.parametrize("dim,lo,hi", [(2, [0.0, 0.0], [0.3, 0.25]), (3, [0.0, 0.0, 0.0], [0.15, 0.15, 0.12])])
def test_close_packed_fill_density_and_spacing(dim, lo, hi):
    """Same particle density as the square lattice (count within 1 % of volume / l0^D), nearest
    neighbours at the close-packed distance (2D 1.07 l0, 3D 1.12 l0, within 3 %), inside the box."""
    l0 = 0.01
    p = close_packed_fill(dim, l0, lo, hi)
    volume = np.prod(np.array(hi) - np.array(lo))
    assert abs(p.shape[1] - volume / l0 ** dim) <= 0.01 * volume / l0 ** dim
    d = cKDTree(p.T).query(p.T, 2)[0][:, 1]
    ideal = {2: np.sqrt(2 / np.sqrt(3)), 3: 4 ** (1 / 3) / np.sqrt(2)}[dim] * l0
    assert np.all(np.abs(d / ideal - 1) < 0.03)
    assert np.all(p > np.array(lo)[:, None]) and np.all(p < np.array(hi)[:, None])


def test_close_packed_constants_near_square():
    """Same density, so n0 within 1 % of the square lattice's (2D 4.899 vs 4.916, 3D 11.04 vs 11.08)."""
    for dim in (2, 3):
        sq = lattice_constants(dim, 0.01, 0.021, 0.021)
        cp = lattice_constants(dim, 0.01, 0.021, 0.021, "close_packed")
        assert abs(cp.n0 / sq.n0 - 1) < 0.01


def test_close_packed_case_keeps_clear_of_walls(cases_dir):
    """The shipped 3D still tank: fluid particles at least 0.75 l0 from every wall or dummy
    particle and from each other, and as many as the square lattice holds (within 1 %)."""
    case = load_case(cases_dir / "hydrostatic_3d.toml")
    p, _ = build_particles(case)
    square, _ = build_particles(load_case(cases_dir / "hydrostatic_3d.toml", overrides=["case.fluid_lattice=square"]))
    fl = p.ptype == FLUID
    assert abs(fl.sum() / (square.ptype == FLUID).sum() - 1) < 0.01
    d, _ = cKDTree(p.pos[:, ~fl].T).query(p.pos[:, fl].T)
    assert d.min() >= 0.75 * case.l0
    assert cKDTree(p.pos[:, fl].T).query(p.pos[:, fl].T, 2)[0][:, 1].min() >= 0.75 * case.l0


def test_close_packed_fill_keeps_clear_of_an_obstacle(tmp_path):
    """Close-packed blocks around a solid box on the floor: no fluid point inside the obstacle or
    closer than 0.7 l0 to any wall or dummy particle, blocks that meet sharing one lattice (no pair closer than 0.7 l0), and the open
    area filled at the lattice density."""
    case_file = tmp_path / "obstacle.toml"
    case_file.write_text("""
[case]
dimension = 2
spacing = 0.01
fluid_lattice = "close_packed"
[time]
dt = 0.001
end_time = 0.1
[tank]
inner_min = [0.0, 0.0]
inner_max = [0.4, 0.4]
[[fluid]]
min = [0.0, 0.0]
max = [0.15, 0.2]
[[fluid]]
min = [0.25, 0.0]
max = [0.4, 0.2]
[[fluid]]
min = [0.15, 0.09]
max = [0.25, 0.2]
[[obstacle]]
min = [0.15, 0.0]
max = [0.25, 0.09]
""")
    case = load_case(case_file)
    p, _ = build_particles(case)
    fl = p.ptype == FLUID
    d, _ = cKDTree(p.pos[:2, ~fl].T).query(p.pos[:2, fl].T)
    assert d.min() >= 0.7 * case.l0
    assert cKDTree(p.pos[:2, fl].T).query(p.pos[:2, fl].T, 2)[0][:, 1].min() >= 0.7 * case.l0
    inside = (p.pos[0, fl] > 0.15) & (p.pos[0, fl] < 0.25) & (p.pos[1, fl] < 0.09)
    assert not inside.any()
    open_area = 0.4 * 0.2 - 0.1 * 0.09
    assert 0.9 * open_area / case.l0 ** 2 < fl.sum() < 1.02 * open_area / case.l0 ** 2


@pytest.mark.parametrize("l0", [0.01, 0.0075, 0.006])
def test_fcc_fill_has_the_top_layer_corners(l0):
    """3D: the FCC fill takes the parity of the grid that puts points in the top layer's four
    corners, whatever the layer count (at l0 = 7.5 mm in the 0.15 x 0.15 x 0.12 m tank the other
    parity left them empty, and the corner columns below slumped 0.69 l0 in still water)."""
    lo, hi = (0.0, 0.0, 0.0), (0.15, 0.15, 0.12)
    p = close_packed_fill(3, l0, lo, hi)
    top = p[2] > p[2].max() - 1e-9
    for cx in (p[0].min(), p[0].max()):
        for cy in (p[1].min(), p[1].max()):
            assert np.any(top & np.isclose(p[0], cx) & np.isclose(p[1], cy)), (l0, cx, cy)
