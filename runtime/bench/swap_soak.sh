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
# Environment: RATE (500), EPISODES (22), SWAPS (20), RT (0; 1: both loops with --rt --cpu on
# the last CPU, the watcher staying at normal priority), RUNTIME (target/release/runtime, built
# if missing), MODEL (models/cartpole_swingup_state.onnx). Nothing else should run meanwhile.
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

echo "| loop at $rate Hz${rt:+ (--rt)} | ticks | misses | tick p50 µs | p99 µs | p99.9 µs | max µs | jitter p99 µs | p99.9 µs | versions taken |"
echo "|---|---|---|---|---|---|---|---|---|---|"
row "plain" "$out/plain.json"
row "--watch, $swaps replacements" "$out/watch.json"
# Rename → offered: the watcher prints the wall time of each offer.
paste "$out/renames.txt" <(sed -n 's/.*offered as version [0-9]* at \([0-9.]*\).*/\1/p' "$out/watch.log") |
  awk 'NF == 2 { d = ($2 - $1) * 1000; s += d; if (d > m) m = d; n++ }
       END { if (n) printf "rename → offered: %d versions, mean %.1f ms, max %.1f ms (poll every 100 ms)\n", n, s / n, m }'
grep -o 'loaded and checked in [0-9.]* ms' "$out/watch.log" |
  awk '{ s += $5; if ($5 > m) m = $5; n++ } END { if (n) printf "load + contract check + first action: mean %.1f ms, max %.1f ms\n", s / n, m }'
echo "reports, traces and the watcher's log in $out"
