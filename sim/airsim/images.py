"""Decoding AirSim's uncompressed image responses: Scene (BGR bytes), DepthPlanar (floats), Segmentation.

AirSim sends an uncompressed Scene or Segmentation image as `height * width * 3` bytes, rows top first,
channels blue, green, red; a float image (DepthPlanar with `pixels_as_float`) as `height * width`
float32 values in metres. Segmentation colours are the client's colormap indexed by object id."""

from __future__ import annotations

import numpy as np


class ImageDecodeError(ValueError):
    """An image response is not the size or kind that was asked for."""


def decode_bgr(data: bytes | bytearray | list[int], width: int, height: int) -> np.ndarray:
    """An uncompressed 3-channel response as an RGB uint8 H x W x 3 array."""
    a = np.frombuffer(bytes(data), dtype=np.uint8) if not isinstance(data, list) else np.asarray(data, np.uint8)
    if a.size != width * height * 3:
        raise ImageDecodeError(f"{a.size} bytes for a {width}x{height} 3-channel image "
                               f"(expected {width * height * 3}; was it compressed or 4-channel?)")
    return np.ascontiguousarray(a.reshape(height, width, 3)[:, :, ::-1])


def decode_depth(data: list[float], width: int, height: int, sky_depth_m: float) -> np.ndarray:
    """A float response as planar depth (float32 H x W metres); values at or beyond `sky_depth_m` read as sky."""
    a = np.asarray(data, dtype=np.float32)
    if a.size != width * height:
        raise ImageDecodeError(f"{a.size} floats for a {width}x{height} depth image (expected {width * height})")
    a = a.reshape(height, width).copy()
    a[~(a < sky_depth_m)] = np.inf  # NaN too: no surface measured
    return a


class SegmentationColours:
    """Segmentation colour -> object id through the client's colormap (row i: the RGB of id i)."""

    def __init__(self, colormap: np.ndarray) -> None:
        c = np.asarray(colormap, dtype=np.int64)
        keys = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
        self._order = np.argsort(keys, kind="stable")
        self._keys = keys[self._order]

    def ids(self, rgb: np.ndarray) -> np.ndarray:
        """Object ids (int32 H x W) of an RGB segmentation image; a colour outside the colormap is -1."""
        c = rgb.astype(np.int64)
        keys = (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]
        uniq, inverse = np.unique(keys, return_inverse=True)
        pos = np.clip(np.searchsorted(self._keys, uniq), 0, len(self._keys) - 1)
        found = self._keys[pos] == uniq
        ids = np.where(found, self._order[pos], -1).astype(np.int32)
        return ids[inverse].reshape(keys.shape)
