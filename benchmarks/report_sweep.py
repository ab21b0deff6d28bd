"""Choose the world model's report rule by a sweep on TRAINING seeds: report threshold, minimum observations
and withdrawal threshold, scored on recorded GRiD streams (`neusis.worldmodel_eval`).

    .venv/bin/python benchmarks/report_sweep.py [--seeds 2000..2020] [--frames 300] [--streams DIR] [--workers 2]
        [--withdraw 0.5]

Each training seed is recorded once per condition (the scripted lawnmower flight, the `neusis` preset's
perception; saved under --streams and reused), then every combination of the grid is replayed through
the Bayesian world model with everything else at its defaults. The score is the pooled online F1 (every
report made counts, withdrawn ones included), then success (EOIs with a correct online report) to break
ties, then precision; where settings still tie, the current default is kept, else the stricter report
threshold. A lawnmower stream flies on after a report, so it shows more looks at a reported car than a SNaC
mission does: the sweep is a stand-in for the closed loop, stated as such in the results.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from mission import TRAINING_SEEDS
from mission.scoring import f1_score
from neusis.arguments import parse_seeds
from neusis.worldmodel_eval import Stream, evaluate, record
from worldmodel import WorldModelConfig

CONDITIONS = (("clear", "day"), ("fog", "day"), ("snow", "day"), ("rain", "day"), ("clear", "dusk"),
              ("clear", "night"), ("fog", "dusk"))
REPORT = (0.6, 0.7, 0.8, 0.9)
MIN_OBS = (1, 2, 3)
WITHDRAW = (0.5,)
"""Withdrawal thresholds swept by default (`--withdraw` for more: 0.3 and 0.5 tied everywhere on the first sweep)."""


def streams(seeds: list[int], frames: int, folder: Path) -> list[Path]:
    """The recorded streams (recording those that are missing): one per seed, conditions in turn."""
    out = []
    for seed in seeds:
        w, t = CONDITIONS[seed % len(CONDITIONS)]
        path = folder / f"train-{seed}-{w}-{t}-{frames}f.pkl"
        if not path.is_file():
            record(seed, w, t, frames, log=sys.stderr).save(path)
        out.append(path)
    return out


def score(args: tuple[list[Path], float, int, float]) -> dict[str, float]:
    """Pooled online F1 and success of one (report, min observations, withdraw) combination
    (`neusis.worldmodel_eval.evaluate`'s counts of the Bayesian mode)."""
    paths, report, min_obs, withdraw = args
    cfg = WorldModelConfig(report_threshold=report, min_observations=min_obs, withdraw_threshold=withdraw)
    c = evaluate([Stream.load(p) for p in paths], ("bayesian",), cfg)["pooled"]["bayesian"]["all"]
    return {"report": report, "min_obs": min_obs, "withdraw": withdraw,
            "f1": f1_score(c["on_correct"], c["on_reports"], c["found"], c["eois"]),
            "success": c["found"] / c["eois"] if c["eois"] else 0.0,
            "precision": c["on_correct"] / c["on_reports"] if c["on_reports"] else 0.0,
            "reports": c["on_reports"], "withdrawn": c["withdrawn"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("2000..2020"),
                    help="training seeds (default 2000..2020, 3 per condition: neither CarNet's training scenes "
                         "0..63 nor the confusion fit's 1000..1003)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--streams", type=Path, default=Path("/tmp/neusis-streams"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--withdraw", type=float, nargs="+", default=list(WITHDRAW), help="withdrawal thresholds to sweep")
    args = ap.parse_args()
    bad = [s for s in args.seeds if s not in TRAINING_SEEDS]
    if bad:
        raise SystemExit(f"report_sweep: seeds {bad} are not training seeds")
    args.streams.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    paths = streams(args.seeds, args.frames, args.streams)
    grid = [(paths, r, n, w) for r, n, w in itertools.product(REPORT, MIN_OBS, args.withdraw) if w <= r]
    rows = []
    with ProcessPoolExecutor(args.workers) as pool:
        for x in pool.map(score, grid):
            rows.append(x)
            print(f"report_sweep: {len(rows)}/{len(grid)} report {x['report']} min_obs {x['min_obs']} withdraw "
                  f"{x['withdraw']}: F1 {100 * x['f1']:.1f}, success {100 * x['success']:.1f}", file=sys.stderr,
                  flush=True)
    d = WorldModelConfig()  # on a tie, keep a default that the sweep cannot tell apart; else the stricter threshold
    rows.sort(key=lambda x: (-round(x["f1"], 9), -round(x["success"], 9), -round(x["precision"], 9),
                             x["min_obs"] != d.min_observations, x["withdraw"] != d.withdraw_threshold, -x["report"]))
    print(f"report-rule sweep: {len(paths)} training streams (seeds {args.seeds[0]}..{args.seeds[-1]}, "
          f"{args.frames} frames each), {len(grid)} combinations, {time.perf_counter() - t0:.0f} s\n")
    print("| report threshold | min observations | withdraw threshold | online F1 | success | precision | "
          "reports | withdrawn |")
    print("|---|---|---|---|---|---|---|---|")
    for x in rows:
        print(f"| {x['report']:.2f} | {x['min_obs']} | {x['withdraw']:.2f} | {100 * x['f1']:.1f} | "
              f"{100 * x['success']:.1f} | {100 * x['precision']:.1f} | {x['reports']} | {x['withdrawn']} |")
    best = rows[0]
    print(f"\nbest: report_threshold={best['report']}, min_observations={best['min_obs']}, "
          f"withdraw_threshold={best['withdraw']}")


if __name__ == "__main__":
    main()
