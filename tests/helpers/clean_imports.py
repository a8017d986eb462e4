"""Run the shipped code paths as if only the declared dependencies were installed.

    python tests/helpers/clean_imports.py PYPROJECT WORKDIR

The allowed distributions are the closure of ``[project] dependencies`` in PYPROJECT (each
requirement's own requirements, extras left out) and mpsflow itself. An import finder placed first
on ``sys.meta_path`` refuses every other top-level module that an installed distribution provides,
with the ModuleNotFoundError a clean environment would raise, so optional imports (trimesh's
``try: import networkx``) take their fallbacks and a needed one fails as it would for a user.

Then it runs, in WORKDIR: one step of every shipped case at a coarse spacing (its geometry: boxes,
the bend, the meshes), a tank mesh open at its top (closed with trimesh's hole filling), a solid
given as an OBJ, PLY and OFF file, and ``mpsflow plot`` of a 2D and a 3D run. Prints one line per
refused module (an optional import that a clean environment does not satisfy) and exits 1 on the
first failure.
"""

from __future__ import annotations

import importlib.abc
import importlib.metadata as md
import re
import sys
import tomllib
import traceback
from pathlib import Path


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_names(reqs) -> list[str]:
    """Names of the requirements that apply without an extra (markers otherwise ignored: a
    superset is the conservative side)."""
    out = []
    for r in reqs or []:
        if re.search(r"extra\s*==", r):
            continue
        m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", r)
        if m:
            out.append(_norm(m.group(1)))
    return out


def declared_closure(pyproject: Path) -> set[str]:
    """The distributions that installing the project brings: its dependencies and theirs."""
    project = tomllib.loads(pyproject.read_text())["project"]
    todo, seen = _requirement_names(project["dependencies"]), {_norm(project["name"])}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            todo.extend(_requirement_names(md.requires(name)))
        except md.PackageNotFoundError:  # a marker keeps it out of this Python
            pass
    return seen


class Refuser(importlib.abc.MetaPathFinder):
    """Refuses top-level modules of installed distributions outside ``allowed``."""

    def __init__(self, allowed: set[str]):
        self.allowed = allowed
        self.owners = {k: {_norm(d) for d in v} for k, v in md.packages_distributions().items()}
        self.refused: list[str] = []

    def find_spec(self, fullname, path=None, target=None):
        if "." in fullname or fullname in sys.stdlib_module_names:
            return None
        owners = self.owners.get(fullname)
        if not owners or owners & self.allowed:  # not from a distribution, or a declared one
            return None
        if fullname not in self.refused:
            self.refused.append(fullname)
        raise ModuleNotFoundError(f"No module named {fullname!r} (not a declared dependency)", name=fullname)


def _shipped_cases(root: Path):
    for path in sorted((root / "cases").rglob("*.toml")):
        if "[case]" in path.read_text():
            yield path


def _paths(root: Path, work: Path):
    """Yield (label, callable) pairs: the code paths a user of the shipped product reaches."""
    import numpy as np

    from mpsflow.cli import main

    def run(case, out, *extra):
        rc = main(["run", str(case), "--out", str(out), "--steps", "1", "--no-progress", "--threads", "1", *extra])
        if rc != 0:
            raise RuntimeError(f"mpsflow run {case} exited {rc}")

    for case in _shipped_cases(root):
        spacing = tomllib.loads(case.read_text())["case"]["spacing"]
        out = work / f"{case.parent.name}_{case.stem}"
        yield f"run {case.relative_to(root)}", lambda c=case, o=out, s=spacing: run(c, o, "--spacing", str(4 * s))

    def meshes():
        import trimesh

        box = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.4, 0.2, 0.2]])
        top = np.all(np.isclose(box.vertices[box.faces][:, :, 2], 0.2), axis=1)
        box.update_faces(~top)
        box.export(work / "open_tank.stl")
        pier = trimesh.creation.cylinder(radius=0.03, height=0.3)
        solids = ""
        for i, ext in enumerate(("obj", "ply", "off")):
            pier.export(work / f"pier.{ext}")
            solids += f'[[solid]]\nmesh = "pier.{ext}"\ntranslate = [{0.12 + 0.08 * i}, 0.1, 0.15]\n'
        (work / "open_tank.toml").write_text(
            "[case]\ndimension = 3\nspacing = 0.02\n[time]\ndt = 0.002\nend_time = 0.1\n"
            '[tank]\nmesh = "open_tank.stl"\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.1, 0.2, 0.1]\n' + solids)
        run(work / "open_tank.toml", work / "open_tank")

    yield "a tank mesh open at its top, solids from OBJ / PLY / OFF", meshes

    def plot(name):
        if main(["plot", str(work / name)]) != 0:
            raise RuntimeError(f"mpsflow plot {name} failed")

    yield "plot a 2D mesh run", lambda: plot("cases_slope_dambreak_2d")
    yield "plot a 3D run", lambda: plot("bend_h058")


def main() -> int:
    pyproject, work = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
    refuser = Refuser(declared_closure(pyproject))
    sys.meta_path.insert(0, refuser)
    import matplotlib

    matplotlib.use("Agg")
    for label, path in _paths(pyproject.parent, work):
        try:
            path()
        except BaseException as e:  # SystemExit from the CLI included
            traceback.print_exc()
            print(f"FAILED: {label}: {type(e).__name__}: {e}", flush=True)
            return 1
        print(f"ok: {label}", flush=True)
    for name in refuser.refused:
        print(f"refused (optional, not declared): {name}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
