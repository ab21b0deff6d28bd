"""The perception benchmark: flight poses, ground truth, matching, ID switches and a tiny end-to-end run."""

from __future__ import annotations

import argparse
import json
from types import SimpleNamespace

import numpy as np
import pytest

from neusis import arguments
from neusis import perception_eval as pe
from neusis.run_config import RunConfig
from tools.toolkit import ToolConfig
from tools.types import Detection, Mask, ScoredLabels, Track


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="neusis perception")
    pe.add_eval_parser(p.add_subparsers(dest="action", required=True))
    return p


# ----------------------------------------------------------------------------------------------- arguments

def test_argument_parsing() -> None:
    assert arguments.parse_seeds("50000..50003") == [50000, 50001, 50002, 50003]
    assert arguments.parse_seeds("50005,50000..50001,50005") == [50005, 50000, 50001]
    for bad in ("abc", "50003..50000", ","):
        with pytest.raises(argparse.ArgumentTypeError):
            arguments.parse_seeds(bad)
    a = parser().parse_args(["eval"])
    assert a.seeds == [50000, 50001, 50002, 50003] and a.size == (320, 240) and a.configs is None
    assert arguments.conditions_from(a) == list(arguments.DEFAULT_CONDITIONS)
    a = parser().parse_args(["eval", "--weather", "clear,fog", "--time-of-day", "night", "--size", "160x120"])
    assert arguments.conditions_from(a) == [("clear", "night"), ("fog", "night")] and a.size == (160, 120)
    a = parser().parse_args(["eval", "--weather", "fog", "--conditions", "clear/day,clear/night"])
    assert arguments.conditions_from(a) == [("clear", "day"), ("clear", "night")]
    with pytest.raises(SystemExit):
        parser().parse_args(["eval", "--weather", "hail"])
    with pytest.raises(SystemExit):
        parser().parse_args(["eval", "--conditions", "fog"])


def test_bad_input_returns_2(capsys) -> None:
    args = parser().parse_args(["eval", "--configs", "nope"])
    assert args.func(args) == 2
    assert "unknown configuration" in capsys.readouterr().err
    args = parser().parse_args(["eval", "--seeds", "123", "--configs", "oracle"])
    assert args.func(args) == 2
    assert "not evaluation seeds" in capsys.readouterr().err


def test_unregistered_backends_are_skipped_with_a_note(monkeypatch) -> None:
    monkeypatch.setitem(pe.PRESETS, "mine", RunConfig(name="mine", tools=ToolConfig(backends={"find": "no-such-backend"})))
    monkeypatch.setitem(pe.PRESETS, "plugin", RunConfig(name="plugin", tools=ToolConfig(modules=["no_such_module_xyz"])))
    ok, skipped = pe.available_configs(["oracle", "mine", "plugin"])
    assert list(ok) == ["oracle"]
    assert "find/no-such-backend" in skipped["mine"] and "no_such_module_xyz" in skipped["plugin"]


def test_configuration_files_are_evaluated_under_their_names(tmp_path, capsys) -> None:
    narrow = tmp_path / "narrow.toml"
    narrow.write_text('preset = "oracle"\ndescription = "the oracle again"\n')
    ok, skipped = pe.available_configs(["oracle", str(narrow)])
    assert list(ok) == ["oracle", "narrow"] and not skipped
    assert pe.run_configs([str(narrow)])["narrow"].description == "the oracle again"
    twin = tmp_path / "twin.toml"
    twin.write_text('preset = "oracle"\nname = "oracle"\n')
    with pytest.raises(pe.EvalError, match="two configurations are named 'oracle'"):
        pe.available_configs(["oracle", str(twin)])
    args = parser().parse_args(["eval", "--configs", str(tmp_path / "missing.toml")])
    assert args.func(args) == 2
    assert "no such configuration file" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------- matching, tracking

def _car(seg_id: int, xyz: tuple[float, float, float], pixels: int = 100) -> pe.VisibleCar:
    spec = SimpleNamespace(id=f"c{seg_id}", color="red", type="sedan")
    return pe.VisibleCar(pe._CarTruth(seg_id, spec, np.array(xyz, float), np.zeros((8, 3))),  # type: ignore[arg-type]
                         pixels, 50.0, 1.0)


def test_match_is_greedy_nearest_first_within_the_radius() -> None:
    cars = [_car(1, (0, 0, 0)), _car(2, (3, 0, 0))]
    pts = [np.array([1.2, 0, 0]), np.array([0.1, 0, 0]), None, np.array([10.0, 0, 0])]
    assert pe.match(pts, cars) == {1: 0, 0: 1}  # the nearer detection takes car 1; the other gets car 2
    assert pe.match([np.array([0, 2.01, 0])], cars) == {}


class FakeKit:
    """A toolkit stand-in: one detection per frame at a fixed place, track ids from a list."""

    def __init__(self, ids: list[int]) -> None:
        self.ids = ids
        self.n = 0

    def find(self, frame, name):
        return [Detection((10, 10, 20, 20), 0.9, name)]

    def segment(self, frame, d):
        m = np.zeros((40, 40), bool)
        m[10:20, 10:20] = True
        return Mask(m)

    def classify_object_attributes(self, frame, d, attributes):
        return ScoredLabels({a: (1.0 if a == "red" else 0.0) for a in attributes})

    def classify_object_types(self, frame, d, types):
        return ScoredLabels({t: (1.0 if t == "suv" else 0.0) for t in types})

    def project_to_3d(self, frame, target, method=None):
        return SimpleNamespace(xyz=np.array([0.5, 0.0, 0.0]))

    def track(self, frame, dets):
        self.n += 1
        return [Track(self.ids[self.n - 1], dets[0].box, 0, 1, 0, dets[0])]


def test_id_switches_count_changes_of_a_cars_track_id() -> None:
    kit, stats, last = FakeKit([1, 1, 2, 2, 3]), pe._Stats(), {}
    for _ in range(5):
        pe._score_frame(kit, None, [_car(7, (0, 0, 0))], stats, last)  # type: ignore[arg-type]
    m = pe._summary(stats)
    assert stats.id_switches == 2 and m["id_switches_per_100_frames"] == pytest.approx(40.0)
    assert m["recall"] == 1.0 and m["precision"] == 1.0 and m["colour_accuracy"] == 1.0 and m["type_accuracy"] == 0.0
    assert m["type_confusion"]["matrix"] == [[0, 5], [0, 0]]
    assert m["loc_error_m"]["pointcloud"]["median"] == pytest.approx(0.5)


# ----------------------------------------------------------------------------------------------- end to end

#: The oracle without its range limit, and counting cars from as few pixels as the ground truth does.
ORACLE_ALL = RunConfig(name="oracle-all", perception="oracle", tools=ToolConfig(options={
    f"{t}/oracle": {"report_radius_m": 1000.0, "min_pixels": pe.MIN_GT_PIXELS}
    for t in ("find", "segment", "classify_object_attributes", "classify_object_types")}))


@pytest.fixture
def tiny(tmp_path_factory, monkeypatch):
    monkeypatch.setitem(pe.PRESETS, "oracle-all", ORACLE_ALL)
    out = tmp_path_factory.mktemp("perception_eval")
    args = parser().parse_args(["eval", "--seeds", "50000", "--conditions", "clear/day", "--frames", "3",
                                "--configs", "oracle-all,weak-wm", "--out", str(out)])
    return args, out


def test_tiny_run_scores_the_oracle_perfectly(tiny, capsys) -> None:
    args, out = tiny
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "weak-wm" in printed and "targets" in printed and "results.json" in printed
    res = json.loads((out / "results.json").read_text())
    assert (out / "results.md").read_text().startswith("# Perception benchmark\n\n- date: ")
    assert {"format", "settings", "configs", "skipped", "results", "targets", "runtime_s"} <= set(res)
    assert res["format"] == pe.FORMAT and res["settings"]["frames_rendered"] == 3
    for name in ("oracle-all", "weak-wm"):
        m = res["results"][name]["clear/day"]
        assert {"precision", "recall", "f1", "recall_by_range_m", "recall_by_visibility", "colour_accuracy",
                "type_accuracy", "colour_confusion", "type_confusion", "loc_error_m", "id_switches_per_100_frames",
                "latency_ms"} <= set(m)
        assert set(m["recall_by_range_m"]) == {"0-30", "30-60", "60+"}
        assert set(m["recall_by_visibility"]) == {"<30%", ">=30%"}
        assert np.array(m["colour_confusion"]["matrix"]).shape == (8, 8)
        assert np.array(m["type_confusion"]["matrix"]).shape == (2, 2)
        assert set(m["loc_error_m"]) == {"pointcloud", "bbox_center"}
        assert m["frames"] == 3 and m["gt"] > 0 and m["latency_ms"]["median"] > 0
        for k in ("precision", "recall", "f1", "colour_accuracy", "type_accuracy"):
            assert 0.0 <= m[k] <= 1.0, (name, k, m[k])
        assert sum(map(sum, m["colour_confusion"]["matrix"])) == m["tp"]
    o = res["results"]["oracle-all"]["clear/day"]
    # Every car with >= 10 visible pixels within 60 m is found, localised within 2 m and classified right.
    # Beyond, the masked point cloud of a far car can land more than 2 m off (one of 26 in these frames).
    near = [o["recall_by_range_m"][b] for b in ("0-30", "30-60")]
    assert sum(b["gt"] for b in near) > 0 and all(b["tp"] == b["gt"] for b in near)
    assert o["recall"] >= 0.95 and o["precision"] >= 0.95 and o["fp"] == o["gt"] - o["tp"]
    assert o["colour_accuracy"] == 1.0 and o["type_accuracy"] == 1.0
    assert res["targets"]["by_config"]["oracle-all"]["recall"] == 1.0
    assert res["results"]["weak-wm"]["clear/day"]["gt"] == o["gt"]  # same frames, same truth
    assert res["configs"]["weak-wm"]["backends"]["find"] == "classical"


def test_the_benchmark_is_deterministic() -> None:
    def run():
        r = pe.evaluate([50001], [("fog", "night")], frames=2, configs=["oracle", "baseline"],
                        progress=None)
        r.pop("runtime_s")
        for by_cond in r["results"].values():
            for m in by_cond.values():
                m.pop("latency_ms")
        r["targets"]["by_config"].clear()
        return r
    a, b = run(), run()
    assert a == b
    assert a["results"]["oracle"]["fog/night"]["gt"] > 0
