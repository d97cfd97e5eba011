#!/usr/bin/env bash
# Latency of d3rq's runtime (native engine), stock tract and onnxruntime on the same ONNX file,
# measured in the same run, one observation per call, printed as a table with ratios.
#
#   runtime/bench/compare_onnxruntime.sh [MODEL.onnx] [--threads N] [--runs N] [--rounds N]
#
# onnxruntime comes from PyPI into the ignored venv .venv-ort at the repository root (created
# on first use). With --rounds R > 1 the three engines run interleaved R times and the table
# shows the median of each statistic, which evens out load from other processes.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
model="$root/../shared/onnx-reference/drqv2_actor_u8_a6.onnx"
threads=1 runs=5000 rounds=1
while [ $# -gt 0 ]; do
  case "$1" in
    --threads) threads="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    -*) echo "unknown option $1" >&2; exit 2 ;;
    *) model="$1"; shift ;;
  esac
done
[ -f "$model" ] || { echo "model $model not found" >&2; exit 1; }

venv="$root/.venv-ort"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import onnxruntime, numpy" 2>/dev/null; then
  echo "compare: installing onnxruntime into $venv" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check onnxruntime numpy
fi

(cd "$root" && cargo build -q --release -p runtime --bin runtime)
bin="${CARGO_TARGET_DIR:-$root/target}/release/runtime"

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
for r in $(seq 1 "$rounds"); do
  "$bin" bench --model "$model" --runs "$runs" --threads "$threads" --seconds 1 --json > "$out/native.$r.json"
  "$bin" bench --model "$model" --runs "$runs" --engine tract --seconds 1 --json > "$out/tract.$r.json"
  "$venv/bin/python" "$here/ort_bench.py" --model "$model" --runs "$runs" --threads "$threads" > "$out/ort.$r.json"
done
"$venv/bin/python" - "$out" "$rounds" "$model" "$threads" <<'PY'
import json, statistics, sys
out, rounds, model, threads = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
keys = ["p50_ms", "p90_ms", "p99_ms", "p999_ms", "max_ms"]
def load(name):
    rs = [json.load(open(f"{out}/{name}.{r}.json")) for r in range(1, rounds + 1)]
    return {k: statistics.median(r[k] for r in rs) for k in keys}, rs[0]
nat, nat0 = load("native"); tr, _ = load("tract"); ort, ort0 = load("ort")
print(f"model {model}; {nat0['runs']} runs per engine, {rounds} round(s), median over rounds")
print(f"onnxruntime: {ort0['engine']}, intra_op_num_threads={threads}; d3rq runtime: {nat0['engine']} engine, one thread per observation")
print(f"{'':14}" + "".join(f"{k[:-3]:>10}" for k in keys))
for name, row in [("d3rq runtime", nat), ("tract 0.23", tr), ("onnxruntime", ort)]:
    print(f"{name:14}" + "".join(f"{row[k]:>10.4f}" for k in keys))
print(f"{'runtime/ort':14}" + "".join(f"{nat[k] / ort[k]:>10.2f}" for k in keys))
print(f"{'tract/ort':14}" + "".join(f"{tr[k] / ort[k]:>10.2f}" for k in keys))
PY
