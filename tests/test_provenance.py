"""Results-file provenance: the header names date, machine, code and the command as a user types it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from neusis.provenance import _command, collect, recorded, write_result


@pytest.mark.parametrize("argv, expected", [
    (["/x/.venv/bin/neusis", "bench", "--seeds", "50000..50003"], ".venv/bin/neusis bench --seeds 50000..50003"),
    (["/x/neusis/__main__.py", "run", "--seed", "5"], ".venv/bin/neusis run --seed 5"),
    (["/x/site-packages/pytest/__main__.py", "-q"], "-m pytest -q"),
    (["benchmarks/render.py", "--out", "a b.md"], "benchmarks/render.py --out 'a b.md'"),
])
def test_the_command_reads_as_typed(argv: list[str], expected: str) -> None:
    assert _command(argv).endswith(expected)


def test_a_results_file_states_where_its_figures_come_from(tmp_path: Path) -> None:
    p = collect(["benchmarks/generate.py", "--count", "3"])
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", p.date) and p.cores >= 1 and p.cpu
    assert p.cpu_features and f"; {p.cpu_features})" in p.markdown()  # the vector extensions that set the speed
    assert p.command.endswith("benchmarks/generate.py --count 3") and p.commit
    out = write_result(tmp_path / "sub" / "r.md", "median 5 ms\n", "Title", ["benchmarks/generate.py"])
    text = out.read_text()
    assert text.startswith("# Title\n\n- date: ") and "- machine: " in text and "- code: " in text
    assert "- command: `" in text and text.endswith("```\nmedian 5 ms\n```\n")


def test_recorded_keeps_what_was_printed_even_when_the_block_fails(tmp_path: Path, capsys) -> None:
    path = tmp_path / "r.md"
    with pytest.raises(RuntimeError):
        with recorded(path, "T"):
            print("first figure")
            raise RuntimeError("stopped")
    assert "first figure" in capsys.readouterr().out
    assert "```\nfirst figure\n```" in path.read_text()
    with recorded(None):
        print("only printed")
    assert "only printed" in capsys.readouterr().out
