#!/usr/bin/env bash
# GPU check, for a machine with an NVIDIA GPU and numba-cuda preinstalled (no network, no install),
# in one call of at most 8 minutes on a cold machine:
#   1. parity: every line of tests/helpers/cuda_parity.py all (CPU against CUDA on tiny cases),
#      the JSON lines kept in $OUT/parity.jsonl, its log in $OUT/parity.log;
#   2. the timing table on the paper's 0.58 m bend case at its own spacing (l0 = 0.015 m,
#      1,415,517 particles): multigrid-PCG in float64, Jacobi-PCG, float32, and the CPU's cores;
#   3. $OUT/gpu_check.json (benchmarks/gpu_check_summary.py): the card's name, each parity line
#      with its verdict, the bench rows.
# Each step has its own time limit (their sum is printed first, at most 480 s); the compiled
# kernels are cached (cuda.jit(cache=True)), so the steps after the first load them.
# GPU_CHECK_DRY=1: the parity step alone in Numba's CUDA simulator, one step per comparison (the
# test of this script; no GPU). Results go to $OUT (or ./gpu_check_out).
set -u
cd "$(dirname "$0")/.."
OUT="${OUT:-gpu_check_out}"
mkdir -p "$OUT"
rm -f "$OUT"/parity.out "$OUT"/parity.log "$OUT"/bench.txt "$OUT"/env.txt
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
export PYTHONUNBUFFERED=1
export NUMBA_CUDA_LOW_OCCUPANCY_WARNINGS=0  # fires for every small launch; the log stays readable
STEPS="${GPU_CHECK_STEPS:-100}"
CASE="${GPU_CHECK_CASE:-cases/bend/h058.toml}"
DRY="${GPU_CHECK_DRY:-0}"
# seconds: env, parity, bench float64, Jacobi, float32, CPU
LIMITS=(10 160 110 50 50 100)
if [ "$DRY" = "1" ]; then
  export NUMBA_ENABLE_CUDASIM=1 MPSFLOW_PARITY_STEPS=1
  LIMITS=(20 900 0 0 0 0)
fi
total=0; for l in "${LIMITS[@]}"; do total=$((total + l)); done
echo "== gpu_check: steps' limits ${LIMITS[*]} s, total $total s" | tee "$OUT/steps.txt"
started=$(date +%s)

step() {  # step NAME LIMIT STDOUT STDERR COMMAND...: run it under its limit (its output appended
  local name=$1 limit=$2 so=$3 se=$4 t0 rc  # to the two files), then log its rc and time
  shift 4
  t0=$(date +%s)
  timeout "$limit" "$@" >> "$so" 2>> "$se"
  rc=$?
  echo "== $name: rc $rc, $(( $(date +%s) - t0 )) s (limit $limit s)" | tee -a "$OUT/steps.txt"
}

if [ "$DRY" = "1" ]; then
  printf 'name, memory.total [MiB], driver_version\nCUDA simulator, 0 MiB, none\n' > "$OUT/env.txt"
else
  step nvidia-smi "${LIMITS[0]}" "$OUT/env.txt" "$OUT/env.txt" nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
  python3 -c "import sys, numba, numpy; print(sys.version); print('numba', numba.__version__, 'numpy', numpy.__version__)" \
    >> "$OUT/env.txt" 2>&1
fi

# stdout holds the JSON lines (kept: every line starting with '{'); warnings and tracebacks go to the log
step parity "${LIMITS[1]}" "$OUT/parity.out" "$OUT/parity.log" python3 tests/helpers/cuda_parity.py all
grep '^{' "$OUT/parity.out" > "$OUT/parity.jsonl"

if [ "$DRY" != "1" ]; then
  B="$OUT/bench.txt"
  step "bench cuda float64, $CASE, $STEPS steps" "${LIMITS[2]}" "$B" "$B" python3 -m mpsflow.bench "$CASE" \
    --steps "$STEPS" --warmup 5 --devices cuda --json "$OUT/bench_cuda.json"
  step "bench cuda, Jacobi-PCG" "${LIMITS[3]}" "$B" "$B" python3 -m mpsflow.bench "$CASE" --steps 30 --warmup 3 \
    --set method.solver=jacobi_cg --devices cuda --json "$OUT/bench_cuda_jacobi.json"
  step "bench cuda float32" "${LIMITS[4]}" "$B" "$B" python3 -m mpsflow.bench "$CASE" --steps "$STEPS" --warmup 5 \
    --devices cuda --precision float32 --json "$OUT/bench_cuda_f32.json"
  step "bench cpu, all cores" "${LIMITS[5]}" "$B" "$B" python3 -m mpsflow.bench "$CASE" --steps 3 --warmup 1 \
    --devices cpu --json "$OUT/bench_cpu.json"
fi
python3 benchmarks/gpu_check_summary.py "$OUT" | tee "$OUT/summary.txt"
rc=${PIPESTATUS[0]}
echo "== gpu_check done in $(( $(date +%s) - started )) s; results in $OUT" | tee -a "$OUT/steps.txt"
exit "$rc"
