"""The declared dependencies are enough: the shipped code paths run with every other installed
distribution refused (tests/helpers/clean_imports.py), as in a fresh environment."""

import os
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


def _setuptools_config() -> dict:
    import tomllib

    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_the_wheel_names_every_package_and_every_shipped_case():
    """pyproject.toml lists the packages by hand (the cases are mapped in from the root): the list
    must name every package under src/, and the cases' globs every file of cases/."""
    import fnmatch

    cfg = _setuptools_config()
    found = {".".join(p.parent.relative_to(ROOT / "src").parts) for p in (ROOT / "src").rglob("__init__.py")}
    assert set(cfg["packages"]) == found | {"mpsflow.cases"}
    assert cfg["package-dir"]["mpsflow.cases"] == "cases"
    globs = cfg["package-data"]["mpsflow.cases"]
    files = [p.relative_to(ROOT / "cases").as_posix() for p in (ROOT / "cases").rglob("*") if p.is_file()]
    assert files and [f for f in files if not any(fnmatch.fnmatchcase(f, g) and f.count("/") == g.count("/")
                                                   for g in globs)] == []


def test_validate_runs_outside_a_checkout_as_installed(tmp_path):
    """The package laid out as the wheel installs it (mpsflow/ with its cases/ inside), run from a
    folder that is not a checkout: `validate` finds its own cases, and a bad --set key is named
    as a bad key (it was reported as missing case files)."""
    import shutil

    site = tmp_path / "site"
    shutil.copytree(ROOT / "src" / "mpsflow", site / "mpsflow", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "cases", site / "mpsflow" / "cases")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    probe = subprocess.run([sys.executable, "-c", "from mpsflow.validation.suite import _cases_dir; print(_cases_dir())"],
                           cwd=work, env=env, capture_output=True, text=True)
    assert probe.returncode == 0 and probe.stdout.strip() == str(site / "mpsflow" / "cases"), probe.stderr
    bad = subprocess.run([sys.executable, "-m", "mpsflow.cli", "validate", "--only", "ritter", "--set",
                          "method.gama=0.005", "--out", "r"], cwd=work, env=env, capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "[method.gama] unknown key" in bad.stderr, bad.stderr
    assert not (work / "r").exists()
