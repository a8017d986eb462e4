"""Whatever a user types: no traceback, exit 0/2/3/4, and nothing written on exit 2.

Hypothesis draws `mpsflow run` flag combinations and small mutations of a small case file; each
example runs in-process (an exception escaping ``main`` is a traceback) on the 2D still tank of
conftest.TINY_CASE (about 150 particles).
"""

import io
import contextlib

import numba
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpsflow.cli import main

from conftest import TINY_CASE

# the tiny still tank to t = 0.02 s (10 steps): each example's run is short, every path still taken
CASE = TINY_CASE.replace("end_time = 1.0", "end_time = 0.02")


# (search, replacement) pairs a user might get wrong; None keeps the case as it is
MUTATIONS = [
    None,
    ("dimension = 2", "dimension = 4"),
    ("dimension = 2", 'dimension = "2"'),
    ("spacing = 0.02", "spacing = -0.02"),
    ("spacing = 0.02", "spacing = 0"),
    ("spacing = 0.02", "spacing = 1e-5"),  # far more particles than memory allows
    ("dt = 0.002", "dt = 0.5"),
    ("dt = 0.002", "dt = nan"),
    ("end_time = 0.02", "end_time = -1"),
    ("inner_max = [0.3, 0.3]", "inner_max = [0.3]"),
    ("inner_max = [0.3, 0.3]", "inner_max = [0.01, 0.3]"),
    ("max = [0.2, 0.12]", "max = [0.5, 0.12]"),
    ("max = [0.2, 0.12]", "max = [0.0, 0.12]"),
    ("[[fluid]]", "[fluid]"),
    ("position = [0.3, 0.02]", "position = [9.0, 0.02]"),
    ("[time]", "[time]\nbogus = 1"),
    ("[[pressure_probe]]", "[method]\nsolver = \"lu\"\n[[pressure_probe]]"),
    ("[[pressure_probe]]", "[method]\ngamma = 3.0\n[[pressure_probe]]"),
    ("[case]", "[case\n"),
]

FLAGS = st.fixed_dictionaries({}, optional={
    "--steps": st.sampled_from(["-1", "0", "1", "3"]),
    "--end-time": st.sampled_from(["-1", "0", "nan", "inf", "0.004"]),
    "--threads": st.sampled_from(["-1", "0", "1", "2", "64"]),
    "--device": st.sampled_from(["cpu", "cuda", "auto"]),
    "--precision": st.sampled_from(["float64", "float32"]),
    "--spacing": st.sampled_from(["0.025", "0", "-0.02", "nan", "inf"]),
    "--output-interval": st.sampled_from(["0.002", "0", "-1", "nan"]),
    "--set": st.sampled_from(["method.gamma=0.02", "method.gamma=x", "nosuch.key=1", "time.dt", "fluid.5.min=[0,0]",
                              "method.max_iterations=0"]),
})


def _call(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse: a usage error, exit 2 with its usage line
            rc = e.code
    return rc, err.getvalue()


@pytest.fixture(autouse=True)
def _restore_threads():
    n = numba.get_num_threads()
    yield
    numba.set_num_threads(n)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutation=st.sampled_from(MUTATIONS), flags=FLAGS, overwrite=st.booleans(), resume=st.booleans())
def test_run_never_shows_a_traceback(tmp_path_factory, mutation, flags, overwrite, resume):
    root = tmp_path_factory.mktemp("prop")
    text = CASE if mutation is None else CASE.replace(*mutation)
    assert mutation is None or text != CASE  # the mutation took effect
    case = root / "case.toml"
    case.write_text(text)
    out = root / "out"
    if resume:
        argv = ["run", "--resume", str(out), "--no-progress"]
        if overwrite:  # something to resume: a short good run first
            assert _call(["run", str(case if mutation is None else _good(root)), "--out", str(out), "--steps", "1",
                          "--no-progress"])[0] == 0
    else:
        argv = ["run", str(case), "--out", str(out), "--no-progress"] + (["--overwrite"] if overwrite else [])
    for flag, value in flags.items():
        argv += [flag, value]
    before = _listing(out)
    rc, err = _call(argv)
    assert "Traceback" not in err
    assert rc in (0, 2, 3, 4), (argv, err)
    if rc == 2:
        assert _listing(out) == before, (argv, err)
        assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err


def _good(root):
    path = root / "good.toml"
    path.write_text(CASE)
    return path


def _listing(folder):
    if not folder.exists():
        return None
    return sorted((str(p.relative_to(folder)), p.stat().st_size) for p in folder.rglob("*"))


@pytest.mark.parametrize("argv", [
    ["--threads", "0"], ["--threads", "64"], ["--precision", "float32"], ["--precision", "float32", "--device", "cpu"],
    ["--device", "cuda"], ["--device", "auto", "--precision", "float32"], ["--end-time", "inf"],
])
def test_named_user_errors_are_one_line_exit_2(tmp_path, capsys, argv):
    """The inputs the review tried, each named: one line, exit 2, nothing written."""
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    out = tmp_path / "out"
    limit = [] if "--end-time" in argv else ["--steps", "1"]
    assert main(["run", str(case), "--out", str(out), "--no-progress", *limit, *argv]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: ") and not out.exists()


def test_resume_names_the_flag_it_does_not_take(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--steps", "1", "--no-progress"]) == 0
    assert main(["run", "--resume", str(out), "--output-interval", "0.1"]) == 2
    assert "[--output-interval]" in capsys.readouterr().err
