#!/usr/bin/env bash
# Regenerate the docs' study tables on the GPU machine (device tool; jax with CUDA preinstalled, no network),
# after a change that moves every walk. Part A: the AFC ground table, the closed-loop claims, the pothole
# presets with the grid and the 100-series Monte Carlo at three speeds. Part B: the time-step/precision
# convergence study and the 2,000-series Monte Carlo. Each step under its own time limit; the docs and
# CSVs come back as one archive.
# Usage (repository root):  bash benchmarks/device_regen.sh "$OUT" A|B
set -u -o pipefail
out=${1:?output folder}; part=${2:?part A or B}
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
mkdir -p out/gpu
{ nvidia-smi -L; python -c "import jax; print('jax', jax.__version__, jax.devices())"; } 2>&1 | tee "$out/regen-$part.log"
run() {  # run LIMIT_S CMD...
  local limit=$1; shift
  echo "## $(date -u +%H:%M:%S) timeout $limit: $*" | tee -a "$out/regen-$part.log"
  local t0=$SECONDS
  timeout "$limit" "$@" > out/gpu/last.out 2>> "$out/regen-$part.log"
  echo "## exit $? after $((SECONDS - t0)) s" | tee -a "$out/regen-$part.log"
}
if [ "$part" = A ]; then
  run 120 python -m analysis.afc_grounds --out docs/afc-grounds.md --csv docs/afc-grounds.csv
  run 60 python -m analysis.closed_loop_claims; cp out/gpu/last.out out/gpu/closed_loop_claims.md
  run 330 python -m analysis.pothole_presets --out docs/pothole-presets.md --csv out/gpu/presets --grid --mc 100 --mc-speeds 0.45,0.6,0.75 --mc-map docs/figures/pothole-mc-speeds.png
  files="docs/afc-grounds.md docs/afc-grounds.csv docs/pothole-presets.md docs/figures/pothole-mc-speeds.png out/gpu"
else
  run 300 python -m analysis.pothole_presets --out docs/pothole-montecarlo.md --csv out/gpu/mc2000 --skip-fig5 --mc 2000 --mc-presets improved --mc-map docs/figures/pothole-mc-map.png
  run 260 python -m analysis.pothole_convergence --out docs/pothole-convergence.md --csv out/gpu
  files="docs/pothole-montecarlo.md docs/figures/pothole-mc-map.png docs/pothole-convergence.md out/gpu"
fi
tar czf "$out/regen-$part.tar.gz" $files
