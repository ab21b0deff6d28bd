"""The sandbox's stated bounds, measured: what one hostile program costs a frame, and what the largest result
the boundary lets through costs the parent (GRiD's merge and the world model).

    .venv/bin/python benchmarks/sandbox_bounds.py [--repeats 3] [--out FILE]

Part 1 runs each budget attack beside the honest program in one `run_frame` (the default SandboxConfig:
1000 ms budget, 1 s hard grace) and prints the median extra wall time over the honest program alone,
whether the worker was killed, and the stated bound for that kind of attack. Part 2 runs four EOIs whose
programs each return the most the boundary allows (MAX_CANDIDATES distinct candidates, MAX_POINT_SAMPLES
samples each) through `Grid.process` and `WorldModel.update`, against the honest programs on the same frame,
and prints the medians and the pickled size of one such result. Every figure is a median over repeats.
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import time
from pathlib import Path

from grid.pipeline import EOIProgram, Grid
from mission.descriptions import parse_description
from mission.generator import GeneratorRequest, generate_scenario
from neusis.provenance import recorded
from reasoner.executor import ExecResult
from reasoner.program import EOIQuery, Program
from reasoner.sandbox import Sandbox, SandboxConfig
from reasoner.sandbox_config import MAX_POINT_SAMPLES, MAX_RESULT_BYTES
from reasoner.synthesizer import synthesize
from sim.simulator import BuiltinSimulator, SimConfig
from tools.registry import Registry
from worldmodel.knowledge import WorldKnowledge
from worldmodel.model import WorldModel

SPIN = "def spin():\n    while True:\n        pass\n\n"
#: Budget attacks: (name, program source, what bounds it).
ATTACKS = (
    ("while_true", "def find_eoi(frame, query):\n    while True:\n        pass\n", "budget (soft timer)"),
    ("catch_memory_forever", "def find_eoi(frame, query):\n    while True:\n        try:\n            x = [0] * 10 ** 10\n"
     "        except Exception:\n            pass\n", "memory error (uncatchable)"),
    ("generator_into_track", SPIN + "def find_eoi(frame, query):\n    return track(frame, (spin() for x in range(1)))\n",
     "budget (soft timer inside the program's own tool)"),
    ("generator_into_classify", SPIN + "def find_eoi(frame, query):\n    return classify_object_types(frame, "
     "find(frame, 'car')[0], [t for t in ['suv'] if spin()])\n", "budget (soft timer in program code a tool runs)"),
    ("track_many_detections", "def find_eoi(frame, query):\n    track(frame, find(frame, 'car') * 1000)\n"
     "    return []\n", "tool input limit"),
    ("sum_range_in_c", "def find_eoi(frame, query):\n    x = sum(range(10 ** 12))\n    return []\n",
     "budget + hard grace + worker restart"),
)
MAX_PROGRAM = (
    "def find_eoi(frame, query):\n"
    "    out = []\n"
    "    y = 20.0 * int(query.eoi_id[-1])  # distinct boxes for each EOI: nothing merges\n"
    "    for i in range(MAX_CANDIDATES):\n"
    "        x = float(i)\n"
    "        d = Detection((x, y, x + 10.0, y + 10.0), 0.5, 'car')\n"
    "        p = Point3D((x, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), 1, 'pointcloud', {},\n"
    "                    [[x + j * 0.001, 0.0, 0.5] for j in range(SAMPLES)])\n"
    "        out.append(Candidate(d, p, ScoredLabels({c: 1.0 / len(query.colors) for c in query.colors}),\n"
    "                             ScoredLabels({t: 1.0 / len(query.types) for t in query.types}), i + 1))\n"
    "    return out\n"
)


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def attack_costs(repeats: int) -> None:
    sim = BuiltinSimulator(SimConfig())
    frame = sim.reset(generate_scenario(GeneratorRequest(seed=50000)))
    tools = tuple(sorted(Registry.discover().tools))
    d = parse_description("a red SUV")
    query = EOIQuery.from_description("e1", d)
    config = SandboxConfig()
    with Sandbox(config=config) as sb:
        assert sb.load({"good": synthesize(d, tools)}) == {"good": None}
        sb.run_frame(frame, [("good", query)])
        alone = _median_time(lambda: sb.run_frame(frame, [("good", query)]), repeats)
        print(f"# Part 1: one hostile program beside the honest one (budget {config.time_budget_ms:g} ms, hard grace "
              f"{config.hard_timeout_s:g} s); honest program alone: {alone * 1000:.0f} ms per frame")
        print("| attack | error | worker killed | extra wall per frame (median) | bounded by |")
        print("|---|---|---|---|---|")
        for name, code, bound in ATTACKS:
            assert sb.load({name: Program(code)}) == {name: None}
            sb.run_frame(frame, [("good", query)])
            kills, kinds = [], []

            def once() -> None:
                before = sb.restarts
                bad, good = sb.run_frame(frame, [(name, query), ("good", query)])
                assert good.ok, good.error
                kills.append(sb.restarts > before)
                kinds.append(f"{bad.error.kind}/{bad.error.type}" if bad.error else "none")

            t = _median_time(once, repeats)
            print(f"| {name} | {kinds[0]} | {'yes' if any(kills) else 'no'} | {(t - alone):.2f} s | {bound} |")
        start = _median_time(lambda: (sb._worker._kill(), sb.run_frame(frame, [("good", query)])), repeats)  # noqa: SLF001
        print(f"\nworker restart (kill, start, load, first frame): {start:.2f} s median")


def parent_cost(repeats: int, samples: int = MAX_POINT_SAMPLES) -> None:
    sim = BuiltinSimulator(SimConfig())
    scenario = generate_scenario(GeneratorRequest(seed=50000, n_eois=4))
    frame = sim.reset(scenario)
    tools = tuple(sorted(Registry.discover().tools))
    descs = {e.id: parse_description(e.description) for e in scenario.mission.eois}
    honest = [EOIProgram(k, d, synthesize(d, tools), synthesize(d, tools)) for k, d in descs.items()]
    biggest = Program(f"SAMPLES = {samples}\nMAX_CANDIDATES = {SandboxConfig().max_candidates}\n\n" + MAX_PROGRAM)
    hostile = [EOIProgram(k, d, biggest, synthesize(d, tools)) for k, d in descs.items()]
    print(f"\n# Part 2: the parent's cost of one frame, {len(descs)} EOIs (scenario 50000)")
    print("| programs | observations | Grid.process (median) | WorldModel.update (median) |")
    print("|---|---|---|---|")
    for label, eois in (("honest (synthesizer)", honest), ("each at the result limits", hostile)):
        with Sandbox() as sb:
            grid = Grid(sb, eois)
            grid.process(frame)
            obs_times, wm_times, n = [], [], 0
            for _ in range(repeats):
                t0 = time.perf_counter()
                fo = grid.process(frame)
                obs_times.append(time.perf_counter() - t0)
                assert not fo.errors, fo.errors
                n = len(fo.observations)
                wm = WorldModel(scenario.mission, WorldKnowledge.from_scenario(scenario, sim.prior_maps()),
                                descriptions=descs)
                t0 = time.perf_counter()
                wm.update(fo)
                wm_times.append(time.perf_counter() - t0)
            print(f"| {label} | {n} | {statistics.median(obs_times) * 1000:.0f} ms | "
                  f"{statistics.median(wm_times) * 1000:.0f} ms |")
            if eois is hostile:
                (res,) = sb.run_frame(frame, [(grid._key(eois[0].eoi_id, biggest), eois[0].query)])  # noqa: SLF001
                size = len(pickle.dumps(ExecResult(res.candidates), protocol=pickle.HIGHEST_PROTOCOL))
                print(f"\none result at the limits: {len(res.candidates)} candidates, {size / 2**20:.2f} MB pickled "
                      f"(limit {MAX_RESULT_BYTES / 2**20:.0f} MB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--parent-only", action="store_true", help="only part 2")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and "
                                             "command")
    args = ap.parse_args()
    with recorded(args.out, "Sandbox bounds"):
        if not args.parent_only:
            attack_costs(args.repeats)
        parent_cost(args.repeats)


if __name__ == "__main__":
    main()
