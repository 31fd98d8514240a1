#!/usr/bin/env bash
# Session 12 on the GPU machine (device tool, repository root, no network, jax with CUDA in the image):
# the README's GPU route for an image that already has a CUDA build of JAX, as a user would take it:
# a virtual environment over the image's packages, afcjax installed editable without dependencies,
# then the main job (Fig. 5) on the GPU; its fig5.md is compared with the CPU's by the caller.
set -u -o pipefail
out=${1:?output folder}
log="$out/s12.log"
step() { echo "## $(date -u +%H:%M:%S) $*" | tee -a "$log"; local t0=$SECONDS; "$@" 2>&1 | tail -25 | tee -a "$log";
  echo "## exit ${PIPESTATUS[0]} after $((SECONDS - t0)) s" | tee -a "$log"; }
step nvidia-smi -L
step python -m venv --system-site-packages /tmp/venv
# The image's python is itself a virtual environment (/opt/torch/.venv, session 13): --system-site-packages
# reaches only the base interpreter's packages, not its CUDA JAX, so the new environment also reads the
# current one's site-packages through a .pth file.
step sh -c 'python -c "import site; print(\"\n\".join(site.getsitepackages()))" > "$(/tmp/venv/bin/python -c "import site; print(site.getsitepackages()[0])")/outer-environment.pth"'
step /tmp/venv/bin/python -m pip install --no-deps --no-build-isolation -e .
step /tmp/venv/bin/python -c "import jax, jaxlib, afcjax; print('jax', jax.__version__, 'jaxlib', jaxlib.__version__, jax.devices())"
step /tmp/venv/bin/afcjax reproduce fig5 --out "$out/fig5"
step /tmp/venv/bin/afcjax reproduce fig5 --out "$out/fig5-again"   # warm: compile cache of the process only
