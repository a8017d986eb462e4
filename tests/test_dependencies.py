"""The declared dependencies are enough: the shipped code paths run with every other installed
distribution refused (tests/helpers/clean_imports.py), as in a fresh environment."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_paths_need_only_the_declared_dependencies(tmp_path):
    """Every shipped case (one step, coarse), an open-top tank mesh, OBJ / PLY / OFF solids and the
    figures run with the modules of undeclared distributions refused. Without ``networkx`` in
    pyproject.toml this fails at trimesh's hole filling, even where networkx is installed."""
    p = subprocess.run([sys.executable, str(ROOT / "tests" / "helpers" / "clean_imports.py"),
                        str(ROOT / "pyproject.toml"), str(tmp_path)],
                       capture_output=True, text=True, timeout=900)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith(("ok:", "FAILED:"))]
    assert p.returncode == 0, "\n".join(lines) + "\n" + p.stderr[-3000:]
    shipped = [c for c in (ROOT / "cases").rglob("*.toml") if "[case]" in c.read_text()]
    assert sum(ln.startswith("ok:") for ln in lines) == len(shipped) + 3  # each case, the meshes, two plots
