"""benchmarks/gendoc.py, the one writer of generated docs: a regenerated block replaces only its
own markers' span; what a person wrote around it, and another benchmark's block, are kept."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # as the script runs
from gendoc import markers, write_generated  # noqa: E402


def test_a_new_file_gets_its_title_and_one_block(tmp_path):
    path = tmp_path / "sub" / "doc.md"
    write_generated(path, "bench_a", "result 1\n", "python benchmarks/bench_a.py", "Bench A")
    begin, end = markers("bench_a")
    assert path.read_text() == (
        f"# Bench A\n\n{begin}\n\n```\npython benchmarks/bench_a.py\n```\n\nresult 1\n\n{end}\n"
    )


def test_regenerating_keeps_the_notes_and_the_other_block(tmp_path):
    path = tmp_path / "doc.md"
    write_generated(path, "bench_a", "a: 1", "cmd a", "Bench")
    path.write_text("intro by hand\n\n" + path.read_text() + "\n## Notes by hand\n\nkept\n")
    write_generated(path, "bench_b", "b: 1", "cmd b", "unused")  # appended: no markers yet
    write_generated(path, "bench_a", "a: 2", "cmd a2", "unused")
    text = path.read_text()
    assert "a: 1" not in text and "cmd a\n" not in text
    assert text.count("a: 2") == 1 and text.count("b: 1") == 1
    order = ["intro by hand", "a: 2", "## Notes by hand", "kept", "b: 1"]
    assert [text.index(s) for s in order] == sorted(text.index(s) for s in order)


def test_a_begin_without_its_end_is_refused_and_the_file_kept(tmp_path):
    path = tmp_path / "doc.md"
    begin, _ = markers("bench_a")
    path.write_text(f"# Doc\n\n{begin}\n\nold output, end marker deleted by hand\n")
    before = path.read_text()
    with pytest.raises(SystemExit, match="has .* but not"):
        write_generated(path, "bench_a", "new", "cmd", "Doc")
    assert path.read_text() == before


def test_the_committed_benchmark_docs_have_both_markers_of_each_block():
    docs = Path(__file__).resolve().parents[1] / "docs" / "benchmarks"
    names = {
        "bench_engagement.md": ["bench_engagement"],
        "bench_env.md": ["bench_env"],
        "bench_train.md": ["bench_train", "bench_step_schedule"],
        "engagement_paper.md": ["engagement_paper"],
        "faults.md": ["faults"],
        "replay_memory.md": ["replay_memory"],
    }
    for file, blocks in names.items():
        text = (docs / file).read_text()
        for name in blocks:
            begin, end = markers(name)
            assert text.count(begin) == 1 and text.count(end) == 1, (file, name)
            assert text.index(begin) < text.index(end), (file, name)
