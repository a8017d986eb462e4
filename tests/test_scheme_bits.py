"""The answers stay as they were: every shipped case's particles at t = 0, and 50 steps of a small
2D and 3D dam break under every scheme and every other model choice, against the digests in
tests/data/scheme_bits.json (tests/helpers/scheme_bits.py writes them; a change to the answers on
purpose rewrites them in the same commit, and says so).

Bitwise on the machine that wrote them, at one thread; on another machine (another CPU, Python,
NumPy or Numba) the stored sums of |r|, |V| and |P| to a relative 1e-6."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))
import scheme_bits  # noqa: E402

STORED = json.loads(scheme_bits.STORE.read_text())
NAMES = [name for name, _ in scheme_bits.runs()]


def test_every_run_has_a_stored_digest():
    assert sorted(NAMES) == sorted(STORED["digests"]), "rewrite tests/data/scheme_bits.json (see its helper)"


@pytest.fixture(scope="module")
def computed():
    return scheme_bits.compute()


@pytest.mark.parametrize("name", NAMES)
def test_answers_unchanged(name, computed):
    want, got = STORED["digests"][name], computed[name]
    assert got["n"] == want["n"]
    if STORED["machine"] == scheme_bits.machine():
        assert got["digest"] == want["digest"], f"{name}: the answers changed bitwise"
    else:
        np.testing.assert_allclose(got["sums"], want["sums"], rtol=1e-6, atol=1e-9)
