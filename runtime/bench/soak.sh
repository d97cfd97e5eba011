#!/usr/bin/env bash
# Control-loop soak: `runtime run` drives the shipped state policy (cartpole_swingup) at 500 Hz
# and 1 kHz for TICKS ticks each, with the default scheduling and with --rt (SCHED_FIFO,
# memory locked, pinned to the last CPU), on an idle machine and under load (one busy loop
# per CPU at normal priority, as a stand-in for the rest of a robot's processes). Prints one
# Markdown table (deadline misses, wake-up jitter percentiles, whole-tick p99.9) and keeps
# every run's JSON report and per-tick trace (CSV, for plotting) in OUT_DIR.
#
#   runtime/bench/soak.sh [OUT_DIR]        # default target/soak
#
# Environment: TICKS (100000), RATES ("500 1000"), LOADS ("idle busy"), MODES ("default rt"),
# RUNTIME (target/release/runtime, built if missing), MODEL (models/cartpole_swingup_state.onnx).
# Nothing else should run meanwhile (the numbers are the machine's, not the policy's). --rt
# needs CAP_SYS_NICE and CAP_IPC_LOCK (root, setcap, or rtprio/memlock limits); without them
# the rt rows fail with the fix named and the script stops.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
out=${1:-target/soak}
ticks=${TICKS:-100000}
rates=${RATES:-500 1000}
loads=${LOADS:-idle busy}
modes=${MODES:-default rt}
model=${MODEL:-models/cartpole_swingup_state.onnx}
runtime=${RUNTIME:-target/release/runtime}
command -v jq >/dev/null || { echo "soak: needs jq (apt-get install jq)" >&2; exit 1; }
[ -x "$runtime" ] || cargo build --release -q -p runtime-cli
mkdir -p "$out"
# cartpole: 1000 control steps per episode at the policy's action repeat 2.
episodes=$(( (ticks + 499) / 500 ))
last_cpu=$(( $(nproc) - 1 ))

hogs=()
start_load() {
  for _ in $(seq "$(nproc)"); do
    (while :; do :; done) &
    hogs+=($!)
  done
}
stop_load() {
  [ ${#hogs[@]} -gt 0 ] && kill "${hogs[@]}" 2>/dev/null
  hogs=()
}
trap stop_load EXIT

echo "| load | rate | mode | ticks | misses | skipped | jitter p50 µs | p99 µs | p99.9 µs | max µs | tick p99.9 µs |"
echo "|------|------|------|-------|--------|---------|---------------|--------|----------|--------|---------------|"
for load in $loads; do
  [ "$load" = busy ] && start_load
  for hz in $rates; do
    for mode in $modes; do
      name="${load}_${hz}hz_${mode}"
      rt=()
      [ "$mode" = rt ] && rt=(--rt --cpu "$last_cpu")
      "$runtime" run --model "$model" --hz "$hz" --episodes "$episodes" --json \
        --trace "$out/$name.csv" "${rt[@]}" >"$out/$name.json"
      jq -r --arg load "$load" --arg hz "$hz" --arg mode "$mode" '
        def us: . * 10000 | round / 10;
        # Jitter is measured on on-time ticks only: none at all reads as a dash, not 0.
        def jit(f): if .jitter.runs == 0 then "–" else (.jitter | f | us) end;
        (.stages[] | select(.name == "whole tick")) as $tick
        | "| \($load) | \($hz) Hz | \($mode) | \(.ticks) | \(.deadline_misses) | \(.skipped_deadlines) | \(jit(.p50_ms)) | \(jit(.p99_ms)) | \(jit(.p999_ms)) | \(jit(.max_ms)) | \($tick.p999_ms | us) |"
      ' "$out/$name.json"
    done
  done
  [ "$load" = busy ] && stop_load
done
echo "reports and per-tick traces in $out"
