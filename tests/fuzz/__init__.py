"""Fuzzing of every entry point. Case counts scale with ``DDMPC_FUZZ_SCALE`` (default 1: the
counts CI runs and the docs quote; ``make test-fast`` runs a tenth). Each fuzz test checks by
itself, at its end, that it really tried its cases (:func:`fuzz_cases`), so the check holds in
any order and on any pytest-xdist worker."""

import os

import pytest
from hypothesis import HealthCheck, settings

#: the largest scale accepted (a typo must not start a night-long run)
MAX_SCALE = 20.0


def fuzz_scale() -> float:
    """``DDMPC_FUZZ_SCALE`` as a number in (0, :data:`MAX_SCALE`]; anything else stops the run."""
    text = os.environ.get("DDMPC_FUZZ_SCALE", "1")
    try:
        scale = float(text)
    except ValueError:
        scale = float("nan")
    if not 0.0 < scale <= MAX_SCALE:
        raise pytest.UsageError(f"DDMPC_FUZZ_SCALE: must be a number in (0, {MAX_SCALE:g}], got {text!r}")
    return scale


def fuzz_cases(counts: dict, key: str, n: int, share: float = 1 / 3):
    """Decorator for a hypothesis test that bumps ``counts[key]`` once per case: seeded
    (derandomised) settings for ``n`` cases scaled by :func:`fuzz_scale` (at least 5), and a
    check after the test (``tests/fuzz/conftest.py``) that at least ``share`` of them were
    tried (hypothesis stops early where a strategy's space is exhausted)."""
    cases = max(5, round(n * fuzz_scale()))

    def decorate(test):
        test = settings(max_examples=cases, deadline=None, derandomize=True, database=None,
                        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])(test)
        return pytest.mark.fuzz_cases(counts, key, max(1, int(cases * share)))(test)
    return decorate
