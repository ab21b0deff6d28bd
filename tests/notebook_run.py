"""Executing a notebook top to bottom for the tests, as Jupyter would, in a working folder of the test's own."""

from __future__ import annotations

from pathlib import Path

from nbclient import NotebookClient
from nbformat import NotebookNode

#: Seconds a cell may run.
CELL_TIMEOUT_S = 300


def execute(nb: NotebookNode, workdir: Path) -> list[NotebookNode]:
    """Run every cell of `nb` in place with `workdir` as the current folder; its code cells' outputs, in order."""
    NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                   resources={"metadata": {"path": str(workdir)}}).execute()
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
