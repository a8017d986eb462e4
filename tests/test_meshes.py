"""Geometry from triangle meshes (docs/method.md §5, "Geometry from meshes"; mpsflow.meshes):
a box as a mesh gives the box's particles; a fluid mesh holds its volume; no fluid inside a
solid; complete layers and a complete close-packed fill beside a slanted wall; still tanks with a
slanted or curved wall; bad mesh input."""

import numpy as np
import pytest
import trimesh

from mpsflow.cli import main
from mpsflow.config import validate
from mpsflow.geometry import build_particles
from mpsflow.lattice import kernel, lattice_constants
from mpsflow.meshes import signed_distance
from mpsflow.particles import DUMMY, FLUID, WALL


def _case(tmp_path, dim, l0=0.02, **sections):
    raw = {"case": {"dimension": dim, "spacing": l0}, "time": {"dt": 0.001, "end_time": 0.1},
           "tank": {"inner_min": [0.0] * dim, "inner_max": [1.0, 0.5, 0.4][:dim]},
           "fluid": [{"min": [0.0] * dim, "max": [0.4, 0.5, 0.3][:dim]}]}
    raw.update(sections)
    return validate(raw, path=str(tmp_path / "case.toml"))


def _box_mesh(path, lo, hi, dim):
    lo3, hi3 = np.r_[lo, [-0.3] * (3 - dim)], np.r_[hi, [0.3] * (3 - dim)]
    trimesh.creation.box(bounds=[lo3, hi3]).export(path)


def _sorted(p):
    key = np.lexsort(np.round(p.pos / 1e-4).astype(np.int64))
    return p.pos[:, key], p.ptype[key], p.body[key]


def _wedge(path, profile, dim3=False):
    """A closed prism: the 2D profile (x, y) extruded over z = -0.2 .. 0.2 (convex hull)."""
    P = np.asarray(profile, dtype=float)
    V = np.vstack([np.c_[P, np.full(len(P), -0.2)], np.c_[P, np.full(len(P), 0.2)]])
    m = trimesh.convex.convex_hull(V)
    m.export(path)
    return m


# Boxes whose faces lie halfway between lattice points (l0 = 0.02: points at 0.01 + 0.02 i):
# floating, touching the floor and the side wall, and touching the floor only.
PLACEMENTS = [([0.6, 0.0, 0.0], [0.7, 0.2, 0.2]), ([0.5, 0.1, 0.06], [0.76, 0.3, 0.2]), ([0.62, 0.12, 0.0], [0.82, 0.38, 0.14])]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("lo,hi", PLACEMENTS)
def test_box_given_as_a_mesh_gives_the_box_obstacles_particles(tmp_path, dim, lo, hi):
    lo, hi = lo[:dim], hi[:dim]
    _box_mesh(tmp_path / "box.stl", lo, hi, dim)
    pa, da = build_particles(_case(tmp_path, dim, obstacle=[{"min": lo, "max": hi}]))
    pb, db = build_particles(_case(tmp_path, dim, solid=[{"mesh": "box.stl"}]))
    for x, y in zip(_sorted(pa), _sorted(pb)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(da.solid, db.solid)
    assert (pb.body == 1).sum() > 0  # the solid's particles are grouped as body 1


@pytest.mark.parametrize("dim", [2, 3])
def test_box_tank_given_as_a_mesh_differs_only_beyond_its_outer_edges(tmp_path, dim):
    """The tank's walls from its mesh: the same fluid, the same particles on and next to its
    faces; beyond its outer edges and corners (outside along two or three axes) the layers follow
    the Euclidean distance to the surface, where the box's dilation fills a square corner: there
    some wall particles become dummies and some dummies go (2D: 2 and 10 of 318 wall and dummy
    particles; 3D: 234 and 1,230 of 14,928)."""
    _box_mesh(tmp_path / "tank.stl", [0.0] * dim, [1.0, 0.5, 0.4][:dim], dim)
    pa, _ = build_particles(_case(tmp_path, dim))
    pb, _ = build_particles(_case(tmp_path, dim, tank={"mesh": "tank.stl"}))
    l0 = 0.02
    A = {tuple(np.round(x / l0 * 2).astype(int)): t for x, t in zip(pa.pos.T, pa.ptype)}
    B = {tuple(np.round(x / l0 * 2).astype(int)): t for x, t in zip(pb.pos.T, pb.ptype)}
    assert set(B) <= set(A)
    hi = np.round(np.array([1.0, 0.5, 0.4][:dim]) / l0 * 2)
    changed = [k for k in A if A[k] != B.get(k)]
    assert changed
    for k in changed:
        x = np.array(k[:dim])
        assert ((x < 0) | (x > hi)).sum() >= 2, (k, A[k], B.get(k))  # beyond an edge or corner
        assert A[k] in (WALL, DUMMY) and B.get(k) in (DUMMY, None)
    assert sum(1 for k in A if A[k] == FLUID) == sum(1 for k in B if B[k] == FLUID)


@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
def test_fluid_mesh_holds_its_volume(tmp_path, shape):
    """Fluid particles x l0^3 within 1 % of the mesh's volume, at four random placements: a
    sphere of radius 10 l0 (~4,200 particles) and a cylinder of radius 20 l0, 8 l0 tall
    (~10,000). The error is the lattice's count of points inside a round shape, not the mesh's;
    over 60 random placements it spans -0.5 .. +0.4 % and -0.5 .. +0.8 % for these, but
    -1.8 .. +1.8 % for a sphere of radius 6 l0 (~900 particles; 28 % of placements beyond 1 %)
    and -3.0 .. +3.5 % for a cylinder of radius 8 l0."""
    l0 = 0.005
    rng = np.random.default_rng(7)
    for _ in range(4):
        if shape == "sphere":
            m = trimesh.creation.icosphere(subdivisions=5, radius=10 * l0)
        else:
            m = trimesh.creation.cylinder(radius=20 * l0, height=8 * l0, sections=128)
        m.apply_translation(0.2 + l0 * rng.uniform(0, 1, 3))
        m.export(tmp_path / "f.stl")
        case = _case(tmp_path, 3, l0=l0, tank={"inner_min": [0.0] * 3, "inner_max": [0.4] * 3},
                     fluid=[{"mesh": "f.stl"}])
        p, _ = build_particles(case)
        n = int((p.ptype == FLUID).sum())
        assert abs(n * l0 ** 3 / m.volume - 1.0) <= 0.01, (n, m.volume / l0 ** 3)


def test_no_fluid_inside_a_solid_and_mesh_placement(tmp_path):
    """A pier (a cylinder in millimetres along y, scaled to metres and turned upright, then
    moved) in a block of water: every fluid particle lies at least l0/2 outside its surface,
    every particle of the pier inside it or less than l0/2 outside, the pier reaches into the
    floor without leaving wall particles under itself, and the water fills the rest."""
    m = trimesh.creation.cylinder(radius=60.0, height=500.0, sections=64)  # mm, along z
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # now along y
    m.export(tmp_path / "pier.stl")
    l0 = 0.02
    case = _case(tmp_path, 3, solid=[{"mesh": "pier.stl", "scale": 0.001, "rotate": [-90.0, 0.0, 0.0],
                                      "translate": [0.25, 0.25, 0.2]}])
    pier = case.meshes["solid[0]"]
    np.testing.assert_allclose(pier.bounds, [[0.19, 0.19, -0.05], [0.31, 0.31, 0.45]], atol=1e-9)
    p, _ = build_particles(case)
    s = signed_distance(pier, p.pos.T)
    fluid = p.ptype == FLUID
    assert s[fluid].min() >= 0.5 * l0 - 1e-9
    assert s[p.body == 1].max() < 0.5 * l0
    assert np.all(p.ptype[p.body == 1] != FLUID) and (p.body == 1).sum() > 0
    ring = (p.body == 1) & (p.ptype == WALL) & (p.pos[2] > 0.04) & (p.pos[2] < 0.06)  # the row at z = 0.05 m
    assert ring.sum() >= 12  # the pier's wall layer all round, above the floor
    floor_under = (p.body == 0) & (np.hypot(p.pos[0] - 0.25, p.pos[1] - 0.25) < 0.06 - 3 * l0)
    assert not floor_under.any()  # the floor under the pier's core is too deep to be a layer
    block = [0.4, 0.5, 0.3]
    open_cells = round(np.prod(block) / l0 ** 3) - (s[fluid] < 0).sum()
    assert fluid.sum() < open_cells and fluid.sum() > open_cells - np.pi * 0.08 ** 2 * 0.3 / l0 ** 3


def _number_density(p, l0, re=2.1):
    from scipy.spatial import cKDTree

    pos = p.pos[:2].T if np.all(p.pos[2] == 0) else p.pos.T
    tree = cKDTree(pos)
    n = np.zeros(len(pos))
    for i, nb in enumerate(tree.query_ball_point(pos, re * l0)):
        r = np.linalg.norm(pos[nb] - pos[i], axis=1)
        n[i] = kernel(r[r > 0], re * l0).sum()
    return n


@pytest.mark.parametrize("degrees", [18.43, 30.0, 45.0])
def test_slanted_wall_has_complete_layers(tmp_path, degrees):
    """A 2D slope (1:3, 30°, 45°) as a solid mesh: the number density of every fluid particle
    within 2 l0 of it and of its wall particles, all particles counted, is n0, as beside a flat
    floor (the lattice is complete across the surface). With the layers started at the surface
    instead of half a spacing before it (and the fluid points within l0/2 dropped) it fell to
    0.67 n0."""
    l0 = 0.01
    t = np.tan(np.radians(degrees))
    _wedge(tmp_path / "w.stl", [[0.1, -0.05], [0.35, -0.05], [0.35, 0.25 * t]])
    case = _case(tmp_path, 2, l0=l0, tank={"inner_min": [0.0, 0.0], "inner_max": [0.3, 0.4]},
                 fluid=[{"min": [0.0, 0.0], "max": [0.3, 0.2]}], solid=[{"mesh": "w.stl"}])
    p, _ = build_particles(case)
    n0 = lattice_constants(2, l0, 2.1 * l0, 3.1 * l0).n0
    n = _number_density(p, l0)
    s = signed_distance(case.meshes["solid[0]"], p.pos.T)
    away = (p.pos[0] > 0.15) & (p.pos[0] < 0.27) & (p.pos[1] < 0.15)  # from the tank's walls and the top
    near = away & (((p.ptype == FLUID) & (s < 2 * l0)) | ((p.ptype == WALL) & (p.body == 1)))
    assert near.sum() > 20
    np.testing.assert_allclose(n[near] / n0, 1.0, atol=1e-9)
    assert s[p.ptype == FLUID].min() >= 0.5 * l0 - 1e-9
    layer = {WALL: (-0.5, 0.5), DUMMY: (0.5, 2.5)}  # wall: within half a spacing of the surface
    for kind, (a, b) in layer.items():  # above the tank's floor (below it the floor's layers count too)
        sel = away & (p.ptype == kind) & (p.body == 1) & (p.pos[1] > 0)
        assert np.all((-s[sel] > a * l0 - 1e-9) & (-s[sel] <= b * l0 + 1e-9))


@pytest.mark.parametrize("dim, degrees", [(2, 20.0), (2, 28.07), (2, 35.0), (2, 45.0), (3, 28.0), (3, 40.0)])
def test_close_packed_fill_is_complete_beside_a_slanted_wall(tmp_path, cases_dir, dim, degrees):
    """The shipped still tanks' close-packed fill against a slope (a [[solid]] mesh): the solid's
    wall and dummy particles are on the fill's lattice (docs/method.md §5), so the number density
    of every fluid particle within 2.5 l0 of the slope, its corners with the tank's walls included,
    is within 0.97-1.04 n0; no fluid particle lies closer than l0 / 2 to
    the surface. With the solid on the square lattice it was 0.68-1.23 n0 (2D), 0.79-1.17 (3D)."""
    from mpsflow.config import load_case

    l0 = 0.01
    t = np.tan(np.radians(degrees))
    if dim == 2:
        _wedge(tmp_path / "w.stl", [[0.1, -0.05], [0.35, -0.05], [0.35, -0.05 + 0.25 * t]])
        top, side = 0.25, None
    else:  # the slope rises along x, across the whole width (y) of the 0.15 m tank
        P = np.array([[0.03, -0.03], [0.2, -0.03], [0.2, -0.03 + 0.17 * t]])
        V = np.vstack([np.c_[P[:, 0], np.full(3, -0.05), P[:, 1]], np.c_[P[:, 0], np.full(3, 0.2), P[:, 1]]])
        trimesh.convex.convex_hull(V).export(tmp_path / "w.stl")
        top, side = 0.12, 0.15
    case = load_case(cases_dir / f"hydrostatic_{dim}d.toml", overrides=[f'solid=[{{mesh = "{tmp_path / "w.stl"}"}}]'])
    p, _ = build_particles(case)
    n0 = lattice_constants(dim, l0, 2.1 * l0, 4.0 * l0, "close_packed").n0
    n = _number_density(p, l0)
    s = signed_distance(case.meshes["solid[0]"], p.pos.T)
    fl = p.ptype == FLUID
    up = p.pos[dim - 1]
    near = fl & (s < 2.5 * l0) & (up < top - 2.5 * l0) & (p.pos[0] > 2.5 * l0)  # not the left wall's, not the top's
    if side is not None:
        near &= (p.pos[1] > 2.5 * l0) & (p.pos[1] < side - 2.5 * l0)
    assert near.sum() > 20
    print(f"{dim}D {degrees}: n / n0 {n[near].min() / n0:.3f} .. {n[near].max() / n0:.3f} over {near.sum()}")
    assert np.all((n[near] / n0 >= 0.97) & (n[near] / n0 <= 1.04))
    assert s[fl].min() >= 0.5 * l0 - 1e-9


def _still_tank_with_solid(tmp_path, cases_dir, solid):
    from mpsflow.config import load_case
    from mpsflow.validation.analysis import hydrostatic_run

    if solid == "cylinder":
        m = trimesh.creation.cylinder(radius=0.05, height=0.4, sections=96)
        m.apply_translation([0.15, 0.1, 0.0])
        m.export(tmp_path / "solid.stl")
    else:  # a slope rising to the right wall at ``solid`` degrees
        _wedge(tmp_path / "solid.stl", [[0.1, -0.05], [0.35, -0.05], [0.35, -0.05 + 0.25 * np.tan(np.radians(solid))]])
    case = load_case(cases_dir / "hydrostatic_2d.toml", overrides=[f'solid=[{{mesh = "{tmp_path / "solid.stl"}"}}]'])
    return hydrostatic_run(case)


@pytest.mark.parametrize("solid", [20.0, 28.07, 35.0, 45.0, "cylinder"])
def test_still_tank_with_a_slanted_or_curved_wall_stays_still(tmp_path, cases_dir, solid):
    """The shipped 2D still tank (close-packed fluid, P = 0 half a spacing above the top) with a
    slope rising to the right wall, or a cylinder (r = 5 l0) in the water: after 1 s the pressure
    of particles deeper than 3 l0 (mean over 0.9-1 s) is within 3 % of rho g (H - z), none is
    lost, and no particle has moved more than 0.5 l0. With the solid's particles on
    the square lattice (the fill's holes beside it, docs/method.md §5) the slopes' fluid settled
    by 0.50 / 0.95 / 0.75 / 0.53 l0 and the cylinder's by 0.70 l0 (its error 2.8 %)."""
    r = _still_tank_with_solid(tmp_path, cases_dir, solid)
    print(f"{solid}: error {r['error']:.4f}, displacement max {r['displacement'].max():.3f} l0")
    assert r["lost"] == 0 and r["fluid_end"] == r["fluid_start"]
    assert r["error"] <= 0.03
    assert r["displacement"].max() <= 0.5


TANK = """
[case]
dimension = 3
spacing = 0.02
[time]
dt = 0.001
end_time = 0.1
[tank]
inner_min = [0.0, 0.0, 0.0]
inner_max = [1.0, 0.5, 0.4]
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.5, 0.3]
"""


def _bad_files(d):
    trimesh.creation.cylinder(radius=0.05, height=0.3).export(d / "pier.stl")
    open_box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    open_box.update_faces(np.arange(len(open_box.faces)) != 0)  # one triangle missing at its side
    open_box.export(d / "open.stl")
    (d / "garbage.stl").write_bytes(b"solid x\nthis is not an stl\n" * 3)
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
                           process=False)  # a closed tetrahedron with its four corners in one plane
    flat.export(d / "flat.stl")
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    trimesh.creation.box(bounds=[[0.0, 0.0, -0.3], [0.3, 0.3, 0.3]]).export(d / "thin2d.stl")


BAD = [
    ('[[solid]]\nmesh = "missing.stl"\n', "solid[0].mesh"),
    ('[[solid]]\nmesh = "garbage.stl"\n', "solid[0].mesh"),
    ('[[solid]]\nmesh = "open.stl"\n', "solid[0].mesh"),
    ('[[solid]]\nmesh = "flat.stl"\n', "solid[0].mesh"),
    ('[[solid]]\nmesh = "nan.obj"\n', "solid[0].mesh"),
    ('[[solid]]\nmesh = "pier.stl"\ntranslate = [5.0, 0.0, 0.0]\n', "solid[0].mesh"),  # outside the domain
    ('[[solid]]\nmesh = "pier.stl"\nscale = 0.0\n', "solid[0].scale"),
    ('[[solid]]\nmesh = "pier.stl"\nrotate = [1.0, 2.0]\n', "solid[0].rotate"),
    ('[[solid]]\nmesh = "pier.stl"\ntranslate = [0.6, 0.25, 0.15]\nscale = 3.0\n'
     '[[fluid]]\nmesh = "pier.stl"\ntranslate = [0.6, 0.25, 0.15]\n', "fluid[1].mesh"),  # fluid inside a solid
    ('[[fluid]]\nmesh = "pier.stl"\nmin = [0.0, 0.0, 0.0]\n', "fluid[1].mesh"),  # a box and a mesh
    ('[[fluid]]\nmesh = "pier.stl"\nscale = 100.0\n', "fluid[1].mesh"),  # larger than the tank
    ('[[solid]]\nmesh = "pier.stl"\ntranslate = [0.6, 0.25, 0.15]\n[case]\nfluid_lattice = "close_packed"\n', None),
]


@pytest.mark.parametrize("extra,key", BAD)
def test_bad_mesh_input_is_one_line_naming_the_file_and_key_exit_2(tmp_path, capsys, extra, key):
    _bad_files(tmp_path)
    text = TANK + extra
    if key is None:  # close-packed with a fluid mesh: the [case] key, set in the first section
        text = TANK.replace("spacing = 0.02", 'spacing = 0.02\nfluid_lattice = "close_packed"') + \
            '[[fluid]]\nmesh = "pier.stl"\ntranslate = [0.6, 0.25, 0.15]\n'
        key = "case.fluid_lattice"
    case = tmp_path / "c.toml"
    case.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--steps", "1", "--no-progress"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: ") and f"[{key}" in err[0] and "c.toml" in err[0], err
    assert not out.exists()


def test_mesh_too_fine_for_memory_and_2d_section_are_one_line_errors(tmp_path, capsys):
    _bad_files(tmp_path)
    trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [1.0, 0.5, 0.4]]).export(tmp_path / "tank.stl")
    big = TANK.replace('inner_min = [0.0, 0.0, 0.0]\ninner_max = [1.0, 0.5, 0.4]', 'mesh = "tank.stl"\nscale = 1000.0')
    big = big.replace("max = [0.3, 0.5, 0.3]", "max = [300.0, 500.0, 0.1]")
    flat2d = ('[case]\ndimension = 2\nspacing = 0.01\n[time]\ndt = 0.001\nend_time = 0.1\n[tank]\n'
              'inner_min = [0.0, 0.0]\ninner_max = [1.0, 0.5]\n[[fluid]]\nmin = [0.0, 0.0]\nmax = [0.3, 0.3]\n'
              '[[solid]]\nmesh = "thin2d.stl"\nscale = 0.1\n')
    for text, key in ((big, "case.spacing"), (flat2d, "solid[0].mesh")):
        case = tmp_path / "c.toml"
        case.write_text(text)
        out = tmp_path / "out"
        assert main(["run", str(case), "--out", str(out), "--steps", "1", "--no-progress"]) == 2
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert len(err) == 1 and f"[{key}" in err[0] and "c.toml" in err[0], err
        assert not out.exists()


def test_open_top_tank_mesh_and_run_folder_holds_the_meshes(tmp_path):
    """A tank mesh open at its rim (no lid triangles) is accepted with tank.open_top (the
    default) and gives the closed box's particles; a run copies its meshes into RUN/meshes/,
    names the copies in case.toml and writes the solids' surfaces once, part 1 of the PVD."""
    import xml.etree.ElementTree as ET

    from mpsflow.output import read_vtu

    box = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [1.0, 0.5, 0.4]])
    box.export(tmp_path / "closed.stl")
    top = np.all(np.isclose(box.vertices[box.faces][:, :, 2], 0.4), axis=1)
    box.update_faces(~top)
    box.export(tmp_path / "tank.stl")
    trimesh.creation.cylinder(radius=0.05, height=0.6).export(tmp_path / "pier.stl")
    text = TANK.replace('inner_min = [0.0, 0.0, 0.0]\ninner_max = [1.0, 0.5, 0.4]', 'mesh = "tank.stl"') + \
        '[[solid]]\nmesh = "pier.stl"\ntranslate = [0.6, 0.25, 0.2]\n'
    (tmp_path / "c.toml").write_text(text)
    closed = tmp_path / "closed.toml"
    closed.write_text(text.replace('mesh = "tank.stl"', 'mesh = "closed.stl"'))
    from mpsflow.config import load_case

    for x, y in zip(_sorted(build_particles(load_case(tmp_path / "c.toml"))[0]),
                    _sorted(build_particles(load_case(closed))[0])):
        np.testing.assert_array_equal(x, y)
    shut = tmp_path / "shut.toml"
    shut.write_text(text.replace('mesh = "tank.stl"', 'mesh = "tank.stl"\nopen_top = false'))
    with pytest.raises(Exception, match=r"\[tank.mesh\].*not closed"):
        load_case(shut)
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "c.toml"), "--out", str(out), "--steps", "2", "--no-progress"]) == 0
    assert (out / "meshes" / "tank_tank.stl").read_bytes() == (tmp_path / "tank.stl").read_bytes()
    assert 'mesh = "meshes/solid0_pier.stl"' in (out / "case.toml").read_text()
    root = ET.parse(out / "particles.pvd").getroot()
    parts = [(d.get("part"), d.get("file")) for d in root.findall("./Collection/DataSet")]
    assert ("1", "geometry/solids.vtu") in parts
    geo = read_vtu(out / "geometry" / "solids.vtu")
    assert geo["Points"].shape[1] == 3


def test_shipped_meshes_are_what_the_script_makes():
    """cases/meshes/*.stl come from tools/make_meshes.py (trimesh primitives; the bend's tank
    is the union of its boxes), so they can be made again."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("make_meshes", root / "tools" / "make_meshes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name, make in (("pier_cylinder.stl", mod.pier), ("slope_1in3.stl", mod.slope), ("bend_tank.stl", mod.bend_tank)):
        shipped = trimesh.load_mesh(root / "cases" / "meshes" / name)
        made = make()
        assert shipped.is_watertight
        np.testing.assert_allclose(shipped.bounds, made.bounds, atol=1e-6)
        assert shipped.volume == pytest.approx(made.volume, rel=1e-6)
        assert len(shipped.faces) == len(made.faces)


def _vtk_read(path):
    from vtk import vtkXMLUnstructuredGridReader
    from vtk.util.numpy_support import vtk_to_numpy

    r = vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    g = r.GetOutput()
    pd, cd = g.GetPointData(), g.GetCellData()
    arrays = {pd.GetArrayName(k): vtk_to_numpy(pd.GetArray(k)) for k in range(pd.GetNumberOfArrays())}
    arrays.update({"cell:" + cd.GetArrayName(k): vtk_to_numpy(cd.GetArray(k)) for k in range(cd.GetNumberOfArrays())})
    return vtk_to_numpy(g.GetPoints().GetData()), g.GetNumberOfCells(), arrays


def test_particle_and_surface_files_read_with_vtk(tmp_path):
    """The compressed VTU files (meshio, zlib) read with VTK's own XML reader: the particles'
    points and arrays as the run holds them (the last checkpoint), and the solids' surfaces; with
    a moving gate the surfaces are one file per frame, the gate's moved with it."""
    from mpsflow import checkpoint

    _wedge(tmp_path / "slope.stl", [[0.3, -0.05], [0.65, -0.05], [0.65, 0.1]])
    (tmp_path / "c.toml").write_text(
        '[case]\ndimension = 2\nspacing = 0.02\n[time]\ndt = 0.001\nend_time = 0.04\noutput_interval = 0.02\n'
        'checkpoint_interval = 0.04\n[tank]\ninner_min = [0.0, 0.0]\ninner_max = [0.6, 0.4]\n'
        '[[fluid]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.2]\n[[obstacle]]\nmin = [0.2, 0.0]\nmax = [0.26, 0.26]\n'
        'motion = "linear"\nvelocity = [0.0, 1.0]\n[[solid]]\nmesh = "slope.stl"\n')
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "c.toml"), "--out", str(out), "--no-progress"]) == 0
    pts, ncells, arrays = _vtk_read(out / "vtk" / "particles_00002.vtu")
    p = checkpoint.load(checkpoint.latest(out))[0]
    np.testing.assert_array_equal(pts, p.pos.T)
    assert ncells == p.n
    np.testing.assert_array_equal(arrays["pressure"], p.pressure.astype(np.float32))
    np.testing.assert_array_equal(arrays["velocity"], p.vel.T.astype(np.float32))
    np.testing.assert_array_equal(arrays["body"], p.body)
    np.testing.assert_array_equal(arrays["type"], p.ptype)
    first, _, a0 = _vtk_read(out / "geometry" / "solids_00000.vtu")
    last, nseg, a2 = _vtk_read(out / "geometry" / "solids_00002.vtu")
    assert set(np.unique(a0["cell:body"])) == {0, 1, 2} and nseg == len(a2["cell:body"])
    moved = np.abs(last - first).max(axis=1) > 0
    assert np.allclose((last - first)[moved], [0.0, 0.04, 0.0])  # the gate, lifted 1 m/s x 0.04 s
    assert moved.sum() == 4  # the four corners of its outline
    assert main(["plot", str(out)]) == 0  # snapshots with the solids' outlines
    assert len(list((out / "figures").glob("snapshot_t*.png"))) == 3
    from mpsflow.plot import solid_outlines

    segs = np.concatenate(solid_outlines(out))
    assert segs.shape[1:] == (2, 2) and np.isclose(segs[..., 0].max(), 0.65)  # the slope's far end
    # the snapshots draw each frame's walls: at the last frame the gate's outline is 0.04 m up
    ends_at = lambda k, y: int(np.isclose(np.concatenate(solid_outlines(out, frame=k))[..., 1], y).sum())  # noqa: E731
    assert (ends_at(0, 0.26), ends_at(0, 0.30)) == (4, 0)  # the gate's lid and the tops of its sides
    assert (ends_at(2, 0.26), ends_at(2, 0.30)) == (0, 4)


def test_vtu_files_are_compressed_at_the_fast_zlib_level(tmp_path):
    """meshio's VTU writer has no level argument; output.py gives its module a zlib that
    compresses at output.ZLIB_LEVEL (1: about 2.7 times faster than zlib's default for about 1 %
    more bytes, benchmarks/vtu_writer.py). If meshio stops compressing through that name this
    fails, and the files would silently be written at the slow default."""
    import zlib

    from mpsflow import output

    data = np.random.default_rng(0).standard_normal(20000).round(3)
    seen = []
    real = zlib.compress

    def spy(block, level=-1):
        seen.append(level)
        return real(block, level)

    zlib.compress = spy
    try:
        output.write_vtu(tmp_path / "f.vtu", np.zeros((len(data), 3)) + data[:, None],
                         [("vertex", np.arange(len(data)).reshape(-1, 1))], point_data={"x": data})
    finally:
        zlib.compress = real
    assert seen and set(seen) == {output.ZLIB_LEVEL}
    np.testing.assert_array_equal(output.read_vtu(tmp_path / "f.vtu")["x"], data)
