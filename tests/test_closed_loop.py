"""Closed-loop regression: whole missions on the `smoke` suite find their EOIs, and the full system beats the baseline.

`neusis bench` flies the `neusis` preset (CarNet, point cloud, OC-SORT, Bayesian world model, SNaC)
and the `baseline` preset (weak perception, bbox centre, no world model, lawnmower) on the 4 scenarios
of the `smoke` suite (`neusis/suites.toml`: two by clear day, one in fog and one in snow by day),
exactly as a user runs it (the same bench shows how a bench names the suite it flew, and feeds the
`bench_figures` notebook). Missions are deterministic (seeded simulator, CP-SAT in deterministic
time), so the figures are the same on every run. The floors sit below what the system scores today,
so that a sound change may lose one scenario's EOIs (the mean falls to 75), and a change that loses
more fails here.
"""

from __future__ import annotations

import csv
import json
import statistics
from dataclasses import dataclass
from pathlib import Path

import nbformat
import pytest

from neusis.cli import main
from neusis.bench_runs import COMPLETE
from neusis.suites import get_suite
from tests.notebook_run import execute

SUITE = "smoke"
#: Mean over the scenarios, in percent. Measured on 2026-12-24 (the Table I bench on `standard`, of which
#: `smoke` is part): `neusis` success 100 and offline F1 100 on all four; `baseline` success 25 and offline
#: F1 25 (it finds both EOIs of 51025 and nothing on the other three).
FLOORS = {"success": 70.0, "F1 offline": 70.0}
#: How far below the full system the baseline must stay (points).
GAP = 10.0


@dataclass(frozen=True)
class Bench:
    """The bench's folder and its results.csv rows by configuration."""

    out: Path
    rows: dict[str, list[dict[str, str]]]


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Bench:
    out = tmp_path_factory.mktemp("closed_loop")
    assert main(["bench", "--suite", SUITE, "--configs", "neusis,baseline", "--out", str(out / "bench"),
                 "--workers", "2", "--cache-dir", str(out / "cache")]) == 0
    rows: dict[str, list[dict[str, str]]] = {}
    with (out / "bench" / "results.csv").open() as f:
        for row in csv.DictReader(f):
            rows.setdefault(row["config"], []).append(row)
    return Bench(out / "bench", rows)


def mean(rows: list[dict[str, str]], column: str) -> float:
    return statistics.mean(float(r[column]) for r in rows)


@pytest.mark.slow
def test_every_mission_ran_to_its_end(bench: Bench) -> None:
    for config in ("neusis", "baseline"):
        rows = bench.rows[config]
        assert [r["status"] in COMPLETE for r in rows] == [True] * len(get_suite(SUITE).entries), rows
        assert all(float(r["KOZ violations"]) == 0 for r in rows)


@pytest.mark.slow
def test_the_bench_names_the_suite_and_writes_its_scenarios(bench: Bench) -> None:
    suite = get_suite(SUITE)
    for rows in bench.rows.values():
        assert sorted(r["scenario"] for r in rows) == sorted(e.label for e in suite.entries)
    assert "Suite `smoke` version 1, 4 scenarios (" in (bench.out / "results.md").read_text()
    for entry in suite.entries:
        scenario = json.loads((bench.out / "scenarios" / f"{entry.label}.json").read_text())
        assert scenario["world"]["seed"] == entry.seed


@pytest.mark.slow
@pytest.mark.parametrize("column", sorted(FLOORS))
def test_the_full_system_stays_above_its_floor(bench: Bench, column: str) -> None:
    assert mean(bench.rows["neusis"], column) >= FLOORS[column], bench.rows["neusis"]


@pytest.mark.slow
@pytest.mark.parametrize("column", sorted(FLOORS))
def test_the_baseline_stays_below_the_full_system(bench: Bench, column: str) -> None:
    assert mean(bench.rows["baseline"], column) < mean(bench.rows["neusis"], column) - GAP, bench.rows


#: The notebook that draws a bench folder's figures; its first code cell names the folder (`BENCH = None`: fly one).
FIGURES_NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "bench_figures.ipynb"


@pytest.mark.slow
def test_the_bench_figures_notebook_draws_this_bench(bench: Bench, tmp_path: Path) -> None:
    """The notebook, with its first cell set to this bench as the notebook tells a user to, runs top to bottom
    and reads all of the bench's runs (the other notebooks run in tests/test_notebooks.py)."""
    nb = nbformat.read(FIGURES_NOTEBOOK, as_version=4)
    cell = next(c for c in nb.cells if c.cell_type == "code")
    settings = {"BENCH = None": f"BENCH = Path({str(bench.out)!r})",
                "CONFIGS = None": 'CONFIGS = ["neusis", "baseline"]'}
    lines = cell.source.splitlines()
    assert sum(line.startswith(tuple(settings)) for line in lines) == len(settings), cell.source
    cell.source = "\n".join(next((new for old, new in settings.items() if line.startswith(old)), line)
                            for line in lines)
    outputs = execute(nb, tmp_path)
    assert not [o for o in outputs if o.output_type == "error"]
    runs = sum(len(rows) for rows in bench.rows.values())
    printed = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert f"{runs} runs of ['neusis', 'baseline']" in printed
    assert sum(o.output_type == "display_data" and "image/png" in o.get("data", {}) for o in outputs) == 3
