#!/usr/bin/env bash
# Session 11's GPU measurements in one call (device tool, repository root; carry out/s11, which holds the
# mujoco and mujoco-mjx 3.17.0 wheels in out/s11/whl; the image has jax with CUDA and no network):
#   1. throughput with MJX (JAX backend) at the same batches: physics, walk_batch and jax.vmap(walk);
#   2. physics alone at the largest batches.
# MuJoCo Warp cannot be measured this way: the warp-lang wheel is 150 MB, over the tool's 64 MiB carry.
set -u -o pipefail
out=${1:?output folder}
python -m pip install -q --no-deps --no-compile --target /tmp/site "${WHL:-out/s11/whl}"/*.whl || exit 1
export PYTHONPATH=$PWD:/tmp/site${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
{ nvidia-smi -L; python -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"; } 2>&1 | tee "$out/s11.log"
run() { local limit=$1; shift; echo "## $(date -u +%H:%M:%S) timeout $limit: $*" | tee -a "$out/s11.log"; local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tail -40 | tee -a "$out/s11.log"; echo "## exit ${PIPESTATUS[0]} after $((SECONDS - t0)) s" | tee -a "$out/s11.log"; }
run "${T_BENCH:-360}" python benchmarks/throughput.py --batches 1024 16384 131072 --steps 500 --repeats 2 --mjx --vmap-walk --json "$out/gpu.json"
run "${T_LARGE:-150}" python benchmarks/throughput.py --batches 524288 1048576 --steps 200 --repeats 2 --skip-walk --json "$out/gpu.json"
