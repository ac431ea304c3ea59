"""Keyframe reduction: the fewest keys that linear sampling reproduces within a bound.

:func:`reduce_keys` measures its bound on the keys as a reader decodes them
from the file they will be stored in (:mod:`quatbatch.storage`) and never makes
a new slerp segment whose direction a float32 reader could get wrong.
"""

from __future__ import annotations

from math import prod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import is_real, key_quaternions, key_times, nonnegative_number
from .kernels import tracks as k
from .storage import as_stored

__all__ = ["reduce_keys"]


def reduce_keys(
    times: ArrayLike,
    values: ArrayLike,
    tolerance: float,
    *,
    degrees: bool = False,
    max_segment_angle: float | None = None,
    storage: str | None = None,
) -> NDArray[np.intp]:
    """Indices of a small subset of keys that linear sampling reproduces within ``tolerance``.

    Guarantee: with ``idx = reduce_keys(times, values, tol, storage=s)`` and
    ``kt``, ``kv`` the key times and values as a reader decodes them once
    stored as ``s`` (:func:`quatbatch.storage.as_stored`; times as float32
    unless ``s`` is ``"float64"``), ``sample(kt[idx], kv[idx], times)``
    differs from ``values`` by at most ``tol`` at every key time and for every
    track in the middle axes (one index set shared by all tracks), measured as
    the rotation angle ``4 atan2(|p - q|, |p + q|)`` of sign-aligned unit
    quaternions ``p``, ``q`` (``2 acos|p·q|``, computed accurately). So a file
    never exceeds the tolerance it was written with, float32 rounding and
    quantization included. The first and last keys are always kept.

    No kept segment spans ``max_segment_angle`` or more (120 degrees by
    default) unless it joins two neighbouring keys of the input: near 180
    degrees the direction of slerp between two keys is decided by the sign of
    a dot product close to 0, which a reader computing in float32 may get the
    other way, turning the whole segment.

    The method is greedy maximal segments: from each kept key, the farthest
    key whose slerp segment (glTF sign rule) still fits every key in between,
    found by galloping and bisection, ``O(K J log K)`` for smooth data (well
    under a second for 1e5 keys). The error check is made on the interpolant
    computed and rounded exactly as :func:`sample` returns it.

    Parameters
    ----------
    times : array_like, shape (K,)
        Key times, finite and strictly increasing.
    values : array_like, shape (K, ..., 4)
        Key quaternions (not necessarily unit), tracks in the middle axes.
    tolerance : float
        Largest rotation angle allowed, finite and ``>= 0``; radians, or
        degrees with ``degrees=True``.
    degrees : bool, default False
        Whether `tolerance` and `max_segment_angle` are in degrees.
    max_segment_angle : float, optional
        The angle a new segment must stay below, in ``(0, 180]`` degrees (or
        the same in radians); default 120 degrees.
    storage : {"float64", "float32", "int16", "int8"}, optional
        How the kept keys will be stored (see :mod:`quatbatch.storage`);
        default: the dtype of `values` (float32 or float64), with times kept
        in float64. ``"int16"`` and ``"int8"`` need every component in
        [-1, 1].

    Returns
    -------
    ndarray of int, shape (M,)
        Sorted indices into the keys, ``idx[0] == 0`` and ``idx[-1] == K - 1``.

    Raises
    ------
    ValueError
        Times not strictly increasing (also once rounded to float32 for a
        float32 or integer storage), a zero key, a tolerance or segment limit
        out of range, an unknown storage, components outside [-1, 1] for an
        integer storage.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> times = np.arange(5.0)
    >>> half = np.radians([0, 10, 20, 30, 30]) / 2     # constant speed, then stop
    >>> keys = np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], axis=-1)
    >>> qb.reduce_keys(times, keys, 0.01, degrees=True)
    array([0, 3, 4])

    A steady spin of 100 degrees per key keeps every key: two keys apart
    would make a 200-degree segment, which slerp would take the short way.

    >>> spin = qb.from_axis_angle([0.0, 0.0, 1.0], np.radians(100.0) * times)
    >>> qb.reduce_keys(times, spin, 1.0, degrees=True)
    array([0, 1, 2, 3, 4])
    """
    knots = key_times(times, "times")
    n = knots.shape[0]
    vals = key_quaternions(values, n, "values")
    tol = _angle_argument(nonnegative_number(tolerance, "tolerance"), "tolerance", degrees)
    if max_segment_angle is None:
        limit = 2.0 * np.pi / 3.0
    else:
        limit = _angle_argument(max_segment_angle, "max_segment_angle", degrees)
        if not 0.0 < limit <= np.pi * (1.0 + 1e-15):
            top = "180 degrees" if degrees else "pi"
            raise ValueError(
                f"Expected `max_segment_angle` to be in (0, {top}], got {max_segment_angle!r}."
            )
    tracks = prod(vals.shape[1:-1])
    if n == 1:
        return np.zeros(1, dtype=np.intp)
    if tracks == 0:
        return np.array([0, n - 1], dtype=np.intp)
    seg_times, keys = knots, vals
    if storage is not None:
        keys = as_stored(vals, storage)
        if storage != "float64":
            seg_times = knots.astype(np.float32).astype(np.float64)
            if not np.all(np.diff(seg_times) > 0.0):
                raise ValueError(
                    "Expected `times` to stay strictly increasing once rounded to float32 "
                    f"(storage {storage!r})."
                )
    # A little under the tolerance, so that a reader computing the same slerp with
    # other rounding still finds the bound kept: a hair for float64 keys; for float32
    # keys 8 float32 eps (5e-5 degrees), the rounding of a reader that interpolates
    # in float64 but not its final float32 result, or in float32 throughout.
    margin = 8.0 * float(np.finfo(np.float32).eps) if keys.dtype == np.float32 else 0.0
    budget = tol * (1.0 - 1e-10) - margin
    if storage is not None:
        own = float(np.max(sign_aligned_angle(vals, keys)))
        if not own <= max(budget, 0.0) and own > 0.0:
            raise ValueError(
                f"Expected `tolerance` to exceed the error of storing the keys as {storage!r} "
                f"({np.degrees(own):.3g} degrees, plus 8 float32 eps): use a larger tolerance "
                "or a finer storage."
            )
    keep = np.empty(n, dtype=np.intp)
    count = k.reduce_keys(
        knots,
        seg_times,
        vals.reshape(n, tracks, 4),
        keys.reshape(n, tracks, 4),
        max(budget, 0.0),
        limit,
        np.empty(4, keys.dtype),
        keep,
    )
    return keep[:count].copy()


def sign_aligned_angle(values: np.ndarray, stored: np.ndarray) -> np.ndarray:
    """Rotation angle between matching quaternions, by the formula of :func:`reduce_keys`'s bound.

    ``4 atan2(|p - q|, |p + q|)`` of the unit ``p``, ``q``, ``q``'s sign turned
    to ``p``'s. Here it measures the error of storing the keys; the compressor
    (:mod:`quatbatch.compress`) measures with it its candidate keys against the
    source and the span of each new segment, so that it checks the very
    formula of the bound (not :func:`quatbatch.angle_between`'s).

    Parameters
    ----------
    values, stored : ndarray, shape (..., 4)
        Non-zero quaternions of the same shape.

    Returns
    -------
    ndarray of float64, shape (...)
        Angles in radians, in ``[0, pi]``.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.reduction import sign_aligned_angle
    >>> quarter = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    >>> keys = np.array([[1.0, 0.0, 0.0, 0.0]] * 2)
    >>> np.degrees(sign_aligned_angle(keys, np.array([quarter, [-2.0, 0.0, 0.0, 0.0]])))
    array([90.,  0.])
    """
    p = values / np.linalg.norm(values, axis=-1, keepdims=True)
    q = stored.astype(np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(np.sum(p * q, axis=-1, keepdims=True) < 0.0, -q, q)
    angle: np.ndarray = 4.0 * np.arctan2(
        np.linalg.norm(p - q, axis=-1), np.linalg.norm(p + q, axis=-1)
    )
    return angle


def _angle_argument(value: Any, name: str, degrees: bool) -> float:
    """A real angle in radians (converted from degrees if asked); callers check its range."""
    if not is_real(value):
        raise TypeError(f"Expected `{name}` to be a real number, got {type(value).__name__}.")
    return float(np.radians(float(value))) if degrees else float(value)
