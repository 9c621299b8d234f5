"""Orbax checkpoints of the whole runner state (params, optimiser states, buffers, keys, counter).

Saving everything makes a resumed run bitwise identical to an uninterrupted one.
"""

from __future__ import annotations

import logging
from pathlib import Path

import jax
import orbax.checkpoint as ocp

from pdgn_jax.errors import UserError

# orbax logs every save at INFO through absl; the run's own log says what matters
logging.getLogger("absl").setLevel(logging.WARNING)


class Checkpoints:
    """The checkpoints of one run directory (`DIR/checkpoints/<episode>`), the last `keep` kept."""

    def __init__(self, run_dir: Path, keep: int):
        self.directory = (Path(run_dir) / "checkpoints").absolute()
        options = ocp.CheckpointManagerOptions(
            max_to_keep=keep, create=True, enable_async_checkpointing=False
        )
        self.manager = ocp.CheckpointManager(self.directory, options=options)

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, episode: int, state) -> None:
        self.manager.save(episode, args=ocp.args.StandardSave(state), force=True)
        self.manager.wait_until_finished()

    def restore(self, like, episode: int | None = None):
        """The state saved at `episode` (default: latest), shaped like `like`; a missing,
        corrupt or incompatible checkpoint raises UserError naming it."""
        episode = self.latest() if episode is None else episode
        if episode is None:
            raise UserError(f"no checkpoint in {self.directory}")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
        try:
            return self.manager.restore(episode, args=ocp.args.StandardRestore(abstract))
        except Exception as e:  # orbax raises many types; all mean "cannot use this checkpoint"
            raise self._unusable(episode, e) from None

    def restore_agents(self, like, episode: int | None = None):
        """Only the agents of the saved runner state (a partial restore): the replay buffers,
        GBs per seed at the engagement paper size, are neither allocated nor read.

        like: a RunnerState or its `jax.eval_shape` -> (agents with a leading seed axis, episode)
        """
        episode = self.latest() if episode is None else episode
        if episode is None:
            raise UserError(f"no checkpoint in {self.directory}")
        abstract = {
            "seeds": {"agent": jax.tree.map(ocp.utils.to_shape_dtype_struct, like.seeds.agent)},
            "episode": like.episode,
        }
        # the CheckpointManager's single unnamed item lives in <episode>/default
        path = self.directory / str(episode) / "default"
        try:
            with ocp.PyTreeCheckpointer() as reader:
                restored = reader.restore(
                    path,
                    args=ocp.args.PyTreeRestore(
                        item=abstract,
                        restore_args=ocp.checkpoint_utils.construct_restore_args(abstract),
                        partial_restore=True,
                    ),
                )
        except Exception as e:  # orbax raises many types; all mean "cannot use this checkpoint"
            raise self._unusable(episode, e) from None
        # A partial restore hands back the placeholders of what the checkpoint lacks, unread.
        got = jax.tree.leaves(restored["seeds"]["agent"])
        want = jax.tree.leaves(abstract["seeds"]["agent"])
        if any(not hasattr(g, "__array__") or g.shape != w.shape for g, w in zip(got, want)):
            raise UserError(
                f"checkpoint {self.directory / str(episode)} does not match this run's config "
                "(the agent's parameters have other names or shapes)"
            )
        return restored["seeds"]["agent"], int(restored["episode"])

    def _unusable(self, episode: int, e: Exception) -> UserError:
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        return UserError(
            f"checkpoint {self.directory / str(episode)} is corrupt or does not match this "
            f"run's config ({type(e).__name__}: {first})"
        )

    def close(self) -> None:
        self.manager.close()
