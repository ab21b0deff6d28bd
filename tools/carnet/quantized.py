"""CarNet in int8: static post-training quantisation of the run-time network, saved beside its weights.

The network in its run-time form (`prepare_for_inference`: batch norms folded) goes through PyTorch's
FX graph-mode quantisation with the x86 backend's default configuration (int8 weights per output
channel, int8 activations with ranges observed on calibration frames), `torch.ao.quantization`. The
result is traced to TorchScript and saved as `NAME.int8.pt` beside `NAME.pt` (loading it takes 0.2 s,
where rebuilding the FX graph takes seconds), bound to those weights by their SHA-256 (an extra file in
the archive), and loaded by `CarNetRuntime` when a configuration asks for it (`NeuralOptions.int8`).
`neusis train int8` makes the file from frames of training seeds' flights.
"""

from __future__ import annotations

import copy
import json
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from mission.io import file_sha256

from ..toolkit import int8_file
from .errors import Int8Error

INT8_FORMAT = "neusis-carnet-int8/1"
#: What PyTorch warns when an int8 concatenation joins inputs of different scales (CarNet's skip connections);
#: it requantises them, and the cost in accuracy is measured (`neusis perception eval`, float against int8:
#: benchmarks/results/perception-eval-int8-2026-12-21), so the run-time filters this one message.
CAT_SCALES_WARNING = "All inputs of this cat operator must share the same quantization parameters"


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


def save_int8(path: Path, quantized: nn.Module, example: torch.Tensor, weights: Path, meta: dict[str, Any]) -> None:
    """Write the int8 network as TorchScript (traced on `example`), bound to the float weights it came from."""
    with warnings.catch_warnings(), torch.inference_mode():
        warnings.simplefilter("ignore")
        script = torch.jit.trace(quantized, example)
    extra = {"format": INT8_FORMAT, "weights_sha256": file_sha256(weights), "meta.json": json.dumps(meta)}
    torch.jit.save(script, str(path), _extra_files=extra)


def load_int8(weights: Path) -> nn.Module:
    """The int8 network saved beside `weights` (`Int8Error` when it is missing or made from other weights)."""
    path = int8_file(weights)
    if not path.is_file():
        raise Int8Error(f"no int8 CarNet at {path}: make it with `neusis train int8 --weights {weights}`")
    extra = {"format": "", "weights_sha256": "", "meta.json": ""}
    try:
        script = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except (RuntimeError, ValueError) as exc:
        raise Int8Error(f"{path}: not a TorchScript file this PyTorch ({torch.__version__}) can load ({exc}); "
                        f"remake it with `neusis train int8 --weights {weights}`") from None
    fmt = extra["format"].decode(errors="replace")
    if fmt != INT8_FORMAT:
        raise Int8Error(f"{path}: not an int8 CarNet file (format {fmt or 'missing'!r}, expected {INT8_FORMAT!r})")
    if extra["weights_sha256"].decode() != file_sha256(weights):
        raise Int8Error(f"{path} was made from other weights than {weights}: remake it with "
                        f"`neusis train int8 --weights {weights}`")
    return script.eval()
