"""The sandbox attack corpus per class: attacks, refused, contained, escaped (target 0).

    .venv/bin/python benchmarks/attack_corpus.py [--junit FILE] [--out FILE]

Runs `tests/test_sandbox_attacks.py` (or reads a JUnit XML file that a run of it wrote) and counts each
test as one attack: a test that passes was refused (statically, at validation and at load, or by the
OS for the confinement probes) or contained (it ran and the sandbox stopped it, the victims unchanged);
one that fails is an escape. The class comes from the test's id: `[class/name]` for the corpus
table, and the test function for the integrity, persistence and confinement harnesses.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

from neusis.provenance import recorded

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests" / "test_sandbox_attacks.py"
#: Test functions that are harnesses for one class each (the rest carry the class in their id).
HARNESSES = {"test_integrity_": "integrity", "test_persistence_": "persistence",
             "test_code_that_reaches_os_": "os-level (test hook)"}
REFUSED = ("test_blocked_statically", "test_code_that_reaches_os_")


def classify(name: str) -> tuple[str, str]:
    """(class, refused|contained) of one test case by its name."""
    base, _, param = name.partition("[")
    outcome = "refused" if base.startswith(REFUSED) else "contained"
    for prefix, group in HARNESSES.items():
        if base.startswith(prefix):
            return group, outcome
    m = re.match(r"([^/\]]+)/", param)
    if m:
        return m.group(1), outcome
    return "specific guarantees", outcome


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--junit", type=Path, help="read this JUnit XML instead of running the tests")
    ap.add_argument("--out", type=Path, help="also write the table to this results file, with date, machine and command")
    args = ap.parse_args()
    with recorded(args.out, "Sandbox attack corpus"):
        return corpus(args.junit)


def corpus(junit: Path | None) -> int:
    """Run (or read) the attack tests and print the table per class; 1 when an attack escaped."""
    if junit is None:
        junit = Path(tempfile.mkdtemp(prefix="neusis-corpus-")) / "junit.xml"
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(TESTS),
                        f"--junitxml={junit}"], cwd=ROOT, check=False)
    counts: dict[str, Counter[str]] = {}
    for case in ET.parse(junit).getroot().iter("testcase"):
        name = case.get("name", "")
        if name == "test_corpus_is_large_and_varied" or name == "test_parent_process_untouched":
            continue
        group, outcome = classify(name)
        failed = case.find("failure") is not None or case.find("error") is not None
        skipped = case.find("skipped") is not None
        c = counts.setdefault(group, Counter())
        c["attacks"] += 1
        c["escaped" if failed else "not run" if skipped else outcome] += 1
    print("| class | attacks | refused | contained | escaped | not run |")
    print("|---|---|---|---|---|---|")
    total: Counter[str] = Counter()
    for group in sorted(counts):
        c = counts[group]
        total.update(c)
        print(f"| {group} | {c['attacks']} | {c['refused']} | {c['contained']} | {c['escaped']} | {c['not run']} |")
    print(f"| **all** | {total['attacks']} | {total['refused']} | {total['contained']} | {total['escaped']} | "
          f"{total['not run']} |")
    return 1 if total["escaped"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
