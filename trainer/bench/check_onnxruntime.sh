#!/usr/bin/env bash
# Does an exported d3rq policy load and compute the same actions in onnxruntime (from PyPI)
# as in d3rq's runtime (`runtime infer`) and in libtorch (the trainer's forward)?
#
#   trainer/bench/check_onnxruntime.sh [--count N] [--tolerance T]
#
# Exports a random pixel policy (walker_walk, u8[1,9,84,84] → 6 actions) and a random state
# policy (cartpole_swingup, f32[1,5] → 1 action) with `cargo run --example export_random`,
# runs N pseudo-random observations through all three and prints the max abs differences;
# exits non-zero if any exceeds the tolerance (default 1e-5). onnxruntime comes from PyPI into
# the ignored venv .venv-ort at the repository root (shared with runtime/bench, created on first
# use). Needs LIBTORCH (./scripts/setup prints it).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
count=100 tolerance=1e-5
while [ $# -gt 0 ]; do
  case "$1" in
    --count) count="$2"; shift 2 ;;
    --tolerance) tolerance="$2"; shift 2 ;;
    *) echo "unknown argument $1 (options: --count N, --tolerance T)" >&2; exit 2 ;;
  esac
done
export LIBTORCH="${LIBTORCH:-$root/.libtorch/torch}"
[ -d "$LIBTORCH/lib" ] || { echo "libtorch not found at $LIBTORCH: run ./scripts/setup or set LIBTORCH" >&2; exit 1; }

venv="$root/.venv-ort"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import onnxruntime, numpy" 2>/dev/null; then
  echo "check: installing onnxruntime into $venv" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check onnxruntime numpy
fi

(cd "$root" && cargo build -q --release -p runtime-cli && cargo build -q --release -p trainer --example export_random)
target="${CARGO_TARGET_DIR:-$root/target}/release"

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
status=0
for spec in "walker_walk pixels" "cartpole_swingup state"; do
  set -- $spec
  model="$out/$1_$2.onnx"
  OMP_WAIT_POLICY=PASSIVE "$target/examples/export_random" --task "$1" --obs "$2" --out "$model" --count "$count"
  "$venv/bin/python" "$here/check_onnxruntime.py" --model "$model" --runtime "$target/runtime" \
    --count "$count" --tolerance "$tolerance" || status=1
done
exit $status
