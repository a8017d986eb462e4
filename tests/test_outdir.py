"""--overwrite replaces only a folder that mpsflow wrote; never a user's files."""

import json
from pathlib import Path

import pytest

from mpsflow.cli import main
from mpsflow.outdir import MARKER


def _run(cases_dir, out, *extra):
    return main(["run", str(cases_dir / "hydrostatic_2d.toml"), "--out", str(out), "--steps", "0", "--no-progress",
                 *extra])


def test_new_folder_gets_the_marker_first(cases_dir, tmp_path):
    out = tmp_path / "new"
    assert _run(cases_dir, out) == 0
    rec = json.loads((out / MARKER).read_text())
    assert rec["kind"] == "run" and len(rec["id"]) == 32


def test_overwrite_replaces_an_mpsflow_folder(cases_dir, tmp_path):
    out = tmp_path / "again"
    assert _run(cases_dir, out) == 0
    first = json.loads((out / MARKER).read_text())["id"]
    (out / "vtk").mkdir(exist_ok=True)
    (out / "vtk" / "particles_00007.vtu").write_text("old frame")
    assert _run(cases_dir, out, "--overwrite") == 0
    assert json.loads((out / MARKER).read_text())["id"] != first
    assert not (out / "vtk" / "particles_00007.vtu").exists()


def test_overwrite_refuses_a_users_folder(cases_dir, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    assert _run(cases_dir, out, "--overwrite") == 3
    assert (out / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write it" in err[0] and str(out) in err[0]


def test_overwrite_refuses_a_user_file_added_to_a_run_folder(cases_dir, tmp_path, capsys):
    out = tmp_path / "run"
    assert _run(cases_dir, out) == 0
    (out / "notes.txt").write_text("mine")
    assert _run(cases_dir, out, "--overwrite") == 3
    assert (out / "notes.txt").read_text() == "mine" and (out / "summary.json").exists()
    assert "'notes.txt'" in capsys.readouterr().err


@pytest.mark.parametrize("where", ["cwd", "parent_of_cwd", "home", "repository"])
def test_overwrite_never_replaces_cwd_home_or_a_repository(cases_dir, tmp_path, monkeypatch, where):
    target = tmp_path / "t"
    target.mkdir()
    (target / MARKER).write_text("{}")  # even a folder that looks like mpsflow's
    (target / "summary.json").write_text("{}")
    if where == "cwd":
        monkeypatch.chdir(target)
        out = Path(".")
    elif where == "parent_of_cwd":
        (target / "sub").mkdir()
        monkeypatch.chdir(target / "sub")
        out = Path("..")
    elif where == "home":
        monkeypatch.setenv("HOME", str(target))
        out = target
    else:
        (target / ".git").mkdir()
        out = target
    before = sorted(p.name for p in target.iterdir())
    assert _run(cases_dir, out, "--overwrite") == 3
    assert sorted(p.name for p in target.iterdir()) == before


def test_validate_overwrite_of_the_working_directory_is_refused(tmp_path, monkeypatch):
    (tmp_path / "cases").symlink_to(Path(__file__).resolve().parents[1] / "cases")
    (tmp_path / "data.csv").write_text("1,2\n")
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "--quick", "--out", ".", "--overwrite", "--only", "hydrostatic_2d"]) == 3
    assert (tmp_path / "data.csv").exists() and not (tmp_path / "figures").exists()
