"""Bench-only: writes ONNX policies as jax2onnx writes them from Flax NNX modules, with
onnxruntime's outputs on fixed observations, for the runtime's test
`runtime/tests/jax_exports.rs`. Run through `jax_fixtures.sh`, which makes the venv.

The networks are DrQ-v2's encoder and actor as a JAX user writes them in Flax: channels last
(Flax's `Conv` is NHWC, so the observation is `[B, 84, 84, 9]`), the `obs / 255 - 0.5` inside,
four 3×3 `VALID` convolutions (stride 2, then 1) with ReLU, a row-major flatten of the NHWC
features, then `Linear` + `LayerNorm` + tanh, two ReLU `Linear`s and a tanh head: the actor's
mean action. Widths are reduced (4 channels, feature 16, hidden 32) so a fixture is a few
hundred kB. Weights are Flax's default initialisers (seeded); biases and the LayerNorm's scale
and bias are then drawn at random, so that every bias path is exercised.

Fixtures, both with a symbolic batch (`'B'`): `jax2onnx_dynamic_pixels_u8` (uint8 NHWC pixels,
cast to float inside the graph, 6 actions) and `jax2onnx_dynamic_state` (float32 `[B, 24]`,
6 actions). Observations: `pixels_nhwc.obs.u8` (8 × 84×84×9 uint8: the frames of
`fixtures/pytorch/pixels.obs.u8`, channels moved last) and `state.obs.f32` (8 × 24 float32, as
in fixtures/pytorch). `NAME.ort.f32` holds onnxruntime's outputs one observation per run and
`NAME.ort4.f32` four per call (one intra-op thread); `manifest.json` lists them in the format of
fixtures/pytorch/manifest.json.

    python jax_fixtures.py OUT_DIR
"""

import argparse
import collections
import json
import os
from importlib.metadata import version

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import onnxruntime as ort
from flax import nnx
from jax2onnx import to_onnx

OBS_COUNT = 8
FRAMES_NCHW = (9, 84, 84)
STATE_DIM = 24
ACTION_DIM = 6


class Encoder(nnx.Module):
    """DrQ-v2's conv encoder, channels last."""

    def __init__(self, channels, rngs):
        c = channels
        self.convs = nnx.List([
            nnx.Conv(FRAMES_NCHW[0], c, (3, 3), strides=2, padding="VALID", rngs=rngs),
            nnx.Conv(c, c, (3, 3), strides=1, padding="VALID", rngs=rngs),
            nnx.Conv(c, c, (3, 3), strides=1, padding="VALID", rngs=rngs),
            nnx.Conv(c, c, (3, 3), strides=1, padding="VALID", rngs=rngs),
        ])
        self.repr_dim = c * 35 * 35

    def __call__(self, obs):
        h = obs.astype(jnp.float32) / 255.0 - 0.5
        for conv in self.convs:
            h = nnx.relu(conv(h))
        return h.reshape(h.shape[0], -1)


class Actor(nnx.Module):
    """DrQ-v2's actor trunk and policy head; returns the mean action."""

    def __init__(self, repr_dim, feature_dim, hidden_dim, action_dim, rngs):
        self.trunk = nnx.Linear(repr_dim, feature_dim, rngs=rngs)
        self.norm = nnx.LayerNorm(feature_dim, rngs=rngs)
        self.fc1 = nnx.Linear(feature_dim, hidden_dim, rngs=rngs)
        self.fc2 = nnx.Linear(hidden_dim, hidden_dim, rngs=rngs)
        self.head = nnx.Linear(hidden_dim, action_dim, rngs=rngs)

    def __call__(self, h):
        h = jnp.tanh(self.norm(self.trunk(h)))
        h = nnx.relu(self.fc1(h))
        h = nnx.relu(self.fc2(h))
        return jnp.tanh(self.head(h))


class PixelPolicy(nnx.Module):
    def __init__(self, channels, feature_dim, hidden_dim, action_dim, rngs):
        self.encoder = Encoder(channels, rngs)
        self.actor = Actor(self.encoder.repr_dim, feature_dim, hidden_dim, action_dim, rngs)

    def __call__(self, obs):
        return self.actor(self.encoder(obs))


class StatePolicy(nnx.Module):
    def __init__(self, feature_dim, hidden_dim, action_dim, rngs):
        self.actor = Actor(STATE_DIM, feature_dim, hidden_dim, action_dim, rngs)

    def __call__(self, obs):
        return self.actor(obs)


def randomise_biases(model, rng):
    """Random biases, and LayerNorm scales near 1 (Flax initialises them to 0 and 1)."""
    for path, p in nnx.iter_graph(model):
        if isinstance(p, nnx.Param) and path[-1] in ("bias", "scale"):
            noise = rng.standard_normal(p.get_value().shape).astype(np.float32)
            p.set_value(jnp.asarray((1.0 + 0.2 * noise) if path[-1] == "scale" else 0.1 * noise))


def ort_outputs(path, obs, per_call):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    outs = [sess.run(None, {name: obs[i:i + per_call]})[0] for i in range(0, len(obs), per_call)]
    return np.concatenate(outs).astype("<f4")


def describe(path):
    m = onnx.load(path)
    ops = collections.Counter(n.op_type for n in m.graph.node)
    for f in m.functions:
        ops.update(f"{f.name}/{n.op_type}" for n in f.node)
    dims = lambda v: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim]  # noqa
    io = ", ".join(
        f"{v.name}: {onnx.TensorProto.DataType.Name(v.type.tensor_type.elem_type)}{dims(v)}"
        for v in list(m.graph.input) + list(m.graph.output))
    opsets = ", ".join(f"{o.domain or 'ai.onnx'} {o.version}" for o in m.opset_import)
    print(f"  ir_version {m.ir_version}, opsets {opsets}, {len(m.functions)} functions; {io}")
    print("  operators: " + ", ".join(f"{k} ×{v}" for k, v in sorted(ops.items())))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    # The same draws as pytorch_fixtures.py: the same frames and states, pixels channels last.
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, size=(OBS_COUNT, *FRAMES_NCHW), dtype=np.uint8)
    state = rng.standard_normal((OBS_COUNT, STATE_DIM)).astype("<f4")
    pixels = np.ascontiguousarray(pixels.transpose(0, 2, 3, 1))
    pixels.tofile(os.path.join(args.out, "pixels_nhwc.obs.u8"))
    state.tofile(os.path.join(args.out, "state.obs.f32"))

    exporter = f"jax2onnx {version('jax2onnx')}"
    print(f"{exporter}, jax {jax.__version__}, flax {version('flax')}, "
          f"onnxruntime {ort.__version__}")
    param_rng = np.random.default_rng(1)
    kinds = {
        # name: (model, input dtype, observations, file)
        "pixels_u8": (PixelPolicy(4, 16, 32, ACTION_DIM, nnx.Rngs(0)), "uint8", pixels,
                      "pixels_nhwc.obs.u8"),
        "state": (StatePolicy(16, 32, ACTION_DIM, nnx.Rngs(1)), "float32", state,
                  "state.obs.f32"),
    }
    manifest = []
    for kind, (model, dtype, obs, obs_file) in kinds.items():
        randomise_biases(model, param_rng)
        name = f"jax2onnx_dynamic_{kind}"
        path = os.path.join(args.out, name + ".onnx")
        spec = jax.ShapeDtypeStruct(("B", *obs.shape[1:]), jnp.dtype(dtype))
        to_onnx(model, [spec], model_name=name, input_names=["obs"], output_names=["mu"],
                return_mode="file", output_path=path)
        assert not os.path.exists(path + ".data"), "weights spilled to external data"
        reference = np.asarray(model(jnp.asarray(obs)))
        entry = dict(
            name=name, model=name + ".onnx", exporter=exporter, batch="dynamic",
            external_data=False, input_dtype=dtype,
            obs_kind="state" if kind == "state" else "pixels", observations=obs_file,
            observations_shape=list(obs.shape), action_dim=ACTION_DIM,
        )
        one = ort_outputs(path, obs, 1)
        one.tofile(os.path.join(args.out, name + ".ort.f32"))
        entry["expected"] = name + ".ort.f32"
        four = ort_outputs(path, obs, 4)
        four.tofile(os.path.join(args.out, name + ".ort4.f32"))
        entry["expected_batch4"] = name + ".ort4.f32"
        # onnxruntime against JAX itself: the fixture is what the module computes.
        gap = float(np.abs(one - reference).max())
        assert gap < 1e-4, f"{name}: onnxruntime differs from JAX by {gap}"
        assert float(np.abs(four - reference).max()) < 1e-4, f"{name}: batch 4"
        entry["ort_vs_jax_max_abs"] = gap
        manifest.append(entry)
        print(f"{name}: {os.path.getsize(path) / 1e3:.0f} kB, onnxruntime vs jax {gap:.1e}, "
              f"|action| mean {np.abs(one).mean():.2f} max {np.abs(one).max():.2f}")
        describe(path)
    with open(os.path.join(args.out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
