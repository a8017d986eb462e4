"""Case files: the TOML schema, its defaults (in one place: ``SCHEMA``), validation and overrides.

A case file is a TOML document with the sections below. Every key has a type, a default (or is
required) and a check; unknown keys, wrong types and impossible values raise :class:`CaseError`,
whose message names the file, the key and the fix. Nothing is written before a case validates.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable


from .errors import CaseError  # noqa: F401  (the case's error, raised and re-exported here)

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
#: method.pressure_gradient's choices, in the order of Parameters.gradient_form.
GRADIENTS = ("symmetric", "minimum", "corrected", "difference")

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
        "pressure_gradient": Key("choice", None, "gradient model (default: the scheme's): 'symmetric' (P_j + P_i, docs/method.md eq. 5), 'minimum' (P_j - P_min, Koshizuka & Oka), 'corrected' (P_j - P_i with the corrective matrix, eq. 34) or 'difference' (P_j - P_i, eq. 39, with method.dynamic_stabilisation)", choices=GRADIENTS),
        "free_surface": Key("choice", "particles", "where the PPE puts P = 0 (docs/method.md §3-4): 'particles' (on the free-surface particles, the paper's) or 'mirror' (half a spacing beyond them: their pressure is solved, their missing neighbours mirrored at -P)", choices=("particles", "mirror")),
        "divergence": Key("choice", None, "velocity divergence of the PPE source (docs/method.md eq. 13; default: the scheme's): 'paper' (eq. 16), 'hs' (eq. 31, Khayyer & Gotoh 2009), 'wall_normal' (eq. 48: a fluid-solid pair's relative velocity along the wall's normal) or 'wall_normal_corrected' (eq. 49: eq. 44 at the fluid with eq. 48's normals, eq. 48 at the walls)", choices=("paper", "hs", "wall_normal", "wall_normal_corrected")),
        "source": Key("choice", None, "the PPE source (default: the scheme's): 'mixed' (docs/method.md eq. 13), 'ecs' (eq. 32, Khayyer & Gotoh 2011's error compensation; gamma unused), 'mixed_bulk' (eq. 45: the density term only away from walls) or 'mixed_bulk_surface' (eq. 50: eq. 45 with the density term kept beside the free surface)", choices=("mixed", "ecs", "mixed_bulk", "mixed_bulk_surface")),
        "laplacian": Key("choice", None, "the PPE matrix's Laplacian (default: the scheme's): 'paper' (docs/method.md eq. 6) or 'hl' (eq. 33, Khayyer & Gotoh 2010's higher-order one; viscosity keeps eq. 6)", choices=("paper", "hl")),
        "shifting": Key("choice", None, "particle shifting after each step (default: the scheme's): 'none' or 'fickian' (docs/method.md eqs. 37, 38: away from crowding; at the surface along it)", choices=("none", "fickian")),
        "shifting_coefficient": Key("float", 2.0, "A of the Fickian shift (docs/method.md eq. 37; Lind et al. 2012 use 1-6)", _positive),
        "shifting_cap": Key("float", 0.1, "the largest shift of a particle in a step, in l0 (docs/method.md eq. 37)", _positive),
        "dynamic_stabilisation": Key("bool", None, "dynamic stabilisation after the pressure correction (docs/method.md eq. 40; default: the scheme's): fluid pairs closer than ds_distance are parted"),
        "ds_distance": Key("float", 0.8, "d of the dynamic stabilisation, in l0 (docs/method.md eq. 40)", _fraction),
        "repulsion_memory": Key("float", None, "alpha of the remembered pressure in the symmetric gradient's P_i term (docs/method.md eq. 41; default: the scheme's; 0: the paper's eq. 5)", _memory),
        "sound_speed": Key("float", None, "an artificial sound speed c [m/s] for the PPE's compressibility term (docs/method.md eq. 51; default: the scheme's, 'loads': " f"{SOUND['loads'][0]:g}" " sqrt(g H) by eq. 55, H the highest water at rest above the floor; 0: incompressible, the paper's)", _non_negative),
        "bulk_viscosity": Key("float", None, "the bulk viscosity nu_b [m^2/s] that damps the artificial sound (docs/method.md eq. 52; default: the scheme's, 'loads': " f"{SOUND['loads'][1]:g}" " c l0 by eq. 55; 0: none); needs method.sound_speed, not with method.repulsion_memory", _non_negative),
        "initial_pressure": Key("choice", "ppe", "the pressure at t = 0 (docs/method.md, 'The pressure at t = 0'): 'ppe' (the first step's PPE with its divergence source alone) or 'projected' (that corrected in passes, eq. 53, until the step's gradient leaves no divergence; for method.sound_speed; not with case.fluid_lattice = 'close_packed')", choices=("ppe", "projected")),
        "dry_walls": Key("choice", "grounded", "a wall particle's PPE row and its surface (dry) wall neighbours (docs/method.md eq. 54): 'grounded' (P = 0 in its Laplacian, the paper's) or 'insulated' (left out of wall rows)", choices=("grounded", "insulated")),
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
#: A key not named here is 'recommended'; a choice not named in CHOICE_STATUS has its key's tier.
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
    "method.pressure_gradient": {"symmetric": "recommended", "corrected": "diagnostic"},
    "method.divergence": {"wall_normal_corrected": "recommended", "paper": "recommended"},
    "method.source": {"mixed": "recommended", "mixed_bulk": "diagnostic"},
    "method.laplacian": {"paper": "recommended"},
    "method.shifting": {"none": "recommended"},
    "method.solver": {"jacobi_cg": "diagnostic", "cg": "diagnostic"},
    "method.multigrid_particle_level": {"additive": "recommended"},
    "method.matrix_precision": {"float32": "recommended", "float64": "diagnostic"},
    "method.free_surface": {"particles": "recommended"},
    "method.initial_pressure": {"ppe": "recommended"},
    "method.dry_walls": {"grounded": "recommended"},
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


@dataclass
class Case:
    """A validated case: ``data`` holds every key with defaults filled in."""

    data: dict
    path: str = "<case>"
    overrides: list = field(default_factory=list)
    derived: set = field(default_factory=set)  # "section.key" filled from other keys, not given
    meshes: dict = field(default_factory=dict)  # "tank", "solid[k]", "fluid[i]" -> meshes.Mesh, placed

    def __getattr__(self, name):
        data = self.__dict__.get("data")
        if data is not None and name in data:
            return data[name]
        raise AttributeError(name)

    @property
    def dim(self) -> int:
        return self.data["case"]["dimension"]

    @property
    def l0(self) -> float:
        return self.data["case"]["spacing"]

    def to_toml(self) -> str:
        return dumps_toml(self.data)


def _err(path, key, reason):
    return CaseError(f"{path}: [{key}] {reason}")


def _coerce(path, dotted, key: Key, value, dim):
    kind = key.kind
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _err(path, dotted, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise _err(path, dotted, f"must be finite, got {value!r}")
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(path, dotted, f"must be an integer, got {value!r}")
    elif kind == "bool":
        if not isinstance(value, bool):
            raise _err(path, dotted, f"must be true or false, got {value!r}")
    elif kind == "str":
        if not isinstance(value, str):
            raise _err(path, dotted, f"must be a string, got {value!r}")
    elif kind == "choice":
        if value not in key.choices or isinstance(value, bool):
            raise _err(path, dotted, f"must be one of {', '.join(map(repr, key.choices))}, got {value!r}")
    elif kind == "floats":
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
        ):
            raise _err(path, dotted, f"must be a list of numbers, got {value!r}")
        value = [float(v) for v in value]
    elif kind == "vec3":
        if not isinstance(value, list) or len(value) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
        ):
            raise _err(path, dotted, f"must be a list of 3 numbers, got {value!r}")
        value = [float(v) for v in value]
    elif kind == "vec":
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
        ):
            raise _err(path, dotted, f"must be a list of {dim} numbers, got {value!r}")
        need = dim - 1 if dotted.startswith("level_gauge") else dim
        if len(value) != need:
            raise _err(path, dotted, f"must be a list of {need} numbers (dimension = {dim}), got {value!r}")
        value = [float(v) for v in value]
    if key.check is not None and value is not None:
        why = key.check(value)
        if why:
            raise _err(path, dotted, f"{why}, got {value!r}")
    return value


def _did_you_mean(word: str, known) -> str:
    """' (did you mean 'x'?)' for the nearest known name (difflib), else ''."""
    import difflib

    near = difflib.get_close_matches(str(word), list(known), n=1, cutoff=0.6)
    return f" (did you mean '{near[0]}'?)" if near else ""


def _fill_section(path, name, given, schema, dim):
    if not isinstance(given, dict):
        raise _err(path, name, "must be a table")
    out = {}
    for k in given:
        if k not in schema:
            known = ", ".join(schema)
            raise _err(path, f"{name}.{k}", f"unknown key{_did_you_mean(k, schema)}; known keys of [{name}]: {known}")
    for k, key in schema.items():
        dotted = f"{name}.{k}"
        if k in given:
            out[k] = _coerce(path, dotted, key, given[k], dim)
        elif key.default is REQUIRED:
            raise _err(path, dotted, f"is required ({key.doc})")
        else:
            out[k] = copy.deepcopy(key.default)
    return out


def validate(raw: dict, path: str = "<case>", overrides=()) -> Case:
    """Check a parsed case dict against the schema, fill defaults, check geometry. Returns a Case."""
    if not isinstance(raw, dict):
        raise CaseError(f"{path}: not a TOML table")
    for k in raw:
        if k not in SCHEMA and k not in TABLE_SCHEMA:
            known = ", ".join(list(SCHEMA) + [f"[[{t}]]" for t in TABLE_SCHEMA])
            raise _err(path, k, f"unknown section{_did_you_mean(k, list(SCHEMA) + list(TABLE_SCHEMA))}; "
                       f"known sections: {known}")
    case_sec = raw.get("case")
    if not isinstance(case_sec, dict) or "dimension" not in case_sec:
        raise _err(path, "case.dimension", "is required (2 or 3)")
    dim = _coerce(path, "case.dimension", SCHEMA["case"]["dimension"], case_sec["dimension"], 3)
    data: dict[str, Any] = {}
    if "bend" in raw and "tank" in raw:
        raise _err(path, "bend", "give either [tank] or [bend], not both")
    if "bend" not in raw and "tank" not in raw:
        raise _err(path, "tank", "section is required (inner_min, inner_max), or [bend] for the bend channel")
    if "bend" in raw and dim != 3:
        raise _err(path, "bend", "the bend channel is a 3D geometry: set case.dimension = 3")
    for name, schema in SCHEMA.items():
        if name not in raw and name in ("tank", "bend"):
            data[name] = {"enabled": False}
            continue
        data[name] = _fill_section(path, name, raw.get(name, {}), schema, dim)
        if name in ("tank", "bend"):
            data[name]["enabled"] = True
    for name, schema in TABLE_SCHEMA.items():
        items = raw.get(name, [])
        if isinstance(items, dict):
            raise _err(path, name, f"must be an array of tables: write [[{name}]], not [{name}]")
        if not isinstance(items, list):
            raise _err(path, name, f"must be an array of tables [[{name}]]")
        data[name] = [_fill_section(path, f"{name}[{i}]", it, schema, dim) for i, it in enumerate(items)]
        if name in REQUIRED_TABLES and not items and "bend" not in raw:
            raise _err(path, name, f"at least one [[{name}]] block is required")
    meshes = _load_meshes(data, str(path), dim)
    derived = _derived_defaults(data, dim, meshes)
    case = Case(data=data, path=str(path), overrides=list(overrides), derived=derived, meshes=meshes)
    _check_consistency(case)
    return case


def _bend_probes(b):
    """The paper's wall pressure probes at 0.05-0.45 m above the channel bottom, on the mid-plane:
    A on the wall hit head-on at the end of the first reach, B on the outer side wall of the bend,
    C on the end wall of the second reach (none with an open outlet: it has no end wall)."""
    w, zb, yc = b["channel_width"], b["channel_bottom"], b["channel_offset"]
    x_end1 = b["reservoir_length"] + b["reach1"] + w
    x_mid = x_end1 - w / 2
    sgn = 1.0 if b["turn"] == "left" else -1.0
    spots = {"A": (x_end1, yc), "B": (x_mid, yc - sgn * w / 2), "C": (x_mid, yc + sgn * (w / 2 + b["reach2"]))}
    if b["outlet"] == "open":
        del spots["C"]
    out = []
    for g, (x, y) in spots.items():
        for k, h in enumerate((0.05, 0.15, 0.25, 0.35, 0.45), start=1):
            out.append({"name": f"{g}{k}", "position": [x, y, zb + h], "radius": 2.1})
    return out


def _load_meshes(data, path, dim) -> dict:
    """Read, place and check every mesh of the case (:mod:`mpsflow.meshes`); a box and a mesh for
    the same thing is an error. Returns {"tank" | "solid[k]" | "fluid[i]": Mesh}."""
    entries = []
    if data["tank"].get("enabled"):
        t = data["tank"]
        box = t["inner_min"] is not None or t["inner_max"] is not None
        if box and t["mesh"] is not None:
            raise _err(path, "tank.mesh", "give either tank.inner_min / inner_max (a box) or tank.mesh, not both")
        if not box and t["mesh"] is None:
            raise _err(path, "tank.inner_min", "is required (with tank.inner_max), or give tank.mesh")
        if box and (t["inner_min"] is None or t["inner_max"] is None):
            missing = "inner_min" if t["inner_min"] is None else "inner_max"
            raise _err(path, f"tank.{missing}", "is required with the other corner of the box")
        if t["mesh"] is not None:
            entries.append(("tank", t, t["open_top"]))
    for i, blk in enumerate(data["fluid"]):
        box = blk["min"] is not None or blk["max"] is not None
        if box and blk["mesh"] is not None:
            raise _err(path, f"fluid[{i}].mesh", "give either min / max (a box) or mesh, not both")
        if blk["mesh"] is None and (blk["min"] is None or blk["max"] is None):
            missing = "min" if blk["min"] is None else "max"
            raise _err(path, f"fluid[{i}].{missing}", "is required (the block's corners), or give fluid.mesh")
        if blk["mesh"] is not None:
            entries.append((f"fluid[{i}]", blk, False))
    entries += [(f"solid[{k}]", s, False) for k, s in enumerate(data["solid"])]
    if not entries:
        return {}
    if any(k.startswith("fluid") for k, _, _ in entries) and data["case"]["fluid_lattice"] == "close_packed":
        raise _err(path, "case.fluid_lattice", "'close_packed' fills [[fluid]] boxes only; use 'square' with fluid meshes")
    from . import meshes

    out = {}
    for name, entry, open_top in entries:
        m = meshes.load(entry, name, path, open_top=open_top)
        if dim == 2:
            need = 8 * data["case"]["spacing"]
            if m.bounds[0][2] > -need or m.bounds[1][2] < need:
                raise _err(path, f"{name}.mesh", f"a 2D case uses the mesh's section by the plane z = 0: the surface "
                           f"must reach at least {need:g} m (8 l0) on both sides of it (it spans z = "
                           f"{m.bounds[0][2]:.4g} .. {m.bounds[1][2]:.4g} m); extrude the profile further or translate it")
        out[name] = m
    return out


def box_of(data, dim, meshes, name: str) -> tuple[list, list]:
    """Lower and upper corner of a box, or of a mesh's bounding box: name "tank" or "fluid[i]"."""
    if name in meshes:
        b = meshes[name].bounds
        return list(b[0][:dim]), list(b[1][:dim])
    sec = data["tank"] if name == "tank" else data["fluid"][int(name[6:-1])]
    lo, hi = ("inner_min", "inner_max") if name == "tank" else ("min", "max")
    return sec[lo], sec[hi]


def tank_floor(case) -> float:
    """Height of the tank's floor (the bend's: 0)."""
    if not case.tank.get("enabled"):
        return 0.0
    return box_of(case.data, case.dim, case.meshes, "tank")[0][case.dim - 1]


def fluid_top(data, dim, meshes=None) -> float:
    """Height of the highest water at rest above the floor (for the Courant and speed limits)."""
    meshes = meshes or {}
    tops = [box_of(data, dim, meshes, f"fluid[{i}]")[1][dim - 1] for i in range(len(data["fluid"]))]
    if data["bend"].get("enabled"):
        tops.append(data["bend"]["water_depth"])
    floor = box_of(data, dim, meshes, "tank")[0][dim - 1] if data["tank"].get("enabled") else 0.0
    return max(tops) - floor if tops else 0.0


def sound_speed_and_bulk_viscosity(data, dim, meshes=None) -> None:
    """method.sound_speed and method.bulk_viscosity where the case leaves them to the scheme:
    docs/method.md eq. (55), c = K_C sqrt(g H), nu_b = K_B c l0 (``SOUND``); 0 for a scheme without
    an artificial sound, and no bulk viscosity without a sound speed."""
    meth = data["method"]
    k_c, k_b = SOUND.get(meth["scheme"], (0.0, 0.0))
    g = math.sqrt(sum(x * x for x in data["physics"]["gravity"]))
    H = fluid_top(data, dim, meshes)
    if meth["sound_speed"] is None:
        meth["sound_speed"] = k_c * math.sqrt(g * H)
    if meth["bulk_viscosity"] is None:
        meth["bulk_viscosity"] = k_b * meth["sound_speed"] * data["case"]["spacing"] if meth["sound_speed"] > 0.0 else 0.0


def _derived_defaults(data, dim, meshes=None) -> set:
    """Fill the keys whose default follows other keys; returns their names ("time.output_interval")."""
    phys, meth, tim = data["physics"], data["method"], data["time"]
    derived = {f"{sec}.{k}" for sec in ("physics", "method", "time") for k, v in data[sec].items() if v is None}
    b = data["bend"]
    if b.get("enabled"):
        if b["channel_wall_height"] is None:
            b["channel_wall_height"] = b["reservoir_height"] - b["channel_bottom"]
        if b["channel_offset"] is None:
            b["channel_offset"] = b["reservoir_width"] / 2.0
        if b["wall_probes"]:
            have = {p["name"] for p in data["pressure_probe"]}
            data["pressure_probe"] += [p for p in _bend_probes(b) if p["name"] not in have]
    if phys["gravity"] is None:
        phys["gravity"] = [0.0, -9.81] if dim == 2 else [0.0, 0.0, -9.81]
    for k, v in SCHEMES[meth["scheme"]].items():
        if meth[k] is None:
            meth[k] = v
    sound_speed_and_bulk_viscosity(data, dim, meshes)
    if meth["re_laplacian"] is None:
        meth["re_laplacian"] = 3.1 if dim == 2 else 2.1
    if tim["output_interval"] is None:
        tim["output_interval"] = tim["end_time"] / 20.0
    if tim["probe_interval"] is None:
        tim["probe_interval"] = 10.0 * tim["dt"]
    if tim["checkpoint_interval"] is None:
        tim["checkpoint_interval"] = tim["end_time"] / 10.0
    if meth["speed_limit"] is None:
        g = math.sqrt(sum(x * x for x in phys["gravity"]))
        meth["speed_limit"] = 4.0 * math.sqrt(2.0 * max(g, 1e-12) * max(fluid_top(data, dim, meshes), 1e-12))
    return derived


def run_intervals(case: Case, span: float) -> None:
    """Output and checkpoint intervals the case file leaves open follow the run's own span
    (``--end-time`` / ``--steps``), not time.end_time: span / 20 and span / 10."""
    for key, parts in (("output_interval", 20.0), ("checkpoint_interval", 10.0)):
        if f"time.{key}" in case.derived and span > 0:
            case.data["time"][key] = span / parts


def _check_consistency(case: Case):
    d, p, dim, l0 = case.data, case.path, case.dim, case.l0
    why = _ratio_radius(d["method"]["re_laplacian"])
    if why:
        raise _err(p, "method.re_laplacian", f"{why}, got {d['method']['re_laplacian']!r}")
    if d["method"]["speed_limit"] <= 0:
        raise _err(p, "method.speed_limit", f"must be > 0, got {d['method']['speed_limit']!r}")
    if d["method"]["surface_low"] >= d["method"]["surface_high"]:
        raise _err(p, "method.surface_low", "must be below method.surface_high")
    for k in ("output_interval", "probe_interval", "checkpoint_interval"):
        if d["time"][k] <= 0:
            raise _err(p, f"time.{k}", f"must be > 0, got {d['time'][k]!r}")
    if d["time"]["dt"] > d["time"]["end_time"]:
        raise _err(p, "time.dt", "is larger than time.end_time")
    if d["method"]["bulk_viscosity"] > 0.0 and d["method"]["sound_speed"] <= 0.0:
        raise _err(p, "method.bulk_viscosity", "damps the artificial sound: set method.sound_speed > 0 too, or "
                   "remove method.bulk_viscosity")
    if d["method"]["initial_pressure"] == "projected" and d["case"]["fluid_lattice"] == "close_packed":
        raise _err(p, "method.initial_pressure", "'projected' makes the start consistent with the gradient (5), which on "
                   "the close-packed lattice leaves still water far from hydrostatic (docs/method.md, 'The pressure at "
                   "t = 0'): use case.fluid_lattice = 'square' or method.initial_pressure = 'ppe'")
    if d["method"]["bulk_viscosity"] > 0.0 and d["method"]["repulsion_memory"] > 0.0:
        raise _err(p, "method.bulk_viscosity", "cannot be combined with method.repulsion_memory (both keep the "
                   "remembered pressure): set one of them to 0")
    g = d["physics"]["gravity"]
    if len(g) != dim:
        raise _err(p, "physics.gravity", f"must have {dim} components")
    if d["tank"].get("enabled"):
        lo, hi = box_of(d, dim, case.meshes, "tank")
        for a in range(dim):
            if hi[a] - lo[a] < 2 * l0:
                raise _err(p, "tank.inner_max", f"the tank must be at least 2 l0 wide along axis {a}")
    else:
        from .bend import bend_boxes

        b = d["bend"]
        if b["channel_width"] < 2 * l0:
            raise _err(p, "bend.channel_width", f"must be at least 2 l0 = {2 * l0:g} m")
        if b["water_depth"] > b["reservoir_height"]:
            raise _err(p, "bend.water_depth", "is above the reservoir's rim (bend.reservoir_height)")
        if b["channel_bottom"] + b["channel_wall_height"] > b["reservoir_height"] + 1e-9:
            raise _err(p, "bend.channel_wall_height", "channel walls may not rise above the reservoir rim")
        if not (b["channel_width"] / 2 <= b["channel_offset"] <= b["reservoir_width"] - b["channel_width"] / 2):
            raise _err(p, "bend.channel_offset", "the channel must leave the reservoir through its side wall")
        boxes = bend_boxes(b)
        lo = [min(bx[0][a] for bx in boxes) for a in range(3)]
        hi = [max(bx[1][a] for bx in boxes) for a in range(3)]
    gmag = math.sqrt(sum(x * x for x in g))
    for i, blk in enumerate(d["fluid"]):
        if blk["mesh"] is not None:
            flo, fhi = box_of(d, dim, case.meshes, f"fluid[{i}]")
            for a in range(dim):
                if flo[a] < lo[a] - 0.5 * l0 or fhi[a] > hi[a] + 0.5 * l0:
                    raise _err(p, f"fluid[{i}].mesh", f"{blk['mesh']!r} reaches outside the tank's inside along "
                               f"axis {a} ({flo[a]:.4g} .. {fhi[a]:.4g} m, the tank {lo[a]:.4g} .. {hi[a]:.4g} m); "
                               "check its scale and translate")
            continue
        for a in range(dim):
            if blk["max"][a] <= blk["min"][a]:
                raise _err(p, f"fluid[{i}].max", f"must exceed fluid[{i}].min along axis {a}")
            if blk["min"][a] < lo[a] - 1e-9 * l0 or blk["max"][a] > hi[a] + 1e-9 * l0:
                raise _err(p, f"fluid[{i}]", "lies (partly) outside the tank's inside; move it inside tank.inner_min..inner_max")
        for j, ob in enumerate(d["obstacle"]):
            if all(blk["min"][a] < ob["max"][a] - 0.5 * l0 and ob["min"][a] + 0.5 * l0 < blk["max"][a] for a in range(dim)):
                raise _err(p, f"fluid[{i}]", f"overlaps obstacle[{j}]; fluid may not fill a solid")
    for j, ob in enumerate(d["obstacle"]):
        for a in range(dim):
            if ob["max"][a] <= ob["min"][a]:
                raise _err(p, f"obstacle[{j}].max", f"must exceed obstacle[{j}].min along axis {a}")
    for k, sol in enumerate(d["solid"]):
        bounds = case.meshes[f"solid[{k}]"].bounds
        slo, shi = bounds[0][:dim], bounds[1][:dim]
        if any(shi[a] <= lo[a] or slo[a] >= hi[a] for a in range(dim)):
            fmt = lambda v: "[" + ", ".join(f"{x:.4g}" for x in v) + "]"  # noqa: E731
            raise _err(p, f"solid[{k}].mesh", f"{sol['mesh']!r} lies outside the tank's inside ({fmt(slo)} .. {fmt(shi)} m, "
                       f"the tank {fmt(lo)} .. {fmt(hi)} m); check its scale and translate")
    _check_motions(case, lo, hi)
    # Courant check: a free fall from the highest fluid to the floor must stay near courant_max.
    height = fluid_top(d, dim, case.meshes)
    vmax = math.sqrt(2.0 * gmag * height) if gmag > 0 else 0.0
    dt, cmax = d["time"]["dt"], d["method"]["courant_max"]
    if vmax * dt / l0 > 5.0 * cmax:
        dt_ok = cmax * l0 / max(vmax, 1e-30)
        raise _err(p, "time.dt", f"dt = {dt:g} s is far above the Courant limit (|V| up to {vmax:.3g} m/s needs dt <= {dt_ok:.3g} s for Courant {cmax})")
    for i, pr in enumerate(d["pressure_probe"]):
        pos = pr["position"]
        for a in range(dim):
            margin = (d["walls"]["wall_layers"] + d["walls"]["dummy_layers"]) * l0
            if pos[a] < lo[a] - margin or pos[a] > hi[a] + margin:
                raise _err(p, f"pressure_probe[{i}].position", "lies outside the domain (tank and its walls)")
    for i, gg in enumerate(d["level_gauge"]):
        pos = gg["position"]
        for a in range(min(len(pos), dim - 1)):
            if pos[a] < lo[a] or pos[a] > hi[a]:
                raise _err(p, f"level_gauge[{i}].position", "lies outside the tank's inside")
    names = [x["name"] for x in d["pressure_probe"]] + [x["name"] for x in d["level_gauge"]]
    if len(set(names)) != len(names):
        raise _err(p, "pressure_probe.name", "probe and gauge names must be unique")


def _check_motions(case: Case, lo, hi) -> None:
    """Moving walls (docs/method.md §6): every motion complete and readable (:mod:`mpsflow.motion`);
    a moving obstacle stays inside the tank's inside (upward: below the domain's top, the rim plus
    the room for splashes) over [0, time.end_time], relative to the tank when the tank moves too;
    no wall moves more than method.courant_max l0 in a step."""
    import numpy as np

    from . import motion as mo

    d, p, dim, l0 = case.data, case.path, case.dim, case.l0
    if not any(sec.get("motion", "none") != "none" for sec in [d["tank"]] + d["obstacle"] + d["solid"]):
        return
    bodies = mo.WallMotions(case)
    t_end, dt, up = d["time"]["end_time"], d["time"]["dt"], dim - 1
    splash = (hi[up] - lo[up]) if d["tank"].get("enabled") else d["bend"]["reservoir_height"]
    times = {k: (None if m is None else m.samples(t_end)) for k, m in enumerate(bodies.motions)}
    samples = {k: (None if v is None else v[1]) for k, v in times.items()}
    tank = samples[0]
    n_ob = len(d["obstacle"])
    # (key, what, its lower and upper corner at t = 0, body): the obstacles and solids that move on their own
    own = [(f"obstacle[{j}]", "obstacle", np.array(ob["min"], float), np.array(ob["max"], float), j + 1)
           for j, ob in enumerate(d["obstacle"]) if ob["motion"] != "none"]
    own += [(f"solid[{k}]", "solid", case.meshes[f"solid[{k}]"].bounds[0][:dim], case.meshes[f"solid[{k}]"].bounds[1][:dim],
             n_ob + 1 + k) for k, sol in enumerate(d["solid"]) if sol.get("motion", "none") != "none"]
    for key, what, bmin, bmax, b in own:
        rel = samples[b] if tank is None else (
            np.stack([bodies.motions[b].displacement(t) - bodies.motions[0].displacement(t) for t in
                      np.union1d(times[0][0], times[b][0])], axis=1))
        start = f"{key}.min" if what == "obstacle" else f"{key}.mesh"
        for a in range(dim):
            top = hi[a] + (splash if a == up else 0.0)
            if bmin[a] < lo[a] - 1e-9 * l0 or bmax[a] > hi[a] + 1e-9 * l0:
                raise _err(p, start, f"a moving {what} must start inside the tank's inside "
                           f"(tank.inner_min..inner_max, here {bmin[a]:.4g} .. {bmax[a]:.4g} m along axis {a}); move it inside")
            if bmin[a] + rel[a].min() < lo[a] - 1e-9 * l0 or bmax[a] + rel[a].max() > top + 1e-9 * l0:
                raise _err(p, f"{key}.motion", f"moves the {what} through the tank's walls or out of the "
                           f"domain along axis {a} before time.end_time ({bmin[a] + rel[a].min():.4g} .. "
                           f"{bmax[a] + rel[a].max():.4g} m, allowed {lo[a]:.4g} .. {top:.4g} m); "
                           "reduce its travel or stop it earlier (stop_time)")
    own_bodies = {b: key for key, _, _, _, b in own}
    for k, m in enumerate(bodies.motions):
        if times[k] is None:
            continue
        ts, s = times[k]
        speed = float((np.sqrt((np.diff(s, axis=1) ** 2).sum(axis=0)) / np.diff(ts)).max()) if ts.size > 1 else 0.0
        key = "tank" if k == 0 else own_bodies.get(k)
        if speed * dt > d["method"]["courant_max"] * l0 * 1.0001 and key is not None:
            raise _err(p, "time.dt", f"{key} moves up to {speed * dt / l0:.3g} l0 per step, above method.courant_max "
                       f"= {d['method']['courant_max']:g}; use time.dt <= {d['method']['courant_max'] * l0 / speed:.3g} s")


def parse_value(text: str):
    """Parse an override value as TOML (numbers, booleans, lists, quoted strings); else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(raw: dict, assignment: str, path="--set"):
    """Apply ``section.key=value``, ``table.N.key=value`` or ``table=[{...}, ...]`` to a raw case
    dict, in place."""
    if "=" not in assignment:
        raise CaseError(f"{path}: '{assignment}' must look like section.key=value")
    dotted, text = assignment.split("=", 1)
    parts = dotted.strip().split(".")
    if len(parts) == 1 and parts[0] in TABLE_SCHEMA:  # a whole array of tables, e.g. pressure_probe=[{...}]
        raw[parts[0]] = parse_value(text.strip())
        return
    if len(parts) < 2:
        raise CaseError(f"{path}: [{dotted}] must name a section and a key, e.g. method.gamma=0.02")
    node = raw
    for part in parts[:-1]:
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise CaseError(f"{path}: [{dotted}] index {part} is not an existing entry")
            node = node[int(part)]
        else:
            node = node.setdefault(part, {})
    node[parts[-1]] = parse_value(text.strip())


def load_raw(path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise CaseError(f"{path}: no such case file")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise CaseError(f"{path}: [toml] syntax error: {e}") from None
    except UnicodeDecodeError:
        raise CaseError(f"{path}: [toml] not a UTF-8 text file") from None


def load_case(path, overrides=(), spacing: float | None = None) -> Case:
    """Read, override and validate a case file.

    ``spacing`` changes l0 and scales dt by the same factor (dt ∝ l0 keeps the Courant number
    |V| dt / l0 of the original case), unless an override sets time.dt; radii are in units of l0
    and follow.
    """
    raw = load_raw(path)
    for ov in overrides:
        apply_override(raw, ov, path=f"{path} (--set {ov})")
    if spacing is not None:
        if not (math.isfinite(spacing) and spacing > 0):
            raise CaseError(f"{path}: [--spacing] must be a finite number > 0, got {spacing}")
        old = raw.get("case", {}).get("spacing")
        dt_given = any(ov.split("=", 1)[0].strip() == "time.dt" for ov in overrides)  # --set time.dt=...: kept
        if (isinstance(old, (int, float)) and old > 0 and isinstance(raw.get("time", {}).get("dt"), (int, float))
                and not dt_given):
            raw["time"]["dt"] = raw["time"]["dt"] * spacing / old
        raw.setdefault("case", {})["spacing"] = spacing
    return validate(raw, path=str(path), overrides=list(overrides))


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def dumps_toml(data: dict) -> str:
    """Write a case dict (sections and arrays of tables of scalars/lists) as TOML."""
    lines = []
    for name, sec in data.items():
        if isinstance(sec, dict):
            if sec.get("enabled") is False:  # the geometry section not in use ([tank] or [bend])
                continue
            lines.append(f"[{name}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in sec.items() if v is not None and k != "enabled"]
            lines.append("")
    for name, sec in data.items():
        if isinstance(sec, list):
            for item in sec:
                lines.append(f"[[{name}]]")
                lines += [f"{k} = {_toml_value(v)}" for k, v in item.items() if v is not None]
                lines.append("")
    return "\n".join(lines)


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
