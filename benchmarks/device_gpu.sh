#!/usr/bin/env bash
# The fused walk on one GPU (the device tool's machine: repository root, no network, the image's Python with a
# CUDA build of jax 0.11.2), in one call of at most 9 minutes:
#   0. the README's GPU route: a virtual environment over the image's packages, afcjax without dependencies;
#   1. the device (nvidia-smi, jax, jaxlib, devices);
#   2. Fig. 5's batches (literal and robust presets, 36 walks each, 14 cycles, float32) walked with RunConfig.fused_kernels and
#      without: statuses and cycles must be identical (benchmarks/prototypes/fused_on_gpu.py exits 1 if not);
#   3. benchmarks/throughput.py --fused at batch 16384, then 131072 (one process each, so that a timeout in the
#      second keeps the first): physics, fused physics, the XLA walk and the fused walk, steps/s, same run;
#   4. with the time left: Fig. 5 in float64, then the fused physics on 1,000 random states against the step.
# Each part runs under `timeout`, at most its own limit and never past the deadline (GPU_DEADLINE seconds from
# the start, default 540, leaving a minute of the device's 10 for the transfers); a part that would get less
# than GPU_MIN_PART (45 s) is skipped, and said so. Progress goes to the terminal and to OUT/gpu.log (every
# part between `## HH:MM:SS +S s ...` and `## exit RC after S s`); the results to OUT/checks.json (Fig. 5 and
# the physics) and OUT/throughput.json (JSON lines). The exit status is 1 if any part failed or timed out, else 0.
#
# Usage (repository root):  bash benchmarks/device_gpu.sh "$OUT"
# Env: GPU_PYTHON=PATH  use this interpreter (afcjax importable) instead of making the environment (step 0);
#      GPU_QUICK=1      a dry run anywhere (the CPU interprets the kernels): 4 walks of 2 cycles, batches 64
#                       and 128 of 20 steps on one CPU device, 100 random states, every time limit x4;
#      GPU_BATCHES, GPU_STEPS  the throughput sizes.
set -u -o pipefail
out=${1:-${OUT:?usage: bash benchmarks/device_gpu.sh OUT_FOLDER}}
mkdir -p "$out"
log=$out/gpu.log
deadline=${GPU_DEADLINE:-540} min_part=${GPU_MIN_PART:-45}
if [ "${GPU_QUICK:-0}" = 1 ]; then  # the CPU compiles and interprets slowly: every limit and the deadline x4
  batches=${GPU_BATCHES:-64 128} steps=${GPU_STEPS:-20} walks="--walks 4 --cycles 2" states=100 scale=4
  # one CPU device: jaxlib 0.11.2 crashes compiling a batch split over several (shard_map of zero-size leaves)
  tp_devices="--cpu-devices 1"
else
  batches=${GPU_BATCHES:-16384 131072} steps=${GPU_STEPS:-500} walks="" states=1000 scale=1 tp_devices=""
fi
deadline=$((deadline * scale))
export PYTHONUNBUFFERED=1
failed=0
SECONDS=0

part() {  # part LIMIT_S CMD...: CMD under timeout, capped by the deadline; its output to the terminal and the log
  local limit=$(($1 * scale)); shift
  local left=$((deadline - SECONDS))
  [ "$left" -lt "$limit" ] && limit=$left
  if [ "$limit" -lt "$min_part" ]; then
    echo "## $(date -u +%H:%M:%S) +${SECONDS} s skipped (${left} s left before the deadline): $*" | tee -a "$log"
    failed=1; return
  fi
  echo "## $(date -u +%H:%M:%S) +${SECONDS} s timeout $limit: $*" | tee -a "$log"
  local t0=$SECONDS
  timeout "$limit" "$@" 2>&1 | tee -a "$log"
  local rc=${PIPESTATUS[0]}
  echo "## exit $rc after $((SECONDS - t0)) s$([ "$rc" = 124 ] && echo ' (timed out)')" | tee -a "$log"
  [ "$rc" = 0 ] || failed=1
}

if [ -n "${GPU_PYTHON:-}" ]; then
  py=$GPU_PYTHON
else  # README, "A machine image that already has a CUDA build of JAX"
  py=/tmp/afcjax-venv/bin/python
  part 90 bash -c 'python -m venv --system-site-packages /tmp/afcjax-venv &&
    python -c "import site; print(\"\n\".join(site.getsitepackages()))" \
      > "$(/tmp/afcjax-venv/bin/python -c "import site; print(site.getsitepackages()[0])")/outer.pth" &&
    /tmp/afcjax-venv/bin/python -m pip install -q --no-deps --no-build-isolation -e .'
fi
part 60 bash -c "{ nvidia-smi -L || echo 'no nvidia-smi'; } && $py -V &&
  $py -c 'import jax, jaxlib, afcjax; print(\"jax\", jax.__version__, \"jaxlib\", jaxlib.__version__, jax.devices(), afcjax.__file__)'"
part 200 "$py" benchmarks/prototypes/fused_on_gpu.py --skip-physics --bits 32 $walks --json "$out/checks.json"
for b in $batches; do
  part 150 "$py" benchmarks/throughput.py --batches "$b" --steps "$steps" --repeats 2 --fused $tp_devices \
    --json "$out/throughput.json"
done
part 150 "$py" benchmarks/prototypes/fused_on_gpu.py --skip-physics --bits 64 $walks --json "$out/checks.json"
part 120 "$py" benchmarks/prototypes/fused_on_gpu.py --skip-walks --n "$states" --steps 1 100 --bits 32 \
  --json "$out/checks.json"
echo "## $(date -u +%H:%M:%S) +${SECONDS} s done, $([ "$failed" = 0 ] && echo 'every part passed' || echo 'a part failed, timed out or was skipped')" | tee -a "$log"
exit "$failed"
