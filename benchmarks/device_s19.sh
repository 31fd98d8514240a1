#!/usr/bin/env bash
# Session 19 on the GPU machine (device tool, repository root, no network, jax with CUDA in the image):
# (1) the fused kernels (afcjax.fused, Pallas/Triton): the physics on 1,000 random states against the reference
# step, and Fig. 5's walks with RunConfig.fused_kernels against without (do the Triton kernels compile and agree
# on a GPU?), then
# (2) benchmarks/throughput.py at large batches with the fused row beside the physics and the walk, then
# (3) the same with walk_batch's split-array layout forced on, and (4) the torque-clip derivative reproducer on
# the image's jaxlib CPU backend, with and without benchmarks/prototypes/clip_per_component.diff (session 18's
# call, benchmarks/device_s18.sh, folded in here: it was never run).
# OUT/s19.log has every step between `## HH:MM:SS ...` and `## exit RC after S s`; OUT/tp-*.json the rows.
# Env: S19_BATCHES (default "16384 131072"), S19_STEPS (500), S19_T (timeout of one benchmark, 200 s),
# S19_QUICK=1 (stop after (2), for a call with little device time left).
set -u -o pipefail
out=${1:?output folder}
log=$out/s19.log
batches=${S19_BATCHES:-16384 131072} steps=${S19_STEPS:-500} T=${S19_T:-200}
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
step() { local limit=$1; shift; echo "## $(date -u +%H:%M:%S) timeout $limit: $*" | tee -a "$log"; local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tail -30 | tee -a "$log"; echo "## exit ${PIPESTATUS[0]} after $((SECONDS - t0)) s" | tee -a "$log"; }
step 60 bash -c 'nvidia-smi -L; python -V; python -c "import jax, jaxlib; print(jax.__version__, jaxlib.__version__, jax.devices())"'
step 240 python benchmarks/prototypes/fused_on_gpu.py
step "$T" python benchmarks/throughput.py --batches $batches --steps "$steps" --repeats 2 --fused --json "$out/tp-fused.json"
[ "${S19_QUICK:-0}" = 1 ] && exit 0
step "$T" python benchmarks/prototypes/forced_vector_batch.py --batches $batches --steps "$steps" --repeats 2 \
  --json "$out/tp-unrolled.json"
clip() { JAX_PLATFORMS=cpu python benchmarks/prototypes/clip_miscompile.py; }
step 60 bash -c "$(declare -f clip); clip"
step 10 git apply benchmarks/prototypes/clip_per_component.diff
step 60 bash -c "$(declare -f clip); clip"
step 60 bash -c "$(declare -f clip); XLA_FLAGS=--xla_backend_optimization_level=0 clip"
step 10 git apply -R benchmarks/prototypes/clip_per_component.diff
