"""`neusis run --rerun FILE.rrd`: the recording read back holds every entity, a row per frame where it should."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from neusis.cli import main
from tests.scenes import short_scenario_files

pytest.importorskip("rerun", reason="the `rerun` extra (pip install -e '.[rerun]')")

from neusis.observers.rerun_recording import recording_entities  # noqa: E402

PER_FRAME = ("/world/uav", "/world/trajectory", "/world/camera", "/world/camera/image", "/world/camera/depth",
             "/world/camera/image/detections", "/world/observations")


def test_a_recorded_mission_has_its_frames_pose_observations_reports_beliefs_and_plan(tmp_path: Path) -> None:
    scen = short_scenario_files(tmp_path / "s", (50000,), 40.0) / "s50000.json"
    rrd = tmp_path / "mission.rrd"
    assert main(["run", "--scenario", str(scen), "--config", "neusis", "--out", str(tmp_path / "run"), "--quiet",
                 "--cache-dir", str(tmp_path / "c"), "--rerun", str(rrd)]) == 0
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    scenario = json.loads(scen.read_text())["mission"]
    rows = recording_entities(rrd)
    print(rows)
    for entity in PER_FRAME:
        assert rows[entity] == metrics["frames"], entity
    beliefs = {e for e in rows if e.startswith("/belief/")}
    assert beliefs == {f"/belief/{e['id']}/{a['id']}" for e in scenario["eois"] for a in scenario["aois"]}
    assert all(rows[e] == metrics["frames"] for e in beliefs)
    assert rows["/world/aois"] == 1 and ("/world/kozs" in rows) == bool(scenario.get("kozs"))
    assert rows["/world/plan"] >= 1 and rows["/events"] >= 2
    assert report["online"] and rows["/world/reports"] >= 1  # the first report comes at 32 s here


def test_a_recording_path_must_be_an_rrd_file(tmp_path: Path, capsys) -> None:
    assert main(["run", "--seed", "50000", "--out", str(tmp_path / "run"), "--rerun", str(tmp_path / "x.txt")]) == 2
    assert "must end in .rrd" in capsys.readouterr().err
