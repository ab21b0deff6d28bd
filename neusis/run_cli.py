"""`neusis run` (one mission) and `neusis bench` (scenarios x configurations, in parallel processes)."""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mission import EVALUATION_SEEDS, GeneratorRequest, ScenarioError, atomic_write_text, generate_scenario, load_scenario

from .arguments import TIMES_OF_DAY, WEATHERS, parse_seeds
from .bench_backends import BackendError, RunJob, make_backend
from .bench_runs import COMPLETE, bench_run, finished_metrics
from .observers.rerun_recording import RerunUnavailable
from .bench_stats import METRICS, bound_table, columns, fmt_mean, mean_ci, paired_table
from .provenance import collect
from .reason_cli import add_llm_options, llm_settings
from .run_config import PRESETS, ConfigError, RunConfig, load_config
from .suites import Suite, SuiteError, get_suite, write_suite
from .bench_figures import write_figures
from .loss_analysis import loss_table
from .reliability import calibration_table
from .tables import TABLES, Table, side_by_side, table


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The scenario of --scenario FILE, or generated from --seed (with --weather, --time-of-day)."""
    if args.scenario:
        return load_scenario(args.scenario)
    return generate_scenario(GeneratorRequest(seed=args.seed, weather=args.weather or "clear",
                                              time_of_day=args.time_of_day or "day"))


def _with_llm(config: RunConfig, args: argparse.Namespace) -> RunConfig:
    if args.llm is None:
        return config
    return config.model_copy(update={"llm": llm_settings(args)})


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """--scenario FILE | --seed N [--weather W] [--time-of-day T]: what `scenario_from_args` reads."""
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", help="a scenario file")
    src.add_argument("--seed", type=int, help="generate the scenario of this seed")
    p.add_argument("--weather", choices=WEATHERS, help="with --seed")
    p.add_argument("--time-of-day", choices=TIMES_OF_DAY, help="with --seed")


def _output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="run directory (new or empty; see --force)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier run in --out: its files are deleted first (a directory that holds no "
                        "run is still refused)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    p.add_argument("--rerun", metavar="FILE.rrd", help="also log the mission to a Rerun recording (frames, boxes, "
                   "depth, pose, trajectory, observations, reports, belief map, plan) for the Rerun viewer; needs "
                   "the `rerun` extra")


def rerun_observers(args: argparse.Namespace) -> list[Any]:
    """The Rerun recorder that `--rerun FILE.rrd` asks for, or none (RerunUnavailable without `rerun-sdk`, a
    ValueError for a path that is not .rrd)."""
    if not args.rerun:
        return []
    from .observers.rerun_recording import RerunRecorder

    return [RerunRecorder(Path(args.rerun))]


def add_run_parsers(sub: argparse._SubParsersAction) -> None:
    """Add `run` and `bench`."""
    p = sub.add_parser("run", help="fly one mission in the built-in simulator and write a run directory",
                       description="Fly a whole mission (GRiD, world model, planner) in the built-in simulator, "
                                   "offline. The run directory gets scenario.json, config.json, events.jsonl, "
                                   "report.json, metrics.json, trajectory.png and frames.png. Exit code: 0 when "
                                   "the mission ended (time limit or every EOI reported), 1 on an error, 2 on bad "
                                   "input (a non-empty --out without --force included), 130 after SIGINT and 143 "
                                   "after SIGTERM (metrics.json status 'interrupted').")
    add_scenario_options(p)
    p.add_argument("--config", default="neusis", help=f"preset ({', '.join(PRESETS)}) or a .toml/.json file "
                                                      "(default neusis)")
    add_llm_options(p, default=None)
    p.add_argument("--cache-dir", help="program cache folder (else $NEUSIS_CACHE_DIR, else cache/)")
    p.add_argument("--record-frames", metavar="DATASET",
                   help="also record every frame the agent sees (RGB, depth, poses, time; segmentation and truth "
                        "when the world has them) as a dataset folder, for `neusis replay`")
    _output_options(p)
    p.set_defaults(func=cmd_run)

    r = sub.add_parser("replay", help="run GRiD and the world model over a recorded dataset and score them",
                       description="The paper's offline evaluation: serve a dataset's frames (recorded by `neusis "
                                   "run --record-frames`) in order to GRiD and the world model of a configuration, "
                                   "and score the reports online (every report) and offline (the final one per "
                                   "EOI). The flight is the recorded one: the planner's commands are ignored. "
                                   "Writes a run directory as `neusis run` does.")
    r.add_argument("dataset", help="a dataset folder")
    r.add_argument("--config", default="neusis", help="preset or a .toml/.json file (default neusis)")
    r.add_argument("--scenario", help="search another scenario's EOIs in the same frames (its world must be the "
                                      "recorded one; default: the recorded scenario)")
    add_llm_options(r, default=None)
    r.add_argument("--cache-dir", help="program cache folder (else $NEUSIS_CACHE_DIR, else cache/)")
    _output_options(r)
    r.set_defaults(func=cmd_replay)

    b = sub.add_parser("bench", help="run scenarios x configurations and tabulate the paper's columns",
                       description="Every scenario x configuration as its own `neusis run` process (a crash or a "
                                   "timeout is recorded and the rest go on); finished runs are skipped, so an "
                                   "interrupted bench resumes. Writes results.csv and results.md.")
    src = b.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenarios", help="a folder of scenario files")
    src.add_argument("--suite", help="a named suite of neusis/suites.toml (`neusis suite list`): its scenarios are "
                                     "written to OUT/scenarios and checked against the suite's digests")
    src.add_argument("--seeds", type=parse_seeds, help="evaluation seeds, A..B or a,b,c")
    b.add_argument("--weather", default="clear", help="comma list of weathers, crossed with --seeds (default clear)")
    b.add_argument("--configs", help="comma list of presets or files (default baseline,neusis)")
    b.add_argument("--table", type=int, choices=sorted(TABLES), help="the rows of one of the paper's tables (1-4) as "
                   "the configurations; results.md shows them beside the paper's numbers")
    b.add_argument("--out", required=True)
    b.add_argument("--workers", type=int, default=1, help="runs at a time (local backend), or the CPUs of the local Ray "
                   "instance that --backend ray starts without --address (default 1)")
    b.add_argument("--backend", default="local", help="where the runs fly: `local` processes (default), `ray` tasks "
                   "on a Ray cluster (the `distributed` extra), or a backend of --backend-modules")
    b.add_argument("--backend-modules", type=lambda v: [m.strip() for m in v.split(",") if m.strip()], default=[],
                   help="comma list of modules with more backends (`neusis.bench_backends.bench_backend`)")
    b.add_argument("--address", help="with --backend ray: the cluster to join (`auto`, HOST:PORT or ray://HOST:PORT); "
                   "default: start a local Ray instance")
    b.add_argument("--timeout", type=float, default=900.0, help="seconds per run before it is killed")
    b.add_argument("--cache-dir")
    b.set_defaults(func=cmd_bench)


def cmd_run(args: argparse.Namespace) -> int:
    from .runner import MissionRunner, RunDirError, prepare_run_dir

    out = Path(args.out)
    try:
        config = _with_llm(load_config(args.config), args)
        scenario = scenario_from_args(args)
        prepare_run_dir(out, args.force, keep=[Path(args.cache_dir)] if args.cache_dir else [])
    except (ConfigError, ScenarioError, RunDirError, ValueError, OSError) as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    env, observers = None, []
    if args.record_frames:
        from sim.dataset import DatasetError

        from .agent import make_environment
        from .observers.recording import FrameRecorder

        try:
            env = make_environment(config, scenario)
        except ConfigError as exc:
            print(f"neusis: error: {exc}", file=sys.stderr)
            return 2
        try:
            observers = [FrameRecorder(Path(args.record_frames), env)]
        except DatasetError as exc:
            env.close()
            print(f"neusis: error: {exc}", file=sys.stderr)
            return 2
    try:
        observers += rerun_observers(args)
    except (RerunUnavailable, ValueError, OSError) as exc:
        if env is not None:
            env.close()
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    runner = MissionRunner(scenario, config, out, args.cache_dir, progress=None if args.quiet or args.json else sys.stderr,
                           env=env, extra_observers=observers)
    try:
        metrics = runner.run()
    finally:
        if env is not None:
            env.close()
    return _summary(args, runner, metrics, out)


def cmd_replay(args: argparse.Namespace) -> int:
    from sim.dataset import END, Dataset, DatasetError
    from sim.replay import replay_environment, replay_scenario

    from .runner import MissionRunner, RunDirError, prepare_run_dir

    out = Path(args.out)
    try:
        config = _with_llm(load_config(args.config), args)
        dataset = Dataset(Path(args.dataset))
        scenario = replay_scenario(dataset, load_scenario(args.scenario) if args.scenario else None)
        size = (dataset.camera.intrinsics.width, dataset.camera.intrinsics.height)
        if size != (config.width, config.height):
            raise ConfigError(f"{args.dataset}: frames are {size[0]}x{size[1]}, configuration {config.name!r} expects "
                              f"{config.width}x{config.height}")
        prepare_run_dir(out, args.force, keep=[Path(args.cache_dir)] if args.cache_dir else [])
    except (ConfigError, ScenarioError, RunDirError, DatasetError, ValueError, OSError) as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    if dataset.end is None:
        print(f"neusis: warning: {args.dataset} has no {END}: the recording was cut short after "
              f"{len(dataset)} frames", file=sys.stderr)
    try:
        observers = rerun_observers(args)
    except (RerunUnavailable, ValueError, OSError) as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    runner = MissionRunner(scenario, config, out, args.cache_dir, progress=None if args.quiet or args.json else sys.stderr,
                           env=replay_environment(dataset), extra_observers=observers)
    return _summary(args, runner, runner.run(), out)


def _summary(args: argparse.Namespace, runner: Any, metrics: dict[str, Any], out: Path) -> int:
    """Print the run's summary (or its metrics with --json) and return its exit code."""
    if args.json:
        print(json.dumps(metrics, indent=2))
    elif not args.quiet:
        tail = (f"{metrics['mission_time_s']:.0f} s simulated in {metrics['wall_s']:.0f} s, "
                f"{metrics['koz_violations']} KOZ violations")
        if metrics.get("scored"):
            times = ", ".join("-" if t is None else f"{t:.0f} s" for t in metrics["search_time_s"][:metrics["eois"]])
            n_back = metrics["online"].get("withdrawn", 0)
            withdrawn = f", {n_back} report{'s' if n_back != 1 else ''} withdrawn" if n_back else ""
            print(f"{metrics['status']}: {sum(metrics['found'].values())}/{metrics['eois']} EOIs found (success "
                  f"{metrics['success_rate']:.2f}), F1 online {metrics['online']['f1']:.2f} / offline "
                  f"{metrics['offline']['f1']:.2f}, search times {times}{withdrawn}; {tail}")
        else:
            print(f"{metrics['status']}: not scored (the scenario has no ground truth for every EOI); {tail}")
        print(f"picture: {out / 'trajectory.png'}  (frames: {out / 'frames.png'}; explain: neusis explain {out})")
    if metrics.get("status") == "error" and metrics.get("error"):
        print(f"neusis: error: {metrics['error']}", file=sys.stderr)  # also in metrics.json and events.jsonl
    return runner.exit_code(metrics)


# ------------------------------------------------------------------------------------------- bench

EXTRA = columns("in view", "path efficiency", "wall ms/step")
COLUMNS = columns("F1 offline", "F1 online", "success", *(f"search {i + 1}" for i in range(4)), "KOZ violations",
                  "wall s")


def cmd_bench(args: argparse.Namespace) -> int:
    if args.table is not None and args.configs is not None:
        print("neusis: error: --table gives the configurations (its rows' presets): leave out --configs", file=sys.stderr)
        return 2
    paper = table(args.table) if args.table is not None else None
    try:
        configs = (paper.presets if paper is not None else
                   [c.strip() for c in (args.configs or "baseline,neusis").split(",") if c.strip()])
        for c in configs:
            load_config(c)
    except ConfigError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    try:
        backend = make_backend(args.backend, args.workers, args.address, args.backend_modules)
    except BackendError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    jobs: list[RunJob] = []
    suite = None
    if args.suite:
        try:
            suite = get_suite(args.suite)
            files = write_suite(suite, Path(args.out) / "scenarios")
        except SuiteError as exc:
            print(f"neusis: error: {exc}", file=sys.stderr)
            return 2
        sources = [(f.stem, ["--scenario", str(f.resolve())]) for f in files]
    elif args.scenarios:
        files = sorted(Path(args.scenarios).glob("*.json"))
        if not files:
            print(f"neusis: error: no scenario files in {args.scenarios}", file=sys.stderr)
            return 2
        sources = [(f.stem, ["--scenario", str(f.resolve())]) for f in files]
    else:
        bad = [s for s in args.seeds if s not in EVALUATION_SEEDS]
        if bad:
            print(f"neusis: error: {bad} are not evaluation seeds", file=sys.stderr)
            return 2
        sources = [(f"{s}-{w}", ["--seed", str(s), "--weather", w]) for s in args.seeds
                   for w in args.weather.split(",")]
    out = Path(args.out)
    seen: set[tuple[str, str]] = set()
    for label, src in sources:
        for c in configs:
            where = (Path(c).stem, label)
            if where in seen:
                print(f"neusis: error: two runs would share the directory runs/{where[0]}/{where[1]} (a repeated "
                      f"seed or two configurations with the same name)", file=sys.stderr)
                return 2
            seen.add(where)
            jobs.append(RunJob(c, label, tuple(src), out / "runs" / where[0] / label, args.timeout, args.cache_dir))

    results: list[dict[str, Any] | None] = [None] * len(jobs)
    todo = []
    for k, job in enumerate(jobs):
        m = finished_metrics(job.run_dir)
        if m is None:
            todo.append(k)
        else:
            results[k] = bench_run(m, job.run_dir, job.config, job.label, resumed=True)

    def done(i: int, m: dict[str, Any]) -> None:
        job = jobs[todo[i]]
        print(f"bench: {job.config} on {job.label}: {m.get('status')} (success "
              f"{m.get('success_rate', float('nan')):.2f}, {m.get('wall_s', 0):.0f} s)", file=sys.stderr, flush=True)
        results[todo[i]] = bench_run(m, job.run_dir, job.config, job.label)

    t0 = time.perf_counter()
    try:
        backend.run([jobs[k] for k in todo], done)
    except KeyboardInterrupt:
        finished = [r for r in results if r is not None]
        write_bench(finished, configs, out, suite, paper)
        print(f"bench: interrupted after {len(finished)} of {len(jobs)} runs; rerun the same command to resume",
              file=sys.stderr)
        return 130
    except BackendError as exc:
        print(f"neusis: error: {exc}", file=sys.stderr)
        return 2
    finished = [r for r in results if r is not None]
    write_bench(finished, configs, out, suite, paper)
    print((out / "results.md").read_text())
    print(f"bench: {len(finished)} runs in {time.perf_counter() - t0:.0f} s ({backend.name} backend); "
          f"{out / 'results.csv'}, {out / 'results.md'}")
    return 0


def _scored(run: dict[str, Any]) -> bool:
    """A run that reached its end and was scored (the ones the tables average)."""
    return run.get("status") in COMPLETE and run.get("scored", True)


def _table(results: list[dict[str, Any]], configs: Sequence[str],
           cols: Sequence[tuple[str, Any]]) -> list[str]:
    """Markdown: per configuration, its scored runs (and failed ones) and each column's mean ± 95 % interval."""
    lines = ["| config | runs | " + " | ".join(name for name, _ in cols) + " |", "|---|---|" + "---|" * len(cols)]
    for c in configs:
        rows = [r for r in results if r["config_name"] == c]
        good = [r for r in rows if _scored(r)]
        cells = []
        for _, f in cols:
            m, h, n = mean_ci([f(r) for r in good])
            cells.append(fmt_mean(m, h, n) + (f" (n={n})" if 0 < n != len(good) else ""))
        failed = len(rows) - len(good)
        lines.append(f"| {c} | {len(good)}{f' (+{failed} failed)' if failed else ''} | " + " | ".join(cells) + " |")
    return lines


def write_bench(results: list[dict[str, Any]], configs: Sequence[str], out: Path, suite: Suite | None = None,
                paper: Table | None = None) -> None:
    """results.csv (one row per run) and results.md (its provenance: date, machine, code, command, suite; then
    the mean and 95 % interval per configuration; with `paper`, that table beside the paper's numbers)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    every = [*COLUMNS, *((n, f) for n, f in METRICS.items() if n not in dict(COLUMNS))]
    w.writerow(["config", "scenario", "status", *[name for name, _ in every]])
    for r in results:
        ok = _scored(r)
        w.writerow([r["config_name"], r["scenario"], r.get("status"),
                    *[(f"{f(r):.3f}" if ok and f(r) is not None else "") for _, f in every]])
    atomic_write_text(out / "results.csv", buf.getvalue())
    about = [f"Suite `{suite.name}` version {suite.version}, {len(suite.entries)} scenarios ({suite.description}).",
             ""] if suite is not None else []
    done = [r for r in results if _scored(r)]
    lines = ["# neusis bench", "", collect().markdown(), *about, *_table(results, configs, COLUMNS), "",
             "Mean ± 95 % interval (t) over runs; search times over the runs that found that many EOIs (n).", "",
             "Beside the paper's metrics, those of today's aerial-search benchmarks (UAV-ON, FlySearch): the share "
             "of EOIs whose car was ever in view (an upper bound on success for the perception), path efficiency "
             "(success weighted by the oracle bound's flight time over ours, as SPL) and wall time per simulated "
             "step.", "", *_table(results, configs, EXTRA),
             "", *loss_table(done, configs), "", *calibration_table(done, configs), "", *bound_table(done, configs), "",
             *paired_table(done, configs)]
    if paper is not None:
        lines += ["", *side_by_side(paper, done)]
    figures = write_figures(done, configs, out)
    if figures:
        lines += ["", "Figures: " + ", ".join(f"[{p.name}]({p.name})" for p in figures) + " (success and offline F1 "
                  "per condition; EOIs found against time with the oracle bound; P(match) reliability; every run's "
                  "trajectory)."]
    atomic_write_text(out / "results.md", "\n".join(lines) + "\n")
