"""Componentwise keyframe sampling (translation, scale, weights) against NumPy and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from quatbatch.tracks import sample_components

TIMES = np.array([0.0, 0.5, 1.25, 2.0, 3.5])
VALUES = np.random.default_rng(3).normal(size=(5, 3))
QUERIES = np.concatenate([[-1.0, 0.0, 0.5, 3.5, 9.0], np.random.default_rng(4).uniform(0, 3.5, 50)])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_linear_is_numpy_interp_per_component(dtype):
    got = sample_components(TIMES, VALUES.astype(dtype), QUERIES)
    assert got.dtype == dtype and got.shape == (QUERIES.size, 3)
    v = VALUES.astype(dtype).astype(np.float64)
    want = np.stack([np.interp(QUERIES, TIMES, v[:, c]) for c in range(3)], axis=-1)
    np.testing.assert_allclose(got, want.astype(dtype), rtol=0, atol=4 * np.finfo(dtype).eps)


def test_step_holds_the_previous_key_and_clamps():
    got = sample_components(TIMES, VALUES, QUERIES, interpolation="step")
    i = np.clip(np.searchsorted(TIMES, QUERIES, side="right") - 1, 0, 4)
    np.testing.assert_array_equal(got, VALUES[i])


def test_cubic_is_scipys_hermite_segment_by_segment():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))  # in and out tangents
    got = sample_components(TIMES, VALUES, QUERIES, interpolation="cubic", in_tangents=a,
                            out_tangents=b)  # fmt: skip
    for q, row in zip(QUERIES, got, strict=True):
        k = int(np.clip(np.searchsorted(TIMES, q, side="right") - 1, 0, 3))
        spline = CubicHermiteSpline(TIMES[k : k + 2], VALUES[k : k + 2], np.stack([b[k], a[k + 1]]))
        want = spline(np.clip(q, TIMES[0], TIMES[-1]))
        np.testing.assert_allclose(row, want, rtol=1e-12, atol=1e-12)


def test_nan_times_shapes_and_a_single_key():
    got = sample_components(TIMES, VALUES, [[np.nan, 0.5], [1.0, np.nan]])
    assert got.shape == (2, 2, 3)
    assert np.isnan(got[0, 0]).all() and np.isnan(got[1, 1]).all()
    np.testing.assert_array_equal(got[0, 1], VALUES[1])
    np.testing.assert_array_equal(sample_components([2.0], [[1.0, 2.0]], [0.0, 5.0]),
                                  [[1.0, 2.0], [1.0, 2.0]])  # fmt: skip
    assert sample_components(TIMES, VALUES, np.empty(0)).shape == (0, 3)


def test_errors():
    with pytest.raises(ValueError, match="'step', 'linear' or 'cubic', got 'squad'"):
        sample_components(TIMES, VALUES, 0.5, interpolation="squad")
    with pytest.raises(ValueError, match=r"`values` to have shape \(K, C\) with K = 5"):
        sample_components(TIMES, VALUES[:4], 0.5)
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        sample_components(TIMES[::-1], VALUES, 0.5)
    with pytest.raises(ValueError, match="interpolation='cubic' needs `in_tangents`"):
        sample_components(TIMES, VALUES, 0.5, interpolation="cubic")
    with pytest.raises(ValueError, match="`in_tangents` is only used with interpolation='cubic'"):
        sample_components(TIMES, VALUES, 0.5, in_tangents=VALUES)
    with pytest.raises(ValueError, match="`out_tangents` to have the shape of the values"):
        sample_components(TIMES, VALUES, 0.5, interpolation="cubic", in_tangents=VALUES,
                          out_tangents=VALUES[:, :2])  # fmt: skip
