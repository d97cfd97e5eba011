#!/usr/bin/env bash
# Bench-only (not CI): DrQ-v2's own update (its published code, ../shared/peers/drqv2, through
# drqv2_update.py) beside ours (`trainer-lab profile-update`, the default variant for this CPU), on
# the same machine in one run, alternating, each with glibc's allocator defaults and with the
# freed-memory settings `trainer` applies at start (for PyTorch through glibc's environment
# tunables, which set the same two thresholds). Prints one line per measurement, then the table.
#
#   trainer/bench/drqv2_vs_ours.sh [ROUNDS]      # THREADS (2), AUTOCAST (none | bf16)
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-2}
threads=${THREADS:-2}
autocast=${AUTOCAST:-none}
LIBTORCH=${LIBTORCH:-$(./scripts/setup | sed -n 's/^LIBTORCH=//p')}
export LIBTORCH
python=$(trainer/bench/setup_torch_venv.sh | tail -1)
cargo build --release -p trainer
lab=${CARGO_TARGET_DIR:-target}/release/trainer-lab
keep=(env MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=2147483647)
ours() { "$lab" profile-update --threads "$threads" | sed -n 's/^| whole update | \([0-9.]*\) .*/\1/p'; }
# peer [env VAR=VALUE...]: the peer's median, its process started with that environment.
peer() { "$@" "$python" trainer/bench/drqv2_update.py --threads "$threads" --autocast "$autocast" |
  sed -n 's/.*"median_ms": \([0-9.]*\).*/\1/p'; }
declare -A ms
for r in $(seq "$rounds"); do
  ms[ours_default]+="$(D3RQ_KEEP_FREED_MEMORY=0 ours) "
  ms[peer_default]+="$(peer env) "
  ms[ours_kept]+="$(ours) "
  ms[peer_kept]+="$(peer "${keep[@]}") "
  echo "round $r: ${ms[*]}" >&2
done
median() { tr ' ' '\n' | grep . | sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
echo "| allocator | ours (profile-update), ms | DrQ-v2's own update (autocast $autocast), ms | DrQ-v2 / ours |"
echo "|---|---|---|---|"
for k in default kept; do
  o=$(echo "${ms[ours_$k]}" | median); p=$(echo "${ms[peer_$k]}" | median)
  echo "| $k | $o (${ms[ours_$k]% }) | $p (${ms[peer_$k]% }) | $(awk "BEGIN {printf \"%.2f\", $p / $o}")× |"
done
