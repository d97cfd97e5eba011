#!/usr/bin/env bash
# The paper's A/B on pixels (not CI): D3rQ (distributional critic) beside DrQ-v2's scalar critic,
# same task, seeds and D3RQ.md defaults, then `trainer compare` of all runs beside DrQ-v2's
# published curve. One seed per critic is what the project's 2-core CPU affords (≈ 2.5 h per
# 60k pixel frames); run more seeds on a bigger machine:
#
#   SEEDS="1 2 3 4 5" FRAMES=100000 trainer/bench/pixel_runs.sh /data/runs
#
# Environment: TASK (cartpole_balance), FRAMES (60000), SEEDS ("1"), CRITICS ("distributional
# scalar"), DEVICE (auto), TRAINER (target/release/trainer), AT (table frames, default every
# 20k), SEGMENT_MINUTES (0 = no limit: each run is stopped with SIGKILL after that long and the
# next invocation resumes it from its last checkpoint and saved replay, so runs can share a busy
# machine in slices). Runs go one after another: on a machine with spare cores, start several
# invocations with different SEEDS. Prints each run directory, then the comparison table; the
# plot is RUNS_DIR/TASK_compare.png, the table RUNS_DIR/TASK_compare.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
runs=${1:-runs/pixels}
task=${TASK:-cartpole_balance}
frames=${FRAMES:-60000}
seeds=${SEEDS:-1}
critics=${CRITICS:-distributional scalar}
device=${DEVICE:-auto}
minutes=${SEGMENT_MINUTES:-0}
trainer=${TRAINER:-target/release/trainer}
mkdir -p "$runs"
dirs=()
for critic in $critics; do
  for seed in $seeds; do
    marker="$runs/.${task}_${critic}_s$seed"
    if [ -f "$marker" ]; then
      args=(train --resume "$(cat "$marker")" --frames "$frames")
    else
      # replay_capacity: 1e5 transitions hold 200k frames, the whole of these runs (sampling is
      # the same as with 1e6), and keep each saved replay to ~2 GB.
      args=(train --task "$task" --critic "$critic" --seed "$seed" --frames "$frames"
            --device "$device" --runs-dir "$runs/$critic" --save-replay --no-progress
            --set checkpoint_every_frames=10000 --set replay_capacity=100000)
    fi
    log="$runs/.${task}_${critic}_s$seed.log"
    if [ "$minutes" -gt 0 ]; then
      timeout -s KILL "${minutes}m" "$trainer" "${args[@]}" >>"$log" 2>&1 || true
    else
      "$trainer" "${args[@]}" >>"$log" 2>&1
    fi
    if [ ! -f "$marker" ]; then
      ls -d "$runs/$critic/$task"/*_s"$seed" | tail -1 >"$marker"
    fi
    cat "$marker"
    dirs+=("$(cat "$marker")")
  done
done
reference="../shared/peers/drqv2/curves/dmc_$task.csv"
ref_args=()
[ -f "$reference" ] && ref_args=(--reference "$reference")
at_args=()
[ -n "${AT:-}" ] && at_args=(--at "$AT")
"$trainer" compare "${dirs[@]}" "${ref_args[@]}" "${at_args[@]}" \
  --out "$runs/${task}_compare.png" --csv "$runs/${task}_compare.csv"
