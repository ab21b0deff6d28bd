"""Every notebook in notebooks/ runs top to bottom without an error."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
#: Run elsewhere on a bench that a test flies anyway (tests/test_closed_loop.py), not on a bench of its own.
ON_ANOTHER_TESTS_BENCH = {"bench_figures"}


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p in NOTEBOOKS if p.stem not in ON_ANOTHER_TESTS_BENCH],
                         ids=[p.stem for p in NOTEBOOKS if p.stem not in ON_ANOTHER_TESTS_BENCH])
def test_notebook_runs(path: Path, tmp_path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors


def test_there_are_notebooks() -> None:
    assert NOTEBOOKS, "notebooks/ should hold at least one notebook"
    assert ON_ANOTHER_TESTS_BENCH <= {p.stem for p in NOTEBOOKS}
