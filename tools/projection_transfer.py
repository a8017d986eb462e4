"""How one projection step treats the velocity's divergence, per gradient model (docs/method.md,
"Why the paper's pressure oscillates"): the eigenvalues of T = I + D G A⁻¹.

    python tools/projection_transfer.py

A still block of water (0.2 m × 0.12 m, l0 = 1 cm) in a 2D tank, its fluid particles jittered by
±0, 0.1 and 0.2 l0. With γ = 0 the PPE A P = −(ρ/Δt) D V* and the correction V = V* − (Δt/ρ) G P
give D V^{n+1} = T D V* on the PPE's inner rows: A the step's own matrix (assembled by the
backend), D the divergence (16) of the source (walls at rest), G the step's gradient. An exact
projection has T = 0; the eigenvalues show what the step does to each divergence mode: in [0, 1)
it removes part of it, below 0 it overshoots and flips its sign (the mode alternates from step to
step), below −1 it grows. Writes docs/notes/pressure/projection.md and projection.json.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "notes" / "pressure"
JITTERS = (0.0, 0.1, 0.2)
GRADIENTS = {"symmetric": "(P_j + P_i), eq. (5), the paper's", "difference": "(P_j − P_i): the linear part of "
             "'minimum' (P_j − P_min)", "corrected": "(P_j − P_i) with C_i, eq. (34)"}


def _case(jitter: float):
    from mpsflow.config import validate
    from mpsflow.particles import FLUID
    from mpsflow.runner import make_simulation

    raw = {"case": {"dimension": 2, "spacing": 0.01}, "time": {"dt": 0.001, "end_time": 0.01},
           "method": {"scheme": "paper", "matrix_precision": "float64"},
           "tank": {"inner_min": [0.0, 0.0], "inner_max": [0.3, 0.3]},
           "fluid": [{"min": [0.0, 0.0], "max": [0.2, 0.12]}]}
    sim = make_simulation(validate(raw))
    p = sim.particles
    if jitter:
        rng = np.random.default_rng(2)
        fl = p.ptype == FLUID
        p.pos[:2, fl] += rng.uniform(-jitter, jitter, (2, fl.sum())) * sim.case.l0
        sim.backend.build_neighbours(sim.state)
    return sim


def transfer(jitter: float, gradient: str, laplacian_form: int = 0) -> np.ndarray:
    """The eigenvalues of T for one arrangement, gradient model and PPE Laplacian."""
    from mpsflow.operators import INNER, weight
    from mpsflow.particles import DUMMY, FLUID, GHOST, WALL

    sim = _case(jitter)
    s, p = sim.state, sim.particles
    s.params = dataclasses.replace(s.params, laplacian_form=laplacian_form)
    pm = s.params
    s.pos_star[:] = p.pos
    s.vel_star[:] = 0.0
    sim.backend.number_density_and_free_surface(s)
    sim.backend.assemble_pressure_equation(s)
    inner = np.flatnonzero(s.bc == INNER)
    row = -np.ones(p.n, int)
    row[inner] = np.arange(inner.size)
    fluid = np.flatnonzero(p.ptype == FLUID)
    fl = -np.ones(p.n, int)
    fl[fluid] = np.arange(fluid.size)
    A = np.zeros((inner.size, inner.size))
    for a, i in enumerate(inner):
        A[a, a] = s.diag[i]
        for k in range(s.row_len[i]):
            A[a, row[s.col[s.nbr_base[i] + k]]] += s.val[s.nbr_base[i] + k]
    D = np.zeros((inner.size, 2 * fluid.size))
    G = np.zeros((2 * fluid.size, inner.size))
    B = np.zeros((fluid.size, 2, 2))  # the corrective matrix's inverse (27) over fluid + wall neighbours
    for i in range(p.n):
        if p.ptype[i] == GHOST:
            continue
        for j in s.nbr[s.nbr_base[i]:s.nbr_base[i] + s.nbr_count[i]]:
            if p.ptype[j] == GHOST:
                continue
            rij = p.pos[:2, j] - p.pos[:2, i]
            r = float(np.hypot(*rij))
            w = weight(r, pm.re_n)
            if w <= 0.0:
                continue
            f = pm.d_over_n0 * w / r ** 2
            if row[i] >= 0:  # divergence (16) at a pressure node: (V_j − V_i)·r_ij f, walls at rest
                if fl[j] >= 0:
                    D[row[i], 2 * fl[j]:2 * fl[j] + 2] += rij * f
                if fl[i] >= 0:
                    D[row[i], 2 * fl[i]:2 * fl[i] + 2] -= rij * f
            if fl[i] < 0:
                continue
            g = slice(2 * fl[i], 2 * fl[i] + 2)
            if gradient == "symmetric":  # dummies enter with P_j = P_i
                if row[i] >= 0:
                    G[g, row[i]] += rij * f * (2.0 if p.ptype[j] == DUMMY else 1.0)
                if p.ptype[j] != DUMMY and row[j] >= 0:
                    G[g, row[j]] += rij * f
            elif p.ptype[j] in (FLUID, WALL):
                if row[i] >= 0:
                    G[g, row[i]] -= rij * f
                if row[j] >= 0:
                    G[g, row[j]] += rij * f
                B[fl[i]] += np.outer(rij, rij) * w / r ** 2 / pm.consts.n0
    if gradient == "corrected":  # (1/n0) C_i instead of D/n0
        for a in range(fluid.size):
            G[2 * a:2 * a + 2] = np.linalg.inv(B[a]) @ G[2 * a:2 * a + 2] / pm.d_over_n0 / pm.consts.n0
    return np.linalg.eigvals(np.eye(inner.size) + D @ G @ np.linalg.inv(A))


def main() -> int:
    DOC.mkdir(parents=True, exist_ok=True)
    rows = []
    combos = [(g, 0) for g in GRADIENTS] + [("symmetric", 1)]
    for g, lap in combos:
        for jit in JITTERS:
            ev = transfer(jit, g, lap)
            rows.append({"gradient": g, "laplacian": "hl (33)" if lap else "paper (6)", "jitter_l0": jit,
                         "rows": int(ev.size), "min_real": float(ev.real.min()), "max_abs": float(np.abs(ev).max()),
                         "growing": int((np.abs(ev) > 1 + 1e-9).sum()), "flipping": int((ev.real < -0.1).sum())})
            print(rows[-1], flush=True)
    (DOC / "projection.json").write_text(json.dumps(rows, indent=1) + "\n")
    lines = ["# One projection step and the divergence, per gradient model", "",
             "<!-- generated by tools/projection_transfer.py; do not edit -->", "",
             "Made by `python tools/projection_transfer.py` (its docstring says how). T = I + D G A⁻¹ maps the "
             "divergence of V* to that of V^{n+1} on the PPE's inner rows; an exact projection has T = 0. "
             "Eigenvalues below 0 flip a divergence mode's sign every step; below −1 the mode grows.", "",
             "| gradient | PPE Laplacian | jitter [l0] | inner rows | lowest eigenvalue | largest \\|eigenvalue\\| "
             "| modes with \\|ev\\| > 1 | modes below −0.1 |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {GRADIENTS[r['gradient']]} | {r['laplacian']} | {r['jitter_l0']:g} | {r['rows']} | "
                     f"{r['min_real']:.3f} | {r['max_abs']:.3f} | {r['growing']} | {r['flipping']} |")
    (DOC / "projection.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    sys.exit(main())
