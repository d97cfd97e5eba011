#!/usr/bin/env bash
# Bench-only: one full D3rQ update (batch 256, pixels) in Rust (tch) and in PyTorch 2.11 in the
# same run, alternating rounds, with ratios. Extra arguments go to `trainer-lab bench-update`
# (e.g. --obs state, --variants bf16-cl, --rounds 6, --threads 2).
set -euo pipefail
cd "$(dirname "$0")/../.."
LIBTORCH=${LIBTORCH:-$(./scripts/setup | sed -n 's/^LIBTORCH=//p')}
export LIBTORCH
python=$(trainer/bench/setup_torch_venv.sh | tail -1)
cargo build --release -p trainer
target=${CARGO_TARGET_DIR:-target}
exec "$target/release/trainer-lab" bench-update --pytorch "$python" "$@"
