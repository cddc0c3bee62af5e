"""Hypothesis settings of the fuzz tests: 10^4 cases per target in CI, 10^5 in a deep run.

Two profiles are registered, `fuzz-ci` and `fuzz-deep`; `NERFOOT_FUZZ=deep` picks the
deep one. The fuzz targets are gateway tests: `make test` runs them once, in the torch-free
gateway environment. Fuzz tests decorate with `@FUZZ`; other tests that only need the
count read `FUZZ_EXAMPLES`. Deep run (about ten times the CI time):

    NERFOOT_FUZZ=deep pytest -p no:cacheprovider tests/drivers/test_fuzz.py tests/edge/test_bus.py

No example database (CI starts from a clean clone, and a database only replays old finds),
no deadline (a shared 2-core CI box has pauses longer than any fixed deadline).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

CI_EXAMPLES = 10_000
DEEP_EXAMPLES = 100_000

_COMMON = {
    "deadline": None,
    "database": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}
settings.register_profile("fuzz-ci", max_examples=CI_EXAMPLES, **_COMMON)  # type: ignore[arg-type]
settings.register_profile("fuzz-deep", max_examples=DEEP_EXAMPLES, **_COMMON)  # type: ignore[arg-type]

PROFILE = {"deep": "fuzz-deep"}.get(os.environ.get("NERFOOT_FUZZ", ""), "fuzz-ci")
FUZZ = settings(settings.get_profile(PROFILE))
"""The decorator of every fuzz test: the chosen profile's settings."""
FUZZ_EXAMPLES: int = FUZZ.max_examples
"""How many cases each fuzz target runs under the chosen profile."""
