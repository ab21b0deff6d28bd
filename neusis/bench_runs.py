"""A bench folder's runs as its tables read them: each finished run's metrics with its loss analysis.

A bench folder (`neusis bench --out DIR`) holds `runs/CONFIG/SCENARIO/` run directories; a run counts
once it reached its end (`COMPLETE`). `read_bench` gives every such run as a dict: `metrics.json`'s
fields, `read_eois`'s (`stages`, `in_view`, `calibration`), `scenario` and `config_name`, which is what
`write_bench`, the tables and the figures take.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .bench_stats import Run
from .observers.eoi_trace import read_eois

#: The statuses of a run that reached its end (interrupted, error, crash and timeout runs are not averaged).
COMPLETE = ("time_limit", "all_reported")


def finished_metrics(run_dir: Path) -> dict[str, Any] | None:
    """The metrics of a run directory whose run reached its end (`COMPLETE`), else None: a bench resumes
    without flying it again."""
    try:
        m = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    return m if m.get("status") in COMPLETE else None


def bench_run(metrics: dict[str, Any], run_dir: Path, config: str, label: str, **more: Any) -> Run:
    """One run as the tables read it: its metrics, its eois.json's loss analysis, its scenario and config."""
    return {**metrics, **(read_eois(run_dir) or {}), "scenario": label, "config_name": config, **more}


def read_bench(folder: Path, configs: Sequence[str] | None = None) -> list[Run]:
    """Every finished run of a bench folder, by configuration (`configs`' order, else by name), then scenario;
    a folder without `runs/` is a FileNotFoundError."""
    root = Path(folder) / "runs"
    if not root.is_dir():
        raise FileNotFoundError(f"{folder}: not a bench folder (no runs/)")
    names = list(configs) if configs is not None else sorted(p.name for p in root.iterdir() if p.is_dir())
    out = []
    for c in names:
        for run_dir in sorted(p for p in (root / Path(c).stem).glob("*") if p.is_dir()):
            m = finished_metrics(run_dir)
            if m is not None:
                out.append(bench_run(m, run_dir, c, run_dir.name))
    return out
