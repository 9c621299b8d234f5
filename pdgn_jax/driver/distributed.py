"""Several processes (hosts) in one run, on JAX's own distributed runtime (docs/scale-out.md).

`pdgn train|experiment|sweep --coordinator HOST:PORT --num-processes P --process-id I` (or, with
none of these, SLURM's variables when a job step has several tasks) calls
`jax.distributed.initialize` before anything touches a device. On CPUs the processes' collectives
(the metrics' all-gather, orbax's barriers) go over gloo. Every process runs the same command;
the lanes are laid out over all processes' devices (devices.py) and only process 0 writes the
run's files (`primary`).
"""

from __future__ import annotations

import os

import jax

from pdgn_jax.errors import UserError


def add_arguments(parser) -> None:
    parser.add_argument(
        "--devices",
        metavar="N|all",
        help="how many of this process's devices the seeds and points are laid out over "
        "(default all; results do not depend on it)",
    )
    parser.add_argument(
        "--coordinator", metavar="HOST:PORT", help="process 0's address, for a multi-process run"
    )
    parser.add_argument("--num-processes", type=int, metavar="P", help="processes in the run")
    parser.add_argument("--process-id", type=int, metavar="I", help="this process, 0..P-1")


def _flags(args) -> dict | None:
    given = {
        "coordinator_address": getattr(args, "coordinator", None),
        "num_processes": getattr(args, "num_processes", None),
        "process_id": getattr(args, "process_id", None),
    }
    if all(v is None for v in given.values()):
        return None
    missing = [k for k, v in given.items() if v is None]
    if missing:
        names = " ".join("--" + _OPTION[k] for k in missing)
        raise UserError(
            "--coordinator, --num-processes and --process-id go together; missing " + names
        )
    if given["num_processes"] < 1 or not 0 <= given["process_id"] < given["num_processes"]:
        raise UserError(
            f"--process-id {given['process_id']} with --num-processes "
            f"{given['num_processes']}: need 0 <= process id < processes"
        )
    host, _, port = given["coordinator_address"].rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"--coordinator {given['coordinator_address']}: give HOST:PORT")
    return given


_OPTION = {
    "coordinator_address": "coordinator",
    "num_processes": "num-processes",
    "process_id": "process-id",
}


def in_slurm_job_step(environ=os.environ) -> bool:
    """A SLURM job step with several tasks: jax.distributed.initialize() reads the rest."""
    return "SLURM_JOB_ID" in environ and int(environ.get("SLURM_NTASKS", "1")) > 1


def initialize(args) -> None:
    """Join the run's processes, from the flags or SLURM; one process: nothing to do."""
    flags = _flags(args)
    if flags is None and not in_slurm_job_step():
        return
    if flags is not None and flags["num_processes"] == 1:
        return
    # the CPU client's cross-process collectives; GPUs and TPUs have their own
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(**(flags or {}))
    except Exception as e:  # RuntimeError, ValueError, XlaRuntimeError: one line for the user
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        raise UserError(f"could not join the multi-process run ({first})") from None


def primary() -> bool:
    """Whether this process writes the run's files: process 0, or the only one (without
    touching a device: `pdgn report` never starts a backend for this)."""
    return not jax.distributed.is_initialized() or jax.process_index() == 0


def barrier(name: str) -> None:
    """All processes reach `name` before any goes on (nothing to wait for in one process)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
