#!/usr/bin/env bash
# Session 11's GPU measurements in one call (device tool, repository root; carry out/s11):
#   1. throughput: walk_batch (the batch-level loop branches) against jax.vmap(walk), physics, batches 1024-131072;
#   2. the lane (structure-of-arrays) interpreter experiment, out/s11/lanes_gpu.py.
set -u -o pipefail
out=${1:?output folder}
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
{ nvidia-smi -L; python -c "import jax; print('jax', jax.__version__, jax.devices())"; } 2>&1 | tee "$out/s11.log"
run() { local limit=$1; shift; echo "## $(date -u +%H:%M:%S) timeout $limit: $*" | tee -a "$out/s11.log"; local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tail -40 | tee -a "$out/s11.log"; echo "## exit ${PIPESTATUS[0]} after $((SECONDS - t0)) s" | tee -a "$out/s11.log"; }
run "${T_BENCH:-300}" python benchmarks/throughput.py --batches 1024 16384 131072 --steps 500 --repeats 2 --vmap-walk --json "$out/gpu.json"
run "${T_LANES:-240}" python out/s11/lanes_gpu.py 16384 131072
