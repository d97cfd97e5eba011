"""onnxruntime side of check_onnxruntime.sh: one exported policy, three engines.

Reads the observations and libtorch's actions written by the `export_random` example beside
MODEL (MODEL.obs, MODEL.tch.f32), runs the observations one at a time through onnxruntime and
through `runtime infer`, prints the file's metadata as onnxruntime reads it and the max abs
differences, and exits 1 if one exceeds --tolerance.
"""
import argparse
import json
import pathlib
import subprocess
import sys

import numpy as np
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", required=True)
    ap.add_argument("--runtime", required=True, help="the d3rq `runtime` binary")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--tolerance", type=float, default=1e-5)
    args = ap.parse_args()
    model = pathlib.Path(args.model)

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(model), so, providers=["CPUExecutionProvider"])
    inp, out = sess.get_inputs()[0], sess.get_outputs()[0]
    meta = sess.get_modelmeta().custom_metadata_map
    is_u8 = inp.type == "tensor(uint8)"
    shape = list(inp.shape)
    per_obs = int(np.prod(shape[1:]))
    raw = model.with_suffix(".obs").read_bytes()
    obs = np.frombuffer(raw, dtype=np.uint8 if is_u8 else "<f4").reshape([args.count] + shape[1:])
    tch = np.fromfile(model.with_suffix(".tch.f32"), dtype="<f4").reshape(args.count, -1)
    assert obs.shape[0] * per_obs * (1 if is_u8 else 4) == len(raw), "observation file size"

    ort_actions = np.stack([sess.run(None, {inp.name: obs[i : i + 1]})[0][0] for i in range(args.count)])
    cmd = [args.runtime, "infer", "--model", str(model), "--obs", str(model.with_suffix(".obs")),
           "--count", str(args.count), "--obs-type", "u8" if is_u8 else "f32"]
    lines = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()
    ours = np.array([json.loads(line) for line in lines], dtype=np.float32)

    print(f"{model.name}: onnxruntime {ort.__version__} reads input {inp.name} {inp.type} {shape}, "
          f"output {out.name} {out.type} {list(out.shape)}")
    print("  metadata: " + ", ".join(f"{k}={v}" for k, v in sorted(meta.items())))
    diffs = {
        "onnxruntime vs runtime": np.abs(ort_actions - ours).max(),
        "onnxruntime vs libtorch": np.abs(ort_actions - tch).max(),
        "runtime vs libtorch": np.abs(ours - tch).max(),
    }
    spread = float(np.std(tch))
    print(f"  {args.count} observations, {tch.shape[1]} actions each (action std {spread:.3f}, "
          f"{np.mean(np.abs(tch) < 0.99):.0%} unsaturated):")
    for name, d in diffs.items():
        print(f"    max |{name}| = {d:.3e}")
    bad = [n for n, d in diffs.items() if not d <= args.tolerance]
    if bad:
        print(f"  FAIL: above tolerance {args.tolerance:g}: {', '.join(bad)}")
        sys.exit(1)
    print(f"  ok (tolerance {args.tolerance:g})")


if __name__ == "__main__":
    main()
