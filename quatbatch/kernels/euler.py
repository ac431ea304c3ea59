"""Batch loops for Euler angles, every axis sequence in one kernel per direction.

The Python layer decodes the sequence string once into small integers (axis
indices 0, 1, 2 for x, y, z and flags); the kernels branch on those integers,
which are the same for every row, so no string is looked at per row.

Both directions compute in float64 whatever the storage dtype: a float32 row is
widened on load and rounded once on store, so a float32 result is the float64
result rounded once (and float32 gimbal-lock decisions are the ones scipy makes
on the same values).
"""

from __future__ import annotations

from math import atan2, cos, frexp, ldexp, pi, sin, sqrt

import numpy as np
from numba import prange

from .._jit import jit, twins
from . import scalar


@jit
def _pick(axis, x, y, z):
    """Component ``axis`` (0, 1, 2) of the vector ``(x, y, z)``."""
    if axis == 0:
        return x
    if axis == 1:
        return y
    return z


@jit
def elementary(axis, half):
    """Unit quaternion of a turn by ``2 * half`` about basis axis ``axis`` (0, 1, 2)."""
    s = sin(half)
    return cos(half), s if axis == 0 else 0.0, s if axis == 1 else 0.0, s if axis == 2 else 0.0


@jit
def from_angles(a0, a1, a2, i0, i1, i2, extrinsic):
    """Quaternion of Euler angles ``(a0, a1, a2)`` (radians) about axes ``i0, i1, i2``.

    Intrinsic: ``E(i0, a0) E(i1, a1) E(i2, a2)``; extrinsic:
    ``E(i2, a2) E(i1, a1) E(i0, a0)`` (the first angle is applied first either
    way). Each half angle's sine and cosine are taken once; the products are
    associated as scipy does (the two first-applied factors first), and the
    result is not renormalized (see the wrapper's docstring for the measurement).
    """
    pw, px, py, pz = elementary(i0, 0.5 * a0)
    qw, qx, qy, qz = elementary(i1, 0.5 * a1)
    rw, rx, ry, rz = elementary(i2, 0.5 * a2)
    if extrinsic:
        tw, tx, ty, tz = scalar.mul(qw, qx, qy, qz, pw, px, py, pz)
        return scalar.mul(rw, rx, ry, rz, tw, tx, ty, tz)
    tw, tx, ty, tz = scalar.mul(pw, px, py, pz, qw, qx, qy, qz)
    return scalar.mul(tw, tx, ty, tz, rw, rx, ry, rz)


@jit
def _wrap(angle):
    """Bring an angle from [-2 pi, 2 pi] into [-pi, pi] by one exact-ish turn (scipy's rule)."""
    if angle < -pi:
        return angle + 2.0 * pi
    if angle > pi:
        return angle - 2.0 * pi
    return angle


@jit
def to_angles(w, x, y, z, i, j, k, sign, symmetric, extrinsic):
    """Euler angles (radians) of a non-zero quaternion, Bernardes & Viollet (2022).

    ``i, j, k`` are the axes in extrinsic order (an intrinsic sequence is
    passed reversed); for a symmetric sequence ``k`` is the remaining axis.
    ``sign`` is +1 for an even permutation ``(i, j, k)`` and -1 for an odd one.
    The quaternion is first mapped to ``(a, b, c, d)``, in which the sequence
    becomes a symmetric one about ``i, j, i``; every angle then comes from an
    ``atan2``, so the result does not depend on the scale of ``q``.

    Where the middle angle is within 1e-7 of its limits (gimbal lock) the
    third angle is set to 0 and the first carries the whole turn about the
    common axis, as in scipy (which also warns; this does not).
    """
    vi = _pick(i, x, y, z)
    vj = _pick(j, x, y, z)
    vk = _pick(k, x, y, z) * sign
    if symmetric:
        a = w
        b = vi
        c = vj
        d = vk
    else:
        a = w - vj
        b = vi + vk
        c = vj + w
        d = vk - vi
    # sqrt(c*c + d*d), not hypot: about 1.5x faster for the whole conversion; the
    # caller scaled q by a power of two into [0.5, 1), so nothing overflows or
    # underflows, and the angles differ from scipy's (which uses hypot) by an ulp.
    middle = 2.0 * atan2(sqrt(c * c + d * d), sqrt(a * a + b * b))
    half_sum = atan2(b, a)
    half_diff = atan2(d, c)
    if abs(middle) <= 1e-7:
        first = 2.0 * half_sum
        last = 0.0
    elif abs(middle - pi) <= 1e-7:
        first = -2.0 * half_diff if extrinsic else 2.0 * half_diff
        last = 0.0
    elif extrinsic:
        first = half_sum - half_diff
        last = half_sum + half_diff
    else:  # the angle scipy calls "third" is the one stored first
        first = half_sum + half_diff
        last = half_sum - half_diff
    if not symmetric:
        middle -= 0.5 * pi
        # the sign goes with the angle about the extrinsic third axis
        if extrinsic:
            last *= sign
        else:
            first *= sign
    return _wrap(first), _wrap(middle), _wrap(last)


@twins
def from_euler(angles, i0, i1, i2, extrinsic, scale, out):
    for r in prange(out.shape[0]):
        out[r, 0], out[r, 1], out[r, 2], out[r, 3] = from_angles(
            np.float64(angles[r, 0]) * scale,
            np.float64(angles[r, 1]) * scale,
            np.float64(angles[r, 2]) * scale,
            i0,
            i1,
            i2,
            extrinsic,
        )


@twins
def to_euler(q, i, j, k, sign, symmetric, extrinsic, scale, out):
    """Angles into ``out``; returns the number of zero quaternions met."""
    zeros = 0
    for r in prange(out.shape[0]):
        # zero test in the storage dtype, the same as raise_zero_norm's (|q|^2 == 0)
        if scalar.norm2(q[r, 0], q[r, 1], q[r, 2], q[r, 3]) == 0.0:
            zeros += 1
        w = np.float64(q[r, 0])
        x = np.float64(q[r, 1])
        y = np.float64(q[r, 2])
        z = np.float64(q[r, 3])
        # An exact power-of-two rescale of the largest component into [0.5, 1):
        # the angles are scale invariant, and the sums and squares in
        # to_angles can neither overflow nor underflow.
        e = frexp(max(max(abs(w), abs(x)), max(abs(y), abs(z))))[1]
        w, x, y, z = ldexp(w, -e), ldexp(x, -e), ldexp(y, -e), ldexp(z, -e)
        a0, a1, a2 = to_angles(w, x, y, z, i, j, k, sign, symmetric, extrinsic)
        out[r, 0] = a0 * scale
        out[r, 1] = a1 * scale
        out[r, 2] = a2 * scale
    return zeros
