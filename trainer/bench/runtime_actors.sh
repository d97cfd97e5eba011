#!/usr/bin/env bash
# Do actors on the runtime learn as libtorch's did? One state run of cartpole_balance (12k
# frames, batch 128, hidden 256, evaluation every 2k frames over 5 episodes) twice with the same
# seed: the learner with `--actors 0 --broker URL` and two `actor` processes (the acting core on
# the runtime's native engine, each policy version the learner's exported ONNX), and the learner
# with `--actors 2` (two in-process actor threads, on the runtime too since protocol 3; TRAINER
# of an older build gives its libtorch threads). Prints both evaluation curves (frame, return),
# the wall times and the updates each learner did (DrQ-v2's ratio: 2000 for 12k frames). Starts
# its own redis-server on a free loopback port. Not CI: minutes.
#
# Environment: TRAINER (target/release/trainer), ACTOR (target/release/actor), SEED (1),
# POLICY_EVERY (the actors' --policy-every, 1 s), WORK (a temporary directory).
set -euo pipefail
cd "$(dirname "$0")/../.."
trainer=${TRAINER:-target/release/trainer}
seed=${SEED:-1}
actor=${ACTOR:-target/release/actor}
policy_every=${POLICY_EVERY:-1}
work=${WORK:-$(mktemp -d /tmp/d3rq-runtime-actors.XXXXXX)}
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
redis-server --port "$port" --bind 127.0.0.1 --save "" --appendonly no --dir "$work" >/dev/null &
redis_pid=$!
trap 'kill $redis_pid 2>/dev/null; kill $(jobs -p) 2>/dev/null || true' EXIT
url="redis://127.0.0.1:$port/0"
for _ in $(seq 100); do redis-cli -p "$port" ping >/dev/null 2>&1 && break; sleep 0.1; done
common=(--task cartpole_balance --obs state --frames 12000 --seed "$seed" --no-progress
        --set eval_every_frames=2000 --set eval_episodes=5 --set save_gif=false
        --set batch_size=128 --set hidden_dim=256)
curve() { awk -F, 'NR>1 {printf "%s:%.0f ", $1, $4} END {print ""}' "$1/eval.csv"; }  # frame:episode_return
updates() { awk -F, 'NR==1 {for (i = 1; i <= NF; i++) if ($i == "updates") c = i} END {print $c}' "$1/train.csv"; }

start=$(date +%s.%N)
"$trainer" train "${common[@]}" --actors 0 --broker "$url" --runs-dir "$work/runtime" \
  >"$work/runtime.out" 2>"$work/runtime.log" &
learner=$!
"$actor" --broker "$url" --policy-every "$policy_every" 2>"$work/actor1.log" >/dev/null &
a1=$!
"$actor" --broker "$url" --policy-every "$policy_every" 2>"$work/actor2.log" >/dev/null &
a2=$!
wait $learner
runtime_wall=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN {print b - a}')
wait $a1 $a2 || true
runtime_dir=$(tail -1 "$work/runtime.out")

start=$(date +%s.%N)
local_dir=$("$trainer" train "${common[@]}" --actors 2 --runs-dir "$work/local" 2>"$work/local.log" | tail -1)
local_wall=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN {print b - a}')

echo "seed $seed; evaluation return by frame (5 episodes each)"
printf "2 runtime actors (remote, --actors 0 --broker), %.0f s, %s updates: %s\n" "$runtime_wall" "$(updates "$runtime_dir")" "$(curve "$runtime_dir")"
printf "2 local actor threads (--actors 2), %.0f s, %s updates: %s\n" "$local_wall" "$(updates "$local_dir")" "$(curve "$local_dir")"
rm -rf "$work"
