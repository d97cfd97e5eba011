#!/usr/bin/env bash
# How close a run's whole loop came to what its learner alone allows (issue #9 item 3), from
# its own logs: over the training rows with FROM < frame <= TO of each RUN_DIR's train.csv,
#   frames/s of the loop  = frames / wall seconds (evaluations included: they are part of it),
#   the learner's bound   = frames per update (action_repeat × update_every_steps, from the
#                           run's config.toml) × 1000 / the mean update time (the `update_ms`
#                           column, weighted by the updates of each row),
# and their ratio. Because both come from the same run, the ratio holds on a loaded machine
# too (a busier machine slows the update it is compared with); the frames/s themselves are
# only comparable between runs on a quiet machine.
#
# Usage: trainer/bench/loop_efficiency.sh [--from FRAME] [--to FRAME] RUN_DIR...
# (defaults: from the first row at or past the seed phase to the last row). Prints one
# Markdown table row per run.
set -euo pipefail
from="" to=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --from) from=$2; shift 2 ;;
    --to) to=$2; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) break ;;
  esac
done
[[ $# -gt 0 ]] || { echo "usage: $0 [--from FRAME] [--to FRAME] RUN_DIR..." >&2; exit 2; }

setting() { # setting FILE KEY: a number from config.toml
  awk -F' *= *' -v k="$2" '$1 == k {gsub(/"/, "", $2); print $2}' "$1"
}

echo "| run | actors | frames | wall s | loop frames/s | mean update ms | learner bound frames/s | loop / bound |"
echo "|---|---|---|---|---|---|---|---|"
for dir in "$@"; do
  csv=$dir/train.csv config=$dir/config.toml
  for f in "$csv" "$config"; do
    [[ -f $f ]] || { echo "$f: not found (is $dir a run directory?)" >&2; exit 1; }
  done
  head -1 "$csv" | grep -q ',update_ms' || {
    echo "$csv has no update_ms column: it was written by a trainer from before that column" >&2
    exit 1
  }
  repeat=$(setting "$config" action_repeat) every=$(setting "$config" update_every_steps)
  seed=$(setting "$config" seed_frames)
  # By default the stretch starts at the first row at or past the seed phase: the episodes
  # that row ends were collected (mostly) without updates, so they belong to the seed phase.
  awk -F, -v from="${from:-$seed}" -v explicit="${from:+1}" -v to="${to:-1e18}" \
      -v fpu="$((repeat * every))" -v run="$dir" '
    NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
    {
      frame = $col["frame"]; wall = $col["wall_s"]; upd = $col["updates"]
      ms = $col["update_ms"]
      if (explicit == "" && frame >= from && seed_end == "") seed_end = frame
      if (frame <= from || frame == seed_end) { f0 = frame; w0 = wall; u0 = upd; started = 1; next }
      if (frame > to || !started) next
      if (ms != "") { weighted += ms * (upd - u_prev_or(u0)); n += upd - u_prev_or(u0) }
      last_u = upd; f1 = frame; w1 = wall
      # Actors are counted from the rows (each names the actor whose episode it ends), not
      # from config.toml: that holds the settings of the last resume, and a run may be resumed
      # with another --actors.
      if (!($col["actor"] in seen)) { seen[$col["actor"]] = 1; actors++ }
    }
    function u_prev_or(u) { return last_u != "" ? last_u : u }
    END {
      if (f1 == "" || n == 0) {
        printf "%s: no training rows with updates after frame %d\n", run, from > "/dev/stderr"
        exit 1
      }
      fps = (f1 - f0) / (w1 - w0); ms = weighted / n; bound = fpu * 1000 / ms
      printf "| %s | %s | %d–%d | %.0f | %.2f | %.0f | %.2f | %.0f %% |\n",
        run, actors, f0, f1, w1 - w0, fps, ms, bound, 100 * fps / bound
    }' "$csv"
done
