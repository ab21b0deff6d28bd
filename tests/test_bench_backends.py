"""`neusis bench --backend`: choosing a backend, one of one's own, and what a Ray task is sent (no Ray needed)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from neusis.bench_backends import BackendError, RunJob, bench_backend, make_backend, pack
from neusis.cli import main
from tests.scenes import short_scenario_files


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------------------ choosing one

def test_an_unknown_backend_or_an_address_for_the_local_one_is_refused(tmp_path: Path, capsys) -> None:
    scen = short_scenario_files(tmp_path / "s", (50000,), 2.0)
    assert main(["bench", "--scenarios", str(scen), "--configs", "oracle", "--out", str(tmp_path / "b"),
                 "--backend", "slurm"]) == 2
    assert "unknown bench-backend 'slurm'; bench-backends: local, ray" in capsys.readouterr().err
    assert main(["bench", "--scenarios", str(scen), "--configs", "oracle", "--out", str(tmp_path / "b"),
                 "--address", "auto"]) == 2
    assert "--address is for --backend ray" in capsys.readouterr().err
    assert not (tmp_path / "b" / "runs").exists()


def test_a_backend_of_ones_own_is_one_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """A user's module with a marked factory: `--backend-modules` finds it and the bench flies through it."""
    (tmp_path / "my_backend.py").write_text(
        "from neusis.bench_backends import LocalBackend, bench_backend\n\n"
        "@bench_backend('mine')\n"
        "def mine(workers=1, address=None):\n"
        "    '''One run at a time, whatever --workers says.'''\n"
        "    return LocalBackend(1, name='mine')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    scen = short_scenario_files(tmp_path / "s", (50000,), 2.0)
    out = tmp_path / "b"
    assert main(["bench", "--scenarios", str(scen), "--configs", "oracle", "--out", str(out), "--workers", "2",
                 "--backend", "mine", "--backend-modules", "my_backend", "--cache-dir", str(tmp_path / "c")]) == 0
    assert "(mine backend)" in capsys.readouterr().out
    assert [r["status"] for r in _rows(out)] in (["time_limit"], ["all_reported"])
    with pytest.raises(BackendError, match="cannot import plugin module 'no_such_module'"):
        make_backend("local", extra=["no_such_module"])
    with pytest.raises(ValueError, match="needs a docstring"):
        bench_backend("undocumented")(lambda workers=1, address=None: None)


def test_a_packed_job_carries_its_files_by_content(tmp_path: Path) -> None:
    scen = short_scenario_files(tmp_path / "s", (50000,), 2.0) / "s50000.json"
    cfg = tmp_path / "fast.toml"
    cfg.write_text('preset = "neusis"\nspeed_mps = 12.0\n')
    job = pack(RunJob(str(cfg), "s50000", ("--scenario", str(scen)), tmp_path / "runs" / "fast" / "s50000", 60.0))
    assert (job.config, job.config_text, job.scenario_text) == ("fast.toml", cfg.read_text(), scen.read_text())
    preset = pack(RunJob("oracle", "50000-clear", ("--seed", "50000", "--weather", "clear"), tmp_path / "r", 60.0))
    assert (preset.config, preset.config_text, preset.scenario_text) == ("oracle", None, None)
