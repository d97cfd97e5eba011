#!/usr/bin/env bash
# Latency of d3rq's runtime (native engine, on each kernel path this CPU has: AVX-512, AVX2,
# portable), stock tract and onnxruntime on the same ONNX file, measured in the same run, one
# observation per call, printed as a table with ratios.
#
#   runtime/bench/compare_onnxruntime.sh [MODEL.onnx] [--threads N] [--runs N] [--rounds N]
#                                        [--paths "avx512 avx2 portable"]
#                                        [--dense-weights "f32 bf16"]
#
# --dense-weights: the native engine's dense-weight storage(s) to run, each on every path
# (default f32; bf16 is the opt-in approximate mode, see runtime/README "bf16 dense weights").
#
# --threads N: threads computing each observation, for both: onnxruntime's
# intra_op_num_threads and the d3rq runtime's --intra-threads (its latency mode); stock tract
# always computes an observation on one thread.
#
# The portable kernels are an order of magnitude slower: they run 2000 calls (the fewest a
# p99.9 takes) whatever --runs says.
# onnxruntime comes from PyPI into the ignored venv .venv-ort at the repository root (created
# on first use). With --rounds R > 1 the three engines run interleaved R times and the table
# shows the median of each statistic, which evens out load from other processes.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
model="$root/../shared/onnx-reference/drqv2_actor_u8_a6.onnx"
threads=1 runs=5000 rounds=1 weights=f32
paths=""
grep -qw avx512f /proc/cpuinfo && paths="avx512"
grep -qw avx2 /proc/cpuinfo && grep -qw fma /proc/cpuinfo && paths="$paths avx2"
paths="$paths portable"
while [ $# -gt 0 ]; do
  case "$1" in
    --paths) paths="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --dense-weights) weights="$2"; shift 2 ;;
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

(cd "$root" && cargo build -q --release -p runtime-cli)
bin="${CARGO_TARGET_DIR:-$root/target}/release/runtime"

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
for r in $(seq 1 "$rounds"); do
  for isa in $paths; do
    for w in $weights; do
      n="$runs"; [ "$isa" = portable ] && n=2000
      D3RQ_RUNTIME_ISA="$isa" "$bin" bench --model "$model" --runs "$n" --intra-threads "$threads" \
        --dense-weights "$w" --seconds 1 --engine native --json > "$out/native-$isa-$w.$r.json"
    done
  done
  "$bin" bench --model "$model" --runs "$runs" --engine tract --seconds 1 --json > "$out/tract.$r.json"
  "$venv/bin/python" "$here/ort_bench.py" --model "$model" --runs "$runs" --threads "$threads" > "$out/ort.$r.json"
done
"$venv/bin/python" - "$out" "$rounds" "$model" "$threads" "$weights" $paths <<'PY'
import json, statistics, sys
out, rounds, model, threads = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
weights = sys.argv[5].split()
paths = sys.argv[6:]
keys = ["p50_ms", "p90_ms", "p99_ms", "p999_ms", "max_ms"]
def load(name):
    rs = [json.load(open(f"{out}/{name}.{r}.json")) for r in range(1, rounds + 1)]
    return {k: statistics.median(r[k] for r in rs) for k in keys}, rs[0]
# A row per path and weight storage; the f32 rows keep their plain names.
native = {(isa, w): load(f"native-{isa}-{w}")[0] for isa in paths for w in weights}
label = lambda isa, w: f"d3rq {isa}" + ("" if w == "f32" else f" {w}")
tr, tr0 = load("tract"); ort, ort0 = load("ort")
print(f"model {model}; {tr0['runs']} runs per engine (portable: 2000), {rounds} round(s), median over rounds")
print(f"onnxruntime: {ort0['engine']}, intra_op_num_threads={threads}; d3rq runtime: native engine, {threads} thread(s) per observation; tract: one")
print(f"{'':22}" + "".join(f"{k[:-3]:>10}" for k in keys))
rows = [(label(isa, w), native[(isa, w)]) for isa in paths for w in weights] + [("tract 0.23", tr), ("onnxruntime", ort)]
for name, row in rows:
    print(f"{name:22}" + "".join(f"{row[k]:>10.4f}" for k in keys))
for name, row in rows[:-1]:
    print(f"{name + ' / ort':22}" + "".join(f"{row[k] / ort[k]:>10.2f}" for k in keys))
PY
