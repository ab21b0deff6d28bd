"""The `neusis` command line: one program, one subcommand per job, `--help` on each."""

from __future__ import annotations

import argparse
import atexit
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable, NoReturn, Sequence

from pydantic import ValidationError

from mission import (GenerationError, GeneratorRequest, ScenarioError, generate_scenario, load_scenario,
                     resolve_world, save_scenario)

from .arguments import SIGNAL_EXIT_BASE, TIMES_OF_DAY, WEATHERS
from .suites import SuiteError

EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """Bad input on the command line; printed on one line, exit code 2."""


def _add_generate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("generate", help="generate a scenario file from a seed",
                       description="Generate a scenario: a procedural neighbourhood, AOIs with priors, KOZs, "
                                   "unambiguous EOIs and adversarial distractors. Deterministic: the same "
                                   "arguments give byte-identical JSON. Seeds < 50000 are for training data, "
                                   "50000-59999 for the project's evaluation suites, >= 60000 are reserved.")
    p.add_argument("--seed", type=int, required=True, help="world and scenario seed")
    p.add_argument("--weather", choices=WEATHERS, default="clear")
    p.add_argument("--time-of-day", choices=TIMES_OF_DAY, default="day")
    p.add_argument("--eois", type=int, default=None, help="number of EOIs, 1-4 (default: drawn from the seed)")
    p.add_argument("--aois", type=int, default=None, help="number of AOIs, 2-6 (default: drawn from the seed)")
    p.add_argument("--kozs", type=int, default=None, help="number of KOZs, 0-4 (default: drawn from the seed)")
    p.add_argument("--size", type=float, default=500.0, help="world size in metres (default 500)")
    p.add_argument("--compound", action="store_true",
                   help="compound descriptions: disjunction ('a blue or green sedan'), negation ('a red car that is "
                        "not an SUV', 'a light sedan that is not white') and synonyms ('a crimson saloon'), with "
                        "a distractor that a wrong reading would pick in the AOIs")
    p.add_argument("-o", "--output", required=True, help="scenario JSON file to write")
    p.set_defaults(func=_cmd_generate)


def _cmd_generate(args: argparse.Namespace) -> int:
    try:
        request = GeneratorRequest(seed=args.seed, weather=args.weather, time_of_day=args.time_of_day,
                                   n_eois=args.eois, n_aois=args.aois, n_kozs=args.kozs, size_m=args.size,
                                   compound=args.compound)
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None
    t0 = time.perf_counter()
    scenario = generate_scenario(request)
    save_scenario(scenario, args.output)
    m = scenario.mission
    print(f"{args.output}: seed {args.seed}, {len(m.eois)} EOIs ({'; '.join(e.description for e in m.eois)}), "
          f"{len(m.aois)} AOIs, {len(m.kozs)} KOZs, {len(scenario.world.cars)} explicit cars "
          f"[{time.perf_counter() - t0:.2f} s]")
    return 0


def _add_validate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check scenario files",
                       description="Validate scenario files; the first problem of a bad file is printed on one "
                                   "line as 'FILE: FIELD.PATH: what is wrong' and the exit code is 2.")
    p.add_argument("files", nargs="+", help="scenario JSON files")
    p.set_defaults(func=_cmd_validate)


def _cmd_validate(args: argparse.Namespace) -> int:
    for f in args.files:
        s = load_scenario(f)
        world = resolve_world(s)
        print(f"{f}: ok ({len(s.mission.eois)} EOIs, {len(s.mission.aois)} AOIs, {len(s.mission.kozs)} KOZs, "
              f"{len(world.cars)} cars, {s.world.weather}, {s.world.time_of_day})")
    return 0


def _add_show(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("show", help="draw a scenario's bird's-eye view to a PNG",
                       description="Draw roads, buildings, trees, cars, AOIs with priors, KOZs and the start. "
                                   "The EOIs' true cars are drawn only with --truth.")
    p.add_argument("scenario", help="scenario JSON file")
    p.add_argument("-o", "--output", default=None, help="PNG to write (default: next to the scenario, .png)")
    p.add_argument("--truth", action="store_true", help="also mark the ground-truth EOI cars")
    p.set_defaults(func=_cmd_show)


def _cmd_show(args: argparse.Namespace) -> int:
    from .bev_plot import draw_scenario

    scenario = load_scenario(args.scenario)
    out = Path(args.output) if args.output else Path(args.scenario).with_suffix(".png")
    t0 = time.perf_counter()
    draw_scenario(scenario, out, show_truth=args.truth)
    m = scenario.mission
    print(f"{args.scenario}: {len(m.eois)} EOIs, {len(m.aois)} AOIs, {len(m.kozs)} KOZs, "
          f"{scenario.world.weather}/{scenario.world.time_of_day}")
    for e in m.eois:
        priors = ", ".join(f"{a.id} {a.priors[e.id]:.2f}" for a in m.aois if a.priors.get(e.id, 0) > 0)
        print(f"  {e.id}: {e.description!r}  priors: {priors or 'none'}")
    print(f"bird's-eye view: {out} [{time.perf_counter() - t0:.2f} s]")
    return 0


def _parse_pose(text: str) -> tuple[float, float, float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not five numbers x,y,z,yaw,pitch") from None
    if len(values) != 5 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"'{text}' is not five finite numbers x,y,z,yaw,pitch")
    return values  # type: ignore[return-value]


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="render one camera frame of a scenario",
                       description="Render RGB, depth and instance segmentation from a camera pose (640x480 by "
                                   "default; write --pose=-60,150,30,0,-0.9 with '=' when x is negative). Writes "
                                   "rgb.png, depth.png (colour-mapped), depth.npy (float32 metres, planar; inf = "
                                   "sky), seg.png (one colour per object), seg.npy and frame.json.")
    p.add_argument("--scenario", required=True, help="scenario JSON file")
    p.add_argument("--pose", required=True, type=_parse_pose, metavar="X,Y,Z,YAW,PITCH",
                   help="camera position (ENU m) and yaw, pitch (rad; negative pitch looks down)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--hfov", type=float, default=90.0, help="horizontal field of view, degrees (default 90)")
    p.add_argument("--weather", choices=WEATHERS, default=None,
                   help="override the scenario's weather")
    p.add_argument("--time-of-day", choices=TIMES_OF_DAY, default=None,
                   help="override the scenario's time of day")
    p.add_argument("--no-noise", action="store_true", help="no sensor noise")
    p.set_defaults(func=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    from mission.frame import CameraPose
    from sim import BuiltinSimulator, SimConfig

    from .images import write_frame_images

    scenario = load_scenario(args.scenario)
    if args.weather or args.time_of_day:
        world = scenario.world.model_copy(update={k: v for k, v in (("weather", args.weather),
                                                                     ("time_of_day", args.time_of_day)) if v})
        scenario = scenario.model_copy(update={"world": world})
    try:
        config = SimConfig(width=args.width, height=args.height, hfov_deg=args.hfov, segmentation=True,
                           sensor_noise=not args.no_noise)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise CLIError(f"--{'-'.join(str(p) for p in e['loc'])}: {e['msg']}") from None
    if args.pose[2] <= 0:
        raise CLIError(f"--pose: the camera must be above the ground (z > 0), got z = {args.pose[2]}")
    sim = BuiltinSimulator(config)
    sim.reset(scenario)
    x, y, z, yaw, pitch = args.pose
    t0 = time.perf_counter()
    frame = sim.render(CameraPose.from_angles(x, y, z, yaw, pitch))
    ms = (time.perf_counter() - t0) * 1000
    paths = write_frame_images(frame, Path(args.out), {o.seg_id: o.name for o in sim.truth_objects()})
    sim.close()
    print(f"rendered {args.width}x{args.height} {scenario.world.weather}/{scenario.world.time_of_day} "
          f"in {ms:.0f} ms -> {', '.join(str(p) for p in paths)}")
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("neusis")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The `neusis` parser. Given the command line it will parse, the `train` commands, whose modules import
    torch (about 2 s), are built only when it names `train`; without one, every command is built."""
    parser = argparse.ArgumentParser(prog="neusis", description="NEUSIS: neuro-symbolic UAV search toolkit.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    scen = sub.add_parser("scenario", help="generate, validate and show scenario files",
                          description="Scenario files (format neusis-scenario/1).")
    scen_sub = scen.add_subparsers(dest="action", required=True, metavar="ACTION")
    _add_generate(scen_sub)
    _add_validate(scen_sub)
    _add_show(scen_sub)
    _add_render(sub)
    perception = sub.add_parser("perception", help="perception benchmark (tool backends on rendered frames)",
                                description="Evaluate the tool backends on frames rendered from evaluation seeds.")
    perception_sub = perception.add_subparsers(dest="action", required=True, metavar="ACTION")
    from .perception_eval import add_eval_parser, add_fit_confusion_parser

    add_eval_parser(perception_sub)
    add_fit_confusion_parser(perception_sub)
    train = sub.add_parser("train", help="train the simulator-trained backends",
                           description="Train models from simulator frames of training seeds (< 50000).")
    train_sub = train.add_subparsers(dest="action", required=True, metavar="WHAT")
    if argv is None or _command(argv) == "train":
        from .int8_cli import add_int8_parser
        from .perception_train import add_train_parser
        from .probe_train import add_probe_parser

        add_train_parser(train_sub)
        add_probe_parser(train_sub)
        add_int8_parser(train_sub)
    from .reason_cli import add_reason_parsers
    from .worldmodel_eval import add_explain_parser, add_worldmodel_parser

    from .record_cli import add_record_parser
    from .run_cli import add_run_parsers

    add_run_parsers(sub)
    add_record_parser(sub)
    add_reason_parsers(sub)
    add_worldmodel_parser(sub)
    add_explain_parser(sub)
    from .suites_cli import add_suite_parser

    add_suite_parser(sub)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The top-level command a command line names: its first word that is not an option (the top level's
    options, --help and --version, take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; bad input prints one line to stderr and returns 2. As the program itself (`argv` None:
    the `neusis` command, `python -m neusis`), a command that a signal ended exits at once (`_exit_now`)."""
    words = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(words).parse_args(words)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        code = func(args)
    except (ScenarioError, CLIError, GenerationError, SuiteError) as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # an unwritable output path, a directory given as a file, ...
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"neusis: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("neusis: interrupted", file=sys.stderr)
        code = SIGNAL_EXIT_BASE + signal.SIGINT
    if argv is None and code >= SIGNAL_EXIT_BASE:
        _exit_now(code)
    return code


def _exit_now(code: int) -> NoReturn:
    """Exit after a signal without the interpreter's teardown of every module (about 1.3 s after a mission):
    the command's files are written by now; threads still stopping a worker are waited for, the exit
    handlers run and the output is flushed, as at a normal exit."""
    for t in threading.enumerate():
        if t is not threading.main_thread() and not t.daemon:
            t.join()
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's, what a normal exit runs
    if run_exit_handlers is not None:
        run_exit_handlers()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
