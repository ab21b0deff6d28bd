"""`neusis worldmodel eval` and `neusis explain` on a short recorded flight."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from neusis.cli import main
from neusis.worldmodel_eval import MODES, Stream, evaluate, format_table, record, replay
from worldmodel import WorldModelConfig


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory) -> Stream:
    return record(50000, "clear", "day", frames=16, cache_dir=str(tmp_path_factory.mktemp("cache")))


def test_a_recording_round_trips_and_holds_grid_output(stream: Stream, tmp_path: Path) -> None:
    assert len(stream.frames) == len(stream.coverage) == 16
    assert sum(len(f.observations) for f in stream.frames) > 0
    assert [f.t for f in stream.frames[:3]] == [0.0, 0.5, 1.0]
    stream.save(tmp_path / "s.pkl")
    back = Stream.load(tmp_path / "s.pkl")
    assert back.condition == "clear/day" and len(back.frames) == 16
    (tmp_path / "bad.pkl").write_bytes(b"\x80\x04N.")
    with pytest.raises(ValueError, match="not a neusis-stream/1"):
        Stream.load(tmp_path / "bad.pkl")


def test_every_mode_replays_the_same_stream(stream: Stream) -> None:
    objects = {}
    for mode in ("none", *MODES):
        wm, online, offline = replay(stream, WorldModelConfig(mode=mode))
        objects[mode] = len(wm.objects)
        assert all(r.kind in ("online", "update") for r in online) and all(r.kind == "offline" for r in offline)
    assert objects["bayesian"] >= 1 and objects["naive"] >= 1
    res = evaluate([stream])
    text = format_table(res)
    assert "world reasoning only" in text and "+ Bayesian filtering" in text and "clear/day" in text
    assert res["pooled"]["bayesian"]["all"]["eois"] == len(stream.scenario.mission.eois)


def test_cli_eval_then_explain(stream: Stream, tmp_path: Path, capsys) -> None:
    out = tmp_path / "wm"
    stream.save(out / "streams" / "50000-clear-day-16f.pkl")  # reused, not recorded again
    assert main(["worldmodel", "eval", "--seeds", "50000", "--conditions", "clear/day", "--frames", "16",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "F1 online" in printed and (out / "results.txt").is_file()
    reports = sorted((out / "reports").glob("*-bayesian.json"))
    assert reports and json.loads(reports[0].read_text())["format"] == "neusis-reports/1"
    assert main(["explain", str(reports[0])]) == 0
    text = capsys.readouterr().out
    assert "== online reports" in text and "== offline reports" in text
    assert main(["explain", str(tmp_path / "nothing")]) == 2
    assert main(["worldmodel", "eval", "--seeds", "7", "--out", str(out)]) == 2
