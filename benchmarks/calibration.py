"""Calibration of the world model's P(match): reliability table, ECE and diagram, before and after.

    .venv/bin/python benchmarks/calibration.py [--streams /tmp/neusis-streams] [--frames 300]

Flights: 12 evaluation seeds (50000..50011), six in clear daylight and six adverse (fog at dusk and
at night, rain by day and at night, snow at dusk, clear night), each the scripted lawnmower of
`neusis.worldmodel_eval.record` through the `neusis` preset's GRiD (CarNet), capped at `--frames`
frames; recorded streams are saved in `--streams` and reused. Each stream is replayed by the
Bayesian world model twice:
  before  the generic attribute models (90 % accuracy, evidence of every look independent);
  after   the measured models of tools/weights/carnet.confusion.json for the flight's weather and
          time of day, repeated looks discounted by the fitted rho (`worldmodel.calibration`).
At the end of each flight every (object, EOI) pair of the world model is one prediction: P(match)
(`WorldModel.match`) against the truth "the object is within 5 m of the EOI's true car" (the
mission's scoring rule, 3D distance). ECE: 10 equal-width bins of P(match), |mean predicted -
observed frequency| weighted by the bin's count.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mission.scoring import MATCH_RADIUS_M
from mission.world import resolve_world
from neusis.reliability import BINS, match_pairs, reliability
from neusis.worldmodel_eval import Stream, record, replay
from worldmodel import WorldModelConfig

FLIGHTS: tuple[tuple[int, str, str], ...] = (
    *((50000 + i, "clear", "day") for i in range(6)),
    (50006, "fog", "dusk"), (50007, "fog", "night"), (50008, "rain", "day"),
    (50009, "snow", "dusk"), (50010, "clear", "night"), (50011, "rain", "night"))
RESULTS = Path(__file__).resolve().parent / "results"
STAMP = "2026-12-16"


def stream_for(seed: int, weather: str, tod: str, frames: int, folder: Path) -> Stream:
    """The saved recording of a flight, recorded (and saved) when there is none."""
    path = folder / f"{seed}-{weather}-{tod}-{frames}f.pkl"
    if path.is_file():
        return Stream.load(path)
    s = record(seed, weather, tod, frames, log=sys.stderr)
    s.save(path)
    return s


def pairs(stream: Stream, confusion: str) -> list[tuple[float, bool]]:
    """(P(match), truth) for every (object, EOI) pair at the end of the replayed flight."""
    wm, _, _ = replay(stream, WorldModelConfig(mode="bayesian"), confusion)  # type: ignore[arg-type]
    return match_pairs(wm, stream.scenario, resolve_world(stream.scenario))


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def table(before: list[dict[str, Any]], after: list[dict[str, Any]]) -> list[str]:
    lines = ["| bin | before: mean P | before: observed | before: n | after: mean P | after: observed | after: n |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for a, b in zip(before, after):
        lines.append(f"| {a['lo']:.1f}-{a['hi']:.1f} | {_f(a['mean_p'])} | {_f(a['freq'])} | {a['n']} | "
                     f"{_f(b['mean_p'])} | {_f(b['freq'])} | {b['n']} |")
    return lines


def diagram(before: list[dict[str, Any]], after: list[dict[str, Any]], eces: tuple[float, float], path: Path,
            title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, hx) = plt.subplots(2, 1, figsize=(6, 7.5), gridspec_kw={"height_ratios": [3, 1]}, sharex=True)
    ax.plot([0, 1], [0, 1], color="0.6", ls="--", lw=1, label="perfect calibration")
    for rows, label, colour, marker in ((before, f"before: generic, independent (ECE {eces[0]:.3f})", "tab:red", "o"),
                                        (after, f"after: measured + discount (ECE {eces[1]:.3f})", "tab:blue", "s")):
        pts = [(r["mean_p"], r["freq"], r["n"]) for r in rows if r["n"]]
        xs, ys, ns = zip(*pts)
        ax.plot(xs, ys, color=colour, marker=marker, label=label)
        for x, y0, n in pts:
            ax.annotate(str(n), (x, y0), textcoords="offset points", xytext=(4, -10 if colour == "tab:red" else 4),
                        fontsize=7, color=colour)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_ylabel("observed frequency (object within 5 m of the EOI's car)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    centres = np.arange(BINS) / BINS + 0.05
    hx.bar(centres - 0.02, [r["n"] for r in before], width=0.04, color="tab:red", label="before")
    hx.bar(centres + 0.02, [r["n"] for r in after], width=0.04, color="tab:blue", label="after")
    hx.set_yscale("log")
    hx.set_xlabel("predicted P(match) (bin)")
    hx.set_ylabel("pairs (log)")
    hx.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--streams", type=Path, default=Path("/tmp/neusis-streams"), help="recorded streams (reused)")
    ap.add_argument("--frames", type=int, default=300, help="frame cap per flight (default 300)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="folder for the .md and .png")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    args.streams.mkdir(parents=True, exist_ok=True)
    streams = [stream_for(s, w, t, args.frames, args.streams) for s, w, t in FLIGHTS]
    res: dict[str, dict[str, list[tuple[float, bool]]]] = {"generic": {}, "measured": {}}
    for conf in res:
        for s in streams:
            res[conf][s.condition + f" {s.scenario.world.seed}"] = pairs(s, conf)
    allp = {c: [x for v in d.values() for x in v] for c, d in res.items()}
    (rb, eb), (ra, ea) = reliability(allp["generic"]), reliability(allp["measured"])
    adverse = {c: [x for k, v in d.items() if not k.startswith("clear/day") for x in v] for c, d in res.items()}
    clear = {c: [x for k, v in d.items() if k.startswith("clear/day") for x in v] for c, d in res.items()}
    sub = {name: (reliability(part["generic"])[1], reliability(part["measured"])[1], len(part["generic"]))
           for name, part in (("clear/day flights", clear), ("adverse flights", adverse))}
    hi = {c: [x for x in v if x[0] >= 0.5] for c, v in allp.items()}
    # the pooled ECE is dominated by the many pairs near 0 that are false: also the ECE of the pairs in doubt
    doubt = {c: reliability([x for x in v if x[0] >= 0.1])[1] if any(x[0] >= 0.1 for x in v) else None
             for c, v in allp.items()}
    n_doubt = {c: sum(x[0] >= 0.1 for x in v) for c, v in allp.items()}
    brier = {c: float(np.mean([(p - t) ** 2 for p, t in v])) for c, v in allp.items()}
    cmd = "  .venv/bin/python benchmarks/calibration.py" + ("" if args.frames == 300 else f" --frames {args.frames}")
    n_pos = sum(t for _, t in allp["generic"])
    lines = [f"# World-model calibration: P(match) before and after ({STAMP})", "",
             "Reproduce (streams are recorded into /tmp/neusis-streams, or reused from there):", "", cmd, "",
             f"{len(streams)} evaluation flights ({', '.join(f'{s} {w}/{t}' for s, w, t in FLIGHTS)}), at most "
             f"{args.frames} frames each (0.5 s apart), `neusis` preset's GRiD (CarNet); every (object, EOI) pair "
             f"of the Bayesian world model at the end of the flight: {len(allp['generic'])} pairs, {n_pos} true "
             f"(object within {MATCH_RADIUS_M:g} m of the EOI's car). Before: generic confusion (90 %), independent "
             f"looks. After: tools/weights/carnet.confusion.json for the flight's weather and time of day, looks "
             f"discounted (n_eff = n / (1 + (n-1) rho)).", "",
             f"**ECE (10 equal-width bins, weighted by count): before {eb:.4f}, after {ea:.4f}.**", ""]
    for name, (b, a, n) in sub.items():
        lines.append(f"- {name} ({n} pairs): ECE before {b:.4f}, after {a:.4f}")
    lines.append(f"- pairs with P(match) >= 0.1 only (before {n_doubt['generic']}, after {n_doubt['measured']} "
                 f"pairs): ECE before {_f(doubt['generic'])}, after {_f(doubt['measured'])}")
    lines.append(f"- Brier score, all pairs: before {brier['generic']:.5f}, after {brier['measured']:.5f}")
    for c, label in (("generic", "before"), ("measured", "after")):
        h = hi[c]
        lines.append(f"- pairs with P(match) >= 0.5, {label}: {len(h)}, of which true {sum(t for _, t in h)}"
                     + (f" (mean P {np.mean([p for p, _ in h]):.3f})" if h else ""))
    lines += ["", "Reliability table (bins of predicted P(match)):", ""] + table(rb, ra)
    lines += ["", f"Diagram: calibration-{STAMP}.png. Runtime {time.perf_counter() - t0:.0f} s "
                  f"(recording excluded when the streams were reused)."]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"calibration-{STAMP}.md").write_text(text)
    diagram(rb, ra, (eb, ea), args.out / f"calibration-{STAMP}.png",
            f"P(match) reliability, {len(streams)} evaluation flights (6 adverse), {len(allp['generic'])} pairs")
    print(f"wrote {args.out / f'calibration-{STAMP}.md'} and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
