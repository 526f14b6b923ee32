#!/usr/bin/env bash
# Everything this project measures on the GPU, in one device call (device time is scarce).
# Run from the repository root on the device machine: bash experiments/gpu_session.sh
# Each stage has its own time limit and writes under $OUT as it goes.
set -u
export PYTHONPATH=. PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=0.9 JAXCAM_COMMIT=${JAXCAM_COMMIT:-unknown}
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT/results" "$OUT/experiments"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
python -c "import jax; print('jax', jax.__version__, jax.devices())" | tee -a "$OUT/gpu.txt"
# At most 8 files come back from $OUT: everything goes into one archive, remade after each stage.
pack() { tar -czf "$OUT/gpu_results.tar.gz" -C "$OUT" results experiments log.txt gpu.txt 2>/dev/null; }
run() { local limit=$1; shift; echo "== $* (limit ${limit}s)" | tee -a "$OUT/log.txt"; timeout "$limit" "$@" 2>&1 | grep -v "^E1212\|slow_operation\|onstant folding\|^$\|This isn't\|If you'd like\|%gather" | tee -a "$OUT/log.txt"; pack; }
run ${CORE_LIMIT:-100} python -m benchmarks.core --batches 1024 4096 16384 --kernel-batch 4096 --steps 32 --strides 1 2
cp benchmarks/results/core.* "$OUT/results/" 2>/dev/null; pack
run ${ENV_LIMIT:-70} python -m benchmarks.env --no-baseline --batches 1024 4096 16384 --steps 32
cp benchmarks/results/env.* "$OUT/results/" 2>/dev/null; pack
run ${TABLE_LIMIT:-190} python -m experiments.planner_table --family houseexpo --out "$OUT/experiments/table3_houseexpo"
run ${TRANSFER_LIMIT:-80} python -m experiments.planner_table --family transfer --out "$OUT/experiments/table3_transfer"
rm -rf "$OUT/results" "$OUT/experiments"; ls -l "$OUT"
