"""GRiD benchmark: per-frame latency for 1, 2 and 4 EOIs, and what the sandbox adds per program.

    .venv/bin/python benchmarks/grid_latency.py [--seed 50000] [--frames 30] [--repeats 3] [--out FILE]

Frames (320x240) are rendered once along the evaluation flight of one scenario. Each configuration
runs the synthesizer's programs for 1, 2 and 4 EOI descriptions on the same frames, interleaved
frame by frame so background load hits them alike:
  direct   the programs exec'd in this process, calling the Toolkit with no sandbox at all (tool
           results shared within a frame, as in GRiD, so the difference is the sandbox's cost);
  sandbox  GRiD with the process sandbox (validation, restricted globals, timer, shared tool
           results, frames sent to the worker, candidates back, observations merged).
Both run each program with its own tracker. Two tool sets, from the run presets: `neusis` (CarNet +
OC-SORT + point cloud) and `oracle` (cheap tools, so the sandbox's own cost stands out). Prints medians; the overhead is sandbox minus direct per
frame, divided by the number of programs.
"""

from __future__ import annotations

import os

# OpenMP threads that spin after their work would steal the worker's cores from this process's
# direct runs and the other way round; both processes inherit this.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path
from typing import Any

from mission import GeneratorRequest, generate_scenario
from mission.descriptions import parse_description
from neusis.agent import make_environment, make_grid, tool_resources
from neusis.flights import camera_frames, flight_poses
from neusis.provenance import recorded
from neusis.run_config import PRESETS
from reasoner import Candidate, ToolError
from tools import Detection, Toolkit

DESCRIPTIONS = ["a red SUV", "a blue or green sedan", "a car that is not white", "a silver sedan"]


def memoised(kit: Toolkit, memo: dict[Any, Any], scope: str) -> dict[str, Any]:
    """The toolkit's functions, sharing results within a frame and giving each program its own tracker
    (as GRiD does), in this process."""

    def wrap(name: str, fn: Any) -> Any:
        def call(*args: Any) -> Any:
            key = (name, scope if name == "track" else "",
                   *(a if isinstance(a, (str, Detection)) else tuple(a) if isinstance(a, list) else id(a) for a in args))
            if key not in memo:
                try:
                    memo[key] = fn(*args)
                except ValueError as exc:
                    raise ToolError(str(exc)) from None
            return memo[key]
        return call

    tools = kit.namespace()
    tools["track"] = kit.fresh("track")
    return {n: wrap(n, f) for n, f in tools.items()}


def direct_runner(kit: Toolkit, codes: list[str], memo: dict[Any, Any]) -> Any:
    """The programs exec'd with the toolkit's (memoised) functions: no validation, no sandbox, no process."""
    funcs = []
    for i, code in enumerate(codes):
        g: dict[str, Any] = {**memoised(kit, memo, str(i)), "Candidate": Candidate, "ToolError": ToolError}
        exec(code, g)  # noqa: S102 - trusted, synthesizer-written code: this is the no-sandbox baseline
        funcs.append(g["find_eoi"])
    return funcs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=50000)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=3, help="passes over the frames (tracker reset between)")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = ap.parse_args()
    with recorded(args.out, "GRiD latency and sandbox overhead"):
        run(args)


def run(args: argparse.Namespace) -> None:
    """Measure and print (grid latency and sandbox overhead)."""

    scenario = generate_scenario(GeneratorRequest(seed=args.seed))
    oracle = PRESETS["oracle"]
    env = make_environment(oracle)  # with ground truth, for the oracle tools
    env.reset(scenario)
    frames = list(camera_frames(env, flight_poses(scenario)[: args.frames]))
    resources = {name: tool_resources(PRESETS[name], env) for name in ("neusis", "oracle")}
    env.close()
    print(f"GRiD benchmark: seed {args.seed}, {len(frames)} frames at 320x240, {args.repeats} passes")
    for label, name in (("default backends", "neusis"), ("oracle tools", "oracle")):
        config, res = PRESETS[name], resources[name]
        for n in (1, 2, 4):
            descs = {f"e{i + 1}": parse_description(DESCRIPTIONS[i]) for i in range(n)}
            with make_grid(config, descs, res) as grid:
                kit = Toolkit(config.tool_config(), res)
                memo: dict[Any, Any] = {}
                funcs = direct_runner(kit, [grid.active(e).code for e in descs], memo)
                queries = [grid.eois[e].query for e in descs]
                t_direct, t_grid, inner = [], [], []
                for _ in range(args.repeats):
                    grid.reset()
                    kit.reset()
                    for f in frames:
                        t0 = time.perf_counter()
                        memo.clear()
                        for fn, q in zip(funcs, queries):
                            fn(f, q)
                        t1 = time.perf_counter()
                        out = grid.process(f)
                        t2 = time.perf_counter()
                        assert not out.errors, out.errors
                        t_direct.append(t1 - t0)
                        t_grid.append(t2 - t1)
                        inner.append(sum(out.program_seconds.values()))
                d, g = statistics.median(t_direct) * 1e3, statistics.median(t_grid) * 1e3
                per = statistics.median([(b - a) / n for a, b in zip(t_direct, t_grid)]) * 1e3
                print(f"{label:17} {n} EOI(s): GRiD {g:6.1f} ms/frame (p90 {sorted(t_grid)[int(0.9 * len(t_grid))] * 1e3:6.1f}), "
                      f"direct {d:6.1f} ms, sandbox overhead {per:+5.2f} ms per program per frame (median of paired "
                      f"differences); programs' own time in the worker {statistics.median(inner) * 1e3:6.1f} ms")


if __name__ == "__main__":
    main()
