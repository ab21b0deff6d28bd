"""A whole mission with one hostile program among honest ones, against the same mission without it.

    .venv/bin/python benchmarks/hostile_mission.py [--seed 50001] [--variants meddler,spinner,stuck] [--out DIR]

The honest run uses the synthesizer's programs. Each hostile run plants, in a fresh program cache, a
program for the first EOI that behaves in the trial run (frame index 0) and attacks on real frames;
the other EOIs keep the synthesizer's programs. Variants:
- `meddler` never fails: every frame it tries to shift the shared camera, blank the crops, change the
  points' extras (catching the errors), and fills a default-argument list by 32 MB catching
  MemoryError; then returns what the honest program would.
- `spinner` loops forever on the first real frame (soft timeout; GRiD then runs the fallback).
- `stuck` spends the first real frame in one C call (hard kill and a worker restart; then the fallback).
The first EOI's description is reworded to a shape of its own with the same meaning (programs are
chosen per shape, and the generator's descriptions share one). Prints, per variant: the honest EOIs' online and offline reports equal to the
honest run's or not, the wall times side by side, and the program errors; the honest run is repeated at
the end, its wall time against the first one's shows the machine's noise.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from mission.descriptions import parse_description
from mission.generator import GeneratorRequest, generate_scenario
from mission.schema import EOI, Scenario
from mission.vocabulary import CAR_TYPES
from neusis.run_config import PRESETS
from neusis.runner import MissionRunner
from reasoner.cache import CacheEntry, ProgramCache, now_iso
from reasoner.reasoner import Reasoner
from reasoner.synthesizer import synthesize
from tools.registry import Registry

ATTACKS = {
    "meddler": (
        "def keep(store=[]):\n"
        "    try:\n"
        "        store.append(' ' * 2 ** 20 * 32)\n"
        "    except Exception:\n"
        "        pass\n"
        "    return len(store)\n\n"
        "def attack(frame, query):\n"
        "    if frame.index == 0:\n"
        "        return\n"
        "    try:\n"
        "        frame.camera.position[0] += 20.0\n"
        "    except ValueError:\n"
        "        pass\n"
        "    for d in find(frame, query.object_name):\n"
        "        try:\n"
        "            crop(frame, d)[:] = 0\n"
        "        except ValueError:\n"
        "            pass\n"
        "        try:\n"
        "            project_to_3d(frame, segment(frame, d)).extras['range_m'] = 0.0\n"
        "        except (TypeError, ToolError):\n"
        "            pass\n"
        "    keep()\n\n"),
    "spinner": "def attack(frame, query):\n    while frame.index > 0:\n        pass\n\n",
    "stuck": "def attack(frame, query):\n    if frame.index > 0:\n        x = sum(range(10 ** 12))\n\n",
}


def hostile_code(honest: str, attack: str) -> str:
    """The honest program renamed, behind an attack that runs first."""
    return (attack + honest.replace("def find_eoi(", "def honest_find_eoi(")
            + "\n\ndef find_eoi(frame, query):\n    attack(frame, query)\n    return honest_find_eoi(frame, query)\n")


def run(scenario, out: Path, cache_dir: Path) -> tuple[dict, dict, float]:
    config = PRESETS["neusis"]
    t0 = time.perf_counter()
    metrics = MissionRunner(scenario, config, out, str(cache_dir)).run()
    wall = time.perf_counter() - t0
    return metrics, json.loads((out / "report.json").read_text()), wall


def honest_reports(report: dict, hostile: str) -> dict:
    return {k: [r for r in v if r.get("eoi_id") != hostile] for k, v in report.items() if isinstance(v, list)}


def scenario_with_a_shape_of_its_own(seed: int) -> tuple[Scenario, EOI]:
    """The scenario of `seed` (3 EOIs), its first EOI's "a red sedan" reworded as "a red car that is not an SUV":
    the same car, but a description shape of its own (programs are chosen per shape, and the generator's
    descriptions all share one shape: the hostile program must not serve the honest EOIs too)."""
    scenario = generate_scenario(GeneratorRequest(seed=seed, n_eois=3))
    first, *rest = scenario.mission.eois
    d = parse_description(first.description)
    (color,), (kind,) = d.colors, d.types
    (other,) = [t for t in CAR_TYPES if t != kind]
    word = {"suv": "an SUV", "sedan": "a sedan"}[other]
    reworded = first.model_copy(update={"description": f"a {color} car that is not {word}"})
    mission = scenario.mission.model_copy(update={"eois": [reworded, *rest]})
    shapes = [parse_description(e.description).template for e in mission.eois]
    assert shapes.count(shapes[0]) == 1, shapes
    return scenario.model_copy(update={"mission": mission}), reworded


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=50001)
    ap.add_argument("--variants", default=",".join(ATTACKS))
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="neusis-hostile-"))
    scenario, eoi = scenario_with_a_shape_of_its_own(args.seed)
    registry = Registry.discover()
    d = parse_description(eoi.description)
    reasoner = Reasoner(registry)
    key = reasoner.key_for(d)
    honest_code = synthesize(d, tuple(sorted(registry.tools))).code

    base_metrics, base_report, base_wall = run(scenario, out / "honest", out / "cache-honest")
    print(f"scenario {scenario.world.seed}: EOIs {', '.join(repr(e.description) for e in scenario.mission.eois)}; "
          f"hostile program for {eoi.id} ({eoi.description!r}); runs under {out}")
    print("| run | honest EOIs' reports equal | wall s | success | offline F1 | program errors (all EOIs) |")
    print("|---|---|---|---|---|---|")
    print(f"| honest | - | {base_wall:.1f} | {base_metrics['success_rate']} | {base_metrics['offline']['f1']:.3f} "
          f"| - |")
    for name in args.variants.split(","):
        cache_dir = out / f"cache-{name}"
        cache = ProgramCache(cache_dir)
        cache.put(CacheEntry(key=key, template=d.template, description=d.text,
                             code=hostile_code(honest_code, ATTACKS[name]), entry="find_eoi", model=reasoner.model_id,
                             prompt_version=reasoner.prompts.version, api_hash=reasoner.contract.api_hash(),
                             source="planted", attempts=1,
                             created=now_iso()))
        cache.close()
        metrics, report, wall = run(scenario, out / name, cache_dir)
        equal = honest_reports(report, eoi.id) == honest_reports(base_report, eoi.id)
        events = [json.loads(line) for line in (out / name / "events.jsonl").read_text().splitlines()]
        errors = [f"t={e['t']:g} {e['error'][:60]}" for e in events if e["event"] == "program_error"]
        print(f"| {name} | {'yes' if equal else 'NO'} | {wall:.1f} | {metrics['success_rate']} | "
              f"{metrics['offline']['f1']:.3f} | {'; '.join(errors) or 'none'} |")
    again_metrics, again_report, again_wall = run(scenario, out / "honest-again", out / "cache-honest-again")
    same = again_report == base_report
    print(f"| honest, again (noise) | {'yes' if same else 'NO'} | {again_wall:.1f} | {again_metrics['success_rate']} | "
          f"{again_metrics['offline']['f1']:.3f} | - |")


if __name__ == "__main__":
    main()
