"""Where `neusis bench` flies its runs: local processes (the default) or tasks on a Ray cluster.

Every run is one `neusis run` process writing a run directory. A backend takes the runs still to fly
(`RunJob`) and reports each one's metrics as it ends, with its run directory filled under the bench
folder; a run that fails (a crash, a timeout, a Ray worker that died after its retries) is reported
with that status and the error, never dropped. The Ray backend ships the scenario and configuration
files to the task and the run directory back, so the cluster's nodes need the toolkit installed but no
shared file system. Another backend is one file: a factory marked `@bench_backend("name")` that
returns an object with `name` and `run` (`BenchBackend`), named to `neusis bench --backend-modules`.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

from mission.plugins import PluginError, Plugins, plugin

F = TypeVar("F", bound=Callable[..., Any])

#: Seconds a run that overran its timeout may take to end after SIGTERM (it needs about 2) before it is killed.
BENCH_STOP_WAIT_S = 30.0

#: Called as each run ends: its index in the list given to `run`, and its metrics (or a failure record).
Done = Callable[[int, dict[str, Any]], None]


class BackendError(RuntimeError):
    """A backend that cannot start (a package missing, a cluster out of reach): the message says which."""


@dataclass(frozen=True)
class RunJob:
    """One run of a bench: a configuration (preset name or file) on one scenario source, into `run_dir`."""

    config: str
    label: str
    source: tuple[str, ...]
    """`neusis run`'s scenario options: ("--scenario", PATH) or ("--seed", N, "--weather", W)."""
    run_dir: Path
    timeout_s: float
    cache_dir: str | None = None

    def command(self, config: str | None = None, source: Sequence[str] | None = None,
                run_dir: Path | None = None) -> list[str]:
        """The `neusis run` command line (this interpreter); the arguments replace the job's own paths."""
        cmd = [sys.executable, "-m", "neusis.cli", "run", *(self.source if source is None else source),
               "--config", self.config if config is None else config, "--out", str(run_dir or self.run_dir), "--quiet"]
        return cmd + (["--cache-dir", self.cache_dir] if self.cache_dir else [])


def bench_log(run_dir: Path) -> Path:
    """A bench run's console log: beside its run directory, which each attempt starts empty."""
    return run_dir.parent / f"{run_dir.name}.log"


def fly(cmd: list[str], run_dir: Path, timeout: float) -> dict[str, Any]:
    """Run `cmd` (a `neusis run --out run_dir`) in an emptied run directory and read the metrics it wrote;
    a crash or a timeout gives a record with that status."""
    from .runner import RunDirError, prepare_run_dir

    t0 = time.perf_counter()
    (run_dir / "bench.log").unlink(missing_ok=True)  # where earlier versions kept the log
    try:
        prepare_run_dir(run_dir, force=True)  # an unfinished attempt's files must never stand in for this one's
    except RunDirError as exc:
        return {"status": "crash", "returncode": None, "error": str(exc), "wall_s": time.perf_counter() - t0}
    metrics_path = run_dir / "metrics.json"
    rc: int | str
    with open(bench_log(run_dir), "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        try:
            rc = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.terminate()  # SIGTERM: the runner writes its final files (exit 143)
            try:
                proc.wait(BENCH_STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            rc = "timeout"
    if metrics_path.is_file():
        m = json.loads(metrics_path.read_text())
        if rc == "timeout":
            m["status"] = "timeout"
        return m
    return {"status": "crash" if rc != "timeout" else "timeout", "returncode": rc, "wall_s": time.perf_counter() - t0}


class BenchBackend(Protocol):
    """Flies runs and calls `done(index, metrics)` as each ends, for every job (failures included). On
    KeyboardInterrupt it stops the runs in flight, reports those that ended, and raises it again."""

    name: str

    def run(self, jobs: Sequence[RunJob], done: Done) -> None: ...


@dataclass
class LocalBackend:
    """Each run as a child process of this machine, `workers` at a time."""

    workers: int = 1
    name: str = "local"

    def run(self, jobs: Sequence[RunJob], done: Done) -> None:
        pool = ThreadPoolExecutor(max(1, self.workers))
        futures: dict[Future[dict[str, Any]], int] = {
            pool.submit(fly, j.command(), j.run_dir, j.timeout_s): k for k, j in enumerate(jobs)}
        pending = set(futures)
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    done(futures[f], f.result())
        except KeyboardInterrupt:
            pool.shutdown(wait=True, cancel_futures=True)  # running children got the signal too and end cleanly
            for f in pending:
                if f.done() and not f.cancelled() and f.exception() is None:
                    done(futures[f], f.result())
            raise
        pool.shutdown()


# ---------------------------------------------------------------------------------------------------- Ray

@dataclass(frozen=True)
class PackedJob:
    """A run as a Ray task gets it: the files it needs by content, not by path."""

    config: str
    """A preset name, or the configuration file's name (its stem names the run) when `config_text` is set."""
    config_text: str | None
    source: tuple[str, ...]
    scenario_text: str | None
    """The scenario file's text when `source` is ("--scenario", PATH)."""
    timeout_s: float
    cache_dir: str | None


@dataclass
class PackedRun:
    """What a Ray task sends back: the run's metrics, its run directory's files and its console log."""

    metrics: dict[str, Any]
    files: dict[str, bytes] = field(default_factory=dict)
    log: bytes = b""


def pack(job: RunJob) -> PackedJob:
    """`job` with its scenario and configuration files read in."""
    config_path = Path(job.config)
    is_file = config_path.suffix in (".toml", ".json") and config_path.is_file()
    scenario_text = None
    if job.source[:1] == ("--scenario",):
        try:
            scenario_text = Path(job.source[1]).read_text(encoding="utf-8")
        except OSError:
            scenario_text = None  # the run fails on the worker as it would here: recorded as a crash
    return PackedJob(config_path.name if is_file else job.config,
                     config_path.read_text(encoding="utf-8") if is_file else None,
                     job.source, scenario_text, job.timeout_s, job.cache_dir)


def fly_packed(job: PackedJob) -> PackedRun:
    """Fly one packed run in a temporary folder of this node and return what it wrote (a Ray task)."""
    with tempfile.TemporaryDirectory(prefix="neusis-run-") as tmp:
        root = Path(tmp)
        config = job.config
        if job.config_text is not None:
            config = str(root / job.config)
            Path(config).write_text(job.config_text, encoding="utf-8")
        source = list(job.source)
        if job.scenario_text is not None:
            source[1] = str(root / Path(job.source[1]).name)
            Path(source[1]).write_text(job.scenario_text, encoding="utf-8")
        run_dir = root / "run"
        cmd = RunJob(config, "", tuple(source), run_dir, job.timeout_s, job.cache_dir).command()
        metrics = fly(cmd, run_dir, job.timeout_s)
        files = {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}
        log = bench_log(run_dir)
        return PackedRun(metrics, files, log.read_bytes() if log.is_file() else b"")


def unpack(run: PackedRun, run_dir: Path) -> dict[str, Any]:
    """Write a task's run directory and log under the bench folder; its metrics."""
    from .runner import prepare_run_dir

    prepare_run_dir(run_dir, force=True)
    for name, data in run.files.items():
        path = run_dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    bench_log(run_dir).write_bytes(run.log)
    return run.metrics


@dataclass
class RayBackend:
    """Each run as a Ray task of one CPU on the cluster at `address` (None: a local Ray instance of `workers`
    CPUs). A task whose worker dies, or that raises, is retried `retries` times, then recorded as a crash."""

    address: str | None = None
    workers: int = 1
    retries: int = 2
    task: Callable[[PackedJob], PackedRun] = fly_packed
    """The task's function (a test may give one that dies)."""
    name: str = "ray"

    def _init(self) -> Any:
        try:
            import ray
        except ImportError as exc:
            raise BackendError("--backend ray needs the `ray` package: pip install -e '.[distributed]' "
                               f"({exc})") from exc
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": "warning",
                                      "log_to_driver": False}
            if self.address is None:
                kwargs["num_cpus"] = max(1, self.workers)
            try:
                ray.init(address=self.address, **kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise BackendError(f"--backend ray: cannot start or reach Ray at {self.address or 'a local instance'}: "
                                   f"{exc}") from exc
        return ray

    def run(self, jobs: Sequence[RunJob], done: Done) -> None:
        if not jobs:
            return
        ray = self._init()
        remote = ray.remote(num_cpus=1, max_retries=self.retries, retry_exceptions=True)(self.task)
        refs = {remote.remote(pack(j)): k for k, j in enumerate(jobs)}
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    k = refs.pop(ref)
                    done(k, self._collect(ray, ref, jobs[k]))
        except KeyboardInterrupt:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise

    def _collect(self, ray: Any, ref: Any, job: RunJob) -> dict[str, Any]:
        """The metrics of a finished task, its run directory written; a task that failed for good is a crash
        record naming the error."""
        try:
            packed = ray.get(ref)
        except ray.exceptions.RayError as exc:
            cause = getattr(exc, "cause", None)  # a RayTaskError's exception in the task
            what = f"{type(cause).__name__}: {cause}" if cause is not None else _first_line(str(exc))
            error = f"ray task failed after {self.retries} retries: {type(exc).__name__} ({what})"
            job.run_dir.mkdir(parents=True, exist_ok=True)
            bench_log(job.run_dir).write_text(str(exc) + "\n", encoding="utf-8")
            return {"status": "crash", "returncode": None, "error": error}
        return unpack(packed, job.run_dir)


def _first_line(text: str) -> str:
    """The first non-empty line of `text` without terminal colour codes."""
    plain = re.sub(r"\x1b\[[0-9;]*m", "", text)
    return next((line.strip() for line in plain.splitlines() if line.strip()), "")


#: The modules searched for backends; `--backend-modules` adds a user's own.
BACKEND_MODULES = ("neusis.bench_backends",)


def bench_backend(name: str) -> Callable[[F], F]:
    """Mark `factory(workers: int, address: str | None) -> BenchBackend` as the backend called `name`."""
    return plugin("bench-backend", name)


@bench_backend("local")
def local_backend(workers: int = 1, address: str | None = None) -> BenchBackend:
    """Each run a child process of this machine, --workers at a time (the default)."""
    if address is not None:
        raise BackendError("--address is for --backend ray (the local backend runs on this machine)")
    return LocalBackend(workers)


@bench_backend("ray")
def ray_backend(workers: int = 1, address: str | None = None) -> BenchBackend:
    """Each run a Ray task on the cluster at --address, or on a local Ray instance of --workers CPUs."""
    return RayBackend(address, workers)


def backends(extra: Sequence[str] = ()) -> Plugins:
    """The bench backends in this module and in the `extra` modules."""
    return Plugins.discover("bench-backend", (*BACKEND_MODULES, *extra))


def make_backend(name: str, workers: int = 1, address: str | None = None, extra: Sequence[str] = ()) -> BenchBackend:
    """The backend called `name` (found in this module and `extra`); an unknown name, a module that cannot be
    imported or bad options are a BackendError."""
    try:
        return backends(extra).create(name, workers=workers, address=address)
    except PluginError as exc:
        raise BackendError(f"--backend: {exc}") from exc


__all__ = ["BACKEND_MODULES", "BENCH_STOP_WAIT_S", "BackendError", "BenchBackend", "LocalBackend", "PackedJob",
           "PackedRun", "RayBackend", "RunJob", "backends", "bench_backend", "bench_log", "fly", "fly_packed",
           "make_backend", "pack", "unpack"]
