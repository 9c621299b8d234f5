"""The P-DGN gradient step in PyTorch (CPU, eager), as a reference for `bench_train.py`.

The same update as `pdgn_jax.learner.agents.ParamAgent.update` with the spread paper config (SPEC
§4): critic TD loss (Eq. 1) against target networks on o′ with the stored graph C_t, then the actor
loss (Eq. 7) against the updated, frozen critic on reparametrised samples of the tanh-squashed
Gaussian, + λ·TRR (Eq. 4: KL of the relation kernels' attention at o_t to a fixed target at
o_{t+1}, online actor); global-norm clipping, Adam with the two Robbins–Monro step sizes, soft
target updates.
Layers: encoder 18→32→64, 2 relation kernels (8 heads, 64 wide), policy 192→1024→256→5 (mean and
log-std heads), critic 23→256,128,256→5.

    .venv/bin/python benchmarks/torch_update.py --steps 10          # JSON timing on stdout
    .venv/bin/python benchmarks/torch_update.py --check run.npz      # one step on given params

`--check` reads flax-layout parameters and a batch (written by bench_train.py), runs one update
with the policy mean (deterministic) and prints the losses and the updated parameters' digest, so
bench_train.py can compare them with JAX's update on the same inputs.
This file needs only torch and numpy (`make install-torch`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
import torch
from torch import nn

# spread paper config (experiments/spread.py PAPER; pdgn_jax.config defaults)
CONFIG = dict(
    num_agents=5,
    obs_dim=18,
    num_kinds=5,
    num_neighbors=2,
    batch_size=512,
    encoder_hidden=(32,),
    encoder_out=64,
    n_conv=2,
    conv_hidden=64,
    heads=8,
    policy_hidden=(1024, 256),
    critic_hidden=(256, 128, 256),
    log_std_min=-5.0,
    log_std_max=2.0,
    gamma=0.9,
    tau=0.01,
    trr_lambda=0.03,
    lr_critic=1e-2,
    lr_actor=1e-3,
    lr_kappa=10_000.0,
    lr_critic_power=0.6,
    lr_actor_power=1.0,
    max_grad_norm=10.0,
    low=0.0,  # spread: every kind's parameter lies in [0, 1]
    high=1.0,
)


def mlp(sizes: list[int], activate_final: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or activate_final:
            layers.append(nn.ReLU())
    for m in layers:
        if isinstance(m, nn.Linear):  # Kaiming (He) normal, zero bias, as the flax networks
            nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            nn.init.zeros_(m.bias)
    return nn.Sequential(*layers)


class RelationKernel(nn.Module):
    """Multi-head dot-product attention over self + graph neighbours (Eq. 2–3)."""

    def __init__(self, width: int, hidden: int, heads: int):
        super().__init__()
        self.heads, self.d_k = heads, hidden // heads
        self.query, self.key, self.value = (mlp([width, hidden], False) for _ in range(3))
        self.out = mlp([hidden, width], True)

    def forward(self, h, index, valid):
        b, n, _ = h.shape
        rows = torch.arange(b)[:, None, None]
        q = self.query(h).view(b, n, self.heads, self.d_k)
        k = self.key(h).view(b, n, self.heads, self.d_k)[rows, index]  # [B, N, S, H, d_k]
        v = self.value(h).view(b, n, self.heads, self.d_k)[rows, index]
        logits = torch.einsum("bnhd,bnshd->bnhs", q, k) / math.sqrt(self.d_k)
        logits = logits.masked_fill(~valid[:, :, None, :], -1e30)
        attention = torch.softmax(logits, dim=-1)
        mixed = torch.einsum("bnhs,bnshd->bnhd", attention, v).reshape(b, n, -1)
        return self.out(mixed), attention


class Actor(nn.Module):
    def __init__(self, c: dict):
        super().__init__()
        self.encoder = mlp([c["obs_dim"], *c["encoder_hidden"], c["encoder_out"]], True)
        self.kernels = nn.ModuleList(
            RelationKernel(c["encoder_out"], c["conv_hidden"], c["heads"])
            for _ in range(c["n_conv"])
        )
        width = c["encoder_out"] * (c["n_conv"] + 1)
        self.trunk = mlp([width, *c["policy_hidden"]], True)
        self.mean = mlp([c["policy_hidden"][-1], c["num_kinds"]], False)
        self.log_std = mlp([c["policy_hidden"][-1], c["num_kinds"]], False)
        self.log_std_range = (c["log_std_min"], c["log_std_max"])

    def relations(self, obs, index, valid):
        """Encoder + relation kernels: (DenseNet features, attention [conv, B, N, H, S])."""
        h = self.encoder(obs)
        features, attentions = [h], []
        for kernel in self.kernels:
            h, attention = kernel(h, index, valid)
            features.append(h)
            attentions.append(attention)
        return torch.cat(features, dim=-1), torch.stack(attentions)

    def forward(self, obs, index, valid):
        features, attention = self.relations(obs, index, valid)
        x = self.trunk(features)
        return self.mean(x), self.log_std(x).clamp(*self.log_std_range), attention


class Critic(nn.Module):
    def __init__(self, c: dict):
        super().__init__()
        self.q = mlp([c["obs_dim"] + c["num_kinds"], *c["critic_hidden"], c["num_kinds"]], False)

    def forward(self, obs, x):
        return self.q(torch.cat([obs, x], dim=-1))


def neighbourhood(neighbors, mask):
    """B+(i): self in slot 0, then the graph neighbours -> (index [B, N, S], valid [B, N, S])."""
    b, n, _ = neighbors.shape
    self_idx = torch.arange(n).expand(b, n)[..., None]
    index = torch.cat([self_idx, neighbors], dim=-1)
    valid = torch.cat([torch.ones(b, n, 1, dtype=torch.bool), mask], dim=-1)
    return index, valid


class TorchPDGN:
    """Networks, targets, optimisers and the update; `sample=False` uses the policy mean."""

    def __init__(self, c: dict = CONFIG, seed: int = 0, sample: bool = True):
        torch.manual_seed(seed)
        self.c, self.sample = c, sample
        self.actor, self.critic = Actor(c), Critic(c)
        self.actor_target, self.critic_target = Actor(c), Critic(c)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        for p in [*self.actor_target.parameters(), *self.critic_target.parameters()]:
            p.requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c["lr_actor"], foreach=True)
        self.critic_opt = torch.optim.Adam(
            self.critic.parameters(), lr=c["lr_critic"], foreach=True
        )
        self.steps = 0

    def squash(self, u):
        lo, hi = self.c["low"], self.c["high"]
        return torch.tanh(u) * (hi - lo) / 2 + (hi + lo) / 2

    def normalise(self, x):
        lo, hi = self.c["low"], self.c["high"]
        return 2.0 * (x - lo) / (hi - lo) - 1.0

    def _step(self, opt, params, loss, lr):
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.c["max_grad_norm"] > 0:
            torch.nn.utils.clip_grad_norm_(params, self.c["max_grad_norm"], foreach=True)
        for group in opt.param_groups:
            group["lr"] = lr
        opt.step()

    def update(self, batch: dict) -> dict:
        c, k = self.c, float(self.steps)
        index, valid = neighbourhood(batch["neighbors"], batch["neighbor_mask"])
        # CRITIC (Eq. 1): y = r + γ·max_k Q′(o′, x′(o′, C_t)), the stored graph for o′ too
        with torch.no_grad():
            mean, _, _ = self.actor_target(batch["next_obs"], index, valid)
            next_q = self.critic_target(batch["next_obs"], self.normalise(self.squash(mean)))
            not_done = 1.0 - batch["terminal"].float()[:, None]
            y = batch["reward"] + c["gamma"] * not_done * next_q.max(dim=-1).values
        q = self.critic(batch["obs"], self.normalise(batch["param"]))
        q_taken = q.gather(-1, batch["kind"][..., None].long())[..., 0]
        critic_loss = ((y - q_taken) ** 2).mean()
        lr_c = c["lr_critic"] / (1 + k / c["lr_kappa"]) ** c["lr_critic_power"]
        self._step(self.critic_opt, list(self.critic.parameters()), critic_loss, lr_c)
        # ACTOR (Eq. 7) against the updated critic, held fixed; + λ·TRR (Eq. 4)
        mean, log_std, attention = self.actor(batch["obs"], index, valid)
        u = mean + torch.exp(log_std) * batch["noise"] if self.sample else mean
        for p in self.critic.parameters():
            p.requires_grad_(False)
        objective = -self.critic(batch["obs"], self.normalise(self.squash(u))).sum(-1).mean()
        for p in self.critic.parameters():
            p.requires_grad_(True)
        with torch.no_grad():
            _, target = self.actor.relations(batch["next_obs"], index, valid)
        tiny = torch.finfo(attention.dtype).tiny
        ok = valid[None, :, :, None, :] & (attention > 0)
        log_ratio = torch.log(attention.clamp_min(tiny)) - torch.log(target.clamp_min(tiny))
        trr = torch.where(ok, attention * log_ratio, torch.zeros(())).sum(-1).mean()
        lr_a = c["lr_actor"] / (1 + k / c["lr_kappa"]) ** c["lr_actor_power"]
        self._step(
            self.actor_opt, list(self.actor.parameters()), objective + c["trr_lambda"] * trr, lr_a
        )
        # TARGETS: θ′ ← τθ + (1 − τ)θ′
        with torch.no_grad():
            for online, target_net in (
                (self.actor, self.actor_target),
                (self.critic, self.critic_target),
            ):
                torch._foreach_lerp_(
                    list(target_net.parameters()), list(online.parameters()), c["tau"]
                )
        self.steps += 1
        return {
            "critic_loss": critic_loss.item(),
            "actor_loss": objective.item(),
            "trr_loss": trr.item(),
        }


def random_batch(c: dict = CONFIG, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    b, n, d, k = c["batch_size"], c["num_agents"], c["obs_dim"], c["num_kinds"]
    return {
        "obs": torch.randn(b, n, d, generator=g),
        "next_obs": torch.randn(b, n, d, generator=g),
        "param": torch.rand(b, n, k, generator=g),
        "kind": torch.randint(0, k, (b, n), generator=g),
        "neighbors": torch.randint(0, n, (b, n, c["num_neighbors"]), generator=g),
        "neighbor_mask": torch.rand(b, n, c["num_neighbors"], generator=g) < 0.9,
        "reward": torch.randn(b, n, generator=g),
        "terminal": torch.zeros(b, dtype=torch.bool),
        "noise": torch.randn(b, n, k, generator=g),
    }


def count_flops(agent: TorchPDGN, batch: dict) -> int:
    """FLOPs of one update as torch's FlopCounterMode counts them (matmuls and attention)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        agent.update(batch)
    return int(counter.get_total_flops())


def time_updates(steps: int, threads: int, warmup: int = 2) -> dict:
    torch.set_num_threads(threads)
    agent, batch = TorchPDGN(), random_batch()
    flops = count_flops(agent, batch)
    for _ in range(warmup):
        agent.update(batch)
    walls, cpus = [], []
    for _ in range(steps):
        t0, c0 = time.perf_counter(), time.process_time()
        agent.update(batch)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "steps": steps,
        "wall_min_s": min(walls),
        "wall_median_s": float(np.median(walls)),
        "cpu_median_s": float(np.median(cpus)),
        "flops": flops,
    }


# CHECK: flax-layout parameters in, the same update, losses and a digest of the new parameters out
def _load_dense(linear: nn.Linear, kernel: np.ndarray, bias: np.ndarray):
    with torch.no_grad():
        linear.weight.copy_(torch.from_numpy(kernel.T.copy()))
        linear.bias.copy_(torch.from_numpy(bias))


def _dense_layers(seq: nn.Sequential) -> list[nn.Linear]:
    return [m for m in seq if isinstance(m, nn.Linear)]


def flax_names(c: dict = CONFIG) -> tuple[list, list]:
    """(actor, critic) flax parameter paths paired with the torch Linear layers, in order."""
    n_enc = len(c["encoder_hidden"]) + 1
    actor = [("encoder", f"Dense_{i}") for i in range(n_enc)]
    for j in range(c["n_conv"]):
        actor += [(f"RelationKernel_{j}", name) for name in ("query", "key", "value", "out")]
    actor += [(f"Dense_{i}",) for i in range(len(c["policy_hidden"]))] + [("mean",), ("log_std",)]
    critic = [("q", f"Dense_{i}") for i in range(len(c["critic_hidden"]) + 1)]
    return actor, critic


def _actor_layers(actor: Actor) -> list[nn.Linear]:
    layers = _dense_layers(actor.encoder)
    for kernel in actor.kernels:
        layers += [
            _dense_layers(m)[0] for m in (kernel.query, kernel.key, kernel.value, kernel.out)
        ]
    return (
        layers
        + _dense_layers(actor.trunk)
        + _dense_layers(actor.mean)
        + _dense_layers(actor.log_std)
    )


def check(path: str) -> dict:
    """One deterministic update (policy mean) from the parameters and batch in `path` (.npz with
    keys like `actor/encoder/Dense_0/kernel` and `batch/obs`)."""
    data = np.load(path)
    agent = TorchPDGN(sample=False)
    actor_names, critic_names = flax_names()
    nets = {
        "actor": (_actor_layers(agent.actor), actor_names),
        "actor_target": (_actor_layers(agent.actor_target), actor_names),
        "critic": (_dense_layers(agent.critic.q), critic_names),
        "critic_target": (_dense_layers(agent.critic_target.q), critic_names),
    }
    for prefix, (layers, names) in nets.items():
        for layer, name in zip(layers, names):
            stem = "/".join((prefix, *name))
            _load_dense(layer, data[stem + "/kernel"], data[stem + "/bias"])
    batch = {
        k.split("/", 1)[1]: torch.from_numpy(data[k]) for k in data.files if k.startswith("batch/")
    }
    batch["neighbors"] = batch["neighbors"].long()
    losses = agent.update(batch)
    digest = {}
    for prefix, (layers, names) in nets.items():
        for layer, name in zip(layers, names):
            digest["/".join((prefix, *name, "kernel"))] = layer.weight.detach().numpy().T.tolist()
    return {"losses": losses, "kernels": digest}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=10, help="timed updates")
    parser.add_argument("--threads", type=int, default=os.cpu_count(), help="torch threads")
    parser.add_argument("--check", metavar="NPZ", help="run one update on these params, print it")
    args = parser.parse_args()
    if args.check:
        torch.set_num_threads(args.threads)
        print(json.dumps(check(args.check)))
    else:
        print(json.dumps(time_updates(args.steps, args.threads)))


if __name__ == "__main__":
    main()
