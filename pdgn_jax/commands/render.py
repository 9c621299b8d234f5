"""`pdgn render RUN`: animate one greedy evaluation episode of a run's latest checkpoint.

The episode is the trainer's evaluation episode (greedy kind, mean parameters, no ε; the same
key splitting as `Trainer.rollout`), of one seed's restored agent, from the key
`PRNGKey(--episode-seed)`; it is recorded in one compiled scan (`pdgn_jax.driver.rollout`), then
drawn by
`envs_jax.render`.
A fixed controller (os-scripted) has no parameters to restore: its controller runs as in the run.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pdgn_jax.errors import UserError

# Per env: states per GIF frame, frames per second, so that a default episode is a few seconds and
# a few MB (400 engagement steps -> 101 frames).
DEFAULT_EVERY = {"spread": 1, "engagement": 4}
DEFAULT_FPS = {"spread": 4.0, "engagement": 10.0}


def add_arguments(parser) -> None:
    parser.add_argument("run_dir", type=Path, metavar="RUN", help="a run directory (pdgn train)")
    parser.add_argument("--seed", type=int, help="which of the run's seeds (default: its first)")
    parser.add_argument(
        "--out", type=Path, help="the GIF (default RUN/render-seed<i>.gif); a .png still beside it"
    )
    parser.add_argument(
        "--episode-seed", type=int, default=0, help="key of the evaluation episode (default 0)"
    )
    parser.add_argument(
        "--fps", type=float, help="frames per second (default: spread 4, engagement 10)"
    )
    parser.add_argument(
        "--every", type=int, help="draw every k-th state (default: spread 1, engagement 4)"
    )
    parser.add_argument("--dpi", type=int, default=80, help="GIF resolution (default 80)")


def run(args) -> int:
    from envs_jax import render
    from pdgn_jax.driver.runner import load_run_config

    config, seeds = load_run_config(args.run_dir)
    seed = seeds[0] if args.seed is None else args.seed
    if seed not in seeds:
        raise UserError(f"seed {seed} is not in {args.run_dir} (its seeds: {seeds})")
    every = DEFAULT_EVERY.get(config.env, 1) if args.every is None else args.every
    fps = DEFAULT_FPS.get(config.env, 10.0) if args.fps is None else args.fps
    if every < 1 or fps <= 0 or args.dpi < 10:
        raise UserError(
            f"need --every >= 1, --fps > 0, --dpi >= 10 (got {every}, {fps}, {args.dpi})"
        )
    if config.env not in render.DRAW:
        raise UserError(f"pdgn render draws {', '.join(render.DRAW)}, not env {config.env!r}")
    out = args.out or args.run_dir / f"render-seed{seed}.gif"
    if out.suffix.lower() != ".gif":
        raise UserError(f"--out {out}: the animation is a .gif")
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: directory {out.parent} does not exist")

    episode = record(args.run_dir, config, seeds, seed, args.episode_seed)
    frames = render.save_animation(episode, out, every=every, fps=fps, dpi=args.dpi)
    still = render.save_still(episode, out.with_suffix(".png"))
    print(
        f"pdgn: rendered {config.env}/{config.algo} seed {seed}, {episode.num_steps} steps "
        f"(episode reward {float(episode.reward.sum()):.2f}) -> {out} ({len(frames)} frames), "
        f"{still}"
    )
    return 0


def to_episode(env, recorded, label: str = ""):
    """Cut a `record_rollout` after its valid steps (up to the first `done`) and turn it into a
    numpy `render.Episode`."""
    import jax
    import numpy as np

    from envs_jax import render

    rec = jax.device_get(recorded)
    steps = int(np.sum(rec["valid"]))

    def states_and_final(now, after):  # s_0 … s_{T−1} from `now`, then s_T from `after`
        return np.concatenate([np.asarray(now)[:steps], np.asarray(after)[steps - 1 : steps]])

    state, nxt = rec["state"], rec["next_state"]
    states = {
        f.name: states_and_final(getattr(state, f.name), getattr(nxt, f.name))
        for f in dataclasses.fields(state)
    }
    per_step = {
        k: np.asarray(rec[k])[:steps] for k in ("kind", "param", "fire_outcome") if k in rec
    }
    authorized = None
    if env.name == "engagement":
        from envs_jax.engagement_dynamics import authorization

        authorized = np.asarray(authorization(states["agent_type"][0], env.config.num_targets))
    return render.Episode(
        env=env.name,
        config=env.config,
        states=states,
        neighbors=states_and_final(rec["neighbors"], rec["next_neighbors"]),
        neighbor_mask=states_and_final(rec["neighbor_mask"], rec["next_neighbor_mask"]),
        reward=np.asarray(rec["reward"])[:steps],
        steps=per_step,
        authorized=authorized,
        label=label,
    )


def record(run_dir: Path, config, seeds: list[int], seed: int, episode_seed: int):
    """The `render.Episode` of seed `seed`'s greedy evaluation episode from `episode_seed`."""
    import jax

    from pdgn_jax.driver.rollout import record_rollout, restore_agent
    from pdgn_jax.learner.trainer import Trainer

    trainer = Trainer(config)
    agent, ckpt_episode = restore_agent(Path(run_dir), trainer, seeds, seed)
    rollout = jax.jit(lambda agent, key: record_rollout(trainer, agent, key))
    recorded = rollout(agent, jax.random.PRNGKey(episode_seed))
    plural = "" if ckpt_episode == 1 else "s"
    weights = f"checkpoint after {ckpt_episode} episode{plural}"
    if not config.learns:
        weights = "fixed controller"
    label = (
        f"{config.env} · {config.algo} · seed {seed} · {weights} · greedy evaluation, "
        f"episode seed {episode_seed}"
    )
    return to_episode(trainer.env, recorded, label)
