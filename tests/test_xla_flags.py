"""pdgn_jax sets its XLA:CPU flag on import (pdgn_jax/__init__.py) and respects the user's own."""

import os
import subprocess
import sys

from pdgn_jax import YNN_FLAG, apply_xla_flags

PROBE = (
    "import pdgn_jax, os, jax, jax.numpy as jnp\n"
    "x = jnp.ones((64, 64))\n"
    "text = jax.jit(jnp.dot).lower(x, x).compile().as_text()\n"
    "print(os.environ['XLA_FLAGS']); print('ynn' in text)\n"
)


def _probe(xla_flags):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if xla_flags is not None:
        env["XLA_FLAGS"] = xla_flags
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    flags, ynn = out.stdout.strip().splitlines()[-2:]
    return flags, ynn == "True"


def test_flag_is_appended_and_kept():
    # XLA reads the environment, so the flag must be written into it, not only returned
    env = {"XLA_FLAGS": "--xla_cpu_enable_fast_math=false", "OTHER": "1"}
    assert apply_xla_flags(env) == f"--xla_cpu_enable_fast_math=false {YNN_FLAG}="
    assert env == {"XLA_FLAGS": f"--xla_cpu_enable_fast_math=false {YNN_FLAG}=", "OTHER": "1"}
    empty = {}
    assert apply_xla_flags(empty) == f"{YNN_FLAG}=" and empty == {"XLA_FLAGS": f"{YNN_FLAG}="}
    own = {"XLA_FLAGS": f"{YNN_FLAG}=individual_dot"}
    assert apply_xla_flags(own) == f"{YNN_FLAG}=individual_dot"
    assert own == {"XLA_FLAGS": f"{YNN_FLAG}=individual_dot"}
    # idempotent: importing twice (or a re-exec) does not append the flag again
    assert apply_xla_flags(env) == f"--xla_cpu_enable_fast_math=false {YNN_FLAG}="


def test_dots_compile_without_ynn_fusions():
    flags, ynn = _probe(None)
    assert flags == f"{YNN_FLAG}=" and not ynn
    flags, ynn = _probe("--xla_cpu_enable_fast_math=false")
    assert flags.endswith(f"{YNN_FLAG}=") and not ynn


def test_users_own_setting_wins():
    flags, ynn = _probe(f"{YNN_FLAG}=individual_dot")
    assert flags == f"{YNN_FLAG}=individual_dot" and ynn
