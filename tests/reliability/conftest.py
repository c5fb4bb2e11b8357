"""Hypothesis profiles of the reliability suite: `ci` (default, a few hundred examples) and `fuzz` (10 000).

HYPOTHESIS_PROFILE=fuzz ./deploy/run_tests.sh tests/reliability -k fuzz
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile(
    "fuzz", max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
