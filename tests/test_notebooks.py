"""Every notebook in notebooks/ runs top to bottom without an error."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest

from tests.notebook_run import execute

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
#: Run elsewhere on a bench that a test flies anyway (tests/test_closed_loop.py), not on a bench of its own.
ON_ANOTHER_TESTS_BENCH = {"bench_figures"}
RUN_HERE = [p for p in NOTEBOOKS if p.stem not in ON_ANOTHER_TESTS_BENCH]


@pytest.mark.slow
@pytest.mark.parametrize("path", RUN_HERE, ids=[p.stem for p in RUN_HERE])
def test_notebook_runs(path: Path, tmp_path: Path) -> None:
    outputs = execute(nbformat.read(path, as_version=4), tmp_path)
    assert not [o for o in outputs if o.output_type == "error"]


def test_there_are_notebooks() -> None:
    assert NOTEBOOKS, "notebooks/ should hold at least one notebook"
    assert ON_ANOTHER_TESTS_BENCH <= {p.stem for p in NOTEBOOKS}
