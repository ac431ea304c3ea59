"""Interpolation between rotations: slerp, nlerp, power, angle_between.

Quaternions are the last axis of a float array, scalar first ``(w, x, y, z)``.
Every function accepts any leading shape (binary ones broadcast like NumPy),
keeps float32 as float32 (other real input becomes float64), takes the
parameter ``t`` in the dtype of the quaternions, normalizes its endpoints
itself and never modifies its inputs. Sequences along an axis (cumprod,
unflip, mean) are in :mod:`quatbatch.sequences`.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import prod
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _jit
from ._dispatch import dask_dispatch
from ._validate import (
    IndexedMessage,
    broadcast_rows,
    first_index,
    float_array,
    raise_zero_norm,
    ready_lists,
    ready_rows,
    same_dtype,
)
from .kernels import interp as k

__all__ = ["angle_between", "nlerp", "power", "slerp"]


#: The empty ``t`` array of a slerp whose every row takes the scalar ``t0`` (never written).
_NO_T = {np.dtype(np.float64): np.empty(0), np.dtype(np.float32): np.empty(0, np.float32)}


def _ready_t(t: np.ndarray, q0: np.ndarray, n: int) -> bool:
    """A ``t`` array the small-call path takes as it is: 1-D, the dtype of ready ``(n, 4)``
    endpoints, C-contiguous, aligned, writeable, with a value per row or one for all."""
    return (
        q0.ndim == 2
        and t.dtype is q0.dtype
        and t.ndim == 1
        and (t.shape[0] == n or t.shape[0] == 1)
        and t.flags.carray
    )


def _interp_operands(
    q0: ArrayLike, q1: ArrayLike, t: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, ...], Sequence[np.ndarray]]:
    if ready_rows(q0, q1) < 0:  # else: nothing to coerce
        q0, q1 = same_dtype(float_array(q0, "q0"), float_array(q1, "q1"))
    if TYPE_CHECKING:  # float ndarrays: ready as they were, or made so by float_array
        assert isinstance(q0, np.ndarray) and isinstance(q1, np.ndarray)
    t = float_array(t, "t", (), dtype=q0.dtype)
    if t.ndim == 0:  # one t for every row: a 1-row operand (stride 0), no 3-way broadcast
        shape, (f0, f1) = broadcast_rows(((q0, 1), (q1, 1)), ("q0", "q1"))
        return q0, q1, t, shape, (f0, f1, t.reshape(1))
    shape, flat = broadcast_rows(((q0, 1), (q1, 1), (t, 0)), ("q0", "q1", "t"))
    return q0, q1, t, shape, flat


def slerp(
    q0: ArrayLike, q1: ArrayLike, t: ArrayLike, *, shortest: bool = True
) -> NDArray[np.floating]:
    """Spherical linear interpolation from ``q0`` (at ``t = 0``) to ``q1`` (at ``t = 1``).

    ``slerp(q0, q1, t) = (sin((1-t)θ) q0 + sin(tθ) q1) / sin θ`` with
    ``cos θ = q0·q1``: the point a fraction ``t`` of the way along the great
    arc joining the two unit quaternions, so equal steps in ``t`` are equal
    increments of rotation angle (plain linear interpolation is not). The
    arc angle is computed as ``θ = 2 atan2(|q0 - q1|, |q0 + q1|)``, which keeps
    full accuracy for nearly equal and nearly opposite endpoints.

    ``q`` and ``-q`` are the same rotation, and the closer of the two
    representations is the one to interpolate to: with ``shortest=True``
    (default) ``q1`` is replaced by ``-q1`` whenever ``q0·q1 < 0``, which gives
    the shorter of the two rotation paths (angle at most 180 degrees).
    ``shortest=False`` interpolates the quaternions as given: the path may be
    the long way round (rotation angle ``2π`` minus the short one).

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
        Endpoints; need not be unit (they are normalized first) but must be
        non-zero: a zero quaternion is a ``ValueError`` naming ``q0`` or ``q1``
        and its index.
    t : array_like, shape (...)
        Interpolation parameter, in the dtype of the quaternions. Leading
        shapes of ``q0``, ``q1`` and ``t`` broadcast together: for ``T`` values
        of ``t`` per pair of ``N`` pairs, pass ``t[:, None]`` (shape ``(T, 1)``)
        and get ``(T, N, 4)``. ``t`` outside ``[0, 1]`` extrapolates along the
        same great circle; NaN gives a NaN row.
    shortest : bool, default True
        Take the shorter arc (see above). When ``q0·q1 == 0`` exactly (a
        180-degree relative turn) both arcs are equally long and ``q1`` is
        used as given.

    Returns
    -------
    ndarray, shape (broadcast(...), 4)
        Unit quaternions. At ``t = 0`` the result is ``q0 / |q0|`` exactly and
        at ``t = 1`` it is ``q1 / |q1|`` exactly, negated when ``shortest``
        flipped it (same rotation). Equal endpoints give no NaN; exactly
        opposite endpoints with ``shortest=False`` (a full 360-degree turn, any
        great circle fits) go through a fixed quaternion perpendicular to
        ``q0``.

    See Also
    --------
    nlerp : cheaper, exact ends, but unequal increments.
    power : ``slerp(q0, q1, t) = q0 (q0⁻¹ q1)^t`` as rotations.

    Examples
    --------
    From fixed angles (0, 90°, 0) to (90°, 0, 90°) (extrinsic ``"xyz"``),
    i.e. from ``(0.7071, 0, 0.7071, 0)`` to ``(0.5, 0.5, 0.5, 0.5)``;
    consecutive samples are equal angles apart.

    >>> import numpy as np, quatbatch as qb
    >>> a = [np.sqrt(0.5), 0, np.sqrt(0.5), 0]
    >>> b = [0.5, 0.5, 0.5, 0.5]
    >>> q = qb.slerp(a, b, np.linspace(0, 1, 5))
    >>> q.round(4)
    array([[0.7071, 0.    , 0.7071, 0.    ],
           [0.6935, 0.1379, 0.6935, 0.1379],
           [0.6533, 0.2706, 0.6533, 0.2706],
           [0.5879, 0.3928, 0.5879, 0.3928],
           [0.5   , 0.5   , 0.5   , 0.5   ]])
    >>> np.degrees(qb.angle_between(q[:-1], q[1:])).round(6)
    array([22.5, 22.5, 22.5, 22.5])

    The short and the long way between the identity and a 90-degree turn:

    >>> quarter = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> half = qb.slerp([1, 0, 0, 0], quarter, 0.5)
    >>> float(np.degrees(qb.angle_between([1, 0, 0, 0], half)).round(6))
    45.0
    >>> long = qb.slerp([1, 0, 0, 0], np.negative(quarter), 0.5, shortest=False)
    >>> float(np.degrees(qb.angle_between([1, 0, 0, 0], long)).round(6))
    135.0
    """
    scalar_t = type(t) is float
    n = ready_rows(q0, q1) if scalar_t or type(t) is np.ndarray else -1
    if n < 0 and scalar_t:
        q0, q1, n = ready_lists(q0, q1)
    if n >= 0 and not scalar_t:
        if TYPE_CHECKING:  # ready_rows gives n >= 0 for float ndarrays only; t is one
            assert isinstance(q0, np.ndarray) and isinstance(t, np.ndarray)
        if not _ready_t(t, q0, n):
            n = -1
    if n >= 0:  # nothing to coerce or broadcast: straight to the kernel
        if TYPE_CHECKING:  # ready_rows / ready_lists give n >= 0 for float ndarrays only
            assert isinstance(q0, np.ndarray) and isinstance(q1, np.ndarray)
        # (a Python float t goes in as it is, with an empty t array: the kernel rounds it)
        dt = q0.dtype
        run = k.slerp.entries.get(dt) if n < _jit.PARALLEL_THRESHOLD else None
        run = run or k.slerp(n, dt)
        ft, t0 = (_NO_T[dt], t) if scalar_t else (t, 0.0)
        if q0.ndim == 2:
            out: np.ndarray = np.empty((n, 4), dt)
            z0, z1, big = run(q0, q1, ft, t0, bool(shortest), out)
        else:
            out = np.empty(4, dt)
            z0, z1, big = run(q0[None], q1[None], ft, t0, bool(shortest), out[None])
        if big:  # rows beyond the fast range (rare): the general path redoes them with libm
            return _slerp(q0, q1, t, shortest=shortest)
        if z0 or z1:
            _slerp_zero(q0, q1, z0)
        return out
    return _slerp(q0, q1, t, shortest=shortest)


@dask_dispatch(public=slerp)
def _slerp(
    q0: ArrayLike, q1: ArrayLike, t: ArrayLike, *, shortest: bool = True
) -> NDArray[np.floating]:
    """:func:`slerp` for every input its small-call path does not take."""
    q0, q1, _, shape, (f0, f1, ft) = _interp_operands(q0, q1, t)
    out = np.empty((*shape, 4), dtype=q0.dtype)
    flat = out.reshape(-1, 4)
    n = flat.shape[0]
    if f0.shape[0] == n and f1.shape[0] == n:
        z0, z1 = _slerp_each_row(f0, f1, ft, bool(shortest), flat)
    else:
        z0, z1 = _slerp_broadcast(f0, f1, ft, bool(shortest), flat)
    if z0 or z1:
        _slerp_zero(q0, q1, z0)
    return out


#: Rows per block of :func:`_slerp_broadcast` (2 MB per float64 endpoint, 16 parallel tasks).
_BROADCAST_BLOCK = 1 << 16


def _slerp_broadcast(
    f0: np.ndarray, f1: np.ndarray, ft: np.ndarray, shortest: bool, flat: np.ndarray
) -> tuple[bool, bool]:
    """Slerp into ``flat`` when an endpoint is one row reused for every row (README quick start).

    That row is repeated into a block and the main kernel runs block by block:
    the same answers as for the endpoint given on every row, at the main
    kernel's vectorized speed (2-5x :func:`kernels.interp.slerp_rows`'
    run-time strides, measured), in bounded memory, and without compiling
    ``slerp_rows`` (a second kernel, seconds cold) except for the rare rows
    beyond the fast range. Returns the zero-endpoint flags ``(z0, z1)``.
    """
    n = flat.shape[0]
    if n <= _BROADCAST_BLOCK:  # one block (the common case), without the loop's slicing
        a = f0 if f0.shape[0] == n else f0.repeat(n, axis=0)
        b = f1 if f1.shape[0] == n else f1.repeat(n, axis=0)
        return _slerp_each_row(a, b, ft, shortest, flat)
    step = _BROADCAST_BLOCK
    rows0 = None if f0.shape[0] == n else f0.repeat(step, axis=0)
    rows1 = None if f1.shape[0] == n else f1.repeat(step, axis=0)
    full_t = ft.shape[0] > 1
    z0 = z1 = False
    for i in range(0, n, step):
        j = min(i + step, n)
        c0, c1 = _slerp_each_row(
            f0[i:j] if rows0 is None else rows0[: j - i],
            f1[i:j] if rows1 is None else rows1[: j - i],
            ft[i:j] if full_t else ft,
            shortest, flat[i:j],
        )  # fmt: skip
        z0 |= c0
        z1 |= c1
    return z0, z1


def _slerp_each_row(
    a: np.ndarray, b: np.ndarray, ft: np.ndarray, shortest: bool, out: np.ndarray
) -> tuple[bool, bool]:
    """The main kernel on endpoints given row by row, then libm for rows beyond its range."""
    n = out.shape[0]
    args = a, b, ft, 0.0, shortest, out
    z0, z1, big = k.slerp(n)(*args)
    if big:  # rows beyond the fast range: redone with libm (rare)
        k.slerp_rows(n)(*args, True)
    return z0, z1


def _slerp_zero(q0: np.ndarray, q1: np.ndarray, z0: bool) -> None:
    """The error for a zero endpoint: ``q0``'s when it has one (``z0``), else ``q1``'s."""
    if z0:
        raise_zero_norm(q0, "q0", "slerp needs non-zero endpoints")
    raise_zero_norm(q1, "q1", "slerp needs non-zero endpoints")


@dask_dispatch
def nlerp(
    q0: ArrayLike, q1: ArrayLike, t: ArrayLike, *, shortest: bool = True
) -> NDArray[np.floating]:
    """Normalized linear interpolation: ``((1 - t) q0 + t q1) / |(1 - t) q0 + t q1|``.

    The chord between the two unit quaternions, projected back onto the
    sphere. It follows the same path as :func:`slerp` but not at a constant
    rate: equally spaced points on the straight chord are unequally spaced
    once projected onto the arc (the middle goes fastest). Cheaper than slerp
    and often good enough for small steps.

    With ``shortest=True`` (default) ``q1`` is replaced by ``-q1`` whenever
    ``q0·q1 < 0`` (the closer of the two representations of the same
    rotation); ``shortest=False`` blends the quaternions as given.

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
        Endpoints, normalized first; a zero one is a ``ValueError``.
    t : array_like, shape (...)
        Blend parameter (dtype of the quaternions); broadcasts with the leading
        shapes of ``q0`` and ``q1``. Values outside ``[0, 1]`` extrapolate along
        the line; NaN gives a NaN row.
    shortest : bool, default True

    Returns
    -------
    ndarray, shape (broadcast(...), 4)
        Unit quaternions; exactly ``q0 / |q0|`` at ``t = 0`` and ``±q1 / |q1|``
        at ``t = 1``.

    Raises
    ------
    ValueError
        If the blend is zero, which happens only for exactly opposite
        endpoints at ``t = 1/2`` with ``shortest=False``: the midpoint of the
        chord is the centre of the sphere and has no direction.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> quarter = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> qb.nlerp([1, 0, 0, 0], quarter, 0.5).round(6)
    array([0.92388 , 0.      , 0.      , 0.382683])
    """
    q0, q1, t, shape, (f0, f1, ft) = _interp_operands(q0, q1, t)
    out = np.empty((*shape, 4), dtype=q0.dtype)
    flat = out.reshape(-1, 4)
    z0, z1, blends = k.nlerp(flat.shape[0])(f0, f1, ft, bool(shortest), flat)
    if z0:
        raise_zero_norm(q0, "q0", "nlerp needs non-zero endpoints")
    if z1:
        raise_zero_norm(q1, "q1", "nlerp needs non-zero endpoints")
    if blends:
        finite = np.isfinite(np.broadcast_to(t, shape))
        finite &= np.isfinite(np.broadcast_to(q0, (*shape, 4))).all(axis=-1)
        finite &= np.isfinite(np.broadcast_to(q1, (*shape, 4))).all(axis=-1)
        raise IndexedMessage(  # the index is in the broadcast shape: name None
            "`q0` and `q1` are opposite quaternions blended at `t`=0.5",
            first_index(np.isnan(out[..., 0]) & finite),
            " with shortest=False: the blend is zero and has no direction (use slerp, or "
            "shortest=True).",
        ).error()
    return out


@dask_dispatch
def power(q: ArrayLike, t: ArrayLike) -> NDArray[np.floating]:
    """The rotation ``q`` scaled by ``t`` along its own axis: ``q^t``.

    ``q`` is taken with its rotation angle ``θ`` in ``[0, π]`` (the sign with
    ``w >= 0``), and the result is the rotation by ``tθ`` about the same axis,
    the meaning of scipy's ``Rotation.__pow__``. So ``power(q, 0.5)`` squared
    is ``q`` up to sign, ``power(q, -1)`` is the inverse and ``power(q, 0)`` is
    the identity. Scale invariant (``q`` need not be unit).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions; a zero one is a ``ValueError`` naming its index.
    t : array_like, shape (...)
        Exponents, in the dtype of ``q``; broadcasts with the leading shape of
        ``q``. NaN gives a NaN row.

    Returns
    -------
    ndarray, shape (broadcast(...), 4)
        Unit quaternions. For an exact 180-degree ``q`` (``w == 0``) both signs
        have angle ``π``; as in scipy, the axis is taken with its first non-zero
        component positive.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> quarter = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> qb.power(quarter, 2).round(12)         # a half turn about z
    array([0., 0., 0., 1.])
    >>> root = qb.power(quarter, 0.5)
    >>> bool(np.allclose(qb.multiply(root, root), quarter))
    True
    """
    q = float_array(q, "q")
    t = float_array(t, "t", (), dtype=q.dtype)
    shape, (fq, ft) = broadcast_rows(((q, 1), (t, 0)), ("q", "t"))
    out = np.empty((*shape, 4), dtype=q.dtype)
    flat = out.reshape(-1, 4)
    n = flat.shape[0]
    if fq.shape[0] == n:
        zeros, big = k.power(n)(fq, ft, flat)
        if big:  # rows beyond the fast range: redone with libm (rare)
            k.power_rows(n)(fq, ft, flat, True)
    else:  # one quaternion for every row: the kernel with run-time strides
        zeros = k.power_rows(n)(fq, ft, flat, False)
    if zeros:
        raise_zero_norm(q, "q", "a power needs a non-zero quaternion")
    return out


@dask_dispatch
def angle_between(p: ArrayLike, q: ArrayLike) -> NDArray[np.floating]:
    """Geodesic angle between rotations: the rotation angle of ``p⁻¹ q``, in ``[0, π]``.

    Computed as ``2 atan2(|v|, |w|)`` for ``(w, v) = conjugate(p) q``: accurate
    for tiny and near-180-degree angles (where ``2 acos(|p·q|)`` loses half its
    digits) and scale invariant, so ``p`` and ``q`` need not be unit. Sign
    blind: ``angle_between(p, -q) == angle_between(p, q)``.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Non-zero quaternions (a zero one is a ``ValueError``); leading shapes
        broadcast.

    Returns
    -------
    ndarray, shape (broadcast(...))
        Angles in radians.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> quarter = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> float(np.degrees(qb.angle_between([1, 0, 0, 0], quarter)))
    90.0
    >>> np.degrees(qb.angle_between(quarter, [[0, 0, 0, 1], [0, 0, 0, -2]]))
    array([90., 90.])
    """
    p, q = same_dtype(float_array(p, "p"), float_array(q, "q"))
    shape, (fp, fq) = broadcast_rows(((p, 1), (q, 1)), ("p", "q"))
    out = np.empty(shape, dtype=p.dtype)
    zp, zq = k.angle_between(prod(shape))(fp, fq, out.reshape(-1))
    if zp:
        raise_zero_norm(p, "p", "an angle needs non-zero quaternions")
    if zq:
        raise_zero_norm(q, "q", "an angle needs non-zero quaternions")
    return out
