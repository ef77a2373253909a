"""Tests of tpdmp.core._numerics: the fast log-sum-exp equals scipy's."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp as scipy_logsumexp

from tpdmp.core._numerics import logsumexp


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("axis", [0, 1, -1, (0, 2), (1, 2), (0, 1, 2)])
@pytest.mark.parametrize("keepdims", [False, True])
def test_logsumexp_equals_scipy(seed, axis, keepdims):
    rng = np.random.default_rng(seed)
    a = rng.normal(scale=50.0, size=(4, 5, 6))
    a[1] = -np.inf  # whole slabs of -inf give -inf
    a[2, 3, :] = -np.inf  # a -inf row along the last axis
    a[0, rng.random((5, 6)) < 0.3] = -np.inf  # scattered -inf entries
    a[3, 0, 0] = -1e300  # extreme but finite
    with np.errstate(divide="ignore"):
        expected = scipy_logsumexp(a, axis=axis, keepdims=keepdims)
    got = logsumexp(a, axis=axis, keepdims=keepdims)
    assert got.shape == expected.shape
    np.testing.assert_array_equal(np.isneginf(got), np.isneginf(expected))
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=0)


def test_logsumexp_large_values_do_not_overflow():
    a = np.array([[1000.0, 1000.0], [-1000.0, -1000.0 + np.log(3.0)]])
    np.testing.assert_allclose(logsumexp(a), [1000.0 + np.log(2.0), -1000.0 + np.log(4.0)],
                               rtol=1e-15)
    np.testing.assert_allclose(logsumexp(a, axis=0), scipy_logsumexp(a, axis=0), rtol=1e-15)
