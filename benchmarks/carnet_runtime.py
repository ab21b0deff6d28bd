"""CarNet inference forms on real frames: latency per frame and agreement with eager PyTorch.

    .venv/bin/python benchmarks/carnet_runtime.py [--seed 50000] [--frames 20] [--repeats 5] [--threads 1,2]
        [--widths 16,24,32,48/12,16,24,32 ...] [--mask-heads full,light] [--out FILE]

Frames (320x240) are rendered along the evaluation flight of one scenario and turned into the
network's input once. Each form runs the shipped weights (`tools/weights/carnet.pt`, batch norms
folded as at run time), interleaved frame by frame so background load hits them alike:
  eager      the PyTorch module as `CarNetRuntime` runs it (channels-last);
  frozen     `torch.jit.trace` + `torch.jit.freeze` of the same module (TorchScript, deprecated in
             recent PyTorch but still shipped);
  onnxruntime  the module exported to ONNX and run by ONNX Runtime's CPU provider, when `onnx` and
             `onnxruntime` are installed (they are not dependencies of the project);
  int8       the shipped int8 form (`tools/weights/carnet.int8.pt`, made by `neusis train int8`:
             `tools.carnet.quantized`), as `CarNetRuntime` loads it, when that file exists.
For each thread count (`torch.set_num_threads`, ONNX Runtime's intra-op threads) it prints the
median and p90 milliseconds per frame, the largest difference from eager in the car logits and
features, and how many pixels of the car mask (probability > 0.5) differ over all frames.

`--widths A/B/...` times other channel widths instead (eager, in the run-time form, randomly
initialised: the time does not depend on the weights), with their multiply-accumulates per frame, so
that a narrower network can be chosen before it is trained; `--mask-heads full,light` times each width
with each mask head (`tools.carnet.model.MASK_HEADS`).
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from mission import GeneratorRequest, generate_scenario
from neusis.agent import make_environment
from neusis.flights import camera_frames, flight_poses
from neusis.provenance import recorded
from neusis.run_config import PRESETS
from tools.carnet.model import CarNet
from tools.carnet.quantized import CAT_SCALES_WARNING
from tools.carnet.runtime import load_runtime, network_tensor, prepare_for_inference
from tools.toolkit import CARNET_WEIGHTS, int8_file, weights_file

WEIGHTS = weights_file(CARNET_WEIGHTS)
Form = Callable[[torch.Tensor], tuple[np.ndarray, np.ndarray]]


def inputs(seed: int, n: int) -> list[torch.Tensor]:
    """The network inputs (1 x 4 x H x W, padded to a multiple of 8, channels-last) of n frames of the flight."""
    scenario = generate_scenario(GeneratorRequest(seed=seed))
    env = make_environment(PRESETS["neusis"])
    env.reset(scenario)
    frames = list(camera_frames(env, flight_poses(scenario)[:n]))
    env.close()
    return [network_tensor(f)[0] for f in frames]


def forms(model: torch.nn.Module, example: torch.Tensor, threads: int) -> dict[str, Form]:
    """Every available form of the model, each returning (logits, features) as arrays."""
    def torch_form(m: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]) -> Form:
        def run(x: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
            with torch.inference_mode():
                logits, feats = m(x)
            return logits.numpy(), feats.numpy()
        return run

    with torch.inference_mode():
        frozen = torch.jit.freeze(torch.jit.trace(model, example))
    out = {"eager": torch_form(model), "frozen": torch_form(frozen)}
    if int8_file(WEIGHTS).is_file():
        out["int8"] = torch_form(load_runtime(WEIGHTS, int8=True).model)
    else:
        print(f"int8 form skipped: no {int8_file(WEIGHTS)} (make it with `neusis train int8`)")
    try:
        import onnx  # noqa: F401 - torch.onnx.export writes through it
        import onnxruntime as ort
    except ImportError as exc:
        print(f"ONNX Runtime form skipped: {exc.name} is not installed (pip install onnx onnxruntime)")
        return out
    buf = io.BytesIO()
    torch.onnx.export(model, example.contiguous(), buf, input_names=["x"], output_names=["logits", "feats"],
                      dynamic_axes={"x": {2: "h", 3: "w"}}, opset_version=17, dynamo=False)
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # spinning threads would slow the others
    session = ort.InferenceSession(buf.getvalue(), options, providers=["CPUExecutionProvider"])

    def run_ort(x: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        logits, feats = session.run(None, {"x": x.contiguous().numpy()})
        return logits, feats
    out["onnxruntime"] = run_ort
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=50000)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5, help="passes over the frames")
    ap.add_argument("--threads", default="1,2", help="comma list of thread counts")
    ap.add_argument("--widths", help="slash-separated channel widths to time instead, e.g. 16,24,32,48/12,16,24,32")
    ap.add_argument("--mask-heads", default="full", help="with --widths: comma list of mask heads to time (full, light)")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = ap.parse_args()
    if args.widths:
        candidates = [tuple(int(v) for v in w.split(",")) for w in args.widths.split("/")]
        with recorded(args.out, "CarNet channel widths"):
            run_widths(args, candidates)  # type: ignore[arg-type]
    else:
        with recorded(args.out, "CarNet inference forms"):
            run(args)


def macs(model: torch.nn.Module, x: torch.Tensor) -> int:
    """Multiply-accumulates of the convolutions for one input."""
    total = 0

    def count(mod: torch.nn.Module, _inp: object, out: torch.Tensor) -> None:
        nonlocal total
        assert isinstance(mod, torch.nn.Conv2d)
        total += out.numel() * (mod.in_channels // mod.groups) * mod.kernel_size[0] * mod.kernel_size[1]

    hooks = [m.register_forward_hook(count) for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    with torch.inference_mode():
        model(x)
    for h in hooks:
        h.remove()
    return total


def run_widths(args: argparse.Namespace, widths: list[tuple[int, int, int, int]]) -> None:
    """Time each width (and mask head) in the run-time form, interleaved frame by frame."""
    xs = inputs(args.seed, args.frames)
    torch.manual_seed(0)
    candidates = [(w, h) for w in widths for h in args.mask_heads.split(",")]
    models = {c: prepare_for_inference(CarNet(*c)) for c in candidates}
    print(f"CarNet widths: seed {args.seed}, {len(xs)} frames, input {tuple(xs[0].shape)}, {args.repeats} passes, "
          f"torch {torch.__version__}, eager channels-last with batch norms folded")
    for threads in (int(t) for t in args.threads.split(",")):
        torch.set_num_threads(threads)
        times: dict[tuple[tuple[int, int, int, int], str], list[float]] = {c: [] for c in candidates}
        with torch.inference_mode():
            for m in models.values():
                for x in xs[:3]:
                    m(x)
            for _ in range(args.repeats):
                for x in xs:
                    for c, m in models.items():
                        t0 = time.perf_counter()
                        m(x)
                        times[c].append(time.perf_counter() - t0)
        for (widths, head), m in models.items():
            t = sorted(times[(widths, head)])
            print(f"threads {threads}  widths {','.join(map(str, widths)):14} mask {head:5}  "
                  f"{macs(m, xs[0]) / 1e9:5.2f} GMAC  "
                  f"median {statistics.median(t) * 1e3:6.1f} ms  p90 {t[int(0.9 * len(t))] * 1e3:6.1f} ms")


def run(args: argparse.Namespace) -> None:
    """Measure and print."""
    warnings.filterwarnings("ignore", message=CAT_SCALES_WARNING)  # as CarNetRuntime does (tools.carnet.quantized)
    xs = inputs(args.seed, args.frames)
    model = load_runtime(WEIGHTS).model
    print(f"CarNet forms: seed {args.seed}, {len(xs)} frames, input {tuple(xs[0].shape)}, {args.repeats} passes, "
          f"torch {torch.__version__}")
    for threads in (int(t) for t in args.threads.split(",")):
        torch.set_num_threads(threads)
        available = forms(model, xs[0], threads)
        ref = [available["eager"](x) for x in xs]
        times: dict[str, list[float]] = {k: [] for k in available}
        for name, f in available.items():  # warm-up
            for x in xs[:3]:
                f(x)
        for _ in range(args.repeats):
            for x in xs:
                for name, f in available.items():
                    t0 = time.perf_counter()
                    f(x)
                    times[name].append(time.perf_counter() - t0)
        for name, f in available.items():
            outs = [f(x) for x in xs]
            d_logit = max(float(np.abs(o[0] - r[0]).max()) for o, r in zip(outs, ref))
            d_feat = max(float(np.abs(o[1] - r[1]).max()) for o, r in zip(outs, ref))
            flips = sum(int(((o[0] > 0) != (r[0] > 0)).sum()) for o, r in zip(outs, ref))
            t = sorted(times[name])
            print(f"threads {threads}  {name:12} median {statistics.median(t) * 1e3:6.1f} ms  "
                  f"p90 {t[int(0.9 * len(t))] * 1e3:6.1f} ms  max |d logit| {d_logit:.1e}  max |d feature| {d_feat:.1e}  "
                  f"mask pixels changed {flips} of {sum(r[0].size for r in ref)}")


if __name__ == "__main__":
    main()
