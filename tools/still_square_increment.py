"""The still tanks on the square lattice with c = 20 m/s, nu_b = 0.3 m2/s, plain start, projected start, and
projected start + method.pressure_increment (eq. 54): mean pressure error and largest displacement.

    python tools/still_square_increment.py DIM T_END
"""
import sys, time
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from mpsflow.config import load_case
from mpsflow.validation.analysis import hydrostatic_run
CASES = Path(__file__).resolve().parents[1] / "cases"
base = ["method.sound_speed=20.0", "method.bulk_viscosity=0.3"]
dim = int(sys.argv[1]); t_end = float(sys.argv[2])
for lattice, fs in [("square", "mirror"), ("square", "particles")]:
    for extra in [[], ['method.initial_pressure="projected"'], ['method.initial_pressure="projected"', "method.pressure_increment=true"]]:
        t0 = time.time()
        case = load_case(CASES / f"hydrostatic_{dim}d.toml", overrides=[f'case.fluid_lattice="{lattice}"', f'method.free_surface="{fs}"'] + base + extra)
        try:
            r = hydrostatic_run(case, t_end=t_end, t_avg=0.05)
            print(dim, lattice, fs, extra, f"error {r['error']:.4f} disp {r['displacement'].max():.3f} l0 lost {r['lost']}  {time.time()-t0:.0f}s", flush=True)
        except Exception as e:
            print(dim, lattice, fs, extra, "FAILED", str(e)[:150], flush=True)
