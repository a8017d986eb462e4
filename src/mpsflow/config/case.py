"""A validated case (:class:`Case`), its error's form and the queries on its data that other modules
share: a box's corners, the tank's floor, the highest water at rest; the case as TOML."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import CaseError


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
