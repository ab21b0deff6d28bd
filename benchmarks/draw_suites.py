"""Draw the scenario suites of `neusis/suites.toml` (how version 1 was made; rerun only for a new version).

    .venv/bin/python benchmarks/draw_suites.py --version 1 > neusis/suites.toml

`standard`: 48 scenarios on seeds from 51000: EOIs 1-4 (i mod 4), AOIs 2-6 and KOZs 0-4 spread by fixed
strides; the first 24 clear day, the other 24 cycling through eight adverse conditions (fog, snow, rain by
day; clear dusk and night; fog at dusk, rain at night, snow at dusk). A seed on which the generator cannot
place the requested counts is skipped for the next one. `compound`: 12 scenarios on seeds from 51100 with
compound descriptions (2-4 EOIs; 6 clear day, 6 adverse). `clear`, `adverse` and `smoke` select from
`standard` (smoke: its first two clear and first two adverse scenarios, 1-2 EOIs each, for CI).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission import GenerationError  # noqa: E402
from neusis.suites import SuiteEntry, digest  # noqa: E402

ADVERSE = (("fog", "day"), ("snow", "day"), ("rain", "day"), ("clear", "dusk"), ("clear", "night"),
           ("fog", "dusk"), ("rain", "night"), ("snow", "dusk"))


def _draw(first_seed: int, designs: list[tuple[str, str, int, int, int, bool]]) -> list[SuiteEntry]:
    from mission import generate_scenario

    out, seed = [], first_seed
    for weather, time, eois, aois, kozs, compound in designs:
        while True:
            fields = dict(seed=seed, weather=weather, time=time, eois=eois, aois=aois, kozs=kozs, compound=compound)
            seed += 1
            try:
                probe = SuiteEntry(**fields, sha256="0" * 64)
                scenario = generate_scenario(probe.request())
            except GenerationError:
                continue
            out.append(SuiteEntry(**fields, sha256=digest(scenario)))
            break
    return out


def standard() -> list[SuiteEntry]:
    designs = []
    for i in range(48):
        weather, time = ("clear", "day") if i < 24 else ADVERSE[(i - 24) % len(ADVERSE)]
        designs.append((weather, time, 1 + i % 4, 2 + (i * 3 + i // 4) % 5, (i * 2 + i // 5) % 5, False))
    return _draw(51000, designs)


def compound() -> list[SuiteEntry]:
    designs = []
    for i in range(12):
        weather, time = ("clear", "day") if i < 6 else ADVERSE[(i - 6) % len(ADVERSE)]
        designs.append((weather, time, 2 + i % 3, 2 + (i * 3) % 5, (i * 2) % 5, True))
    return _draw(51100, designs)


def _rows(entries: list[SuiteEntry]) -> str:
    def row(e: SuiteEntry) -> str:
        extra = ", compound = true" if e.compound else ""
        return (f'  {{ seed = {e.seed}, weather = "{e.weather}", time = "{e.time}", eois = {e.eois}, aois = {e.aois}, '
                f'kozs = {e.kozs}{extra}, sha256 = "{e.sha256}" }},')
    return "\n".join(row(e) for e in entries)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", type=int, required=True)
    args = ap.parse_args(argv)
    std = standard()
    clear = [e for e in std if e.condition == "clear/day"]
    adverse = [e for e in std if e.condition != "clear/day"]
    smoke = [e.seed for e in clear[:2] + adverse[:2]]
    print(f"""# NEUSIS scenario suites, version {args.version}: evaluation seeds only. Drawn by benchmarks/draw_suites.py.
# Each scenario records the SHA-256 of the scenario JSON the generator gave: `neusis bench --suite` refuses a
# scenario whose bytes changed, so numbers measured on one version stay comparable. Never edit a version in
# place: a generator change that moves a scenario, or a new scenario, makes a new version.
version = {args.version}

[suites.standard]
description = "1-4 EOIs, 2-6 AOIs, 0-4 KOZs; half clear day, half fog, snow, rain, dusk, night and combinations"
scenarios = [
{_rows(std)}
]

[suites.clear]
description = "the clear-day half of standard (24)"
of = "standard"
conditions = ["clear/day"]

[suites.adverse]
description = "the adverse half of standard (24): fog, snow, rain, dusk, night and combinations"
of = "standard"
exclude_conditions = ["clear/day"]

[suites.compound]
description = "12 scenarios whose EOI descriptions use disjunction, negation and synonyms, with a distractor for the wrong reading"
scenarios = [
{_rows(compound())}
]

[suites.smoke]
description = "4 scenarios of standard (2 clear, 2 adverse; 1-2 EOIs) for CI"
of = "standard"
seeds = {smoke}""")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
