"""The plain files of a run directory, read (docs/run-format.md): JSON-lines rows, with a torn
last line (a kill during an append) dropped. The driver writes them (driver/rundir.py) and reads
them back on resume with these same functions; the report reads them without JAX."""

from __future__ import annotations

import json
from pathlib import Path

from pdgn_jax.errors import UserError


def read_jsonl(path: Path) -> tuple[list[dict], bool]:
    """(rows, torn): the rows of a JSON-lines file and whether a torn last line was dropped.

    A kill during an append can leave the last line cut short (no newline, or not JSON); that row
    lies past the last checkpoint and is recomputed on resume. A bad line before the last one
    cannot come from a kill: it is corruption, reported as a one-line error."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], False
    lines = data.split(b"\n")
    # a file of whole lines ends in "\n", so its split ends in b""; anything else is a torn line
    torn = lines.pop() != b""
    rows = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise UserError(
                f"{path} line {number} is not valid JSON: the file is corrupt (a kill can only "
                "tear its last line)"
            ) from None
    return rows, torn


def read_rows(path: Path) -> list[dict]:
    """The rows of a JSON-lines file; a torn last line (a kill during a write) is dropped."""
    return read_jsonl(path)[0]
