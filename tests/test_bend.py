"""The paper's case: bend geometry, particle counts (Table 1), probes on still water."""

import json

import numpy as np
import pytest

from mpsflow.cli import main
from mpsflow.config import CaseError, load_case
from mpsflow.bend import bend_boxes, bend_centreline
from mpsflow.geometry import build_particles
from mpsflow.lattice import lattice_constants
from mpsflow.particles import FLUID

PAPER = {"h058": (992_082, 1_386_321), "h068": (1_170_148, 1_564_387), "h078": (1_322_776, 1_717_015)}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_particle_counts_against_table_1(cases_dir, name):
    """Fluid within 2 % of the paper at l0 = 0.015."""
    case = load_case(cases_dir / "bend" / f"{name}.toml")
    p, _ = build_particles(case)
    c = p.counts()
    fluid, total = PAPER[name]
    assert abs(c["fluid"] / fluid - 1) < 0.02
    assert abs(c["total"] / total - 1) < 0.04
    assert c["wall"] > 0 and c["dummy"] > 0


def test_centreline_length_and_layout(cases_dir):
    case = load_case(cases_dir / "bend" / "h058.toml")
    s, xy = bend_centreline(case.bend, 0.05)
    assert s[-1] == pytest.approx(9.725, abs=0.05)
    assert xy[0, 0] == 0.0 and xy[1, -1] == pytest.approx(1.22 + 0.2475 + 2.92, abs=0.05)
    names = [p["name"] for p in case.pressure_probe]
    assert names[:15] == [f"{g}{k}" for g in "ABC" for k in range(1, 6)]


def test_geometry_walls_complete_no_fluid_in_walls(cases_dir):
    case = load_case(cases_dir / "bend" / "h058.toml", spacing=0.058)  # 1.0 / l0 not whole: no lid above the rim
    p, dom = build_particles(case)
    l0 = case.l0
    fl = p.ptype == FLUID
    # every fluid particle lies inside the open boxes
    inside = np.zeros(p.n, bool)
    for lo, hi in bend_boxes(case.bend):
        inside |= np.all((p.pos > lo[:, None]) & (p.pos < hi[:, None]), axis=0)
    assert np.all(inside[fl])
    # the top is open: no wall or dummy particle above the rim (no lid)
    assert p.pos[2, ~fl].max() < case.bend["reservoir_height"]
    # complete layers: the number density of every fluid particle away from the free surface
    # equals n0 of the lattice (walls and dummies fill its neighbourhood exactly)
    from mpsflow.runner import make_simulation

    sim = make_simulation(case)
    n0 = lattice_constants(3, l0, 2.1 * l0, 2.1 * l0).n0
    # (away from the free surface and from the gate: the open channel mouth at x = reservoir_length)
    deep = fl & (p.pos[2] < case.bend["water_depth"] - 3 * l0) & (p.pos[0] < case.bend["reservoir_length"] - 3 * l0)
    assert deep.sum() > 100
    np.testing.assert_allclose(sim.particles.number_density[deep], n0, rtol=1e-9)


def test_bend_needs_3d_and_a_rim(cases_dir, tmp_path):
    text = (cases_dir / "bend" / "h058.toml").read_text()
    bad = tmp_path / "b.toml"
    bad.write_text(text.replace("water_depth = 0.58", "water_depth = 1.2"))
    with pytest.raises(CaseError, match=r"\[bend.water_depth\]"):
        load_case(bad)
    bad.write_text(text.replace("dimension = 3", "dimension = 2"))
    with pytest.raises(CaseError, match=r"\[bend\]"):
        load_case(bad)


def test_probes_on_still_water(cases_dir, tmp_path):
    """Water below the channel bottom stays in the reservoir: the gauge reads the depth within
    0.5 l0 and a floor probe rho g (h - z) within 5 % (mean over the last 0.1 s)."""
    out = tmp_path / "still"
    case = cases_dir / "bend" / "h058.toml"
    rc = main(["run", str(case), "--out", str(out), "--spacing", "0.08", "--end-time", "0.4", "--no-progress",
               "--set", "bend.water_depth=0.32", "--set", "bend.wall_probes=false",
               "--set", "pressure_probe=[{name = \"p_floor\", position = [1.2, 1.2, 0.12]}]",
               "--set", "bend.profile_times=[0.3]"])
    assert rc == 0
    lines = (out / "probes.csv").read_text().splitlines()
    head = lines[0].split(",")
    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    late = rows[:, 0] > 0.3
    h = rows[late, head.index("h_reservoir")]
    assert np.all(np.abs(h - 0.32) <= 0.5 * 0.08)
    p = rows[late, head.index("p_floor")].mean()
    assert p == pytest.approx(1000 * 9.81 * (0.32 - 0.12), rel=0.05)
    prof = (out / "centreline_profiles.csv").read_text().splitlines()
    assert prof[1].startswith("s,x,y,h_t0.3")
    s = json.loads((out / "summary.json").read_text())
    assert s["lost_particles"] == 0
    # figures: rendered headless, non-empty
    summary_before = (out / "summary.json").read_bytes()
    assert main(["plot", str(out)]) == 0
    assert (out / "summary.json").read_bytes() == summary_before  # plot leaves the run's files alone
    assert (out / "geometry" / "solids.vtu").is_file()  # the channel's walls, part 1 of the time series
    assert 'part="1" file="geometry/solids.vtu"' in (out / "particles.pvd").read_text()
    for name in ("probes.png", "probe_maxima.csv", "centreline_profiles.png", "snapshot_t0.3.png",
                 "surface_velocity_t0.3.png", "surface_velocity_t0.3.csv"):
        f = out / "figures" / name
        assert f.exists() and f.stat().st_size > (1000 if name.endswith(".png") else 15), name
    assert (out / "figures" / "probes.png").read_bytes()[:4] == b"\x89PNG"
    # still water: nothing near the bend, so the surface-velocity table has its header only
    assert (out / "figures" / "surface_velocity_t0.3.csv").read_text().startswith("x,y,z,u,v,w,speed")
    maxima = (out / "figures" / "probe_maxima.csv").read_text().splitlines()
    assert maxima[0] == "probe,maximum" and maxima[1].startswith("p_floor,")
    png = tmp_path / "maxima.png"
    assert main(["plot", str(out), str(out), "--maxima", str(png)]) == 0
    assert png.stat().st_size > 1000


def test_case_as_run_reloads_to_the_same_case(cases_dir, tmp_path):
    """DIR/case.toml (what --resume reads) is the same case: geometry section, probes included."""
    for path in (cases_dir / "bend" / "h058.toml", cases_dir / "dambreak_2d.toml"):
        case = load_case(path, overrides=["method.gamma=0.02"], spacing=0.06 if "bend" in str(path) else None)
        again = tmp_path / "again.toml"
        again.write_text(case.to_toml())
        assert load_case(again).data == case.data


def _csv(path):
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


@pytest.mark.physics
def test_water_runs_down_the_channel_and_a_resume_keeps_every_output(cases_dir, tmp_path):
    """The 0.58 m case at l0 = 0.1 m to t = 1.5 s (450 steps): the fluid is conserved (active +
    lost = start), the front runs down the first reach (past x = 4 m: the gauge there and a
    channel-floor pressure probe at x = 3 m see water), and a run interrupted at 0.75 s, between
    the profile times, and resumed writes the same profiles, probes and frames as the straight
    run."""
    from mpsflow.output import read_vtu

    case = str(cases_dir / "bend" / "h058.toml")
    common = ["--spacing", "0.1", "--no-progress", "--threads", "2", "--set", "bend.profile_times=[0.5, 1.0, 1.5]",
              "--set", "time.output_interval=0.3",
              "--set", "pressure_probe=[{name = \"p_reach1\", position = [3.0, 1.22, 0.36]}]"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", case, "--out", str(full), "--end-time", "1.5", *common]) == 0
    assert main(["run", case, "--out", str(part), "--end-time", "0.75", *common]) == 0
    assert main(["run", "--resume", str(part), "--end-time", "1.5", "--no-progress", "--threads", "2"]) == 0
    for name in ("centreline_profiles.csv", "probes.csv", "particles.pvd"):
        assert (full / name).read_text() == (part / name).read_text(), name
    frames = sorted((full / "vtk").glob("*.vtu"))
    last_full, last_part = read_vtu(frames[-1]), read_vtu(part / "vtk" / frames[-1].name)
    np.testing.assert_array_equal(last_full["Points"], last_part["Points"])
    # mass: every fluid particle of the start is in the flow or counted as lost
    s = json.loads((full / "summary.json").read_text())
    fluid_now = int((last_full["type"] == 0).sum())
    assert fluid_now + s["lost_particles"] == s["particles"]["fluid"] and s["lost_particles"] <= 5
    # the front moves down the first reach, frame after frame
    fronts = [read_vtu(f)["Points"][read_vtu(f)["type"] == 0, 0].max() for f in frames]
    assert np.all(np.diff(fronts) > 0) and fronts[-1] > 4.2
    head, rows = _csv(full / "probes.csv")
    late = rows[:, 0] >= 1.3
    assert np.all(rows[late, head.index("h_x4")] > 0.33 + 0.02)  # water above the channel bottom at x = 4 m
    assert rows[late, head.index("p_reach1")].max() > 100.0
    head, prof = _csv(full / "centreline_profiles.csv")
    assert head[3:] == ["h_t0.5", "h_t1", "h_t1.5"]


def _bend(cases_dir, *sets, spacing=0.122):
    """The 0.58 m case at a coarse l0 that divides the reservoir's width (2.44 m): a lattice
    symmetric about the centreline y = 1.22 m."""
    return load_case(cases_dir / "bend" / "h058.toml", overrides=list(sets), spacing=spacing)


def test_right_turn_is_the_left_turn_mirrored(cases_dir):
    """turn = 'right': the same particles as 'left', mirrored about the reservoir's centreline,
    and every wall probe (A, B, C) on a wall particle's face."""
    from mpsflow.particles import WALL

    sets = {}
    for turn in ("left", "right"):
        case = _bend(cases_dir, f'bend.turn="{turn}"', "level_gauge=[]")  # h_bend2 sits in the left reach
        p, _ = build_particles(case)
        pos = p.pos.copy()
        if turn == "right":
            pos[1] = 2.44 - pos[1]
        key = np.round(pos / case.l0 * 2).astype(np.int64)  # half-spacing integers: exact comparison
        sets[turn] = {int(t): set(map(tuple, key[:, p.ptype == t].T)) for t in np.unique(p.ptype)}
        walls = p.pos[:, p.ptype == WALL]
        probes = case.pressure_probe
        assert [q["name"][0] for q in probes[:15]] == list("AAAAABBBBBCCCCC")
        for q in probes[:15]:
            d = np.sqrt(((walls - np.array(q["position"])[:, None]) ** 2).sum(axis=0)).min()
            assert d < case.l0, (turn, q["name"], d)
    assert sets["left"] == sets["right"]


def test_open_outlet_has_no_end_wall_and_no_probes_on_it(cases_dir):
    """outlet = 'open': the second reach runs on with no end wall (no wall or dummy particle across
    its end) and without the C probes, which would sit on that wall."""
    from mpsflow.particles import FLUID

    for outlet in ("wall", "open"):
        case = _bend(cases_dir, f'bend.outlet="{outlet}"')
        b = case.bend
        p, _ = build_particles(case)
        y_end = b["channel_offset"] + b["channel_width"] / 2 + b["reach2"]
        x_mid = b["reservoir_length"] + b["reach1"] + b["channel_width"] / 2
        across_end = (p.ptype != FLUID) & (p.pos[1] > y_end) & (np.abs(p.pos[0] - x_mid) < b["channel_width"] / 2 - 1e-9) \
            & (p.pos[2] < b["channel_bottom"] + b["channel_wall_height"]) & (p.pos[2] > b["channel_bottom"])
        names = [q["name"] for q in case.pressure_probe]
        if outlet == "wall":
            assert across_end.sum() > 0 and "C1" in names
        else:
            assert across_end.sum() == 0
            assert not any(n.startswith("C") for n in names) and {"A1", "B5"} <= set(names)


@pytest.mark.parametrize("sets", [(), ('bend.outlet="open"',), ('bend.turn="right"', 'bend.outlet="open"', 'level_gauge=[]')])
def test_bend_surface_for_paraview_lies_on_its_walls(cases_dir, sets):
    """The bend's solids surface (RUN/geometry/solids.vtu): the union of its open
    boxes without lids. Every wall particle lies within a lattice cell's diagonal (sqrt(3) l0: a
    wall particle is a point beside an open one) of it, and every point of it within that of a wall
    particle; no face looks up; with an open outlet no face closes the end. (A surface with its
    lids, or without a reach, fails: the middle of a lid or of a missing reach is metres from any
    wall particle.)"""
    import trimesh
    from scipy.spatial import cKDTree

    from mpsflow.meshes import Mesh, signed_distance
    from mpsflow.particles import WALL
    from mpsflow.surfaces import solid_surfaces

    case = _bend(cases_dir, *sets)
    l0 = case.l0
    surf = solid_surfaces(case)
    assert surf is not None and surf.kind == "triangle" and (surf.body == 0).all()
    m = trimesh.Trimesh(surf.points, surf.cells, process=False)
    assert (m.face_normals[:, 2] < 0.5).all()
    p, _ = build_particles(case)
    wall = p.pos[:, p.ptype == WALL].T
    d = np.abs(signed_distance(Mesh(m.vertices, m.faces, "bend", None), wall))
    assert d.max() <= np.sqrt(3) * l0 + 1e-9
    pts, _ = trimesh.sample.sample_surface_even(m, 4000, seed=1)
    gap = cKDTree(wall).query(pts)[0]
    assert gap.max() <= np.sqrt(3) * l0 + 1e-9
    b = case.bend
    lo, hi = bend_boxes(b)[-1]
    y_far = hi[1] if b["turn"] == "left" else lo[1]  # the second reach's end (past it, for an open outlet)
    across = np.abs(m.vertices[m.faces, 1] - y_far).max(axis=1) < 1e-9
    assert across.any() == (b["outlet"] == "wall")
