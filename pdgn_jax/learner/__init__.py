"""The learner: everything that runs inside the compiled training program.

The networks (Flax), the losses (Eq. 1, 4, 7), the agents (the algorithms as configurations of
shared parts; `registry` maps each algorithm's name to its agent class), the replay buffer, the
schedules (ε, the two-timescale step sizes, soft updates), the traced hyper-parameters, and the
trainer that scans collect → replay → update over episodes (the "step" schedule's loop beside it).

May import: jax, flax, optax, distrax, numpy, `envs_jax`, and `pdgn_jax.config`,
`pdgn_jax.algorithms`, `pdgn_jax.errors`. Never `pdgn_jax.driver`, `pdgn_jax.report` or
`pdgn_jax.commands` (tests/test_layout.py): nothing here knows about files, processes or reports.
"""
