"""Closed-loop regression: whole missions on the `smoke` suite find their EOIs, and the full system beats the baseline.

`neusis bench` flies the `neusis` preset (CarNet, point cloud, OC-SORT, Bayesian world model, SNaC)
and the `baseline` preset (weak perception, bbox centre, no world model, lawnmower) on the 4 scenarios
of the `smoke` suite (`neusis/suites.toml`: two by clear day, one in fog and one in snow by day),
exactly as a user runs it. Missions are deterministic (seeded simulator, CP-SAT in deterministic
time), so the figures are the same on every run. The floors sit below what the system scores today,
so that a sound change may lose one scenario's EOIs (the mean falls to 75), and a change that loses
more fails here.
"""

from __future__ import annotations

import csv
import statistics

import pytest

from neusis.cli import main
from neusis.bench_runs import COMPLETE
from neusis.suites import get_suite

SUITE = "smoke"
#: Mean over the scenarios, in percent. Measured on 2026-12-24 (the Table I bench on `standard`, of which
#: `smoke` is part): `neusis` success 100 and offline F1 100 on all four; `baseline` success 25 and offline
#: F1 25 (it finds both EOIs of 51025 and nothing on the other three).
FLOORS = {"success": 70.0, "F1 offline": 70.0}
#: How far below the full system the baseline must stay (points).
GAP = 10.0


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[dict[str, str]]]:
    out = tmp_path_factory.mktemp("closed_loop")
    assert main(["bench", "--suite", SUITE, "--configs", "neusis,baseline", "--out", str(out / "bench"),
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
        assert [r["status"] in COMPLETE for r in bench[config]] == [True] * len(get_suite(SUITE).entries), bench[config]
        assert all(float(r["KOZ violations"]) == 0 for r in bench[config])


@pytest.mark.slow
@pytest.mark.parametrize("column", sorted(FLOORS))
def test_the_full_system_stays_above_its_floor(bench: dict[str, list[dict[str, str]]], column: str) -> None:
    assert mean(bench["neusis"], column) >= FLOORS[column], bench["neusis"]


@pytest.mark.slow
@pytest.mark.parametrize("column", sorted(FLOORS))
def test_the_baseline_stays_below_the_full_system(bench: dict[str, list[dict[str, str]]], column: str) -> None:
    assert mean(bench["baseline"], column) < mean(bench["neusis"], column) - GAP, bench
