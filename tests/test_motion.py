"""Walls with a prescribed motion (docs/method.md §6, mpsflow.motion): a gate that leaves the water
upward, a tank that translates; checkpoints of moving walls; bad motion input."""

import json
import math

import numpy as np
import pytest

from mpsflow import checkpoint
from mpsflow.cli import main
from paper_scheme import validate
from mpsflow.geometry import build_particles
from mpsflow.motion import Motion
from mpsflow.output import read_vtu
from mpsflow.particles import FLUID
from mpsflow.timestep import Simulation

GATE_CASE = """
[case]
name = "gate"
dimension = 2
spacing = 0.02
[time]
dt = 0.001
end_time = 0.3
[tank]
inner_min = [0.0, 0.0]
inner_max = [0.8, 0.5]
[[fluid]]
min = [0.0, 0.0]
max = [0.3, 0.3]
[[pressure_probe]]
name = "p_gate"
position = [0.3, 0.05]
[[obstacle]]
min = [0.3, 0.0]
max = [0.36, 0.36]
"""
LIFT = 'motion = "linear"\nvelocity = [0.0, 2.0]\nstop_time = 0.1\n'


def _gate(motion=LIFT, **extra):
    import tomllib

    raw = tomllib.loads(GATE_CASE + motion)
    for k, v in extra.items():
        if "__" in k:
            sec, key = k.split("__")
            raw.setdefault(sec, {})[key] = v
        else:
            raw[k] = v
    return validate(raw, path="gate.toml")


def test_a_gate_moves_as_prescribed_and_lets_the_water_out():
    case = _gate()
    particles, domain = build_particles(case)
    start = particles.pos.copy()
    gate = particles.body == 1
    tank = particles.body == 0
    # the gate: a slab of 3 l0 (wall, dummy, wall), inside its box; the floor under it is complete
    assert gate.sum() == 3 * 18 and (particles.ptype[gate] != FLUID).all()
    floor_top = tank & np.isclose(particles.pos[1], -0.01) & (particles.pos[0] > 0.3) & (particles.pos[0] < 0.36)
    assert floor_top.sum() == 3 and (particles.ptype[floor_top] == 1).all()  # wall particles, in the PPE
    sim = Simulation(case, particles, domain)
    sim.initialise_pressure()
    for n in range(1, 151):
        sim.step()
        if n in (40, 150):
            p = sim.fetch()
            t = n * case.time["dt"]
            lift = 2.0 * min(t, 0.1)
            o = np.argsort(p.id)
            pos, vel = p.pos[:, o], p.vel[:, o]
            np.testing.assert_allclose(pos[1, gate] - start[1, gate], lift, atol=1e-12)
            np.testing.assert_array_equal(pos[0, gate], start[0, gate])
            np.testing.assert_allclose(vel[1, gate], 2.0 if t < 0.1 else 0.0, atol=1e-12)
            np.testing.assert_array_equal(pos[:, tank], start[:, tank])  # the tank stays
    fluid = p.ptype == FLUID
    assert p.pos[0, fluid].max() > 0.36 + 0.05  # the water has run out under the lifted gate
    assert sim.last.lost_particles == 0


def _lift_noise(divergence):
    """The back wall's pressure (a probe at 0.03 m) every step while a 3 l0 gate is lifted at 2 m/s
    out of a 0.3 m reservoir at l0 = 1 cm: eq. (36)'s noise over 5-40 ms with a 10 ms window."""
    from mpsflow.probes import Probes
    from mpsflow.signals import pressure_noise

    case = _gate(method__divergence=divergence, case__spacing=0.01, time__dt=0.0005,
                 obstacle=[{"min": [0.3, 0.0], "max": [0.33, 0.36], "motion": "linear", "velocity": [0.0, 2.0],
                            "stop_time": 0.1}],
                 pressure_probe=[{"name": "back", "position": [0.0, 0.03]}])
    particles, domain = build_particles(case)
    sim = Simulation(case, particles, domain)
    sim.initialise_pressure()
    probes = Probes(case, sim.params.consts.n0)
    t, p = [], []
    for _ in range(80):
        sim.step()
        t.append(sim.time)
        p.append(probes.sample_on(sim.backend, sim.state)[0])
    return pressure_noise(t, p, 0.01, 0.005, 0.04)


def test_a_lifted_gate_does_not_shake_the_reservoir_with_the_wall_normal_divergence():
    """A wall sliding past the water is not compression (docs/method.md eq. 48). With the paper's
    divergence (16) the gate's particles passing the water's rows make the whole reservoir's
    pressure swing every l0 of lift (Lobovský's reservoir drops to P = 0 at that rate); with
    'wall_normal' the swing is far smaller at the same mean level."""
    paper, normal = _lift_noise("paper"), _lift_noise("wall_normal")
    print(paper, normal)
    assert paper["noise"] > 0.3  # the artefact this guards against is there in (16)
    assert normal["noise"] <= 0.2 and normal["noise"] <= 0.5 * paper["noise"]
    assert abs(normal["level"] / paper["level"] - 1.0) <= 0.1


def _still_tank(velocity, viscosity):
    raw = {
        "case": {"dimension": 2, "spacing": 0.02, "fluid_lattice": "close_packed"},
        "physics": {"viscosity": viscosity},
        "time": {"dt": 0.002, "end_time": 0.4},
        "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.3, 0.3]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.3, 0.14]}],
    }
    if velocity:
        raw["tank"] |= {"motion": "linear", "velocity": [velocity, 0.0]}
    case = validate(raw)
    particles, domain = build_particles(case)
    particles.vel[0, particles.ptype == FLUID] = velocity  # the water moves with its tank
    return Simulation(case, particles, domain)


def test_a_tank_in_uniform_motion_carries_its_water_unchanged():
    """Galilean invariance: a tank translating at U with its water at U is the still tank moved by
    U t. The walls' velocity must enter the viscosity, the PPE's divergence and the collisions for
    this to hold; a strong viscosity (1e-3 m²/s) makes the no-slip part count."""
    U, steps = 0.4, 100
    still, moving = _still_tank(0.0, 1e-3), _still_tank(U, 1e-3)
    for _ in range(steps):
        still.step()
        moving.step()
    pa, pb = still.fetch(), moving.fetch()
    oa, ob = np.argsort(pa.id), np.argsort(pb.id)
    t = steps * still.params.dt
    shift = np.array([[U * t], [0.0], [0.0]])
    np.testing.assert_allclose(pb.pos[:, ob] - shift, pa.pos[:, oa], atol=1e-9)
    np.testing.assert_allclose(pb.vel[0, ob][pb.ptype[ob] == FLUID] - U, pa.vel[0, oa][pa.ptype[oa] == FLUID],
                               atol=1e-7)
    scale = float(np.abs(pa.pressure).max())
    assert scale > 500.0  # hydrostatic: the pressure really was compared
    np.testing.assert_allclose(pb.pressure[ob], pa.pressure[oa], atol=1e-6 * scale)
    assert moving.domain.hi[0] - still.domain.hi[0] == pytest.approx(U * 0.4)  # the domain holds the travel


def test_motion_kinds_start_at_zero_and_follow_their_formula():
    lin = Motion("linear", velocity=np.array([1.0, 2.0, 0.0]), start=0.1, stop=0.3)
    np.testing.assert_allclose(lin.displacement(0.05), 0.0)
    np.testing.assert_allclose(lin.displacement(0.2), [0.1, 0.2, 0.0])
    np.testing.assert_allclose(lin.displacement(1.0), [0.2, 0.4, 0.0])
    har = Motion("harmonic", amplitude=0.02, period=0.5, axis=np.array([1.0, 0.0, 0.0]), phase=0.3)
    np.testing.assert_allclose(har.displacement(0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(har.displacement(0.1)[0], 0.02 * (math.sin(2 * math.pi * 0.2 + 0.3) - math.sin(0.3)))
    t, d = har.samples(1.0)
    assert d[0].max() == pytest.approx(0.02 * (1 - math.sin(0.3)), rel=1e-12)  # the extremes are sampled
    tab = Motion("table", table_t=np.array([0.0, 0.1, 0.2]), table_d=np.array([[0.0, 0.1, 0.1], [0, 0, 0.3], [0, 0, 0]]))
    np.testing.assert_allclose(tab.displacement(0.05), [0.05, 0.0, 0.0])
    np.testing.assert_allclose(tab.displacement(0.15), [0.1, 0.15, 0.0])
    np.testing.assert_allclose(tab.displacement(5.0), [0.1, 0.3, 0.0])  # held beyond the last row


def _final_state(out):
    d = read_vtu(sorted((out / "vtk").glob("*.vtu"))[-1])
    order = np.argsort(d["id"])
    return d["Points"][order], d["velocity"][order], d["pressure"][order]


@pytest.mark.parametrize("divergence", ["paper", "wall_normal"])
def test_a_resumed_run_with_a_gate_from_a_table_equals_the_uninterrupted_one(tmp_path, divergence):
    """The gate's motion from a CSV table (copied into the run folder); a checkpoint while it moves;
    the resumed run is bitwise the uninterrupted one — also with method.divergence = 'wall_normal',
    whose normals (eqs. 46, 47) the checkpoint carries."""
    (tmp_path / "lift.csv").write_text("# t, dx, dy\nt,dx,dy\n0.0,0,0\n0.05,0,0.1\n1.0,0,0.1\n")
    case = tmp_path / "gate.toml"
    case.write_text(GATE_CASE.replace("[time]", f'[method]\ndivergence = "{divergence}"\n[time]')
                    + 'motion = "table"\ntable = "lift.csv"\n')
    common = ["--set", "time.checkpoint_interval=0.015", "--set", "time.output_interval=0.015",
              "--set", "method.reorder_interval=7", "--no-progress", "--threads", "2"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", str(case), "--out", str(full), "--steps", "80", *common]) == 0
    assert main(["run", str(case), "--out", str(part), "--steps", "30", *common]) == 0
    assert (part / "motion" / "obstacle0_lift.csv").read_text() == (tmp_path / "lift.csv").read_text()
    assert 'table = "motion/obstacle0_lift.csv"' in (part / "case.toml").read_text()
    assert checkpoint.latest(part).name == "step_00000030.npz"
    assert main(["run", "--resume", str(part), "--steps", "80", "--no-progress", "--threads", "2"]) == 0
    for x, y in zip(_final_state(full), _final_state(part)):
        np.testing.assert_array_equal(x, y)
    assert (full / "probes.csv").read_text() == (part / "probes.csv").read_text()
    pos = _final_state(full)[0]
    body = checkpoint.load(checkpoint.latest(full))[0]
    gate = np.sort(body.pos[1, body.body == 1])
    assert gate.min() == pytest.approx(0.01 + 0.1)  # lifted by the table's 0.1 m
    assert json.loads((part / "summary.json").read_text())["status"] == "finished"
    assert pos.shape[0] == body.n


BAD = [
    ('motion = "sliding"\n', "obstacle[0].motion"),
    ('motion = "harmonic"\namplitude = 0.01\nperiod = 0.0\naxis = [1.0, 0.0]\n', "obstacle[0].period"),
    ('motion = "harmonic"\namplitude = 0.01\nperiod = -1.0\naxis = [1.0, 0.0]\n', "obstacle[0].period"),
    ('motion = "harmonic"\namplitude = 0.01\naxis = [1.0, 0.0]\n', "obstacle[0].period"),
    ('motion = "linear"\n', "obstacle[0].velocity"),
    ('motion = "linear"\nvelocity = [2.0, 0.0]\n', "obstacle[0].motion"),  # through the end wall
    ('motion = "linear"\nvelocity = [0.0, 3.0]\n', "obstacle[0].motion"),  # out of the domain's top
    ('motion = "linear"\nvelocity = [0.0, 40.0]\nstop_time = 0.005\n', "time.dt"),  # 2 l0 per step
    ('motion = "table"\ntable = "missing.csv"\n', "obstacle[0].table"),
    ('motion = "table"\ntable = "backwards.csv"\n', "obstacle[0].table"),
    ('motion = "table"\ntable = "three.csv"\n', "obstacle[0].table"),
    ('motion = "table"\ntable = "words.csv"\n', "obstacle[0].table"),
    ('motion = "table"\ntable = "offset.csv"\n', "obstacle[0].table"),
    ('motion = "table"\ntable = "binary.csv"\n', "obstacle[0].table"),
]


@pytest.mark.parametrize("motion,key", BAD)
def test_bad_motion_input_is_one_line_naming_the_key_exit_2(tmp_path, capsys, motion, key):
    (tmp_path / "backwards.csv").write_text("0,0,0\n0.2,0,0.1\n0.1,0,0.2\n")
    (tmp_path / "three.csv").write_text("0,0,0,0\n0.1,0,0.1,0\n")
    (tmp_path / "words.csv").write_text("t,dx,dy\n0,0,0\n0.1,up,0.1\n")
    (tmp_path / "offset.csv").write_text("0,0,0.05\n0.1,0,0.1\n")
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00\x81")
    case = tmp_path / "gate.toml"
    case.write_text(GATE_CASE + motion)
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--steps", "1", "--no-progress"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: ") and f"[{key}" in err[0] and "gate.toml" in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("name", ["lobovsky_h300_2d", "lobovsky_h600_2d", "lobovsky_h300_3d"])
def test_lobovsky_cases_hold_a_gate_three_spacings_thick_across_the_tank(cases_dir, name):
    from paper_scheme import load_case

    case = load_case(cases_dir / f"{name}.toml")
    particles, domain = build_particles(case)
    l0, up = case.l0, case.dim - 1
    gate = particles.body == 1
    xs = np.unique(np.round(particles.pos[0, gate] / l0, 6))
    assert len(xs) == 3 and xs.min() * l0 == pytest.approx(0.6 + 0.5 * l0)  # its water face at x = 0.6 m
    if case.dim == 3:  # across the whole width
        assert np.unique(np.round(particles.pos[1, gate] / l0, 6)).size == round(0.15 / l0)
    fluid = particles.ptype == FLUID
    assert particles.pos[0, fluid].max() < 0.6 and particles.pos[up, fluid].max() < (0.3 if "h300" in name else 0.6)
    assert [p["position"][0] for p in case.pressure_probe] == [1.61] * 4
    bottom = particles.pos[up, gate].min()
    sim = Simulation(case, particles, domain)
    for _ in range(3):
        sim.step()
    p = sim.fetch()
    lifted = p.pos[up, p.body == 1].min() - bottom
    assert lifted == pytest.approx(case.obstacle[0]["velocity"][up] * 3 * case.time["dt"], rel=1e-9)


def _gate_as_mesh(tmp_path, motion=LIFT, box=((0.3, 0.0), (0.36, 0.36))):
    """GATE_CASE with its gate given as a [[solid]] box mesh carrying ``motion``."""
    import tomllib

    import trimesh

    (lo, hi) = box
    trimesh.creation.box(bounds=[[*lo, -0.3], [*hi, 0.3]]).export(tmp_path / "gate.stl")
    text = GATE_CASE.split("[[obstacle]]")[0] + '[[solid]]\nmesh = "gate.stl"\n' + motion
    (tmp_path / "gate.toml").write_text(text)
    return validate(tomllib.loads(text), path=str(tmp_path / "gate.toml"))


def test_a_gate_given_as_a_moving_mesh_is_the_moving_obstacle(tmp_path):
    """A [[solid]] mesh with a motion of its own (mesh solids move): a box mesh whose
    faces lie halfway between lattice points, lifted like GATE_CASE's obstacle, gives the obstacle's
    particles (its own layers inside, the floor under it complete) and, over 60 steps of the
    lift, bitwise the same run."""
    a, b = _gate(), _gate_as_mesh(tmp_path)
    pa, da = build_particles(a)
    pb, db = build_particles(b)
    for x, y in zip((pa.pos, pa.ptype, pa.body), (pb.pos, pb.ptype, pb.body)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(da.solid, db.solid)
    assert (pb.body == 1).sum() == 3 * 18
    sa, sb = Simulation(a, pa, da), Simulation(b, pb, db)
    for s in (sa, sb):
        s.initialise_pressure()
        for _ in range(60):
            s.step()
    ra, rb = sa.fetch(), sb.fetch()
    for f in ("pos", "vel", "pressure", "id"):
        np.testing.assert_array_equal(getattr(ra, f), getattr(rb, f))
    gate = rb.body == 1
    np.testing.assert_allclose(rb.pos[1, gate].min(), 0.01 + 2.0 * 0.06, atol=1e-12)  # lifted 2 m/s × 60 ms


def test_a_moving_mesh_solid_keeps_the_walls_under_it_and_writes_its_table_into_the_run(tmp_path):
    """A solid mesh resting on the floor slides along it from a motion table: the floor's wall
    particles under it stay the tank's (body 0) and stay put; the solid's particles move by the
    table's displacement; the table is copied into the run folder."""
    (tmp_path / "slide.csv").write_text("t,dx,dy\n0,0,0\n0.02,0.04,0\n1,0.04,0\n")
    _gate_as_mesh(tmp_path, 'motion = "table"\ntable = "slide.csv"\n', box=((0.5, 0.0), (0.6, 0.1)))
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "gate.toml"), "--out", str(out), "--steps", "30", "--no-progress",
                 "--set", "time.output_interval=0.03"]) == 0
    assert (out / "motion" / "solid0_slide.csv").is_file()
    assert 'table = "motion/solid0_slide.csv"' in (out / "case.toml").read_text()
    p0, _ = build_particles(_gate_as_mesh(tmp_path, 'motion = "table"\ntable = "slide.csv"\n', box=((0.5, 0.0), (0.6, 0.1))))
    p = checkpoint.load(checkpoint.latest(out))[0] if checkpoint.latest(out) else None
    d = read_vtu(sorted((out / "vtk").glob("*.vtu"))[-1])
    o0, o = np.argsort(p0.id), np.argsort(d["id"])
    moved = d["Points"][o].T - p0.pos[:, o0]
    solid, tank = p0.body[o0] == 1, p0.body[o0] == 0
    assert solid.sum() == 5 * 5  # its own 3 layers inside a 5 × 5 block: all of it
    np.testing.assert_allclose(moved[0, solid], 0.04, atol=1e-12)
    np.testing.assert_array_equal(moved[:, tank], 0.0)
    under = tank & np.isclose(p0.pos[1, o0], -0.01) & (p0.pos[0, o0] > 0.5) & (p0.pos[0, o0] < 0.6)
    assert under.sum() == 5
    del p


@pytest.mark.parametrize("motion,box,key", [
    ('motion = "linear"\nvelocity = [2.0, 0.0]\n', ((0.5, 0.0), (0.6, 0.1)), "solid[0].motion"),  # into the end wall
    ('motion = "linear"\nvelocity = [0.0, 1.0]\n', ((0.5, -0.04), (0.6, 0.1)), "solid[0].mesh"),  # starts in the floor
    ('motion = "harmonic"\namplitude = 0.01\nperiod = 0.0\naxis = [1.0, 0.0]\n', ((0.5, 0.0), (0.6, 0.1)), "solid[0].period"),
])
def test_bad_moving_solid_is_one_line_naming_the_key_exit_2(tmp_path, capsys, motion, box, key):
    try:
        _gate_as_mesh(tmp_path, motion, box=box)
    except Exception:
        pass
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "gate.toml"), "--out", str(out), "--steps", "1", "--no-progress"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: ") and f"[{key}" in err[0] and "gate.toml" in err[0], err
    assert not out.exists()


def test_frames_written_in_the_background_are_the_run_thread_s_files(tmp_path):
    """output.RunWriter(background=True), the run's default: a second thread writes each frame while
    the run goes on. The gate case (moving walls: a surfaces file per frame) gives byte-identical
    particle files, surfaces files and PVD either way; an error in the writing thread reaches the
    run at the next frame or flush, and the PVD never names a frame that was not written."""
    import filecmp

    from mpsflow import output
    from mpsflow.runner import run_case

    runs = {}
    for bg in (False, True):
        out = tmp_path / f"bg{int(bg)}"
        run_case(_gate(), out, steps=60, threads=2, progress=False, log=lambda *x: None, background_frames=bg)
        runs[bg] = out
    files = sorted(str(p.relative_to(runs[False])) for p in runs[False].rglob("*.vtu")) + ["particles.pvd"]
    assert len(files) > 10 and any(f.startswith("geometry/solids_") for f in files)
    assert files[:-1] == sorted(str(p.relative_to(runs[True])) for p in runs[True].rglob("*.vtu"))
    for f in files:
        assert filecmp.cmp(runs[False] / f, runs[True] / f, shallow=False), f

    case = _gate()
    particles, _ = build_particles(case)
    w = output.RunWriter(tmp_path / "failing", background=True)
    w.write_particles(particles, 0.0)
    w.flush()
    real = output.write_frame_vtu

    def full_disk(path, frame):
        raise OSError(28, "No space left on device")

    output.write_frame_vtu = full_disk
    try:
        w.write_particles(particles, 0.1)
        with pytest.raises(OSError, match="No space left"):
            w.flush()
    finally:
        output.write_frame_vtu = real
        w.close()
    assert [f for _, f in w.frames] == ["vtk/particles_00000.vtu"]
    assert "particles_00001" not in (tmp_path / "failing" / "particles.pvd").read_text()


@pytest.mark.parametrize("dry_walls", ["grounded", "insulated"])
def test_a_gate_holds_its_reservoir_at_rest_only_with_insulated_dry_walls(cases_dir, dry_walls):
    """Lobovský's H = 0.6 m reservoir behind its gate (a slab 3 l0 thick, l0 = H/60), at t = 0
    (the first step's PPE, nothing moved yet): with the paper's wall rows (method.dry_walls =
    'grounded') the floor's wall layer under the gate and the gate itself carry P = 0 from the dry
    floor and the gate's dry face into the reservoir, which starts far below hydrostatic; with
    'insulated' (docs/method.md eq. 54) the wall rows leave their dry neighbours out and the
    reservoir starts within 7 % on average and within 20 % everywhere."""
    from paper_scheme import load_case
    from mpsflow.validation.analysis import start_pressure_error

    case = load_case(cases_dir / "lobovsky_h600_2d.toml", overrides=[f'method.dry_walls="{dry_walls}"'])
    mean, worst, _ = start_pressure_error(case)
    print(f"dry walls {dry_walls}: the reservoir's t = 0 pressure off hydrostatics by {mean:.4f} on average, "
          f"{worst:.4f} at most")
    if dry_walls == "insulated":
        assert mean < 0.07 and worst < 0.2
    else:
        assert mean > 0.2 and worst > 0.6
