"""The mission runner (`neusis run`), its configurations, and `neusis bench`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mission import GeneratorRequest, generate_scenario, save_scenario
from neusis.cli import main
from neusis.bench_stats import mean_ci
from neusis.run_cli import write_bench
from neusis.run_config import PRESETS, ConfigError, RunConfig, load_config
from neusis.runner import MissionRunner, prepare_run_dir


def short(seed: int = 50000, limit_s: float = 12.0):
    s = generate_scenario(GeneratorRequest(seed=seed))
    return s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})})


# ----------------------------------------------------------------------------------------- configs

def test_presets_are_the_papers_rows() -> None:
    b, n = PRESETS["baseline"], PRESETS["neusis"]
    assert (b.perception, b.projection, b.tracking, b.worldmodel.mode, b.planner) == (
        "weak", "bbox_center", False, "none", "lawnmower")
    assert (n.perception, n.projection, n.tracking, n.worldmodel.mode) == ("default", "pointcloud", True, "bayesian")
    assert b.tool_config().backends["find"] == "classical" and b.tool_config().backends["track"] == "none"
    assert PRESETS["oracle"].tool_config().options["find/oracle"] == {"report_radius_m": 25.0, "measure": "ground"}


def test_config_files_toml_and_json_with_a_preset_base(tmp_path: Path) -> None:
    (tmp_path / "mine.toml").write_text('preset = "baseline"\ncamera_hz = 4.0\n[worldmodel]\nreport_threshold = 0.8\n')
    c = load_config(str(tmp_path / "mine.toml"))
    assert c.name == "mine" and c.perception == "weak" and c.camera_hz == 4.0 and c.worldmodel.report_threshold == 0.8
    (tmp_path / "j.json").write_text(json.dumps({"worldmodel": {"mode": "naive"}}))
    assert load_config(str(tmp_path / "j.json")).worldmodel.mode == "naive"
    (tmp_path / "bad.toml").write_text('camera_hz = "fast"\n')
    with pytest.raises(ConfigError, match="bad.toml: camera_hz"):
        load_config(str(tmp_path / "bad.toml"))
    (tmp_path / "typo.toml").write_text('perceptoin = "weak"\n')
    with pytest.raises(ConfigError, match="perceptoin"):
        load_config(str(tmp_path / "typo.toml"))
    with pytest.raises(ConfigError, match="unknown configuration 'nope'"):
        load_config("nope")


# ------------------------------------------------------------------------------------------ runner

@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("run")
    # 30 s: SNaC hovers when no AOI can be reached within the time left, and the nearest is 15 s away
    metrics = MissionRunner(short(limit_s=30.0), PRESETS["neusis"], out, cache_dir=str(out / "cache")).run()
    return out, metrics


def test_a_run_leaves_every_file(run_dir) -> None:
    out, metrics = run_dir
    for name in ("scenario.json", "config.json", "events.jsonl", "report.json", "metrics.json", "eois.json",
                 "trajectory.png", "frames.png"):
        assert (out / name).is_file(), name
    assert metrics["status"] in ("time_limit", "all_reported") and metrics["frames"] >= 20
    assert json.loads((out / "metrics.json").read_text()) == metrics
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = {e["event"] for e in events}
    assert {"program", "start", "plan", "frame", "end"} <= kinds
    assert [e["t"] for e in events if e["event"] == "frame"][:3] == [0.5, 1.0, 1.5]  # 2 Hz of simulated time
    report = json.loads((out / "report.json").read_text())
    assert report["format"] == "neusis-reports/1" and isinstance(report["offline"], list)
    assert metrics["koz_violations"] == 0 and metrics["path_length_m"] > 30
    assert set(metrics["component_share"]) == {"render", "tools", "sandbox", "world_model", "planning"}
    assert abs(sum(metrics["component_share"].values()) - 1) < 0.01
    rss = metrics["peak_rss_mb"]  # both processes were read before the worker stopped
    assert 50 < rss["main"] < 8192 and 50 < rss["worker"] < 8192 and rss["total"] == round(rss["main"] + rss["worker"], 1)
    cpu = metrics["cpu_s"]  # so was their CPU time: the worker ran the tools, this process rendered
    assert cpu["main"] > 0 and cpu["worker"] > 0 and abs(cpu["total"] - cpu["main"] - cpu["worker"]) < 0.02
    cores = os.cpu_count() or 1  # this process's time is the mission's (this process ran other tests before),
    assert cpu["main"] < metrics["wall_s"] * cores + 5 and cpu["worker"] < metrics["wall_s"] * cores + 10  # + start
    assert 0 <= cpu["kernel"] <= cpu["total"]
    tools = metrics["tool_s"]  # the tools component split by tool (the default programs call all six)
    assert set(tools) == {"find", "segment", "project_to_3d", "classify_object_attributes", "classify_object_types",
                          "track"} and tools["find"] == max(tools.values())  # CarNet: in find, or find waits for it
    assert sum(tools.values()) <= metrics["component_s"]["tools"] + 0.05
    tracking = metrics["tracking"]  # every observation of every frame was scored against the true cars
    assert tracking["obs"] == sum(e["observations"] for e in events if e["event"] == "frame") > 0
    assert 0 < tracking["matched"] <= tracking["obs"] and tracking["with_id"] <= tracking["obs"]


def test_stopping_a_run_still_leaves_final_files(tmp_path: Path) -> None:
    ticks = {"n": 0}

    def stop() -> bool:
        ticks["n"] += 1
        return ticks["n"] > 6

    metrics = MissionRunner(short(limit_s=300), PRESETS["baseline"], tmp_path, cache_dir=str(tmp_path / "c"),
                            should_stop=stop).run()
    assert metrics["status"] == "interrupted" and metrics["mission_time_s"] <= 4.0
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "interrupted"
    assert json.loads((tmp_path / "report.json").read_text())["format"] == "neusis-reports/1"
    last = (tmp_path / "events.jsonl").read_text().splitlines()[-1]
    assert json.loads(last)["event"] == "end"


TESTS = Path(__file__).resolve().parent
#: From the signal to the process's exit, at most: about 2.5 s measured on an idle machine (the 0.5 s stop deadline,
#: the final files, the sandbox's teardown), the rest is slack for a loaded one; the slow tick would hold it 300 s.
STOP_WITHIN_S = 8.0


def _frame_files(pid: int) -> set[str]:
    """The /dev/shm frame files a process holds open (its sandbox's frame buffer)."""
    out = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = str(fd.readlink())
        except OSError:
            continue
        if "neusis-frame-" in target:
            out.add(target)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("slow, sig", [("test-slow-sleep", signal.SIGTERM), ("test-slow-spin", signal.SIGTERM),
                                       ("test-slow-sleep", signal.SIGINT)])
def test_a_signal_during_a_slow_tick_ends_the_run_within_the_deadline(tmp_path: Path, slow: str,
                                                                      sig: signal.Signals) -> None:
    """A tick that never ends (asleep in a blocking call, or spinning in Python) cannot hold a signal off: the run
    exits 128 + the signal (143, 130) within STOP_WITHIN_S, metrics.json says interrupted, and its sandbox's
    frame file is gone."""
    scen, out = tmp_path / "s.json", tmp_path / "run"
    save_scenario(short(limit_s=300), scen)
    (tmp_path / "slow.toml").write_text(f'preset = "baseline"\nplugins = ["slow_run_plugins"]\n'
                                        f'observers = ["{slow}"]\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "neusis.cli", "run", "--scenario", str(scen), "--config",
                             str(tmp_path / "slow.toml"), "--out", str(out), "--quiet", "--cache-dir",
                             str(tmp_path / "c")], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "slow-tick-began").is_file() and proc.poll() is None:
        time.sleep(0.1)
    assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
    frames = _frame_files(proc.pid)
    time.sleep(0.3)  # well inside the slow tick
    t0 = time.perf_counter()
    proc.send_signal(sig)
    try:
        rc = proc.wait(60)
    finally:
        proc.kill()
    stopped_s = time.perf_counter() - t0
    assert rc == 128 + sig, proc.stderr.read() if proc.stderr else ""
    assert stopped_s < STOP_WITHIN_S, f"{sig.name} took {stopped_s:.2f} s"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["frames"] == 1
    assert json.loads((out / "events.jsonl").read_text().splitlines()[-1]) == {
        "event": "end", "t": 0.5, "status": "interrupted", "reason": sig.name, "error": None}
    assert (out / "report.json").is_file() and (out / "trajectory.png").is_file()
    assert frames and not any(Path(f).exists() for f in frames), frames


@pytest.mark.slow
def test_sigterm_on_the_cli_leaves_valid_files(tmp_path: Path) -> None:
    scen = tmp_path / "s.json"
    save_scenario(short(limit_s=300), scen)
    proc = subprocess.Popen([sys.executable, "-m", "neusis.cli", "run", "--scenario", str(scen), "--config", "baseline",
                             "--out", str(tmp_path / "run"), "--quiet", "--cache-dir", str(tmp_path / "c")])
    deadline = time.time() + 120
    while time.time() < deadline and not (tmp_path / "run" / "events.jsonl").is_file():
        time.sleep(0.2)
    while time.time() < deadline:
        text = (tmp_path / "run" / "events.jsonl").read_text()
        if text.count('"event": "frame"') >= 3:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(60) == 143  # 128 + SIGTERM: an interrupted run is no success
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["frames"] >= 3
    assert (tmp_path / "run" / "trajectory.png").is_file()


def test_a_non_empty_run_directory_is_refused(tmp_path: Path, capsys) -> None:
    """An earlier run's files would be mixed with the new run's: without --force nothing is run or changed; --force
    replaces only a run directory, and never one holding the program cache."""
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "metrics.json").write_text('{"status": "time_limit"}\n')
    (earlier / "frames.png").write_bytes(b"old")
    args = ["run", "--seed", "50000", "--config", "baseline", "--quiet", "--out"]
    assert main([*args, str(earlier)]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--force" in err and len(err.strip().splitlines()) == 1
    assert (earlier / "frames.png").read_bytes() == b"old"
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    assert main([*args, str(mine), "--force"]) == 2
    assert "not a run directory" in capsys.readouterr().err and (mine / "notes.txt").read_text() == "keep me"
    (earlier / "cache").mkdir()
    assert main([*args, str(earlier), "--force", "--cache-dir", str(earlier / "cache")]) == 2
    assert "would delete" in capsys.readouterr().err
    assert (earlier / "frames.png").read_bytes() == b"old" and (earlier / "cache").is_dir()
    (tmp_path / "file").write_text("x")
    assert main([*args, str(tmp_path / "file")]) == 2
    assert "not a directory" in capsys.readouterr().err
    prepare_run_dir(tmp_path / "new" / "run", force=True)  # a new directory needs no --force, and takes it
    assert (tmp_path / "new" / "run").is_dir()


def test_force_replaces_an_earlier_run(tmp_path: Path, capsys) -> None:
    scen = tmp_path / "s.json"
    save_scenario(short(limit_s=2), scen)
    out = tmp_path / "r"
    out.mkdir()
    (out / "metrics.json").write_text('{"status": "time_limit"}\n')
    (out / "stale.png").write_bytes(b"old")
    (out / "plugin-output").mkdir()
    assert main(["run", "--scenario", str(scen), "--config", "baseline", "--out", str(out), "--quiet", "--force",
                 "--cache-dir", str(tmp_path / "c")]) == 0
    assert not (out / "stale.png").exists() and not (out / "plugin-output").exists()
    assert json.loads((out / "metrics.json").read_text())["frames"] == 4


def test_cli_run_prints_a_summary_and_the_picture(tmp_path: Path, capsys) -> None:
    scen = tmp_path / "s.json"
    save_scenario(short(limit_s=5), scen)
    assert main(["run", "--scenario", str(scen), "--config", "baseline", "--out", str(tmp_path / "r"),
                 "--cache-dir", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "EOIs found" in out and "trajectory.png" in out
    assert main(["run", "--seed", "50000", "--config", "nope", "--out", str(tmp_path / "x")]) == 2


def test_a_run_that_fails_says_why_on_the_console(tmp_path: Path, capsys) -> None:
    """An environment option the simulator refuses ends the run as an error, and the console names it."""
    scen, config = tmp_path / "s.json", tmp_path / "bad.toml"
    save_scenario(short(limit_s=2), scen)
    config.write_text('preset = "baseline"\nname = "bad"\n'
                      'environment_options = { navigation_error = { position_sd = 1.5 } }\n')
    assert main(["run", "--scenario", str(scen), "--config", str(config), "--out", str(tmp_path / "r"),
                 "--cache-dir", str(tmp_path / "c")]) == 1
    captured = capsys.readouterr()
    assert captured.out.startswith("error:")
    assert "navigation_error.position_sd" in captured.err and "Extra inputs are not permitted" in captured.err
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["status"] == "error"


# ------------------------------------------------------------------------------------------ bench

def test_mean_and_interval() -> None:
    m, h, n = mean_ci([1.0, 2.0, 3.0, None])
    assert (m, n) == (2.0, 3) and h == pytest.approx(4.30 * 1.0 / 3 ** 0.5)
    assert mean_ci([])[2] == 0


def test_bench_tables_have_the_papers_columns(tmp_path: Path) -> None:
    base = {"offline": {"f1": 0.5}, "online": {"f1": 0.25}, "success_rate": 0.5, "search_time_s": [10.0, None, None, None],
            "koz_violations": 0, "wall_s": 30.0, "status": "time_limit"}
    results = [{**base, "config_name": "baseline", "scenario": f"s{i}"} for i in range(3)]
    results.append({"status": "crash", "config_name": "baseline", "scenario": "s3"})
    write_bench(results, ["baseline"], tmp_path)
    md = (tmp_path / "results.md").read_text()
    assert md.startswith("# neusis bench\n") and "- machine: " in md and "- command: `" in md
    assert "| baseline | 3 (+1 failed) | 50.0 ± 0.0 | 25.0 ± 0.0 | 50.0 ± 0.0 | 10.0 ± 0.0 | - |" in md
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert rows[0].startswith("config,scenario,status,F1 offline,F1 online,success") and len(rows) == 5


@pytest.mark.slow
def test_bench_runs_isolated_and_resumes(tmp_path: Path, capsys) -> None:
    scen = tmp_path / "scen"
    scen.mkdir()
    save_scenario(short(limit_s=4), scen / "a.json")
    (scen / "broken.json").write_text("{not json")
    args = ["bench", "--scenarios", str(scen), "--configs", "baseline", "--out", str(tmp_path / "b"),
            "--cache-dir", str(tmp_path / "c")]
    unfinished = tmp_path / "b" / "runs" / "baseline" / "a"  # an attempt a bench did not finish: flown again
    unfinished.mkdir(parents=True)
    (unfinished / "metrics.json").write_text('{"status": "interrupted"}\n')
    (unfinished / "stale.png").write_bytes(b"old")
    assert main(args) == 0
    first = (tmp_path / "b" / "results.csv").read_text()
    assert ",a,time_limit," in first or ",a,all_reported," in first
    assert ",broken,crash," in first
    assert not (unfinished / "stale.png").exists() and (unfinished.parent / "a.log").is_file()
    t0 = time.perf_counter()
    assert main(args) == 0  # resumes: the finished run is not flown again
    assert time.perf_counter() - t0 < 30


def test_with_oracle_perception_the_camera_sees_only_the_oracles_range() -> None:
    """The coverage map (and so the planner's footprint) counts as seen what the oracle can report."""
    o, d, n = PRESETS["oracle"], PRESETS["oracle-depth"], PRESETS["neusis"]
    assert (o.worldmodel.seen_ground_m, o.worldmodel.seen_depth_m) == (o.oracle_radius_m, None)
    assert (d.worldmodel.seen_ground_m, d.worldmodel.seen_depth_m) == (None, d.oracle_radius_m)
    assert (n.worldmodel.seen_ground_m, n.worldmodel.seen_depth_m) == (None, None)
    assert o.tool_config().options["find/oracle"] == {"report_radius_m": 25.0, "measure": "ground"}
    mine = RunConfig(perception="oracle", oracle_radius_m=40.0)
    assert mine.worldmodel.seen_ground_m == 40.0
    assert [PRESETS[f"oracle-{r}"].planner for r in ("lawnmower", "selection", "optimised")] + [o.planner] == [
        "lawnmower", "belief-greedy", "optimised-lawnmower", "snac"]


def test_the_oracle_bound_flies_at_the_configured_speed(tmp_path: Path) -> None:
    """metrics.json's oracle search times are those of a flight at the run's `speed_mps`: half as fast, twice
    as long (the bound is a shortest path, the same at either speed)."""
    bounds = {}
    for speed in (10.0, 5.0):
        config = PRESETS["oracle"].model_copy(update={"speed_mps": speed})
        out = tmp_path / f"v{speed:g}"
        bounds[speed] = MissionRunner(short(limit_s=2.0), config, out, cache_dir=str(tmp_path / "cache")).run()[
            "oracle_search_time_s"]
    assert bounds[10.0] and all(t is not None for t in bounds[10.0])
    assert bounds[5.0] == pytest.approx([2 * t for t in bounds[10.0]], abs=0.02)
