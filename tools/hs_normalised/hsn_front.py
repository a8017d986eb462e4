import sys, math
sys.path.insert(0, "tools")
import mpsflow; print(mpsflow.__file__)
import pressure_remedies as pr
import numba; numba.set_num_threads(1)
v = sys.argv[1]; depth = int(sys.argv[2]) if len(sys.argv) > 2 else 300; div = int(sys.argv[3]) if len(sys.argv) > 3 else 60
r = pr._lobovsky(v, depth, div, sensors=False)
print(v, depth, div, r)
