"""The recorded pins' tolerance (tests/pins.py) on other instruction sets: XLA:CPU compiles for
AVX2 or SSE4.2 alone when told to (`--xla_cpu_max_isa`), which is the code an AVX2 or an SSE
machine runs; the pins must pass there too, and the small real changes must still fail them."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


@pytest.mark.slow  # two fresh processes, each compiling the spread smoke chunk (~1 min)
@pytest.mark.skipif(platform.machine() != "x86_64", reason="x86 instruction sets")
@pytest.mark.parametrize("isa", ["AVX2", "SSE4_2"])
def test_the_recorded_pins_hold_on_other_instruction_sets(isa):
    env = {**os.environ, "XLA_FLAGS": f"--xla_cpu_max_isa={isa}"}
    pins = "recorded or real_change"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-k", pins]
    cmd.append(str(ROOT / "tests" / "test_trainer_step_schedule.py"))
    done = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:]
    assert "3 passed" in done.stdout, done.stdout[-500:]
