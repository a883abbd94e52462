"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# the tests build their own settings; nothing from the developer's environment leaks in
for _name in list(os.environ):
    if _name.startswith("MARSYARD_"):
        del os.environ[_name]

# Property tests: no per-example deadline and no "too slow" health check (on the shared CI
# machine an example may take a second for reasons that are not the code's), one fixed
# sequence of examples per test (CI runs once: a run must say what the last one said), and
# no example database written into the checkout.
settings.register_profile(
    "suite",
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("suite")
