"""`neusis record`: a scripted flight over a scenario, rendered and written as a dataset (`sim.dataset`)."""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

from mission import ScenarioError
from sim import CameraViews, GroundTruth, StepResult
from sim.dataset import DatasetError, DatasetWriter

from .agent import make_environment
from .flights import MISSION_FRAME_DT_S, camera_frames, mission_camera_poses
from .run_config import ConfigError, load_config
from .run_cli import add_scenario_options, scenario_from_args


def add_record_parser(sub: argparse._SubParsersAction) -> None:
    """Add `record`."""
    p = sub.add_parser("record", help="render a scripted flight over a scenario as a dataset (for neusis replay)",
                       description="Fly the scripted lawnmower of the evaluations (`neusis.flights`: every AOI "
                                   "in order, the planner's boustrophedon sweep, mission altitude, 10 m/s, a frame "
                                   "every 0.5 s, until the time limit or --frames) through the configuration's "
                                   "environment and write every frame as a dataset folder. To record what an "
                                   "agent saw in a mission instead, use `neusis run --record-frames`.")
    add_scenario_options(p)
    p.add_argument("--config", default="neusis", help="preset or file whose environment and image size render "
                                                      "(default neusis; an oracle configuration adds segmentation)")
    p.add_argument("--frames", type=int, help="at most this many frames (default: the time limit's)")
    p.add_argument("--out", required=True, help="the dataset folder to write (new)")
    p.set_defaults(func=cmd_record)


def cmd_record(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.config)
        scenario = scenario_from_args(args)
        if args.frames is not None and args.frames < 1:
            raise ValueError(f"--frames must be at least 1, got {args.frames}")
        env = make_environment(config, scenario)
    except (ConfigError, ScenarioError, ValueError) as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    writer: DatasetWriter | None = None
    try:
        if not isinstance(env, CameraViews):
            print(f"neusis: error: environment {type(env).__name__} cannot render free camera views "
                  "(sim.CameraViews), which a scripted flight needs; record a mission with `neusis run "
                  "--record-frames` instead", file=sys.stderr)
            return 2
        t0 = time.perf_counter()
        env.reset(scenario)
        frames = camera_frames(env, mission_camera_poses(scenario, args.frames), MISSION_FRAME_DT_S)
        first = next(frames)
        truth = env.truth_objects() if isinstance(env, GroundTruth) else None
        writer = DatasetWriter(Path(args.out), scenario, env.camera, env.prior_maps(), type(env).__name__,
                               first.pose, truth)
        for frame in itertools.chain([first], frames):
            writer.add(frame, StepResult(frame.t, frame.pose))
        writer.finish("recorded")
        print(f"{args.out}: {writer.frames} frames of the scripted flight [{time.perf_counter() - t0:.1f} s]")
        return 0
    except DatasetError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if writer is not None:
            writer.finish("interrupted")
        env.close()
