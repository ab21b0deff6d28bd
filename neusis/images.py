"""Writing a frame's images for people: RGB, colour-mapped depth, coloured segmentation."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from mission.frame import Frame
from mission.io import atomic_write, atomic_write_bytes, atomic_write_text


def depth_to_color(depth: np.ndarray, max_depth_m: float = 200.0) -> np.ndarray:
    """Planar depth (m) as an RGB image (turbo colour map on log depth; sky black)."""
    finite = np.isfinite(depth)
    d = np.clip(np.where(finite, depth, max_depth_m), 0.5, max_depth_m)
    norm = (np.log(d) - np.log(0.5)) / (np.log(max_depth_m) - np.log(0.5))
    bgr = cv2.applyColorMap((255 - norm * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    bgr[~finite] = 0
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def seg_to_color(seg: np.ndarray) -> np.ndarray:
    """Instance ids as an RGB image, a fixed pseudo-random colour per id (0 black)."""
    ids = seg.astype(np.uint32)
    h = (ids * np.uint32(2654435761)) & np.uint32(0xFFFFFF)
    rgb = np.stack([(h >> 16) & 255, (h >> 8) & 255, h & 255], axis=-1).astype(np.uint8)
    rgb[seg == 0] = 0
    return rgb


def _write_png(path: Path, rgb: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode {path}")
    atomic_write_bytes(path, data.tobytes())


def write_frame_images(frame: Frame, out_dir: Path, object_names: dict[int, str] | None = None) -> list[Path]:
    """Write rgb.png, depth.png, depth.npy, seg.png, seg.npy and frame.json into out_dir."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "rgb.png", out_dir / "depth.png", out_dir / "depth.npy"]
    _write_png(paths[0], frame.rgb)
    _write_png(paths[1], depth_to_color(frame.depth))
    atomic_write(paths[2], lambda fh: np.save(fh, frame.depth))
    meta: dict[str, object] = {
        "index": frame.index, "t": frame.t,
        "pose": {"x": frame.pose.x, "y": frame.pose.y, "z": frame.pose.z, "yaw": frame.pose.yaw},
        "camera_position": frame.camera.position.tolist(), "camera_rotation": frame.camera.rotation.tolist(),
        "intrinsics": {"width": frame.intrinsics.width, "height": frame.intrinsics.height,
                       "fx": frame.intrinsics.fx, "fy": frame.intrinsics.fy,
                       "cx": frame.intrinsics.cx, "cy": frame.intrinsics.cy},
    }
    if frame.seg is not None:
        paths += [out_dir / "seg.png", out_dir / "seg.npy"]
        _write_png(paths[3], seg_to_color(frame.seg))
        atomic_write(paths[4], lambda fh: np.save(fh, frame.seg))
        if object_names is not None:
            visible = sorted(int(i) for i in np.unique(frame.seg) if i)
            meta["objects"] = {str(i): object_names.get(i, "?") for i in visible}
    paths.append(atomic_write_text(out_dir / "frame.json", json.dumps(meta, indent=2) + "\n"))
    return paths
