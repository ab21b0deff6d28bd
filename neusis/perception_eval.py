"""The perception benchmark (`neusis perception eval`): frame-level scores of tool configurations.

Frames are rendered from evaluation seeds along the scripted lawnmower flight of `neusis.flights`
(the mission's own planner stages: every AOI in order, swept with lanes 40 m apart, at the mission
altitude with the default gimbal pitch), one frame every `STEP_M` metres (2 s of flight at 10 m/s). `--frames N` keeps N of those frames per
seed and condition as windows of `--window` consecutive frames spread evenly along the flight (the
tracker is reset at each window). Every configuration sees the same frames.

Per frame and configuration the whole chain runs: find(frame, "car"), then for each detection
segment, classify_object_attributes (the 8 colours), classify_object_types (sedan, suv) and
project_to_3d(mask); then track(frame, detections); its wall time is the chain latency.

Ground truth comes from the segmentation: a car is counted when at least `MIN_GT_PIXELS` of it are
visible; its range is the camera-to-box-centre distance and its visibility the visible pixels over
0.8 x the area of the hull of its projected 3D box (a silhouette does not fill its hull; the hull is
not clipped to the frame, so a car cut by the frame edge counts as partly hidden; clipped to 1).
A detection is a true positive when its 3D point is within `MATCH_RADIUS_M` of a counted car's box
centre (greedy nearest first, one detection per car); a detection matched to a visible car below
the pixel threshold is ignored (neither true nor false positive); the rest are false positives.

The configurations are run presets (`neusis.run_config.PRESETS`) or configuration files (as
`neusis run --config` takes them, e.g. other CarNet weights in `tools.options`): each is evaluated
with its `tool_config()`, under its name. One whose backends, modules, weights or checkpoints are
not available is skipped with a note.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np

from mission import EVALUATION_SEEDS, GeneratorRequest, atomic_write_text, generate_scenario
from mission.camera import project
from mission.frame import CameraPose, Frame
from mission.schema import Scenario
from mission.layout import CarSpec
from mission.track_scoring import nearest_first
from mission.vocabulary import CAR_COLORS, CAR_TYPES
from sim import BuiltinSimulator, GroundTruth, SimConfig
from tools.foundation import CheckpointError, ProbeError
from tools.carnet.errors import WeightsError
from tools.registry import Registry, RegistryError
from tools.toolkit import ToolConfig, Toolkit, ToolResources, calibration_beside
from tools.types import Detection, Mask, Point3D

from .agent import truth_resources
from .arguments import (DEFAULT_CONDITIONS, TIMES_OF_DAY, WEATHERS, choices, conditions_from, names, parse_conditions,
                        parse_seeds, parse_size, positive)
from .flights import FRAME_INTERVAL_S, LANE_SPACING_M, SPEED_MPS, STEP_M, flight_poses, select_frames
from .provenance import collect
from .run_config import PRESETS, ConfigError, RunConfig, load_config

FORMAT = "neusis-perception-eval/1"

MATCH_RADIUS_M = 2.0
MIN_GT_PIXELS = 10
SILHOUETTE_FILL = 0.8
VISIBILITY_SPLIT = 0.3
RANGE_BANDS: tuple[tuple[str, float, float], ...] = (("0-30", 0.0, 30.0), ("30-60", 30.0, 60.0),
                                                      ("60+", 60.0, math.inf))
VISIBILITY_BANDS: tuple[tuple[str, float, float], ...] = (("<30%", 0.0, VISIBILITY_SPLIT),
                                                           (">=30%", VISIBILITY_SPLIT, math.inf))

#: The issue's targets, for the default backends: clear day, car >= 30 % visible, within 60 m.
TARGETS = {"recall": 0.90, "colour_accuracy": 0.95, "type_accuracy": 0.95, "loc_median_m": 1.0,
           "latency_ms": 40.0}
TARGET_CONDITION = "clear/day"
TARGET_MAX_RANGE_M = 60.0

#: The run presets evaluated by default (each with a distinct set of tools).
DEFAULT_CONFIGS = ("neusis", "default-bbox", "default-notrack", "weak-wm", "baseline", "oracle", "foundation")


class EvalError(ValueError):
    """Bad benchmark input (unknown configuration, seed outside the evaluation range...)."""


# ----------------------------------------------------------------------------------------------- ground truth

@dataclass(frozen=True)
class _CarTruth:
    seg_id: int
    spec: CarSpec
    centre: np.ndarray   # box centre (3,)
    corners: np.ndarray  # the 3D box's 8 corners (8 x 3)


def car_truths(env: GroundTruth) -> dict[int, _CarTruth]:
    """Segmentation id -> the car's spec, box centre and 3D box corners, for every car of the world."""
    out = {}
    for o in env.truth_objects():
        if o.car is None:
            continue
        c = o.car
        fp = np.array(c.footprint().exterior.coords)[:4]
        h = c.dimensions[2]
        corners = np.vstack([np.column_stack([fp, np.zeros(4)]), np.column_stack([fp, np.full(4, h)])])
        out[o.seg_id] = _CarTruth(o.seg_id, c, np.array(c.centre, dtype=np.float64), corners)
    return out


@dataclass(frozen=True)
class VisibleCar:
    """A car seen in a frame: its truth, visible pixels, range (m) and visibility fraction."""

    truth: _CarTruth
    pixels: int
    range_m: float
    visibility: float

    @property
    def counted(self) -> bool:
        return self.pixels >= MIN_GT_PIXELS


def hull_area_px(frame: Frame, corners: np.ndarray) -> float:
    """Area (px^2) of the convex hull of the 3D points projected into the image (points behind dropped)."""
    uv, in_front = project(frame.camera, frame.intrinsics, corners, min_depth=0.05)
    uv = uv[in_front]
    if len(uv) < 3:
        return 0.0
    return float(cv2.contourArea(cv2.convexHull(uv.astype(np.float32))))


def visible_cars(frame: Frame, truths: dict[int, _CarTruth]) -> list[VisibleCar]:
    """Every car with at least one visible pixel in the frame's segmentation."""
    if frame.seg is None:
        raise ValueError("ground truth needs Frame.seg (SimConfig(segmentation=True))")
    counts = np.bincount(frame.seg.ravel(), minlength=max(truths, default=0) + 1)
    out = []
    for sid, t in truths.items():
        n = int(counts[sid])
        if n == 0:
            continue
        area = SILHOUETTE_FILL * hull_area_px(frame, t.corners)
        vis = min(1.0, n / area) if area > 0 else 1.0
        out.append(VisibleCar(t, n, float(np.linalg.norm(t.centre - frame.camera.position)), float(vis)))
    return out


def match(points: Sequence[np.ndarray | None], cars: Sequence[VisibleCar],
          radius_m: float = MATCH_RADIUS_M) -> dict[int, int]:
    """Greedy nearest-first matching of detection points to car centres within radius: det index -> car index."""
    return nearest_first(points, [c.truth.centre for c in cars], radius_m)


# ----------------------------------------------------------------------------------------------- the chain

@dataclass
class _Item:
    detection: Detection
    mask: Mask | None
    colour: str | None
    car_type: str | None
    point: np.ndarray | None
    colour_scores: dict[str, float] | None = None
    type_scores: dict[str, float] | None = None


def run_chain(kit: Toolkit, frame: Frame) -> tuple[list[_Item], dict[int, int], float, int]:
    """find -> segment, classify (colour, type), project each detection -> track.

    Returns the items, detection index -> track id, the chain's wall time (ms) and how many
    backend calls raised ValueError (a failed step leaves its field None)."""
    failures = 0
    t0 = time.perf_counter()
    dets = kit.find(frame, "car")
    items = []
    for d in dets:
        try:
            mask = kit.segment(frame, d)
        except ValueError:
            mask, failures = None, failures + 1
        colour_scores: dict[str, float] | None = None
        type_scores: dict[str, float] | None = None
        try:
            colour_scores = dict(kit.classify_object_attributes(frame, d, list(CAR_COLORS)).probs)
            colour = max(colour_scores, key=colour_scores.__getitem__)
        except ValueError:
            colour, failures = None, failures + 1
        try:
            type_scores = dict(kit.classify_object_types(frame, d, list(CAR_TYPES)).probs)
            car_type = max(type_scores, key=type_scores.__getitem__)
        except ValueError:
            car_type, failures = None, failures + 1
        try:
            point: np.ndarray | None = kit.project_to_3d(frame, mask if mask is not None else d).xyz
        except ValueError:
            point, failures = None, failures + 1
        items.append(_Item(d, mask, colour, car_type, point, colour_scores, type_scores))
    tracks = kit.track(frame, dets)
    ms = (time.perf_counter() - t0) * 1000
    index = {id(d): i for i, d in enumerate(dets)}
    track_of = {index[id(t.detection)]: t.id for t in tracks if t.detection is not None and id(t.detection) in index}
    return items, track_of, ms, failures


def _project(kit: Toolkit, frame: Frame, item: _Item, method: str) -> Point3D | None:
    try:
        return kit.project_to_3d(frame, item.mask if item.mask is not None else item.detection, method)
    except ValueError:
        return None


# ----------------------------------------------------------------------------------------------- statistics

@dataclass
class _GTRecord:
    range_m: float
    visibility: float
    tp: bool
    colour: str
    car_type: str
    colour_pred: str | None = None
    type_pred: str | None = None
    err_pointcloud: float | None = None
    err_bbox: float | None = None
    seg_id: int = -1
    colour_scores: dict[str, float] | None = None
    type_scores: dict[str, float] | None = None


@dataclass
class _Stats:
    """What one configuration did under one condition (all seeds)."""

    frames: int = 0
    fp: int = 0
    ignored: int = 0
    failures: int = 0
    id_switches: int = 0
    gt: list[_GTRecord] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)

    def merge(self, other: "_Stats") -> None:
        self.frames += other.frames
        self.fp += other.fp
        self.ignored += other.ignored
        self.failures += other.failures
        self.id_switches += other.id_switches
        self.gt += other.gt
        self.latency_ms += other.latency_ms


def _ratio(a: int, b: int) -> float | None:
    return a / b if b else None


def _quantiles(v: list[float]) -> dict[str, Any]:
    if not v:
        return {"median": None, "p90": None, "n": 0}
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)), "n": len(v)}


def _confusion(pairs: Iterable[tuple[str, str | None]], labels: Sequence[str]) -> dict[str, Any]:
    idx = {lab: i for i, lab in enumerate(labels)}
    m = np.zeros((len(labels), len(labels) + 1), dtype=np.int64)
    for truth, pred in pairs:
        m[idx[truth], idx.get(pred, len(labels)) if pred is not None else len(labels)] += 1
    out: dict[str, Any] = {"labels": list(labels), "rows": "truth", "columns": "prediction",
                           "matrix": m[:, :-1].tolist()}
    if m[:, -1].any():
        out["unclassified"] = m[:, -1].tolist()
    return out


def _summary(s: _Stats) -> dict[str, Any]:
    tp = [g for g in s.gt if g.tp]
    n_gt, n_tp = len(s.gt), len(tp)
    p, r = _ratio(n_tp, n_tp + s.fp), _ratio(n_tp, n_gt)
    f1 = None if p is None or r is None else (2 * p * r / (p + r) if p + r > 0 else 0.0)

    def band(key: Callable[[_GTRecord], float], bands: Sequence[tuple[str, float, float]]) -> dict[str, Any]:
        out = {}
        for name, lo, hi in bands:
            sel = [g for g in s.gt if lo <= key(g) < hi]
            k = sum(g.tp for g in sel)
            out[name] = {"gt": len(sel), "tp": k, "recall": _ratio(k, len(sel))}
        return out

    return {
        "frames": s.frames, "gt": n_gt, "tp": n_tp, "fp": s.fp, "fn": n_gt - n_tp, "ignored_detections": s.ignored,
        "precision": p, "recall": r, "f1": f1,
        "recall_by_range_m": band(lambda g: g.range_m, RANGE_BANDS),
        "recall_by_visibility": band(lambda g: g.visibility, VISIBILITY_BANDS),
        "colour_accuracy": _ratio(sum(g.colour_pred == g.colour for g in tp), n_tp),
        "type_accuracy": _ratio(sum(g.type_pred == g.car_type for g in tp), n_tp),
        "colour_confusion": _confusion(((g.colour, g.colour_pred) for g in tp), CAR_COLORS),
        "type_confusion": _confusion(((g.car_type, g.type_pred) for g in tp), CAR_TYPES),
        "loc_error_m": {"pointcloud": _quantiles([g.err_pointcloud for g in tp if g.err_pointcloud is not None]),
                        "bbox_center": _quantiles([g.err_bbox for g in tp if g.err_bbox is not None])},
        "id_switches": s.id_switches,
        "id_switches_per_100_frames": _ratio(100 * s.id_switches, s.frames),
        "latency_ms": _quantiles(s.latency_ms),
        "backend_failures": s.failures,
    }


def _targets(s: _Stats) -> dict[str, Any]:
    sel = [g for g in s.gt if g.visibility >= VISIBILITY_SPLIT and g.range_m <= TARGET_MAX_RANGE_M]
    tp = [g for g in sel if g.tp]
    loc = [g.err_pointcloud for g in tp if g.err_pointcloud is not None]
    out: dict[str, Any] = {
        "gt": len(sel), "tp": len(tp), "recall": _ratio(len(tp), len(sel)),
        "colour_accuracy": _ratio(sum(g.colour_pred == g.colour for g in tp), len(tp)),
        "type_accuracy": _ratio(sum(g.type_pred == g.car_type for g in tp), len(tp)),
        "loc_median_m": float(np.median(loc)) if loc else None,
        "latency_ms": float(np.median(s.latency_ms)) if s.latency_ms else None,
    }
    met = {}
    for k, goal in TARGETS.items():
        v = out[k]
        met[k] = None if v is None else bool(v < goal if k == "loc_median_m" else
                                             v <= goal if k == "latency_ms" else v >= goal)
    out["met"] = met
    return out


# ----------------------------------------------------------------------------------------------- the benchmark

def _log(stream: TextIO | None, text: str) -> None:
    if stream is not None:
        print(text, file=stream, flush=True)


def run_configs(specs: Sequence[str]) -> dict[str, RunConfig]:
    """Presets or configuration files by their names (EvalError for an unknown or invalid one, or a name twice)."""
    out: dict[str, RunConfig] = {}
    for spec in specs:
        try:
            rc = load_config(spec)
        except ConfigError as exc:
            raise EvalError(str(exc)) from None
        if rc.name in out:
            raise EvalError(f"two configurations are named {rc.name!r}: give each file its own `name`")
        out[rc.name] = rc
    return out


def available_configs(names: Sequence[str], registry: Registry | None = None,
                      checkpoint_dir: Path | None = None) -> tuple[dict[str, ToolConfig], dict[str, str]]:
    """The presets or configuration files whose backends exist and load (by configuration name), and a reason for
    each one skipped."""
    configs = run_configs(names)
    base = registry or Registry.discover()
    ok: dict[str, ToolConfig] = {}
    skipped: dict[str, str] = {}
    for n, rc in configs.items():
        cfg = rc.tool_config()
        try:
            reg = Registry.discover(extra=cfg.modules) if cfg.modules else base
        except RegistryError as exc:
            skipped[n] = str(exc)
            continue
        missing = [f"{t}/{b}" for t, b in cfg.backends.items() if (t, b) not in reg.backends]
        if missing:
            skipped[n] = f"backend(s) not registered: {', '.join(missing)}"
            continue
        try:  # the backends exist, but their weights or checkpoints may not (oracles need a simulator: not built)
            files = {t: b for t, b in cfg.backends.items() if b != "oracle"}
            Toolkit(cfg.model_copy(update={"backends": files}), ToolResources(checkpoint_dir=checkpoint_dir), registry=reg)
        except (WeightsError, CheckpointError, ProbeError) as exc:
            skipped[n] = str(exc)
            continue
        ok[n] = cfg
    return ok, skipped


def evaluate(seeds: Sequence[int], conditions: Sequence[tuple[str, str]], frames: int = 40,
             configs: Sequence[str] | None = None, size: tuple[int, int] = (320, 240), window: int = 10,
             render_threads: int = 2, frame_interval_s: float = FRAME_INTERVAL_S,
             progress: TextIO | None = sys.stderr, checkpoint_dir: Path | None = None) -> dict[str, Any]:
    """Run the benchmark; the results as a JSON-ready dict (see `format_tables`).

    `frames` per seed and condition, in windows of `window` consecutive frames `frame_interval_s`
    seconds of flight (at SPEED_MPS) apart; `configs` names run presets (default DEFAULT_CONFIGS);
    `checkpoint_dir` holds the foundation models' checkpoints."""
    t_start = time.perf_counter()
    names = list(configs) if configs is not None else list(DEFAULT_CONFIGS)
    bad = [s for s in seeds if s not in EVALUATION_SEEDS]
    if bad:
        raise EvalError(f"seed(s) {', '.join(map(str, bad))} are not evaluation seeds "
                        f"({EVALUATION_SEEDS.start}-{EVALUATION_SEEDS.stop - 1})")
    if frames < 1:
        raise EvalError(f"--frames must be at least 1, got {frames}")
    if not (math.isfinite(frame_interval_s) and frame_interval_s > 0):
        raise EvalError(f"--frame-interval must be a positive number of seconds, got {frame_interval_s}")
    step_m = SPEED_MPS * frame_interval_s
    registry = Registry.discover()
    described = run_configs(names)
    chosen, skipped = available_configs(names, registry, checkpoint_dir)
    for n, why in skipped.items():
        _log(progress, f"perception eval: skipping configuration '{n}': {why}")
    if not chosen:
        raise EvalError("no configuration to evaluate (all skipped)")
    sim_config = SimConfig(width=size[0], height=size[1], segmentation=True, render_threads=render_threads)
    pitch = math.radians(sim_config.gimbal_pitch_deg)
    stats: dict[tuple[str, str], _Stats] = {}
    choice: dict[str, dict[str, str]] = {}
    n_frames = 0
    for seed in seeds:
        for weather, tod in conditions:
            cond = f"{weather}/{tod}"
            t0 = time.perf_counter()
            scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))  # type: ignore[arg-type]
            poses = flight_poses(scenario, step_m, pitch)
            windows = select_frames(len(poses), frames, window)
            local, kits_choice, n_cars = _evaluate_flight(scenario, poses, windows, chosen, registry, sim_config,
                                                          checkpoint_dir)
            for n, s in local.items():
                stats.setdefault((n, cond), _Stats()).merge(s)
                choice.setdefault(n, kits_choice[n])
            n_frames += sum(map(len, windows))
            _log(progress, f"perception eval: seed {seed} {cond}: {sum(map(len, windows))} of {len(poses)} "
                           f"flight frames, {n_cars} cars [{time.perf_counter() - t0:.1f} s]")
    cond_names = [f"{w}/{t}" for w, t in conditions]
    results: dict[str, dict[str, Any]] = {}
    targets: dict[str, Any] = {}
    for n in chosen:
        results[n] = {}
        total = _Stats()
        for c in cond_names:
            s = stats.get((n, c), _Stats())
            results[n][c] = _summary(s)
            total.merge(s)
        if len(cond_names) > 1:
            results[n]["all"] = _summary(total)
        if TARGET_CONDITION in cond_names:
            targets[n] = _targets(stats.get((n, TARGET_CONDITION), _Stats()))
    return {
        "format": FORMAT,
        "settings": {
            "seeds": list(seeds), "conditions": cond_names, "frames_per_seed_and_condition": frames,
            "window_frames": window, "size": f"{size[0]}x{size[1]}", "step_m": step_m, "speed_mps": SPEED_MPS,
            "frame_interval_s": frame_interval_s,
            "lane_spacing_m": LANE_SPACING_M, "gimbal_pitch_deg": sim_config.gimbal_pitch_deg,
            "match_radius_m": MATCH_RADIUS_M, "min_gt_pixels": MIN_GT_PIXELS, "silhouette_fill": SILHOUETTE_FILL,
            "range_bands_m": [b[0] for b in RANGE_BANDS], "visibility_split": VISIBILITY_SPLIT,
            "colours": list(CAR_COLORS), "types": list(CAR_TYPES), "frames_rendered": n_frames,
        },
        "configs": {n: {"description": described[n].description, "backends": choice.get(n, {}),
                        "options": chosen[n].options} for n in chosen},
        "skipped": skipped,
        "results": results,
        "targets": {"condition": TARGET_CONDITION, "min_visibility": VISIBILITY_SPLIT,
                    "max_range_m": TARGET_MAX_RANGE_M, "goals": dict(TARGETS), "by_config": targets},
        "runtime_s": round(time.perf_counter() - t_start, 2),
    }


def _evaluate_flight(scenario: Scenario, poses: Sequence[CameraPose], windows: Sequence[Sequence[int]],
                     chosen: dict[str, ToolConfig], registry: Registry, sim_config: SimConfig,
                     checkpoint_dir: Path | None,
                     localise: bool = True) -> tuple[dict[str, _Stats], dict[str, dict[str, str]], int]:
    """Every configuration on the same frames of one scenario's flight: their statistics, the backends each
    picked, and the number of cars in the world."""
    sim = BuiltinSimulator(sim_config)
    try:
        sim.reset(scenario)
        resources = dataclasses.replace(truth_resources(sim), checkpoint_dir=checkpoint_dir)
        truths = car_truths(sim)
        kits = {}
        for n, cfg in chosen.items():
            reg = Registry.discover(extra=cfg.modules) if cfg.modules else registry
            # each configuration gets its own shared store: no network output reused across them
            kits[n] = Toolkit(cfg, dataclasses.replace(resources, shared={}), reg)
        local = {n: _Stats() for n in kits}
        for win in windows:
            last_track: dict[str, dict[int, int]] = {n: {} for n in kits}
            for kit in kits.values():
                kit.reset()
            for pi in win:
                frame = sim.render(poses[pi])
                cars = visible_cars(frame, truths)
                for n, kit in kits.items():
                    _score_frame(kit, frame, cars, local[n], last_track[n], localise)
    finally:
        sim.close()
    return local, {n: dict(sorted(k.choice.items())) for n, k in kits.items()}, len(truths)


def _score_frame(kit: Toolkit, frame: Frame, cars: list[VisibleCar], s: _Stats,
                 last_track: dict[int, int], localise: bool = True) -> None:
    items, track_of, ms, failures = run_chain(kit, frame)
    s.frames += 1
    s.latency_ms.append(ms)
    s.failures += failures
    matched = match([it.point for it in items], cars)
    car_to_det = {j: i for i, j in matched.items()}
    for i, it in enumerate(items):
        if i not in matched:
            s.fp += 1
        elif not cars[matched[i]].counted:
            s.ignored += 1
    for j, c in enumerate(cars):
        if not c.counted:
            continue
        rec = _GTRecord(c.range_m, c.visibility, j in car_to_det, c.truth.spec.color, c.truth.spec.type,
                        seg_id=c.truth.seg_id)
        if rec.tp:
            i = car_to_det[j]
            it = items[i]
            rec.colour_pred, rec.type_pred = it.colour, it.car_type
            rec.colour_scores, rec.type_scores = it.colour_scores, it.type_scores
            for method in (("pointcloud", "bbox_center") if localise else ()):
                p = _project(kit, frame, it, method)
                err = float(np.linalg.norm(p.xyz - c.truth.centre)) if p is not None else None
                if method == "pointcloud":
                    rec.err_pointcloud = err
                else:
                    rec.err_bbox = err
            tid = track_of.get(i)
            if tid is not None:
                prev = last_track.get(c.truth.seg_id)
                if prev is not None and prev != tid:
                    s.id_switches += 1
                last_track[c.truth.seg_id] = tid
        s.gt.append(rec)


# ----------------------------------------------------------------------------------------------- reports

def _f(v: Any, digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _band(b: dict[str, Any]) -> str:
    return f"{_f(b['recall'])} ({b['gt']})"


def _table(header: list[str], rows: list[list[str]]) -> list[list[str]]:
    return [header] + rows


def _tables(res: dict[str, Any]) -> list[tuple[str, list[list[str]]]]:
    det, attr = [], []
    for n, by_cond in res["results"].items():
        for c, m in by_cond.items():
            rr, rv = m["recall_by_range_m"], m["recall_by_visibility"]
            det.append([n, c, str(m["frames"]), str(m["gt"]), str(m["tp"]), str(m["fp"]), _f(m["precision"]),
                        _f(m["recall"]), _f(m["f1"])] + [_band(rr[b[0]]) for b in RANGE_BANDS]
                       + [_band(rv[b[0]]) for b in VISIBILITY_BANDS])
            loc = m["loc_error_m"]
            attr.append([n, c, _f(m["colour_accuracy"]), _f(m["type_accuracy"]),
                         _f(loc["pointcloud"]["median"]), _f(loc["pointcloud"]["p90"]),
                         _f(loc["bbox_center"]["median"]), _f(loc["bbox_center"]["p90"]),
                         _f(m["id_switches_per_100_frames"], 1), _f(m["latency_ms"]["median"], 1)])
    out = [
        ("Detection (3D match within 2 m): precision, recall, F1; recall (GT count) by range band and visibility",
         _table(["config", "condition", "frames", "GT", "TP", "FP", "P", "R", "F1"]
                + [f"R {b[0]} m" for b in RANGE_BANDS] + [f"R vis{b[0]}" for b in VISIBILITY_BANDS], det)),
        ("Attributes on TPs, 3D localisation error of the same TPs (m), ID switches, chain latency",
         _table(["config", "condition", "colour acc", "type acc", "pc med", "pc p90", "bbox med", "bbox p90",
                 "IDsw/100f", "latency ms"], attr)),
    ]
    t = res["targets"]
    if t["by_config"]:
        g = t["goals"]
        rows = []
        for n, m in t["by_config"].items():
            def cell(k: str, digits: int = 2) -> str:
                ok = m["met"][k]
                return _f(m[k], digits) + ("" if ok is None else (" ok" if ok else " MISS"))
            rows.append([n, str(m["gt"]), cell("recall"), cell("colour_accuracy"), cell("type_accuracy"),
                         cell("loc_median_m"), cell("latency_ms", 1)])
        out.append((f"targets ({t['condition']}, visibility >= {t['min_visibility']:.0%}, range <= "
                    f"{t['max_range_m']:g} m; goals: recall >= {g['recall']}, colour/type acc >= "
                    f"{g['colour_accuracy']}, median loc (pointcloud) < {g['loc_median_m']} m, "
                    f"latency <= {g['latency_ms']:g} ms)",
                    _table(["config", "GT", "recall", "colour acc", "type acc", "loc med m", "latency ms"], rows)))
    return out


def format_tables(res: dict[str, Any]) -> str:
    """The results as aligned text tables."""
    s = res["settings"]
    lines = [f"perception eval: seeds {','.join(map(str, s['seeds']))}; {s['frames_per_seed_and_condition']} "
             f"frames per seed and condition at {s['size']}, one every {s['step_m']:g} m of flight "
             f"({s['frames_rendered']} rendered); conditions {', '.join(s['conditions'])}; "
             f"runtime {res['runtime_s']:.1f} s"]
    for n, why in res["skipped"].items():
        lines.append(f"skipped {n}: {why}")
    for title, rows in _tables(res):
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines += ["", title]
        for k, r in enumerate(rows):
            lines.append("  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n"


def format_markdown(res: dict[str, Any]) -> str:
    """The results as a Markdown report."""
    s = res["settings"]
    lines = ["# Perception benchmark", "", collect().markdown(),
             f"Seeds {', '.join(map(str, s['seeds']))}; conditions {', '.join(s['conditions'])}; "
             f"{s['frames_per_seed_and_condition']} frames per seed and condition at {s['size']} "
             f"({s['frames_rendered']} frames rendered), one every {s['step_m']:g} m along the flight; "
             f"runtime {res['runtime_s']:.1f} s.", "", "Configurations:", ""]
    for n, c in res["configs"].items():
        backends = ", ".join(f"{k}={v}" for k, v in c["backends"].items())
        lines.append(f"- `{n}`: {c['description']} ({backends})")
    for n, why in res["skipped"].items():
        lines.append(f"- `{n}`: skipped ({why})")
    for title, rows in _tables(res):
        lines += ["", f"## {title}", "", "| " + " | ".join(rows[0]) + " |",
                  "|" + "|".join("---" if i < 2 else "---:" for i in range(len(rows[0]))) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    lines += ["", "Confusion matrices (rows truth, columns prediction) are in results.json."]
    return "\n".join(lines) + "\n"


def write_results(res: dict[str, Any], out: Path) -> list[Path]:
    """Write results.json and results.md into `out`."""
    paths = [out / "results.json", out / "results.md"]
    atomic_write_text(paths[0], json.dumps(res, indent=1) + "\n")
    atomic_write_text(paths[1], format_markdown(res))
    return paths


# ----------------------------------------------------------------------------------------------- command line

def add_eval_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `eval` subcommand (for `neusis perception eval`); its func returns the exit code."""
    p = subparsers.add_parser(
        "eval", help="frame-level benchmark of perception tool configurations",
        description="Render frames from evaluation seeds along a flight (mission altitude, default gimbal, start -> "
                    "each AOI centre -> lawnmower sweep, a frame every 20 m), run find/segment/classify/project/"
                    "track of each configuration on the same frames and score them against the segmentation: "
                    "precision/recall/F1 (3D match within 2 m) by condition, range and visibility; colour and "
                    "type accuracy with confusion matrices; localisation error (point cloud vs bbox centre); "
                    "ID switches per 100 frames; median chain latency. Prints tables; --out writes "
                    "results.json and results.md.")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("50000..50003"),
                   help="evaluation seeds: A..B (inclusive) and/or a comma list (default 50000..50003)")
    p.add_argument("--weather", type=choices(WEATHERS), default=None,
                   help=f"comma list of {', '.join(WEATHERS)} (crossed with --time-of-day)")
    p.add_argument("--time-of-day", type=choices(TIMES_OF_DAY), default=None,
                   help=f"comma list of {', '.join(TIMES_OF_DAY)} (crossed with --weather)")
    p.add_argument("--conditions", type=parse_conditions, default=None,
                   help="explicit WEATHER/TIME list, e.g. clear/day,fog/day,clear/night (overrides --weather "
                        "and --time-of-day; default without any of the three: "
                        + ",".join(f"{w}/{t}" for w, t in DEFAULT_CONDITIONS) + ")")
    p.add_argument("--frames", type=positive, default=40, help="frames per seed and condition (default 40)")
    p.add_argument("--window", type=positive, default=10,
                   help="consecutive frames per window; the tracker restarts at each window (default 10)")
    p.add_argument("--configs", type=names, default=None,
                   help=f"comma list of run presets or configuration files (default {', '.join(DEFAULT_CONFIGS)}; "
                        f"presets: {', '.join(PRESETS)})")
    p.add_argument("--size", type=parse_size, default=(320, 240), help="frame size WIDTHxHEIGHT (default 320x240)")
    p.add_argument("--frame-interval", type=float, default=FRAME_INTERVAL_S, metavar="SECONDS",
                   help=f"seconds of flight at {SPEED_MPS:g} m/s between frames (default {FRAME_INTERVAL_S:g}: "
                        f"every {STEP_M:g} m)")
    p.add_argument("--render-threads", type=positive, default=2, help="renderer threads (default 2)")
    p.add_argument("--checkpoint-dir", type=Path, default=None,
                   help="directory with the foundation models' checkpoints (owlvit/, sam/, clip/) for the "
                        "'foundation' configuration")
    p.add_argument("--out", default=None, help="directory for results.json and results.md")
    p.set_defaults(func=cmd_eval)
    return p


def cmd_eval(args: argparse.Namespace) -> int:
    """Run the benchmark from parsed arguments; 0 on success, 2 on bad input."""
    try:
        res = evaluate(args.seeds, conditions_from(args), frames=args.frames, configs=args.configs,
                       size=args.size, window=args.window, render_threads=args.render_threads,
                       frame_interval_s=args.frame_interval, progress=sys.stderr,
                       checkpoint_dir=args.checkpoint_dir)
    except EvalError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(format_tables(res))
    if args.out:
        paths = write_results(res, Path(args.out))
        print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


# ----------------------------------------------------------------------------------------------- calibration fit

CONFUSION_FORMAT = "neusis-confusion/1"
#: The fit's frame cadence: the mission's camera (2 Hz at 10 m/s), so repeated looks are as correlated as in a run.
FIT_FRAME_INTERVAL_S = 0.5


def fit_confusion(seeds: Sequence[int], conditions: Sequence[tuple[str, str]], frames: int = 20, window: int = 20,
                  config: str = "neusis", size: tuple[int, int] = (320, 240),
                  frame_interval_s: float = FIT_FRAME_INTERVAL_S, pseudo: float = 1.0, strength: float = 20.0,
                  render_threads: int = 2, progress: TextIO | None = sys.stderr,
                  command: str | None = None) -> dict[str, Any]:
    """Measure a configuration's colour and type classifiers on TRAINING seeds: a `neusis-confusion/1` document.

    The chain of `evaluate` runs on `frames` frames per seed and condition, in windows of `window`
    consecutive frames `frame_interval_s` apart (default the mission camera's 0.5 s); every detection
    matched to a counted car gives one (truth, top label) count per attribute, under its condition,
    and one look of that car (seed, condition, car) for the correlation rho. Matrices and rho are
    fitted by `worldmodel.calibration` (smoothing toward the pooled matrix: `pseudo` Laplace counts
    on it, `strength` pseudo-looks per row of a condition)."""
    from mission import TRAINING_SEEDS
    from mission.io import file_sha256
    from worldmodel.calibration import LABELS, TOOLS, fit_rho, icc, smoothed_matrices

    t_start = time.perf_counter()
    bad = [x for x in seeds if x not in TRAINING_SEEDS]
    if bad:
        raise EvalError(f"seed(s) {', '.join(map(str, bad))} are not training seeds "
                        f"({TRAINING_SEEDS.start}-{TRAINING_SEEDS.stop - 1}): the calibration must not see "
                        f"evaluation scenes")
    if frames < 1 or window < 1:
        raise EvalError("--frames and --window must be at least 1")
    if not (math.isfinite(frame_interval_s) and frame_interval_s > 0):
        raise EvalError(f"--frame-interval must be a positive number of seconds, got {frame_interval_s}")
    registry = Registry.discover()
    preset = next(iter(run_configs([config]).values()))
    chosen, skipped = available_configs([config], registry)
    if not chosen:
        raise EvalError(f"configuration {config!r} cannot run: {skipped.get(preset.name)}")
    cfg = chosen[preset.name]
    sim_config = SimConfig(width=size[0], height=size[1], segmentation=True, render_threads=render_threads)
    pitch = math.radians(sim_config.gimbal_pitch_deg)
    cond_names = [f"{w}/{t}" for w, t in conditions]
    records: dict[str, list[tuple[int, _GTRecord]]] = {c: [] for c in cond_names}
    n_frames = 0
    for seed in seeds:
        for (weather, tod), cond in zip(conditions, cond_names):
            t0 = time.perf_counter()
            scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))  # type: ignore[arg-type]
            poses = flight_poses(scenario, SPEED_MPS * frame_interval_s, pitch)
            windows = select_frames(len(poses), frames, window)
            local, _, _ = _evaluate_flight(scenario, poses, windows, chosen, registry, sim_config, None, localise=False)
            recs = [g for g in local[preset.name].gt if g.tp]
            records[cond] += [(seed, g) for g in recs]
            n_frames += sum(map(len, windows))
            _log(progress, f"fit-confusion: seed {seed} {cond}: {sum(map(len, windows))} frames, {len(recs)} "
                           f"looks [{time.perf_counter() - t0:.1f} s]")
    attributes: dict[str, Any] = {}
    for attr, truth_of, pred_of, scores_of in (
            ("colour", lambda g: g.colour, lambda g: g.colour_pred, lambda g: g.colour_scores),
            ("type", lambda g: g.car_type, lambda g: g.type_pred, lambda g: g.type_scores)):
        labels = LABELS[attr]
        idx = {lab: i for i, lab in enumerate(labels)}
        counts = {}
        for c in cond_names:
            m = np.zeros((len(labels), len(labels)), dtype=np.int64)
            for _, g in records[c]:
                if pred_of(g) in idx:
                    m[idx[truth_of(g)], idx[pred_of(g)]] += 1
            counts[c] = m
        pooled, mats = smoothed_matrices(counts, pseudo, strength)
        clusters: dict[tuple[int, str, int], list[_GTRecord]] = {}
        for c in cond_names:
            for seed, g in records[c]:
                if scores_of(g) is not None:
                    clusters.setdefault((seed, c, g.seg_id), []).append(g)
        fit_clusters = []
        for (_, c, _), gs in clusters.items():
            rows = []
            for g in gs:
                sc = scores_of(g)
                v = np.array([float(sc.get(lab, 0.0)) for lab in labels])
                v = v / v.sum() if v.sum() > 0 else np.full(len(labels), 1 / len(labels))
                rows.append(np.log(np.maximum(mats[c] @ v, 1e-12)))
            fit_clusters.append((idx[truth_of(gs[0])], np.array(rows)))
        rho, grid, curve = fit_rho(fit_clusters)
        rho_icc = icc([[float(pred_of(g) != truth_of(g)) for g in gs] for gs in clusters.values()])
        sizes = [len(gs) for gs in clusters.values()]
        total = sum(counts.values())
        attributes[attr] = {
            "labels": list(labels), "tool": TOOLS[attr], "rows": "truth", "columns": "prediction",
            "rho": rho, "rho_icc": rho_icc, "rho_grid": grid, "rho_log_lik": [round(v, 3) for v in curve],
            "objects": len(clusters), "looks_per_object": {"mean": float(np.mean(sizes)) if sizes else None,
                                                           "max": max(sizes, default=0)},
            "pooled": {"n": int(total.sum()), "accuracy": float(np.trace(total) / max(total.sum(), 1)),
                       "counts": total.tolist(), "matrix": np.round(pooled, 6).tolist()},
            "conditions": {c: {"n": int(counts[c].sum()),
                               "accuracy": float(np.trace(counts[c]) / counts[c].sum()) if counts[c].sum() else None,
                               "objects": sum(1 for k in clusters if k[1] == c),
                               "counts": counts[c].tolist(), "matrix": np.round(mats[c], 6).tolist()}
                           for c in cond_names},
        }
        for d in [attributes[attr]["pooled"], *attributes[attr]["conditions"].values()]:  # rows sum to 1 again
            m = np.array(d["matrix"])
            d["matrix"] = (m / m.sum(axis=1, keepdims=True)).tolist()
    backends = dict(cfg.backends)
    weights = None
    try:
        wpath = preset.classifier_weights()
    except ConfigError as exc:
        raise EvalError(str(exc)) from None
    if wpath is not None and wpath.is_file():
        weights = {"file": wpath.name, "sha256": file_sha256(wpath)}
    return {
        "format": CONFUSION_FORMAT,
        "perception": preset.perception,
        "config": config,
        "backends": {t: backends[t] for t in ("find", "segment", "classify_object_attributes",
                                              "classify_object_types") if t in backends},
        "weights": weights,
        "command": command,
        "seeds": list(seeds),
        "conditions": cond_names,
        "frames_per_seed_and_condition": frames, "window_frames": window, "frame_interval_s": frame_interval_s,
        "size": f"{size[0]}x{size[1]}", "frames_rendered": n_frames,
        "match": {"radius_m": MATCH_RADIUS_M, "min_gt_pixels": MIN_GT_PIXELS},
        "smoothing": {"pseudo": pseudo, "strength": strength,
                      "rule": "P[c] = (N_all[c] + pseudo) / (|N_all[c]| + pseudo L); "
                              "C_cond[c] = (N_cond[c] + strength P[c]) / (|N_cond[c]| + strength)"},
        "attributes": attributes,
        "rho_fit": "argmax over the grid of sum over cars of log P(true label | its looks), tempered posterior "
                   "with n_eff = n / (1 + (n - 1) rho); rho_icc: ANOVA intra-class correlation of errors",
        "runtime_s": round(time.perf_counter() - t_start, 1),
    }


def format_confusion_summary(doc: dict[str, Any]) -> str:
    """A few lines on a calibration document: looks, accuracy and rho per attribute and condition."""
    lines = [f"calibration of {doc['config']} (perception {doc['perception']}): seeds {doc['seeds'][0]}.."
             f"{doc['seeds'][-1]} ({len(doc['seeds'])}), {doc['frames_rendered']} frames, {doc['runtime_s']} s"]
    for a, d in doc["attributes"].items():
        icc_txt = "-" if d["rho_icc"] is None else f"{d['rho_icc']:.3f}"
        lines.append(f"{a}: rho {d['rho']:.2f} (ICC of errors {icc_txt}), {d['objects']} cars, "
                     f"{d['pooled']['n']} looks, accuracy {d['pooled']['accuracy']:.3f}")
        for c, v in d["conditions"].items():
            acc = "-" if v["accuracy"] is None else f"{v['accuracy']:.3f}"
            lines.append(f"  {c:12} {v['n']:6d} looks  {v['objects']:4d} cars  accuracy {acc}")
    return "\n".join(lines) + "\n"


def add_fit_confusion_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `fit-confusion` subcommand (for `neusis perception fit-confusion`)."""
    p = subparsers.add_parser(
        "fit-confusion", help="measure a perception's colour/type confusion per condition on training seeds",
        description="Run a configuration's chain (default the neusis preset: CarNet) on frames of TRAINING seeds "
                    "under every weather x time-of-day condition, count (truth, top label) of colour and type for "
                    "every detection matched to a car, smooth each condition's matrix toward the pooled one, fit "
                    "the correlation rho of repeated looks at one car, and write a neusis-confusion/1 file (the "
                    "world model's measured calibration, worldmodel.calibration).")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1000..1003"),
                   help="training seeds, A..B and/or a comma list (default 1000..1003, disjoint from CarNet's "
                        "training scenes 0..63)")
    p.add_argument("--conditions", type=parse_conditions, default=None,
                   help="WEATHER/TIME list (default every weather x every time of day)")
    p.add_argument("--frames", type=positive, default=20, help="frames per seed and condition (default 20)")
    p.add_argument("--window", type=positive, default=20, help="consecutive frames per window (default 20)")
    p.add_argument("--config", default="neusis", help="run preset or configuration file whose perception is "
                                                      "measured (default neusis)")
    p.add_argument("--frame-interval", type=float, default=FIT_FRAME_INTERVAL_S, metavar="SECONDS",
                   help=f"seconds between frames (default {FIT_FRAME_INTERVAL_S:g}, the mission camera)")
    p.add_argument("--size", type=parse_size, default=(320, 240), help="frame size WIDTHxHEIGHT (default 320x240)")
    p.add_argument("--pseudo", type=float, default=1.0, help="Laplace counts on the pooled matrix (default 1)")
    p.add_argument("--strength", type=float, default=20.0,
                   help="pseudo-looks per row pulling a condition toward the pooled matrix (default 20)")
    p.add_argument("--render-threads", type=positive, default=2, help="renderer threads (default 2)")
    p.add_argument("--out", type=Path, default=None,
                   help="the file to write (default: beside the CarNet weights the configuration's classifiers "
                        "load, NAME.confusion.json, where runs look for it: tools/weights/carnet.confusion.json "
                        "for the neusis preset)")
    p.set_defaults(func=cmd_fit_confusion)
    return p


def cmd_fit_confusion(args: argparse.Namespace) -> int:
    """Fit and write a calibration file; 0 on success, 2 on bad input."""
    conds = list(args.conditions) if args.conditions else [(w, t) for w in WEATHERS for t in TIMES_OF_DAY]
    seeds = list(args.seeds)
    seed_txt = (f"{seeds[0]}..{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
                else ",".join(map(str, seeds)))
    if args.out is None:
        try:
            weights = next(iter(run_configs([args.config]).values())).classifier_weights()
        except (EvalError, ConfigError) as exc:
            print(f"neusis: error: {exc}", file=sys.stderr)
            return 2
        if weights is None:
            print(f"neusis: error: configuration {args.config!r} classifies with no CarNet weights: say where the "
                  "calibration goes with --out", file=sys.stderr)
            return 2
        args.out = calibration_beside(weights)
    command = (f"neusis perception fit-confusion --seeds {seed_txt} --frames {args.frames} --window {args.window} "
               f"--config {args.config} --frame-interval {args.frame_interval:g} --size {args.size[0]}x{args.size[1]} "
               f"--pseudo {args.pseudo:g} --strength {args.strength:g}"
               + ("" if not args.conditions else " --conditions " + ",".join(f"{w}/{t}" for w, t in conds))
               + f" --out {args.out}")
    try:
        doc = fit_confusion(seeds, conds, frames=args.frames, window=args.window, config=args.config,
                            size=args.size, frame_interval_s=args.frame_interval, pseudo=args.pseudo,
                            strength=args.strength, render_threads=args.render_threads, progress=sys.stderr,
                            command=command)
    except EvalError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    atomic_write_text(Path(args.out), json.dumps(doc, indent=1) + "\n")
    sys.stdout.write(format_confusion_summary(doc))
    print(f"wrote {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point: `python -m neusis.perception_eval [options]`."""
    parser = argparse.ArgumentParser(prog="neusis perception")
    add_eval_parser(parser.add_subparsers(dest="action", required=True))
    args = parser.parse_args(["eval", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
