"""onnxruntime side of compare_onnxruntime.sh: same protocol as `runtime bench --json`.

One observation per run (batch 1), `--runs` timed runs after `--warmup`, inputs cycling
through 16 fixed pseudo-random observations; prints one JSON object with the same keys.
"""
import argparse
import json
import time

import numpy as np
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", required=True)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--runs", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=300)
    args = ap.parse_args()

    so = ort.SessionOptions()
    so.intra_op_num_threads = args.threads
    so.inter_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(args.model, so, providers=["CPUExecutionProvider"])
    inp = sess.get_inputs()[0]
    shape = [1 if not isinstance(d, int) else d for d in inp.shape]
    rng = np.random.default_rng(0)
    if inp.type == "tensor(uint8)":
        obs = [rng.integers(0, 256, size=shape, dtype=np.uint8) for _ in range(16)]
    else:
        obs = [rng.uniform(-1, 1, size=shape).astype(np.float32) for _ in range(16)]
    feeds = [{inp.name: o} for o in obs]
    for i in range(args.warmup):
        sess.run(None, feeds[i % 16])
    ns = np.empty(args.runs, dtype=np.int64)
    for i in range(args.runs):
        t = time.perf_counter_ns()
        sess.run(None, feeds[i % 16])
        ns[i] = time.perf_counter_ns() - t
    s = np.sort(ns)

    def pct(q):  # nearest rank, as runtime::stats::percentile
        k = max(1, int(np.ceil(q * len(s))))
        return float(s[k - 1]) / 1e6

    print(json.dumps({
        "engine": "onnxruntime " + ort.__version__,
        "runs": int(len(s)),
        "p50_ms": pct(0.5), "p90_ms": pct(0.9), "p99_ms": pct(0.99),
        "p999_ms": pct(0.999), "max_ms": float(s[-1]) / 1e6,
        "mean_ms": float(s.mean()) / 1e6, "threads": args.threads,
    }))


if __name__ == "__main__":
    main()
