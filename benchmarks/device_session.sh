#!/usr/bin/env bash
# One packed GPU session (the device tool's machine: jax with CUDA preinstalled, no network).
# Installs the carried MuJoCo/MJX wheels (no dependencies; the image has jax, numpy, pandas, pyarrow)
# and puts this tree on PYTHONPATH, then, each under its own time limit (seconds: T_BENCH, T_LARGE,
# T_MC) so that one slow part cannot eat the others:
#   1. throughput at batch single (no vmap), 1..131072 with MJX (benchmarks/throughput.py), 500 steps, best of 2;
#   2. physics-only throughput at batch 524288 and 1048576, 200 steps;
#   3. the Monte Carlo terrain sweep, first MC_WALKS walks (default 100000; 0 skips it).
# Usage (device tool, repository root, `.whl/` carried):  bash benchmarks/device_session.sh "$OUT"
set -u -o pipefail
out=${1:?output folder}
MC_WALKS=${MC_WALKS:-100000}
python -m pip install -q --no-deps .whl/*.whl || exit 1
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}  # afcjax from the tree (no network for a build backend)
{ nvidia-smi -L; python -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"; } 2>&1 | tee "$out/session.log"
run() {  # run LIMIT_S CMD...: log the command, its wall time and exit status
  local limit=$1; shift
  echo "## $(date -u +%H:%M:%S) timeout $limit: $*" | tee -a "$out/session.log"
  local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tail -40 | tee -a "$out/session.log"
  echo "## exit ${PIPESTATUS[0]} after $((SECONDS - t0)) s" | tee -a "$out/session.log"
}
run "${T_BENCH:-300}" python benchmarks/throughput.py --batches single 1 64 1024 16384 131072 --steps 500 --repeats 2 --mjx --json "$out/gpu.json"
run "${T_LARGE:-80}" python benchmarks/throughput.py --batches 524288 1048576 --steps 200 --repeats 2 --skip-walk --json "$out/gpu.json"
if [ "$MC_WALKS" -gt 0 ]; then run "${T_MC:-170}" python -m afcjax.cli sweep sweeps/montecarlo-terrains.toml --out "$out/mc" --max-walks "$MC_WALKS" --chunk-size 25000 --jobs 16; fi
