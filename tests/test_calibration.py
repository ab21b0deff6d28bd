"""Measured attribute calibration: the fit on counts, the tempering of correlated looks, the factory, the file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mission
from mission.vocabulary import CAR_COLORS, CAR_TYPES
from neusis.agent import make_world_model, parse_descriptions
from neusis.arguments import TIMES_OF_DAY, WEATHERS
from neusis.run_config import PRESETS
from neusis.worldmodel_eval import Stream, replay
from worldmodel import AttributeBelief, ConfusionModel, WorldModelConfig, default_colour_model, default_type_model
from worldmodel import calibration
from worldmodel.calibration import (CalibrationError, attribute_models, fit_rho, icc, load_calibration,
                                    smoothed_matrices, tempered_log_posterior)

NEURAL = {"find": "neural", "segment": "neural", "classify_object_attributes": "neural",
          "classify_object_types": "neural"}


def _matrix(n: int, acc: float) -> list[list[float]]:
    m = np.full((n, n), (1 - acc) / (n - 1))
    np.fill_diagonal(m, acc)
    return m.tolist()


def _write(path: Path, rho_colour: float = 0.4, rho_type: float = 0.2, **extra) -> Path:
    doc = {"format": "neusis-confusion/1", "perception": "default", "backends": NEURAL, "weights": None,
           "attributes": {
               "colour": {"labels": list(CAR_COLORS), "rho": rho_colour,
                          "pooled": {"matrix": _matrix(len(CAR_COLORS), 0.8)},
                          "conditions": {"fog/dusk": {"matrix": _matrix(len(CAR_COLORS), 0.5)},
                                         "clear/day": {"matrix": _matrix(len(CAR_COLORS), 0.97)}}},
               "type": {"labels": list(CAR_TYPES), "rho": rho_type,
                        "pooled": {"matrix": _matrix(len(CAR_TYPES), 0.85)},
                        "conditions": {"fog/dusk": {"matrix": _matrix(len(CAR_TYPES), 0.6)}}}}}
    doc.update(extra)
    path.write_text(json.dumps(doc))
    return path


# --------------------------------------------------------------------------------------------- the fit

def test_fit_on_counts_shrinks_thin_conditions_toward_the_pooled_matrix():
    big = np.array([[900, 100], [50, 950]])
    thin = np.array([[0, 2], [0, 0]])
    pooled, mats = smoothed_matrices({"clear/day": big, "fog/night": thin}, pseudo=1.0, strength=20.0)
    total = big + thin
    np.testing.assert_allclose(pooled, (total + 1) / (total + 1).sum(axis=1, keepdims=True))
    for m in (pooled, *mats.values()):
        np.testing.assert_allclose(m.sum(axis=1), 1.0)
    np.testing.assert_allclose(mats["clear/day"], big / big.sum(axis=1, keepdims=True), atol=0.01)  # its own data
    np.testing.assert_allclose(mats["fog/night"][1], pooled[1])  # no looks: the pooled row
    np.testing.assert_allclose(mats["fog/night"][0], (thin[0] + 20 * pooled[0]) / 22)  # two looks: pulled a little


def test_fit_rho_finds_correlated_errors_and_none_where_looks_disagree_at_random():
    C = np.array([[0.8, 0.2], [0.2, 0.8]])

    def clusters(pattern):
        out = []
        for truth, preds in pattern:
            out.append((truth, np.log(np.array([C[:, p] for p in preds]))))
        return out

    rng = np.random.default_rng(0)
    # every car is seen 10 times with the same label, wrong for 20 % of the cars: errors perfectly correlated
    correlated = [(0, [0] * 10) for _ in range(40)] + [(0, [1] * 10) for _ in range(10)]
    rho, grid, curve = fit_rho(clusters(correlated))
    assert rho > 0.5 and len(grid) == len(curve)
    # each look independently wrong 20 % of the time
    independent = [(0, list((rng.random(10) < 0.2).astype(int))) for _ in range(200)]
    assert fit_rho(clusters(independent))[0] < 0.15
    assert icc([[1, 1, 1], [0, 0, 0], [1, 1, 1], [0, 0, 0]]) == pytest.approx(1.0)
    assert icc([[0]]) is None


# --------------------------------------------------------------------------------------------- the tempering

def test_identical_looks_with_rho_one_count_as_one_and_rho_zero_multiplies():
    m = default_colour_model()
    scores = {"silver": 0.9, "white": 0.1}
    one = AttributeBelief(ConfusionModel(m.labels, m.matrix, rho=1.0))
    one.update(scores)
    many = AttributeBelief(ConfusionModel(m.labels, m.matrix, rho=1.0))
    for _ in range(12):
        many.update(scores)
    assert many.n == 12
    for lab in m.labels:
        assert many.probs[lab] == pytest.approx(one.probs[lab], rel=1e-9)
    indep = AttributeBelief(m)  # rho 0
    for _ in range(3):
        indep.update(scores)
    lik = m.likelihood(scores)
    product = lik ** 3 / (lik ** 3).sum()
    np.testing.assert_allclose([indep.probs[lab] for lab in m.labels], product, rtol=1e-9)


def test_tempered_belief_agrees_with_the_fit_s_posterior():
    m = ConfusionModel(tuple(CAR_TYPES), np.array([[0.7, 0.3], [0.2, 0.8]]), rho=0.3)
    b = AttributeBelief(m)
    obs = [{"sedan": 1.0}, {"suv": 1.0}, {"sedan": 0.6, "suv": 0.4}]
    for s in obs:
        b.update(s)
    rows = np.log(np.array([m.likelihood(s) for s in obs]))
    np.testing.assert_allclose([b.probs[lab] for lab in m.labels], np.exp(tempered_log_posterior(rows, 0.3)))


def test_rho_is_checked():
    with pytest.raises(ValueError, match="rho"):
        ConfusionModel(("a", "b"), np.eye(2), rho=1.5)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0, 1), min_size=len(CAR_COLORS), max_size=len(CAR_COLORS)), min_size=1,
                max_size=15),
       st.floats(0, 1))
def test_posterior_stays_normalised(looks, rho):
    b = AttributeBelief(ConfusionModel(tuple(CAR_COLORS), default_colour_model(0.7).matrix, rho=rho))
    for s in looks:
        b.update(dict(zip(CAR_COLORS, s)))
        p = np.array(list(b.probs.values()))
        assert np.isfinite(p).all() and (p >= 0).all() and p.sum() == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(0, 1), st.integers(1, 30), st.sampled_from(CAR_COLORS), st.floats(0.6, 0.99))
def test_more_identical_looks_never_lower_the_belief_and_never_beat_independence(rho, n, label, accuracy):
    """(a diagonal-dominant model: the label seen is the likeliest truth)"""
    m = default_colour_model(accuracy)
    tempered = AttributeBelief(ConfusionModel(m.labels, m.matrix, rho=rho))
    independent = AttributeBelief(m)
    last = 1.0 / len(m.labels)
    for _ in range(n):
        tempered.update({label: 1.0})
        independent.update({label: 1.0})
        p = tempered.probs[label]
        assert p >= last - 1e-12
        assert p <= independent.probs[label] + 1e-12
        last = p
    if rho >= 0.05:  # n_eff <= 1 / rho: the belief stays below what 1/rho independent looks give
        cap = AttributeBelief(m)
        for _ in range(int(np.ceil(1 / rho))):
            cap.update({label: 1.0})
        assert tempered.probs[label] <= cap.probs[label] + 1e-12


# --------------------------------------------------------------------------------------------- the factory

def test_factory_picks_the_condition_the_fallbacks_and_generic(tmp_path):
    path = _write(tmp_path / "c.json")
    cals = {"default": path}
    colour, car_type = attribute_models("default", "fog", "dusk", calibrations=cals, backends=NEURAL)
    np.testing.assert_allclose(colour.matrix, _matrix(len(CAR_COLORS), 0.5))
    np.testing.assert_allclose(car_type.matrix, _matrix(len(CAR_TYPES), 0.6))
    assert (colour.rho, car_type.rho) == (0.4, 0.2)
    clear, _ = attribute_models("default", "clear", "day", calibrations=cals)
    np.testing.assert_allclose(clear.matrix, _matrix(len(CAR_COLORS), 0.97))
    _, type_clear = attribute_models("default", "clear", "day", calibrations=cals)  # not measured: pooled
    np.testing.assert_allclose(type_clear.matrix, _matrix(len(CAR_TYPES), 0.85))
    generic = attribute_models("default", "fog", "dusk", "generic", calibrations=cals, colour_accuracy=0.8)
    np.testing.assert_allclose(generic[0].matrix, default_colour_model(0.8).matrix)
    np.testing.assert_allclose(generic[1].matrix, default_type_model(0.9).matrix)
    assert generic[0].rho == generic[1].rho == 0.0
    weak = attribute_models("weak", "fog", "dusk", calibrations=cals)  # no calibration for it
    assert weak[0].rho == 0.0
    other = attribute_models("default", "fog", "dusk", calibrations=cals,
                             backends={**NEURAL, "classify_object_attributes": "zeroshot"})
    np.testing.assert_allclose(other[0].matrix, default_colour_model().matrix)  # colour from another classifier
    assert other[1].rho == 0.2  # type still CarNet's


def test_world_model_and_replay_use_the_same_measured_models(tmp_path, monkeypatch):
    path = _write(tmp_path / "c.json")
    monkeypatch.setitem(calibration.CALIBRATIONS, "default", path)
    sc = mission.parse_scenario({
        "format": "neusis-scenario/1",
        "mission": {"start": {"x": 0, "y": 0}, "eois": [{"id": "e1", "description": "a red SUV"}],
                    "aois": [{"id": "a", "polygon": [[0, 0], [40, 0], [40, 40], [0, 40]], "priors": {"e1": 0.6}}]},
        "world": {"seed": 1, "generate": False, "size_m": 200, "weather": "fog", "time_of_day": "dusk",
                  "cars": [{"id": "c1", "type": "suv", "color": "red", "x": 20, "y": 20}]},
        "truth": {"e1": "c1"}})

    class Env:
        def prior_maps(self):
            return None

    wm = make_world_model(PRESETS["neusis"], sc, Env(), parse_descriptions(sc))  # type: ignore[arg-type]
    np.testing.assert_allclose(wm.colour_model.matrix, _matrix(len(CAR_COLORS), 0.5))
    assert wm.colour_model.rho == 0.4
    generic = make_world_model(PRESETS["neusis"].model_copy(update={"confusion": "generic"}), sc, Env(),
                               parse_descriptions(sc))  # type: ignore[arg-type]
    assert generic.colour_model.rho == 0.0
    oracle = make_world_model(PRESETS["oracle"], sc, Env(), parse_descriptions(sc))  # type: ignore[arg-type]
    np.testing.assert_allclose(oracle.colour_model.matrix, default_colour_model().matrix)
    stream = Stream(sc, "fog/dusk", [], [], None, 0.0, "default", dict(PRESETS["neusis"].tool_config().backends))
    replayed, _, _ = replay(stream, WorldModelConfig())
    np.testing.assert_allclose(replayed.colour_model.matrix, wm.colour_model.matrix)
    assert replayed.type_model.rho == wm.type_model.rho == 0.2
    assert replay(stream, WorldModelConfig(), "generic")[0].colour_model.rho == 0.0


# --------------------------------------------------------------------------------------------- the file

def test_missing_or_invalid_file_names_the_file_and_the_command(tmp_path):
    missing = tmp_path / "none.json"
    with pytest.raises(CalibrationError, match="neusis perception fit-confusion") as exc:
        attribute_models("default", "clear", "day", calibrations={"default": missing})
    assert str(missing) in str(exc.value)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match=r"bad\.json.*fit-confusion"):
        load_calibration(bad)
    wrong = _write(tmp_path / "wrong.json", format="other/1")
    with pytest.raises(CalibrationError, match="not a neusis-confusion/1 file"):
        load_calibration(wrong)
    unnormalised = _write(tmp_path / "rows.json")
    doc = json.loads(unnormalised.read_text())
    doc["attributes"]["colour"]["conditions"]["fog/dusk"]["matrix"][0][0] += 0.5
    unnormalised.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match="fog/dusk"):
        load_calibration(unnormalised)
    stale = _write(tmp_path / "stale.json", weights={"file": "w.pt", "sha256": "0" * 64})
    (tmp_path / "w.pt").write_bytes(b"retrained")
    with pytest.raises(CalibrationError, match="other weights"):
        load_calibration(stale)


def test_the_shipped_calibration_covers_every_condition_on_training_seeds():
    path = calibration.CALIBRATIONS["default"]
    cal = load_calibration(path)
    doc = json.loads(Path(path).read_text())
    assert all(s < mission.EVALUATION_SEEDS.start for s in doc["seeds"])
    assert doc["command"].startswith("neusis perception fit-confusion")
    for a in ("colour", "type"):
        assert set(cal.conditions[a]) == {f"{w}/{t}" for w in WEATHERS for t in TIMES_OF_DAY}
        assert 0.0 <= cal.rho[a] <= 1.0
        for c in doc["attributes"][a]["conditions"].values():
            assert np.array(c["counts"]).sum() == c["n"]


def test_other_carnet_weights_bring_their_own_calibration(tmp_path, monkeypatch):
    from neusis.run_config import ConfigError, RunConfig
    from tools import ToolConfig

    shipped = PRESETS["neusis"].calibration_files()
    assert shipped["default"] == calibration.CALIBRATIONS["default"]
    narrow = tmp_path / "narrow.pt"
    opts = {f"{t}/neural": {"weights": str(narrow)} for t in ("classify_object_attributes", "classify_object_types")}
    cfg = RunConfig(name="narrow", tools=ToolConfig(options=opts))
    assert cfg.classifier_weights() == narrow
    assert cfg.calibration_files()["default"] == tmp_path / "narrow.confusion.json"
    with pytest.raises(CalibrationError, match="narrow.confusion.json"):  # the shipped file is not used for them
        attribute_models("default", "fog", "dusk", calibrations=cfg.calibration_files())
    _write(tmp_path / "narrow.confusion.json", rho_colour=0.33)
    assert attribute_models("default", "fog", "dusk", calibrations=cfg.calibration_files())[0].rho == 0.33
    mixed = RunConfig(name="mixed", tools=ToolConfig(options={"classify_object_types/neural": {"weights": str(narrow)}}))
    with pytest.raises(ConfigError, match="different CarNet weights"):
        mixed.calibration_files()
    assert PRESETS["weak-wm"].classifier_weights() is None


def test_int8_classifiers_bring_their_own_calibration(tmp_path):
    from neusis.run_config import ConfigError, RunConfig
    from tools import ToolConfig

    weights = tmp_path / "net.pt"
    both = {f"{t}/neural": {"weights": str(weights), "int8": True}
            for t in ("classify_object_attributes", "classify_object_types")}
    cfg = RunConfig(name="int8", tools=ToolConfig(options=both))
    assert cfg.classifier_weights() == tmp_path / "net.int8.pt"
    assert cfg.calibration_files()["default"] == tmp_path / "net.int8.confusion.json"
    shipped = RunConfig(name="shipped-int8", tools=ToolConfig(options={
        f"{t}/neural": {"int8": True} for t in ("classify_object_attributes", "classify_object_types")}))
    assert shipped.calibration_files()["default"].name == "carnet.int8.confusion.json"  # not the float file
    half = {**both, "classify_object_types/neural": {"weights": str(weights)}}
    with pytest.raises(ConfigError, match="different CarNet weights"):
        RunConfig(name="half", tools=ToolConfig(options=half)).calibration_files()


def test_fit_confusion_writes_beside_the_weights_it_measures(tmp_path, monkeypatch, capsys):
    import argparse

    from neusis import perception_eval as pe

    p = argparse.ArgumentParser()
    pe.add_fit_confusion_parser(p.add_subparsers(dest="action", required=True))
    monkeypatch.setattr(pe, "fit_confusion", lambda *a, **k: {"command": k["command"]})
    monkeypatch.setattr(pe, "format_confusion_summary", lambda doc: "")
    conf = tmp_path / "narrow.toml"
    conf.write_text(f'preset = "neusis"\n[tools.options."classify_object_attributes/neural"]\n'
                    f'weights = "{tmp_path / "narrow.pt"}"\n[tools.options."classify_object_types/neural"]\n'
                    f'weights = "{tmp_path / "narrow.pt"}"\n')
    args = p.parse_args(["fit-confusion", "--config", str(conf)])
    assert args.func(args) == 0
    written = tmp_path / "narrow.confusion.json"
    assert json.loads(written.read_text())["command"].endswith(f"--out {written}")
    args = p.parse_args(["fit-confusion", "--config", "weak-wm"])
    assert args.func(args) == 2 and "--out" in capsys.readouterr().err
