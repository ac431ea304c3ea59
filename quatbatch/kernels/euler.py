"""Batch loops for Euler angles, every axis sequence in one kernel per direction.

The Python layer decodes the sequence string once into small integers (axis
indices 0, 1, 2 for x, y, z and flags); the kernels branch on those integers,
which are the same for every row, so no string is looked at per row.

Both directions compute in the storage dtype, with vmath's sincos and atan2
(float32 rows in float32, float32 constants): tests/test_euler.py derives how
far that puts the results from scipy's float64 ones (to_euler's angles within
2B + 3 ulp of pi in float64, B = vmath's stated atan2 bound; float32 within
16 eps32 as the issue asks, measured 2.2). No float64 is kept for a float32
bound: where float32 needed more, it gets a float32 tail instead (the degree
factor split in two parts, 2 pi's tail in the wrap) or a test that does not lose
precision (the gimbal-lock test on squared norms). The per-row code is
branch-free (selects on the gimbal-lock tests, the axis picks and the sequence
flags), the rows are read through flat views with a constant stride, and the
per-loop flags are boolean ORs (an integer count keeps float32 loops at 4
lanes), so both loops vectorize, float32 on 8 lanes (see ``benchmarks.report``'s
vectorization table).
"""

from __future__ import annotations

import numpy as np

from .._jit import inline, jit, row_twins
from . import scalar
from . import vmath as vm

#: 2 pi - float32(2 pi), the tail float32 wraps add
_TWO_PI_LO32 = float(2 * np.pi - np.float64(np.float32(2 * np.pi)))
#: tan(5e-8)**2: the lock band of 1e-7 on the middle angle, as a ratio of squared norms
_TAN2_HALF_LOCK = 2.5e-15


@inline
def _pick(axis, x, y, z):
    """Component ``axis`` (0, 1, 2) of the vector ``(x, y, z)``."""
    v = y if axis == 1 else z
    return x if axis == 0 else v


@inline
def elementary(axis, half, libm=False):
    """Unit quaternion of a turn by ``2 * half`` about basis axis ``axis`` (0, 1, 2)."""
    if libm:
        s, c = vm.libm_sincos(half)
    else:
        s, c = vm.sincos(half)
    zero = vm.like(half, 0.0)
    return c, s if axis == 0 else zero, s if axis == 1 else zero, s if axis == 2 else zero


@inline
def from_angles(a0, a1, a2, i0, i1, i2, extrinsic, libm=False):
    """Quaternion of Euler angles ``(a0, a1, a2)`` (radians) about axes ``i0, i1, i2``.

    Intrinsic: ``E(i0, a0) E(i1, a1) E(i2, a2)``; extrinsic:
    ``E(i2, a2) E(i1, a1) E(i0, a0)`` (the first angle is applied first either
    way). Each half angle's sine and cosine are taken once; the products are
    associated as scipy does (the two first-applied factors first), and the
    result is not renormalized (see the wrapper's docstring for the measurement).
    """
    h = vm.like(a0, 0.5)
    pw, px, py, pz = elementary(i0, h * a0, libm)
    qw, qx, qy, qz = elementary(i1, h * a1, libm)
    rw, rx, ry, rz = elementary(i2, h * a2, libm)
    # extrinsic: r (q p); intrinsic: (p q) r; both computed, one selected
    ew, ex, ey, ez = scalar.mul(qw, qx, qy, qz, pw, px, py, pz)
    ew, ex, ey, ez = scalar.mul(rw, rx, ry, rz, ew, ex, ey, ez)
    iw, ix, iy, iz = scalar.mul(pw, px, py, pz, qw, qx, qy, qz)
    iw, ix, iy, iz = scalar.mul(iw, ix, iy, iz, rw, rx, ry, rz)
    if extrinsic:
        return ew, ex, ey, ez
    return iw, ix, iy, iz


@inline
def _wrap(angle):
    """Bring an angle from [-2 pi, 2 pi] into [-pi, pi] by one turn (scipy's rule).

    ``angle -+ 2 pi`` is exact for ``|angle| > pi`` (Sterbenz), so float64 wraps
    as scipy does. float32's ``2 pi`` is 1.7e-7 (0.73 ulp of pi) off, so its tail
    is added after the exact step.
    """
    pi = vm.like(angle, 3.141592653589793)
    two_pi = vm.like(angle, 6.283185307179586)
    two_pi_lo = vm.by_type(angle, 0.0, _TWO_PI_LO32)
    up = angle < -pi
    down = angle > pi
    angle = angle + two_pi if up else angle
    angle = angle - two_pi if down else angle
    turn = up | down
    return angle + (two_pi_lo if up else -two_pi_lo) if turn else angle


@inline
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
    common axis, as in scipy (which also warns; this does not). Every case is
    computed and one selected.
    """
    two = vm.like(w, 2.0)
    zero = vm.like(w, 0.0)
    pi = vm.like(w, 3.141592653589793)
    lock = vm.like(w, 1e-7)
    vi = _pick(i, x, y, z)
    vj = _pick(j, x, y, z)
    vk = _pick(k, x, y, z) * vm.like(w, sign)
    a = w if symmetric else w - vj
    b = vi if symmetric else vi + vk
    c = vj if symmetric else vj + w
    d = vk if symmetric else vk - vi
    # The middle angle 2 t, t = atan2(|cd|, |ab|), in one atan2 of the double
    # angle (sin 2t, cos 2t) ~ (2 |ab| |cd|, |ab|^2 - |cd|^2), and for a
    # Tait-Bryan sequence of 2t - pi/2 directly (~ (-cos 2t, sin 2t)): scipy
    # doubles an atan2 and subtracts a rounded pi/2, which doubles the atan2's
    # error (vmath's is 1.04 ulp, libm's 0.5). One square root instead of hypot
    # twice; the caller scaled q by a power of two into [2, 4), so nothing
    # overflows, and an underflow of nab * ncd is a lock anyway.
    nab = a * a + b * b
    ncd = c * c + d * d
    p = two * np.sqrt(nab * ncd)
    dn = nab - ncd
    middle = vm.atan2(p if symmetric else -dn, dn if symmetric else p)
    half_sum = vm.atan2(b, a)
    half_diff = vm.atan2(d, c)
    if extrinsic:
        first = half_sum - half_diff
        last = half_sum + half_diff
        locked_pi = -two * half_diff
    else:  # the angle scipy calls "third" is the one stored first
        first = half_sum + half_diff
        last = half_sum - half_diff
        locked_pi = two * half_diff
    # float64: scipy's test on the middle angle. float32: the same test on the
    # squared norms (middle = 2 atan2(|cd|, |ab|) is within 1e-7 of pi where
    # |ab| <= tan(5e-8) |cd|), since float32's grid near pi (2.4e-7) is coarser
    # than the band and put a third of the rows within 1e-7 on the wrong side.
    f32 = vm.by_type(w, 0.0, 1.0) != zero  # a constant after compilation
    t2 = vm.like(w, _TAN2_HALF_LOCK)
    half_pi = vm.like(w, 0.5) * pi
    top = pi if symmetric else half_pi  # the middle angle at the two locks
    bottom = zero if symmetric else -half_pi
    at_pi = (nab <= t2 * ncd) if f32 else (abs(middle - top) <= lock)
    at_0 = (ncd <= t2 * nab) if f32 else (abs(middle - bottom) <= lock)
    first = locked_pi if at_pi else first
    first = two * half_sum if at_0 else first
    last = zero if (at_0 | at_pi) else last
    if not symmetric:
        # the sign goes with the angle about the extrinsic third axis
        s = vm.like(w, sign)
        if extrinsic:
            last *= s
        else:
            first *= s
    return _wrap(first), _wrap(middle), _wrap(last)


#: The rare libm pass's row function, in :func:`from_euler_libm`: compiled once as a
#: call, only by a call with a half angle beyond the fast range.
_from_angles_libm = jit(from_angles.py_func)


@inline
def _scaled(a, f_hi, f_lo):
    """``a * (f_hi + f_lo)`` rounded once to nearly the exact product in float32;
    ``a * f_hi`` in float64 (scipy's product; ``f_lo`` is 0 there)."""
    f32 = vm.by_type(a, 0.0, 1.0) != vm.like(a, 0.0)  # a constant after compilation
    return vm.fma(a, f_hi, a * f_lo) if f32 else a * f_hi


@inline
def _factor(angles, scale):
    """The angle factor in the dtype of ``angles``: float32 splits it in two float32 parts,
    so that degrees convert as accurately as float64 would round them; float64 keeps the
    plain product, as scipy."""
    f_hi = vm.elem(angles, scale)
    return f_hi, vm.elem(angles, scale - np.float64(f_hi))


@inline
def _radians(x0, x1, x2, f_hi, f_lo):
    """A row's three angles in radians, and whether a half angle needs libm.

    (Scalars in: an array argument would bring reference counting into the
    loop, which then stops vectorizing.)
    """
    a0 = _scaled(x0, f_hi, f_lo)
    a1 = _scaled(x1, f_hi, f_lo)
    a2 = _scaled(x2, f_hi, f_lo)
    h = vm.like(a0, 0.5)
    return a0, a1, a2, vm.needs_libm(h * a0) | vm.needs_libm(h * a1) | vm.needs_libm(h * a2)


@row_twins
def from_euler(angles, i0, i1, i2, extrinsic, scale, out):
    """Quaternions into ``out``. Returns whether a half angle is beyond ``vmath.FAST_MAX``:
    those rows must then be redone by :func:`from_euler_libm` (rare)."""
    n = out.shape[0]
    af = angles.reshape(-1)
    of = out.reshape(-1)
    f_hi, f_lo = _factor(angles, scale)
    big = False  # a boolean OR: an integer count keeps float32 loops at 4 lanes
    for r in range(n):
        a0, a1, a2, libm = _radians(af[3 * r], af[3 * r + 1], af[3 * r + 2], f_hi, f_lo)
        of[4 * r], of[4 * r + 1], of[4 * r + 2], of[4 * r + 3] = from_angles(
            a0, a1, a2, i0, i1, i2, extrinsic
        )
        big |= libm
    return big


@row_twins
def from_euler_libm(angles, i0, i1, i2, extrinsic, scale, out):
    """The rows of :func:`from_euler` with a half angle beyond the fast range, with libm."""
    af = angles.reshape(-1)
    of = out.reshape(-1)
    f_hi, f_lo = _factor(angles, scale)
    for r in range(out.shape[0]):
        a0, a1, a2, libm = _radians(af[3 * r], af[3 * r + 1], af[3 * r + 2], f_hi, f_lo)
        if libm:
            of[4 * r], of[4 * r + 1], of[4 * r + 2], of[4 * r + 3] = _from_angles_libm(
                a0, a1, a2, i0, i1, i2, extrinsic, True
            )


@row_twins
def to_euler(q, i, j, k, sign, symmetric, extrinsic, scale, out):
    """Angles into ``out``; returns whether a zero quaternion was met."""
    n = out.shape[0]
    qf = q.reshape(-1)
    of = out.reshape(-1)
    f_hi = vm.elem(q, scale)
    f_lo = vm.elem(q, scale - np.float64(f_hi))
    zeros = False  # a boolean OR, as in from_euler
    for r in range(n):
        w = qf[4 * r]
        x = qf[4 * r + 1]
        y = qf[4 * r + 2]
        z = qf[4 * r + 3]
        # zero test in the storage dtype, the same as raise_zero_norm's (|q|^2 == 0)
        zeros = zeros | (scalar.norm2(w, x, y, z) == vm.like(w, 0.0))
        # An exact power-of-two rescale of the largest component into [2, 4):
        # the angles are scale invariant, and the sums and squares in
        # to_angles can neither overflow nor underflow.
        g = vm.inv_scale(max(max(abs(w), abs(x)), max(abs(y), abs(z))))
        a0, a1, a2 = to_angles(w * g, x * g, y * g, z * g, i, j, k, sign, symmetric, extrinsic)
        of[3 * r] = _scaled(a0, f_hi, f_lo)
        of[3 * r + 1] = _scaled(a1, f_hi, f_lo)
        of[3 * r + 2] = _scaled(a2, f_hi, f_lo)
    return zeros
