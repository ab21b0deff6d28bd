"""Named scenario suites (standard, clear, adverse, compound, smoke), read from the versioned file `suites.toml`.

A suite lists generator requests on evaluation seeds with the SHA-256 of the scenario each one gave when the
suite was drawn: `write_suite` regenerates them and refuses one whose bytes changed, so results of one suite
version stay comparable across releases (a generator change that moves a scenario needs a new version).
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mission import (EVALUATION_SEEDS, GeneratorRequest, Scenario, atomic_write_text, generate_scenario,
                     scenario_json)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The suites file shipped with the package.
SUITES_FILE = Path(__file__).with_name("suites.toml")


class SuiteError(ValueError):
    """A suite that does not exist, a malformed suites file, or a scenario whose bytes changed."""


class SuiteEntry(BaseModel):
    """One scenario of a suite: a generator request and the digest of what it generated."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    seed: int
    weather: Literal["clear", "fog", "snow", "rain"] = "clear"
    time: Literal["day", "dusk", "night"] = "day"
    eois: int
    aois: int
    kozs: int
    compound: bool = False
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")

    @model_validator(mode="after")
    def _evaluation_seed(self) -> SuiteEntry:
        if self.seed not in EVALUATION_SEEDS:
            raise ValueError(f"seed {self.seed} is not an evaluation seed ({EVALUATION_SEEDS.start}-"
                             f"{EVALUATION_SEEDS.stop - 1})")
        self.request()  # counts within the generator's ranges
        return self

    @property
    def condition(self) -> str:
        return f"{self.weather}/{self.time}"

    @property
    def label(self) -> str:
        """The scenario's name in a bench: SEED-WEATHER-TIME, with -compound for compound descriptions."""
        return f"{self.seed}-{self.weather}-{self.time}" + ("-compound" if self.compound else "")

    def request(self) -> GeneratorRequest:
        return GeneratorRequest(seed=self.seed, weather=self.weather, time_of_day=self.time, n_eois=self.eois,
                                n_aois=self.aois, n_kozs=self.kozs, compound=self.compound)


class SuiteSpec(BaseModel):
    """A suite in the file: its own scenarios, or a selection from another suite's (by condition or seed)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    description: str
    scenarios: list[SuiteEntry] = []
    of: str | None = None
    conditions: list[str] | None = None
    exclude_conditions: list[str] | None = None
    seeds: list[int] | None = None

    @model_validator(mode="after")
    def _one_source(self) -> SuiteSpec:
        if bool(self.scenarios) == (self.of is not None):
            raise ValueError("give either scenarios or of (a selection from another suite)")
        if self.of is None and (self.conditions or self.exclude_conditions or self.seeds):
            raise ValueError("conditions, exclude_conditions and seeds select from another suite: give of")
        return self


class SuitesFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    version: int
    suites: dict[str, SuiteSpec]


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of scenarios."""

    name: str
    version: int
    description: str
    entries: tuple[SuiteEntry, ...]

    @property
    def conditions(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for e in self.entries:
            out[e.condition] = out.get(e.condition, 0) + 1
        return out


def digest(scenario: Scenario) -> str:
    """SHA-256 of a scenario's canonical JSON: what a suite entry records."""
    return hashlib.sha256(scenario_json(scenario).encode()).hexdigest()


def load_suites(path: Path = SUITES_FILE) -> dict[str, Suite]:
    """Every suite of a suites file, selections resolved."""
    try:
        data = SuitesFile.model_validate(tomllib.loads(path.read_text()))
    except (tomllib.TOMLDecodeError, ValidationError) as exc:
        raise SuiteError(f"{path}: {exc}") from None
    out: dict[str, Suite] = {}

    def resolve(name: str, trail: tuple[str, ...] = ()) -> Suite:
        if name in out:
            return out[name]
        if name in trail:
            raise SuiteError(f"{path}: suites.{name}: selections form a cycle ({' -> '.join((*trail, name))})")
        spec = data.suites[name]
        entries = tuple(spec.scenarios)
        if spec.of is not None:
            if spec.of not in data.suites:
                raise SuiteError(f"{path}: suites.{name}.of: unknown suite {spec.of!r}")
            base = resolve(spec.of, (*trail, name)).entries
            keep = [e for e in base if (spec.conditions is None or e.condition in spec.conditions)
                    and (spec.exclude_conditions is None or e.condition not in spec.exclude_conditions)
                    and (spec.seeds is None or e.seed in spec.seeds)]
            missing = sorted(set(spec.seeds or ()) - {e.seed for e in keep})
            if missing:
                raise SuiteError(f"{path}: suites.{name}.seeds: {missing} are not in suite {spec.of!r}")
            entries = tuple(keep)
        labels = [e.label for e in entries]
        if len(set(labels)) != len(labels):
            raise SuiteError(f"{path}: suites.{name}: a scenario is listed twice")
        out[name] = Suite(name, data.version, spec.description, entries)
        return out[name]

    for name in data.suites:
        resolve(name)
    return {name: out[name] for name in data.suites}


def get_suite(name: str, path: Path = SUITES_FILE) -> Suite:
    """One suite by name; an unknown name is a SuiteError that lists the known ones."""
    suites = load_suites(path)
    if name not in suites:
        raise SuiteError(f"unknown suite {name!r} (suites: {', '.join(suites)})")
    return suites[name]


def generate_entry(entry: SuiteEntry) -> Scenario:
    """The entry's scenario, checked against its recorded digest."""
    scenario = generate_scenario(entry.request())
    got = digest(scenario)
    if got != entry.sha256:
        raise SuiteError(f"suite scenario {entry.label}: the generator now gives different bytes (sha256 {got[:12]}, "
                         f"recorded {entry.sha256[:12]}): results would not compare with this suite version")
    return scenario


def write_suite(suite: Suite, folder: Path) -> list[Path]:
    """Write a suite's scenario files (LABEL.json) into `folder`, each checked against its digest."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for e in suite.entries:
        path = folder / f"{e.label}.json"
        atomic_write_text(path, scenario_json(generate_entry(e)))
        paths.append(path)
    return paths
