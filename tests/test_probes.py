"""Pressure probes and level gauges (docs/method.md eqs. 42, 43) against their definition,
written out in NumPy here; the GPU's against the CPU's: tests/test_cuda_parity.py."""

import numpy as np
from types import SimpleNamespace

from mpsflow.backend_cpu import CpuBackend
from mpsflow.lattice import kernel
from mpsflow.particles import DUMMY, FLUID, WALL, ParticleSet
from mpsflow.probes import gauge_tops, probe_sums


def _random_particles(n=2000, seed=3):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 0.1, (3, n))
    ptype = rng.choice(np.array([FLUID, WALL, DUMMY], dtype=np.uint8), n)
    return pos, ptype, rng.uniform(-50.0, 1000.0, n), rng.uniform(0.0, 2.0, n)


def test_probe_is_the_kernel_weighted_mean_of_fluid_and_wall_pressures():
    pos, ptype, pressure, _ = _random_particles()
    points = np.array([[0.05, 0.02, 0.09], [0.05, 0.05, 0.01], [0.05, 0.08, 0.03]])
    radii = np.array([0.021, 0.01, 0.03])
    sw, swp = probe_sums(pos, ptype, pressure, points, radii)
    for k in range(3):
        r = np.linalg.norm(pos - points[:, k:k + 1], axis=0)
        w = np.where((ptype == FLUID) | (ptype == WALL), kernel(r, radii[k]), 0.0)  # eq. (3) weights, dummies out
        assert w.sum() > 0 and (w > 0).sum() >= 3
        np.testing.assert_allclose(sw[k], w.sum(), rtol=1e-13)
        np.testing.assert_allclose(swp[k] / sw[k], (w * pressure).sum() / w.sum(), rtol=1e-12)


def test_gauge_reads_the_highest_fluid_particle_that_is_not_spray():
    pos, ptype, _, ndens = _random_particles()
    points = np.array([[0.05, 0.02, 0.5], [0.05, 0.08, 0.5]])  # the last gauge lies outside: dry
    radii = np.array([0.01, 0.02, 0.01])
    for up in (1, 2):  # 2D: x only; 3D: x and y
        top = gauge_tops(pos, ptype, ndens, points, radii, up, 1.0)
        for k in range(3):
            d2 = (pos[0] - points[0, k]) ** 2 + ((pos[1] - points[1, k]) ** 2 if up == 2 else 0.0)
            ok = (ptype == FLUID) & (ndens >= 1.0) & (d2 < radii[k] ** 2)
            assert top[k] == (pos[up, ok].max() if ok.any() else -np.inf)
        assert np.isfinite(top[:2]).all() and top[2] == -np.inf


def test_probes_sample_on_the_cpu_backend_is_the_host_path(tmp_path):
    from mpsflow.config import validate
    from mpsflow.probes import Probes

    case = validate({"case": {"dimension": 3, "spacing": 0.01},
                     "time": {"dt": 0.001, "end_time": 0.01},
                     "tank": {"inner_min": [0.0, 0.0, 0.0], "inner_max": [0.3, 0.3, 0.3]},
                     "fluid": [{"min": [0.0, 0.0, 0.0], "max": [0.1, 0.1, 0.1]}],
                     "pressure_probe": [{"name": "p", "position": [0.05, 0.05, 0.05]}],
                     "level_gauge": [{"name": "h", "position": [0.05, 0.05]}, {"name": "dry", "position": [0.25, 0.25]}]})
    pos, ptype, pressure, ndens = _random_particles()
    p = ParticleSet(pos=pos, vel=np.zeros((3, len(ptype))), pressure=pressure, number_density=ndens, ptype=ptype,
                    free_surface=np.zeros(len(ptype), np.uint8), id=np.arange(len(ptype)))
    probes = Probes(case, n0=2.0)
    on = probes.sample_on(CpuBackend(), SimpleNamespace(p=p))
    assert on == probes.sample(p)
    ok = (ptype == FLUID) & (ndens >= 1.0) & ((pos[0] - 0.05) ** 2 + (pos[1] - 0.05) ** 2 < 0.01 ** 2)
    assert on[1] == pos[2, ok].max() + 0.005 and on[2] == 0.0  # the top + l0/2 (eq. 43); the dry one the floor
