"""The neighbour search (src/mpsflow/neighbours.py, backend_cpu.neighbour_list) against a k-d tree."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mpsflow import backend_cpu as k
from mpsflow.config import load_case
from mpsflow.particles import DUMMY, GHOST
from mpsflow.runner import make_simulation
from conftest import CASES


@pytest.fixture(scope="module", params=[2, 3])
def moved(request):
    """A dam break after 30 steps: particles off the lattice and out of cell order."""
    case = (load_case(CASES / "dambreak_2d.toml") if request.param == 2 else
            load_case(CASES / "dambreak_3d.toml", spacing=0.03))
    sim = make_simulation(case)
    for _ in range(30):
        sim.step()
    return sim


def _rows(nbr, base, count):
    return [nbr[base[i]:base[i] + count[i]] for i in range(base.shape[0])]


def test_neighbour_list_equals_a_kd_tree_search(moved):
    s, pm = moved.state, moved.params
    pos, ptype = s.p.pos, s.p.ptype
    nbr, base, count, *_ = k.neighbour_list(pos, ptype, s.grid, pm.search_radius)
    tree = cKDTree(pos.T)
    expected = tree.query_ball_point(pos.T, pm.search_radius * (1 - 1e-12))
    rows = _rows(nbr, base, count)
    checked = 0
    for i in range(ptype.shape[0]):
        if ptype[i] in (DUMMY, GHOST):
            assert count[i] == 0  # dummies and lost particles get no list
            continue
        want = {j for j in expected[i] if j != i and ptype[j] != GHOST}
        assert set(rows[i].tolist()) == want, i
        assert len(rows[i]) == len(want)  # no duplicates
        checked += 1
    assert checked > 100


@pytest.mark.parametrize("previous", ["last", "too_small"])
def test_single_pass_with_last_counts_equals_two_passes(moved, previous):
    """With the previous counts as row capacities one pass writes the same rows; rows that outgrow
    their margin (here: capacities from zero counts) fall back to the two-pass search."""
    s, pm = moved.state, moved.params
    pos, ptype = s.p.pos, s.p.ptype
    ref = k.neighbour_list(pos, ptype, s.grid, pm.search_radius)
    prev = ref[2].copy() if previous == "last" else np.zeros_like(ref[2])
    if previous == "last":  # the counts of a list a step earlier: a few differ
        prev[::7] = np.maximum(prev[::7].astype(np.int64) - 3, 0).astype(prev.dtype)
    got = k.neighbour_list(pos, ptype, s.grid, pm.search_radius, None, prev)
    np.testing.assert_array_equal(got[2], ref[2])
    for a, b in zip(_rows(*got[:3]), _rows(*ref[:3])):
        np.testing.assert_array_equal(a, b)
    if previous == "last":  # the single pass left gaps between rows
        assert not np.array_equal(got[1], ref[1])


def test_speed_sized_skin_and_list_reuse_change_only_rounding():
    """The list's skin follows the largest speed (Parameters.skin_for) instead of the fixed
    2 C_max l0, and a list is kept while no particle has moved half its skin (Verlet reuse). Against
    a run that builds a full-skin list every step (2D dam break, 300 steps): the same flow to
    rounding (positions within 1e-6 l0, pressure within 1e-5 of its maximum; the PPE tolerance
    is 1e-7), lists reused in part of the steps, a shorter list."""
    sims = [make_simulation(load_case(CASES / "dambreak_2d.toml")) for _ in range(2)]
    fixed = sims[1].params
    fixed.skin_for = lambda speed, floor=True: fixed.skin
    sims[1].backend.drift_since_build = lambda state: np.inf  # never reuse
    reused = 0
    for _ in range(300):
        reused += sims[0].step().neighbour_list_reused
        assert not sims[1].step().neighbour_list_reused
    a, b = (sim.fetch() for sim in sims)
    oa, ob = np.argsort(a.id), np.argsort(b.id)
    l0 = fixed.l0
    assert np.abs(a.pos[:, oa] - b.pos[:, ob]).max() <= 1e-6 * l0
    assert np.abs(a.pressure[oa] - b.pressure[ob]).max() <= 1e-5 * b.pressure.max()
    assert 20 <= reused <= 280, reused
    assert sims[0].skin < 0.7 * fixed.skin
    assert sims[0].state.nbr_count.sum() < 0.95 * sims[1].state.nbr_count.sum()
    assert sims[0].last.max_speed > 0.5  # the front runs: the skin did follow a moving flow


def test_list_is_rebuilt_when_a_particle_would_outrun_the_skin():
    """A list is reused only while drift + this step's motion stays within half the skin."""
    sim = make_simulation(load_case(CASES / "dambreak_2d.toml"))
    for _ in range(5):
        sim.step()
    sim.backend.drift_since_build = lambda state: 0.5 * sim.skin  # as if a particle had moved half the skin
    assert not sim.step().neighbour_list_reused
    sim.backend.drift_since_build = lambda state: 0.0
    assert sim.step().neighbour_list_reused
