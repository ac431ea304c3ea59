"""Keyframe tracks: glTF sampling, squad, resampling, keyframe reduction.

A track is a strictly increasing array of key times ``times`` (K,) and key
quaternions ``values`` (K, ..., 4), scalar first ``(w, x, y, z)``; the axes
between the first and the last are tracks that share the key times (e.g.
``(K, J, 4)`` for the J joints of a skeleton). Stored keys need not be unit
(real glTF files have norms like 0.99985): every sampled quaternion is
normalized. Interpolation follows the glTF 2.0 animation sampler (Appendix C
of the specification): ``"step"``, ``"linear"`` (slerp with the spec's sign
rule), ``"cubic"`` (``CUBICSPLINE``), plus Shoemake's ``"squad"``. Queries
outside the key range are clamped to the end keys.

Key times and query times are compared and interpolated in float64 (float32
times convert exactly, so a query equal to a stored key time hits that key);
the result has the dtype of ``values``.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import prod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import float_array, raise_zero_norm
from .kernels import tracks as k
from .storage import as_stored

__all__ = [
    "frame_count",
    "frame_times",
    "reduce_keys",
    "resample",
    "sample",
    "sample_tracks",
]

_MODES = {
    "step": k.STEP,
    "linear": k.LINEAR,
    "cubic": k.CUBIC,
    "cubicspline": k.CUBIC,
    "squad": k.SQUAD,
}


# --------------------------------------------------------------------------- validation


def _is_real(x: Any) -> bool:
    """A real scalar (Python or NumPy), not a bool."""
    if isinstance(x, (bool, np.bool_)):
        return False
    return isinstance(x, (int, float, np.integer, np.floating))


def _mode(interpolation: Any) -> int:
    name = interpolation.lower() if isinstance(interpolation, str) else None
    if name not in _MODES:
        raise ValueError(
            "Expected `interpolation` to be one of 'step', 'linear', 'cubic' (glTF "
            f"'CUBICSPLINE') or 'squad', got {interpolation!r}."
        )
    return _MODES[name]


def _float64(x: Any, name: str) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of its own shape (times are compared in float64)."""
    return float_array(x, name, core=(), dtype=np.float64)


def _key_times(times: Any, name: str) -> np.ndarray:
    """Float64 key times: 1-D, at least one, finite, strictly increasing."""
    arr = _float64(times, name)
    if arr.ndim != 1:
        raise ValueError(f"Expected `{name}` to have shape (K,), got {arr.shape}.")
    if arr.shape[0] == 0:
        raise ValueError(f"Expected `{name}` to hold at least one key time, got none.")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"Expected `{name}` to be finite, got {arr[i]} at index {i}.")
    bad = np.flatnonzero(np.diff(arr) <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"Expected `{name}` to be strictly increasing, got {name}[{i}] = {float(arr[i])!r} "
            f"followed by {name}[{i + 1}] = {float(arr[i + 1])!r}."
        )
    return arr


def _key_values(values: Any, n: int, name: str, dtype: Any = None) -> np.ndarray:
    """Key quaternions of shape (n, ..., 4), none of them zero."""
    arr = float_array(values, name, dtype=dtype)
    if arr.ndim < 2 or arr.shape[0] != n:
        raise ValueError(
            f"Expected `{name}` to have shape (K, ..., 4) with K = {n} (one quaternion per "
            f"key time), got {arr.shape}."
        )
    if arr.size and not np.all(np.any(arr != 0.0, axis=-1)):
        raise_zero_norm(arr, name, "a key must be a rotation")
    return arr


def _tangents(
    mode: int, in_tangents: Any, out_tangents: Any, values: np.ndarray, names: tuple[str, str]
) -> tuple[np.ndarray | None, np.ndarray | None]:
    if mode != k.CUBIC:
        for arg, name in zip((in_tangents, out_tangents), names, strict=True):
            if arg is not None:
                raise ValueError(
                    f"`{name}` is only used with interpolation='cubic'; leave it None."
                )
        return None, None
    given = []
    for arg, name in zip((in_tangents, out_tangents), names, strict=True):
        if arg is None:
            raise ValueError(
                f"interpolation='cubic' needs `{name}` (glTF CUBICSPLINE in/out tangents, "
                f"shape {values.shape} like the values)."
            )
        tan = float_array(arg, name, dtype=values.dtype)
        if tan.shape != values.shape:
            raise ValueError(
                f"Expected `{name}` to have the shape of the values {values.shape}, "
                f"got {tan.shape}."
            )
        given.append(tan)
    return given[0], given[1]


def _run(
    mode: int,
    times: np.ndarray,
    offsets: np.ndarray,
    keys: np.ndarray,
    cin: np.ndarray | None,
    cout: np.ndarray | None,
    t: np.ndarray,
) -> np.ndarray:
    """Sample ``keys`` (rows, J, 4) grouped by ``offsets`` at ``t`` (n,): shape (n, G, J, 4)."""
    n = t.shape[0]
    groups = offsets.shape[0] - 1
    tracks = keys.shape[1]
    out = np.empty((n, groups, tracks, 4), dtype=keys.dtype)
    if out.size == 0:
        return out
    if mode == k.SQUAD:
        cont = np.empty_like(keys)
        cin = np.empty_like(keys)
        cout = np.empty_like(keys)
        k.squad_controls(keys.shape[0] * tracks)(times, offsets, keys, cont, cin, cout)
        keys = cont
    elif mode == k.LINEAR:
        cin = cout = np.empty((*keys.shape[:2], 10))  # per-segment slerp set-up, float64
        k.linear_segments(keys.shape[0] * tracks)(offsets, keys, cin)
    elif mode != k.CUBIC:
        cin = cout = keys  # unused by the kernel; same type, so no extra compilation
    # the bucket index pays for its O(keys) pass once the queries outnumber the keys / 8
    if 8 * n >= times.shape[0]:
        buckets = np.empty(times.shape[0], np.int64)
        k.bucket_index(times.shape[0])(times, offsets, buckets)
    else:
        buckets = np.empty(0, np.int64)
    zeros = k.sample(n * groups * tracks)(times, offsets, buckets, t, mode, keys, cin, cout, out)
    if zeros:
        raise ValueError(
            f"The cubic spline of `values` and the tangents is the zero quaternion at {zeros} "
            "query time(s), which is no rotation (glTF asks exporters to avoid this)."
        )
    return out


# --------------------------------------------------------------------------- public API


def sample(
    times: ArrayLike,
    values: ArrayLike,
    t: ArrayLike,
    *,
    interpolation: str = "linear",
    in_tangents: ArrayLike | None = None,
    out_tangents: ArrayLike | None = None,
) -> NDArray[np.floating]:
    """Sample a keyframed rotation track (or several sharing key times) at times ``t``.

    With ``t_k <= t < t_(k+1)`` and ``u = (t - t_k) / (t_(k+1) - t_k)``:

    - ``"step"``: the key ``v_k`` (glTF ``STEP``).
    - ``"linear"``: slerp from ``v_k`` to ``s v_(k+1)``, ``s`` the sign of the
      dot product of the two stored keys (glTF ``LINEAR`` on rotations: the short
      arc of each segment; keys exactly 180° apart in rotation, dot 0, take
      ``s = +1``). As rotations this is scipy's ``Slerp``, which may return the
      opposite sign.
    - ``"cubic"``: glTF ``CUBICSPLINE``: the Hermite spline on the stored
      components, ``(2u³-3u²+1) v_k + d (u³-2u²+u) b_k + (-2u³+3u²) v_(k+1) +
      d (u³-u²) a_(k+1)`` with ``d = t_(k+1) - t_k``, ``b`` the out- and ``a`` the
      in-tangents, then normalized.
    - ``"squad"``: Shoemake's spherical quadrangle spline through the keys, after
      making them sign-continuous (each key negated where its dot product with
      the previous one is negative). Control points come from the neighbouring
      keys, weighted by the key intervals (as in numpy-quaternion's ``squad``),
      so the curve has a continuous angular velocity at every inner key even for
      uneven key spacing. The output is the sign-continuous curve: at a key it
      returns that key's rotation with the sign of the continuous chain.

    Before the first key and after the last the result is the end key (glTF
    clamping); at a key time it is that key, normalized; a single key is a
    constant track. NaN in ``t`` gives NaN rows.

    Parameters
    ----------
    times : array_like, shape (K,)
        Key times, finite and strictly increasing, ``K >= 1``.
    values : array_like, shape (K, ..., 4)
        Key quaternions ``(w, x, y, z)``, not necessarily unit, none zero. The
        middle axes are tracks sharing ``times``.
    t : array_like, any shape
        Query times (real numbers).
    interpolation : {"linear", "step", "cubic", "squad"}, default "linear"
        Case-insensitive; glTF's ``"CUBICSPLINE"`` is accepted for ``"cubic"``.
    in_tangents, out_tangents : array_like, shape (K, ..., 4), optional
        glTF's ``a_k`` and ``b_k``; required with ``"cubic"`` and only then (a
        glTF output accessor stores ``a_k, v_k, b_k`` per key: split it with
        ``acc[0::3], acc[1::3], acc[2::3]``).

    Returns
    -------
    ndarray, shape (*t.shape, ..., 4)
        Unit quaternions, dtype of ``values`` (float32 stays float32).

    Raises
    ------
    ValueError
        Bad ``times`` (empty, unsorted, repeated, non-finite), ``values`` whose
        shape does not match or that hold a zero quaternion, an unknown
        ``interpolation``, missing or misshapen tangents, or a cubic blend that
        is exactly zero.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> times = [0.0, 1.0]
    >>> keys = [[1.0, 0.0, 0.0, 0.0], [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]]
    >>> qb.sample(times, keys, [0.5, 2.0]).round(6)   # 45° about z, then clamped
    array([[0.92388 , 0.      , 0.      , 0.382683],
           [0.707107, 0.      , 0.      , 0.707107]])
    >>> qb.sample(times, keys, 0.5, interpolation="step")
    array([1., 0., 0., 0.])
    """
    mode = _mode(interpolation)
    times = _key_times(times, "times")
    values = _key_values(values, times.shape[0], "values")
    cin, cout = _tangents(mode, in_tangents, out_tangents, values, ("in_tangents", "out_tangents"))
    t = _float64(t, "t")
    n = times.shape[0]
    trail = values.shape[1:-1]
    tracks = prod(trail)
    keys = values.reshape(n, tracks, 4)
    if cin is not None and cout is not None:
        cin = cin.reshape(n, tracks, 4)
        cout = cout.reshape(n, tracks, 4)
    offsets = np.array([0, n], dtype=np.int64)
    out = _run(mode, times, offsets, keys, cin, cout, t.reshape(-1))
    return out.reshape((*t.shape, *trail, 4))


def sample_tracks(
    tracks: Sequence[Any], t: ArrayLike, *, interpolation: str = "linear"
) -> NDArray[np.floating]:
    """Sample many single-quaternion tracks, each with its own key times, in one call.

    All keys are concatenated (with per-track offsets) and sampled by one kernel
    call: every (query, track) pair gets its own interval search. Semantics per
    track are those of :func:`sample`.

    Parameters
    ----------
    tracks : sequence of (times_i, values_i)
        ``times_i`` shape (K_i,) as in :func:`sample`; ``values_i`` shape
        (K_i, 4). With ``interpolation="cubic"`` each track is
        ``(times_i, values_i, in_tangents_i, out_tangents_i)``.
    t : array_like, any shape
        Query times, the same for every track.
    interpolation : {"linear", "step", "cubic", "squad"}, default "linear"

    Returns
    -------
    ndarray, shape (*t.shape, len(tracks), 4)
        Unit quaternions; float32 only when every ``values_i`` is float32.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> turn = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]    # 90° about x
    >>> a = ([0.0, 1.0], [[1.0, 0.0, 0.0, 0.0], turn])
    >>> b = ([0.0, 2.0, 4.0], [[1.0, 0.0, 0.0, 0.0], turn, turn])
    >>> qb.sample_tracks([a, b], [1.0]).round(6)    # a has arrived, b is halfway
    array([[[0.707107, 0.707107, 0.      , 0.      ],
            [0.92388 , 0.382683, 0.      , 0.      ]]])
    """
    mode = _mode(interpolation)
    if isinstance(tracks, (str, bytes, np.ndarray)) or not hasattr(tracks, "__iter__"):
        raise TypeError(
            "Expected `tracks` to be a sequence of (times, values) pairs, "
            f"got {type(tracks).__name__}."
        )
    tracks = list(tracks)
    width = 4 if mode == k.CUBIC else 2
    form = "(times, values, in_tangents, out_tangents)" if width == 4 else "(times, values)"
    parsed = []
    for i, track in enumerate(tracks):
        if isinstance(track, (str, bytes)) or not hasattr(track, "__len__") or len(track) != width:
            raise ValueError(
                f"Expected `tracks[{i}]` to be a {form} "
                f"{'tuple' if width == 4 else 'pair'}, got {type(track).__name__}"
                + (f" of length {len(track)}." if hasattr(track, "__len__") else ".")
            )
        ti = _key_times(track[0], f"tracks[{i}][0]")
        vi = float_array(track[1], f"tracks[{i}][1]")
        if vi.ndim != 2 or vi.shape[0] != ti.shape[0]:
            raise ValueError(
                f"Expected `tracks[{i}][1]` to have shape (K, 4) with K = {ti.shape[0]} "
                f"key times, got {vi.shape}."
            )
        parsed.append([ti, vi, *track[2:]])
    dtype = np.result_type(*[p[1] for p in parsed]) if parsed else np.dtype(np.float64)
    for i, p in enumerate(parsed):
        p[1] = _key_values(p[1], p[0].shape[0], f"tracks[{i}][1]", dtype=dtype)
        if width == 4:
            p[2], p[3] = _tangents(mode, p[2], p[3], p[1], (f"tracks[{i}][2]", f"tracks[{i}][3]"))
    t = _float64(t, "t")
    counts = [p[0].shape[0] for p in parsed]
    offsets = np.zeros(len(parsed) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    if parsed:
        times_all = np.concatenate([p[0] for p in parsed])
        keys = np.concatenate([p[1] for p in parsed]).reshape(-1, 1, 4)
    else:
        times_all = np.empty(0)
        keys = np.empty((0, 1, 4), dtype=dtype)
    cin = cout = None
    if width == 4 and parsed:
        cin = np.concatenate([p[2] for p in parsed]).reshape(-1, 1, 4)
        cout = np.concatenate([p[3] for p in parsed]).reshape(-1, 1, 4)
    out = _run(mode, times_all, offsets, keys, cin, cout, t.reshape(-1))
    return out.reshape((*t.shape, len(parsed), 4))


def _frame_slack(duration: float, fps: float) -> float:
    """How far (in frames) the last key may sit off a whole frame and still count as one.

    Key times in files are often a frame time printed with 6 or 7 digits
    times a frame index (BVH ``Frame Time: 0.0333333``), which drifts from the
    true frame grid by up to about 1e-5 of the clip's duration: that much
    (at least 1e-6 of a frame, at most 1 % of a frame) is rounding, not time.
    """
    return min(0.01, max(1e-6, 1e-5 * duration * fps))


def frame_count(duration: float, fps: float, *, cover: bool = False) -> int:
    """Frames at `fps` from the start of a clip of `duration` seconds.

    The frames up to the last key (the clip ends at the last whole frame), or
    with ``cover=True`` the fewest that reach the last key; a last key within
    rounding of a whole frame (:func:`_frame_slack`) falls on that frame.

    Examples
    --------
    >>> from quatbatch.tracks import frame_count
    >>> frame_count(68 * 0.0333333, 30.0)    # 69 BVH frames, frame time rounded in the file
    69
    >>> frame_count(1.01, 30.0), frame_count(1.01, 30.0, cover=True)
    (31, 32)
    """
    frames = duration * fps
    slack = _frame_slack(duration, fps)
    whole = np.ceil(frames - slack) if cover else np.floor(frames + slack)
    return int(whole) + 1


def frame_times(t0: float, t1: float, fps: float) -> NDArray[np.float64]:
    """Times ``t0 + i / fps`` up to `t1`, ending exactly at `t1` (the last key is kept).

    A frame within rounding of `t1` (:func:`frame_count`) becomes `t1`;
    otherwise `t1` is appended after the last whole frame.

    Examples
    --------
    >>> from quatbatch.tracks import frame_times
    >>> frame_times(0.0, 1.0, 4.0)
    array([0.  , 0.25, 0.5 , 0.75, 1.  ])
    >>> frame_times(0.0, 0.6, 4.0)
    array([0.  , 0.25, 0.5 , 0.6 ])
    """
    times = t0 + np.arange(frame_count(t1 - t0, fps)) / fps
    if abs(t1 - times[-1]) * fps <= _frame_slack(t1 - t0, fps):
        times[-1] = t1
    else:
        times = np.append(times, t1)
    return times


def resample(
    times: ArrayLike,
    values: ArrayLike,
    *,
    fps: float | None = None,
    t: ArrayLike | None = None,
    interpolation: str = "linear",
    in_tangents: ArrayLike | None = None,
    out_tangents: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.floating]]:
    """Bake a track to new key times: uniform frames at ``fps``, or the given ``t``.

    With ``fps`` the frames are ``times[0] + i / fps`` up to ``times[-1]``, and
    the last key time is always a frame (appended when the span is not a whole
    number of frames; a frame within 1e-6 of a frame period of it is snapped to
    it), so the clip keeps its length.

    Parameters
    ----------
    times, values, interpolation, in_tangents, out_tangents
        The track, as in :func:`sample`.
    fps : float, optional
        Frames per second, positive and finite.
    t : array_like, shape (M,), optional
        New key times, finite and strictly increasing. Exactly one of ``fps``
        and ``t`` must be given.

    Returns
    -------
    new_times : ndarray, shape (M,), float64
    new_values : ndarray, shape (M, ..., 4)
        Unit quaternions, dtype of ``values``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> keys = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]    # 180° about y
    >>> new_t, new_q = qb.resample([0.0, 1.0], keys, fps=4)
    >>> new_t
    array([0.  , 0.25, 0.5 , 0.75, 1.  ])
    >>> new_q[2].round(6)
    array([0.707107, 0.      , 0.707107, 0.      ])
    >>> qb.resample([0.0, 0.9], keys, fps=2)[0]         # the last key is kept
    array([0. , 0.5, 0.9])
    """
    if (fps is None) == (t is None):
        raise ValueError("Give exactly one of `fps` and `t`.")
    key_times = _key_times(times, "times")
    if fps is not None:
        if not _is_real(fps):
            raise TypeError(f"Expected `fps` to be a real number, got {type(fps).__name__}.")
        rate = float(fps)
        if not (np.isfinite(rate) and rate > 0.0):
            raise ValueError(f"Expected `fps` to be positive and finite, got {fps!r}.")
        new_times = frame_times(float(key_times[0]), float(key_times[-1]), rate)
    else:
        new_times = _key_times(t, "t")
    new_values = sample(
        key_times,
        values,
        new_times,
        interpolation=interpolation,
        in_tangents=in_tangents,
        out_tangents=out_tangents,
    )
    return new_times, new_values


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
    key_times = _key_times(times, "times")
    n = key_times.shape[0]
    vals = _key_values(values, n, "values")
    tol = _angle_argument(tolerance, "tolerance", degrees)
    if not (np.isfinite(tol) and tol >= 0.0):
        raise ValueError(f"Expected `tolerance` to be finite and >= 0, got {tolerance!r}.")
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
    seg_times, keys = key_times, vals
    if storage is not None:
        keys = as_stored(vals, storage)
        if storage != "float64":
            seg_times = key_times.astype(np.float32).astype(np.float64)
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
        own = float(np.max(_stored_error(vals, keys)))
        if not own <= max(budget, 0.0) and own > 0.0:
            raise ValueError(
                f"Expected `tolerance` to exceed the error of storing the keys as {storage!r} "
                f"({np.degrees(own):.3g} degrees, plus 8 float32 eps): use a larger tolerance "
                "or a finer storage."
            )
    keep = np.empty(n, dtype=np.intp)
    count = k.reduce_keys(
        key_times,
        seg_times,
        vals.reshape(n, tracks, 4),
        keys.reshape(n, tracks, 4),
        max(budget, 0.0),
        limit,
        np.empty(4, keys.dtype),
        keep,
    )
    return keep[:count].copy()


def _stored_error(values: np.ndarray, stored: np.ndarray) -> np.ndarray:
    """Rotation angle between each key and its stored version (``4 atan2(|p - q|, |p + q|)``)."""
    p = values / np.linalg.norm(values, axis=-1, keepdims=True)
    q = stored.astype(np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(np.sum(p * q, axis=-1, keepdims=True) < 0.0, -q, q)
    return 4.0 * np.arctan2(np.linalg.norm(p - q, axis=-1), np.linalg.norm(p + q, axis=-1))


def _angle_argument(value: Any, name: str, degrees: bool) -> float:
    """A real angle in radians (converted from degrees if asked); callers check its range."""
    if not _is_real(value):
        raise TypeError(f"Expected `{name}` to be a real number, got {type(value).__name__}.")
    return float(np.radians(float(value))) if degrees else float(value)
