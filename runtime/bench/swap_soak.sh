#!/usr/bin/env bash
# New policy versions in a running loop: `runtime run --watch` drives the shipped state policy
# (cartpole_swingup) at RATE Hz for EPISODES episodes (500 ticks each) while the model file is
# replaced SWAPS times (a copy renamed over it, one per episode: a new version, the same
# weights, so only the swapping shows), against the same loop without --watch in the same
# run. Prints one Markdown table (deadline misses, whole-tick and wake-up-jitter percentiles,
# versions taken) and the time each version took from its rename to being offered (the poll,
# then load, contract check and first action on the watcher's thread; the loop takes it at
# its next tick). Reports, traces and the watcher's log in OUT_DIR.
#
#   runtime/bench/swap_soak.sh [OUT_DIR]        # default target/swap-soak
#
# With SOURCE=follow the versions come from a broker instead: a redis-server on a free
# loopback port, a stand-in learner publishing the same file as versions 1, 2, … once per
# episode (`runtime-cli/examples/publish_versions.rs`), and `runtime run --follow` (reading the
# version every 0.1 s); the time printed is then publish → offered.
#
# Environment: RATE (500), EPISODES (22), SWAPS (20), SOURCE (watch | follow), RT (0; 1: both
# loops with --rt --cpu on the last CPU, the watcher staying at normal priority), RUNTIME
# (target/release/runtime, built if missing), MODEL (models/cartpole_swingup_state.onnx).
# Nothing else should run meanwhile.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
out=${1:-target/swap-soak}
rate=${RATE:-500}
episodes=${EPISODES:-22}
swaps=${SWAPS:-20}
model=${MODEL:-models/cartpole_swingup_state.onnx}
runtime=${RUNTIME:-target/release/runtime}
rt=()
[ "${RT:-0}" = 1 ] && rt=(--rt --cpu "$(( $(nproc) - 1 ))")
command -v jq >/dev/null || { echo "swap_soak: needs jq (apt-get install jq)" >&2; exit 1; }
[ -x "$runtime" ] || cargo build --release -q -p runtime-cli
mkdir -p "$out"
watched="$out/watched.onnx"
cp "$model" "$watched"
episode_s=$(awk -v r="$rate" 'BEGIN { print 500 / r }')

row() {
  jq -r --arg what "$1" '
    def us: . * 10000 | round / 10;
    (.stages[] | select(.name == "whole tick")) as $tick
    | "| \($what) | \(.ticks) | \(.deadline_misses) | \($tick.p50_ms | us) | \($tick.p99_ms | us) | \($tick.p999_ms | us) | \($tick.max_ms | us) | \(.jitter.p99_ms | us) | \(.jitter.p999_ms | us) | \(.versions_taken) |"
  ' "$2"
}

"$runtime" run --model "$watched" --hz "$rate" --episodes "$episodes" --json "${rt[@]}" \
  --trace "$out/plain.csv" >"$out/plain.json"

if [ "${SOURCE:-watch}" = follow ]; then
  cargo build --release -q -p runtime-cli --example publish_versions
  port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  mkdir -p "$out/redis"
  redis-server --port "$port" --bind 127.0.0.1 --save "" --appendonly no --dir "$out/redis" >/dev/null &
  redis=$!
  trap 'kill "$redis" 2>/dev/null' EXIT
  until redis-cli -p "$port" ping >/dev/null 2>&1; do sleep 0.05; done
  url="redis://127.0.0.1:$port/0"
  # The first version one episode after the loop starts (it starts a second after the run).
  first=$(awk -v e="$episode_s" 'BEGIN { print e + 1 }')
  "${CARGO_TARGET_DIR:-target}/release/examples/publish_versions" "$url" "$model" "$swaps" "$episode_s" "$first" \
    >"$out/published.txt" &
  publisher=$!
  sleep 1   # the run exists before the loop looks for it
  "$runtime" run --model "$watched" --follow "$url" --follow-every 0.1 --hz "$rate" \
    --episodes "$episodes" --json "${rt[@]}" --trace "$out/watch.csv" >"$out/watch.json" 2>"$out/watch.log" &
  loop=$!
  wait "$publisher"
  wait "$loop"
  sed -n 's/^published [0-9]* at //p' "$out/published.txt" >"$out/renames.txt"
  what="--follow, $swaps published versions"
  since="publish"
  offered='s/.*--follow: offered version [0-9]* at \([0-9.]*\).*/\1/p'
else
  "$runtime" run --model "$watched" --watch --hz "$rate" --episodes "$episodes" --json "${rt[@]}" \
    --trace "$out/watch.csv" >"$out/watch.json" 2>"$out/watch.log" &
  loop=$!
  # The first episode runs on version 0; then one replacement per episode.
  sleep "$episode_s"
  : >"$out/renames.txt"
  for i in $(seq "$swaps"); do
    cp "$model" "$out/next.onnx"
    date +%s.%N >>"$out/renames.txt"
    mv "$out/next.onnx" "$watched"
    sleep "$episode_s"
  done
  wait "$loop"
  what="--watch, $swaps replacements"
  since="rename"
  offered='s/.*offered as version [0-9]* at \([0-9.]*\).*/\1/p'
fi

echo "| loop at $rate Hz${rt:+ (--rt)} | ticks | misses | tick p50 µs | p99 µs | p99.9 µs | max µs | jitter p99 µs | p99.9 µs | versions taken |"
echo "|---|---|---|---|---|---|---|---|---|---|"
row "plain" "$out/plain.json"
row "$what" "$out/watch.json"
# Rename (or publish) → offered: the watcher prints the wall time of each offer.
paste "$out/renames.txt" <(sed -n "$offered" "$out/watch.log") |
  awk -v since="$since" 'NF == 2 { d = ($2 - $1) * 1000; s += d; if (d > m) m = d; n++ }
       END { if (n) printf "%s → offered: %d versions, mean %.1f ms, max %.1f ms (polled every 100 ms)\n", since, n, s / n, m }'
grep -o 'loaded and checked in [0-9.]* ms' "$out/watch.log" |
  awk '{ s += $5; if ($5 > m) m = $5; n++ } END { if (n) printf "load + contract check + first action: mean %.1f ms, max %.1f ms\n", s / n, m }'
echo "reports, traces and the watcher's log in $out"
