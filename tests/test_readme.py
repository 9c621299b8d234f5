"""The README's library example runs as written (its Python block, with its compiles: slow, a
fresh process keeps the default suite's compile cache to itself)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_the_readme_library_examples_imports_resolve():
    """Its import lines run as written (no compile): a moved module breaks this first."""
    (block,) = python_blocks(ROOT / "README.md")
    imports = [line for line in block.splitlines() if line.startswith(("import ", "from "))]
    assert any("Trainer" in line for line in imports) and any("resolve" in line for line in imports)
    namespace: dict = {}
    exec("\n".join(imports), namespace)  # noqa: S102 - the README's own lines
    assert callable(namespace["Trainer"]) and callable(namespace["make_train"])


@pytest.mark.slow  # three whole-program compiles of the spread quick config (~2-4 min)
def test_the_readme_library_example_runs():
    (block,) = python_blocks(ROOT / "README.md")
    done = subprocess.run(
        [sys.executable, "-c", block], cwd=ROOT, capture_output=True, text=True, timeout=1800
    )
    assert done.returncode == 0, done.stderr[-3000:]
