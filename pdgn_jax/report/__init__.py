"""The report: reads run directories (plain files, docs/run-format.md) and writes tables,
statistics and figures. Nothing here trains or imports JAX.

`runs` loads and checks an experiment's run directories, `experiment` builds report.md /
report.json / table.csv and the learning curves, `sweep` the sweep report, `stats` the tests
(Kruskal–Wallis, Dunn, Mann–Whitney, bootstrap CIs, IQM), `plots` and `plots_sweep` the figures.

May import: numpy, scipy, matplotlib, `pdgn_jax.algorithms`, `pdgn_jax.errors`. Never jax,
`envs_jax`, `pdgn_jax.learner`, `pdgn_jax.driver` or `pdgn_jax.config` (which builds envs):
tests/test_layout.py imports every module here in a fresh interpreter and checks that jax is not
loaded.
"""
