"""`neusis train clip-probe`: linear probes for colour and type on a CLIP checkpoint's crop embeddings.

Data: the same training frames as `neusis train perception` (training seeds, six conditions); one
crop per car with enough visible pixels, cut from the segmentation's box the way the CLIP backends
cut a detection. Writes `color.npz` and `type.npz` (`tools.foundation.LinearProbe`) into `--out`;
point the backends' `probe` option at them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mission.io import atomic_write_text
from mission.vocabulary import CAR_COLORS, CAR_TYPES
from tools.backends.clip import ClipOptions, crop
from tools.foundation import CheckpointError, fit_linear_probe
from tools.foundation.checkpoint import TRANSFORMERS_FILES, resolve_checkpoint
from tools.foundation.encoders import HFClipEncoder, ImageTextEncoder, OpenClipEncoder
from tools.toolkit import ToolResources
from tools.types import Detection, Mask

from .perception_train import TrainSettings, _seed_range, training_views

ENCODERS = ("clip", "openclip")


def load_encoder(kind: str, checkpoint: Path) -> ImageTextEncoder:
    """The image-text encoder of a checkpoint directory, as the `clip` or `openclip` backend loads it."""
    from tools.backends.clip import OPENCLIP_FILES

    if kind == "clip":
        return HFClipEncoder(resolve_checkpoint("train clip-probe", str(checkpoint), ToolResources(), "clip",
                                                TRANSFORMERS_FILES, "a transformers CLIP checkpoint"))
    if kind == "openclip":
        return OpenClipEncoder(resolve_checkpoint("train clip-probe", str(checkpoint), ToolResources(), "openclip",
                                                  OPENCLIP_FILES, "an open_clip checkpoint folder"))
    raise ValueError(f"unknown encoder {kind!r}; known: {', '.join(ENCODERS)}")


def crop_dataset(encoder: ImageTextEncoder, s: TrainSettings, min_pixels: int = 150, batch: int = 32,
                 log: TextIO | None = None) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """Embeddings of every labelled car crop in the training frames, and their (type, colour)."""
    margin = ClipOptions().margin
    feats: list[np.ndarray] = []
    labels: list[tuple[str, str]] = []
    pending: list[np.ndarray] = []
    for view in training_views(s):
        seg = view.frame.seg
        assert seg is not None
        ids, counts = np.unique(seg, return_counts=True)
        for oid, n in zip(ids.tolist(), counts.tolist()):
            if oid not in view.cars or n < min_pixels:
                continue
            box = Mask(seg == oid).box
            assert box is not None
            pending.append(crop(view.frame, Detection(box, 1.0, "car"), margin))
            labels.append(view.cars[oid])
            if len(pending) >= batch:
                feats.append(encoder.encode_images(pending))
                pending = []
    if pending:
        feats.append(encoder.encode_images(pending))
    if log:
        print(f"clip-probe: {len(labels)} car crops from {len(s.seeds)} seeds", file=log, flush=True)
    if not labels:
        raise ValueError("no car crops with enough pixels in the training frames (more seeds or frames?)")
    return np.concatenate(feats).astype(np.float32), labels


def train_probes(kind: str, checkpoint: Path, out: Path, s: TrainSettings, log: TextIO | None = None) -> dict[str, Any]:
    """Fit and write `color.npz` and `type.npz` (20% of crops held out); returns the training log."""
    t0 = time.perf_counter()
    encoder = load_encoder(kind, checkpoint)
    x, labels = crop_dataset(encoder, s, log=log)
    held_out = np.random.default_rng([s.seed, 0x4E1D]).random(len(labels)) < 0.2
    record: dict[str, Any] = {"encoder": encoder.name, "seeds": [s.seeds[0], s.seeds[-1]], "crops": len(labels)}
    out.mkdir(parents=True, exist_ok=True)
    for name, col, classes in (("type", 0, CAR_TYPES), ("color", 1, CAR_COLORS)):
        y = [lab[col] for lab in labels]
        train_y = [v for v, h in zip(y, held_out) if not h]
        probe, acc = fit_linear_probe(x[~held_out], train_y, classes=tuple(classes), seed=s.seed,
                                      meta={"encoder": encoder.name, "attribute": name})
        pred = [probe.labels[i] for i in probe.logits(x[held_out]).argmax(axis=1)] if held_out.any() else []
        val = float(np.mean([p == t for p, t in zip(pred, (v for v, h in zip(y, held_out) if h))])) if pred else None
        probe.save(out / f"{name}.npz")
        record[name] = {"train_accuracy": acc, "held_out_accuracy": val, "held_out": int(held_out.sum())}
        if log:
            print(f"clip-probe: {name}: training accuracy {acc:.3f}, held-out "
                  f"{'-' if val is None else f'{val:.3f}'} ({int(held_out.sum())} crops)", file=log, flush=True)
    record["total_s"] = round(time.perf_counter() - t0, 1)
    atomic_write_text(out / "probes.log.json", json.dumps(record, indent=2) + "\n")
    return record


def add_probe_parser(sub: argparse._SubParsersAction) -> None:
    """Add `clip-probe` to `neusis train`."""
    p = sub.add_parser("clip-probe", help="fit colour/type linear probes on a CLIP checkpoint's embeddings",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--encoder", choices=ENCODERS, default="clip", help="transformers CLIP or open_clip (default clip)")
    p.add_argument("--checkpoint", required=True, type=Path, help="the CLIP checkpoint directory")
    p.add_argument("--seeds", default="0..15", help="training seeds, A..B or a,b,c (< 50000; default 0..15)")
    p.add_argument("--frames-per-seed", type=int, default=10)
    p.add_argument("--out", required=True, type=Path, help="directory for color.npz, type.npz, probes.log.json")
    p.set_defaults(func=cmd_probe)


def cmd_probe(args: argparse.Namespace) -> int:
    try:
        s = TrainSettings(seeds=_seed_range(args.seeds), frames_per_seed=args.frames_per_seed)
        record = train_probes(args.encoder, args.checkpoint, args.out, s, log=sys.stderr)
    except (ValueError, CheckpointError, ImportError) as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out}: color.npz, type.npz from {record['crops']} crops in {record['total_s']} s; held-out "
          f"accuracy colour {record['color']['held_out_accuracy']}, type {record['type']['held_out_accuracy']}")
    return 0
