#!/usr/bin/env bash
# Bench-only: remakes the PyTorch-exported fixtures of runtime/tests/pytorch_exports.rs with
# PyTorch 2.11's own exporters (see pytorch_fixtures.py), or full-size files with --full.
#
#   runtime/bench/pytorch_fixtures.sh                 # into runtime/tests/fixtures/pytorch
#   runtime/bench/pytorch_fixtures.sh --full DIR      # DrQ-v2's full widths (12 MB files)
#
# torch comes from trainer/bench/setup_torch_venv.sh (.venv-torch); the exporters also need
# onnx and onnxscript, and the expected outputs onnxruntime, installed into the same venv.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
py="$("$root/trainer/bench/setup_torch_venv.sh" | tail -n 1)"
# The versions the committed fixtures were made with.
"$py" -c "import onnx, onnxscript, onnxruntime" 2>/dev/null ||
  "$py" -m pip install -q --disable-pip-version-check onnx==1.24.0 onnxscript==0.7.2 onnxruntime==1.32.0
if [ "${1:-}" = "--full" ]; then
  exec "$py" "$here/pytorch_fixtures.py" --full "${2:?--full needs an output folder}"
fi
exec "$py" "$here/pytorch_fixtures.py" "$root/runtime/tests/fixtures/pytorch"
