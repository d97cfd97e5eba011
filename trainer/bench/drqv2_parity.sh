#!/usr/bin/env bash
# Bench-only (not CI): is our DrQ-v2 (`--critic scalar`) update DrQ-v2's own? `trainer
# parity-bundle` records a few of our updates on real pixel batches (random-action episodes of
# TASK): initial weights, each batch before augmentation, our shifts and noise, our losses, the
# weights after the first and the last update. drqv2_parity.py replays them through the
# published `DrQV2Agent.update` (../shared/peers/drqv2) in float32 and in float64, and prints
# how far each float32 update (ours, DrQ-v2's) is from the float64 answer. D3rQ's distributional
# critic shares everything else with this path (encoder, augmentation, actor, Adam, EMA).
#
#   trainer/bench/drqv2_parity.sh [OUT_DIR]   # TASK (cartpole_swingup), UPDATES (5), BATCH
#                                             # (256), THREADS (2), VARIANT (train's default)
# Writes OUT_DIR (runs/parity)/parity_bundle.npz (≈ 32 MB per update) and parity.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-runs/parity}
threads=${THREADS:-2}
LIBTORCH=${LIBTORCH:-$(./scripts/setup | sed -n 's/^LIBTORCH=//p')}
export LIBTORCH
python=$(trainer/bench/setup_torch_venv.sh | tail -1)
cargo build --release -p trainer
lab=${CARGO_TARGET_DIR:-target}/release/trainer-lab
mkdir -p "$out"
"$lab" parity-bundle --task "${TASK:-cartpole_swingup}" --updates "${UPDATES:-5}" \
  --batch "${BATCH:-256}" --threads "$threads" ${VARIANT:+--variant "$VARIANT"} \
  --out "$out/parity_bundle.npz"
"$python" trainer/bench/drqv2_parity.py "$out/parity_bundle.npz" --threads "$threads" \
  --csv "$out/parity.csv"
