#!/usr/bin/env bash
# Run tuning notebooks at full size on the GPU machine (device tool; jax with CUDA preinstalled, no
# network; the pure-Python `cma` wheel travels in .whl/). Each notebook under its own time limit; its
# log and the figures it writes (docs/figures/notebook<N>-*.png) come back in $OUT.
# Usage (repository root):  bash benchmarks/device_notebooks.sh "$OUT" LIMIT_S 01_gait_afc_tuning [02_... ...]
set -u -o pipefail
out=${1:?output folder}; limit=${2:?seconds per notebook}; shift 2
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/cma-*.whl || exit 1
export PYTHONPATH=$PWD:/tmp/site${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1 AFCJAX_NOTEBOOK_SIZE=full
{ nvidia-smi -L; python3 -c "import jax; print('jax', jax.__version__, jax.devices())"; } 2>&1 | tee "$out/notebooks.log"
for name in "$@"; do
  echo "## $(date -u +%H:%M:%S) $name (timeout $limit s)" | tee -a "$out/notebooks.log"
  t0=$SECONDS
  (cd analysis/notebooks && timeout "$limit" python3 "$name.py") > "$out/$name.log" 2>&1
  echo "## exit $? after $((SECONDS - t0)) s" | tee -a "$out/notebooks.log"
  cp docs/figures/notebook"${name:1:1}"-*.png "$out/" || echo "## no figures from $name" | tee -a "$out/notebooks.log"
done
