"""The driver: the Python that runs the compiled program from outside, between its chunks.

The runner (chunks in; metrics, checkpoints, progress and signals out) and its reading of a
chunk's metrics (chunk_metrics: rows, failures, the bar's text), the run directory's files
and its lock, orbax checkpoints, the layout of lanes over devices and processes, sweeps (points as
lanes of as few programs as their settings allow), the experiment loggers, and greedy rollouts of
a saved run (for render and benchmarks).

May import: `pdgn_jax.learner`, `pdgn_jax.config`, `pdgn_jax.algorithms`, `pdgn_jax.errors`,
`pdgn_jax.report` (a sweep's summaries are read as the report reads them), `envs_jax`, jax,
orbax. Never `pdgn_jax.commands` (tests/test_layout.py).
"""
