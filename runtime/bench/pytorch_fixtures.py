"""Bench-only: writes ONNX policies as PyTorch 2.11's own exporters write them, with
onnxruntime's outputs on fixed observations, for the runtime's test
`runtime/tests/pytorch_exports.rs`.

The networks are DrQ-v2's own `Encoder` and `Actor` (imported from ../shared/peers/drqv2, not
copied), initialised by its `weight_init`, exported with the actor mean as output: the mean of
DrQ-v2's `TruncatedNormal`, whose `broadcast_all` leaves the shape arithmetic exporters emit
(Shape → ConstantOfShape → … → Expand) on the output. Only the widths are reduced, so a fixture
is a few hundred kB: the encoder keeps its four 3×3 convolutions on 9×84×84 frames (stride 2,
then 1) and its `h.view(h.shape[0], -1)`, with 4 channels instead of 32. The biases and the
LayerNorm's affine parameters are then drawn at random (weight_init zeroes biases, which would
leave the bias path of every layer untested).

Fixtures, each exporter × {fixed batch 1, dynamic batch} × {uint8 pixels, float32 pixels,
float32 state}, plus the dynamo exporter's default external-data form (`.onnx.data` beside the
file). `manifest.json` lists them; observations are shared (`pixels.obs.u8`: 8 × 9×84×84 uint8,
fed as floats to the float models; `state.obs.f32`: 8 × 24 float32); `NAME.ort.f32` holds
onnxruntime's outputs computed one observation per run, and for a dynamic batch
`NAME.ort4.f32` the same observations run four per call (one intra-op thread).

    python pytorch_fixtures.py OUT_DIR            # the small fixtures (committed)
    python pytorch_fixtures.py --full OUT_DIR     # full-size DrQ-v2 actors (not committed)
"""

import argparse
import json
import os
import sys

PEER = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "peers", "drqv2")
sys.path.insert(0, os.path.abspath(PEER))

import numpy as np  # noqa: E402
import onnxruntime as ort  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402

import drqv2  # noqa: E402  (the published networks)
import utils  # noqa: E402  (weight_init, TruncatedNormal)

OBS_COUNT = 8
FRAMES = (9, 84, 84)
STATE_DIM = 24


class PixelPolicy(nn.Module):
    """DrQ-v2's encoder and actor; the output is the actor's mean action."""

    def __init__(self, channels, feature_dim, hidden_dim, action_dim):
        super().__init__()
        self.encoder = drqv2.Encoder(FRAMES)
        if channels != 32:
            # The published encoder hard-codes 32 channels: same layers, fewer channels.
            c = channels
            self.encoder.convnet = nn.Sequential(
                nn.Conv2d(FRAMES[0], c, 3, stride=2), nn.ReLU(),
                nn.Conv2d(c, c, 3, stride=1), nn.ReLU(),
                nn.Conv2d(c, c, 3, stride=1), nn.ReLU(),
                nn.Conv2d(c, c, 3, stride=1), nn.ReLU())
            self.encoder.repr_dim = c * 35 * 35
            self.encoder.apply(utils.weight_init)
        self.actor = drqv2.Actor(self.encoder.repr_dim, (action_dim,), feature_dim, hidden_dim)

    def forward(self, obs):
        return self.actor(self.encoder(obs), 0.2).mean


class StatePolicy(nn.Module):
    """DrQ-v2's actor on a state vector (no encoder)."""

    def __init__(self, feature_dim, hidden_dim, action_dim):
        super().__init__()
        self.actor = drqv2.Actor(STATE_DIM, (action_dim,), feature_dim, hidden_dim)

    def forward(self, obs):
        return self.actor(obs, 0.2).mean


def randomise_biases(module, gen):
    for m in module.modules():
        if isinstance(m, (nn.Linear, nn.Conv2d)) and m.bias is not None:
            m.bias.data = 0.1 * torch.randn(m.bias.shape, generator=gen)
        if isinstance(m, nn.LayerNorm):
            m.weight.data = 1.0 + 0.2 * torch.randn(m.weight.shape, generator=gen)
            m.bias.data = 0.1 * torch.randn(m.bias.shape, generator=gen)


def export(model, example, path, exporter, dynamic, external):
    """Writes `model` to `path` as `exporter` does, input `obs`, output `mu`."""
    if exporter == "dynamo":
        kwargs = dict(dynamo=True, opset_version=18, external_data=external)
        if dynamic:
            kwargs["dynamic_shapes"] = {"obs": {0: torch.export.Dim("batch")}}
        torch.onnx.export(model, (example,), path, input_names=["obs"], output_names=["mu"],
                          **kwargs)
    else:
        kwargs = dict(dynamo=False, opset_version=17)
        if dynamic:
            kwargs["dynamic_axes"] = {"obs": {0: "batch"}, "mu": {0: "batch"}}
        torch.onnx.export(model, (example,), path, input_names=["obs"], output_names=["mu"],
                          **kwargs)


def ort_outputs(path, obs, per_call):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    outs = [sess.run(None, {name: obs[i:i + per_call]})[0] for i in range(0, len(obs), per_call)]
    return np.concatenate(outs).astype("<f4")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--full", action="store_true",
                    help="DrQ-v2's full widths (32 channels, feature 50, hidden 1024)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(1)
    rng = np.random.default_rng(0)

    pixels = rng.integers(0, 256, size=(OBS_COUNT, *FRAMES), dtype=np.uint8)
    state = rng.standard_normal((OBS_COUNT, STATE_DIM)).astype("<f4")
    pixels.tofile(os.path.join(args.out, "pixels.obs.u8"))
    state.tofile(os.path.join(args.out, "state.obs.f32"))

    if args.full:
        widths = dict(pixels=(32, 50, 1024), state=(50, 1024))
    else:
        widths = dict(pixels=(4, 16, 32), state=(16, 64))
    kinds = {
        # name: (model, input dtype, observations, action size)
        "pixels_u8": (PixelPolicy(*widths["pixels"], 6), "uint8", pixels, 6),
        "pixels_f32": (PixelPolicy(*widths["pixels"], 1), "float32", pixels, 1),
        "state": (StatePolicy(*widths["state"], 6), "float32", state, 6),
    }
    cases = [(e, d, k, False) for e in ("dynamo", "torchscript") for d in (False, True)
             for k in kinds]
    cases.append(("dynamo", False, "pixels_u8", True))

    manifest = []
    for exporter, dynamic, kind, external in cases:
        model, dtype, obs_all, action_dim = kinds[kind]
        randomise_biases(model, gen)
        model.eval()
        obs = obs_all.astype(dtype)
        name = f"{exporter}_{'dynamic' if dynamic else 'fixed'}_{kind}"
        if external:
            name += "_external"
        path = os.path.join(args.out, name + ".onnx")
        # A dynamic batch is traced at batch 2: torch.export specialises a dimension of 1.
        example = torch.from_numpy(obs[:2] if dynamic else obs[:1])
        with torch.no_grad():
            export(model, example, path, exporter, dynamic, external)
            reference = model(torch.from_numpy(obs)).numpy()
        entry = dict(
            name=name, model=name + ".onnx", exporter=exporter,
            batch="dynamic" if dynamic else "fixed", external_data=external,
            input_dtype=dtype, obs_kind="state" if kind == "state" else "pixels",
            observations="state.obs.f32" if kind == "state" else "pixels.obs.u8",
            observations_shape=list(obs.shape), action_dim=action_dim,
        )
        one = ort_outputs(path, obs, 1)
        one.tofile(os.path.join(args.out, name + ".ort.f32"))
        entry["expected"] = name + ".ort.f32"
        if dynamic:
            four = ort_outputs(path, obs, 4)
            four.tofile(os.path.join(args.out, name + ".ort4.f32"))
            entry["expected_batch4"] = name + ".ort4.f32"
        # onnxruntime against PyTorch itself: the fixture is what the module computes.
        gap = float(np.abs(one - reference).max())
        assert gap < 1e-4, f"{name}: onnxruntime differs from PyTorch by {gap}"
        entry["ort_vs_torch_max_abs"] = gap
        manifest.append(entry)
        size = os.path.getsize(path) + (os.path.getsize(path + ".data") if external else 0)
        print(f"{name}: {size / 1e3:.0f} kB, onnxruntime vs torch {gap:.1e}")
    with open(os.path.join(args.out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
