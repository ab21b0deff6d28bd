"""Foundation-model backends (OWL-ViT find, SAM segment, CLIP / open_clip classifiers, linear probes),
exercised on tiny random-init checkpoints built from configs: loading, inference and failure messages."""

from __future__ import annotations

import dataclasses

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import torch

import mission
from mission.frame import CameraPose
from sim import BuiltinSimulator, SimConfig
from tools.backends.clip import crop
from tools.foundation import CheckpointError, LinearProbe, ProbeError, fit_linear_probe
from tools.foundation.tiny import save_tiny_clip, save_tiny_owlvit, save_tiny_sam
from tools.toolkit import ToolConfig, Toolkit, ToolResources
from tools.types import Detection, Mask, ScoredLabels

from tests.scenes import bare_scenario

HAS_OPENCLIP = importlib.util.find_spec("open_clip") is not None


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("checkpoints")
    save_tiny_clip(root / "clip")
    save_tiny_owlvit(root / "owlvit")
    save_tiny_sam(root / "sam")
    return root


@pytest.fixture(scope="module")
def frame() -> mission.Frame:
    scenario = bare_scenario([{"id": "red1", "type": "suv", "color": "red", "x": 10.0, "y": 0.0, "yaw": 0.3}])
    sim = BuiltinSimulator(SimConfig(segmentation=True))
    sim.reset(scenario)
    f = sim.render(CameraPose.from_angles(-2.0, 0.0, 16.0, 0.0, -math.atan2(16.0, 12.0)))
    sim.close()
    return f


def car_box(frame: mission.Frame) -> Detection:
    ids, counts = np.unique(frame.seg[frame.seg > 0], return_counts=True)
    box = Mask(frame.seg == ids[counts.argmax()]).box
    return Detection(box, 1.0, "car")


def kit(backends: dict[str, str], checkpoint_dir: Path | None, **options: dict) -> Toolkit:
    return Toolkit(ToolConfig(backends=backends, options=options), ToolResources(checkpoint_dir=checkpoint_dir))


# ------------------------------------------------------------------------------------------ missing checkpoints

@pytest.mark.parametrize("tool_name, backend_name, subdir", [
    ("find", "owlvit", "owlvit"), ("segment", "sam", "sam"), ("classify_object_attributes", "clip", "clip"),
    ("classify_object_types", "clip", "clip"), ("classify_object_attributes", "openclip", "openclip"),
    ("classify_object_types", "openclip", "openclip"),
])
def test_no_checkpoint_names_the_option_and_the_expected_folder(tool_name: str, backend_name: str, subdir: str) -> None:
    with pytest.raises(CheckpointError) as err:
        kit({tool_name: backend_name}, None)
    msg = str(err.value)
    assert f"{tool_name}/{backend_name}" in msg and "'checkpoint'" in msg and f"'{subdir}/'" in msg
    assert "no model hub" in msg


def test_missing_checkpoint_directory_is_named(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=f"{tmp_path / 'sam'} does not exist"):
        kit({"segment": "sam"}, tmp_path)


def test_checkpoint_without_weights_names_the_missing_files(tmp_path: Path) -> None:
    (tmp_path / "owlvit").mkdir()
    (tmp_path / "owlvit" / "config.json").write_text("{}")
    with pytest.raises(CheckpointError, match="has no model.safetensors or pytorch_model.bin"):
        kit({"find": "owlvit"}, tmp_path)


def test_explicit_checkpoint_option_wins_over_the_resource_folder(checkpoints: Path, tmp_path: Path, frame) -> None:
    k = kit({"find": "owlvit"}, tmp_path, **{"find/owlvit": {"checkpoint": str(checkpoints / "owlvit")}})
    assert isinstance(k.find(frame, "car"), list)


def test_a_checkpoint_of_the_wrong_model_is_refused(checkpoints: Path) -> None:
    with pytest.raises(ValueError, match="holds a 'clip' model, not OWL-ViT"):
        kit({"find": "owlvit"}, None, **{"find/owlvit": {"checkpoint": str(checkpoints / "clip")}})


# ---------------------------------------------------------------------------------------------------- OWL-ViT

def test_owlvit_finds_boxes_inside_the_image_best_first(checkpoints: Path, frame) -> None:
    k = kit({"find": "owlvit"}, checkpoints, **{"find/owlvit": {"threshold": 0.0, "nms_iou": 1.0}})
    dets = k.find(frame, "red car")
    h, w = frame.rgb.shape[:2]
    assert dets, "threshold 0 keeps every query box"
    assert all(d.label == "red car" and 0 <= d.box[0] < d.box[2] <= w and 0 <= d.box[1] < d.box[3] <= h for d in dets)
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)
    assert len(dets) <= 16  # the tiny model has 4 x 4 patches -> 16 box queries


def test_owlvit_threshold_and_cap(checkpoints: Path, frame) -> None:
    assert kit({"find": "owlvit"}, checkpoints, **{"find/owlvit": {"threshold": 1.0}}).find(frame, "car") == []
    capped = kit({"find": "owlvit"}, checkpoints, **{"find/owlvit": {"threshold": 0.0, "max_detections": 2}})
    assert len(capped.find(frame, "car")) == 2


def test_owlvit_scores_match_the_model_run_directly(checkpoints: Path, frame) -> None:
    from transformers import AutoProcessor, OwlViTForObjectDetection

    proc = AutoProcessor.from_pretrained(checkpoints / "owlvit")
    model = OwlViTForObjectDetection.from_pretrained(checkpoints / "owlvit").eval()
    with torch.no_grad():
        out = model(**proc(text=[["a photo of a car"]], images=frame.rgb, return_tensors="pt"))
    best = float(torch.sigmoid(out.logits[0, :, 0]).max())
    dets = kit({"find": "owlvit"}, checkpoints, **{"find/owlvit": {"threshold": 0.0}}).find(frame, "car")
    assert dets[0].score == pytest.approx(best, abs=1e-6)


# -------------------------------------------------------------------------------------------------------- SAM

def test_sam_mask_is_frame_sized_and_stays_near_the_box(checkpoints: Path, frame) -> None:
    k = kit({"segment": "sam"}, checkpoints, **{"segment/sam": {"mask_threshold": -1e9}})  # every pixel passes
    det = car_box(frame)
    mask = k.segment(frame, det)
    assert mask.pixels.shape == frame.depth.shape and mask.pixels.dtype == np.bool_
    x0, y0, x1, y1 = mask.box
    assert x0 >= det.box[0] - 0.05 * det.width - 2 and x1 <= det.box[2] + 0.05 * det.width + 2
    assert y0 >= det.box[1] - 0.05 * det.height - 2 and y1 <= det.box[3] + 0.05 * det.height + 2
    unclipped = kit({"segment": "sam"}, checkpoints, **{"segment/sam": {"mask_threshold": -1e9, "clip_to_box": False}})
    assert unclipped.segment(frame, det).area == frame.depth.size


def test_sam_encodes_each_frame_once(checkpoints: Path, frame, monkeypatch: pytest.MonkeyPatch) -> None:
    k = kit({"segment": "sam"}, checkpoints)
    impl = k.namespace()["segment"]
    calls = []
    real = impl.model.get_image_embeddings
    monkeypatch.setattr(impl.model, "get_image_embeddings", lambda x: calls.append(1) or real(x))
    det = car_box(frame)
    first = k.segment(frame, det)
    second = k.segment(frame, Detection(det.box, 0.5, "car"))
    assert len(calls) == 1 and np.array_equal(first.pixels, second.pixels)
    other = dataclasses.replace(frame, index=frame.index + 1)
    k.segment(other, det)
    assert len(calls) == 2


# -------------------------------------------------------------------------------------------------------- CLIP

def test_clip_zero_shot_equals_the_models_own_logits(checkpoints: Path, frame) -> None:
    from transformers import AutoProcessor, CLIPModel

    labels = ["red", "blue", "white"]
    det = car_box(frame)
    got = kit({"classify_object_attributes": "clip"}, checkpoints).classify_object_attributes(frame, det, labels)
    proc = AutoProcessor.from_pretrained(checkpoints / "clip")
    model = CLIPModel.from_pretrained(checkpoints / "clip").eval()
    inputs = proc(text=[f"a photo of a {c} car." for c in labels], images=[crop(frame, det, 0.1)], return_tensors="pt",
                  padding=True)
    with torch.no_grad():
        want = torch.softmax(model(**inputs).logits_per_image[0], dim=0).numpy()
    assert isinstance(got, ScoredLabels) and list(got) == labels
    np.testing.assert_allclose([got[c] for c in labels], want, atol=1e-5)


def test_clip_colour_and_type_share_one_loaded_model(checkpoints: Path) -> None:
    k = kit({"classify_object_attributes": "clip", "classify_object_types": "clip"}, checkpoints)
    ns = k.namespace()
    assert ns["classify_object_attributes"].classify.encoder is ns["classify_object_types"].classify.encoder


def test_clip_rejects_an_empty_label_list_and_a_bad_template(checkpoints: Path, frame) -> None:
    k = kit({"classify_object_types": "clip"}, checkpoints)
    with pytest.raises(ValueError, match="at least one label"):
        k.classify_object_types(frame, car_box(frame), [])
    with pytest.raises(ValueError, match="exactly one"):
        kit({"classify_object_types": "clip"}, checkpoints, **{"classify_object_types/clip": {"template": "a car"}})


def test_crop_is_clipped_to_the_image_and_never_empty(frame) -> None:
    h, w = frame.rgb.shape[:2]
    assert crop(frame, Detection((w - 0.5, h - 0.5, w + 40.0, h + 40.0), 1.0, "car"), 0.0).shape[:2] == (2, 2)
    assert crop(frame, Detection((10.0, 20.0, 30.0, 60.0), 1.0, "car"), 0.0).shape == (40, 20, 3)


# ------------------------------------------------------------------------------------------------ linear probes

def test_probe_fits_separable_features_and_round_trips(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    centres = {"red": rng.normal(size=8) * 5, "blue": rng.normal(size=8) * 5, "white": rng.normal(size=8) * 5}
    labels = [c for c in centres for _ in range(30)]
    x = np.stack([centres[c] + rng.normal(size=8) * 0.3 for c in labels])
    probe, acc = fit_linear_probe(x, labels, classes=("blue", "red", "white", "black"), meta={"encoder": "test"})
    assert acc == 1.0 and probe.labels == ("blue", "red", "white", "black")
    probe.save(tmp_path / "p.npz")
    back = LinearProbe.load(tmp_path / "p.npz")
    np.testing.assert_array_equal(back.logits(x), probe.logits(x))
    assert back.meta == {"encoder": "test"}
    with pytest.raises(ProbeError, match="expects 8-dimensional features, got 3"):
        back.logits(np.zeros((1, 3)))


def test_probe_files_that_are_not_probes_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ProbeError, match="does not exist"):
        LinearProbe.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ProbeError, match="cannot read probe"):
        LinearProbe.load(tmp_path / "junk.npz")
    with pytest.raises(ProbeError, match="not among the classes"):
        fit_linear_probe(np.zeros((2, 3)), ["red", "pink"], classes=("red", "blue"))
    with pytest.raises(ProbeError, match="do not agree"):
        LinearProbe(("a", "b"), np.zeros((2, 3)), np.zeros(2), np.zeros(4), np.ones(4))


def test_clip_probe_head_is_used_when_configured(checkpoints: Path, frame, tmp_path: Path) -> None:
    zero_shot = kit({"classify_object_types": "clip"}, checkpoints)
    encoder = zero_shot.namespace()["classify_object_types"].classify.encoder
    det = car_box(frame)
    feature = encoder.encode_images([crop(frame, det, 0.1)])
    rng = np.random.default_rng(1)
    x = np.concatenate([feature + rng.normal(size=(20, feature.shape[1])) * 0.01,
                        -feature + rng.normal(size=(20, feature.shape[1])) * 0.01])
    probe, _ = fit_linear_probe(x, ["suv"] * 20 + ["sedan"] * 20, classes=("sedan", "suv"))
    probe.save(tmp_path / "type.npz")
    probed = kit({"classify_object_types": "clip"}, checkpoints,
                 **{"classify_object_types/clip": {"probe": str(tmp_path / "type.npz")}})
    got = probed.classify_object_types(frame, det, ["suv", "sedan", "truck"])
    logits = probe.logits(feature)[0]
    p_suv = 1 / (1 + math.exp(logits[0] - logits[1]))
    assert got["suv"] == pytest.approx(p_suv, abs=1e-4) and got["suv"] > 0.9
    assert got["truck"] < 1e-5  # a label the probe does not know gets (almost) nothing


@pytest.mark.slow
def test_train_clip_probe_command_writes_loadable_probes(checkpoints: Path, tmp_path: Path) -> None:
    from neusis.cli import main

    rc = main(["train", "clip-probe", "--checkpoint", str(checkpoints / "clip"), "--seeds", "0..1",
               "--frames-per-seed", "4", "--out", str(tmp_path / "probes")])
    assert rc == 0
    for name in ("color", "type"):
        probe = LinearProbe.load(tmp_path / "probes" / f"{name}.npz")
        assert probe.meta["attribute"] == name and probe.dim == 16
    assert (tmp_path / "probes" / "probes.log.json").is_file()


def test_train_clip_probe_refuses_evaluation_seeds(checkpoints: Path, tmp_path: Path, capsys) -> None:
    from neusis.cli import main

    rc = main(["train", "clip-probe", "--checkpoint", str(checkpoints / "clip"), "--seeds", "50000",
               "--out", str(tmp_path)])
    assert rc == 2 and "training seeds must be below 50000" in capsys.readouterr().err


# -------------------------------------------------------------------------------------------------- open_clip

@pytest.mark.skipif(not HAS_OPENCLIP, reason="open_clip_torch is not installed (pip install -e '.[clip]')")
def test_openclip_zero_shot_equals_the_models_own_logits(tmp_path: Path, frame) -> None:
    import open_clip
    from PIL import Image

    from tools.foundation.tiny import save_tiny_openclip

    save_tiny_openclip(tmp_path / "openclip")
    labels = ["red", "blue"]
    det = car_box(frame)
    got = kit({"classify_object_attributes": "openclip"}, tmp_path).classify_object_attributes(frame, det, labels)
    model, preprocess = open_clip.create_model_from_pretrained(f"local-dir:{tmp_path / 'openclip'}")
    model.eval()
    tok = open_clip.get_tokenizer(f"local-dir:{tmp_path / 'openclip'}")
    with torch.no_grad():
        img = model.encode_image(preprocess(Image.fromarray(crop(frame, det, 0.1)))[None], normalize=True)
        txt = model.encode_text(tok([f"a photo of a {c} car." for c in labels]), normalize=True)
        want = torch.softmax(model.logit_scale.exp() * img @ txt.T, dim=1)[0].numpy()
    np.testing.assert_allclose([got[c] for c in labels], want, atol=1e-5)


@pytest.mark.skipif(HAS_OPENCLIP, reason="open_clip is installed")
def test_openclip_without_the_package_says_how_to_install_it(tmp_path: Path) -> None:
    (tmp_path / "openclip").mkdir()
    (tmp_path / "openclip" / "open_clip_config.json").write_text("{}")
    (tmp_path / "openclip" / "open_clip_model.safetensors").write_bytes(b"")
    with pytest.raises(ImportError, match=r"\.\[clip\]"):
        kit({"classify_object_attributes": "openclip"}, tmp_path)


def test_perception_eval_skips_the_foundation_preset_without_checkpoints(checkpoints: Path) -> None:
    from neusis.perception_eval import available_configs

    ok, skipped = available_configs(["foundation", "weak-wm"])
    assert list(ok) == ["weak-wm"] and "find/owlvit" in skipped["foundation"]
    ok, skipped = available_configs(["foundation"], checkpoint_dir=checkpoints)
    assert list(ok) == ["foundation"] and not skipped
