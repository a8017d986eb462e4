"""Reading a case: the TOML file, ``--set`` overrides and ``--spacing``, each key coerced and checked
against the schema, the defaults that follow other keys filled, then the consistency checks."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

from ..errors import CaseError
from .case import Case, _err, fluid_top
from .checks import check_consistency
from .schema import REQUIRED, REQUIRED_TABLES, SCHEMA, SCHEMES, SOUND, TABLE_SCHEMA, Key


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
    check_consistency(case)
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
    from .. import meshes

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
