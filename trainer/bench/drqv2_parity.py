"""Bench-only: replays the updates of a `trainer-lab parity-bundle` through DrQ-v2's own published
update (`DrQV2Agent.update`, imported from ../shared/peers/drqv2, not a copy) and says how far
our learner is from it.

The peer starts from our initial weights (its two Q heads are our batched heads, transposed) and
gets, update for update, the same batch before augmentation; its `RandomShiftsAug` draws our
shifts and its `TruncatedNormal.sample` our noise (`torch.randint` and `utils._standard_normal`
are fed from the bundle for the duration of each update; the script checks that each update drew
exactly the two shifts and two noise tensors DrQ-v2's code draws). Everything else is the peer's
code: augmentation by grid_sample, encoder, critic and actor losses, its Adam (torch.optim),
its EMA of the target critic.

The peer runs twice: in float32, and with its networks, optimiser states, batch and augmentation
in float64, the exact answer to float32's precision. Compared against that exact update, for ours
and for the peer's float32 update alike: the losses, Q and target of every update, and every
weight after the first and the last update as the relative error of the step (‖Δ − Δexact‖ /
‖Δexact‖, Δ = after − initial). An implementation as exact as DrQ-v2's own is as far from the
float64 answer as DrQ-v2's float32 update is. Prints markdown tables; with --csv writes one row
per tensor.

    python drqv2_parity.py BUNDLE.npz [--threads 2] [--csv parity.csv]
"""

import argparse
import csv
import os
import sys

PEER = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "peers", "drqv2")
sys.path.insert(0, os.path.abspath(PEER))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import drqv2  # noqa: E402  (the published agent)
import utils  # noqa: E402  (the peer's utils: TruncatedNormal draws through _standard_normal)

MODULES = ("encoder", "actor", "critic", "critic_target")
REAL_STANDARD_NORMAL = utils._standard_normal


def peer_to_ours(agent):
    """Every peer weight under our name and in our layout (numpy, float64 for comparing)."""
    out = {}
    for prefix in MODULES:
        sd = getattr(agent, prefix).state_dict()
        heads = {}
        for name, t in sd.items():
            t = t.detach().double().numpy().copy()  # a float64 param would be a live view
            if name.startswith(("Q1.", "Q2.")):
                k = int(name[1]) - 1
                _, layer, field = name.split(".")
                heads.setdefault((layer, field), [None, None])[k] = t
            else:
                out[f"{prefix}.{name}"] = t
        for (layer, field), (q1, q2) in heads.items():
            if field == "weight":  # ours: [K, in, out]; a Linear's: [out, in]
                out[f"{prefix}.heads.{layer}.weight"] = np.stack([q1.T, q2.T])
            else:  # ours: [K, 1, out]
                out[f"{prefix}.heads.{layer}.bias"] = np.stack([q1, q2])[:, None, :]
    return out


def load_ours(agent, ours):
    """Sets every peer weight from our tensors `ours[our name]` (the inverse of peer_to_ours)."""
    with torch.no_grad():
        for prefix in MODULES:
            for name, p in getattr(agent, prefix).state_dict().items():
                if name.startswith(("Q1.", "Q2.")):
                    k = int(name[1]) - 1
                    _, layer, field = name.split(".")
                    src = ours[f"{prefix}.heads.{layer}.{field}"][k]
                    src = src.T if field == "weight" else src[0]
                else:
                    src = ours[f"{prefix}.{name}"]
                src = torch.from_numpy(np.ascontiguousarray(src))
                if src.shape != p.shape:
                    raise SystemExit(f"{prefix}.{name}: bundle {tuple(src.shape)} vs peer "
                                     f"{tuple(p.shape)} (was the bundle written for another "
                                     "task or network size?)")
                p.copy_(src)


class Feed:
    """The shifts and noise of one update, handed out in the order DrQ-v2 draws them."""

    def __init__(self):
        self.shifts, self.noise = [], []
        self.real_randint = torch.randint

    def randint(self, low, high, size=None, **kw):
        shift = self.shifts.pop(0)
        assert (low, high) == (0, 9) and tuple(size) == (shift.shape[0], 1, 1, 2), (low, high, size)
        return shift.view(size).to(kw.get("dtype", torch.float32)).clone()

    def standard_normal(self, shape, dtype, device):
        eps = self.noise.pop(0)
        assert tuple(shape) == tuple(eps.shape), (shape, eps.shape)
        return eps.to(dtype).clone()


def run_peer(bundle, threads, exact=False):
    """DrQ-v2's agent from our initial weights through every update of the bundle. Returns the
    per-update metrics and our-layout weights after the first and the last update. `exact`:
    its networks, optimiser states, batch and augmentation in float64 (`update` casts the
    pixels with `.float()`, exact for u8; its grid is then built in float64, where its samples
    land on pixel centres to ~1e-13 px, so its augmentation is the exact crop)."""
    torch.set_num_threads(threads)
    c, h, w = (int(x) for x in bundle["config.obs_shape"])
    ours0 = {k[len("init."):]: v for k, v in bundle.items() if k.startswith("init.")}
    agent = drqv2.DrQV2Agent(
        obs_shape=(c, h, w),
        action_shape=(int(bundle["config.action_dim"][0]),),
        device="cpu",
        lr=float(bundle["config.lr"][0]),
        feature_dim=int(bundle["config.feature_dim"][0]),
        hidden_dim=int(bundle["config.hidden_dim"][0]),
        critic_target_tau=float(bundle["config.critic_tau"][0]),
        num_expl_steps=0,
        update_every_steps=1,
        stddev_schedule="1.0",
        stddev_clip=float(bundle["config.stddev_clip"][0]),
        use_tb=True,
    )
    load_ours(agent, ours0)
    real = np.float64 if exact else np.float32
    if exact:
        for prefix in MODULES:
            getattr(agent, prefix).double()  # in place: the optimisers keep their params
        augment = agent.aug
        agent.aug = lambda x: augment(x.double())
    feed = Feed()
    metrics, snapshots = [], {}
    updates = int(bundle["config.updates"][0])
    for i in range(1, updates + 1):
        u = lambda field: bundle[f"u{i}.{field}"]  # noqa: E731
        feed.shifts = [torch.from_numpy(u("obs_shift")), torch.from_numpy(u("next_obs_shift"))]
        feed.noise = [torch.from_numpy(u("target_noise")), torch.from_numpy(u("actor_noise"))]
        batch = (u("obs"), u("action").astype(real), u("reward")[:, None].astype(real),
                 u("discount")[:, None].astype(real), u("next_obs"))
        # The std of this update, through the peer's own schedule parser (a constant).
        agent.stddev_schedule = repr(float(u("std")[0]))
        torch.randint, utils._standard_normal = feed.randint, feed.standard_normal
        try:
            m = agent.update(iter([batch]), i)
        finally:
            torch.randint, utils._standard_normal = feed.real_randint, REAL_STANDARD_NORMAL
        assert not feed.shifts and not feed.noise, \
            "DrQ-v2's update drew other than two shifts and two noise tensors"
        metrics.append({
            "critic_loss": m["critic_loss"],
            "actor_loss": m["actor_loss"],
            "q_mean": (m["critic_q1"] + m["critic_q2"]) / 2,
            "target_mean": m["critic_target_q"],
        })
        if i == 1:
            snapshots["after_first"] = peer_to_ours(agent)
    snapshots["after_last"] = peer_to_ours(agent)
    return metrics, snapshots


def step_error(ours, peer, init):
    """(‖Δours − Δpeer‖ / ‖Δpeer‖, Δours − Δpeer) with Δ = after − init."""
    d_ours, d_peer = ours - init, peer - init
    den = np.linalg.norm(d_peer)
    rel = np.linalg.norm(d_ours - d_peer) / den if den > 0 else float(np.linalg.norm(d_ours) > 0)
    return rel, d_ours - d_peer


def compare(ours, peer, exact, init, lr):
    """Per snapshot and tensor: the relative step error from the exact update and the number of
    elements whose step is more than lr/2 from the exact one, for ours and for the peer; each
    argument maps snapshot → (our name → array), `init` our name → array."""
    rows = []
    for snap, reference in exact.items():
        for name in sorted(reference):
            row = [snap, name, reference[name].size]
            for candidate in (ours, peer):
                rel, diff = step_error(candidate[snap][name].astype(np.float64), reference[name],
                                       init[name].astype(np.float64))
                row += [rel, int((np.abs(diff) > lr / 2).sum())]
            rows.append(row)
    return rows


def module_error(candidate, reference, init, module):
    """Relative step error of `candidate` against `reference` over every tensor of one module
    (each a dict our name → array)."""
    names = [n for n in sorted(reference) if n.split(".")[0] == module]
    flat = lambda d: np.concatenate([d[n].astype(np.float64).ravel() for n in names])  # noqa: E731
    return step_error(flat(candidate), flat(reference), flat(init))[0]


def rel_metric(x, ref):
    """Largest relative difference of the per-update numbers."""
    return max(abs(x[k] - ref[k]) / max(abs(ref[k]), 1e-12) for k in ref)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("bundle")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--csv")
    a = p.parse_args()
    with np.load(a.bundle) as z:
        bundle = {k: z[k] for k in z.files}
    lr = float(bundle["config.lr"][0])
    peer_metrics, peer = run_peer(bundle, a.threads)
    exact_metrics, exact = run_peer(bundle, a.threads, exact=True)
    ours_metrics = [{k: float(bundle[f"u{i}.{k}"][0]) for k in m}
                    for i, m in enumerate(peer_metrics, start=1)]

    print(f"DrQ-v2's own update (float32, {a.threads} threads) and the same in float64 "
          "(\"exact\") on our bundle\n")
    print("| update | critic loss ours / DrQ-v2 | actor loss ours / DrQ-v2 | Q mean ours / DrQ-v2 "
          "| target ours / DrQ-v2 | largest relative difference: ours vs exact / DrQ-v2 vs exact |")
    print("|---|---|---|---|---|---|")
    for i, (o, m, e) in enumerate(zip(ours_metrics, peer_metrics, exact_metrics), start=1):
        cells = [f"{o[k]:.6f} / {m[k]:.6f}" for k in ("critic_loss", "actor_loss", "q_mean",
                                                     "target_mean")]
        print(f"| {i} | " + " | ".join(cells) +
              f" | {rel_metric(o, e):.1e} / {rel_metric(m, e):.1e} |")

    print("\nRelative error of the weight step, ‖Δx − Δexact‖ / ‖Δexact‖ (Δ = after − initial), "
          "for ours and for DrQ-v2's float32 update, against DrQ-v2's update in float64:\n")
    print("| module | after update 1: ours | DrQ-v2 | after the last update: ours | DrQ-v2 |")
    print("|---|---|---|---|---|")
    snapshot = lambda prefix: {n: bundle[f"{prefix}.{n}"] for n in peer["after_first"]}  # noqa: E731
    init = snapshot("init")
    for module in MODULES:
        cells = []
        for snap in ("after_first", "after_last"):
            cells.append(f"{module_error(snapshot(snap), exact[snap], init, module):.2e}")
            cells.append(f"{module_error(peer[snap], exact[snap], init, module):.2e}")
        print(f"| {module} | " + " | ".join(cells) + " |")

    ours = {snap: snapshot(snap) for snap in exact}
    rows = compare(ours, peer, exact, init, lr)
    total = sum(r[2] for r in rows if r[0] == "after_first")
    flips = [sum(r[k] for r in rows if r[0] == "after_first") for k in (4, 6)]
    print(f"\nafter update 1, weights whose step is more than lr/2 = {lr / 2:.0e} from the exact "
          f"one (of {total}): ours {flips[0]}, DrQ-v2 {flips[1]} (Adam's first step is ±lr "
          "wherever a gradient is not zero: these are gradients within rounding of zero)")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(["snapshot", "tensor", "elements", "ours_step_error_vs_exact",
                          "ours_elements_off_by_half_lr", "drqv2_step_error_vs_exact",
                          "drqv2_elements_off_by_half_lr"])
            for r in rows:
                out.writerow([r[0], r[1], r[2], f"{r[3]:.6e}", r[4], f"{r[5]:.6e}", r[6]])
        print(f"wrote {a.csv}")


if __name__ == "__main__":
    main()
