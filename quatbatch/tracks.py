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

from ._validate import float_array, key_quaternions, key_times, positive_number
from .kernels import tracks as k

__all__ = [
    "frame_count",
    "frame_times",
    "resample",
    "sample",
    "sample_components",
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


def _tangents(
    mode: int,
    in_tangents: Any,
    out_tangents: Any,
    values: np.ndarray,
    names: tuple[str, str],
    core: tuple[int, ...] = (4,),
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
        tan = float_array(arg, name, core=core, dtype=values.dtype)
        if tan.shape != values.shape:
            raise ValueError(
                f"Expected `{name}` to have the shape of the values {values.shape}, "
                f"got {tan.shape}."
            )
        given.append(tan)
    return given[0], given[1]


def _buckets(times: np.ndarray, offsets: np.ndarray, queries: int) -> np.ndarray:
    """The bucket index of the key times, or an empty one when it would not pay.

    It pays for its O(keys) pass once the queries outnumber the keys / 8.
    """
    if 8 * queries < times.shape[0]:
        return np.empty(0, np.int64)
    buckets = np.empty(times.shape[0], np.int64)
    k.bucket_index(times.shape[0])(times, offsets, buckets)
    return buckets


def _run(
    mode: int,
    times: np.ndarray,
    offsets: np.ndarray,
    keys: np.ndarray,
    in_tangents: np.ndarray | None,
    out_tangents: np.ndarray | None,
    t: np.ndarray,
) -> np.ndarray:
    """Sample ``keys`` (rows, J, 4) grouped by ``offsets`` at ``t`` (n,): shape (n, G, J, 4).

    The kernels compute in float64 whatever the keys' dtype, so they run on
    float64 keys only (:func:`_float64_keys`) and a float32 result is the
    float64 one rounded once, as the kernels' own float32 stores would round
    it: the same bits, and one compiled specialization per kernel for both.
    """
    n = t.shape[0]
    groups = offsets.shape[0] - 1
    tracks = keys.shape[1]
    dtype = keys.dtype
    if n * groups * tracks == 0:
        return np.empty((n, groups, tracks, 4), dtype=dtype)
    out = np.empty((n, groups, tracks, 4))
    if mode == k.LINEAR:
        segments = np.empty((*keys.shape[:2], 10))  # per-segment slerp set-up, float64
        k.linear_segments(keys.shape[0] * tracks)(offsets, _float64_keys(keys), segments)
        k.sample_linear(n * groups * tracks)(
            times, offsets, _buckets(times, offsets, n), t, segments, out
        )
        return out.astype(dtype, copy=False)
    into = out_of = keys  # the controls of CUBIC (tangents) and SQUAD (control points)
    if mode == k.SQUAD:  # the controls in the keys' dtype (float32 keys: rounded as stored)
        cont = np.empty_like(keys)
        into = np.empty_like(keys)
        out_of = np.empty_like(keys)
        k.squad_controls(keys.shape[0] * tracks)(times, offsets, keys, cont, into, out_of)
        keys = cont
    elif mode == k.CUBIC and in_tangents is not None and out_tangents is not None:
        into, out_of = in_tangents, out_tangents
    wide = _float64_keys(keys)
    into, out_of = (wide if a is keys else _float64_keys(a) for a in (into, out_of))
    keys = wide
    zeros = k.sample(n * groups * tracks)(
        times, offsets, _buckets(times, offsets, n), t, mode, keys, into, out_of, out
    )
    if zeros:
        raise ValueError(
            f"The cubic spline of `values` and the tangents is the zero quaternion at {zeros} "
            "query time(s), which is no rotation (glTF asks exporters to avoid this)."
        )
    return out.astype(dtype, copy=False)


def _float64_keys(keys: np.ndarray) -> np.ndarray:
    """Keys (or tangents) for the sampling kernels: float64, as their ``load`` reads them anyway.

    float32 to float64 is exact, so a float32 file's keys give the same
    samples; the copy is of the keys, not of the (usually many more) samples.
    """
    return keys if keys.dtype == np.float64 else keys.astype(np.float64)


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
        Key times, finite and strictly increasing, ``K >= 1``, with a finite
        span ``times[-1] - times[0]``.
    values : array_like, shape (K, ..., 4)
        Key quaternions ``(w, x, y, z)``, not necessarily unit, none zero: as
        for :func:`quatbatch.slerp`, one whose ``|q|²`` underflows to 0 in its
        dtype (``1e-200`` in float64) is zero. NaN keys give NaN samples. The
        middle axes are tracks sharing ``times``.
    t : array_like, any shape
        Query times (real numbers); any beyond the keys, infinite ones
        included, clamp to the end keys.
    interpolation : {"linear", "step", "cubic", "squad"}, default "linear"
        Case-insensitive; glTF's ``"CUBICSPLINE"`` is accepted for ``"cubic"``.
    in_tangents, out_tangents : array_like, shape (K, ..., 4), optional
        glTF's ``a_k`` and ``b_k``; required with ``"cubic"`` and only then (a
        glTF output accessor stores ``a_k, v_k, b_k`` per key: split it with
        ``acc[0::3], acc[1::3], acc[2::3]``).

    Returns
    -------
    ndarray, shape ``(*t.shape, ..., 4)``
        Unit quaternions, dtype of ``values`` (float32 stays float32).

    Raises
    ------
    ValueError
        Bad ``times`` (empty, unsorted, repeated, non-finite, or a span that
        overflows), ``values`` whose shape does not match or that hold a zero
        quaternion, an unknown ``interpolation``, missing or misshapen
        tangents, or a cubic blend that is exactly zero.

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
    times = key_times(times, "times")
    values = key_quaternions(values, times.shape[0], "values")
    a, b = _tangents(mode, in_tangents, out_tangents, values, ("in_tangents", "out_tangents"))
    t = _float64(t, "t")
    n = times.shape[0]
    trail = values.shape[1:-1]
    tracks = prod(trail)
    keys = values.reshape(n, tracks, 4)
    if a is not None and b is not None:
        a = a.reshape(n, tracks, 4)
        b = b.reshape(n, tracks, 4)
    offsets = np.array([0, n], dtype=np.int64)
    out = _run(mode, times, offsets, keys, a, b, t.reshape(-1))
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
    ndarray, shape ``(*t.shape, len(tracks), 4)``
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
        ti = key_times(track[0], f"tracks[{i}][0]")
        vi = float_array(track[1], f"tracks[{i}][1]")
        if vi.ndim != 2 or vi.shape[0] != ti.shape[0]:
            raise ValueError(
                f"Expected `tracks[{i}][1]` to have shape (K, 4) with K = {ti.shape[0]} "
                f"key times, got {vi.shape}."
            )
        parsed.append([ti, vi, *track[2:]])
    dtype = np.result_type(*[p[1] for p in parsed]) if parsed else np.dtype(np.float64)
    for i, p in enumerate(parsed):
        p[1] = key_quaternions(p[1], p[0].shape[0], f"tracks[{i}][1]", dtype=dtype)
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
    a = b = None
    if width == 4 and parsed:
        a = np.concatenate([p[2] for p in parsed]).reshape(-1, 1, 4)
        b = np.concatenate([p[3] for p in parsed]).reshape(-1, 1, 4)
    out = _run(mode, times_all, offsets, keys, a, b, t.reshape(-1))
    return out.reshape((*t.shape, len(parsed), 4))


def _frame_slack(duration: float, fps: float) -> float:
    """How far (in frames) the last key may sit off a whole frame and still count as one.

    Key times in files are often a frame time printed with 6 or 7 digits
    times a frame index (BVH ``Frame Time: 0.0333333``), which drifts from the
    true frame grid by up to about 1e-5 of the clip's duration: that much
    (at least 1e-6 of a frame, at most 1 % of a frame) is rounding, not time.
    """
    return min(0.01, max(1e-6, 1e-5 * duration * fps))


#: More frames than a float64 array can hold (its bytes beyond the address space).
_MAX_FRAMES = 2.0**60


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
    if not frames < _MAX_FRAMES:  # (also inf and NaN)
        raise ValueError(
            f"Expected `fps` and the clip's duration to give a frame count an array can hold: "
            f"`fps`={fps!r} over {duration!r} s is {frames:.3g} frames."
        )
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
    knots = key_times(times, "times")
    if fps is not None:
        rate = positive_number(fps, "fps")
        new_times = frame_times(float(knots[0]), float(knots[-1]), rate)
    else:
        new_times = key_times(t, "t").copy()  # a new array, never a view of the caller's `t`
    new_values = sample(
        knots,
        values,
        new_times,
        interpolation=interpolation,
        in_tangents=in_tangents,
        out_tangents=out_tangents,
    )
    return new_times, new_values


def sample_components(
    times: ArrayLike,
    values: ArrayLike,
    t: ArrayLike,
    *,
    interpolation: str = "linear",
    in_tangents: ArrayLike | None = None,
    out_tangents: ArrayLike | None = None,
) -> NDArray[np.floating]:
    """Componentwise keyframe sampling with glTF semantics (translation, scale, weights).

    ``"step"``, ``"linear"`` (``(1 - u) v_k + u v_{k+1}``) or ``"cubic"`` (glTF
    CUBICSPLINE, the same Hermite basis as the rotation sampler in
    :func:`sample`, without the normalization); times outside the keys clamp to
    the end keys; NaN times give NaN rows. Computed in float64, returned in
    the dtype of `values`.

    Parameters
    ----------
    times : array_like, shape (K,)
        Key times, finite and strictly increasing.
    values : array_like, shape (K, C)
        Key values: C components each.
    t : array_like, shape (...)
        Query times.
    interpolation : {"step", "linear", "cubic"}
    in_tangents, out_tangents : array_like, shape (K, C), optional
        The CUBICSPLINE tangents ``a_k`` and ``b_k``; only with ``"cubic"``.

    Returns
    -------
    ndarray, shape (..., C)

    Examples
    --------
    >>> from quatbatch.tracks import sample_components
    >>> sample_components([0.0, 2.0], [[0.0, 0.0, 0.0], [4.0, 2.0, 0.0]], [-1.0, 0.5, 3.0])
    array([[0. , 0. , 0. ],
           [1. , 0.5, 0. ],
           [4. , 2. , 0. ]])
    """
    mode = _mode(interpolation)
    if mode == k.SQUAD:
        raise ValueError("Expected `interpolation` to be 'step', 'linear' or 'cubic', got 'squad'.")
    times = key_times(times, "times")
    vals = float_array(values, "values", core=())
    if vals.ndim != 2 or vals.shape[0] != times.shape[0]:
        raise ValueError(
            f"Expected `values` to have shape (K, C) with K = {times.shape[0]}, got {vals.shape}."
        )
    a, b = _tangents(mode, in_tangents, out_tangents, vals, ("in_tangents", "out_tangents"), ())
    tt = _float64(t, "t")
    if tt.size * vals.shape[1] == 0:
        return np.empty((*tt.shape, vals.shape[1]), dtype=vals.dtype)
    out = np.empty((tt.size, vals.shape[1]))  # float64, rounded once: see _run
    keys = _float64_keys(vals)
    into = keys if a is None else _float64_keys(a)
    out_of = keys if b is None else _float64_keys(b)
    k.sample_components(out.size)(times, tt.reshape(-1), mode, keys, into, out_of, out)
    return out.astype(vals.dtype, copy=False).reshape((*tt.shape, vals.shape[1]))
