"""Test configuration: Hypothesis runs derandomized in CI (reproducible), exploring freely elsewhere."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def real_frame():
    """The start frame of evaluation scenario 50000 (cars in view), from the built-in simulator."""
    from mission.generator import GeneratorRequest, generate_scenario
    from sim.simulator import BuiltinSimulator, SimConfig

    sim = BuiltinSimulator(SimConfig())
    frame = sim.reset(generate_scenario(GeneratorRequest(seed=50000)))
    sim.close()
    return frame


@pytest.fixture(scope="module")
def sandbox():
    """An in-process sandbox for trial runs of candidate programs (the reasoner tests; the sandbox tests
    define their own)."""
    from reasoner import Sandbox, SandboxConfig

    sb = Sandbox(config=SandboxConfig(isolation="none", time_budget_ms=2000))
    yield sb
    sb.close()
