"""Running CarNet on a frame: input tensor, car instances (mask, box, score) and probe classifiers."""

from __future__ import annotations

import threading
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.ao.quantization import fuse_modules
from torch.nn import functional as F

from mission.frame import Frame
from mission.vocabulary import CAR_COLORS, CAR_TYPES

from ..allocator import keep_freed_blocks
from ..geometry import depth_edges, height_map
from ..types import Box, box_iou
from .errors import WeightsError
from .model import CarNet
from .quantized import CAT_SCALES_WARNING, load_int8

WEIGHTS_FORMAT = "neusis-carnet/1"


def network_input_hwc(frame: Frame) -> np.ndarray:
    """H x W x 4 float32, the network's channels last: RGB in [0, 1] and height above the ground / 3 m, clipped
    to [0, 1] (0 for sky)."""
    x = np.empty(frame.rgb.shape[:2] + (4,), dtype=np.float32)
    np.divide(frame.rgb, np.float32(255.0), out=x[..., :3], dtype=np.float32)
    z = np.nan_to_num(height_map(frame), nan=0.0)
    x[..., 3] = np.clip(z / 3.0, 0.0, 1.0)
    return x


def network_input(frame: Frame) -> np.ndarray:
    """4 x H x W float32 (contiguous): `network_input_hwc` with the channels first."""
    return np.ascontiguousarray(network_input_hwc(frame).transpose(2, 0, 1))


def _pad8(x: torch.Tensor) -> tuple[torch.Tensor, int, int]:
    h, w = x.shape[-2:]
    ph, pw = (-h) % 8, (-w) % 8
    return (F.pad(x, (0, pw, 0, ph)) if ph or pw else x), h, w


def network_tensor(frame: Frame, device: str = "cpu") -> tuple[torch.Tensor, int, int]:
    """The network's input for a frame (1 x 4 x H' x W', padded to multiples of 8, channels-last) and the
    frame's own height and width."""
    x, h, w = _pad8(torch.from_numpy(network_input_hwc(frame)).permute(2, 0, 1)[None].to(device))
    return x.contiguous(memory_format=torch.channels_last), h, w  # no copy when unpadded on the CPU


def prepare_for_inference(model: CarNet, device: str = "cpu") -> CarNet:
    """Put the network in its run-time form, in place: eval mode, batch norms folded, channels-last."""
    model.eval()
    for name in model.blocks:
        fuse_modules(getattr(model, name), [["0", "1", "2"], ["3", "4", "5"]], inplace=True)
    return model.to(device=device, memory_format=torch.channels_last)


def check_format(state: dict[str, Any], source: Path | None = None) -> None:
    """Refuse a loaded state that is not a CarNet weights file (`WeightsError`)."""
    if state.get("format") != WEIGHTS_FORMAT:
        where = f"{source}: " if source is not None else ""
        raise WeightsError(f"{where}not a CarNet weights file (format {state.get('format')!r}, "
                           f"expected {WEIGHTS_FORMAT!r})")


def read_weights(path: Path) -> dict[str, Any]:
    """The state saved by `neusis train perception` at `path`, checked to be CarNet's (`WeightsError` if not)."""
    if not path.is_file():
        raise WeightsError(f"CarNet weights not found at {path}: train them with `neusis train perception` "
                           "(or choose other backends, e.g. find=classical)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises several kinds for a file that is not a checkpoint
        raise WeightsError(f"{path} is not a CarNet weights file ({type(exc).__name__}: "
                           f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    check_format(state, path)
    return state


@dataclass(frozen=True, eq=False)
class Instance:
    """One car found by CarNet: its mask, box, score and pooled features."""

    mask: np.ndarray
    box: Box
    score: float
    features: np.ndarray


@dataclass(frozen=True, eq=False)
class _Probe:
    labels: tuple[str, ...]
    weight: np.ndarray
    bias: np.ndarray

    def probabilities(self, feats: np.ndarray) -> dict[str, float]:
        logits = feats @ self.weight.T + self.bias
        e = np.exp(logits - logits.max())
        p = e / e.sum()
        return {lab: float(v) for lab, v in zip(self.labels, p)}


class CarNetRuntime:
    """A loaded CarNet with its linear probes; `analyse(frame)` gives the car instances of a frame.

    `prefetch(frame)` starts that work on a thread of its own and returns at once, so that a frame's network
    pass runs while the caller still works on the frame before; `analyse` of that frame then waits for it.
    The instances are the same either way (the same function of the frame); the last two frames are kept."""

    def __init__(self, state: dict[str, Any], device: str = "cpu", threshold: float = 0.5,
                 min_pixels: int = 12, depth_edge_rel: float = 0.04, int8_of: Path | None = None) -> None:
        check_format(state)
        keep_freed_blocks()  # the activations are reused from the heap, not faulted in afresh every frame
        self.int8 = int8_of is not None
        """Whether the network runs in int8 (`tools.carnet.quantized`, from the file beside `int8_of`)."""
        self.model: torch.nn.Module
        if int8_of is not None:
            self.model = load_int8(int8_of)  # TorchScript; the float network is not needed
        else:
            self.model = CarNet(tuple(state["widths"]), state.get("mask_head", "full"))  # type: ignore[arg-type]
            self.model.load_state_dict({k: v.float() for k, v in state["model"].items()})
            prepare_for_inference(self.model, device)  # type: ignore[arg-type]
        self.device = device
        self.meta: dict[str, Any] = dict(state.get("meta", {}))
        self.feature_mean = np.asarray(state["feature_mean"], dtype=np.float32)
        self.feature_std = np.asarray(state["feature_std"], dtype=np.float32)
        self.probes = {name: _Probe(tuple(p["labels"]), np.asarray(p["weight"], np.float32),
                                    np.asarray(p["bias"], np.float32)) for name, p in state["probes"].items()}
        self.threshold, self.min_pixels, self.depth_edge_rel = threshold, min_pixels, depth_edge_rel
        self._recent: list[tuple[Frame, Future[list[Instance]]]] = []  # newest last, at most KEPT
        self._lock = threading.Lock()
        self._ahead: ThreadPoolExecutor | None = None  # started by the first prefetch

    #: How many frames' instances `analyse` keeps (the frame a program works on and the one prefetched).
    KEPT = 2

    def _future(self, frame: Frame) -> tuple[Future[list[Instance]], bool]:
        """The frame's entry (the oldest forgotten when it is new), and whether the caller must compute it."""
        with self._lock:
            for f, fut in self._recent:
                if f is frame:
                    return fut, False
            fut = Future()
            fut.set_running_or_notify_cancel()
            self._recent = (self._recent + [(frame, fut)])[-self.KEPT:]
            return fut, True

    def _fill(self, fut: Future[list[Instance]], frame: Frame) -> None:
        try:
            fut.set_result(self._instances(frame))
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for the frame
            fut.set_exception(exc)

    def prefetch(self, frame: Frame) -> None:
        """Start analysing the frame on the runtime's own thread and return (nothing to do if it is known)."""
        fut, mine = self._future(frame)
        if mine:
            try:
                if self._ahead is None:
                    self._ahead = ThreadPoolExecutor(1, thread_name_prefix="carnet-ahead")
                self._ahead.submit(self._fill, fut, frame)
            except BaseException as exc:  # no thread: the entry fails, and `analyse` computes the frame itself
                fut.set_exception(exc)
                raise

    @torch.inference_mode()
    def _forward(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        x, h, w = network_tensor(frame, self.device)
        if self.int8:
            with warnings.catch_warnings():  # see tools.carnet.quantized on this warning
                warnings.filterwarnings("ignore", message=CAT_SCALES_WARNING)
                logits, feats = self.model(x)
        else:
            logits, feats = self.model(x)
        prob = torch.sigmoid(logits)[0, 0, :h, :w].cpu().numpy()
        return prob, feats[0, :, : (h + 1) // 2, : (w + 1) // 2].cpu().numpy()

    def analyse(self, frame: Frame) -> list[Instance]:
        """Car instances of the frame, best first (computed once per frame and remembered; waited for when
        `prefetch` started them)."""
        fut, mine = self._future(frame)
        if mine:
            self._fill(fut, frame)
        if fut.exception() is not None:  # waits for a prefetch; a failure is not kept: the next call tries again
            with self._lock:
                self._recent = [(f, x) for f, x in self._recent if x is not fut]
            if not mine:  # a prefetch that failed (no thread, no memory beside another pass): try it in turn
                return self.analyse(frame)
        return fut.result()

    def _instances(self, frame: Frame) -> list[Instance]:
        prob, feats = self._forward(frame)
        cut = depth_edges(frame.depth, self.depth_edge_rel)
        fg = (prob > self.threshold) & ~cut
        n, labels, stats, _ = cv2.connectedComponentsWithStats(fg.astype(np.uint8), connectivity=4)
        out: list[Instance] = []
        fh, fw = feats.shape[1:]
        for lab in range(1, n):
            if stats[lab, cv2.CC_STAT_AREA] < self.min_pixels:
                continue
            x, y, bw, bh = (int(v) for v in stats[lab, :4])
            inside = labels[y:y + bh, x:x + bw] == lab  # the component within its box: nothing outside it
            mask = np.zeros(labels.shape, dtype=bool)
            mask[y:y + bh, x:x + bw] = inside
            # the feature cells (every second pixel) of the box, gathered in the order of the whole map's
            r0, r1, c0, c1 = (y + 1) // 2, min(fh, (y + bh + 1) // 2), (x + 1) // 2, min(fw, (x + bw + 1) // 2)
            small = mask[2 * r0:2 * r1:2, 2 * c0:2 * c1:2]
            pooled = (feats[:, r0:r1, c0:c1][:, small].mean(axis=1) if small.any()
                      else feats.reshape(feats.shape[0], -1).mean(axis=1))
            out.append(Instance(mask, (float(x), float(y), float(x + bw), float(y + bh)),
                                float(prob[y:y + bh, x:x + bw][inside].mean()), pooled.astype(np.float32)))
        out.sort(key=lambda i: -i.score)
        return out

    def classify(self, instance: Instance, probe: str) -> dict[str, float]:
        """Probabilities of the probe's labels ("color" or "type") for an instance."""
        f = (instance.features - self.feature_mean) / self.feature_std
        return self.probes[probe].probabilities(f)

    def instance_for(self, frame: Frame, box: Box) -> Instance | None:
        """The instance whose box overlaps `box` most (None if none does)."""
        best, score = None, 0.0
        for inst in self.analyse(frame):
            s = box_iou(inst.box, box)
            if s > score:
                best, score = inst, s
        return best


def load_runtime(path: Path, device: str = "cpu", int8: bool = False) -> CarNetRuntime:
    """Load CarNet weights saved by `neusis train perception` (in int8 from the file beside them, made by
    `neusis train int8`, when `int8`)."""
    state = read_weights(path)
    if int8 and device != "cpu":
        raise ValueError(f"int8 CarNet runs on the CPU only: set the device to 'cpu', not {device!r}")
    return CarNetRuntime(state, device=device, int8_of=path if int8 else None)


PROBE_LABELS = {"color": tuple(CAR_COLORS), "type": tuple(CAR_TYPES)}
