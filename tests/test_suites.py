"""The named scenario suites: what the versioned file promises, digests that catch a changed generator, the CLI."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from mission import EVALUATION_SEEDS, load_scenario
from mission.descriptions import parse_description
from neusis.cli import main
from neusis.suites import SUITES_FILE, SuiteError, generate_entry, get_suite, load_suites, write_suite


@pytest.fixture(scope="module")
def suites():
    return load_suites()


def test_standard_has_the_promised_spread(suites) -> None:
    std = suites["standard"].entries
    assert len(std) >= 48 and all(e.seed in EVALUATION_SEEDS and not e.compound for e in std)
    assert {e.eois for e in std} == {1, 2, 3, 4} and {e.aois for e in std} == {2, 3, 4, 5, 6}
    assert {e.kozs for e in std} == {0, 1, 2, 3, 4}
    conditions = Counter(e.condition for e in std)
    assert conditions["clear/day"] == len(std) // 2
    weathers, times = {e.weather for e in std}, {e.time for e in std}
    assert weathers == {"clear", "fog", "snow", "rain"} and times == {"day", "dusk", "night"}
    assert any(e.weather != "clear" and e.time != "day" for e in std), "some conditions are combined"


def test_clear_and_adverse_split_standard_and_smoke_is_part_of_it(suites) -> None:
    labels = lambda name: [e.label for e in suites[name].entries]  # noqa: E731
    assert sorted(labels("clear") + labels("adverse")) == sorted(labels("standard"))
    assert all(e.condition == "clear/day" for e in suites["clear"].entries)
    assert len(labels("smoke")) == 4 and set(labels("smoke")) <= set(labels("standard"))
    assert {e.condition == "clear/day" for e in suites["smoke"].entries} == {True, False}


def test_compound_suite_uses_compound_descriptions(suites, tmp_path: Path) -> None:
    comp = suites["compound"]
    assert len(comp.entries) >= 12 and all(e.compound for e in comp.entries)
    paths = write_suite(get_suite("compound"), tmp_path)
    texts = [e.description for p in paths for e in load_scenario(p).mission.eois]
    assert any(" or " in t for t in texts) and any("that is not" in t for t in texts)
    assert any(len(parse_description(t).colors) > 1 for t in texts), "a description that several colours satisfy"


def test_smoke_scenarios_regenerate_to_their_digests(tmp_path: Path) -> None:
    paths = write_suite(get_suite("smoke"), tmp_path)
    assert [p.name for p in paths] == [f"{e.label}.json" for e in get_suite("smoke").entries]
    first = load_scenario(paths[0])
    assert first.world.seed == get_suite("smoke").entries[0].seed


@pytest.mark.slow
def test_every_suite_scenario_regenerates_to_its_digest(suites) -> None:
    for name, suite in suites.items():
        for e in suite.entries:
            generate_entry(e)


def _file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "suites.toml"
    path.write_text(body)
    return path


def test_a_changed_scenario_is_refused_by_name(tmp_path: Path) -> None:
    entry = get_suite("smoke").entries[0]
    wrong = "0" * 64
    path = _file(tmp_path, f'version = 9\n[suites.one]\ndescription = "x"\nscenarios = [{{ seed = {entry.seed}, '
                           f'eois = {entry.eois}, aois = {entry.aois}, kozs = {entry.kozs}, sha256 = "{wrong}" }}]\n')
    suite = get_suite("one", path)
    with pytest.raises(SuiteError, match=f"{entry.label}.*different bytes"):
        write_suite(suite, tmp_path / "out")


@pytest.mark.parametrize("body,message", [
    ('version = 1\n[suites.a]\ndescription = "x"\nscenarios = [{ seed = 12, eois = 1, aois = 2, kozs = 0, '
     'sha256 = "' + "0" * 64 + '" }]\n', "not an evaluation seed"),
    ('version = 1\n[suites.a]\ndescription = "x"\nscenarios = [{ seed = 50000, eois = 9, aois = 2, kozs = 0, '
     'sha256 = "' + "0" * 64 + '" }]\n', "eois: 9 is outside"),
    ('version = 1\n[suites.a]\ndescription = "x"\nof = "b"\n', "unknown suite 'b'"),
    ('version = 1\n[suites.a]\ndescription = "x"\nof = "b"\n[suites.b]\ndescription = "y"\nof = "a"\n', "cycle"),
    ('version = 1\n[suites.a]\ndescription = "x"\n', "either scenarios or of"),
    ('version = 1\n[suites.a]\ndescription = "x"\nwhat = 3\n', "what"),
])
def test_a_malformed_suites_file_names_the_problem(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(SuiteError, match=message):
        load_suites(_file(tmp_path, body))


def test_the_shipped_file_is_the_one_the_package_reads() -> None:
    assert SUITES_FILE.name == "suites.toml" and SUITES_FILE.parent.name == "neusis"
    assert load_suites(SUITES_FILE)["standard"].version == 1


def test_suite_cli_lists_writes_and_rejects(tmp_path: Path, capsys) -> None:
    assert main(["suite", "list"]) == 0
    out = capsys.readouterr().out
    assert all(f"{n} (v1, " in out for n in ("standard", "clear", "adverse", "compound", "smoke"))
    assert main(["suite", "write", "smoke", "--out", str(tmp_path / "s")]) == 0
    assert len(list((tmp_path / "s").glob("*.json"))) == 4
    assert main(["suite", "write", "nope", "--out", str(tmp_path / "t")]) == 2
    assert "unknown suite 'nope'" in capsys.readouterr().err

