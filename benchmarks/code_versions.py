"""The same missions flown by two or more versions of the code, alternating, one mission at a time.

    .venv/bin/python benchmarks/code_versions.py --commits 9e4dede,HEAD --seeds 50000..50011 \
        --config benchmarks/configs/neusis-full-300s.toml --out runs/versions [--cache-dir cache]
    .venv/bin/python benchmarks/mission_speed.py runs/versions/9e4dede runs/versions/HEAD
    .venv/bin/python benchmarks/compare_runs.py runs/versions/9e4dede runs/versions/HEAD --events

Each commit is checked out once into a detached git worktree (under OUT/.worktrees, removed at the end) and
its missions run from there with this virtual environment's interpreter, so every version imports its own
code and nothing else changes. For each seed the versions fly one after the other, so that the machine's
load, which changes within the hour, hits them alike. Runs land in OUT/COMMIT/runs/CONFIG/SEED (the layout of
`neusis bench --out`); a run that already finished is not flown again, so an interrupted comparison resumes.
Each command's whole time, start-up and teardown included (`wall_s` in metrics.json starts after the imports),
goes beside each finished run as command.json (`{"command_s": ...}`); `mission_speed.py` prints its median and
its paired ratio beside the others.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from neusis.arguments import parse_seeds
from neusis.bench_runs import finished_metrics

ROOT = Path(__file__).resolve().parent.parent
#: Beside each finished run: the whole command's seconds (read by mission_speed.py).
COMMAND_FILE = "command.json"


def _git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, check=True).stdout.strip()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--commits", required=True, help="comma-separated commits (any name git knows), first the baseline")
    ap.add_argument("--seeds", type=parse_seeds, required=True, help="evaluation seeds, e.g. 50000..50011")
    ap.add_argument("--config", required=True, help="a preset name or a configuration file (read by each version)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cache-dir", help="program cache shared by every run (default: each run's own)")
    args = ap.parse_args()
    names = [c.strip() for c in args.commits.split(",") if c.strip()]
    if len(names) < 2:
        ap.error("--commits needs at least two versions to compare")
    try:
        shas = [_git("rev-parse", "--verify", f"{c}^{{commit}}") for c in names]
    except subprocess.CalledProcessError as exc:
        ap.error(f"--commits: {exc.stderr.strip()}")
    config = Path(args.config)
    config_arg = str(config.resolve()) if config.is_file() else args.config  # a file of this checkout, or a preset
    config_name = config.stem  # the bench's folder name for the configuration
    trees = args.out / ".worktrees"
    made: list[Path] = []
    try:
        for name, sha in zip(names, shas):
            tree = trees / name.replace("/", "_")
            if not tree.is_dir():
                _git("worktree", "add", "--detach", "-f", str(tree), sha)
            made.append(tree)
        for seed in args.seeds:
            for name, tree in zip(names, made):
                run_dir = args.out / name.replace("/", "_") / "runs" / config_name / str(seed)
                if finished_metrics(run_dir) is not None:
                    continue
                shutil.rmtree(run_dir, ignore_errors=True)  # an unfinished run: flown again from scratch
                # No --force, so that versions older than that flag run too.
                cmd = [sys.executable, "-m", "neusis.cli", "run", "--seed", str(seed), "--config", config_arg,
                       "--out", str(run_dir.resolve()), "--quiet"]
                if args.cache_dir:
                    cmd += ["--cache-dir", str(Path(args.cache_dir).resolve())]
                t0 = time.perf_counter()
                rc = subprocess.run(cmd, cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)}).returncode
                seconds = time.perf_counter() - t0
                if finished_metrics(run_dir) is not None:  # beside a finished run only
                    (run_dir / COMMAND_FILE).write_text(json.dumps({"command_s": round(seconds, 3)}) + "\n")
                print(f"{seed} {name}: exit {rc} [{seconds:.1f} s]", flush=True)
    finally:
        for tree in made:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)
        shutil.rmtree(trees, ignore_errors=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
