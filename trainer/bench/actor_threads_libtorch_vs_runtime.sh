#!/usr/bin/env bash
# Local actor threads on libtorch against the same threads on the runtime's native engine: one
# state run of cartpole_balance (12k frames, batch 128, hidden 256, 2 actor threads, evaluation
# every 2k frames over 5 episodes) with each trainer, one after the other, same seed. Prints
# the wall time, training frames/s and the evaluation curve of each. Not CI: about a minute.
#
# The libtorch threads are an older build's: check out a commit before 3b5cf7a (the one that
# put local actors on the runtime), `cargo build --release -p trainer`, copy target/release/trainer
# aside and give it as LIBTORCH_TRAINER.
#
# Environment: LIBTORCH_TRAINER (required), TRAINER (target/release/trainer), SEED (1).
set -euo pipefail
cd "$(dirname "$0")/../.."
old=${LIBTORCH_TRAINER:?give an older trainer build as LIBTORCH_TRAINER (see the comment above)}
new=${TRAINER:-target/release/trainer}
seed=${SEED:-1}
common=(--task cartpole_balance --obs state --frames 12000 --seed "$seed" --no-progress
        --set eval_every_frames=2000 --set eval_episodes=5 --set save_gif=false
        --set batch_size=128 --set hidden_dim=256 --actors 2)
curve() { awk -F, 'NR>1 {printf "%s:%.0f ", $1, $4} END {print ""}' "$1/eval.csv"; }  # frame:episode_return
rate() { awk -F, 'NR>1 {f=$1; w=$13} END {printf "%.0f", f / w}' "$1/train.csv"; }
for which in libtorch runtime; do
  bin=$new; [ "$which" = libtorch ] && bin=$old
  work=$(mktemp -d /tmp/d3rq-actor-threads.XXXXXX)
  start=$(date +%s.%N)
  dir=$("$bin" train "${common[@]}" --runs-dir "$work" 2>"$work/log" | tail -1)
  wall=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN {print b - a}')
  printf "seed %s, %s actor threads: wall %.1f s, training frames/s %s; %s\n" \
    "$seed" "$which" "$wall" "$(rate "$dir")" "$(curve "$dir")"
  rm -rf "$work"
done
