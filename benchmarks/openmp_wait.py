"""How torch's OpenMP threads wait between CarNet passes: wall time of a pass and CPU per pass.

    .venv/bin/python benchmarks/openmp_wait.py [--passes 40] [--gap-ms 20] [--rounds 3] [--out FILE]

Each setting runs in a fresh interpreter (libgomp reads its environment once, when torch loads): CarNet on
frames of seed 50003's scripted flight, one pass, then a sleep of `--gap-ms` (the loop's pause between a
frame's pass and the next frame's), `--passes` times. Every setting runs once per round, in turn, so the
machine's load hits them alike. A setting is one libgomp environment: its default, sleeping at once
(`OMP_WAIT_POLICY=PASSIVE`), or a spin count (`GOMP_SPINCOUNT`). The sandbox worker's setting lives in
`reasoner.worker_process.WORKER_THREAD_ENV`. Medians over the rounds. CPU per pass counts every thread of the
process, and includes the gap.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from neusis.provenance import recorded

SETTINGS: dict[str, dict[str, str]] = {
    "libgomp default": {},
    "OMP_WAIT_POLICY=PASSIVE": {"OMP_WAIT_POLICY": "PASSIVE"},
    "GOMP_SPINCOUNT=3000": {"GOMP_SPINCOUNT": "3000"},
    "GOMP_SPINCOUNT=30000": {"GOMP_SPINCOUNT": "30000"},
}

_CHILD = """
import json, resource, statistics, sys, time
import torch
from mission import GeneratorRequest, generate_scenario
from neusis.flights import flight_poses
from sim import BuiltinSimulator, SimConfig
from tools.carnet.runtime import load_runtime, network_tensor
from tools.toolkit import CARNET_WEIGHTS, weights_file
passes, gap = int(sys.argv[1]), float(sys.argv[2]) / 1000
runtime = load_runtime(weights_file(CARNET_WEIGHTS))
scenario = generate_scenario(GeneratorRequest(seed=50003))
sim = BuiltinSimulator(SimConfig(width=320, height=240))
sim.reset(scenario)
poses = flight_poses(scenario)
inputs = [network_tensor(sim.render(poses[i]))[0] for i in range(0, len(poses), max(1, len(poses) // 10))][:10]
walls = []
with torch.inference_mode():
    for x in inputs[:3]:
        runtime.model(x)
    before = resource.getrusage(resource.RUSAGE_SELF)
    for i in range(passes):
        t0 = time.perf_counter()
        runtime.model(inputs[i % len(inputs)])
        walls.append(time.perf_counter() - t0)
        time.sleep(gap)
    after = resource.getrusage(resource.RUSAGE_SELF)
cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
print(json.dumps({"wall_ms": statistics.median(walls) * 1e3, "cpu_ms": cpu / passes * 1e3}))
"""


def _one(env: dict[str, str], passes: int, gap_ms: float) -> dict[str, float]:
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(passes), str(gap_ms)], env={**clean, **env},
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--passes", type=int, default=40)
    ap.add_argument("--gap-ms", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file")
    args = ap.parse_args()
    with recorded(args.out, "OpenMP waits between CarNet passes"):
        got: dict[str, list[dict[str, float]]] = {name: [] for name in SETTINGS}
        for _ in range(args.rounds):
            for name, env in SETTINGS.items():
                got[name].append(_one(env, args.passes, args.gap_ms))
        print(f"CarNet at 320x240, {args.passes} passes with {args.gap_ms:g} ms between them, {args.rounds} rounds, "
              f"torch's default threads; medians over the rounds")
        print(f"{'setting':>26} {'pass wall ms':>13} {'CPU per pass ms':>16}")
        for name, runs in got.items():
            print(f"{name:>26} {statistics.median(r['wall_ms'] for r in runs):13.1f} "
                  f"{statistics.median(r['cpu_ms'] for r in runs):16.1f}")


if __name__ == "__main__":
    main()
