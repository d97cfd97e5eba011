#!/usr/bin/env bash
# Remote actors through Redis against in-process actors on this machine (not CI): the same
# state run (cartpole_balance, 2 actors, DrQ-v2's update-to-data ratio) once with `--actors 2`
# and once with `--actors 0 --broker URL` plus two `actor` processes, then
# `trainer-lab bench-broker` (bytes per step on the wire, zstd ratio, episodes/s through the broker,
# the learner's ingest cost) for pixel and state episodes. Starts its own redis-server on a free
# loopback port (no persistence) and removes it at the end. Run it with nothing else running.
#
# Environment: TRAINER (target/release/trainer), TRAINER_LAB (target/release/trainer-lab), ACTOR (target/release/actor), FRAMES (20000),
# WORK (a temporary directory).
set -euo pipefail
cd "$(dirname "$0")/../.."
trainer=${TRAINER:-target/release/trainer}
lab=${TRAINER_LAB:-target/release/trainer-lab}
actor=${ACTOR:-target/release/actor}
frames=${FRAMES:-20000}
work=${WORK:-$(mktemp -d /tmp/d3rq-broker-bench.XXXXXX)}
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
redis-server --port "$port" --bind 127.0.0.1 --save "" --appendonly no --dir "$work" >/dev/null &
redis_pid=$!
trap 'kill $redis_pid 2>/dev/null; kill $(jobs -p) 2>/dev/null || true' EXIT
url="redis://127.0.0.1:$port/0"
for _ in $(seq 100); do redis-cli -p "$port" ping >/dev/null 2>&1 && break; sleep 0.1; done

# Small networks (batch 32, hidden 64): the runs measure acting and transport, not the update.
common=(--task cartpole_balance --obs state --frames "$frames" --no-progress
        --set seed_frames=4000 --set eval_every_frames=1000000 --set eval_episodes=1
        --set save_gif=false --set batch_size=32 --set hidden_dim=64)
# frames/s of a run: training frames over the wall time of its last training row.
rate() { awk -F, 'NR>1 {f=$1; w=$13} END {printf "%.0f", f / w}' "$1/train.csv"; }

start=$(date +%s.%N)
local_dir=$("$trainer" train "${common[@]}" --actors 2 --runs-dir "$work/local" 2>"$work/local.log" | tail -1)
local_wall=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN {print b - a}')

start=$(date +%s.%N)
"$trainer" train "${common[@]}" --actors 0 --broker "$url" --runs-dir "$work/remote" \
  >"$work/remote.out" 2>"$work/remote.log" &
learner=$!
"$actor" --broker "$url" 2>"$work/actor1.log" >/dev/null &
actor1=$!
"$actor" --broker "$url" 2>"$work/actor2.log" >/dev/null &
actor2=$!
wait $learner
remote_wall=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN {print b - a}')
remote_dir=$(tail -1 "$work/remote.out")
wait $actor1 $actor2

echo "| cartpole_balance, state, $frames frames, 2 actors | wall s (whole command) | training frames/s (train.csv) |"
echo "|---|---|---|"
printf "| in-process actors (\`--actors 2\`) | %.1f | %s |\n" "$local_wall" "$(rate "$local_dir")"
printf "| remote actors (\`--actors 0 --broker\`, 2 \`actor\`) | %.1f | %s |\n" "$remote_wall" "$(rate "$remote_dir")"
grep '^broker: ' "$work/remote.log" || true
echo
"$lab" bench-broker --broker "$url"
rm -rf "$work"
