#!/usr/bin/env bash
# The paper's A/B on pixels (not CI): D3rQ (distributional critic) beside DrQ-v2's scalar critic,
# same task, seeds and D3RQ.md defaults, then `trainer compare` of all runs beside DrQ-v2's
# published curve. One seed per critic is what the project's 2-core CPU affords (≈ 2.5 h per
# 60k pixel frames); run more seeds on a bigger machine:
#
#   SEEDS="1 2 3 4 5" FRAMES=100000 trainer/bench/pixel_runs.sh /data/runs
#
# Environment: TASK (cartpole_balance), FRAMES (60000), SEEDS ("1"), CRITICS ("distributional
# scalar"), ACTORS (1; with more, the update-to-data ratio stays DrQ-v2's and each run's files
# are named `_aN`), DEVICE (auto), TRAINER (target/release/trainer), AT (table frames, default
# every 20k), SEGMENT_MINUTES (0 = no limit: each run is sent SIGTERM after that long, on which
# it checkpoints where it is and exits (SIGKILL 10 minutes later if it has not), and the next
# invocation resumes it from that checkpoint and saved replay, so runs can share a busy
# machine in slices). Runs go one after another: on a machine with spare cores,
# start several invocations with different SEEDS. Prints each run directory, then the
# comparison table; the plot is RUNS_DIR/TASK_compare.png, the table RUNS_DIR/TASK_compare.csv;
# then `trainer report` over the seeds by critic (RUNS_DIR/TASK_report.{png,csv}, its profile
# RUNS_DIR/TASK_report_profile.png, its Markdown table on stdout).
set -euo pipefail
cd "$(dirname "$0")/../.."
runs=${1:-runs/pixels}
task=${TASK:-cartpole_balance}
frames=${FRAMES:-60000}
seeds=${SEEDS:-1}
critics=${CRITICS:-distributional scalar}
device=${DEVICE:-auto}
actors=${ACTORS:-1}
minutes=${SEGMENT_MINUTES:-0}
trainer=${TRAINER:-target/release/trainer}
mkdir -p "$runs"
dirs=()
# Seeds outer, critics inner: a study stopped part-way has both critics for every seed it did.
for seed in $seeds; do
  for critic in $critics; do
    name="${task}_${critic}_s$seed"
    [ "$actors" = 1 ] || name="${name}_a$actors"
    marker="$runs/.$name"
    # A marker names the run to resume; one whose run stopped before its first checkpoint
    # has nothing to resume, so that run starts again.
    if [ -f "$marker" ] && [ ! -f "$(cat "$marker")/checkpoint.d3rq" ]; then
      rm -f "$marker"
    fi
    if [ -f "$marker" ]; then
      args=(train --resume "$(cat "$marker")" --frames "$frames")
    else
      # replay_capacity: 1e5 transitions hold 200k frames, the whole of these runs (sampling is
      # the same as with 1e6), and keep each saved replay to ~2 GB.
      args=(train --task "$task" --critic "$critic" --seed "$seed" --frames "$frames"
            --device "$device" --actors "$actors" --runs-dir "$runs/$critic" --save-replay --no-progress
            --set checkpoint_every_frames=5000 --set replay_capacity=100000)
    fi
    log="$runs/.$name.log"
    seen=0
    [ -f "$log" ] && seen=$(wc -l <"$log")
    if [ "$minutes" -gt 0 ]; then
      timeout -s TERM -k 10m "${minutes}m" "$trainer" "${args[@]}" >>"$log" 2>&1 &
    else
      "$trainer" "${args[@]}" >>"$log" 2>&1 &
    fi
    pid=$!
    # The marker is written as soon as the run directory exists (the trainer's first line,
    # `run DIR`), so a run interrupted by anything (session end, reboot) can be resumed.
    while [ ! -f "$marker" ] && kill -0 "$pid" 2>/dev/null; do
      dir=$(tail -n +"$((seen + 1))" "$log" | sed -n 's/^run //p' | tail -1)
      [ -n "$dir" ] && [ -d "$dir" ] && echo "$dir" >"$marker"
      sleep 1
    done
    status=0
    wait "$pid" || status=$?
    # The segment's end (timeout: 124, or 137 after the SIGKILL) is expected; any other failure
    # stops the script.
    if [ "$minutes" -gt 0 ]; then
      [ "$status" -eq 0 ] || [ "$status" -eq 137 ] || [ "$status" -eq 124 ] || exit "$status"
    else
      [ "$status" -eq 0 ] || exit "$status"
    fi
    if [ ! -f "$marker" ]; then
      dir=$(tail -n +"$((seen + 1))" "$log" | sed -n 's/^run //p' | tail -1)
      [ -n "$dir" ] && [ -d "$dir" ] || { echo "no run directory in $log" >&2; exit 1; }
      echo "$dir" >"$marker"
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
# Interval estimates over the seeds, grouped by critic, beside DrQ-v2's published seeds.
"$trainer" report "${dirs[@]}" --group-by critic "${ref_args[@]}" \
  --out "$runs/${task}_report.png" --csv "$runs/${task}_report.csv"
