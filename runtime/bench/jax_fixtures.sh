#!/usr/bin/env bash
# Bench-only: a venv (.venv-jax, ignored) holding jax2onnx with the JAX, Flax, onnx and
# onnxruntime it resolves to, then `jax_fixtures.py` run into runtime/tests/fixtures/jax (the
# fixtures of runtime/tests/jax_exports.rs). Never used by the product or by `cargo test`.
# Idempotent: the venv is made once (CPU-only jaxlib, a few hundred MB).
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=.venv-jax
if [ ! -f "$venv/.complete" ]; then
  echo "jax_fixtures: installing jax2onnx 0.17.1 into $venv (once)" >&2
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check \
    jax2onnx==0.17.1 jax==0.10.2 jaxlib==0.10.2 flax==0.12.8 onnx==1.24.0 onnx-ir==1.2.0 \
    onnxruntime==1.32.0 numpy==2.4.6
  touch "$venv/.complete"
fi
# CPU only, and quiet about the absent accelerator.
JAX_PLATFORMS=cpu "$venv/bin/python" runtime/bench/jax_fixtures.py runtime/tests/fixtures/jax
