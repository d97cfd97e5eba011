#!/usr/bin/env bash
# Benchmark runs of issue item 9 (not CI): state-mode cartpole_swingup for 200k frames with the
# distributional critic and, beside it, the scalar DrQ-v2 critic; D3RQ.md's defaults otherwise.
# Each run is resumable: SEGMENT_MINUTES (default 0 = no limit) stops it after that long with
# SIGTERM (it checkpoints where it is and exits; SIGKILL 10 minutes later if it has not) and
# the next invocation resumes it, so the runs can share a busy machine in slices.
# --save-replay keeps the replay across slices.
# Usage: trainer/bench/learning_runs.sh [RUNS_DIR]     (prints each run directory)
set -euo pipefail
cd "$(dirname "$0")/../.."
runs=${1:-runs/bench}
minutes=${SEGMENT_MINUTES:-0}
trainer=${TRAINER:-target/release/trainer}
for critic in distributional scalar; do
  marker="$runs/.cartpole_swingup_state_$critic"
  if [ -f "$marker" ]; then
    dir=$(cat "$marker")
    args=(train --resume "$dir")
  else
    args=(train --task cartpole_swingup --obs state --critic "$critic" --frames 200000 \
          --runs-dir "$runs/$critic" --save-replay --set checkpoint_every_frames=10000)
  fi
  if [ "$minutes" -gt 0 ]; then
    mkdir -p "$runs"
    timeout -s TERM -k 10m "${minutes}m" "$trainer" "${args[@]}" > "$runs/.last_$critic.out" || true
  else
    mkdir -p "$runs"
    "$trainer" "${args[@]}" > "$runs/.last_$critic.out"
  fi
  if [ ! -f "$marker" ]; then
    ls -d "$runs/$critic"/cartpole_swingup/* | tail -1 > "$marker"
  fi
  cat "$marker"
done
