"""The public Python API (docs/api.md): the page's examples run as written, and the API reads a
run back exactly as it was written (the same folder the CLI writes)."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

import mpsflow
from conftest import CASES, ROOT, TINY_CASE

PAGE = ROOT / "docs" / "api.md"
GUIDE = ROOT / "docs" / "guide.md"


def page_examples(page=PAGE) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


def test_the_api_pages_examples_run(tmp_path, monkeypatch, capsys):
    """Each ```python block of docs/api.md, in order, in one namespace per block, from a folder
    that holds the repository's cases/ (as a clone does)."""
    blocks = page_examples()
    assert len(blocks) == 3
    (tmp_path / "cases").symlink_to(CASES)
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, str(PAGE), "exec"), {})
    out = capsys.readouterr().out.splitlines()
    # first block: l0, the scaled dt, the default scheme; then the run's status, steps and fluid count
    l0, dt, scheme = out[0].split()
    assert float(l0) == 0.01 and float(dt) == pytest.approx(0.0002 * 2) and scheme == "loads"
    status, steps, fluid = out[1].split()
    assert status == "finished" and int(steps) == round(0.05 / 0.0004) and int(fluid) == 15 * 30
    # second block: the probe columns, the peak line, the last frame
    assert out[2] == str(["time", "p_right_wall", "h_back_wall"])
    assert out[3].startswith("the right wall's peak: ")
    assert out[4].split()[:3] == ["0.05", "(450,", "3)"]
    # third block: the did-you-mean line
    assert "[method.gama] unknown key (did you mean 'gamma'?)" in out[5]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The tiny still tank run by the CLI for 10 steps, frames every 5."""
    d = tmp_path_factory.mktemp("api")
    case = d / "tiny.toml"
    case.write_text(TINY_CASE + "\n")
    out = d / "run"
    p = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(case), "--out", str(out), "--steps", "10",
                        "--set", "time.output_interval=0.01", "--set", "time.probe_interval=0.004",
                        "--no-progress"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    return out


def test_open_run_reads_what_the_cli_wrote(tiny_run):
    run = mpsflow.open_run(tiny_run)
    summary = json.loads((tiny_run / "summary.json").read_text())
    assert run.summary == summary and summary["steps"] == 10
    assert run.case.data == mpsflow.load_case(tiny_run / "case.toml").data
    probes = run.probes
    rows = [ln.split(",") for ln in (tiny_run / "probes.csv").read_text().splitlines()]
    assert list(probes.columns) == rows[0] == ["time", "h_wall", "level"]
    np.testing.assert_array_equal(probes.to_numpy(), np.array(rows[1:], dtype=float))
    assert [f.time for f in run.frames] == pytest.approx([0.0, 0.01, 0.02])
    arrays = run.frames[-1].read()
    assert arrays["Points"].shape == (summary["particles"]["total"], 3)
    assert int((arrays["type"] == 0).sum()) == summary["particles"]["fluid"]


def test_set_as_a_dict_or_as_strings_is_the_same_case():
    a = mpsflow.load_case(CASES / "dambreak_2d.toml", set={"method.gamma": 0.005, "case.name": "x",
                                                           "method.collision": False})
    b = mpsflow.load_case(CASES / "dambreak_2d.toml", set=["method.gamma=0.005", 'case.name="x"',
                                                           "method.collision=false"])
    assert a.data == b.data and a.method["gamma"] == 0.005 and a.case["name"] == "x"
    assert a.method["collision"] is False


def test_bad_input_raises_the_clis_one_line(tmp_path):
    with pytest.raises(mpsflow.CaseError, match=r"not a run folder"):
        mpsflow.open_run(tmp_path)
    case = mpsflow.load_case(CASES / "dambreak_2d.toml")
    with pytest.raises(mpsflow.CaseError, match=r"\[set, spacing\]"):
        mpsflow.run(case, tmp_path / "r", steps=1, spacing=0.01)
    with pytest.raises(mpsflow.CaseError, match=r"\[threads\]"):
        mpsflow.run(case, tmp_path / "r", steps=1, threads=10_000)
    with pytest.raises(mpsflow.CaseError, match=r"\[steps\]"):
        mpsflow.run(case, tmp_path / "r", steps=-1)
    with pytest.raises(mpsflow.CaseError, match=r"\[end_time\]"):
        mpsflow.run(case, tmp_path / "r", end_time=-1.0)
    assert not (tmp_path / "r").exists()


def test_the_user_guides_python_example_runs(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    (blocks,) = page_examples(GUIDE)
    (tmp_path / "cases").symlink_to(CASES)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(blocks, str(GUIDE), "exec"), namespace)
    run = namespace["run"]
    assert run.summary["status"] == "finished" and len(run.probes) > 5
