"""Hypothesis profiles of the property tests (tests/test_properties.py).

``HYPOTHESIS_PROFILE`` picks one; the default is "ci". Every profile draws new examples on
each run (``derandomize=False``, where Hypothesis would otherwise replay the same
derandomized examples on a CI machine), so successive CI runs cover different inputs; a
failure prints the seed (``--hypothesis-seed``) to replay it.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

_COMMON = dict(deadline=None, derandomize=False, print_blob=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
#: Examples of the cheap parse-and-validate properties per run: at least 1000 in CI.
settings.register_profile("ci", max_examples=1000, **_COMMON)
settings.register_profile("thorough", max_examples=10000, **_COMMON)
settings.register_profile("quick", max_examples=100, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
