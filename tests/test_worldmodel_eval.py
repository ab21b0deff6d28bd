"""`neusis worldmodel eval` and `neusis explain` on a short recorded flight (seed 50002, 42 frames: 21 s of the
scripted lawnmower, in which two of its four EOIs come into view)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from neusis.cli import main
from neusis.worldmodel_eval import MODES, Stream, evaluate, format_table, record, replay
from worldmodel import WorldModelConfig


SEED, FRAMES = 50002, 42


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory) -> Stream:
    return record(SEED, "clear", "day", frames=FRAMES, cache_dir=str(tmp_path_factory.mktemp("cache")))


def test_a_recording_round_trips_and_holds_grid_output(stream: Stream, tmp_path: Path) -> None:
    assert len(stream.frames) == len(stream.coverage) == FRAMES
    assert sum(len(f.observations) for f in stream.frames) > 0
    assert [f.t for f in stream.frames[:3]] == [0.0, 0.5, 1.0]
    stream.save(tmp_path / "s.pkl")
    back = Stream.load(tmp_path / "s.pkl")
    assert back.condition == "clear/day" and len(back.frames) == FRAMES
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


def test_the_modes_differ_as_table_iii_says(stream: Stream) -> None:
    """Without accumulation every frame starts afresh and one look reports; the rules move points; the
    accumulating modes keep objects across frames and wait for `min_observations`; Bayesian evidence
    multiplies where the naive mean averages, so the same looks give a higher P(match) sooner."""
    cfg = WorldModelConfig()
    runs = {mode: replay(stream, cfg.model_copy(update={"mode": mode})) for mode in ("none", *MODES)}
    last = len(stream.frames[-1].observations)
    for mode in ("none", "reasoning"):  # only the last frame's observations are objects
        wm, online, _ = runs[mode]
        assert 0 < len(wm.objects) <= last and all(o.n == 1 for o in wm.objects.values())
        assert online and all(r.evidence["n_observations"] == 1 for r in online)
        assert not wm.withdrawn
    assert not runs["none"][0].trace and runs["reasoning"][0].trace  # rules run in every mode but "none"
    assert any(r.startswith("drop_infeasible_points") for o in runs["reasoning"][0].objects.values() for r in o.rules)
    for mode in MODES[1:]:  # naive, bayesian
        wm, online, _ = runs[mode]
        assert len(wm.objects) > last and max(o.n for o in wm.objects.values()) >= 10
        assert online and all(r.evidence["n_observations"] >= cfg.min_observations for r in online)
    first = {m: {r.eoi_id: r for r in reversed(runs[m][1])} for m in runs}  # each EOI's first online report
    assert set(first["none"]) == set(first["bayesian"]) == set(first["naive"]) and len(first["none"]) >= 2
    for eoi in first["none"]:
        n, b = first["naive"][eoi], first["bayesian"][eoi]
        assert first["none"][eoi].t < b.t  # one look reports in "none"; the world model waits for a second
        assert b.t <= n.t and b.probability > n.probability, (eoi, b, n)
    assert any(first["bayesian"][e].t < first["naive"][e].t for e in first["none"])


def test_cli_eval_then_explain(stream: Stream, tmp_path: Path, capsys) -> None:
    out = tmp_path / "wm"
    stream.save(out / "streams" / f"{SEED}-clear-day-{FRAMES}f.pkl")  # reused, not recorded again
    assert main(["worldmodel", "eval", "--seeds", str(SEED), "--conditions", "clear/day", "--frames", str(FRAMES),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "F1 online" in printed and "- command: `" in (out / "results.txt").read_text()
    reports = sorted((out / "reports").glob("*-bayesian.json"))
    assert reports and json.loads(reports[0].read_text())["format"] == "neusis-reports/1"
    assert main(["explain", str(reports[0])]) == 0
    text = capsys.readouterr().out
    assert "== online reports" in text and "== offline reports" in text
    assert main(["explain", str(tmp_path / "nothing")]) == 2
    assert main(["worldmodel", "eval", "--seeds", "7", "--out", str(out)]) == 2
