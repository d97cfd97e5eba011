#!/usr/bin/env bash
# Bench-only: a venv (.venv-torch, ignored) holding PyPI's torch 2.11.0 (the libtorch the trainer
# links), for the bench scripts that run PyTorch or DrQ-v2's own code. Never used by the product
# or by `cargo test`.
# PyPI's Linux wheel is the CUDA build: `import torch` needs its CUDA library wheels even on a CPU,
# so pip installs them too (a few GB, once). Idempotent; prints the venv's python on its last line.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=.venv-torch
if [ ! -f "$venv/.complete" ]; then
  echo "setup_torch_venv: installing torch==2.11.0 into $venv (several GB, once)" >&2
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check torch==2.11.0 numpy
  touch "$venv/.complete"
fi
# DrQ-v2's published code (../shared/peers/drqv2) imports hydra, and omegaconf through its utils.
"$venv/bin/python" -c "import hydra" 2>/dev/null ||
  "$venv/bin/python" -m pip install -q --disable-pip-version-check hydra-core
echo "$PWD/$venv/bin/python"
