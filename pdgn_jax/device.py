"""The machine a run compiles for, as the run records it: JAX's backend and the seed axis that
`seed_axis="auto"` picks there (the start line of the log and every timing.jsonl row), and the
one warning an accelerator run under float64 gets (docs/gpu.md, docs/design.md).

    placement(config)   # {"backend": "cpu", "seed_axis": "map"}
    x64_warning()       # None, or one line for the log
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs_jax.core import float_dtype
from pdgn_jax.config import TrainConfig


def placement(config: TrainConfig) -> dict[str, str]:
    """{"backend": "cpu" | "gpu" | "tpu", "seed_axis": "map" | "vmap"}: where a run of `config`
    compiles on this machine and the seed axis its program is built with there (what
    `TrainConfig.seed_axis_for` makes of the setting, "auto" included)."""
    backend = jax.default_backend()
    return {"backend": backend, "seed_axis": config.seed_axis_for(backend)}


def x64_warning() -> str | None:
    """One line when a GPU or TPU run is under `jax_enable_x64`, else None. The envs, the replay
    and the rewards are then float64 end to end (SPEC §3: deliberate, the exact-conformance
    tests need it), and the networks they feed compute in float64 too (their parameters stay
    float32; every matmul of a smoke chunk is f64), which accelerators run far slower than
    float32 (no tensor cores; on most GPUs a small fraction of the float32 rate) in twice the
    memory. A warning, not an error: float64 may be what the user asked for. On CPU, where x64
    is how the exact comparisons run and the penalty is the vectors' width, nothing is said."""
    backend = jax.default_backend()
    if backend == "cpu" or float_dtype() != jnp.float64:
        return None
    return (
        f"pdgn: warning: jax_enable_x64 is on, so the envs, replay and rewards run in float64, "
        f"which is slow on a {backend.upper()}; unset JAX_ENABLE_X64 to train in float32"
    )
