"""`neusis bench --backend ray` on a local Ray instance: the same runs as the local backend, and no run lost when a
Ray task dies (needs the `distributed` extra, which CI installs)."""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path

import pytest

from neusis.bench_backends import PackedJob, PackedRun, RayBackend, RunJob, fly_packed
from neusis.cli import main
from neusis.run_compare import WALL_CLOCK, compare
from tests.scenes import short_scenario_files

ray = pytest.importorskip("ray", reason="the `distributed` extra (pip install -e '.[distributed]')")


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance of 2 CPUs for this module's tests."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning", log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_and_local_backends_give_identical_runs(tmp_path: Path, local_ray, capsys) -> None:
    """The same scenarios and configurations (a preset and a configuration file) on both backends: every
    metrics.json, report.json, eois.json and events.jsonl equal but for the machine's timings."""
    scen = short_scenario_files(tmp_path / "s", (50000, 50001), 25.0)
    (scen / "broken.json").write_text("{not json")  # a crash on either backend, recorded
    cfg = tmp_path / "neusis-fast.toml"
    cfg.write_text('preset = "neusis"\nspeed_mps = 12.0\n')
    args = ["--scenarios", str(scen), "--configs", f"neusis,{cfg}"]
    local_args = [*args, "--out", str(tmp_path / "local"), "--cache-dir", str(tmp_path / "cache-local")]
    ray_args = [*args, "--out", str(tmp_path / "ray"), "--cache-dir", str(tmp_path / "cache-ray")]  # each its own
    t0 = time.perf_counter()
    assert main(["bench", *local_args, "--workers", "2"]) == 0
    t_local = time.perf_counter() - t0
    t0 = time.perf_counter()
    assert main(["bench", *ray_args, "--backend", "ray", "--workers", "2"]) == 0
    t_ray = time.perf_counter() - t0
    print(f"local backend {t_local:.1f} s, ray backend {t_ray:.1f} s (6 runs, 2 at a time)")
    report = io.StringIO()
    # Two runs at a time share a program cache: whether a run's program event says "synthesizer" (with its
    # attempts) or "cache" depends on which of two concurrent runs asked first, on either backend. The
    # program's key, and everything the program does, must still be equal.
    race = frozenset({"source", "attempts"})
    assert compare(tmp_path / "local", tmp_path / "ray", frozenset(WALL_CLOCK) | race, events=True, out=report) == 0, \
        report.getvalue()
    assert "compare: 4 runs in both, 4 identical" in report.getvalue()  # the broken scenario has no metrics
    local, on_ray = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert [(r["config"], r["scenario"], r["status"]) for r in local] == [
        (r["config"], r["scenario"], r["status"]) for r in on_ray]
    assert {r["status"] for r in on_ray if r["scenario"] == "broken"} == {"crash"}
    assert {r["status"] for r in on_ray if r["scenario"] != "broken"} <= {"time_limit", "all_reported"}
    run = tmp_path / "ray" / "runs" / "neusis-fast" / "s50000"
    assert json.loads((run / "config.json").read_text())["speed_mps"] == 12.0
    assert (run.parent / "s50000.log").is_file() and (run / "trajectory.png").is_file()
    t0 = time.perf_counter()
    assert main(["bench", *ray_args, "--backend", "ray"]) == 0  # resumes: flies the broken one only
    assert time.perf_counter() - t0 < 30


def _dies_once(marker: str):
    """A task that kills its worker process on the first attempt (the marker file not yet there)."""
    def task(job: PackedJob) -> PackedRun:
        import os
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)
        return fly_packed(job)
    return task


def _always_dies():
    """A task that kills its worker process on every attempt."""
    def task(job: PackedJob) -> PackedRun:
        import os
        os._exit(1)
    return task


@pytest.mark.slow
def test_a_ray_task_whose_worker_dies_is_retried_or_recorded(tmp_path: Path, local_ray) -> None:
    scen = short_scenario_files(tmp_path / "s", (50000,), 2.0) / "s50000.json"
    jobs = [RunJob("oracle", "s50000", ("--scenario", str(scen)), tmp_path / "runs" / "oracle" / "s50000", 120.0,
                   str(tmp_path / "c"))]
    got: dict[int, dict] = {}
    RayBackend(retries=1, task=_dies_once(str(tmp_path / "died"))).run(jobs, lambda k, m: got.__setitem__(k, m))
    assert (tmp_path / "died").exists() and got[0]["status"] in ("time_limit", "all_reported")
    assert (jobs[0].run_dir / "metrics.json").is_file()
    lost: dict[int, dict] = {}
    RayBackend(retries=1, task=_always_dies()).run(jobs, lambda k, m: lost.__setitem__(k, m))
    assert lost[0]["status"] == "crash" and "ray task failed after 1 retries" in lost[0]["error"]
    assert "WorkerCrashedError" in lost[0]["error"]
    assert jobs[0].run_dir.parent.joinpath("s50000.log").read_text().strip()
