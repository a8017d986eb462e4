import sys
sys.path.insert(0, "tools")
import mpsflow; print(mpsflow.__file__)
import pressure_remedies as pr
import numba; numba.set_num_threads(1)
for v in sys.argv[1:]:
    print(v, pr._push(v), pr._still(v) if True else None)
