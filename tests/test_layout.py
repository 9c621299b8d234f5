"""The package by its data flow (pdgn_jax/{learner,driver,report}/__init__.py): which room may
import which. Checked on the imports each module really triggers, transitively, in a fresh
interpreter per room (one module importing another lazily inside a function is caught when that
function's module is imported only if the import is at module level; the static check below
reads every `import` statement, lazy ones included)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PKG = ROOT / "pdgn_jax"


def modules(room: str) -> list[str]:
    return sorted(
        f"pdgn_jax.{room}.{p.stem}" if p.stem != "__init__" else f"pdgn_jax.{room}"
        for p in (PKG / room).glob("*.py")
    )


def loaded_after_import(names: list[str]) -> set[str]:
    """Every module a fresh interpreter has loaded after importing `names`."""
    code = "import sys\n" + "".join(f"import {n}\n" for n in names) + "print(*sys.modules)"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return set(done.stdout.split())


def imported_names(path: Path) -> set[str]:
    """The modules a file names in any import statement, at module level or in a function."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def top(name: str) -> str:
    return name.split(".")[0]


def test_the_report_never_loads_jax_envs_or_the_learner():
    loaded = loaded_after_import([*modules("report"), "pdgn_jax.commands.report"])
    bad = sorted(
        m
        for m in loaded
        if top(m) in ("jax", "jaxlib", "flax", "optax", "envs_jax", "orbax")
        or m.startswith(("pdgn_jax.learner", "pdgn_jax.driver", "pdgn_jax.config"))
    )
    assert not bad, f"the report loads {bad[:8]}"


def test_the_learner_never_loads_the_driver_the_report_or_the_commands():
    loaded = loaded_after_import(modules("learner"))
    bad = sorted(
        m
        for m in loaded
        if m.startswith(("pdgn_jax.driver", "pdgn_jax.report", "pdgn_jax.commands"))
    )
    assert not bad, f"the learner loads {bad}"


@pytest.mark.parametrize(
    "room, forbidden",
    [
        ("learner", ("pdgn_jax.driver", "pdgn_jax.report", "pdgn_jax.commands", "pdgn_jax.cli")),
        ("driver", ("pdgn_jax.commands", "pdgn_jax.cli")),
        (
            "report",
            (
                "jax",
                "flax",
                "optax",
                "envs_jax",
                "pdgn_jax.learner",
                "pdgn_jax.driver",
                "pdgn_jax.config",
            ),
        ),
    ],
)
def test_no_import_statement_points_the_wrong_way(room, forbidden):
    """Lazy imports too: an import inside a function is where a circle hides."""
    wrong = []
    for path in sorted((PKG / room).glob("*.py")):
        for name in imported_names(path):
            if name == forbidden or any(name == f or name.startswith(f + ".") for f in forbidden):
                wrong.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not wrong, wrong


def test_no_agent_module_imports_another():
    """The agents share parts (exploration, losses, networks, schedules), not each other; the
    registry is the one module that gathers them."""
    agents = sorted((PKG / "learner").glob("agents*.py"))
    assert len(agents) >= 2
    stems = {f"pdgn_jax.learner.{p.stem}" for p in agents}
    for path in agents:
        others = imported_names(path) & (stems - {f"pdgn_jax.learner.{path.stem}"})
        assert not others, f"{path.name} imports {others}"


def test_every_algorithm_has_an_agent_and_every_agent_an_algorithm():
    from pdgn_jax.algorithms import ALGORITHMS, TRAINABLE
    from pdgn_jax.learner.registry import AGENTS, agent_class

    used = {ALGORITHMS[a].agent for a in TRAINABLE}
    assert used == set(AGENTS)
    for algo in TRAINABLE:
        assert agent_class(algo) is AGENTS[ALGORITHMS[algo].agent]
