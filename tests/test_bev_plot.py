"""The bird's-eye-view plot: a readable PNG of a generated scenario, with and without the ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import mission
from neusis.bev_plot import draw_scenario


@pytest.fixture(scope="module")
def scenario() -> mission.Scenario:
    return mission.generate_scenario(mission.GeneratorRequest(seed=50000))


def _read(path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, f"{path} is not a decodable image"
    return img


def test_draws_png_with_and_without_truth(scenario: mission.Scenario, tmp_path) -> None:
    out = draw_scenario(scenario, tmp_path / "bev.png")
    assert out == tmp_path / "bev.png" and out.is_file()
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = _read(out)
    h, w = img.shape[:2]
    assert 800 <= h <= 1400 and 1000 <= w <= 1800, (w, h)
    assert float(img.std()) > 20.0  # a picture, not a blank canvas
    assert not [p for p in tmp_path.iterdir() if p.name != "bev.png"], "temporary file left behind"

    truth = _read(draw_scenario(scenario, tmp_path / "bev_truth.png", show_truth=True))
    assert truth.shape == img.shape
    assert np.count_nonzero(np.any(truth != img, axis=2)) > 200  # rings and eoi labels


def test_without_truth_reveals_nothing(scenario: mission.Scenario, tmp_path) -> None:
    # Hiding the truth must not depend on it: a scenario with other truth draws the same pixels.
    other = scenario.model_copy(update={"truth": {}})
    a = _read(draw_scenario(scenario, tmp_path / "a.png"))
    b = _read(draw_scenario(other, tmp_path / "b.png"))
    assert np.array_equal(a, b)


def test_dpi_scales_and_overwrites(scenario: mission.Scenario, tmp_path) -> None:
    path = tmp_path / "sub" / "bev.png"
    small = _read(draw_scenario(scenario, str(path), dpi=55))
    big = _read(draw_scenario(scenario, path, dpi=110))  # replaces the earlier file
    assert abs(big.shape[0] - 2 * small.shape[0]) <= 2 and abs(big.shape[1] - 2 * small.shape[1]) <= 2
    assert sorted(p.name for p in path.parent.iterdir()) == ["bev.png"]


def test_bare_world_without_kozs(tmp_path) -> None:
    scenario = mission.Scenario(
        mission=mission.Mission(start=mission.Start(x=-90.0, y=-90.0, yaw=0.8),
                                eois=[mission.EOI(id="eoi1", description="a red SUV")],
                                aois=[mission.AOI(id="aoi1", polygon=[(-40, -40), (40, -40), (40, 40), (-40, 40)],
                                                  priors={"eoi1": 1.0})]),
        world=mission.World(seed=7, size_m=200.0, generate=False,
                            cars=[mission.Car(id="x01", type="suv", color="red", x=0.0, y=0.0)]),
        truth={"eoi1": "x01"})
    plain = _read(draw_scenario(scenario, tmp_path / "plain.png"))
    truth = _read(draw_scenario(scenario, tmp_path / "truth.png", show_truth=True))
    assert not np.array_equal(plain, truth)
