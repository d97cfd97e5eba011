#!/usr/bin/env bash
# Side-by-side benchmark: our `dmc bench` against dm_control on the same machine, in one run.
# Bench only (not part of the product or the tests). dm_control 1.0.7 on MuJoCo 2.2.2 needs
# Python 3.10 (MuJoCo 2.2.2 has no wheel for newer Pythons); set PYTHON310 to one, or have pyenv's.
# Usage: bench/compare_dm_control.sh [--tasks a,b] [--seconds S]
set -euo pipefail
cd "$(dirname "$0")/.."
tasks="cartpole_swingup,walker_walk,cheetah_run,reacher_easy"
seconds=0.4
while [ $# -gt 0 ]; do
  case "$1" in
    --tasks) tasks="$2"; shift 2;;
    --seconds) seconds="$2"; shift 2;;
    *) echo "unknown argument $1" >&2; exit 2;;
  esac
done

py=${PYTHON310:-}
if [ -z "$py" ]; then
  for c in python3.10 "$HOME"/.pyenv/versions/3.10*/bin/python3.10; do
    if command -v "$c" >/dev/null 2>&1 && "$c" --version >/dev/null 2>&1; then py=$c; break; fi
  done
fi
[ -n "$py" ] || { echo "needs Python 3.10 for MuJoCo 2.2.2's wheel: set PYTHON310=/path/to/python3.10" >&2; exit 1; }
venv=.venv-dmcontrol
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import dm_control" 2>/dev/null; then
  "$py" -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check "dm-control==1.0.7" "mujoco==2.2.2" "numpy<2" "pyopengl"
fi

./scripts/setup >/dev/null
cargo build --release -q -p dmc --bin dmc
ours=$(./target/release/dmc bench --json --tasks "$tasks" --seconds "$seconds" --workers 1 --only physics,render,state,pixels)
theirs=$(MUJOCO_GL=osmesa "$venv/bin/python" bench/dm_control_bench.py --tasks "$tasks" --seconds "$seconds")
python3 bench/ratio_table.py "$ours" "$theirs"
