"""The shipped CarNet weights (`tools/weights/carnet.pt`) still meet their published figures.

The figures are the README's ("Measured", perception row; `benchmarks/results/perception-eval-2026-12-15.txt`):
clear day, cars at least 30 % visible within 60 m, over 4 evaluation seeds x 30 frames. This test
scores a fixed subset of the same flights (4 seeds x 10 frames, about 85 such cars) with the
benchmark's own code, so its sample is smaller: a rate may fall short of the published one by two
binomial standard errors of the test's sample (`MARGIN_SE`), and the median localisation error by
`LOC_MARGIN`. Rendering and inference are deterministic, so the values are the same on every run;
retraining the weights or changing the chain moves them.
"""

from __future__ import annotations

import math

import pytest

from neusis import perception_eval as pe

#: The published figures (README, "Measured"; `neusis perception eval --seeds 50000..50003 --frames 30`).
PUBLISHED = {"recall": 0.92, "colour_accuracy": 0.96, "type_accuracy": 0.96, "loc_median_m": 0.57}
MARGIN_SE = 2.0
LOC_MARGIN = 1.5  # x the published median, and never above the 1 m target
SEEDS, FRAMES = [50000, 50001, 50002, 50003], 10


@pytest.fixture(scope="module")
def targets() -> dict:
    res = pe.evaluate(SEEDS, [("clear", "day")], frames=FRAMES, configs=["neusis"], progress=None)
    return res["targets"]["by_config"]["neusis"]


def floor(published: float, n: int) -> float:
    """The published rate less `MARGIN_SE` binomial standard errors at sample size `n`."""
    return published - MARGIN_SE * math.sqrt(published * (1 - published) / n)


@pytest.mark.slow
def test_detection_recall_meets_the_published_figure(targets: dict) -> None:
    assert targets["gt"] >= 60, targets  # enough cars for the margin to mean something
    assert targets["recall"] >= floor(PUBLISHED["recall"], targets["gt"]), targets


@pytest.mark.slow
@pytest.mark.parametrize("attribute", ["colour_accuracy", "type_accuracy"])
def test_attribute_accuracy_meets_the_published_figure(targets: dict, attribute: str) -> None:
    assert targets[attribute] >= floor(PUBLISHED[attribute], targets["tp"]), targets


@pytest.mark.slow
def test_localisation_meets_the_published_figure(targets: dict) -> None:
    limit = min(LOC_MARGIN * PUBLISHED["loc_median_m"], pe.TARGETS["loc_median_m"])
    assert targets["loc_median_m"] <= limit, targets
