"""Euler angles: from_euler / to_euler, all 12 sequences, intrinsic and extrinsic.

A sequence is three axis letters with scipy's meaning
(:class:`scipy.spatial.transform.Rotation`): upper case ``"XYZ"`` is
intrinsic (each turn about an axis of the body as already turned), lower case
``"xyz"`` is extrinsic (each turn about a fixed world axis). In both the
first angle goes with the first letter and is applied first. The 12 axis
orders are the 6 Tait-Bryan ones (``xyz``, ``xzy``, ``yxz``, ``yzx``, ``zxy``,
``zyx``) and the 6 proper Euler ("symmetric") ones (``xyx``, ``xzx``, ``yxy``,
``yzy``, ``zxz``, ``zyz``).

Quaternions are scalar first ``(w, x, y, z)``.
"""

from __future__ import annotations

from math import pi
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _jit
from ._dispatch import dask_dispatch
from ._validate import ALONE, float_array, raise_zero_norm, ready_lists, ready_rows
from .kernels import euler as k

__all__ = ["from_euler", "to_euler"]

_DEG2RAD = pi / 180.0  # numpy.deg2rad multiplies by this constant, as we do
_RAD2DEG = 180.0 / pi  # numpy.rad2deg likewise
_AXIS = {"x": 0, "y": 1, "z": 2}


def _check_seq(seq: Any, angles: Any = None) -> tuple[int, int, int, bool]:
    """``(axis0, axis1, axis2, extrinsic)`` of a sequence string, or the error for it."""
    if type(seq) is str:
        decoded = _DECODED.get(seq)
        if decoded is not None:  # a sequence seen before: one dictionary look-up
            return decoded
    elif not isinstance(seq, str):
        hint = ""
        if isinstance(angles, str):
            hint = " (the arguments are `angles, seq`: the reverse of scipy's order)"
        raise TypeError(
            f"Expected `seq` to be a str such as 'xyz' or 'ZYX', got {type(seq).__name__}{hint}."
        )
    seq = str(seq)
    decoded = _decode(seq)
    _DECODED[seq] = decoded  # valid sequences only (at most 24): _decode raised otherwise
    return decoded


_DECODED: dict[str, tuple[int, int, int, bool]] = {}


def _decode(seq: str) -> tuple[int, int, int, bool]:
    if len(seq) != 3:
        raise ValueError(
            f"Expected `seq` to have 3 axes (such as 'xyz' or 'ZYX'), got {seq!r} with {len(seq)}."
        )
    if any(c not in "xyzXYZ" for c in seq):
        raise ValueError(
            "Expected `seq` to use only the axes x, y, z (extrinsic) or X, Y, Z "
            f"(intrinsic), got {seq!r}."
        )
    extrinsic = seq.islower()
    if not (extrinsic or seq.isupper()):
        raise ValueError(
            "Expected `seq` to be all lower case (extrinsic) or all upper case "
            f"(intrinsic), got {seq!r}."
        )
    if seq[0] == seq[1] or seq[1] == seq[2]:
        raise ValueError(f"Expected consecutive axes of `seq` to differ, got {seq!r}.")
    low = seq.lower()
    return _AXIS[low[0]], _AXIS[low[1]], _AXIS[low[2]], extrinsic


def from_euler(angles: ArrayLike, seq: str, *, degrees: bool = False) -> NDArray[np.floating]:
    """Unit quaternions of Euler angles, for any of the 24 sequences.

    Each row ``(a, b, c)`` of ``angles`` is three turns about the axes named by
    ``seq``, composed from the elementary quaternions
    ``E(axis, t) = (cos(t/2), sin(t/2) * axis)``:

    * intrinsic (upper case), e.g. ``"XYZ"``: ``Qx(a) * Qy(b) * Qz(c)``;
    * extrinsic (lower case), e.g. ``"xyz"``: ``Qz(c) * Qy(b) * Qx(a)``.

    Both mean exactly what they mean in :meth:`scipy.spatial.transform.Rotation.from_euler`.

    The product ``Qx * Qy * Qz`` is thus the intrinsic sequence ``"XYZ"``: for
    angles (90°, 0, 90°) it gives ``(0.5, 0.5, -0.5, 0.5)``, while the
    extrinsic ``"xyz"`` (``Qz * Qy * Qx``) gives ``(0.5, 0.5, 0.5, 0.5)`` for
    the same angles: the case of ``seq`` says which is meant. The two agree when
    only one angle is non-zero: (0, 90°, 0) is ``(0.7071, 0, 0.7071, 0)`` in
    both.

    The result is unit to rounding by construction and is not renormalized:
    against 40-digit references (4000 random rows for each of three
    sequences) the largest component error was 1 eps with or without a final
    normalization (mean 0.38 eps against 0.37), the norm within 1.5 eps of 1
    against 1 eps, so normalizing buys nothing measurable and would lose the
    bit-for-bit agreement with scipy's ``Rotation.from_euler``.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Angles in radians (degrees with ``degrees=True``), in the order of the
        letters of ``seq``. Any real values; they are not wrapped.
    seq : str
        Three axis letters, all lower case (extrinsic) or all upper case
        (intrinsic), no letter equal to the next one: ``"xyz"``, ``"ZYX"``,
        ``"zxz"``, ...
    degrees : bool, default False
        Whether ``angles`` are in degrees.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions ``(w, x, y, z)``, float32 for float32 angles and
        float64 otherwise (float32 computes in float32, within 16 eps32 of the
        float64 result on the same values). NaN angles
        give NaN rows.

    Raises
    ------
    TypeError
        If ``seq`` is not a str, or ``angles`` is not real.
    ValueError
        If ``seq`` is not a valid sequence or ``angles`` has the wrong shape.

    See Also
    --------
    to_euler : the inverse conversion.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> qb.from_euler([0, 90, 0], "XYZ", degrees=True).round(4)
    array([0.7071, 0.    , 0.7071, 0.    ])

    The same angles, intrinsic (``Qx·Qy·Qz``) and extrinsic (``Qz·Qy·Qx``):

    >>> qb.from_euler([90, 0, 90], "XYZ", degrees=True).round(12)
    array([ 0.5,  0.5, -0.5,  0.5])
    >>> qb.from_euler([90, 0, 90], "xyz", degrees=True).round(12)
    array([0.5, 0.5, 0.5, 0.5])

    Any leading shape, float32 kept:

    >>> qb.from_euler(np.zeros((2, 5, 3), dtype=np.float32), "zyz").shape
    (2, 5, 4)
    """
    axes = _DECODED.get(seq) if type(seq) is str else None  # (the call saved: N = 1 speed)
    i0, i1, i2, extrinsic = axes if axes is not None else _check_seq(seq, angles)
    scale = _DEG2RAD if degrees else 1.0
    n = ready_rows(angles, ALONE, 4, 3)  # (positional: keywords cost at N = 1)
    if n < 0:
        angles, _, n = ready_lists(angles, core_a=3)
    if n >= 0:  # nothing to coerce or reshape: straight to the kernel
        if TYPE_CHECKING:  # ready_rows / ready_lists give n >= 0 for float ndarrays only
            assert isinstance(angles, np.ndarray)
        dt = angles.dtype
        run = k.from_euler.entries.get(dt) if n < _jit.PARALLEL_THRESHOLD else None
        run = run or k.from_euler(n, dt)
        if angles.ndim == 2:
            out: np.ndarray = np.empty((n, 4), dt)
            big = run(angles, i0, i1, i2, extrinsic, scale, out)
        else:
            out = np.empty(4, dt)
            big = run(angles[None], i0, i1, i2, extrinsic, scale, out[None])
        if big:  # half angles beyond the fast range (rare): the general path redoes them
            return _from_euler(angles, seq, degrees=degrees)
        return out
    return _from_euler(angles, seq, degrees=degrees)


@dask_dispatch(public=from_euler)
def _from_euler(angles: ArrayLike, seq: str, *, degrees: bool = False) -> NDArray[np.floating]:
    """:func:`from_euler` for every input its small-call path does not take."""
    i0, i1, i2, extrinsic = _check_seq(seq, angles)
    scale = _DEG2RAD if degrees else 1.0
    a = float_array(angles, "angles", (3,))
    out = np.empty((*a.shape[:-1], 4), dtype=a.dtype)
    flat = out.reshape(-1, 4)
    args = a.reshape(-1, 3), i0, i1, i2, extrinsic, scale, flat
    if k.from_euler(flat.shape[0])(*args):  # half angles beyond the fast range (rare)
        k.from_euler_libm(flat.shape[0])(*args)
    return out


@dask_dispatch
def to_euler(q: ArrayLike, seq: str, *, degrees: bool = False) -> NDArray[np.floating]:
    """Euler angles of quaternions, for any of the 24 sequences.

    The quaternion-based method of Bernardes & Viollet (2022), with the angle
    ranges, wrapping and gimbal-lock rule of
    :meth:`scipy.spatial.transform.Rotation.as_euler`:

    * first and third angles in ``[-pi, pi]``;
    * second angle in ``[0, pi]`` for symmetric sequences (first and last
      letters equal, e.g. ``"ZYZ"``) and in ``[-pi/2, pi/2]`` otherwise;
    * at gimbal lock (second angle within 1e-7 rad of a limit) the rotation
      about the then common axis cannot be split: the third angle is set to 0
      and the first one carries it all. Unlike scipy, no warning is emitted
      (bulk data would repeat it). ``from_euler`` of the result gives back
      ``q`` (up to sign) to rounding at the exact lock; inside the 1e-7 band
      the dropped part moves each component by at most the distance to the
      lock, as in scipy.

    Every angle comes from an ``atan2`` of linear combinations of the
    components, so ``q`` need not be unit and is not normalized: ``q`` and
    ``s * q`` give the same angles to rounding for any ``s != 0`` (bit for bit
    when ``s`` is a power of two), and ``q`` and ``-q``, the same rotation, give
    the same angles. Like everywhere in quatbatch, a ``q`` whose squared norm
    underflows to 0 (``|q|`` below about 1e-162 in float64, 1e-23 in float32)
    counts as zero. On the same float64 input the angles agree with scipy's
    ``Rotation(q, normalize=False, scalar_first=True).as_euler(seq)`` to a few
    ulp of pi (the same method with a vectorizable atan2, the middle angle in one
    atan2 of the double angle, after an exact power-of-two rescale; as accurate
    as scipy's against a 40-digit reference, measured).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions ``(w, x, y, z)``, of any norm; a zero one is a
        ``ValueError`` naming its index.
    seq : str
        Three axis letters, all lower case (extrinsic) or all upper case
        (intrinsic), no letter equal to the next one.
    degrees : bool, default False
        Whether to return degrees instead of radians.

    Returns
    -------
    ndarray, shape (..., 3)
        The angles in the order of the letters of ``seq``; float32 for float32
        ``q`` (computed in float32), float64 otherwise. NaN
        components give NaN rows.

    Raises
    ------
    TypeError
        If ``seq`` is not a str, or ``q`` is not real.
    ValueError
        If ``seq`` is not a valid sequence, ``q`` has the wrong shape or
        contains a zero quaternion.

    See Also
    --------
    from_euler : the inverse conversion.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> h = np.sqrt(0.5)
    >>> qb.to_euler([h, 0, h, 0], "XYZ", degrees=True).round(9)
    array([ 0., 90.,  0.])

    Scale does not matter, and each sequence has its own angles for one rotation:

    >>> q = qb.from_euler([30, 20, 10], "ZYX", degrees=True)
    >>> qb.to_euler(3 * q, "ZYX", degrees=True).round(9)
    array([30., 20., 10.])
    >>> qb.to_euler(q, "xyz", degrees=True).round(9)
    array([10., 20., 30.])

    Gimbal lock: the turn about the common axis goes to the first angle.

    >>> locked = qb.from_euler([40, 90, 25], "XYZ", degrees=True)
    >>> qb.to_euler(locked, "XYZ", degrees=True).round(9)
    array([65., 90.,  0.])
    """
    i, j, kk, extrinsic = _check_seq(seq, q)
    q = float_array(q, "q")
    if not extrinsic:  # the method works on the extrinsic order
        i, kk = kk, i
    symmetric = i == kk
    if symmetric:
        kk = 3 - i - j
    sign = (i - j) * (j - kk) * (kk - i) // 2
    flat = q.reshape(-1, 4)
    out = np.empty((*q.shape[:-1], 3), dtype=q.dtype)
    zeros = k.to_euler(flat.shape[0])(
        flat,
        i,
        j,
        kk,
        sign,
        symmetric,
        extrinsic,
        _RAD2DEG if degrees else 1.0,
        out.reshape(-1, 3),
    )
    if zeros:
        raise_zero_norm(q, "q", "Euler angles need a non-zero quaternion")
    return out
