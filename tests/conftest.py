import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


@pytest.fixture
def cases_dir():
    return CASES


def write_case(tmp_path, text, name="case.toml"):
    p = Path(tmp_path) / name
    p.write_text(text)
    return p
