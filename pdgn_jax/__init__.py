"""P-DGN in JAX: networks, losses, replay, agents and the compiled trainer (SPEC §4).

XLA:CPU setting, applied on import (before JAX creates its CPU backend): XLA_FLAGS gets
`--xla_cpu_experimental_ynn_fusion_type=` (an empty list: no YNNPACK fusions). This jaxlib's XLA:CPU
hands dots, reductions and some elementwise ops to YNNPACK fusions by default, and those run on one
thread here: the update step kept one of the two cores busy (a 2560×192 @ 192×1024 matmul ran at
the same ~145 GFLOP/s on one core or two). Without them dots go to XLA's multi-threaded Eigen path
(the same matmul 225–270 GFLOP/s on two cores) and the paper-config update step ran 1.5–1.9× faster;
`make bench-train` measures both in one run (docs/benchmarks/bench_train.md).
A ynn_fusion_type of your own in XLA_FLAGS wins. Like any XLA flag it only takes effect if nothing
ran on the CPU backend before `pdgn_jax` was imported.
"""

from __future__ import annotations

import os

YNN_FLAG = "--xla_cpu_experimental_ynn_fusion_type"


def apply_xla_flags(environ=os.environ) -> str:
    """Append the project's XLA:CPU flag to XLA_FLAGS unless the user set it; returns XLA_FLAGS."""
    flags = environ.get("XLA_FLAGS", "")
    if YNN_FLAG not in flags:
        environ["XLA_FLAGS"] = f"{flags} {YNN_FLAG}=".strip()
    return environ["XLA_FLAGS"]


apply_xla_flags()
