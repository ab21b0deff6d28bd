"""`neusis train int8`: CarNet quantised to int8, calibrated on frames of training seeds, saved beside its weights."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from mission import TRAINING_SEEDS, GeneratorRequest, generate_scenario

from .agent import make_environment
from .arguments import DEFAULT_CONDITIONS, parse_seeds, positive
from .flights import camera_frames, flight_poses
from .run_config import PRESETS

if TYPE_CHECKING:
    import torch


def calibration_inputs(seeds: list[int], frames_per_seed: int) -> list[torch.Tensor]:
    """Network inputs of frames spread along each seed's scripted flight, the seeds cycling through the
    evaluations' conditions (clear day, fog, rain, snow, dusk, night)."""
    from tools.carnet.runtime import network_tensor

    env = make_environment(PRESETS["neusis"])
    out: list[torch.Tensor] = []
    try:
        for k, seed in enumerate(seeds):
            weather, tod = DEFAULT_CONDITIONS[k % len(DEFAULT_CONDITIONS)]
            scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))  # type: ignore[arg-type]
            env.reset(scenario)
            poses = flight_poses(scenario)
            step = max(1, len(poses) // frames_per_seed)
            out += [network_tensor(f)[0] for f in camera_frames(env, poses[::step][:frames_per_seed])]
    finally:
        env.close()
    return out


def cmd_int8(args: argparse.Namespace) -> int:
    import torch

    from tools.carnet.errors import WeightsError
    from tools.carnet.quantized import quantize, save_int8
    from tools.carnet.runtime import load_runtime
    from tools.toolkit import int8_file

    bad = [s for s in args.seeds if s not in TRAINING_SEEDS]
    if bad:
        print(f"neusis: error: --seeds must be training seeds (< {TRAINING_SEEDS.stop}), got {bad[:5]}", file=sys.stderr)
        return 2
    weights = Path(args.weights)
    t0 = time.perf_counter()
    try:
        model = load_runtime(weights).model
    except WeightsError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    xs = calibration_inputs(args.seeds, args.frames_per_seed)
    quantized = quantize(model, xs)
    out = int8_file(weights)
    save_int8(out, quantized, xs[0], weights, {"seeds": args.seeds, "frames": len(xs), "backend": "x86",
                                        "torch": str(torch.__version__)})
    print(f"{out}: int8 CarNet calibrated on {len(xs)} frames of seeds {', '.join(map(str, args.seeds))} "
          f"[{time.perf_counter() - t0:.1f} s]")
    return 0


def add_int8_parser(sub: argparse._SubParsersAction) -> None:
    """Add `int8` to `neusis train`."""
    from tools.toolkit import CARNET_WEIGHTS, WEIGHTS_DIR

    p = sub.add_parser("int8", help="quantise CarNet to int8 (calibrated on training frames), beside its weights",
                       description="Static post-training quantisation of CarNet (tools/carnet/quantized.py): the "
                                   "activation ranges are observed on frames spread along the flights of training "
                                   "seeds in the evaluations' six conditions; writes NAME.int8.pt beside NAME.pt, "
                                   "which a configuration uses with tools.options.'find/neural'.int8 = true (and "
                                   "the same for segment and both classifiers).")
    p.add_argument("--weights", default=str(WEIGHTS_DIR / CARNET_WEIGHTS), help="float weights (default: the shipped)")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0..5"), help="training seeds (default 0..5)")
    p.add_argument("--frames-per-seed", type=positive, default=8, help="frames per seed (default 8)")
    p.set_defaults(func=cmd_int8)
