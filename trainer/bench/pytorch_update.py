"""Bench-only: the D3rQ update of trainer/src/agent/mod.rs written in PyTorch 2.11, timed the same
way (one update per iteration, critic loss read back each time). Run by `trainer-lab bench-update
--pytorch PYTHON`, which prints both in one table; not part of the product or of `cargo test`.

Formulation identical to the Rust agent: DrQ-v2 networks with both critic heads as batched
matmuls, C51 projection, per-sample lower-mean target head, per-sample min in the actor loss,
gradients taken with torch.autograd.grad w.r.t. exactly the parameters each optimiser steps
(the actor loss does not fill the critic's .grad), Adam(lr 1e-4), EMA τ = 0.01. Variants:
f32, bf16 (encoder under torch.autocast('cpu'/'cuda', bfloat16)), -cl (channels-last encoder),
and +mlp16 (the Linear layers under autocast too; LayerNorm, softmax and losses in f32, as the
Rust agent does).
"""
import argparse
import json
import math
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class DenseParallel(nn.Module):
    def __init__(self, heads, inputs, outputs):
        super().__init__()
        w = torch.stack([nn.init.orthogonal_(torch.empty(outputs, inputs)).t() for _ in range(heads)])
        self.weight = nn.Parameter(w.contiguous())
        self.bias = nn.Parameter(torch.zeros(heads, 1, outputs))

    def forward(self, x):
        return torch.matmul(x, self.weight) + self.bias


def weight_init(m):
    if isinstance(m, nn.Linear):
        nn.init.orthogonal_(m.weight.data)
        m.bias.data.fill_(0.0)
    elif isinstance(m, nn.Conv2d):
        nn.init.orthogonal_(m.weight.data, nn.init.calculate_gain("relu"))
        m.bias.data.fill_(0.0)


class Encoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.convnet = nn.Sequential(
            nn.Conv2d(c, 32, 3, stride=2), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU())
        self.apply(weight_init)

    def forward(self, obs):
        h = self.convnet(obs / 255.0 - 0.5)
        return h.reshape(h.shape[0], -1)


class Actor(nn.Module):
    def __init__(self, repr_dim, a, feature, hidden):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(repr_dim, feature), nn.LayerNorm(feature), nn.Tanh())
        self.policy = nn.Sequential(nn.Linear(feature, hidden), nn.ReLU(inplace=True),
                                    nn.Linear(hidden, hidden), nn.ReLU(inplace=True),
                                    nn.Linear(hidden, a))
        self.apply(weight_init)

    def forward(self, h):
        x = torch.tanh(self.trunk[1](self.trunk[0](h).float()))
        return torch.tanh(self.policy(x).float())


class Critic(nn.Module):
    def __init__(self, repr_dim, a, feature, hidden, outputs):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(repr_dim, feature), nn.LayerNorm(feature), nn.Tanh())
        self.heads = nn.Sequential(DenseParallel(2, feature + a, hidden), nn.ReLU(inplace=True),
                                   DenseParallel(2, hidden, hidden), nn.ReLU(inplace=True),
                                   DenseParallel(2, hidden, outputs))
        self.trunk.apply(weight_init)

    def forward(self, h, a):
        x = torch.tanh(self.trunk[1](self.trunk[0](h).float()))
        return self.heads(torch.cat([x, a], dim=-1)).float()


class RandomShiftsAug(nn.Module):
    """DrQ-v2's augmentation as DrQ-v2 runs it: inside the learner's update, on the device."""

    def __init__(self, pad):
        super().__init__()
        self.pad = pad

    def forward(self, x):
        n, c, h, w = x.size()
        x = F.pad(x, (self.pad,) * 4, "replicate")
        eps = 1.0 / (h + 2 * self.pad)
        arange = torch.linspace(-1.0 + eps, 1.0 - eps, h + 2 * self.pad, device=x.device,
                                dtype=x.dtype)[:h]
        arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
        base_grid = torch.cat([arange, arange.transpose(1, 0)], dim=2)
        base_grid = base_grid.unsqueeze(0).repeat(n, 1, 1, 1)
        shift = torch.randint(0, 2 * self.pad + 1, size=(n, 1, 1, 2), device=x.device,
                              dtype=x.dtype)
        shift *= 2.0 / (h + 2 * self.pad)
        return F.grid_sample(x, base_grid + shift, padding_mode="zeros", align_corners=False)


def noisy_action(mu, noise, std, clip):
    x = mu + (noise * std).clamp(-clip, clip)
    return x - x.detach() + x.detach().clamp(-1.0, 1.0)


def project(probs, reward, discount, atoms, v_min, v_max, n):
    delta = (v_max - v_min) / (n - 1)
    tz = (reward.view(-1, 1) + discount.view(-1, 1) * atoms.view(1, -1)).clamp(v_min, v_max)
    b = ((tz - v_min) / delta).clamp(0, n - 1)
    lower, upper = b.floor(), b.ceil()
    wu = b - lower
    out = torch.zeros_like(probs)
    out.scatter_add_(1, lower.long(), probs * (1.0 - wu))
    out.scatter_add_(1, upper.long(), probs * wu)
    return out


class Agent:
    def __init__(self, obs_shape, a, distributional, device, bf16, channels_last, pixels, mlp16,
                 aug):
        self.aug = RandomShiftsAug(4) if aug else None
        self.pixels, self.bf16, self.cl, self.device = pixels, bf16, channels_last, device
        self.mlp = torch.autocast(device.type, dtype=torch.bfloat16, enabled=mlp16)
        self.distributional = distributional
        self.v_min, self.v_max, self.n = 0.0, 200.0, 51
        if pixels:
            self.encoder = Encoder(obs_shape[0]).to(device)
            if channels_last:
                self.encoder = self.encoder.to(memory_format=torch.channels_last)
            repr_dim = 32 * 35 * 35
        else:
            self.encoder = None
            repr_dim = obs_shape[0]
        out = self.n if distributional else 1
        self.actor = Actor(repr_dim, a, 50, 1024).to(device)
        self.critic = Critic(repr_dim, a, 50, 1024, out).to(device)
        self.target = Critic(repr_dim, a, 50, 1024, out).to(device)
        self.target.load_state_dict(self.critic.state_dict())
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.enc_params = list(self.encoder.parameters()) if pixels else []
        self.enc_opt = torch.optim.Adam(self.enc_params, lr=1e-4) if pixels else None
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=1e-4)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=1e-4)
        self.atoms = torch.linspace(self.v_min, self.v_max, self.n, device=device)

    def encode(self, obs):
        if not self.pixels:
            return obs
        x = obs.float()
        if self.cl:
            x = x.contiguous(memory_format=torch.channels_last)
        if self.bf16:
            with torch.autocast(self.device.type, dtype=torch.bfloat16):
                return self.encoder(x).float()
        return self.encoder(x)

    def values(self, out):
        if self.distributional:
            return (out.softmax(-1) * self.atoms).sum(-1)
        return out.squeeze(-1)

    def update(self, batch, std, clip=0.2, tau=0.01):
        obs, action, reward, discount, next_obs, tnoise, anoise = batch
        if self.aug is not None:
            obs, next_obs = self.aug(obs.float()), self.aug(next_obs.float())
        h = self.encode(obs)
        with torch.no_grad():
            hn = self.encode(next_obs)
            with self.mlp:
                an = noisy_action(self.actor(hn), tnoise, std, clip)
                out = self.target(hn, an)
            if self.distributional:
                p = out.softmax(-1)
                means = (p * self.atoms).sum(-1)
                chosen = torch.where((means[0] <= means[1]).unsqueeze(-1), p[0], p[1])
                target = project(chosen, reward, discount, self.atoms, self.v_min, self.v_max, self.n)
            else:
                target = reward + discount * out.squeeze(-1).amin(0)
        with self.mlp:
            out = self.critic(h, action)
        if self.distributional:
            closs = -(target.unsqueeze(0) * out.log_softmax(-1)).sum(-1).sum(0).mean()
        else:
            closs = (out.squeeze(-1) - target.unsqueeze(0)).square().sum(0).mean()
        params = self.enc_params + list(self.critic.parameters())
        grads = torch.autograd.grad(closs, params)
        for p, g in zip(params, grads):
            p.grad = g
        if self.enc_opt is not None:
            self.enc_opt.step()
        self.critic_opt.step()

        h = h.detach()
        with self.mlp:
            a = noisy_action(self.actor(h), anoise, std, clip)
            q_out = self.critic(h, a)
        aloss = -self.values(q_out).amin(0).mean()
        aparams = list(self.actor.parameters())
        for p, g in zip(aparams, torch.autograd.grad(aloss, aparams)):
            p.grad = g
        self.actor_opt.step()

        with torch.no_grad():
            for t, o in zip(self.target.parameters(), self.critic.parameters()):
                t.lerp_(o, tau)
        return closs


def make_batch(b, a, obs_shape, pixels, device):
    if pixels:
        o = torch.randint(0, 256, (b,) + obs_shape, dtype=torch.uint8, device=device)
        n = torch.randint(0, 256, (b,) + obs_shape, dtype=torch.uint8, device=device)
    else:
        o = torch.randn((b,) + obs_shape, device=device)
        n = torch.randn((b,) + obs_shape, device=device)
    return (o, torch.rand(b, a, device=device) * 2 - 1, torch.rand(b, device=device),
            torch.full((b,), 0.99 ** 3, device=device), n,
            torch.randn(b, a, device=device), torch.randn(b, a, device=device))


def main():
    """Serves timing requests on stdin, one per line: `<variant> <updates>`; answers each with
    `RESULT {json}` holding the per-update milliseconds. The Rust bench alternates its own
    rounds with these so that both see the same machine load."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--obs", default="pixels")
    ap.add_argument("--critic", default="distributional")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    pixels = args.obs == "pixels"
    obs_shape = (9, 84, 84) if pixels else (5,)
    b, a = args.batch, 1
    print(f"READY pytorch {torch.__version__}, {torch.get_num_threads()} threads, device {device}",
          flush=True)
    agents, batches = {}, {}
    for line in sys.stdin:
        parts = line.split()
        if len(parts) != 2:
            continue
        variant, n = parts[0], int(parts[1])
        if variant not in agents:
            torch.manual_seed(0)
            name, _, extra = variant.partition("@")
            enc = name.split("+")[0]
            # Our f32-native (own conv kernels) has no PyTorch twin: its nearest is f32-cl.
            agents[variant] = Agent(obs_shape, a, args.critic == "distributional", device,
                                    enc.startswith("bf16"), enc.endswith(("-cl", "-native")), pixels,
                                    name.endswith("+mlp16"), extra == "aug" and pixels)
            batches[variant] = [make_batch(b, a, obs_shape, pixels, device) for _ in range(2)]
        agent, bs = agents[variant], batches[variant]
        times, loss = [], math.nan
        for i in range(n):
            if device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            loss = agent.update(bs[i % 2], 0.5).item()
            times.append((time.perf_counter() - t0) * 1e3)
        print("RESULT " + json.dumps({"variant": variant, "ms": times, "final_loss": loss}),
              flush=True)


if __name__ == "__main__":
    main()
