"""`neusis worldmodel eval`: the world-model ablation (the paper's Table III) on recorded GRiD observation streams.

Recording: for each evaluation seed and weather/light condition, the scripted lawnmower flight of
`neusis.flights` (every AOI in order, swept by the planner's boustrophedon stage, at the mission
altitude and 10 m/s, a frame every 0.5 s, until the time limit) through the configuration's
environment; GRiD as the configuration builds it (`--config`, default the `neusis` preset: its
tools, the reasoner's programs, the process sandbox) turns each frame into observations, and the
ground cells each frame sees are kept for the belief map. Streams are saved, so configurations are compared on the
very same observations. Evaluation: each world-model mode replays every stream; online reports
(all of them, updates included) and the offline report (best candidate per EOI) are scored with
the 5 m rule. Counts are pooled over runs: F1 from the pooled precision and recall.

`--datasets` evaluates recorded flights instead (`sim.dataset`, e.g. missions recorded by `neusis run
--record-frames`): their frames go through the same GRiD pass, in recorded order.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from grid import FrameObservations
from mission import EVALUATION_SEEDS, GeneratorRequest, atomic_write_text, generate_scenario
from mission.frame import Frame
from mission.io import atomic_write
from mission.maps import PriorMaps
from mission.schema import Scenario
from mission.scoring import f1_score, score_reports
from sim import CameraViews, Environment
from sim.dataset import Dataset, DatasetError
from sim.replay import replay_environment
from worldmodel import CoverageMap, Report, WorldKnowledge, WorldModel, WorldModelConfig
from worldmodel.calibration import Confusion, attribute_models
from worldmodel.reports import reports_document

from .agent import make_environment, make_grid, parse_descriptions, tool_resources
from .arguments import DEFAULT_CONDITIONS, parse_conditions, parse_seeds
from .flights import MISSION_FRAME_DT_S, camera_frames, mission_camera_poses
from .provenance import collect
from .run_config import PRESETS, ConfigError, RunConfig, load_config

MODES = ("reasoning", "naive", "bayesian")
LABELS = {"none": "no world model", "reasoning": "world reasoning only", "naive": "+ naive accumulation",
          "bayesian": "+ Bayesian filtering"}
STREAM_FORMAT = "neusis-stream/1"


@dataclass
class Stream:
    """A recorded flight: the scenario, GRiD's output per frame and the ground cells each frame saw."""

    scenario: Scenario
    condition: str
    frames: list[FrameObservations]
    coverage: list[np.ndarray]
    maps: Any
    seconds: float
    perception: str = "default"
    """The recording configuration's perception, tool backends and calibration files (which attribute models
    replay uses; streams saved before calibrations were recorded use the shipped ones)."""
    backends: dict[str, str] | None = None
    calibrations: dict[str, Path] | None = None

    def save(self, path: Path) -> None:
        atomic_write(path, lambda fh: pickle.dump({"format": STREAM_FORMAT, "stream": self}, fh,
                                                  protocol=pickle.HIGHEST_PROTOCOL))

    @classmethod
    def load(cls, path: Path) -> "Stream":
        with open(path, "rb") as fh:
            data = pickle.load(fh)  # noqa: S301 - our own recordings
        if not isinstance(data, dict) or data.get("format") != STREAM_FORMAT:
            raise ValueError(f"{path}: not a {STREAM_FORMAT} recording")
        return data["stream"]


def record(seed: int, weather: str, time_of_day: str, frames: int | None = None,
           config: RunConfig = PRESETS["neusis"], log: TextIO | None = None, cache_dir: str | None = None) -> Stream:
    """Fly the scripted lawnmower over one scenario and record the configuration's GRiD observations."""
    t0 = time.perf_counter()
    scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=time_of_day))  # type: ignore[arg-type]
    env = make_environment(config)
    try:
        if not isinstance(env, CameraViews):
            raise ConfigError(f"environment {config.environment!r} cannot render free camera views "
                              f"(sim.CameraViews), which the scripted flights need")
        env.reset(scenario)
        maps = env.prior_maps()
        poses = mission_camera_poses(scenario, frames)
        out, cells = _observe(config, scenario, env, camera_frames(env, poses, MISSION_FRAME_DT_S), cache_dir)
    finally:
        env.close()
    return _stream(scenario, out, cells, maps, time.perf_counter() - t0, config, log, f"seed {seed}")


def record_dataset(dataset: Dataset, config: RunConfig = PRESETS["neusis"], log: TextIO | None = None,
                   cache_dir: str | None = None) -> Stream:
    """The configuration's GRiD observations of a recorded flight (`neusis run --record-frames`, `sim.dataset`)."""
    t0 = time.perf_counter()
    env = replay_environment(dataset)
    frames = (dataset.frame(i) for i in range(len(dataset)))
    out, cells = _observe(config, dataset.scenario, env, frames, cache_dir)
    return _stream(dataset.scenario, out, cells, dataset.prior_maps(), time.perf_counter() - t0, config, log,
                   str(dataset.path))


def _observe(config: RunConfig, scenario: Scenario, env: Environment, frames: Iterable[Frame],
             cache_dir: str | None) -> tuple[list[FrameObservations], list[np.ndarray]]:
    """GRiD's observations of each frame and the ground cells each frame sees."""
    coverage = CoverageMap(scenario.world.size_m / 2)
    out, cells = [], []
    with make_grid(config, parse_descriptions(scenario), tool_resources(config, env), cache_dir) as grid:
        for frame in frames:
            out.append(grid.process(frame))
            cells.append(coverage.cells_seen_in(frame))
    return out, cells


def _stream(scenario: Scenario, out: list[FrameObservations], cells: list[np.ndarray], maps: PriorMaps,
            seconds: float, config: RunConfig, log: TextIO | None, what: str) -> Stream:
    w = scenario.world
    s = Stream(scenario, f"{w.weather}/{w.time_of_day}", out, cells, maps, seconds,
               config.perception, dict(config.tool_config().backends), config.calibration_files())
    if log:
        n_obs = sum(len(f.observations) for f in out)
        print(f"worldmodel eval: recorded {what} {s.condition}: {len(out)} frames, {n_obs} observations "
              f"[{s.seconds:.1f} s]", file=log, flush=True)
    return s


def replay(stream: Stream, config: WorldModelConfig,
           confusion: Confusion = "measured") -> tuple[WorldModel, list[Report], list[Report]]:
    """Run one world-model configuration over a stream: the model, its online and offline reports.

    The attribute models are those of the stream's perception under its scenario's condition, `measured` or
    `generic` (`worldmodel.calibration.attribute_models`, as `neusis.agent.make_world_model`)."""
    w = stream.scenario.world
    colour, car_type = attribute_models(stream.perception, w.weather, w.time_of_day, confusion, stream.backends,
                                        config.colour_accuracy, config.type_accuracy, stream.calibrations)
    wm = WorldModel(stream.scenario.mission, WorldKnowledge.from_scenario(stream.scenario, stream.maps), config,
                    colour_model=colour, type_model=car_type)
    for fo, cells in zip(stream.frames, stream.coverage):
        wm.update(fo, cells)
    return wm, list(wm.online), wm.offline_reports()


def evaluate(streams: Sequence[Stream], modes: Sequence[str] = MODES, base: WorldModelConfig | None = None,
             out: Path | None = None) -> dict[str, Any]:
    """Score every mode on every stream; pooled and per-condition figures."""
    base = base or WorldModelConfig()
    pooled: dict[str, dict[str, dict[str, int]]] = {}
    for mode in modes:
        cfg = base.model_copy(update={"mode": mode})
        for s in streams:
            wm, online, offline = replay(s, cfg)
            on = score_reports(s.scenario, [r.to_eoi_report() for r in online])
            off = score_reports(s.scenario, [r.to_eoi_report() for r in offline])
            for key in ("all", s.condition):
                c = pooled.setdefault(mode, {}).setdefault(key, {"eois": 0, "on_reports": 0, "on_correct": 0,
                                                                 "found": 0, "off_reports": 0, "off_correct": 0,
                                                                 "off_found": 0, "withdrawn": 0, "runs": 0})
                c["eois"] += on.n_eois
                c["on_reports"] += on.n_reports
                c["on_correct"] += on.n_correct_reports
                c["found"] += sum(on.found.values())
                c["off_reports"] += off.n_reports
                c["off_correct"] += off.n_correct_reports
                c["off_found"] += sum(off.found.values())
                c["withdrawn"] += len(wm.withdrawn)
                c["runs"] += 1
            if out is not None:
                name = f"{s.scenario.world.seed}-{s.condition.replace('/', '-')}-{mode}.json"
                atomic_write_text(out / "reports" / name, json.dumps(reports_document(online, offline, {
                    "seed": s.scenario.world.seed, "condition": s.condition, "mode": mode}, wm.withdrawn), indent=1) + "\n")
    return {"pooled": pooled, "modes": list(modes), "conditions": sorted({s.condition for s in streams}),
            "streams": len(streams)}


def format_table(res: dict[str, Any]) -> str:
    """Table III: online F1, offline F1, success rate per mode (pooled over all streams), then by condition."""
    lines = ["World model component        F1 online  F1 offline  Success   (reports online/offline)",
             "---------------------------  ---------  ----------  -------"]
    for mode in res["modes"]:
        c = res["pooled"][mode]["all"]
        lines.append(f"{LABELS[mode]:27}  {100 * f1_score(c['on_correct'], c['on_reports'], c['found'], c['eois']):9.2f}  "
                     f"{100 * f1_score(c['off_correct'], c['off_reports'], c['off_found'], c['eois']):10.2f}  "
                     f"{100 * c['found'] / max(c['eois'], 1):7.2f}   ({c['on_reports']}/{c['off_reports']})")
    lines.append("")
    lines.append("by condition (F1 online / F1 offline / success, %)")
    head = "condition".ljust(12) + "".join(f"{LABELS[m][:24]:>26}" for m in res["modes"])
    lines.append(head)
    for cond in res["conditions"]:
        row = cond.ljust(12)
        for m in res["modes"]:
            c = res["pooled"][m][cond]
            row += (f"{100 * f1_score(c['on_correct'], c['on_reports'], c['found'], c['eois']):8.1f} /"
                    f"{100 * f1_score(c['off_correct'], c['off_reports'], c['off_found'], c['eois']):6.1f} /"
                    f"{100 * c['found'] / max(c['eois'], 1):6.1f}").rjust(26)
        lines.append(row)
    lines.append(f"({res['streams']} recorded flights; success = EOIs with a correct online report; F1 from "
                 f"pooled counts)")
    return "\n".join(lines) + "\n"


def add_worldmodel_parser(sub: argparse._SubParsersAction) -> None:
    """Add `worldmodel eval`."""
    wm = sub.add_parser("worldmodel", help="world-model evaluation on recorded GRiD observation streams")
    wsub = wm.add_subparsers(dest="action", required=True, metavar="ACTION")
    p = wsub.add_parser("eval", help="Table III: world reasoning only / naive accumulation / Bayesian filtering",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("50000..50003"),
                   help="evaluation seeds, A..B or a,b,c (default 50000..50003)")
    p.add_argument("--conditions", type=parse_conditions, default=",".join(f"{w}/{t}" for w, t in DEFAULT_CONDITIONS),
                   help="WEATHER/TIME list (default all six)")
    p.add_argument("--frames", type=int, default=None, help="cap on frames per flight (default: the time limit)")
    p.add_argument("--config", default="neusis", help="the preset or configuration file whose perception records "
                                                      "the streams (default neusis)")
    p.add_argument("--cache-dir", help="program cache folder (else $NEUSIS_CACHE_DIR, else cache/)")
    p.add_argument("--out", type=Path, default=Path("runs/worldmodel-eval"),
                   help="folder for streams/, reports/ and results (default runs/worldmodel-eval)")
    p.add_argument("--rerecord", action="store_true", help="record the streams again even if saved ones exist")
    p.add_argument("--datasets", help="comma list of recorded flights (`neusis run --record-frames`) to evaluate "
                                      "instead of the scripted flights of --seeds x --conditions")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    bad = [s for s in args.seeds if s not in EVALUATION_SEEDS]
    if bad:
        print(f"neusis: error: seed(s) {bad} are not evaluation seeds ({EVALUATION_SEEDS.start}-"
              f"{EVALUATION_SEEDS.stop - 1})", file=sys.stderr)
        return 2
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    conds = args.conditions
    t0 = time.perf_counter()
    streams = []
    try:
        datasets = [Dataset(Path(d)) for d in args.datasets.split(",")] if args.datasets else []
    except DatasetError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    for ds in datasets:
        streams.append(record_dataset(ds, config, log=sys.stderr, cache_dir=args.cache_dir))
    for seed in [] if datasets else args.seeds:  # recorded flights replace the scripted ones
        for w, t in conds:
            path = args.out / "streams" / (f"{seed}-{w}-{t}{'' if args.frames is None else f'-{args.frames}f'}"
                                           f"{'' if config.name == 'neusis' else '-' + config.name}.pkl")
            if path.is_file() and not args.rerecord:
                streams.append(Stream.load(path))
                continue
            s = record(seed, w, t, args.frames, config, log=sys.stderr, cache_dir=args.cache_dir)
            s.save(path)
            streams.append(s)
    res = evaluate(streams, out=args.out)
    table = format_table(res)
    sys.stdout.write(table)
    atomic_write_text(args.out / "results.txt", f"Table III (neusis worldmodel eval)\n\n{collect().markdown()}\n{table}")
    atomic_write_text(args.out / "results.json", json.dumps(res, indent=1) + "\n")
    print(f"wrote {args.out / 'results.txt'}, results.json, reports/ [{time.perf_counter() - t0:.0f} s]")
    return 0


def cmd_explain(args: argparse.Namespace) -> int:
    """`neusis explain PATH`: print why each report in a report file (or run directory) was made, and for a run
    directory with eois.json the stage at which each EOI was lost (`neusis.loss_analysis`)."""
    path = Path(args.path)
    stages = None
    if path.is_dir():
        stages = _eoi_stages(path / "eois.json", args.eoi)
        if stages is None:
            return 2
        path = path / "report.json"
    try:
        data = json.loads(path.read_text())
        if data.get("format") != "neusis-reports/1":
            raise ValueError("not a neusis-reports/1 file")
    except (OSError, ValueError) as exc:
        print(f"neusis: error: {path}: {exc}", file=sys.stderr)
        return 2
    if stages:
        print("== where each EOI stands (loss analysis)")
        print("\n".join(stages))
    for section in ("online", "withdrawn", "offline"):
        items = data.get(section, [])
        if section == "withdrawn" and not items:
            continue
        print(f"== {section} reports ({len(items)})" if section != "withdrawn" else f"== withdrawals ({len(items)})")
        for r in items:
            if args.eoi and r["eoi_id"] != args.eoi:
                continue
            rep = Report(r["eoi_id"], r["object_id"], r["x"], r["y"], r["z"], r["t"], r["probability"], r["kind"],
                         r.get("evidence", {}))
            print(rep.explain())
    return 0


def _eoi_stages(path: Path, eoi: str | None) -> list[str] | None:
    """Lines on each EOI's stage and trace from a run's eois.json ([] when there is none, as for a run without
    ground truth); None, after printing the error, when `eoi` is not one of the run's EOIs."""
    from .observers.eoi_trace import judge

    try:
        doc = json.loads(path.read_text())
        traces = doc["eois"]
        stages = judge(doc)
    except (OSError, ValueError, KeyError, TypeError):
        return []
    if eoi is not None and eoi not in {e["eoi"] for e in traces}:
        print(f"neusis: error: {path}: no EOI {eoi!r} (EOIs: {', '.join(e['eoi'] for e in traces)})", file=sys.stderr)
        return None
    out = []
    for e in traces:
        if eoi is not None and e["eoi"] != eoi:
            continue
        seen = (f"in view in {e['frames_in_view']} frames from t={e['first_in_view_t']:.1f} s, detected in "
                f"{e['frames_detected']}" if e["first_in_view_t"] is not None else "never in view")
        obj = (f"; object {e['object_id']} ({e['object_observations']} observations, {e['object_colour']} "
               f"{e['object_type']}, P(match) {e['object_p_match']:.2f}, at most {e['object_peak_p_match']:.2f})"
               if e.get("object_id") is not None else "; no object within the scoring radius")
        out.append(f"{e['eoi']} ({e['description']!r}, car {e['car']}, a {e['colour']} {e['type']}): "
                   f"{stages[e['eoi']]}\n    {seen}{obj}")
    return out


def add_explain_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("explain", help="why each EOI report was made (frames, observations, filter, probabilities)")
    p.add_argument("path", help="a run directory (its report.json) or a report file")
    p.add_argument("--eoi", help="only this EOI")
    p.set_defaults(func=cmd_explain)
