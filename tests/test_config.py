"""Case files: defaults, overrides, and clear errors for bad input (file, key, reason)."""

import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpsflow.config import CaseError, load_case, validate
from mpsflow.geometry import build_particles

GOOD = """
[case]
dimension = 2
spacing = 0.01
[time]
dt = 0.001
end_time = 0.1
[tank]
inner_min = [0.0, 0.0]
inner_max = [0.3, 0.3]
[[fluid]]
min = [0.0, 0.0]
max = [0.1, 0.1]
"""


def _case(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_shipped_cases_load(cases_dir):
    for path in sorted(cases_dir.glob("*.toml")):
        case = load_case(path)
        assert case.dim in (2, 3)


def test_defaults_filled(tmp_path):
    case = load_case(_case(tmp_path, GOOD))
    assert case.method["re_number_density"] == 2.1
    assert case.method["re_laplacian"] == 3.1  # 2D default
    assert case.method["tolerance"] <= 1e-7
    assert case.physics["gravity"] == [0.0, -9.81]
    assert case.walls == {"wall_layers": 1, "dummy_layers": 2}


def test_override_and_spacing_scale_dt(tmp_path):
    case = load_case(_case(tmp_path, GOOD), overrides=["method.gamma=0.03", "case.name=\"x\""], spacing=0.005)
    assert case.method["gamma"] == 0.03 and case.case["name"] == "x"
    assert case.l0 == 0.005 and case.time["dt"] == pytest.approx(0.0005)


BAD = [
    ("[case\ndimension = 2", "toml"),
    (GOOD + "\n[method]\ngama = 0.1\n", "method.gama"),
    (GOOD.replace("spacing = 0.01", "spacing = -0.01"), "case.spacing"),
    (GOOD.replace("spacing = 0.01", "spacing = 0"), "case.spacing"),
    (GOOD.replace("spacing = 0.01", 'spacing = "fine"'), "case.spacing"),
    (GOOD.replace("dimension = 2", "dimension = 4"), "case.dimension"),
    (GOOD.replace("max = [0.1, 0.1]", "max = [0.5, 0.1]"), "fluid[0]"),
    (GOOD.replace("max = [0.1, 0.1]", "max = [0.1]"), "fluid[0].max"),
    (GOOD.replace("dt = 0.001", "dt = 0.5"), "time.dt"),
    (GOOD.replace("[[fluid]]\nmin = [0.0, 0.0]\nmax = [0.1, 0.1]", ""), "fluid"),
    (GOOD + "\n[[obstacle]]\nmin = [0.0, 0.0]\nmax = [0.05, 0.05]\n", "fluid[0]"),
    (GOOD + "\n[[pressure_probe]]\nname = \"p\"\nposition = [5.0, 0.0]\n", "pressure_probe[0].position"),
    (GOOD + "\n[[level_gauge]]\nname = \"h\"\nposition = [0.1, 0.2]\n", "level_gauge[0].position"),
    (GOOD.replace("[time]", "[time]\nend_time_s = 1"), "time.end_time_s"),
    (GOOD + "\n[method]\nsurface_low = 0.99\n", "method.surface_low"),
    (GOOD + "\n[method]\ncollision = 1\n", "method.collision"),
    (GOOD + "\n[walls]\nwall_layers = -1\n", "walls.wall_layers"),
    (GOOD + "\n[fluids]\n", "fluids"),
]


@pytest.mark.parametrize("text,key", BAD)
def test_bad_case_names_file_and_key(tmp_path, text, key):
    assert text != GOOD  # the mutation took effect
    path = _case(tmp_path, text)
    with pytest.raises(CaseError) as e:
        load_case(path)
    msg = str(e.value)
    assert str(path) in msg and f"[{key}" in msg


def test_particle_count_beyond_memory(tmp_path):
    big = GOOD.replace("inner_max = [0.3, 0.3]", "inner_max = [300.0, 300.0]")
    assert big != GOOD
    case = load_case(_case(tmp_path, big))  # a lattice of 9e8 points at l0 = 1 cm
    with pytest.raises(CaseError, match="memory"):
        build_particles(case)


def test_cli_bad_case_exit_2_and_writes_nothing(tmp_path):
    path = _case(tmp_path, GOOD.replace("spacing = 0.01", "spacing = -1"))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "mpsflow.cli", "run", str(path), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "case.spacing" in r.stderr and str(path) in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


@settings(max_examples=60, deadline=None)
@given(st.dictionaries(st.sampled_from(["gamma", "tolerance", "surface_low", "re_laplacian", "max_iterations",
                                        "collision", "solver", "bogus"]),
                       st.one_of(st.floats(allow_nan=True), st.integers(-5, 10**6), st.booleans(),
                                 st.text(max_size=5)), max_size=4))
def test_loader_never_crashes_on_random_method_values(d):
    """Any value either validates or raises CaseError — never another exception."""
    raw = {"case": {"dimension": 2, "spacing": 0.01}, "time": {"dt": 0.001, "end_time": 0.1},
           "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.3, 0.3]},
           "fluid": [{"min": [0.0, 0.0], "max": [0.1, 0.1]}], "method": d}
    try:
        case = validate(raw)
    except CaseError as e:
        assert "[" in str(e)
    else:
        assert 0 <= case.method["gamma"] <= 1


def test_case_format_doc_is_the_schema():
    """docs/case-format.md is generated from the schema and the model registry: it must list every
    key with its default and every pressure model (python tools/case_format.py)."""
    from pathlib import Path

    from mpsflow.config import describe_schema
    from mpsflow.models import table

    doc = (Path(__file__).resolve().parents[1] / "docs" / "case-format.md").read_text()
    assert describe_schema() in doc
    assert table() in doc


def test_numba_cache_is_keyed_on_every_source_file(tmp_path):
    """Numba keys a kernel's cache on the kernel's own file only; mpsflow puts the cache in a
    folder named after a hash of all its sources, so an operator changed in another file (inlined
    with register_jitable) cannot reuse stale machine code after an upgrade."""
    import shutil
    from pathlib import Path

    import numba.core.config

    import mpsflow

    src = Path(mpsflow.__file__).parent
    assert numba.core.config.CACHE_DIR.endswith(mpsflow.source_digest())
    copy = tmp_path / "mpsflow"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert mpsflow.source_digest(copy) == mpsflow.source_digest()
    with open(copy / "operators.py", "a") as f:
        f.write("# changed\n")
    assert mpsflow.source_digest(copy) != mpsflow.source_digest()


def test_every_tier_names_a_key_and_a_choice_that_exist():
    """config.STATUS and CHOICE_STATUS (the tiers of docs/case-format.md) name only keys and
    choices of the schema, and only the three tiers."""
    from mpsflow.config import CHOICE_STATUS, SCHEMA, STATUS

    tiers = {"recommended", "option", "diagnostic"}
    for dotted, tier in STATUS.items():
        section, key = dotted.split(".")
        assert key in SCHEMA[section] and tier in tiers, dotted
    for dotted, by_choice in CHOICE_STATUS.items():
        section, key = dotted.split(".")
        assert set(by_choice) <= set(SCHEMA[section][key].choices) and set(by_choice.values()) <= tiers, dotted
