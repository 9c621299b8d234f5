"""Orbax checkpoints of the whole runner state (params, optimiser states, buffers, keys, counter).

Saving everything makes a resumed run bitwise identical to an uninterrupted one.
"""

from __future__ import annotations

import errno
import logging
import math
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp

from pdgn_jax.errors import UserError

# orbax logs every save at INFO through absl; the run's own log says what matters
logging.getLogger("absl").setLevel(logging.WARNING)

# orbax writes a checkpoint into <episode>.orbax-checkpoint-tmp-<time> and renames it when done
TMP_MARK = ".orbax-checkpoint-tmp"


class Checkpoints:
    """The checkpoints of one run directory (`DIR/checkpoints/<episode>`), the last `keep` kept."""

    def __init__(self, run_dir: Path, keep: int, log=None):
        """`log` given: this process owns the run (holds its lock) and may tidy it: the
        temporary directories of writes that a kill cut short are removed, saying so."""
        self.directory = (Path(run_dir) / "checkpoints").absolute()
        self.keep, self.log = keep, log
        if log is not None:
            for tmp in self._temporaries():
                log(f"pdgn: removed {tmp}, a checkpoint write that was cut short")
        self._open()

    def _open(self) -> None:
        options = ocp.CheckpointManagerOptions(
            max_to_keep=self.keep, create=True, enable_async_checkpointing=False
        )
        self.manager = ocp.CheckpointManager(self.directory, options=options)

    def _temporaries(self) -> list[Path]:
        """Remove (and list) the unfinished writes in the checkpoint directory."""
        found = sorted(self.directory.glob(f"*{TMP_MARK}*")) if self.directory.is_dir() else []
        for tmp in found:
            shutil.rmtree(tmp, ignore_errors=True)
        return found

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, episode: int, state) -> None:
        """Save, or leave nothing behind: a failed write (a full disk, a second Ctrl-C) removes
        its temporary directory, so the last good checkpoint stays the latest."""
        try:
            stored = _storable(_without_config(state))
            self.manager.save(episode, args=ocp.args.StandardSave(stored), force=True)
            self.manager.wait_until_finished()
        except BaseException as e:
            self._temporaries()
            if not isinstance(e, OSError) and "No space left on device" in str(e):
                # tensorstore reports a full disk as its own error type; say what it is
                raise OSError(errno.ENOSPC, "No space left on device", str(self.directory)) from e
            raise

    def restore(self, like, episode: int | None = None):
        """The state saved at `episode` (default: latest), shaped like `like`; a missing,
        corrupt or incompatible checkpoint raises UserError naming it.

        Without `episode`, a latest checkpoint that cannot be read falls back to the newest that
        can, saying so; the unreadable ones move to checkpoints-corrupt/ (kept, not deleted) so
        that the run can save those episodes again. If none can be read, nothing is moved."""
        if episode is not None:
            return self._restore(like, episode)
        steps = sorted(self.manager.all_steps(), reverse=True)
        if not steps:
            raise UserError(f"no checkpoint in {self.directory}")
        failures = []
        for step in steps:
            try:
                state = self._restore(like, step)
            except UserError as e:
                failures.append((step, e))
                continue
            if failures and self.log is not None:  # only the run's owner tidies it
                self._set_aside([s for s, _ in failures], step)
            return state
        raise failures[0][1]

    def _restore(self, like, episode: int):
        stored_like = _without_config(like)
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _storable(stored_like))
        try:
            restored = self.manager.restore(episode, args=ocp.args.StandardRestore(abstract))
        except Exception as e:  # orbax raises many types; all mean "cannot use this checkpoint"
            raise self._unusable(episode, e) from None
        restored = _unstored(restored, stored_like)
        return restored.replace(hparams=like.hparams) if hasattr(like, "hparams") else restored

    def _set_aside(self, bad: list[int], good: int) -> None:
        aside = self.directory.parent / "checkpoints-corrupt"
        aside.mkdir(exist_ok=True)
        self.manager.close()
        for step in bad:
            target = aside / str(step)
            if target.exists():
                shutil.rmtree(target)
            shutil.move(self.directory / str(step), target)
        self._open()
        names = ", ".join(str(s) for s in bad)
        self.log(
            f"pdgn: checkpoint(s) {names} cannot be read (moved to {aside}); "
            f"falling back to the checkpoint at episode {good}"
        )

    def restore_agents(self, like, episode: int | None = None):
        """Only the agents of the saved runner state (a partial restore): the replay buffers,
        GBs per seed at the engagement paper size, are neither allocated nor read.

        like: a RunnerState or its `jax.eval_shape` -> (agents with a leading seed axis, episode)
        """
        episode = self.latest() if episode is None else episode
        if episode is None:
            raise UserError(f"no checkpoint in {self.directory}")
        agent_like = like.seeds.agent
        agent_abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _storable(agent_like))
        abstract = {
            "seeds": {"agent": agent_abstract},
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
        return _unstored(restored["seeds"]["agent"], agent_like), int(restored["episode"])

    def _unusable(self, episode: int, e: Exception) -> UserError:
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        return UserError(
            f"checkpoint {self.directory / str(episode)} is corrupt or does not match this "
            f"run's config ({type(e).__name__}: {first})"
        )

    def close(self) -> None:
        self.manager.close()


def _without_config(state):
    """A runner state without its lanes' traced settings (`RunnerState.hparams`): they are the
    run's config (config.json), not state, so the checkpoint format does not depend on them and
    a restore takes them from its template."""
    return state.replace(hparams={}) if hasattr(state, "hparams") else state


# orbax refuses arrays with no elements (a single-agent env's neighbour slots, i32[seeds, B, 1, 0]):
# each is saved as one placeholder element and rebuilt from the template's shape on restore.
def _is_empty(x) -> bool:
    return math.prod(x.shape) == 0


def _storable(tree):
    return jax.tree.map(lambda x: jnp.zeros((1,), x.dtype) if _is_empty(x) else x, tree)


def _unstored(restored, like):
    return jax.tree.map(
        lambda r, x: jnp.zeros(x.shape, x.dtype) if _is_empty(x) else r, restored, like
    )
