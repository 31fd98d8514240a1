#!/usr/bin/env bash
# Session 18 on the GPU machine (device tool, repository root, no network, jax with CUDA in the image):
# (1) benchmarks/throughput.py at large batches as the package runs them on a GPU (vector layout), then
# (2) the same with walk_batch's split-array layout forced on (benchmarks/prototypes/forced_vector_batch.py),
# so the two are measured on one machine; (3) the torque-clip derivative reproducer on the image's jaxlib
# CPU backend, with and without benchmarks/prototypes/clip_per_component.diff (is the XLA:CPU fault still there?).
# OUT/s18.log has every step between `## HH:MM:SS ...` and `## exit RC after S s`; OUT/tp-*.json the rows.
# Env: S18_BATCHES (default "16384 131072"), S18_STEPS (500), S18_T (timeout of one benchmark, 200 s).
set -u -o pipefail
out=${1:?output folder}
log=$out/s18.log
batches=${S18_BATCHES:-16384 131072} steps=${S18_STEPS:-500} T=${S18_T:-200}
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
step() { local limit=$1; shift; echo "## $(date -u +%H:%M:%S) timeout $limit: $*" | tee -a "$log"; local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tail -30 | tee -a "$log"; echo "## exit ${PIPESTATUS[0]} after $((SECONDS - t0)) s" | tee -a "$log"; }
step 60 bash -c 'nvidia-smi -L; python -V; python -c "import jax, jaxlib; print(jax.__version__, jaxlib.__version__, jax.devices())"'
step "$T" python benchmarks/throughput.py --batches $batches --steps "$steps" --repeats 2 --json "$out/tp-vector.json"
step "$T" python benchmarks/prototypes/forced_vector_batch.py --batches $batches --steps "$steps" --repeats 2 \
  --json "$out/tp-unrolled.json"
clip() { JAX_PLATFORMS=cpu python benchmarks/prototypes/clip_miscompile.py; }
step 60 bash -c "$(declare -f clip); clip"
step 10 git apply benchmarks/prototypes/clip_per_component.diff
step 60 bash -c "$(declare -f clip); clip"
step 60 bash -c "$(declare -f clip); XLA_FLAGS=--xla_backend_optimization_level=0 clip"
step 10 git apply -R benchmarks/prototypes/clip_per_component.diff
