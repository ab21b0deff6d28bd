"""CarNet: a tiny training run end to end, loading, the neural backends, and clear errors."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mission import GeneratorRequest, generate_scenario
from mission.frame import CameraPose
from neusis.perception_train import TrainSettings, train
from sim import BuiltinSimulator, SimConfig
from tools import ToolConfig, Toolkit, ToolResources
from tools.carnet import CarNet, WeightsError, load_runtime, network_input

NEURAL = {t: "neural" for t in ("find", "segment", "classify_object_attributes", "classify_object_types")}


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("carnet") / "carnet.pt"
    settings = TrainSettings(seeds=(11, 12), frames_per_seed=2, steps=3, batch=2, crop=64, probe_steps=5)
    record = train(settings, out)
    assert record["meta"]["frames"] == 4 and len(record["history"]) >= 1
    return out


@pytest.fixture(scope="module")
def frame():
    sim = BuiltinSimulator(SimConfig(width=160, height=120))
    sim.reset(generate_scenario(GeneratorRequest(seed=50000)))
    f = sim.render(CameraPose.from_angles(-50.0, 150.0, 30.0, 0.0, -0.9))
    sim.close()
    return f


def test_training_writes_loadable_weights_and_a_log(tiny_weights: Path) -> None:
    log = json.loads(tiny_weights.with_suffix(".log.json").read_text())
    assert log["meta"]["settings"]["seeds"] == [11, 12]
    assert set(log["meta"]["probe_accuracy"]) == {"color", "type"}
    rt = load_runtime(tiny_weights)
    assert rt.probes["color"].labels[0] == "red" and rt.probes["type"].labels == ("sedan", "suv")


def test_neural_backends_run_on_a_frame(tiny_weights: Path, frame) -> None:
    kit = Toolkit(ToolConfig(backends=NEURAL), ToolResources(weights_dir=tiny_weights.parent))
    dets = kit.find(frame, "car")
    assert all(0.0 <= d.score <= 1.0 for d in dets)
    assert kit.find(frame, "house") == []
    if dets:
        colours = kit.classify_object_attributes(frame, dets[0], ["red", "white", "blue"])
        assert sum(colours.values()) == pytest.approx(1.0)
        assert kit.segment(frame, dets[0]).pixels.shape == frame.depth.shape
    # one network serves all four tools
    runtimes = {id(v) for v in kit.resources.shared.values()}
    assert len(runtimes) == 1


def test_a_prefetched_frame_gives_the_instances_of_one_analysed_in_turn(real_frame) -> None:
    """`Toolkit.prefetch` starts the shipped CarNet on a frame on its runtime's thread; `find` and the rest then
    wait for it and get the same instances, bit for bit, as a runtime that analysed the frame itself."""
    from dataclasses import replace

    prefetched, plain = Toolkit(ToolConfig(backends=NEURAL)), Toolkit(ToolConfig(backends=NEURAL))
    frames = [real_frame, replace(real_frame, index=1), replace(real_frame, index=2)]
    assert prefetched.prefetch(frames[0]) and prefetched.prefetch(frames[1])
    rt = next(iter(prefetched.resources.shared.values()))
    got = []
    for f in frames:  # the third is analysed in turn
        mine, theirs = rt.analyse(f), next(iter(plain.resources.shared.values())).analyse(f)
        got.append(mine)
        assert len(mine) == len(theirs) > 0
        for a, b in zip(mine, theirs):
            assert a.box == b.box and a.score == b.score
            assert np.array_equal(a.mask, b.mask) and a.features.tobytes() == b.features.tobytes()
    assert [d.box for d in prefetched.find(frames[2], "car")] == [d.box for d in plain.find(frames[2], "car")]
    assert rt.analyse(frames[2]) is got[2] and rt.analyse(frames[1]) is got[1]  # remembered, not run again
    assert rt.analyse(frames[0]) is not got[0]  # two frames are kept: the third pushed the first out


def test_missing_or_foreign_weights_fail_clearly(tmp_path: Path) -> None:
    with pytest.raises(WeightsError, match=str(tmp_path / "carnet.pt")):
        Toolkit(ToolConfig(backends={"find": "neural"}), ToolResources(weights_dir=tmp_path))
    torch.save({"format": "something-else"}, tmp_path / "carnet.pt")
    with pytest.raises(WeightsError, match="not a CarNet weights file"):
        Toolkit(ToolConfig(backends={"find": "neural"}), ToolResources(weights_dir=tmp_path))


def test_training_refuses_evaluation_seeds() -> None:
    with pytest.raises(ValueError, match="training seeds"):
        TrainSettings(seeds=(50000,))


def test_network_input_and_shapes(frame) -> None:
    x = network_input(frame)
    assert x.shape == (4, 120, 160) and x.dtype == np.float32
    assert 0.0 <= x.min() and x.max() <= 1.0
    logits, feats = CarNet()(torch.from_numpy(x)[None])
    assert logits.shape == (1, 1, 120, 160) and feats.shape[1] == CarNet().feature_dim


def test_train_command_takes_the_network_widths(tmp_path: Path, capsys) -> None:
    from neusis.cli import main

    out = tmp_path / "narrow.pt"
    assert main(["train", "perception", "--seeds", "11", "--frames-per-seed", "1", "--steps", "2", "--batch", "1",
                 "--widths", "8,8,12,16", "--out", str(out)]) == 0
    rt = load_runtime(out)
    assert rt.model.widths == (8, 8, 12, 16) and rt.feature_mean.shape == (8 + 12 + 16,)
    for bad in ("8,8,12", "8,0,12,16", "8,x,12,16"):
        assert main(["train", "perception", "--widths", bad, "--out", str(tmp_path / "bad.pt")]) == 2
        assert "widths" in capsys.readouterr().err
    assert not (tmp_path / "bad.pt").exists()


def test_a_light_mask_head_trained_on_a_backbone_keeps_its_features_and_probes(
        tiny_weights: Path, frame, tmp_path: Path, capsys) -> None:
    from neusis.cli import main

    out = tmp_path / "carnet.light.pt"
    assert main(["train", "perception", "--seeds", "11", "--frames-per-seed", "1", "--steps", "3", "--batch", "1",
                 "--mask-head", "light", "--backbone", str(tiny_weights), "--widths", "8,8,12,16",  # the backbone's win
                 "--out", str(out)]) == 0
    full, light = load_runtime(tiny_weights), load_runtime(out)
    full_widths = full.model.widths
    assert light.model.mask_head == "light" and not hasattr(light.model, "dec0")
    meta = json.loads(out.with_suffix(".log.json").read_text())["meta"]
    assert meta["backbone"]["file"] == tiny_weights.name and meta["settings"]["widths"] == list(full_widths)
    x = torch.from_numpy(network_input(frame))[None].contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        (mask_f, feat_f), (mask_h, feat_h) = full.model(x), light.model(x)
    assert mask_h.shape == mask_f.shape == (1, 1, 120, 160)
    assert torch.equal(feat_f, feat_h)  # the frozen backbone: the same features bit for bit
    for name in ("color", "type"):
        assert np.array_equal(full.probes[name].weight, light.probes[name].weight)
    assert np.array_equal(full.feature_mean, light.feature_mean)
    # a backbone needs the new head, and a new head is refused on a file that is not CarNet's
    assert main(["train", "perception", "--backbone", str(tiny_weights), "--out", str(tmp_path / "bad.pt")]) == 2
    assert "--mask-head light" in capsys.readouterr().err
    before = tiny_weights.read_bytes()
    assert main(["train", "perception", "--mask-head", "light", "--backbone", str(tiny_weights),
                 "--out", str(tiny_weights)]) == 2
    assert "replace the backbone" in capsys.readouterr().err and tiny_weights.read_bytes() == before
    for bad, says in ((tmp_path / "missing.pt", "not found"), (tmp_path / "notes.txt", "not a CarNet weights file")):
        if bad.suffix == ".txt":
            bad.write_text("not a checkpoint")
        assert main(["train", "perception", "--mask-head", "light", "--backbone", str(bad),
                     "--out", str(tmp_path / "light.pt")]) == 2  # refused before any training data is made
        assert says in capsys.readouterr().err and not (tmp_path / "light.pt").exists()
    with pytest.raises(ValueError, match="mask_head"):
        CarNet(mask_head="quarter")


def test_the_shipped_light_mask_network_shares_the_shipped_features_and_has_its_own_calibration(frame) -> None:
    from neusis.run_config import PRESETS
    from tools.toolkit import CARNET_WEIGHTS, LIGHTMASK_WEIGHTS, WEIGHTS_DIR
    from worldmodel.calibration import attribute_models

    full, light = load_runtime(WEIGHTS_DIR / CARNET_WEIGHTS), load_runtime(WEIGHTS_DIR / LIGHTMASK_WEIGHTS)
    assert light.model.mask_head == "light" and full.model.mask_head == "full"
    x = torch.from_numpy(network_input(frame))[None].contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        assert torch.equal(full.model(x)[1], light.model(x)[1])
    preset = PRESETS["neusis-lightmask"]
    assert preset.classifier_weights() == WEIGHTS_DIR / LIGHTMASK_WEIGHTS
    files = preset.calibration_files()
    assert files["default"] == WEIGHTS_DIR / "carnet.lightmask.confusion.json"
    assert attribute_models("default", "fog", "dusk", calibrations=files)  # bound to these weights by SHA-256


# ---------------------------------------------------------------------------------------------- int8

INT8 = {f"{t}/neural": {"int8": True} for t in NEURAL}


@pytest.fixture(scope="module")
def tiny_int8(tiny_weights: Path) -> Path:
    from neusis.cli import main

    assert main(["train", "int8", "--weights", str(tiny_weights), "--seeds", "11", "--frames-per-seed", "2"]) == 0
    return tiny_weights.with_name("carnet.int8.pt")


def test_int8_form_is_saved_beside_the_weights_and_reloads_exactly(tiny_weights: Path, tiny_int8: Path,
                                                                     frame) -> None:
    assert tiny_int8.is_file()
    rt = load_runtime(tiny_weights, int8=True)
    assert rt.int8 and "quantized::conv2d" in str(rt.model.inlined_graph)
    from neusis.int8_cli import calibration_inputs
    from tools.carnet.quantized import quantize

    x = torch.from_numpy(network_input(frame))[None].contiguous(memory_format=torch.channels_last)
    fresh = quantize(load_runtime(tiny_weights).model, calibration_inputs([11], 2))  # what the command computed
    with torch.inference_mode():
        a, b = rt.model(x), fresh(x)
    assert all(torch.equal(p, q) for p, q in zip(a, b))
    # int8 is an approximation of the float network: its car probabilities stay close on the same frame
    float_rt = load_runtime(tiny_weights)
    with torch.inference_mode():
        pf = torch.sigmoid(float_rt.model(x)[0])
    assert float(torch.abs(torch.sigmoid(a[0]) - pf).mean()) < 0.05


def test_the_int8_option_serves_all_four_tools(tiny_weights: Path, tiny_int8: Path, frame) -> None:
    from tools.types import Detection

    kit = Toolkit(ToolConfig(backends=NEURAL, options=INT8), ToolResources(weights_dir=tiny_weights.parent))
    dets = kit.find(frame, "car")
    assert all(0.0 <= d.score <= 1.0 for d in dets)
    box = dets[0] if dets else Detection((40.0, 40.0, 80.0, 70.0), 0.9, "car")
    assert sum(kit.classify_object_attributes(frame, box, ["red", "white"]).values()) == pytest.approx(1.0)
    assert sum(kit.classify_object_types(frame, box, ["sedan", "suv"]).values()) == pytest.approx(1.0)
    assert kit.segment(frame, box).pixels.shape == frame.depth.shape
    runtimes = list({id(v): v for v in kit.resources.shared.values()}.values())
    assert len(runtimes) == 1 and runtimes[0].int8


def test_int8_missing_or_from_other_weights_fails_clearly(tiny_weights: Path, tiny_int8: Path,
                                                          tmp_path: Path) -> None:
    import shutil

    from neusis.cli import main
    from tools.carnet.errors import Int8Error

    other = tmp_path / "carnet.pt"
    shutil.copy(tiny_weights, other)
    with pytest.raises(Int8Error, match="neusis train int8 --weights"):
        load_runtime(other, int8=True)
    shutil.copy(tiny_int8, tmp_path / "carnet.int8.pt")
    load_runtime(other, int8=True)  # the same bytes: accepted
    state = torch.load(other, weights_only=True)
    state["meta"] = {**state.get("meta", {}), "changed": True}
    torch.save(state, other)
    with pytest.raises(Int8Error, match="made from other weights"):
        load_runtime(other, int8=True)
    assert main(["train", "int8", "--weights", str(other), "--seeds", "50000"]) == 2
    assert main(["train", "int8", "--weights", str(tmp_path / "none.pt"), "--seeds", "11"]) == 2


_FAULTS_PER_FORWARD = """
import resource, sys, torch
from pathlib import Path
from tools.carnet import load_runtime
torch.set_num_threads(1)
rt = load_runtime(Path(sys.argv[1]))
x = torch.rand(1, 4, 240, 320).contiguous(memory_format=torch.channels_last)
faults = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_minflt
with torch.inference_mode():
    for _ in range(10):  # warm up until the heap has grown to its size: a pass that takes no fresh page
        start = faults()
        rt.model(x)
        if faults() == start:
            break
    passes = []
    for _ in range(7):
        before = faults()
        rt.model(x)
        passes.append(faults() - before)
print(sorted(passes)[3])  # the median pass: one stray late growth of the heap does not move it
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_the_runtime_reuses_its_activations_instead_of_faulting_in_fresh_pages() -> None:
    """A loaded CarNet's forward passes at 320x240 take their memory from the heap: without `keep_freed_blocks`
    each pass faulted in thousands of fresh pages (6,000 with the shipped network). The heap grows to its size
    over the first one to four passes (up to 2,000 faults a pass after the first), so the passes counted follow
    the first that takes no fresh page, and the median of seven is compared."""
    import subprocess

    from tools.toolkit import CARNET_WEIGHTS, weights_file
    out = subprocess.run([sys.executable, "-c", _FAULTS_PER_FORWARD, str(weights_file(CARNET_WEIGHTS))],
                         capture_output=True, text=True, check=True, timeout=120)
    assert float(out.stdout.strip()) < 200, out.stdout
