"""Tracking benchmark: the `track` tool's camera-motion compensation (OCSortConfig.ego_motion) off vs on.

    .venv/bin/python benchmarks/tracking_eval.py [--seeds 50000..50005] [--conditions clear/day]
        [--adverse 50000:fog/day,50001:clear/night] [--frames 40] [--min-hits 3] [--out FILE]

For every scenario (each seed under each of --conditions, plus the --adverse SEED:WEATHER/TIME
pairs) and every variant, `neusis.worldmodel_eval.record` flies the scripted lawnmower flight (a
frame every 0.5 s at 10 m/s, the first --frames frames) through the `neusis` preset's GRiD, with
only the `track/ocsort` options changed: `ego_motion` false ("off", the image-space OC-SORT of
before) or true ("on"), and the first --min-hits value; each further --min-hits value adds an "on"
variant with that `min_hits`. The GRiD observations are the realistic input of the world model.

Each observation is matched to a true car within --radius m (truths from
`perception_eval.car_truths`) and the figures, pooled over the scenarios, are those of
`mission.track_scoring` (id share, ID switches, fragmentation, false merges); the loop's
`metrics.json` has the same figures of every mission under "tracking".
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field

from mission import GeneratorRequest, generate_scenario
from neusis.agent import make_environment
from neusis.arguments import parse_conditions, parse_seeds
from mission.track_scoring import TRACK_MATCH_RADIUS_M, TrackCounts, TrackTally
from neusis.perception_eval import VisibleCar, car_truths
from neusis.run_config import PRESETS, RunConfig
from neusis.worldmodel_eval import Stream, record
from tools.toolkit import ToolConfig

BASE = "neusis"


@dataclass
class Counts:
    """Tracking figures of one variant, summable over scenarios."""

    tracks: TrackCounts = field(default_factory=TrackCounts)
    frames: int = 0
    seconds: float = 0.0

    def add(self, o: "Counts") -> None:
        self.tracks.add(o.tracks)
        self.frames += o.frames
        self.seconds += o.seconds

    def row(self) -> list[str]:
        def pct(a: int, b: int) -> str:
            return f"{100 * a / b:5.1f} %" if b else "   -  "
        t = self.tracks
        frag = f"{t.fragmentation:.2f}" if t.fragmentation is not None else "-"
        return [pct(t.with_id, t.obs), pct(t.matched_with_id, t.matched),
                f"{pct(t.switches, t.pairs)} ({t.switches}/{t.pairs})", frag,
                f"{pct(t.merged_ids, t.ids)} ({t.merged_ids}/{t.ids})",
                f"{t.obs}", f"{self.frames}", f"{self.seconds:.0f}"]


HEADER = ["variant", "id share", "id share (matched)", "ID switches", "fragmentation", "false merges",
          "observations", "frames", "seconds"]


def score(stream: Stream, truths: list[VisibleCar], radius_m: float) -> Counts:
    """The figures of one recorded stream against the scenario's true cars."""
    tally = TrackTally([t.truth.centre for t in truths], radius_m)
    for fo in stream.frames:
        tally.add([o.point.xyz for o in fo.observations], [o.track_id for o in fo.observations])
    return Counts(tally.counts(), frames=len(stream.frames), seconds=stream.seconds)


def variant_config(ego_motion: bool, min_hits: int) -> RunConfig:
    """The `neusis` preset with only the OC-SORT backend's options changed."""
    base = PRESETS[BASE]
    options = {**base.tools.options, "track/ocsort": {"ego_motion": ego_motion, "min_hits": min_hits}}
    tools = ToolConfig(backends=dict(base.tools.backends), options=options, modules=list(base.tools.modules))
    return RunConfig.model_validate({**base.model_dump(), "name": f"{BASE}-ego{int(ego_motion)}-mh{min_hits}",
                                     "tools": tools.model_dump()})


def truths_of(seed: int, weather: str, time_of_day: str) -> list[VisibleCar]:
    """Every car of the scenario, as `match` takes them (pixels and range unused)."""
    scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=time_of_day))  # type: ignore[arg-type]
    env = make_environment(PRESETS[BASE])
    try:
        env.reset(scenario)
        return [VisibleCar(t, 0, 0.0, 1.0) for t in car_truths(env).values()]  # type: ignore[arg-type]
    finally:
        env.close()


def table(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [HEADER] + rows) for i in range(len(HEADER))]
    line = lambda r: "| " + " | ".join(v.ljust(w) for v, w in zip(r, widths)) + " |"  # noqa: E731
    return "\n".join([line(HEADER), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("50000..50005"))
    ap.add_argument("--conditions", type=parse_conditions, default=parse_conditions("clear/day"))
    ap.add_argument("--adverse", default="50000:fog/day,50001:clear/night",
                    help="extra SEED:WEATHER/TIME scenarios, comma-separated ('' for none)")
    ap.add_argument("--frames", type=int, default=40, help="frames per flight, from its start")
    ap.add_argument("--min-hits", type=int, nargs="+", default=[3],
                    help="min_hits of off and on; further values add 'on' variants")
    ap.add_argument("--radius", type=float, default=TRACK_MATCH_RADIUS_M, help="observation-to-car match radius (m)")
    ap.add_argument("--out", help="also write the tables (markdown) to this file")
    args = ap.parse_args(argv)

    scenarios = [(s, w, t) for s in args.seeds for w, t in args.conditions]
    for part in (p.strip() for p in args.adverse.split(",") if p.strip()):
        seed, _, cond = part.partition(":")
        (w, t), = parse_conditions(cond)
        scenarios.append((int(seed), w, t))
    mh0 = args.min_hits[0]
    variants = [(f"off (min_hits={mh0})", False, mh0), (f"on (min_hits={mh0})", True, mh0)]
    variants += [(f"on (min_hits={m})", True, m) for m in args.min_hits[1:]]
    configs = {name: variant_config(ego, mh) for name, ego, mh in variants}

    t0 = time.perf_counter()
    pooled = {name: Counts() for name in configs}
    per_scenario: list[list[str]] = []
    for seed, w, t in scenarios:
        truths = truths_of(seed, w, t)
        for name, cfg in configs.items():  # the variants of a scenario one after another
            c = score(record(seed, w, t, frames=args.frames, config=cfg), truths, args.radius)
            pooled[name].add(c)
            per_scenario.append([f"{seed} {w}/{t} {name}"] + c.row())
            print(f"tracking eval: {seed} {w}/{t} {name}: " + ", ".join(
                f"{h} {v}" for h, v in zip(HEADER[1:], c.row())), file=sys.stderr, flush=True)

    text = "\n".join([
        f"Pooled over {len(scenarios)} scenarios ({', '.join(f'{s} {w}/{t}' for s, w, t in scenarios)}), "
        f"first {args.frames} frames of each flight, `{BASE}` preset, match radius {args.radius:g} m:",
        "", table([[name] + c.row() for name, c in pooled.items()]), "",
        "Per scenario:", "", table(per_scenario), "",
        f"({time.perf_counter() - t0:.0f} s in all)"])
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
