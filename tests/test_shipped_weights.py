"""The shipped CarNet weights (`tools/weights/carnet.pt`, and `carnet.lightmask.pt` with the light mask head)
still meet their published figures.

The figures are the README's ("Measured", perception rows; `benchmarks/results/perception-eval-2026-12-15.txt`,
`benchmarks/results/carnet-mask-head-2026-12-22/perception-eval.md`):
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

#: The published figures per preset (README, "Measured"; `neusis perception eval --seeds 50000..50003 --frames 30`).
PUBLISHED = {"neusis": {"recall": 0.92, "colour_accuracy": 0.96, "type_accuracy": 0.96, "loc_median_m": 0.57},
             "neusis-lightmask": {"recall": 0.94, "colour_accuracy": 0.96, "type_accuracy": 0.96, "loc_median_m": 0.59}}
MARGIN_SE = 2.0
LOC_MARGIN = 1.5  # x the published median, and never above the 1 m target
SEEDS, FRAMES = [50000, 50001, 50002, 50003], 10


@pytest.fixture(scope="module")
def evaluated() -> dict:
    res = pe.evaluate(SEEDS, [("clear", "day")], frames=FRAMES, configs=list(PUBLISHED), progress=None)
    return res["targets"]["by_config"]


@pytest.fixture(params=list(PUBLISHED))
def config(request) -> str:
    return request.param


@pytest.fixture
def targets(evaluated: dict, config: str) -> dict:
    return evaluated[config]


def floor(published: float, n: int) -> float:
    """The published rate less `MARGIN_SE` binomial standard errors at sample size `n`."""
    return published - MARGIN_SE * math.sqrt(published * (1 - published) / n)


@pytest.mark.slow
def test_detection_recall_meets_the_published_figure(targets: dict, config: str) -> None:
    assert targets["gt"] >= 60, targets  # enough cars for the margin to mean something
    assert targets["recall"] >= floor(PUBLISHED[config]["recall"], targets["gt"]), targets


@pytest.mark.slow
@pytest.mark.parametrize("attribute", ["colour_accuracy", "type_accuracy"])
def test_attribute_accuracy_meets_the_published_figure(targets: dict, config: str, attribute: str) -> None:
    assert targets[attribute] >= floor(PUBLISHED[config][attribute], targets["tp"]), targets


@pytest.mark.slow
def test_localisation_meets_the_published_figure(targets: dict, config: str) -> None:
    limit = min(LOC_MARGIN * PUBLISHED[config]["loc_median_m"], pe.TARGETS["loc_median_m"])
    assert targets["loc_median_m"] <= limit, targets
