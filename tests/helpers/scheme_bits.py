"""Digests of the answers: every shipped case's particles at t = 0, and a few steps of a small 2D
and 3D case under every scheme and every other model choice (positions, velocities, pressures).

A change that only reorganises the code must leave every digest as it was
(tests/test_scheme_bits.py); one that changes the answers on purpose rewrites them:

    PYTHONPATH=src python tests/helpers/scheme_bits.py --write

The digests are bitwise on the machine that wrote them (one thread); elsewhere the test compares
the stored sums to a relative 1e-6 instead (another CPU may round differently)."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"
STORE = ROOT / "tests" / "data" / "scheme_bits.json"

SCHEMES = ("loads", "paper", "shifted", "filtered")
#: The small cases: (case file, spacing, steps).
SMALL = {"2d": ("dambreak_2d.toml", 0.01, 50), "3d": ("dambreak_3d.toml", 0.05, 50)}
#: Every other model choice once, on the small 2D case under the paper's scheme (the scheme's own
#: models are covered above).
MODELS = {
    "gradient=minimum": ['method.pressure_gradient="minimum"'],
    "gradient=corrected": ['method.pressure_gradient="corrected"'],
    "gradient=difference+ds": ['method.pressure_gradient="difference"', "method.dynamic_stabilisation=true"],
    "divergence=hs": ['method.divergence="hs"'],
    "divergence=wall_normal": ['method.divergence="wall_normal"'],
    "source=ecs": ['method.source="ecs"'],
    "source=mixed_bulk": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk"'],
    "source=mixed_bulk_surface": ['method.divergence="wall_normal_corrected"', 'method.source="mixed_bulk_surface"'],
    "laplacian=hl": ['method.laplacian="hl"'],
    "free_surface=mirror": ['method.free_surface="mirror"'],
    "dry_walls=insulated": ['method.dry_walls="insulated"'],
    "initial_pressure=projected": ['method.initial_pressure="projected"', "method.sound_speed=20.0"],
    "solver=jacobi_cg": ['method.solver="jacobi_cg"'],
    "solver=mg_cg+v_cycle": ['method.multigrid_particle_level="v_cycle"'],
    "matrix=float64": ['method.matrix_precision="float64"'],
}


def shipped_cases() -> list[Path]:
    return sorted(p for p in CASES.rglob("*.toml") if "studies" not in p.parts)


def machine() -> str:
    import platform

    import numba

    from mpsflow.runner import cpu_model

    return f"{cpu_model()} | python {platform.python_version()} | numpy {np.__version__} | numba {numba.__version__}"


def _digest(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:32]


def _record(p) -> dict:
    order = np.argsort(p.id, kind="stable")
    pos, vel, pres = p.pos[:, order], p.vel[:, order], p.pressure[order]
    return {"digest": _digest([pos, vel, pres, p.ptype[order]]), "n": int(p.n),
            "sums": [float(np.abs(pos).sum()), float(np.abs(vel).sum()), float(np.abs(pres).sum())]}


def initial_particles(path: Path) -> dict:
    from mpsflow.config import load_case
    from mpsflow.geometry import build_particles

    particles, _ = build_particles(load_case(path))
    return _record(particles)


def steps(case_file: str, spacing: float, n: int, overrides) -> dict:
    from mpsflow.config import load_case
    from mpsflow.runner import make_simulation

    sim = make_simulation(load_case(CASES / case_file, overrides=list(overrides), spacing=spacing))
    for _ in range(n):
        sim.step()
    return _record(sim.fetch())


def runs():
    """(name, thunk) of every digest."""
    for path in shipped_cases():
        yield f"particles:{path.relative_to(CASES)}", lambda path=path: initial_particles(path)
    for dim, (case, spacing, n) in SMALL.items():
        for scheme in SCHEMES:
            yield f"steps:{dim}:{scheme}", lambda c=case, s=spacing, n=n, sc=scheme: steps(
                c, s, n, [f'method.scheme="{sc}"'])
    case, spacing, n = SMALL["2d"]
    for name, opts in MODELS.items():
        yield f"steps:2d:paper+{name}", lambda opts=opts: steps(case, spacing, n, ['method.scheme="paper"', *opts])


def compute(names=None) -> dict:
    """Every digest, at one thread (the answers depend on the thread count at round-off): the
    sharing of cores with other runs (mpsflow.threads) is off meanwhile."""
    import numba

    from mpsflow import threads

    old, sharing = numba.get_num_threads(), threads.SHARE.enabled
    threads.SHARE.enabled = False
    numba.set_num_threads(1)
    try:
        return {name: f() for name, f in runs() if names is None or name in names}
    finally:
        numba.set_num_threads(old)
        threads.SHARE.enabled = sharing


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit("usage: PYTHONPATH=src python tests/helpers/scheme_bits.py --write")
    STORE.write_text(json.dumps({"machine": machine(), "digests": compute()}, indent=1) + "\n")
    print(f"wrote {STORE.relative_to(ROOT)}")
