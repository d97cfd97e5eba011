#!/usr/bin/env bash
# Bench-only (not CI): are `trainer report`'s statistics rliable's? DrQ-v2's ten published seeds
# on one task become ten run directories (a resolved config.toml from `trainer config` and an
# eval.csv of that seed's curve; seeds 1–5 with the distributional critic, 6–10 with the scalar
# one, so there are two groups and an improvement to estimate); `trainer report` reports them,
# and rliable (PyPI, in .venv-rliable) computes the same estimates from the published CSV
# directly. Point estimates must agree to rounding; intervals come from two different random
# streams, so they agree to the bootstrap's own noise (printed as the largest gap).
#
#   trainer/bench/report_vs_rliable.sh [TASK]     # cartpole_balance; RESAMPLES (10000)
set -euo pipefail
cd "$(dirname "$0")/../.."
task=${1:-cartpole_balance}
resamples=${RESAMPLES:-10000}
curves=../shared/peers/drqv2/curves/dmc_$task.csv
venv=.venv-rliable
if [ ! -f "$venv/.complete" ]; then
  echo "report_vs_rliable: installing rliable into $venv (once)" >&2
  python3 -m venv "$venv"
  # arch 7.2 (rliable's bootstrap) does not import with pandas 3
  "$venv/bin/python" -m pip install -q --disable-pip-version-check rliable==1.2.0 "pandas<3"
  touch "$venv/.complete"
fi
export LIBTORCH=${LIBTORCH:-$PWD/.libtorch/torch}  # scripts/setup put it there
cargo build --release -q -p trainer
trainer=${CARGO_TARGET_DIR:-target}/release/trainer
out=$(mktemp -d)
for seed in $(seq 1 10); do
  critic=distributional
  [ "$seed" -gt 5 ] && critic=scalar
  dir="$out/runs/$task/published_s$seed"
  mkdir -p "$dir"
  "$trainer" config --task "$task" --set seed="$seed" --set critic="\"$critic\"" > "$dir/config.toml"
  awk -F, -v s="$seed" 'NR == 1 { print "frame,episode_return" } NR > 1 && $4 == s { print $5 "," $6 }' \
    "$curves" > "$dir/eval.csv"
done
"$trainer" report "$out/runs/$task" --resamples "$resamples" --csv "$out/ours.csv" \
  --out "$out/report.png" > "$out/report.md"
"$venv/bin/python" trainer/bench/report_vs_rliable.py "$curves" "$out/ours.csv" --resamples "$resamples"
echo "report_vs_rliable: files in $out"
