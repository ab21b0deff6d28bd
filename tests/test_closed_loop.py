"""Closed-loop regression: whole missions on fixed evaluation seeds find their EOIs, and the full system beats the baseline.

`neusis bench` flies the `neusis` preset (CarNet, point cloud, OC-SORT, Bayesian world model, SNaC)
and the `baseline` preset (weak perception, bbox centre, no world model, lawnmower) on the same
scenarios, exactly as a user runs it. Missions are deterministic (seeded simulator, CP-SAT in
deterministic time), so the figures are the same on every run. The floors sit below what the
system scores today, so that a sound change may lose an EOI on one of the larger scenarios, and a
change that loses one on the smallest, or more, fails here.
"""

from __future__ import annotations

import csv
import statistics

import pytest

from neusis.cli import main
from neusis.run_cli import COMPLETE

SEEDS = "50000,50002,50003"
#: Mean over the scenarios, in percent. Measured on 2026-12-18: `neusis` success 83.3 and offline F1
#: 83.3 (100, 100 and 50 on the three: on 50003 one EOI of two is reported on the wrong car);
#: `baseline` success 27.8, offline F1 35.7.
FLOORS = {"success": 70.0, "F1 offline": 70.0}
#: How far below the full system the baseline must stay (points).
GAP = 10.0


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[dict[str, str]]]:
    out = tmp_path_factory.mktemp("closed_loop")
    assert main(["bench", "--seeds", SEEDS, "--configs", "neusis,baseline", "--out", str(out / "bench"),
                 "--workers", "2", "--cache-dir", str(out / "cache")]) == 0
    rows: dict[str, list[dict[str, str]]] = {}
    with (out / "bench" / "results.csv").open() as f:
        for row in csv.DictReader(f):
            rows.setdefault(row["config"], []).append(row)
    return rows


def mean(rows: list[dict[str, str]], column: str) -> float:
    return statistics.mean(float(r[column]) for r in rows)


@pytest.mark.slow
def test_every_mission_ran_to_its_end(bench: dict[str, list[dict[str, str]]]) -> None:
    for config in ("neusis", "baseline"):
        assert [r["status"] in COMPLETE for r in bench[config]] == [True] * 3, bench[config]
        assert all(float(r["KOZ violations"]) == 0 for r in bench[config])


@pytest.mark.slow
@pytest.mark.parametrize("column", sorted(FLOORS))
def test_the_full_system_stays_above_its_floor(bench: dict[str, list[dict[str, str]]], column: str) -> None:
    assert mean(bench["neusis"], column) >= FLOORS[column], bench["neusis"]


@pytest.mark.slow
@pytest.mark.parametrize("column", sorted(FLOORS))
def test_the_baseline_stays_below_the_full_system(bench: dict[str, list[dict[str, str]]], column: str) -> None:
    assert mean(bench["baseline"], column) < mean(bench["neusis"], column) - GAP, bench
