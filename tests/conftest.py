"""Test configuration: Hypothesis runs derandomized in CI (reproducible), exploring freely elsewhere."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
