"""Scratch: where does HS's (31) front gain in Lobovský's case come from? hs_wall_normal (55) with
the wall-normal pairs switched off (normals zeroed) at the gate only, or at the tank only."""
import math, sys
import numpy as np
sys.path.insert(0, "tools")
sys.path.insert(0, "src")
import pressure_remedies as pr
import mpsflow.normals as nm

where = sys.argv[1]  # "gate": plain HS pairs at the gate (wall-normal at the tank); "tank": the reverse
variant = sys.argv[2] if len(sys.argv) > 2 else "c20+bv0.3+g0.003+hswn+dry"
orig = nm.solid_normals

def patched(pos, ptype, body, groups, l0, re):
    n = orig(pos, ptype, body, groups, l0, re)
    print("bodies", np.unique(body, return_counts=True))
    gate = body == 1
    ybot = pos[1, gate].min()
    low = pos[1] < ybot + 2.5 * l0
    sel = {"gate": gate, "tank": body == 0, "edge": gate & low, "face": gate & ~low}[where]
    n[:, sel] = 0.0
    print("zeroed", int(sel.sum()))
    return n

nm.solid_normals = patched
import numba
numba.set_num_threads(1)
from mpsflow.run import check_stability, make_simulation
from mpsflow.validation.analysis import front_error_from, gate_dambreak_history, lobovsky_front
from mpsflow.validation.checks.lobovsky import FRONT_FROM, X_GATE
H = 0.3
case = pr.lobovsky_case(variant, 300, 60)
sim = make_simulation(case, "cpu", "float64")
t_end = pr.FRONT_T_STAR_END * math.sqrt(H / 9.81)
T, X, TP, P = gate_dambreak_history(sim, H, X_GATE, t_end, check=lambda st: check_stability(sim, st))
tr, xr = lobovsky_front(H)
print(where, variant, "front_rms", front_error_from(T, X, tr, xr, FRONT_FROM))
