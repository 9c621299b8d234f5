"""What the report tests share: three algorithms' final rewards (answers known) and the experiment
directory built from them (tests/fixtures_runs.py writes each run)."""

from pathlib import Path

from fixtures_runs import write_run  # pytest puts tests/ on sys.path (no __init__.py there)

from pdgn_jax.report import experiment as report

PDGN = [-1.0, -2.0, -3.0, -4.0, -5.0]
PDQN = [-4.0, -5.5, -6.0, -7.0, -6.5]
DQN = [-9.0, -8.0, -12.0, -10.0, -11.0]


def experiment(root: Path, **kwargs) -> Path:
    write_run(root / "pdgn", "pdgn", PDGN, **kwargs)
    write_run(root / "pdqn", "pdqn", PDQN, **kwargs)
    write_run(root / "dqn", "dqn", DQN, **kwargs)
    return root


def warnings_of(root: Path, **kwargs) -> list[str]:
    return report.build_report(root, **kwargs)[0]["warnings"]
