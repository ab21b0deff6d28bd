"""`neusis scenario validate FILE`: exit 0 on a valid scenario; exit 2 and one line on stderr naming the field."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import mission

REPO = Path(__file__).resolve().parents[1]


def validate(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "neusis", "scenario", "validate", str(path)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)


def small_scenario() -> dict[str, Any]:
    return {
        "format": "neusis-scenario/1",
        "mission": {
            "start": {"x": -200.0, "y": -200.0},
            "eois": [{"id": "eoi1", "description": "a red SUV"}],
            "aois": [{"id": "aoi1", "polygon": [[-100.0, -100.0], [0.0, -100.0], [0.0, 0.0], [-100.0, 0.0]],
                      "priors": {"eoi1": 1.0}}],
        },
        "world": {"seed": 7, "generate": False,
                  "cars": [{"id": "car1", "type": "suv", "color": "red", "x": -50.0, "y": -50.0}]},
        "truth": {"eoi1": "car1"},
    }


@pytest.fixture(scope="module")
def generated_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "gen.json"
    mission.save_scenario(mission.generate_scenario(mission.GeneratorRequest(seed=50000)), path)
    return path


def assert_one_line_error(result: subprocess.CompletedProcess[str], field: str, path: Path) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1, f"stderr is not one line: {result.stderr!r}"
    assert field in lines[0], lines[0]
    assert str(path) in lines[0] or path.name in lines[0], lines[0]
    return lines[0]


def test_valid_generated_scenario_exits_0(generated_file):
    result = validate(generated_file)
    assert result.returncode == 0, (result.stdout, result.stderr)


def test_valid_hand_written_scenario_exits_0(tmp_path):
    path = tmp_path / "ok.json"
    path.write_text(json.dumps(small_scenario()), encoding="utf-8")
    result = validate(path)
    assert result.returncode == 0, (result.stdout, result.stderr)


def test_unknown_field_exits_2(tmp_path):
    data = small_scenario()
    data["mission"]["aois"][0]["bogus"] = 1
    path = tmp_path / "unknown.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    line = assert_one_line_error(validate(path), "mission.aois[0].bogus", path)
    assert "unknown field" in line


def test_bad_prior_exits_2(tmp_path):
    data = small_scenario()
    data["mission"]["aois"][0]["priors"]["eoi1"] = 1.5
    path = tmp_path / "prior.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    assert_one_line_error(validate(path), "mission.aois[0].priors.eoi1", path)


def test_self_intersecting_polygon_exits_2(tmp_path):
    data = small_scenario()
    data["mission"]["aois"][0]["polygon"] = [[0.0, 0.0], [40.0, 40.0], [40.0, 0.0], [0.0, 10.0]]
    path = tmp_path / "bowtie.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    line = assert_one_line_error(validate(path), "mission.aois[0].polygon", path)
    assert "self-intersecting" in line


def test_truth_car_missing_exits_2(tmp_path):
    data = small_scenario()
    data["truth"]["eoi1"] = "nope"
    path = tmp_path / "truth.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    assert_one_line_error(validate(path), "truth.eoi1", path)


def test_malformed_json_exits_2(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "format": "neusis-scenario/1",\n  "mission": {,\n}\n', encoding="utf-8")
    line = assert_one_line_error(validate(path), "(root)", path)
    assert "malformed JSON" in line and "line 3" in line


def test_generated_scenario_with_one_error_exits_2(generated_file, tmp_path):
    data = json.loads(generated_file.read_text(encoding="utf-8"))
    data["format"] = "neusis-scenario/9"
    path = tmp_path / "format.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    line = assert_one_line_error(validate(path), "format", path)
    assert "unsupported format" in line


def test_description_with_an_unknown_word_exits_2_naming_it(tmp_path):
    """'a purple sedan' must not be validated as 'a sedan'."""
    data = small_scenario()
    data["mission"]["eois"][0]["description"] = "a purple sedan"
    path = tmp_path / "purple.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    line = assert_one_line_error(validate(path), "mission.eois[0].description", path)
    assert "unknown word" in line and "'purple'" in line


def test_understood_descriptions_exit_0(tmp_path):
    data = small_scenario()
    data["mission"]["eois"] = [{"id": "eoi1", "description": "the silver 4x4"},
                               {"id": "eoi2", "description": "a dark-coloured sedan"}]
    path = tmp_path / "understood.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    result = validate(path)
    assert result.returncode == 0, (result.stdout, result.stderr)
