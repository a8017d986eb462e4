"""The pressure models, each defined once (docs/method.md §7): the registry.

A *model* is one choice of a ``method`` key (a gradient, a divergence, a source, a Laplacian, a
surface condition, a wall row, a start, a shift); a *stabiliser* is a ``method`` key whose value
switches a term on. Each entry gives its docs/method.md equation, its tier, the code the kernels
dispatch on, what it needs (wall normals, the corrective matrix, another key) and what it cannot
run with. The case file's choices, help and tiers (:mod:`mpsflow.config`), the kernels' codes
(:class:`mpsflow.timestep.Parameters`, :mod:`mpsflow.operators`), the consistency checks and the
model table of docs/case-format.md all come from here.

A model's code is never renumbered or reused (the kernels' compiled cache holds it); a model that
leaves the product leaves its number unused.
"""

from __future__ import annotations

from dataclasses import dataclass

WALL_NORMALS = "wall normals"  # the wall particles' unit normals (docs/method.md eqs. 46, 47)
CORRECTIVE_MATRIX = "corrective matrix"  # eq. (44)'s matrix at each fluid particle


@dataclass(frozen=True)
class Model:
    """One choice of a ``method`` key."""

    key: str  # the method key it is a choice of
    name: str  # the choice, as the case file writes it
    code: int  # what the kernels dispatch on
    equation: str  # its docs/method.md equation(s), or "" where it has none of its own
    summary: str  # what it is, one clause of the key's help
    status: str = "option"  # recommended / option / diagnostic (docs/case-format.md)
    needs: tuple = ()  # WALL_NORMALS, CORRECTIVE_MATRIX
    excludes: tuple = ()  # (dotted key, value, the error: why, and the fix) it cannot run with


@dataclass(frozen=True)
class Stabiliser:
    """A ``method`` key that switches a term on when true or > 0."""

    key: str
    equation: str
    summary: str
    params: tuple = ()  # the method keys its term reads
    requires: tuple = ()  # (method key that must be on, why)
    excludes: tuple = ()  # (method key that must be off, why)


#: Codes of models that left the product, never to be given again (docs/method.md keeps their
#: sections; the branch tried/corrected-divergences their kernels).
RETIRED = {"divergence": (1, 3, 4)}

#: The keys whose choices are models, each with the start of its help (the choices follow).
KEYS = {
    "pressure_gradient": "gradient model (default: the scheme's)",
    "free_surface": "where the PPE puts P = 0 (docs/method.md §3-4)",
    "divergence": "velocity divergence of the PPE source (docs/method.md eq. 13; default: the scheme's)",
    "source": "the PPE source (default: the scheme's)",
    "laplacian": "the PPE matrix's Laplacian (default: the scheme's)",
    "shifting": "particle shifting after each step (default: the scheme's)",
    "initial_pressure": "the pressure at t = 0 (docs/method.md, 'The pressure at t = 0')",
    "dry_walls": "a wall particle's PPE row and its surface (dry) wall neighbours (docs/method.md eq. 54)",
}

_CLOSE_PACKED_START = ("'projected' makes the start consistent with the gradient (5), which on the close-packed "
                       "lattice leaves still water far from hydrostatic (docs/method.md, 'The pressure at t = 0'): "
                       "use case.fluid_lattice = 'square' or method.initial_pressure = 'ppe'")

MODELS = (
    # the pressure gradient (docs/method.md eq. 14's <grad P>)
    Model("pressure_gradient", "symmetric", 0, "eq. 5", "P_j + P_i, docs/method.md eq. 5", "recommended"),
    Model("pressure_gradient", "minimum", 1, "", "P_j - P_min, Koshizuka & Oka"),
    Model("pressure_gradient", "corrected", 2, "eq. 34", "P_j - P_i with the corrective matrix, eq. 34",
          "diagnostic", needs=(CORRECTIVE_MATRIX,)),
    Model("pressure_gradient", "difference", 3, "eq. 39", "P_j - P_i, eq. 39, with method.dynamic_stabilisation"),
    # where P = 0
    Model("free_surface", "particles", 0, "", "on the free-surface particles, the paper's", "recommended"),
    Model("free_surface", "mirror", 1, "", "half a spacing beyond them: their pressure is solved, their missing "
          "neighbours mirrored at -P"),
    # the PPE source's divergence (codes 1, 3, 4 left the product)
    Model("divergence", "paper", 0, "eq. 16", "eq. 16", "recommended"),
    Model("divergence", "hs", 2, "eq. 31", "eq. 31, Khayyer & Gotoh 2009"),
    Model("divergence", "wall_normal", 5, "eq. 48", "eq. 48: a fluid-solid pair's relative velocity along the "
          "wall's normal", needs=(WALL_NORMALS,)),
    Model("divergence", "wall_normal_corrected", 6, "eq. 49", "eq. 49: eq. 44 at the fluid with eq. 48's normals, "
          "eq. 48 at the walls", "recommended", needs=(WALL_NORMALS, CORRECTIVE_MATRIX)),
    # the PPE source
    Model("source", "mixed", 0, "eq. 13", "docs/method.md eq. 13", "recommended"),
    Model("source", "ecs", 1, "eq. 32", "eq. 32, Khayyer & Gotoh 2011's error compensation; gamma unused"),
    Model("source", "mixed_bulk", 2, "eq. 45", "eq. 45: the density term only away from walls", "diagnostic"),
    Model("source", "mixed_bulk_surface", 3, "eq. 50", "eq. 50: eq. 45 with the density term kept beside the "
          "free surface"),
    # the PPE matrix
    Model("laplacian", "paper", 0, "eq. 6", "docs/method.md eq. 6", "recommended"),
    Model("laplacian", "hl", 1, "eq. 33", "eq. 33, Khayyer & Gotoh 2010's higher-order one; viscosity keeps eq. 6"),
    # the shift after the correction
    Model("shifting", "none", 0, "", "", "recommended"),
    Model("shifting", "fickian", 1, "eqs. 37, 38", "docs/method.md eqs. 37, 38: away from crowding; at the "
          "surface along it"),
    # the pressure at t = 0
    Model("initial_pressure", "ppe", 0, "", "the first step's PPE with its divergence source alone", "recommended"),
    Model("initial_pressure", "projected", 1, "eq. 53", "that corrected in passes, eq. 53, until the step's "
          "gradient leaves no divergence; for method.sound_speed; not with case.fluid_lattice = 'close_packed'",
          excludes=(("case.fluid_lattice", "close_packed", _CLOSE_PACKED_START),)),
    # a wall particle's row
    Model("dry_walls", "grounded", 0, "", "P = 0 in its Laplacian, the paper's", "recommended"),
    Model("dry_walls", "insulated", 1, "eq. 54", "left out of wall rows"),
)

STABILISERS = (
    Stabiliser("dynamic_stabilisation", "eq. 40", "fluid pairs closer than ds_distance are parted after the "
               "pressure correction", params=("ds_distance",)),
    Stabiliser("repulsion_memory", "eq. 41", "the remembered pressure in the symmetric gradient's P_i term"),
    Stabiliser("sound_speed", "eqs. 51, 55", "the PPE's compressibility term of an artificial sound speed"),
    Stabiliser("bulk_viscosity", "eqs. 52, 55", "the bulk viscosity that damps the artificial sound",
               requires=(("sound_speed", "damps the artificial sound"),),
               excludes=(("repulsion_memory", "both keep the remembered pressure"),)),
)


def choices(key: str) -> tuple:
    """The choices of a model key, in the registry's order."""
    return tuple(m.name for m in MODELS if m.key == key)


def model(key: str, name: str) -> Model:
    for m in MODELS:
        if m.key == key and m.name == name:
            return m
    raise KeyError(f"method.{key} has no model {name!r}")


def code(key: str, name: str) -> int:
    """The kernels' code of a model."""
    return model(key, name).code


def help_text(key: str) -> str:
    """A model key's help: its start, then each choice with what it is."""
    parts = [f"'{m.name}' ({m.summary})" if m.summary else f"'{m.name}'" for m in MODELS if m.key == key]
    listed = ", ".join(parts[:-1]) + " or " + parts[-1] if len(parts) > 1 else parts[0]
    return f"{KEYS[key]}: {listed}"


def choice_status() -> dict:
    """{"method.<key>": {choice: tier}} of every model not an 'option' (config.CHOICE_STATUS)."""
    out: dict = {}
    for m in MODELS:
        if m.status != "option":
            out.setdefault(f"method.{m.key}", {})[m.name] = m.status
    return out


def chosen(method: dict) -> list[Model]:
    """The models a case's method section runs."""
    return [model(key, method[key]) for key in KEYS]


def needs(method: dict, what: str) -> bool:
    """Whether the models a case runs need ``what`` (:data:`WALL_NORMALS`, :data:`CORRECTIVE_MATRIX`)."""
    return any(what in m.needs for m in chosen(method))


def conflicts(data: dict) -> list[tuple[str, str]]:
    """(dotted key, reason) of every model or stabiliser in a case that cannot run as given."""
    method, out = data["method"], []
    for m in chosen(method):
        for dotted, value, message in m.excludes:
            section, k = dotted.split(".")
            if data[section][k] == value:
                out.append((f"method.{m.key}", message))
    on = {s.key for s in STABILISERS if method[s.key]}
    for s in STABILISERS:
        if s.key not in on:
            continue
        for other, why in s.requires:
            if other not in on:
                out.append((f"method.{s.key}", f"{why}: set method.{other} > 0 too, or remove method.{s.key}"))
        for other, why in s.excludes:
            if other in on:
                out.append((f"method.{s.key}", f"cannot be combined with method.{other} ({why}): set one of them "
                            "to 0"))
    return out


def table() -> str:
    """The registry as a Markdown table (docs/case-format.md)."""
    rows = ["| key | model | equation | tier | needs | not with |", "|---|---|---|---|---|---|"]
    for m in MODELS:
        excl = "; ".join(f"{d} = '{v}'" for d, v, _ in m.excludes)
        rows.append(f"| `method.{m.key}` | `{m.name}` | {m.equation or '—'} | {m.status} | "
                    f"{', '.join(m.needs) or '—'} | {excl or '—'} |")
    for s in STABILISERS:
        need = ", ".join(f"`method.{k}`" for k, _ in s.requires)
        excl = ", ".join(f"`method.{k}`" for k, _ in s.excludes)
        rows.append(f"| `method.{s.key}` | (on when set) | {s.equation} | — | {need or '—'} | {excl or '—'} |")
    return "\n".join(rows)
