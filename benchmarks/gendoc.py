"""The one writer of generated docs: a benchmark's output goes into a markdown file between its
own two markers, under the command that produced it; what a person wrote around the markers is
kept when the output is regenerated.

    <!-- NAME output: begin -->

    ```
    COMMAND
    ```

    TEXT

    <!-- NAME output: end -->

A file without NAME's markers gets the block appended (a new file: under `# TITLE`), so one doc
can hold the blocks of several benchmarks (docs/benchmarks/bench_train.md holds bench_train's
and bench_step_schedule's).
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name} output: begin -->", f"<!-- {name} output: end -->"


def command_line(script: str, argv: list[str] | None = None) -> str:
    """How the calling benchmark was run: `python benchmarks/SCRIPT ARGS`."""
    args = sys.argv[1:] if argv is None else argv
    return " ".join(["python", f"benchmarks/{Path(script).name}", *map(shlex.quote, args)])


def write_generated(path: Path, name: str, text: str, command: str, title: str) -> None:
    """Put `text` (produced by `command`) between NAME's markers in `path`, keeping the rest."""
    begin, end = markers(name)
    block = f"{begin}\n\n```\n{command}\n```\n\n{text.strip(chr(10))}\n\n{end}"
    path = Path(path)
    old = path.read_text() if path.exists() else ""
    if begin in old:
        head, rest = old.split(begin, 1)
        if end not in rest:
            raise SystemExit(f"{path}: has '{begin}' but not '{end}'; fix the file by hand")
        new = head + block + rest.split(end, 1)[1]
    elif old:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    else:
        new = f"# {title}\n\n{block}\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(new)
