"""One config file per paper table (`spread`, `engagement`, plus `probe` for tests): each holds
ALGORITHMS, PRESETS (paper | quick | smoke) and, where the paper has one, PAPER_TABLE (the published
results the report sets beside ours) as plain data, importable without JAX."""

from __future__ import annotations

import importlib


def preset_settings(env: str, preset: str, algo: str) -> dict:
    """What experiments/<env>.py sets for `algo` under `preset`: PRESETS[preset] with its
    `algo_overrides[algo]` applied (that key dropped); env settings stay under "env_overrides".
    Raises ModuleNotFoundError (no such file) or KeyError (no such preset)."""
    settings = dict(importlib.import_module(f"experiments.{env}").PRESETS[preset])
    settings.update(settings.pop("algo_overrides", {}).get(algo, {}))
    return settings
