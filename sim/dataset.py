"""Recorded flights on disk: a header, one JSON line per frame, and each frame's images (PNG + NPZ).

A dataset is a folder:
    dataset.json     format, source environment, scenario, camera, the UAV's pose at the start, the
                     world's truth objects when the source had them
    prior_maps.npz   the world model's prior maps (BEV classes, occupancy voxels)
    frames.jsonl     one line per frame: index, time, UAV pose, camera pose, KOZ events, collisions and idleness
                     of the step that led to it, and its two files
    frames/NNNNNN.png  RGB (lossless)       frames/NNNNNN.npz  depth (float32) and seg (int32), compressed
    end.json         written when the recording ended: status and frame count (absent: it was cut short)
Frames are appended as they come, each file written whole (temporary file, then rename), so a recording
cut short keeps every frame before the cut. Reading checks everything and names the file and frame of
the first problem (`DatasetError`).
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from mission.io import atomic_write_bytes, atomic_write_text, parse_scenario, scenario_json
from mission.layout import CarSpec
from mission.maps import BEVMap, GridSpec, OccupancyGrid, PriorMaps
from mission.schema import Scenario

from .environment import CameraSpec, Collision, KOZEvent, StepResult, TruthObject

DATASET_FORMAT = "neusis-dataset/1"
HEADER, MAPS, INDEX, END, FRAMES_DIR = "dataset.json", "prior_maps.npz", "frames.jsonl", "end.json", "frames"


class DatasetError(ValueError):
    """A dataset folder is missing, truncated or corrupt; the message names the file (and frame)."""


@dataclass(frozen=True)
class FrameRecord:
    """One frame's line of `frames.jsonl`: when and where, what the step reported, and its files."""

    index: int
    t: float
    pose: Pose
    camera: CameraPose
    koz_events: tuple[KOZEvent, ...]
    collisions: tuple[Collision, ...]
    idle: bool
    rgb: str
    arrays: str

    def step(self) -> StepResult:
        """The step result that led to this frame, as the source reported it."""
        return StepResult(self.t, self.pose, self.koz_events, self.collisions, self.idle)

    def to_json(self) -> dict[str, Any]:
        return {"index": self.index, "t": self.t, "pose": asdict(self.pose),
                "camera": {"position": self.camera.position.tolist(), "rotation": self.camera.rotation.tolist()},
                "koz_events": [asdict(e) for e in self.koz_events], "collisions": [asdict(c) for c in self.collisions],
                "idle": self.idle, "rgb": self.rgb, "arrays": self.arrays}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "FrameRecord":
        c = d["camera"]
        return cls(int(d["index"]), float(d["t"]), Pose(**d["pose"]),
                   CameraPose(np.asarray(c["position"], float), np.asarray(c["rotation"], float)),
                   tuple(KOZEvent(**e) for e in d["koz_events"]), tuple(Collision(**e) for e in d["collisions"]),
                   bool(d["idle"]), str(d["rgb"]), str(d["arrays"]))


def _grid_json(g: GridSpec) -> list[float]:
    return [g.x0, g.y0, g.resolution, g.nx, g.ny]


def _grid(v: np.ndarray) -> GridSpec:
    return GridSpec(float(v[0]), float(v[1]), float(v[2]), int(v[3]), int(v[4]))


def _maps_bytes(maps: PriorMaps) -> bytes:
    buf = io.BytesIO()
    o = maps.occupancy
    np.savez_compressed(buf, bev_grid=np.array(_grid_json(maps.bev.grid), float), bev_classes=maps.bev.classes,
                        occ_grid=np.array(_grid_json(o.grid), float), occ_z=np.array([o.z0, o.dz], float),
                        occupied=o.occupied)
    return buf.getvalue()


def refuse_existing(path: Path) -> Path:
    """`path`, unless it already holds a dataset (then DatasetError): a recording never overwrites another."""
    if (path / HEADER).exists():
        raise DatasetError(f"{path}: already holds a dataset (remove it or record elsewhere)")
    return path


class DatasetWriter:
    """Writes a dataset frame by frame (`add`), then `finish`; the header is written when it is opened."""

    def __init__(self, path: Path, scenario: Scenario, camera: CameraSpec, maps: PriorMaps, source: str,
                 start: Pose, truth: tuple[TruthObject, ...] | None = None) -> None:
        self.path = refuse_existing(Path(path))
        (self.path / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
        self.camera, self.frames = camera, 0
        atomic_write_bytes(self.path / MAPS, _maps_bytes(maps))
        header = {"format": DATASET_FORMAT, "source": source, "scenario": json.loads(scenario_json(scenario)),
                  "camera": {"intrinsics": asdict(camera.intrinsics), "hfov_deg": camera.hfov_deg,
                             "pitch_deg": camera.pitch_deg},
                  "start_pose": asdict(start),
                  "truth": None if truth is None else [asdict(o) for o in truth]}
        atomic_write_text(self.path / HEADER, json.dumps(header, indent=1) + "\n")
        self._index: TextIO = open(self.path / INDEX, "a", encoding="utf-8")

    def add(self, frame: Frame, step: StepResult) -> None:
        """Append one frame and the step that led to it."""
        if frame.intrinsics != self.camera.intrinsics:
            raise DatasetError(f"{self.path}: frame {frame.index} has intrinsics {frame.intrinsics}, the dataset "
                               f"{self.camera.intrinsics}")
        name = f"{FRAMES_DIR}/{self.frames:06d}"
        ok, png = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise DatasetError(f"{self.path / name}.png: PNG encoding failed")
        atomic_write_bytes(self.path / f"{name}.png", png.tobytes())
        buf = io.BytesIO()
        arrays = {"depth": frame.depth} if frame.seg is None else {"depth": frame.depth, "seg": frame.seg}
        np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
        atomic_write_bytes(self.path / f"{name}.npz", buf.getvalue())
        rec = FrameRecord(frame.index, frame.t, frame.pose, frame.camera, step.koz_events, step.collisions,
                          step.idle, f"{name}.png", f"{name}.npz")
        self._index.write(json.dumps(rec.to_json()) + "\n")
        self._index.flush()
        self.frames += 1

    def finish(self, status: str) -> None:
        """Close the index and write `end.json` (how the recording ended)."""
        if not self._index.closed:
            self._index.close()
            atomic_write_text(self.path / END, json.dumps({"status": status, "frames": self.frames}) + "\n")


class Dataset:
    """A recorded flight, read and checked: header, prior maps, frame records; `frame(i)` loads frame i."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        header = self._json(self.path / HEADER)
        if not isinstance(header, dict) or header.get("format") != DATASET_FORMAT:
            got = header.get("format") if isinstance(header, dict) else type(header).__name__
            raise DatasetError(f"{self.path / HEADER}: not a {DATASET_FORMAT} dataset (format {got!r})")
        try:
            self.source = str(header["source"])
            self.start_pose = Pose(**header["start_pose"])
            self.scenario = parse_scenario(header["scenario"], str(self.path / HEADER))
            cam = header["camera"]
            self.camera = CameraSpec(CameraIntrinsics(**cam["intrinsics"]), float(cam["hfov_deg"]),
                                     float(cam["pitch_deg"]))
            self.truth = None if header["truth"] is None else tuple(
                TruthObject(o["seg_id"], o["name"], o["kind"], CarSpec(**o["car"]) if o["car"] else None)
                for o in header["truth"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{self.path / HEADER}: bad header ({type(exc).__name__}: {exc})") from None
        self.records = self._records()
        if not self.records:
            raise DatasetError(f"{self.path / INDEX}: no frames")
        end = self.path / END
        self.end: dict[str, Any] | None = self._json(end) if end.exists() else None

    @staticmethod
    def _json(path: Path) -> Any:
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise DatasetError(f"{path}: missing (is {path.parent} a dataset?)") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{path}: unreadable ({exc})") from None

    def _records(self) -> list[FrameRecord]:
        path = self.path / INDEX
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise DatasetError(f"{path}: unreadable ({exc})") from None
        out = []
        for i, line in enumerate(lines):
            try:
                out.append(FrameRecord.from_json(json.loads(line)))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
                raise DatasetError(f"{path}: line {i + 1} (frame {i}) is truncated or corrupt "
                                   f"({type(exc).__name__}: {exc})") from None
        return out

    def __len__(self) -> int:
        return len(self.records)

    def prior_maps(self) -> PriorMaps:
        """The prior maps recorded with the flight."""
        path = self.path / MAPS
        try:
            with np.load(path) as z:
                oz = z["occ_z"]
                return PriorMaps(BEVMap(_grid(z["bev_grid"]), z["bev_classes"]),
                                 OccupancyGrid(_grid(z["occ_grid"]), float(oz[0]), float(oz[1]), z["occupied"]))
        except (OSError, KeyError, ValueError, EOFError) as exc:
            raise DatasetError(f"{path}: missing or corrupt ({type(exc).__name__}: {exc})") from None

    def frame(self, i: int) -> Frame:
        """Frame i as it was recorded (bit for bit)."""
        rec = self.records[i]
        rgb_path, arr_path = self.path / rec.rgb, self.path / rec.arrays
        data = np.fromfile(rgb_path, dtype=np.uint8) if rgb_path.is_file() else None
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data is not None and data.size else None
        if bgr is None:
            raise DatasetError(f"{rgb_path}: frame {i}: missing or not a PNG image")
        try:
            with np.load(arr_path) as z:
                depth = z["depth"]
                seg = z["seg"] if "seg" in z.files else None
        except (OSError, KeyError, ValueError, EOFError) as exc:
            raise DatasetError(f"{arr_path}: frame {i}: missing or corrupt ({type(exc).__name__}: {exc})") from None
        try:
            return Frame(rec.index, rec.t, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth, rec.pose, rec.camera,
                         self.camera.intrinsics, seg)
        except ValueError as exc:
            raise DatasetError(f"{self.path}: frame {i} does not match the dataset's camera ({exc})") from None
