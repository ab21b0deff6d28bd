"""CarNet in int8: static post-training quantisation of the run-time network, saved beside its weights.

The network in its run-time form (`prepare_for_inference`: batch norms folded) goes through PyTorch's
FX graph-mode quantisation with the x86 backend's default configuration (int8 weights per output
channel, int8 activations with ranges observed on calibration frames), `torch.ao.quantization`. The
result is saved as `NAME.int8.pt` beside `NAME.pt`, bound to those weights by their SHA-256, and
loaded by `CarNetRuntime` when a configuration asks for it (`NeuralOptions.int8`). `neusis train int8`
makes the file from frames of a training seed's flight.
"""

from __future__ import annotations

import copy
import hashlib
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from .errors import Int8Error

INT8_FORMAT = "neusis-carnet-int8/1"


def int8_file(weights: Path) -> Path:
    """Where the int8 form of a weights file lives: `NAME.int8.pt` beside `NAME.pt`."""
    return weights.with_name(f"{weights.stem}.int8.pt")


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fx(model: nn.Module, example: torch.Tensor) -> nn.Module:
    """A copy of the run-time network with observers inserted (FX, x86 default configuration)."""
    from torch.ao.quantization import get_default_qconfig_mapping
    from torch.ao.quantization.quantize_fx import prepare_fx

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # FX quantisation warns that it is moving to torchao
        return prepare_fx(copy.deepcopy(model).eval(), get_default_qconfig_mapping("x86"), (example,))


def _convert(prepared: nn.Module) -> nn.Module:
    from torch.ao.quantization.quantize_fx import convert_fx

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return convert_fx(prepared)


def quantize(model: nn.Module, calibration: Iterable[torch.Tensor]) -> nn.Module:
    """The int8 network, its activation ranges observed on the calibration inputs (N x 4 x H x W)."""
    xs = list(calibration)
    if not xs:
        raise ValueError("quantize: need at least one calibration input")
    prepared = _fx(model, xs[0])
    with torch.inference_mode():
        for x in xs:
            prepared(x)
    return _convert(prepared)


def save_int8(path: Path, quantized: nn.Module, weights: Path, meta: dict[str, Any]) -> None:
    """Write the int8 network's parameters and ranges, bound to the float weights they came from."""
    torch.save({"format": INT8_FORMAT, "weights_sha256": file_sha256(weights), "meta": meta,
                "state": quantized.state_dict()}, path)


def load_int8(model: nn.Module, weights: Path, example: torch.Tensor) -> nn.Module:
    """The int8 network saved beside `weights`, built on the run-time network `model` (same widths)."""
    path = int8_file(weights)
    if not path.is_file():
        raise Int8Error(f"no int8 CarNet at {path}: make it with `neusis train int8 --weights {weights}`")
    record = torch.load(path, map_location="cpu", weights_only=True)
    if record.get("format") != INT8_FORMAT:
        raise Int8Error(f"{path}: not an int8 CarNet file (format {record.get('format')!r}, expected {INT8_FORMAT!r})")
    if record.get("weights_sha256") != file_sha256(weights):
        raise Int8Error(f"{path} was made from other weights than {weights}: remake it with "
                        f"`neusis train int8 --weights {weights}`")
    prepared = _fx(model, example)
    with torch.inference_mode():
        prepared(example)  # observers need one pass before conversion; the saved ranges replace it
    quantized = _convert(prepared)
    quantized.load_state_dict(record["state"])
    return quantized
