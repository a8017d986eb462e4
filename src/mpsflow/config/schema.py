"""The case file's schema: every section and key with its type, default, check and one line of
documentation (the defaults in one place), the schemes' model bundles and each option's tier.

The pressure models' choices, help and tiers come from :mod:`mpsflow.models`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from .. import models

REQUIRED = object()


@dataclass(frozen=True)
class Key:
    """One case-file key: its type, default, check and a line of documentation."""

    kind: str  # "float", "int", "bool", "str", "vec" (2 or 3 floats), "choice"
    default: Any
    doc: str
    check: Callable[[Any], str | None] | None = None
    choices: tuple = ()


def _positive(v):
    return None if v > 0 else "must be > 0"


def _non_negative(v):
    return None if v >= 0 else "must be >= 0"


def _fraction(v):
    return None if 0 < v < 1 else "must lie strictly between 0 and 1"


def _memory(v):
    return None if 0 <= v < 1 else "must lie in [0, 1)"


def _gamma(v):
    return None if 0 <= v <= 1 else "must lie in [0, 1]"


def _ratio_radius(v):
    return None if 1.0 < v <= 5.0 else "must lie in (1, 5] (units of l0)"


def _layers(v):
    return None if 0 <= v <= 6 else "must be an integer in [0, 6]"


def _motion_keys(what: str) -> dict[str, Key]:
    """Keys of a prescribed motion (docs/method.md §6, :mod:`mpsflow.motion`), for [tank] and [[obstacle]]."""
    return {
        "motion": Key("choice", "none", f"prescribed translation of the {what} (docs/method.md §6): 'none', 'linear' (velocity from start_time to stop_time), 'harmonic' (amplitude, period, axis, phase) or 'table' (a CSV file of t, dx, dy[, dz])", choices=("none", "linear", "harmonic", "table")),
        "velocity": Key("vec", None, "motion = 'linear': velocity [m/s]"),
        "start_time": Key("float", 0.0, "motion = 'linear': time the motion starts [s]", _non_negative),
        "stop_time": Key("float", None, "motion = 'linear': time it stops [s]; default never"),
        "amplitude": Key("float", None, "motion = 'harmonic': amplitude A [m] of d = A axis (sin(2 pi t / period + phase) - sin(phase))"),
        "period": Key("float", None, "motion = 'harmonic': period [s]"),
        "axis": Key("vec", None, "motion = 'harmonic': direction (normalised)"),
        "phase": Key("float", 0.0, "motion = 'harmonic': phase [rad]"),
        "table": Key("str", None, "motion = 'table': CSV file of rows t, dx, dy (2D) or t, dx, dy, dz (3D) [s, m], relative to the case file; displacement 0 at t = 0, linear between rows, held beyond the last; copied into the run folder"),
    }


def _mesh_keys(what: str, required: bool = False) -> dict[str, Key]:
    """Keys of a triangle-mesh surface (docs/method.md §5, :mod:`mpsflow.meshes`)."""
    return {
        "mesh": Key("str", REQUIRED if required else None, f"{what}: a closed triangle surface (STL, OBJ, PLY or OFF file), relative to the case file; copied into the run folder (meshes/). In 2D the case uses its section by the plane z = 0"),
        "scale": Key("float", 1.0, "mesh: factor from the file's units to metres (0.001 for millimetres), applied first", _positive),
        "rotate": Key("vec3", [0.0, 0.0, 0.0], "mesh: rotation [degrees] about the fixed x, then y, then z axis, applied after the scale"),
        "translate": Key("vec3", [0.0, 0.0, 0.0], "mesh: translation [m], applied last"),
    }


# Defaults, documented in one place. Radii are in units of the particle spacing l0.
#: method.scheme: the defaults it gives the pressure models (docs/method.md §7).
SCHEMES = {
    "paper": {"pressure_gradient": "symmetric", "divergence": "paper", "source": "mixed", "laplacian": "paper",
              "shifting": "none", "dynamic_stabilisation": False, "repulsion_memory": 0.0},
    "shifted": {"pressure_gradient": "symmetric", "divergence": "paper", "source": "mixed", "laplacian": "paper",
                "shifting": "fickian", "dynamic_stabilisation": False, "repulsion_memory": 0.0},
    "filtered": {"pressure_gradient": "symmetric", "divergence": "paper", "source": "mixed", "laplacian": "paper",
                 "shifting": "fickian", "dynamic_stabilisation": False, "repulsion_memory": 0.8},
    "loads": {"pressure_gradient": "symmetric", "divergence": "wall_normal_corrected", "source": "mixed",
              "laplacian": "paper", "shifting": "none", "dynamic_stabilisation": False, "repulsion_memory": 0.0,
              "gamma": 0.003},
}
for _s in SCHEMES.values():
    _s.setdefault("gamma", 0.01)
#: The default scheme: the one for wall loads in violent flow (docs/method.md §7, *The scheme for loads*).
DEFAULT_SCHEME = "loads"
#: A scheme's artificial sound, scale-free (docs/method.md eq. 55): c = K_C sqrt(g H) and nu_b = K_B c l0,
#: H the highest water at rest above the floor (config.fluid_top); a scheme not named here has none.
SOUND = {"loads": (12.0, 1.0)}

SCHEMA: dict[str, dict[str, Key]] = {
    "case": {
        "name": Key("str", "case", "a short name, used in outputs"),
        "dimension": Key("choice", REQUIRED, "2 or 3 (3D: z is up; 2D: y is up)", choices=(2, 3)),
        "spacing": Key("float", REQUIRED, "particle spacing l0 [m]", _positive),
        "description": Key("str", "", "free text"),
        "fluid_lattice": Key("choice", "square", "arrangement of the fluid particles at t = 0: 'square' (cubic in 3D, like the walls) or 'close_packed' (hexagonal in 2D, FCC in 3D, at the same density, a stable arrangement of eq. 5; docs/method.md §5)", choices=("square", "close_packed")),
    },
    "physics": {
        "density": Key("float", 1000.0, "fluid density rho [kg/m^3]", _positive),
        "viscosity": Key("float", 1.01e-6, "kinematic viscosity nu [m^2/s]", _non_negative),
        "gravity": Key("vec", None, "gravity vector [m/s^2]; default -9.81 along the up axis"),
    },
    "method": {
        "re_number_density": Key("float", 2.1, "radius of number density, gradient, divergence and free-surface vector, in l0 (docs/method.md eq. 4, 5, 9)", _ratio_radius),
        "re_laplacian": Key("float", None, "radius of the Laplacian (viscosity and PPE), in l0; default 3.1 in 2D, 2.1 in 3D (docs/method.md eq. 6)"),
        "surface_low": Key("float", 0.80, "n* <= surface_low n0: free surface (docs/method.md eq. 8)", _fraction),
        "surface_high": Key("float", 0.97, "n* >= surface_high n0: interior (docs/method.md §3)", _fraction),
        "surface_alpha": Key("float", 0.9, "alpha = surface_alpha * abs(F0) (docs/method.md eq. 10)", _positive),
        "scheme": Key("choice", DEFAULT_SCHEME, "the bundle of pressure models (docs/method.md §7): 'loads' (the default, for wall pressures in violent flow: eqs. 49, 51, 52 with eq. 55's c = " f"{SOUND['loads'][0]:g}" " sqrt(g H), nu_b = " f"{SOUND['loads'][1]:g}" " c l0, gamma 0.003), 'paper' (the seed's method bit for bit), 'shifted' (the paper's with particle shifting, eqs. 37, 38) or 'filtered' (that and the repulsion memory, eq. 41); a key the case gives wins over its scheme's", choices=tuple(SCHEMES)),
        "pressure_gradient": Key("choice", None, models.help_text("pressure_gradient"), choices=models.choices("pressure_gradient")),
        "free_surface": Key("choice", "particles", models.help_text("free_surface"), choices=models.choices("free_surface")),
        "divergence": Key("choice", None, models.help_text("divergence"), choices=models.choices("divergence")),
        "source": Key("choice", None, models.help_text("source"), choices=models.choices("source")),
        "laplacian": Key("choice", None, models.help_text("laplacian"), choices=models.choices("laplacian")),
        "shifting": Key("choice", None, models.help_text("shifting"), choices=models.choices("shifting")),
        "shifting_coefficient": Key("float", 2.0, "A of the Fickian shift (docs/method.md eq. 37; Lind et al. 2012 use 1-6)", _positive),
        "shifting_cap": Key("float", 0.1, "the largest shift of a particle in a step, in l0 (docs/method.md eq. 37)", _positive),
        "dynamic_stabilisation": Key("bool", None, "dynamic stabilisation after the pressure correction (docs/method.md eq. 40; default: the scheme's): fluid pairs closer than ds_distance are parted"),
        "ds_distance": Key("float", 0.8, "d of the dynamic stabilisation, in l0 (docs/method.md eq. 40)", _fraction),
        "repulsion_memory": Key("float", None, "alpha of the remembered pressure in the symmetric gradient's P_i term (docs/method.md eq. 41; default: the scheme's; 0: the paper's eq. 5)", _memory),
        "sound_speed": Key("float", None, "an artificial sound speed c [m/s] for the PPE's compressibility term (docs/method.md eq. 51; default: the scheme's, 'loads': " f"{SOUND['loads'][0]:g}" " sqrt(g H) by eq. 55, H the highest water at rest above the floor; 0: incompressible, the paper's)", _non_negative),
        "bulk_viscosity": Key("float", None, "the bulk viscosity nu_b [m^2/s] that damps the artificial sound (docs/method.md eq. 52; default: the scheme's, 'loads': " f"{SOUND['loads'][1]:g}" " c l0 by eq. 55; 0: none); needs method.sound_speed, not with method.repulsion_memory", _non_negative),
        "initial_pressure": Key("choice", "ppe", models.help_text("initial_pressure"), choices=models.choices("initial_pressure")),
        "dry_walls": Key("choice", "grounded", models.help_text("dry_walls"), choices=models.choices("dry_walls")),
        "gamma": Key("float", None, "weight of the number-density part of the mixed PPE source (docs/method.md eq. 13; default: the scheme's, 0.01 the paper's, 0.003 'loads')", _gamma),
        "solver": Key("choice", "mg_cg", "linear solver of the PPE: 'mg_cg' (CG with a cell-aggregation multigrid preconditioner), 'jacobi_cg' (Jacobi-preconditioned CG) or 'cg' (none); docs/performance.md compares them", choices=("mg_cg", "jacobi_cg", "cg")),
        "multigrid_particle_level": Key("choice", "additive", "how 'mg_cg' treats the particle level: 'additive' (a Jacobi term plus the coarse correction, one matrix product per iteration) or 'v_cycle' (Jacobi sweeps before and after it, three); docs/performance.md compares them", choices=("additive", "v_cycle")),
        "matrix_precision": Key("choice", "float32", "storage of the PPE matrix's off-diagonal entries: 'float32' (half the solver's matrix traffic; vectors, diagonal and sums keep the run's precision) or 'float64'", choices=("float32", "float64")),
        "tolerance": Key("float", 1e-7, "relative residual tolerance of the PPE solve", _positive),
        "max_iterations": Key("int", 5000, "iteration cap of the PPE solve", _positive),
        "clip_negative_pressure": Key("bool", True, "set negative pressures to 0 after the solve"),
        "collision": Key("bool", True, "MPS collision model (fluid particles closer than collision_distance)"),
        "collision_distance": Key("float", 0.5, "collision distance, in l0", _fraction),
        "restitution": Key("float", 0.2, "coefficient of restitution of the collision model", _gamma),
        "courant_max": Key("float", 0.2, "largest Courant number abs(V) dt / l0 the neighbour list is built for", _positive),
        "courant_limit": Key("float", 0.5, "a step whose Courant number max abs(V) dt / l0 exceeds this stops the run as unstable", _positive),
        "speed_limit": Key("float", None, "a fluid speed above this [m/s] stops the run as unstable; default 4 sqrt(2 g H), H = highest fluid above the floor"),
        "reorder_interval": Key("int", 20, "least number of steps between reorderings of particles by cell (memory locality; done when a neighbour list is built); 0: never", _non_negative),
    },
    "walls": {
        "wall_layers": Key("int", 1, "layers of wall particles (pressure solved) (docs/method.md §5)", _layers),
        "dummy_layers": Key("int", 2, "layers of dummy particles (number density only) (docs/method.md §5)", _layers),
    },
    "time": {
        "dt": Key("float", REQUIRED, "time step [s]", _positive),
        "end_time": Key("float", REQUIRED, "simulated end time [s]", _positive),
        "output_interval": Key("float", None, "simulated time between particle outputs [s]; default: the run's end time (--end-time or --steps, else end_time) / 20"),
        "probe_interval": Key("float", None, "simulated time between probe samples [s]; default 10 dt (dt: every step, as the pressure-noise measure needs)"),
        "noise_window": Key("float", 0.01, "window of the centred moving mean p̄ of the pressure-noise measure [s] (docs/method.md eqs. 35, 36; 10 ms at lab scale): summary.json's pressure_noise, the p̄ in mpsflow plot", _positive),
        "checkpoint_interval": Key("float", None, "simulated time between checkpoints [s]; default: the run's end time (--end-time or --steps, else end_time) / 10"),
        "checkpoint_keep": Key("int", 2, "number of most recent checkpoints kept", _positive),
    },
    "tank": {
        "inner_min": Key("vec", None, "lower corner of the tank's inside [m] (a box tank; or give tank.mesh)"),
        "inner_max": Key("vec", None, "upper corner of the tank's inside [m]; the top is open"),
        **_mesh_keys("instead of inner_min / inner_max: the surface of the tank's inside (the fluid side is its inside)"),
        "open_top": Key("bool", True, "the tank has no lid: the lattice ends below its rim (a box's top face, a mesh's highest point) and a tank mesh may be open there; false: a closed tank, walls all round"),
        **_motion_keys("tank, its walls and the obstacles without a motion of their own"),
    },
    "bend": {  # instead of [tank]: the dam break through a 90° bend (docs/bend/README.md); 3D only
        "water_depth": Key("float", REQUIRED, "depth of the water at rest in the reservoir [m]", _positive),
        "reservoir_length": Key("float", 2.39, "reservoir inside along x, the flow direction [m]", _positive),
        "reservoir_width": Key("float", 2.44, "reservoir inside along y [m]", _positive),
        "reservoir_height": Key("float", 1.0, "reservoir wall height [m]", _positive),
        "channel_width": Key("float", 0.495, "inside width of the square-section channel [m]", _positive),
        "channel_bottom": Key("float", 0.33, "channel bottom above the reservoir floor [m]", _non_negative),
        "channel_wall_height": Key("float", None, "channel side walls above its bottom [m]; default: up to the reservoir rim (not in the paper; its particle totals fit walls of about this height)"),
        "channel_offset": Key("float", None, "y of the channel centreline [m]; default: the middle of the reservoir's width (not in the paper)"),
        "reach1": Key("float", 3.92, "first straight reach, along x, from the reservoir to the bend [m]", _positive),
        "reach2": Key("float", 2.92, "second reach, after the bend [m]", _positive),
        "turn": Key("choice", "left", "side of the bend: 'left' (+y) or 'right' (-y)", choices=("left", "right")),
        "outlet": Key("choice", "wall", "end of the second reach: 'wall' (as in the paper) or 'open'", choices=("wall", "open")),
        "wall_probes": Key("bool", True, "add the paper's 15 wall pressure probes A1-A5, B1-B5, C1-C5 (C sits on the end wall: with outlet = 'open' only A and B)"),
        "profile_step": Key("float", 0.05, "spacing of the centreline water-level stations [m]", _positive),
        "profile_times": Key("floats", [3.0, 5.0, 7.0], "times of the centreline water-level profiles [s]"),
    },
}

#: Each method option's tier, shown in docs/case-format.md: 'recommended' (what the default scheme
#: runs, or what a user sets for their own case), 'option' (a documented use: a scheme, a shipped
#: case, the user guide), 'diagnostic' (kept to measure against: a solver or storage to compare
#: with, or a model the research notes measured and found superseded; not for production runs).
#: A key not named here is 'recommended'; a choice not named in CHOICE_STATUS has its key's tier. A
#: pressure model's tier is the registry's (:mod:`mpsflow.models`).
STATUS = {
    "method.re_number_density": "option", "method.re_laplacian": "option", "method.surface_low": "option",
    "method.surface_high": "option", "method.surface_alpha": "option", "method.pressure_gradient": "option",
    "method.free_surface": "option", "method.divergence": "option", "method.source": "option",
    "method.laplacian": "option", "method.shifting": "option", "method.shifting_coefficient": "option",
    "method.shifting_cap": "option", "method.dynamic_stabilisation": "option", "method.ds_distance": "option",
    "method.repulsion_memory": "option", "method.sound_speed": "option", "method.bulk_viscosity": "option",
    "method.initial_pressure": "option", "method.dry_walls": "option", "method.gamma": "option",
    "method.multigrid_particle_level": "option", "method.matrix_precision": "option",
    "method.max_iterations": "option", "method.clip_negative_pressure": "diagnostic",
    "method.collision": "diagnostic", "method.collision_distance": "option", "method.restitution": "option",
    "method.courant_max": "option", "method.courant_limit": "option", "method.reorder_interval": "diagnostic",
}
CHOICE_STATUS = {
    "method.scheme": {"loads": "recommended", "paper": "recommended", "shifted": "option", "filtered": "option"},
    "method.solver": {"jacobi_cg": "diagnostic", "cg": "diagnostic"},
    "method.multigrid_particle_level": {"additive": "recommended"},
    "method.matrix_precision": {"float32": "recommended", "float64": "diagnostic"},
    **models.choice_status(),  # the pressure models' tiers
}

def status_of(dotted: str) -> str:
    """The tier of a key (:data:`STATUS`)."""
    return STATUS.get(dotted, "recommended")


# Arrays of tables: [[fluid]], [[obstacle]], [[solid]], [[pressure_probe]], [[level_gauge]].
TABLE_SCHEMA: dict[str, dict[str, Key]] = {
    "fluid": {
        "min": Key("vec", None, "lower corner of a block of fluid at rest [m] (or give fluid.mesh)"),
        "max": Key("vec", None, "upper corner [m]"),
        **_mesh_keys("instead of min / max: the surface of a region of fluid at rest (the lattice points inside it, minus solids)"),
    },
    "solid": {
        **_mesh_keys("a solid (its inside is solid): a pier, a slope, a baffle; a fixed one may reach into the tank's walls", required=True),
        **_motion_keys("solid (a moving one must lie inside the tank's inside; its walls are its own layers, eq. 28)"),
    },
    "obstacle": {
        "min": Key("vec", REQUIRED, "lower corner of a solid box inside the tank [m]"),
        "max": Key("vec", REQUIRED, "upper corner [m]"),
        **_motion_keys("obstacle (a gate, a piston: a moving obstacle's walls are its own box's outer layers)"),
    },
    "pressure_probe": {
        "name": Key("str", REQUIRED, "column name in probes.csv"),
        "position": Key("vec", REQUIRED, "probe point [m]"),
        "radius": Key("float", 2.1, "averaging radius, in l0 (kernel-weighted mean of fluid and wall pressures)", _positive),
    },
    "level_gauge": {
        "name": Key("str", REQUIRED, "column name in probes.csv"),
        "position": Key("vec", REQUIRED, "horizontal position: [x] in 2D, [x, y] in 3D [m]"),
        "radius": Key("float", 1.0, "horizontal search radius, in l0", _positive),
    },
}
REQUIRED_TABLES = ("fluid",)


def describe_schema() -> str:
    """Markdown table of every key, its default and its tier (used for docs/case-format.md)."""
    rows = ["| key | default | tier | meaning |", "|---|---|---|---|"]
    for name, schema in list(SCHEMA.items()) + [(f"[{t}]", s) for t, s in TABLE_SCHEMA.items()]:
        for k, key in schema.items():
            dotted = f"{name}.{k}"
            default = "required" if key.default is REQUIRED else ("derived" if key.default is None else repr(key.default))
            tier = status_of(dotted)
            by_choice = CHOICE_STATUS.get(dotted)
            if by_choice:
                tiers = {}
                for c in key.choices:
                    tiers.setdefault(by_choice.get(c, tier), []).append(repr(c))
                tier = "; ".join(f"{t}: {', '.join(cs)}" for t, cs in sorted(
                    tiers.items(), key=lambda kv: ("recommended", "option", "diagnostic").index(kv[0])))
            rows.append(f"| `{dotted}` | {default} | {tier} | {key.doc} |")
    return "\n".join(rows)
