"""Wall time of whole missions from a `neusis bench` directory: median and worst, frames per second, component shares.

    .venv/bin/neusis bench --seeds 50000..50011 --configs benchmarks/configs/neusis-full-300s.toml --out runs/perf
    .venv/bin/python benchmarks/mission_speed.py runs/perf [MORE_BENCH_DIRS ...] [--out FILE]

Reads every run's `metrics.json` (`wall_s`, `frames`, `mission_time_s`, `component_s`, `tool_s`, `peak_rss_mb`,
`cpu_s`), and the whole command's seconds from `command.json` beside it where `code_versions.py` wrote one.
With several directories (e.g. the same configuration run by two versions of the code, alternating), each
directory's configurations are named `DIR: CONFIG`.
Each component's time is its seconds summed over the runs, per frame and as a share of the summed wall
time. When the loop steps ahead (`step_ahead`, the default) rendering runs while the sandbox worker
runs the tools, so the shares can add up to more than 100 %; the overlap is that excess. Run the
bench with `--workers 1` for wall times that are not shared with another mission.
With several configurations, each one's wall, CPU and whole-command time is also divided by the first one's on the same
scenarios (the bench alternates them, so a pair ran minutes apart): the median ratio and on how many
scenarios it was faster.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from grid import summed_seconds
from neusis.provenance import recorded
from neusis.bench_runs import COMPLETE

from code_versions import COMMAND_FILE  # this folder's script (run as a script: its folder is on the path)


def runs(bench: Path, prefix: str = "") -> dict[str, list[dict[str, Any]]]:
    """Configuration name (after `prefix`) -> the metrics of its finished runs."""
    out: dict[str, list[dict[str, Any]]] = {}
    for path in sorted(bench.glob("runs/*/*/metrics.json")):
        m = json.loads(path.read_text())
        command = path.with_name(COMMAND_FILE)  # code_versions.py's: the whole command's seconds
        if command.is_file():
            m["command_s"] = json.loads(command.read_text())["command_s"]
        if m.get("status") in COMPLETE:
            out.setdefault(prefix + m.get("config", path.parent.parent.name), []).append(m)
    return out


def summary(metrics: list[dict[str, Any]]) -> list[str]:
    """Lines for one configuration's runs."""
    wall = [m["wall_s"] for m in metrics]
    fps = [m["frames_per_s"] for m in metrics]
    total = sum(wall)
    comp = summed_seconds(m.get("component_s") or {} for m in metrics)
    frames = sum(m["frames"] for m in metrics)
    shares = ", ".join(f"{k} {1000 * v / frames:.1f} ms ({100 * v / total:.1f} %)"
                       for k, v in sorted(comp.items(), key=lambda kv: -kv[1]))
    rest = 100 * (total - sum(comp.values())) / total
    rest_text = (f"rest (loop, observers, start-up) {rest:.1f} %" if rest >= 0 else
                 f"overlap {-rest:.1f} % of the wall time (components running at the same time)")
    timed = [m for m in metrics if m.get("tool_s")]
    tool = summed_seconds(m["tool_s"] for m in timed)
    timed_frames = sum(m["frames"] for m in timed)
    tools = ("  tools per frame (the frame's programs together, a result shared within the frame counted once): "
             + ", ".join(f"{k} {1000 * v / timed_frames:.1f} ms" for k, v in sorted(tool.items(), key=lambda kv: -kv[1]))
             if timed_frames else "  tools per frame: not recorded (runs before 2026-12-24)")
    sim = [m["mission_time_s"] for m in metrics]
    rss = [m["peak_rss_mb"] for m in metrics if m.get("peak_rss_mb")]
    memory = (f"  peak RSS (MiB, main + sandbox worker): median {statistics.median(r['total'] for r in rss):.0f}, "
              f"worst {max(r['total'] for r in rss):.0f} (main worst {max(r['main'] or 0 for r in rss):.0f}, "
              f"worker worst {max(r['worker'] or 0 for r in rss):.0f})" if rss else "  peak RSS: not recorded")
    cpu = [m["cpu_s"] for m in metrics if m.get("cpu_s")]
    processor = (f"  CPU (s, main + sandbox worker): median {statistics.median(c['total'] for c in cpu):.1f} "
                 f"(main {statistics.median(c['main'] or 0 for c in cpu):.1f}, worker "
                 f"{statistics.median(c['worker'] or 0 for c in cpu):.1f}, in the kernel "
                 f"{statistics.median(c['kernel'] for c in cpu):.1f}), worst {max(c['total'] for c in cpu):.1f}; "
                 f"{statistics.median(c['total'] / m['wall_s'] for c, m in zip(cpu, metrics)):.2f} cores busy "
                 f"(median)" if len(cpu) == len(metrics) else "  CPU: not recorded (runs before 2026-12-22)")
    return [f"  runs {len(metrics)}, simulated {statistics.median(sim):.0f} s median ({min(sim):.0f}-{max(sim):.0f} s), "
            f"{statistics.median([m['frames'] for m in metrics]):.0f} frames median",
            f"  wall: median {statistics.median(wall):.1f} s, worst {max(wall):.1f} s, best {min(wall):.1f} s"
            + (f"; the whole command (start-up and teardown included) median "
               f"{statistics.median(m['command_s'] for m in metrics):.1f} s"
               if all("command_s" in m for m in metrics) else ""),
            f"  {statistics.median(fps):.1f} frames per second in the loop (median of metrics.json's frames_per_s; "
            f"{1000 / statistics.median(fps):.0f} ms per frame)",
            f"  time per frame: {shares}; {rest_text}",
            tools,
            memory,
            processor,
            "  per run: " + ", ".join(f"{m['scenario_seed']} {m['wall_s']:.1f} s" for m in metrics)]


def paired(first: list[dict[str, Any]], other: list[dict[str, Any]]) -> str:
    """One configuration's wall time over the first one's, scenario by scenario (seed, weather, time of day)."""
    def key(m: dict[str, Any]) -> tuple[Any, ...]:
        return m["scenario_seed"], m.get("weather"), m.get("time_of_day")

    lines = []
    for what, value in (("wall time", lambda m: m["wall_s"]),
                        ("CPU time", lambda m: (m.get("cpu_s") or {}).get("total")),
                        ("whole-command time", lambda m: m.get("command_s"))):
        base = {key(m): value(m) for m in first}
        ratios = [value(m) / base[key(m)] for m in other if base.get(key(m)) and value(m) is not None]
        if ratios:
            lines.append(f"  paired {what} / the first configuration's on {len(ratios)} scenarios: median "
                         f"{statistics.median(ratios):.3f} (range {min(ratios):.2f}-{max(ratios):.2f}), less on "
                         f"{sum(r < 1 for r in ratios)} of {len(ratios)}")
    return "\n".join(lines) or "  paired: no scenario in common with the first configuration"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bench", type=Path, nargs="+", help="`neusis bench --out` directories")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = ap.parse_args()
    found: dict[str, list[dict[str, Any]]] = {}
    for bench in args.bench:
        here = runs(bench, f"{bench}: " if len(args.bench) > 1 else "")
        if not here:
            ap.error(f"{bench}: no finished run (runs/*/*/metrics.json)")
        found.update(here)
    with recorded(args.out, "Whole missions: wall time"):
        first = next(iter(found.values()))
        for i, (name, metrics) in enumerate(found.items()):
            print(name)
            print("\n".join(summary(metrics)))
            if i:
                print(paired(first, metrics))


if __name__ == "__main__":
    main()
