"""`neusis train perception`: render training frames, train CarNet, fit the linear probes, save weights.

Data recipe: scenarios from training seeds (below 50000, disjoint from every evaluation seed), the
six weather/light conditions in turn, frames every 20 m along the scripted lawnmower flight of
`neusis.flights` (the mission's planner stages) at the mission altitude and the default gimbal
pitch, plus a random jitter of altitude (20-40 m), yaw and pitch so that the network sees other
views too. Labels come from the simulator's ground truth (instance segmentation and car list).
Everything is seeded: the same command gives the same data; training and the probes are seeded
(bit-identical results also need one torch thread). The shipped weights were trained on the
flight pattern before it was unified with the planner (start -> each AOI's centre -> its own
lawnmower, commit 6336bca); these defaults now render other frames of the same recipe.

`--mask-head light` decodes the car mask with a small head on the 1/2-resolution features, refined at
full resolution (`tools.carnet.model.LightMaskHead`);
with `--backbone WEIGHTS` it keeps that network's encoder, feature decoder, feature statistics and
probes, frozen (the features are the same bit for bit), and trains only the new mask head.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Iterator
from typing import Any, TextIO

import numpy as np
import torch
from torch.nn import functional as F

from mission import GeneratorRequest, TRAINING_SEEDS, generate_scenario
from mission.frame import CameraPose, Frame
from mission.io import atomic_write, atomic_write_text, file_sha256
from sim import BuiltinSimulator, SimConfig
from tools.carnet.errors import WeightsError
from tools.carnet.model import MASK_HEADS, SHARED, CarNet
from tools.carnet.runtime import PROBE_LABELS, WEIGHTS_FORMAT, CarNetRuntime, network_input, read_weights
from tools.toolkit import CARNET_WEIGHTS, LIGHTMASK_WEIGHTS, WEIGHTS_DIR

from .arguments import DEFAULT_CONDITIONS as CONDITIONS
from .flights import flight_poses


@dataclass(frozen=True)
class TrainSettings:
    """What `neusis train perception` does (the shipped weights' recipe; see the module docstring)."""

    seeds: tuple[int, ...] = tuple(range(0, 64))
    frames_per_seed: int = 30
    width: int = 320
    height: int = 240
    steps: int = 2400
    batch: int = 16
    crop: int = 128
    lr: float = 2e-3
    widths: tuple[int, int, int, int] = (16, 24, 32, 48)
    probe_steps: int = 400
    seed: int = 7
    mask_head: str = "full"
    backbone: str | None = None  # a weights file whose shared modules and probes are kept, frozen

    def __post_init__(self) -> None:
        bad = [s for s in self.seeds if s not in TRAINING_SEEDS]
        if bad:
            raise ValueError(f"training seeds must be below {TRAINING_SEEDS.stop} (evaluation seeds are "
                             f"{TRAINING_SEEDS.stop}-59999); got {bad[:5]}")
        if len(self.widths) != 4 or min(self.widths) < 1:
            raise ValueError(f"widths must be four positive channel counts such as 16,24,32,48, got {self.widths}")
        if self.mask_head not in MASK_HEADS:
            raise ValueError(f"the mask head must be one of {', '.join(MASK_HEADS)}, got {self.mask_head!r}")
        if self.backbone is not None and self.mask_head == "full":
            raise ValueError("--backbone trains a new mask head on a trained network: it needs --mask-head light")


@dataclass
class Dataset:
    """Rendered training frames: network inputs, car masks and per-instance labels."""

    inputs: np.ndarray       # N x 4 x H x W float16
    masks: np.ndarray        # N x H x W bool
    instances: np.ndarray    # N x H x W int16: index into `labels` or -1
    labels: list[tuple[str, str]]  # (type, colour) per instance


@dataclass(frozen=True, eq=False)
class TrainingView:
    """One rendered training frame and the labels of the cars in it (segmentation id -> (type, colour))."""

    frame: Frame
    cars: dict[int, tuple[str, str]]
    seed: int
    condition: tuple[str, str]


def training_views(s: TrainSettings) -> Iterator[TrainingView]:
    """Render the training frames of the settings' seeds (see the module docstring for the recipe)."""
    rng = np.random.default_rng([s.seed, 0xDA7A])
    for k, seed in enumerate(s.seeds):
        weather, tod = CONDITIONS[k % len(CONDITIONS)]
        scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))
        sim = BuiltinSimulator(SimConfig(width=s.width, height=s.height, segmentation=True))
        try:
            sim.reset(scenario)
            car_of = {o.seg_id: (o.car.type, o.car.color) for o in sim.truth_objects() if o.car is not None}
            poses = flight_poses(scenario)
            pick = rng.choice(len(poses), size=min(s.frames_per_seed, len(poses)), replace=False)
            for i in sorted(int(p) for p in pick):
                base = poses[i]
                fwd = base.rotation[:, 2]
                yaw = math.atan2(fwd[1], fwd[0]) + rng.normal(0.0, 0.6)
                pitch = -math.radians(rng.uniform(35.0, 75.0))
                x, y, _ = base.position
                frame = sim.render(CameraPose.from_angles(float(x), float(y), float(rng.uniform(20.0, 40.0)), yaw, pitch))
                assert frame.seg is not None
                yield TrainingView(frame, car_of, seed, (weather, tod))
        finally:
            sim.close()


def render_dataset(s: TrainSettings, log: TextIO | None = None) -> Dataset:
    """The training frames as network inputs, car masks and per-instance labels."""
    inputs, masks, insts, labels = [], [], [], []
    last_seed = None
    for view in training_views(s):
        if log and last_seed is not None and view.seed != last_seed:
            print(f"data: seed {last_seed} -> {len(inputs)} frames, {len(labels)} car views", file=log, flush=True)
        last_seed = view.seed
        seg = view.frame.seg
        assert seg is not None
        inst = np.full(seg.shape, -1, dtype=np.int16)
        for oid in np.unique(seg):
            car = view.cars.get(int(oid))
            if car is not None:
                inst[seg == oid] = len(labels)
                labels.append(car)
        inputs.append(network_input(view.frame).astype(np.float16))
        masks.append(inst >= 0)
        insts.append(inst)
    if log and last_seed is not None:
        print(f"data: seed {last_seed} -> {len(inputs)} frames, {len(labels)} car views", file=log, flush=True)
    return Dataset(np.stack(inputs), np.stack(masks), np.stack(insts), labels)


def _crops(data: Dataset, rng: np.random.Generator, batch: int, crop: int,
           lookup: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Random crops: inputs, car masks and per-pixel (colour, type) class ids (-1 off cars)."""
    n, _, h, w = data.inputs.shape
    xs, ys, cs = [], [], []
    for _ in range(batch):
        i = int(rng.integers(n))
        m = data.masks[i]
        if m.any() and rng.random() < 0.7:  # mostly around a car: they are 1-3 % of the pixels
            vv, uu = np.nonzero(m)
            j = int(rng.integers(len(vv)))
            cy = int(vv[j]) + int(rng.integers(-crop // 3, crop // 3))
            cx = int(uu[j]) + int(rng.integers(-crop // 3, crop // 3))
        else:
            cy, cx = int(rng.integers(h)), int(rng.integers(w))
        y0, x0 = min(max(cy - crop // 2, 0), h - crop), min(max(cx - crop // 2, 0), w - crop)
        x = data.inputs[i, :, y0:y0 + crop, x0:x0 + crop].astype(np.float32)
        y = m[y0:y0 + crop, x0:x0 + crop].astype(np.float32)
        inst = data.instances[i, y0:y0 + crop, x0:x0 + crop]
        c = np.where(inst[..., None] >= 0, lookup[np.maximum(inst, 0)], -1)
        if rng.random() < 0.5:
            x, y, c = x[:, :, ::-1], y[:, ::-1], c[:, ::-1]
        xs.append(np.ascontiguousarray(x))
        ys.append(np.ascontiguousarray(y))
        cs.append(np.ascontiguousarray(c[::2, ::2]))
    return (torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))[:, None],
            torch.from_numpy(np.stack(cs).astype(np.int64)))


def load_backbone(path: Path, mask_head: str) -> tuple[CarNet, dict[str, Any]]:
    """A network with a new `mask_head` whose shared modules (`tools.carnet.model.SHARED`) come from a
    weights file, frozen (their batch norms stay in eval mode), and that file's state."""
    state = read_weights(path)
    model = CarNet(tuple(state["widths"]), mask_head)  # type: ignore[arg-type]
    shared = {k: v.float() for k, v in state["model"].items() if k.split(".")[0] in SHARED}
    missing, _ = model.load_state_dict(shared, strict=False)
    left = [k for k in missing if k.split(".")[0] in SHARED]
    if left:
        raise ValueError(f"{path}: the backbone lacks {', '.join(left[:4])}")
    for name in SHARED:
        getattr(model, name).requires_grad_(False)
    return model, state


def _frozen_eval(model: CarNet) -> None:
    """Keep frozen modules in eval mode during training, so their batch-norm statistics stay as loaded."""
    for name in SHARED:
        module = getattr(model, name)
        if not any(p.requires_grad for p in module.parameters()):
            module.eval()


def train_network(data: Dataset, s: TrainSettings, log: TextIO | None = None,
                  model: CarNet | None = None) -> tuple[CarNet, list[dict[str, float]]]:
    """Train CarNet's car mask on random crops (BCE + soft Dice, plus the colour/type auxiliary loss when the
    features are trained too); `model` is a network to go on from (`load_backbone`), else a new one.
    Returns the model and the loss history."""
    torch.manual_seed(s.seed)
    rng = np.random.default_rng([s.seed, 0x7EA1])
    model = model if model is not None else CarNet(s.widths, s.mask_head)
    colours, types = PROBE_LABELS["color"], PROBE_LABELS["type"]
    lookup = np.array([[colours.index(c), types.index(t)] for t, c in data.labels], dtype=np.int64).reshape(-1, 2)
    trainable = [p for p in model.parameters() if p.requires_grad]
    features_trained = model.aux.weight.requires_grad
    opt = torch.optim.AdamW(trainable, lr=s.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=s.lr, total_steps=max(s.steps, 1), pct_start=0.1)
    history: list[dict[str, float]] = []
    model.train()
    _frozen_eval(model)
    t0 = time.perf_counter()
    for step in range(s.steps):
        x, y, cls = _crops(data, rng, s.batch, s.crop, lookup)
        logits, feats = model(x)
        bce = F.binary_cross_entropy_with_logits(logits, y, pos_weight=torch.tensor(4.0))
        p = torch.sigmoid(logits)
        dice = 1 - (2 * (p * y).sum() + 1) / (p.sum() + y.sum() + 1)
        if not features_trained:  # a frozen backbone: its features have nothing left to learn
            attr = torch.zeros(())
        else:
            aux = model.aux(feats)[..., : cls.shape[1], : cls.shape[2]]
            if bool((cls[..., 0] >= 0).any()):
                attr = (F.cross_entropy(aux[:, :8], cls[..., 0], ignore_index=-1)
                        + F.cross_entropy(aux[:, 8:], cls[..., 1], ignore_index=-1))
            else:
                attr = aux.sum() * 0.0
        loss = bce + dice + 0.5 * attr
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % 50 == 0 or step == s.steps - 1:
            rec = {"step": step, "loss": loss.item(), "bce": bce.item(), "dice": dice.item(), "attr": attr.item(),
                   "lr": float(sched.get_last_lr()[0]), "elapsed_s": time.perf_counter() - t0}
            history.append(rec)
            if log:
                print(f"train: step {step:5d} loss {rec['loss']:.4f} (bce {rec['bce']:.4f}, dice {rec['dice']:.4f}, "
                      f"colour/type {rec['attr']:.4f}) "
                      f"lr {rec['lr']:.2e} [{rec['elapsed_s']:.0f} s]", file=log, flush=True)
    model.eval()
    return model, history


@torch.no_grad()
def instance_features(model: CarNet, data: Dataset, min_pixels: int = 20) -> tuple[np.ndarray, list[int]]:
    """Mask-pooled features of every labelled car view with enough pixels (the probes' inputs)."""
    feats, which = [], []
    for i in range(len(data.inputs)):
        x = torch.from_numpy(data.inputs[i].astype(np.float32))[None]
        _, f = model(x)
        f = f[0].numpy()
        fh, fw = f.shape[1:]
        inst = data.instances[i][::2, ::2][:fh, :fw]
        full = data.instances[i]
        for lab in np.unique(full[full >= 0]):
            if int((full == lab).sum()) < min_pixels:
                continue
            sel = inst == lab
            if not sel.any():
                continue
            feats.append(f[:, sel].mean(axis=1))
            which.append(int(lab))
    return np.stack(feats).astype(np.float32), which


def fit_probe(x: np.ndarray, y: np.ndarray, n_classes: int, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Multinomial logistic regression (L2) on standardised features: weight, bias, training accuracy."""
    torch.manual_seed(seed)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y.astype(np.int64))
    lin = torch.nn.Linear(x.shape[1], n_classes)
    opt = torch.optim.LBFGS(lin.parameters(), lr=0.5, max_iter=steps, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = F.cross_entropy(lin(xt), yt) + 1e-3 * (lin.weight ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        acc = float((lin(xt).argmax(1) == yt).float().mean())
    return lin.weight.detach().numpy(), lin.bias.detach().numpy(), acc


def train(s: TrainSettings, out: Path, log: TextIO | None = None,
          backbone: tuple[CarNet, dict[str, Any]] | None = None) -> dict[str, Any]:
    """The whole recipe: data, network, probes; writes the weights and `<out>.log.json`. Returns the log.
    `backbone`: `s.backbone` as `load_backbone` read it, if the caller has (else it is read here)."""
    t0 = time.perf_counter()
    if backbone is None and s.backbone is not None:
        backbone = load_backbone(Path(s.backbone), s.mask_head)
    start, base = backbone if backbone is not None else (None, None)
    data = render_dataset(s, log)
    t_data = time.perf_counter() - t0
    model, history = train_network(data, s, log, start)
    t_net = time.perf_counter() - t0 - t_data
    feats, which = instance_features(model, data)
    if base is not None:  # the same features: the backbone's statistics and probes, measured on these views
        mean, std = base["feature_mean"].numpy(), base["feature_std"].numpy()
    else:
        mean, std = feats.mean(axis=0), feats.std(axis=0) + 1e-6
    z = (feats - mean) / std
    probes, probe_acc = {}, {}
    held_out = np.random.default_rng([s.seed, 0x4E1D]).random(len(which)) < 0.2  # validation views
    for name, labels in PROBE_LABELS.items():
        col = 0 if name == "type" else 1
        y = np.array([labels.index(data.labels[i][col]) for i in which])
        if base is not None:
            w, b = base["probes"][name]["weight"].numpy(), base["probes"][name]["bias"].numpy()
            acc = float(((z[~held_out] @ w.T + b).argmax(axis=1) == y[~held_out]).mean())
        else:
            w, b, acc = fit_probe(z[~held_out], y[~held_out], len(labels), s.probe_steps, s.seed)
        logits = z[held_out] @ w.T + b
        val = float((logits.argmax(axis=1) == y[held_out]).mean()) if held_out.any() else float("nan")
        probes[name] = {"labels": list(labels), "weight": torch.from_numpy(w), "bias": torch.from_numpy(b)}
        probe_acc[name] = {"train": acc, "validation": val}
        if log:
            print(f"probe: {name} on {int((~held_out).sum())} car views, training accuracy {acc:.3f}, "
                  f"held-out accuracy {val:.3f} ({int(held_out.sum())} views)", file=log, flush=True)
    meta = {"settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(s).items()},
            "frames": int(len(data.inputs)), "car_views": int(len(which)), "data_s": round(t_data, 1),
            "network_s": round(t_net, 1), "total_s": round(time.perf_counter() - t0, 1),
            "probe_accuracy": probe_acc, "final_loss": history[-1] if history else None}
    if s.backbone is not None:  # its widths, not --widths
        meta["backbone"] = {"file": Path(s.backbone).name, "sha256": file_sha256(Path(s.backbone))}
        meta["settings"]["widths"] = list(model.widths)
    state = {"format": WEIGHTS_FORMAT, "widths": list(model.widths), "mask_head": model.mask_head,
             "model": {k: v.half() if v.is_floating_point() else v for k, v in model.state_dict().items()},
             "feature_mean": torch.from_numpy(mean), "feature_std": torch.from_numpy(std), "probes": probes,
             "meta": meta}
    atomic_write(out, lambda fh: torch.save(state, fh))
    CarNetRuntime(torch.load(out, map_location="cpu", weights_only=True))  # the file must load back
    record = {"meta": meta, "history": history}
    atomic_write_text(out.with_suffix(".log.json"), json.dumps(record, indent=2) + "\n")
    return record


def _seed_range(text: str) -> tuple[int, ...]:
    if ".." in text:
        a, b = text.split("..", 1)
        return tuple(range(int(a), int(b) + 1))
    return tuple(int(v) for v in text.split(","))


def _widths(text: str) -> tuple[int, int, int, int]:
    """Channel widths from "16,24,32,48" (TrainSettings checks there are four, all positive)."""
    try:
        return tuple(int(v) for v in text.split(","))  # type: ignore[return-value]
    except ValueError:
        raise ValueError(f"--widths takes comma-separated integers such as 16,24,32,48, got {text!r}") from None


def add_train_parser(sub: argparse._SubParsersAction) -> None:
    """Add `perception` to `neusis train`."""
    p = sub.add_parser("perception", help="train CarNet and its colour/type probes in the simulator",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    d = TrainSettings()
    p.add_argument("--seeds", default=f"{d.seeds[0]}..{d.seeds[-1]}", help="training seeds, A..B or a,b,c (< 50000)")
    p.add_argument("--frames-per-seed", type=int, default=d.frames_per_seed)
    p.add_argument("--steps", type=int, default=d.steps)
    p.add_argument("--batch", type=int, default=d.batch)
    p.add_argument("--widths", default=",".join(map(str, d.widths)),
                   help="CarNet's channel widths at full, 1/2, 1/4 and 1/8 resolution (four positive integers)")
    p.add_argument("--mask-head", choices=MASK_HEADS, default=d.mask_head,
                   help="full: decode the car mask with the full decoder (the shipped weights); light: a small head "
                        "on the 1/2-resolution features refined at full resolution (half the multiply-adds)")
    p.add_argument("--backbone", metavar="WEIGHTS",
                   help="with --mask-head light: keep this network's encoder, features and probes (frozen; its "
                        "widths, not --widths) and train only the mask head")
    p.add_argument("--out", help=f"weights file to write (default tools/weights/{CARNET_WEIGHTS}; with --backbone "
                                 f"tools/weights/{LIGHTMASK_WEIGHTS})")
    p.set_defaults(func=cmd_train)


def cmd_train(args: argparse.Namespace) -> int:
    try:
        s = TrainSettings(seeds=_seed_range(args.seeds), frames_per_seed=args.frames_per_seed, steps=args.steps,
                          batch=args.batch, widths=_widths(args.widths), mask_head=args.mask_head,
                          backbone=args.backbone)
    except ValueError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else WEIGHTS_DIR / (LIGHTMASK_WEIGHTS if s.backbone else CARNET_WEIGHTS)
    if s.backbone is not None and out.resolve() == Path(s.backbone).resolve():
        print(f"neusis: error: --out {out} would replace the backbone it trains on", file=sys.stderr)
        return 2
    backbone = None
    if s.backbone is not None:
        try:  # before the minutes of rendering training data
            backbone = load_backbone(Path(s.backbone), s.mask_head)
        except (WeightsError, ValueError) as exc:
            print(f"neusis: error: --backbone: {exc}", file=sys.stderr)
            return 2
    record = train(s, out, log=sys.stderr, backbone=backbone)
    m = record["meta"]
    print(f"{out}: {m['frames']} frames, {m['car_views']} car views; data {m['data_s']} s, network "
          f"{m['network_s']} s, total {m['total_s']} s; probe held-out accuracy colour "
          f"{m['probe_accuracy']['color']['validation']:.3f}, type {m['probe_accuracy']['type']['validation']:.3f}")
    return 0
