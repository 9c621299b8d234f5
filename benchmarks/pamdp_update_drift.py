"""How far our bester-mpdqn update drifts from theirs over thousands of updates on the same
batches, against how far their own update drifts from itself in float64 (docs/pamdp-original.md).

Not project code; runs in the hybrid venv (make install-hybrid) with the checkouts given as for
benchmarks/pamdp_original.py:

    .venv-hybrid/bin/python benchmarks/pamdp_update_drift.py \\
        runs/pamdp-original/platform/seed-1/checkpoint.pkl --updates 2000

Both sides start from their MultiPassPDQNAgent's initial weights for --seed (Platform, their run
script's defaults), loaded into ours; every update gets the same batch of 128, drawn with a
fixed RandomState from the replay memory of the checkpoint given (a run of the original). The
printout: after some updates, the largest |ΔQ| and |Δx| on 512 fixed states, and the share of
states whose greedy kind differs, for ours against theirs and for theirs in float64 against
theirs (float32): the growth a rounding difference alone gives.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

REPORT = (1, 10, 100, 300, 1000, 2000, 5000, 10000)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", help="a checkpoint.pkl of pamdp_original.py train (platform)")
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    for name, (var, _) in REPOS.items():
        parser.add_argument(
            "--" + name.replace("_", "-"), dest=name, metavar="DIR", help=f"or {var}"
        )
    args = parser.parse_args()
    try:
        repos = P.enter(args, ("mpdqn", "gym_platform"))
    except P.Problem as e:
        print(f"pamdp_update_drift: {e}", file=sys.stderr)
        return 2
    import jax.numpy as jnp
    import numpy as np
    import torch
    from pamdp_our_agent import OurAgent

    torch.set_num_threads(1)
    replay = P.load_checkpoint(args.checkpoint)["agent"].replay_memory
    opts = P.script_defaults(repos[0], "platform")
    np.random.seed(args.seed)
    theirs = P.Domain("platform", args.seed, opts).make_agent(args.seed)
    ours = OurAgent(args.seed, opts, theirs)
    wide = copy.deepcopy(theirs)
    for net in (wide.actor, wide.actor_param, wide.actor_target, wide.actor_param_target):
        net.double()

    class Batch:  # what each agent's update samples: the batch of this step, in its dtype
        def __init__(self, dtype):
            self.dtype, self.batch = dtype, None

        def sample(self, n, random_machine=None):
            return tuple(np.asarray(x, self.dtype) for x in self.batch)

    b32, b64 = Batch(np.float32), Batch(np.float64)
    theirs.replay_memory, ours.replay_memory, wide.replay_memory = b32, b32, b64
    theirs._step = wide._step = 10**9  # past their warm-up: every call updates
    states = np.random.RandomState(1).uniform(-1, 1, (512, 9)).astype(np.float32)

    def torch_q(agent):
        s = torch.from_numpy(states)
        if next(agent.actor.parameters()).dtype == torch.float64:
            s = s.double()
        with torch.no_grad():
            x = agent.actor_param(s)
            return x.numpy(), agent.actor(s, x).numpy()

    def our_q():
        s = jnp.asarray(states)[:, None, :]
        x = ours.agent.parameters(ours.state.actor, s)
        return np.asarray(x)[:, 0], np.asarray(ours.agent.q_values(ours.state.critic, s, x))[:, 0]

    def line(name, a, b):
        (xa, qa), (xb, qb) = a, b
        kinds = np.mean(qa.argmax(1) != qb.argmax(1))
        return (
            f"{name}: max|ΔQ| {np.abs(qa - qb).max():.2e}, max|Δx| {np.abs(xa - xb).max():.2e}, "
            f"kinds differ {kinds:.3f}"
        )

    draws = np.random.RandomState(123)
    for i in range(1, args.updates + 1):
        b32.batch = b64.batch = replay.sample(128, random_machine=draws)
        theirs._optimize_td_loss()
        wide._optimize_td_loss()
        ours._optimize()
        if i in REPORT or i == args.updates:
            ref = torch_q(theirs)
            print(
                f"update {i} (their |Q| {np.abs(ref[1]).mean():.3f}): "
                f"{line('ours', ref, our_q())}; {line('theirs f64', ref, torch_q(wide))}",
                flush=True,
            )
    return 0


sys.path.insert(0, str(Path(__file__).parent))
import pamdp_original as P  # noqa: E402  (this folder's script; it imports nothing heavy)

REPOS = P.REPOS

if __name__ == "__main__":
    sys.exit(main())
