"""Safety invariants hold for random target streams (property-based)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hardware.safety import SafetyLimits, clamp_to_limits, limit_step, safe_target
from robopfnn.errors import ConfigError

N = 4
LIMITS = SafetyLimits(np.array([-1.0, -2.0, 0.0, -0.5]), np.array([1.0, 0.5, 3.0, 0.5]),
                      np.array([0.05, 0.1, 0.02, 0.3]))
finite = st.floats(-10, 10, allow_nan=False)
anything = st.one_of(finite, st.just(np.nan), st.just(np.inf), st.just(-np.inf))


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, (60, N), elements=anything),
       hnp.arrays(np.float64, N, elements=st.floats(-1, 1)))
def test_random_streams_never_leave_limits_or_jump(targets: np.ndarray, start: np.ndarray) -> None:
    q = clamp_to_limits(start, LIMITS.lower, LIMITS.upper)
    for target in targets:
        nxt = safe_target(target, q, LIMITS)
        assert np.all(np.abs(nxt - q) <= LIMITS.max_step + 1e-12)
        assert np.all(nxt >= LIMITS.lower) and np.all(nxt <= LIMITS.upper)
        assert np.all(np.isfinite(nxt))
        q = nxt


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, N, elements=finite), hnp.arrays(np.float64, N, elements=finite))
def test_outside_start_steps_back_in(target: np.ndarray, start: np.ndarray) -> None:
    nxt = safe_target(target, start, LIMITS)
    assert np.all(np.abs(nxt - start) <= LIMITS.max_step + 1e-12)
    dist = lambda q: np.maximum(LIMITS.lower - q, 0) + np.maximum(q - LIMITS.upper, 0)  # noqa: E731
    assert np.all(dist(nxt) <= np.maximum(dist(start) - LIMITS.max_step, 0) + 1e-12)


@settings(max_examples=100, deadline=None)
@given(hnp.arrays(np.float64, N, elements=st.floats(-0.5, 0.5)),
       hnp.arrays(np.float64, N, elements=st.floats(-0.01, 0.01)))
def test_safe_targets_pass_unchanged(q: np.ndarray, delta: np.ndarray) -> None:
    q = clamp_to_limits(q, LIMITS.lower, LIMITS.upper)
    target = clamp_to_limits(q + delta, LIMITS.lower, LIMITS.upper)
    np.testing.assert_array_equal(safe_target(target, q, LIMITS), target)


def test_examples() -> None:
    q = np.zeros(N)
    out = safe_target(np.array([5.0, -5.0, np.nan, 0.1]), q, LIMITS)
    np.testing.assert_allclose(out, [0.05, -0.1, 0.0, 0.1])
    np.testing.assert_allclose(limit_step(np.array([1.0]), np.array([0.0]), np.array([0.3])),
                               [0.3])


def test_limits_validation() -> None:
    with pytest.raises(ConfigError, match="lower < upper"):
        SafetyLimits.uniform([0.0], [0.0], 0.1)
    with pytest.raises(ConfigError, match="max_step"):
        SafetyLimits.uniform([0.0], [1.0], 0.0)
