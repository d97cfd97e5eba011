"""Bench-only: times DrQ-v2's own `DrQV2Agent.update` (imported from ../shared/peers/drqv2, the
published code, not a copy) on random batch-256 pixel batches of cartpole's shapes, on CPU.

Prints one line: `DRQV2 {"ms": [...], "median_ms": m, "threads": t, "autocast": a}`.
The peer's update includes its in-update augmentation (pad + grid_sample) and reads one batch from
an iterator of numpy arrays, as its replay loader delivers them. Run by drqv2_vs_ours.sh.
"""

import argparse
import json
import os
import statistics
import sys
import time

PEER = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "peers", "drqv2")
sys.path.insert(0, os.path.abspath(PEER))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import drqv2  # noqa: E402  (the published agent)


def batches(batch, rng):
    """An endless replay iterator of random pixel batches (cost does not depend on values)."""
    while True:
        obs = rng.integers(0, 256, size=(batch, 9, 84, 84), dtype=np.uint8)
        next_obs = rng.integers(0, 256, size=(batch, 9, 84, 84), dtype=np.uint8)
        action = rng.uniform(-1, 1, size=(batch, 1)).astype(np.float32)
        reward = rng.uniform(0, 1, size=(batch, 1)).astype(np.float32)
        discount = np.full((batch, 1), 0.99**3, dtype=np.float32)
        yield obs, action, reward, discount, next_obs


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--updates", type=int, default=5)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--autocast", choices=["none", "bf16"], default="none")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    # DrQ-v2's cfgs/config.yaml and task overlay for cartpole (easy: linear(1.0,0.1,100000)).
    agent = drqv2.DrQV2Agent(
        obs_shape=(9, 84, 84),
        action_shape=(1,),
        device="cpu",
        lr=1e-4,
        feature_dim=50,
        hidden_dim=1024,
        critic_target_tau=0.01,
        num_expl_steps=2000,
        update_every_steps=2,
        stddev_schedule="linear(1.0,0.1,100000)",
        stddev_clip=0.3,
        use_tb=False,
    )
    it = batches(a.batch, np.random.default_rng(0))
    ms = []
    for i in range(a.warmup + a.updates):
        t0 = time.perf_counter()
        if a.autocast == "bf16":
            with torch.autocast("cpu", dtype=torch.bfloat16):
                agent.update(it, 2 * (i + 1))
        else:
            agent.update(it, 2 * (i + 1))
        if i >= a.warmup:
            ms.append((time.perf_counter() - t0) * 1e3)
    print("DRQV2 " + json.dumps({
        "ms": ms,
        "median_ms": statistics.median(ms),
        "threads": a.threads,
        "autocast": a.autocast,
    }))


if __name__ == "__main__":
    main()
