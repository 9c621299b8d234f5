"""Numbers recorded on one machine, compared on another (tests that pin recorded training numbers).

XLA:CPU compiles for the instruction set of the CPU it runs on (AVX-512 here, AVX2 on many AMD
EPYCs, ...), and a vectorised reduction or a fused multiply-add on another instruction set rounds
differently: recorded float32 numbers are bits on the machine that recorded them, not on every
machine. So a pin compares within a tolerance that such rounding stays inside and a real change
of the code exceeds, and a bitwise claim (digests of every array) is checked only on a machine
of the recording's kind (`machine()`), skipped elsewhere with a line naming it.

The tolerances were measured by emulating other instruction sets on the recording machine
(`XLA_FLAGS=--xla_cpu_max_isa=AVX2` and `=SSE4_2`: the compiled code of an AVX2 or SSE machine)
against the recorded numbers of tests/test_trainer_step_schedule.py (spread P-DGN smoke, 6
episodes of 2 seeds): at most 6.5e-7 relative on rewards and the critic and actor losses, 1.7e-4
on the TRR loss (a KL of two nearly equal attention distributions, ~1e-4: its own rounding is a
larger share of it); tests/test_replay_bitwise.py's cases under AVX2 (slow) add a TRR loss of
2.1e-7 off by 9.3e-10 (0.4 %), so the TRR loss also has an absolute floor of 1e-8. A 0.1 %
change of the critic's step size moves the actor loss by 4.4e-3 relative, a 0.01 % change of γ
by 2.7e-4 (tests/test_trainer_step_schedule.py shows both fail the pin). docs/reliability.md
has the table and the commands.
"""

from __future__ import annotations

import platform

import jaxlib
import numpy as np

# (relative, absolute) tolerance per metric: ~10-15× the largest deviation another instruction
# set gave
TOLERANCE = {"trr_loss": (2e-3, 1e-8)}
DEFAULT_TOLERANCE = (1e-5, 0.0)

# the instruction-set extensions XLA:CPU's LLVM backend may compile for (in /proc/cpuinfo's names)
_ISA_FLAGS = (
    "sse4_1",
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "f16c",
    "avx512f",
    "avx512dq",
    "avx512cd",
    "avx512bw",
    "avx512vl",
    "avx512ifma",
    "avx512vbmi",
    "avx512_vbmi2",
    "avx512_vnni",
    "avx512_bf16",
    "avx512_fp16",
    "avx512_bitalg",
    "avx512_vpopcntdq",
    "avx_vnni",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
)


def assert_close_to_recorded(got, want, key: str, where: str = "") -> None:
    """`got` within the recorded `want`'s tolerance for metric `key` (NaN where it is NaN)."""
    rtol, atol = TOLERANCE.get(key, DEFAULT_TOLERANCE)
    np.testing.assert_allclose(
        np.asarray(got, np.float64),
        np.asarray(want, np.float64),
        rtol=rtol,
        atol=atol,
        err_msg=f"{where}{key} is not the recorded one (tests/pins.py: tolerance)",
    )


def machine() -> str:
    """What XLA:CPU compiles for here: the architecture, the instruction-set extensions the CPU
    has (Linux; elsewhere "unknown"), any cap set by XLA_FLAGS, and jaxlib's version."""
    import os

    flags = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    have = set(line.split(":", 1)[1].split())
                    flags = "+".join(x for x in _ISA_FLAGS if x in have)
                    break
    except OSError:
        pass
    cap = [f for f in os.environ.get("XLA_FLAGS", "").split() if "max_isa" in f]
    return " ".join([platform.machine(), flags, *cap, f"jaxlib {jaxlib.__version__}"])
