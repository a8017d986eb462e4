from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"

# A 2D still tank of about 150 particles for CLI tests (a probe of each kind, names that do not
# tell the kind)
TINY_CASE = """
[case]
dimension = 2
spacing = 0.02
[time]
dt = 0.002
end_time = 1.0
[tank]
inner_min = [0.0, 0.0]
inner_max = [0.3, 0.3]
[[fluid]]
min = [0.0, 0.0]
max = [0.2, 0.12]
[[pressure_probe]]
name = "h_wall"
position = [0.3, 0.02]
[[level_gauge]]
name = "level"
position = [0.1]
"""


@pytest.fixture
def cases_dir():
    return CASES
