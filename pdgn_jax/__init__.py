"""P-DGN in JAX: networks, losses, replay, agents and the compiled trainer (SPEC §4).

XLA:CPU setting, applied on import (before JAX creates its CPU backend): XLA_FLAGS gets
`--xla_cpu_experimental_ynn_fusion_type=` (an empty list: no YNNPACK fusions), so dots and
reductions go to XLA's own multi-threaded Eigen path instead of this jaxlib's default YNNPACK
fusions. Measured on the project's 2-core machines (paper-config update step; `make bench-train`
shows both in one run, docs/benchmarks/bench_train.md): with 5 seeds YNNPACK's per-seed batched
matmuls cost ~12% more CPU time and the step ran 1.1-1.2x slower; while other processes share the
cores its matmuls stayed near one core's rate (~145 GFLOP/s for 2560x192 @ 192x1024) where Eigen's
reached 155-270; one seed on a quiet machine is on par.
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
