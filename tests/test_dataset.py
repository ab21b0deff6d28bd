"""Recording a mission's frames (`neusis run --record-frames`), the dataset format, and `neusis replay`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mission import GeneratorRequest, generate_scenario, save_scenario
from neusis.agent import make_environment
from neusis.cli import main
from neusis.loop import LoopObserver, Tick
from neusis.observers.recording import FrameRecorder
from neusis.run_config import PRESETS
from neusis.runner import MissionRunner
from neusis.flights import mission_camera_poses
from neusis.worldmodel_eval import record, record_dataset
from sim import GroundTruth
from sim.dataset import END, HEADER, INDEX, Dataset, DatasetError
from sim.replay import replay_environment, replay_scenario


def short(seed: int, limit_s: float):
    s = generate_scenario(GeneratorRequest(seed=seed))
    return s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})})


class _Frames(LoopObserver):
    def __init__(self) -> None:
        self.ticks: list[Tick] = []

    def on_tick(self, tick: Tick) -> None:
        self.ticks.append(tick)


def _record(out: Path, config_name: str, seed: int, limit_s: float) -> tuple[Path, Path, list[Tick]]:
    """A live mission recorded as a dataset: the dataset, the run directory and the ticks the agent saw."""
    config = PRESETS[config_name]
    env = make_environment(config)
    seen = _Frames()
    try:
        MissionRunner(short(seed, limit_s), config, out / "live", cache_dir=str(out / "cache"), env=env,
                      extra_observers=[FrameRecorder(out / "dataset", env), seen]).run()
    finally:
        env.close()
    return out / "dataset", out / "live", seen.ticks


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[Tick]]:
    # seed 50002 with 20 s: the first EOI is reported 6.5 s in (SNaC's plan depends on the time limit)
    return _record(tmp_path_factory.mktemp("rec"), "neusis", 50002, 20.0)


def test_the_dataset_holds_every_frame_bit_for_bit(recorded) -> None:
    path, _, ticks = recorded
    ds = Dataset(path)
    assert len(ds) == len(ticks) == 40 and ds.end == {"status": "time_limit", "frames": 40}
    assert ds.source == "BuiltinSimulator" and ds.scenario.world.seed == 50002 and ds.truth is not None
    for i, tick in enumerate(ticks):
        f, g = ds.frame(i), tick.frame
        assert (f.index, f.t, f.pose, f.intrinsics) == (g.index, g.t, g.pose, g.intrinsics)
        assert np.array_equal(f.rgb, g.rgb) and np.array_equal(f.depth, g.depth) and f.seg is None
        assert np.array_equal(f.camera.position, g.camera.position)
        assert np.array_equal(f.camera.rotation, g.camera.rotation)
        assert ds.records[i].step() == tick.step
    env_maps, maps = make_environment(PRESETS["neusis"]), ds.prior_maps()
    try:
        env_maps.reset(ds.scenario)
        live = env_maps.prior_maps()
    finally:
        env_maps.close()
    assert np.array_equal(maps.bev.classes, live.bev.classes) and maps.bev.grid == live.bev.grid
    assert np.array_equal(maps.occupancy.occupied, live.occupancy.occupied)
    assert (maps.occupancy.z0, maps.occupancy.dz) == (live.occupancy.z0, live.occupancy.dz)


def test_replay_reproduces_the_live_missions_reports(recorded, tmp_path: Path, capsys) -> None:
    path, live, _ = recorded
    code = main(["replay", str(path), "--config", "neusis", "--out", str(tmp_path / "replay"), "--quiet",
                 "--cache-dir", str(tmp_path / "cache")])
    assert code == 0, capsys.readouterr().err
    a, b = (json.loads((d / "report.json").read_text()) for d in (live, tmp_path / "replay"))
    assert a == b and a["online"], "the same frames must give the same reports, P(match) included"
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (live, tmp_path / "replay"))
    for key in ("status", "frames", "found", "success_rate", "online", "offline", "search_time_s", "koz_violations"):
        assert ma[key] == mb[key], key


def _seen(observations) -> list[tuple]:
    return [(o.frame_index, o.track_id, o.point.xyz.tolist(), dict(o.matches)) for o in observations]


def test_the_world_model_evaluation_takes_a_recorded_flight(recorded, tmp_path: Path, capsys) -> None:
    path, _, ticks = recorded
    stream = record_dataset(Dataset(path), PRESETS["neusis"], cache_dir=str(tmp_path / "cache"))
    assert stream.condition == "clear/day" and len(stream.frames) == len(ticks)
    for fo, tick in zip(stream.frames, ticks):
        assert _seen(fo.observations) == _seen(tick.observations.observations)
    assert main(["worldmodel", "eval", "--datasets", str(path), "--out", str(tmp_path / "wm"),
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    assert "(1 recorded flights" in capsys.readouterr().out
    assert main(["worldmodel", "eval", "--datasets", str(tmp_path / "nothing"), "--out", str(tmp_path / "wm")]) == 2


def test_replay_searches_another_scenarios_eois_in_the_same_frames(recorded, tmp_path: Path) -> None:
    path, _, _ = recorded
    ds = Dataset(path)
    other = ds.scenario.model_copy(update={"mission": ds.scenario.mission.model_copy(
        update={"eois": ds.scenario.mission.eois[:1]})})
    assert len(replay_scenario(ds, other).mission.eois) == 1
    assert replay_scenario(ds).mission.time_limit_s == ds.records[-1].t == 20.0
    elsewhere = generate_scenario(GeneratorRequest(seed=50003))
    with pytest.raises(DatasetError, match="world is not the recorded one"):
        replay_scenario(ds, elsewhere)
    save_scenario(elsewhere, tmp_path / "s.json")
    assert main(["replay", str(path), "--scenario", str(tmp_path / "s.json"), "--out", str(tmp_path / "r")]) == 2


def _copy(recorded, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(recorded[0], dst)
    return dst


def test_a_truncated_index_names_the_file_and_the_frame(recorded, tmp_path: Path) -> None:
    ds = _copy(recorded, tmp_path)
    text = (ds / INDEX).read_text()
    (ds / INDEX).write_text(text[: len(text) - 40])  # the last line cut in the middle, as by a crash
    with pytest.raises(DatasetError, match=r"frames\.jsonl: line 40 \(frame 39\) is truncated"):
        Dataset(ds)


def test_a_missing_or_corrupt_frame_file_is_named_and_the_run_says_so(recorded, tmp_path: Path, capsys) -> None:
    ds = _copy(recorded, tmp_path)
    (ds / "frames" / "000003.npz").unlink()
    with pytest.raises(DatasetError, match=r"000003\.npz: frame 3: missing or corrupt"):
        Dataset(ds).frame(3)
    (ds / "frames" / "000005.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=r"000005\.png: frame 5: missing or not a PNG"):
        Dataset(ds).frame(5)
    out = tmp_path / "replay"
    assert main(["replay", str(ds), "--out", str(out), "--quiet", "--cache-dir", str(tmp_path / "cache")]) == 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "error" and "000003.npz: frame 3" in metrics["error"]


def test_bad_datasets_are_refused_before_a_run(recorded, tmp_path: Path, capsys) -> None:
    with pytest.raises(DatasetError, match="dataset.json: missing"):
        Dataset(tmp_path)
    ds = _copy(recorded, tmp_path)
    header = json.loads((ds / HEADER).read_text())
    (ds / HEADER).write_text(json.dumps({**header, "format": "neusis-dataset/0"}))
    with pytest.raises(DatasetError, match="not a neusis-dataset/1 dataset"):
        Dataset(ds)
    (ds / HEADER).write_text(json.dumps(header))
    (tmp_path / "big.toml").write_text('preset = "neusis"\nwidth = 640\nheight = 480\n')
    assert main(["replay", str(ds), "--config", str(tmp_path / "big.toml"), "--out", str(tmp_path / "r")]) == 2
    assert "frames are 320x240, configuration 'big' expects 640x480" in capsys.readouterr().err
    (ds / END).unlink()  # a recording cut short still replays, with a warning
    assert Dataset(ds).end is None
    assert main(["run", "--seed", "50002", "--out", str(tmp_path / "r2"), "--record-frames", str(ds)]) == 2
    assert "already holds a dataset" in capsys.readouterr().err


def test_an_oracle_recording_carries_truth_and_replays_with_it(tmp_path: Path) -> None:
    path, live, ticks = _record(tmp_path, "oracle", 50002, 6.0)
    ds = Dataset(path)
    assert ds.frame(0).seg is not None and np.array_equal(ds.frame(4).seg, ticks[4].frame.seg)
    assert isinstance(replay_environment(ds), GroundTruth)
    assert main(["replay", str(path), "--config", "oracle", "--out", str(tmp_path / "replay"), "--quiet",
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    a, b = (json.loads((d / "report.json").read_text()) for d in (live, tmp_path / "replay"))
    assert a == b


def test_neusis_record_writes_the_scripted_flight_that_the_world_model_evaluation_flies(tmp_path: Path, capsys) -> None:
    out = tmp_path / "scripted"
    assert main(["record", "--seed", "50002", "--frames", "12", "--out", str(out)]) == 0
    ds = Dataset(out)
    assert len(ds) == 12 and ds.end == {"status": "recorded", "frames": 12} and ds.records[3].t == 1.5
    poses = mission_camera_poses(ds.scenario, 12)
    assert all(np.array_equal(r.camera.position, p.position) for r, p in zip(ds.records, poses))
    live = record(50002, "clear", "day", 12, cache_dir=str(tmp_path / "cache"))
    replayed = record_dataset(ds, cache_dir=str(tmp_path / "cache"))
    assert [_seen(f.observations) for f in live.frames] == [_seen(f.observations) for f in replayed.frames]
    assert main(["record", "--seed", "50002", "--frames", "12", "--out", str(out)]) == 2
    assert "already holds a dataset" in capsys.readouterr().err
    assert main(["record", "--seed", "50002", "--frames", "0", "--out", str(tmp_path / "x")]) == 2
