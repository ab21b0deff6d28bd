"""Recording and replay: dataset size and write time per frame, and whether the replay gives the live reports.

    .venv/bin/python benchmarks/recording.py [--seeds 50000,50002] [--limit 60] [--config neusis] [--out FILE]

For each seed a mission of `--limit` simulated seconds runs with the recorder (`neusis run --record-frames`),
the write time of every frame is taken around the recorder's `on_tick`, then `neusis replay` runs the
dataset with the same configuration and its report.json is compared with the live run's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from mission import GeneratorRequest, generate_scenario
from neusis.agent import make_environment
from neusis.arguments import parse_seeds
from neusis.cli import main as neusis
from neusis.loop import Tick
from neusis.observers.recording import FrameRecorder
from neusis.provenance import recorded
from neusis.run_config import load_config
from neusis.runner import MissionRunner


class _TimedRecorder(FrameRecorder):
    """The recorder, with the wall time of each frame's write."""

    def __init__(self, path: Path, env) -> None:  # noqa: ANN001 - any Environment
        super().__init__(path, env)
        self.seconds: list[float] = []

    def on_tick(self, tick: Tick) -> None:
        t0 = time.perf_counter()
        super().on_tick(tick)
        self.seconds.append(time.perf_counter() - t0)


def one(seed: int, limit_s: float, config_name: str, work: Path) -> dict[str, float | int | bool]:
    """Record a mission, replay it: frames, MB, write ms (median, p90), mission ms per frame, replay equal."""
    config = load_config(config_name)
    s = generate_scenario(GeneratorRequest(seed=seed))
    scenario = s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})})
    env = make_environment(config)
    rec = _TimedRecorder(work / "dataset", env)
    try:
        metrics = MissionRunner(scenario, config, work / "live", cache_dir=str(work / "cache"), env=env,
                                extra_observers=[rec]).run()
    finally:
        env.close()
    size = sum(f.stat().st_size for f in (work / "dataset").rglob("*") if f.is_file())
    code = neusis(["replay", str(work / "dataset"), "--config", config_name, "--out", str(work / "replay"),
                   "--quiet", "--cache-dir", str(work / "cache")])
    live, replay = (json.loads((work / d / "report.json").read_text()) for d in ("live", "replay"))
    w = sorted(rec.seconds)
    return {"frames": len(w), "mb": size / 2**20, "write_ms": 1e3 * statistics.median(w),
            "write_p90_ms": 1e3 * w[int(0.9 * (len(w) - 1))], "frame_ms": 1e3 * metrics["wall_s"] / max(len(w), 1),
            "online": len(live["online"]), "equal": code == 0 and live == replay}


def run(args: argparse.Namespace) -> None:
    """Measure and print."""
    print(f"recording benchmark: config {args.config}, {args.limit:.0f} s missions (320x240, 2 frames/s)")
    print("| seed | frames | dataset MB | MB/frame | write ms/frame (median, p90) | mission wall ms/frame | "
          "online reports | replay = live |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            r = one(seed, args.limit, args.config, Path(tmp))
        print(f"| {seed} | {r['frames']} | {r['mb']:.1f} | {r['mb'] / max(int(r['frames']), 1):.2f} | "
              f"{r['write_ms']:.1f}, {r['write_p90_ms']:.1f} | {r['frame_ms']:.0f} | {r['online']} | "
              f"{'yes' if r['equal'] else 'NO'} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("50000,50002"))
    ap.add_argument("--limit", type=float, default=60.0, help="simulated seconds per mission (default 60)")
    ap.add_argument("--config", default="neusis")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine "
                                             "and command")
    args = ap.parse_args()
    with recorded(args.out, "Recording and replay"):
        run(args)


if __name__ == "__main__":
    main()
