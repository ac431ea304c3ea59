"""Per-quaternion helpers, written once and called by every batch loop.

Each helper takes and returns plain scalars (a quaternion is four of them,
``w, x, y, z``) so that Numba keeps everything in registers: no array is
allocated per row. Batch kernels in the sibling modules read a row, call one of
these, and write the row back.
"""

from __future__ import annotations

from math import atan2, cos, sin, sqrt

from .._jit import jit


@jit
def mul(aw, ax, ay, az, bw, bx, by, bz):
    """Hamilton product ``a * b`` = (aw bw - a.b, aw b + bw a + a x b)."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@jit
def norm2(w, x, y, z):
    return w * w + x * x + y * y + z * z


@jit
def unit(w, x, y, z):
    """``q / |q|``; a zero quaternion gives NaN (callers report it first)."""
    n = sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


@jit
def rotate(w, x, y, z, vx, vy, vz):
    """``q v q^-1`` for any non-zero ``q``.

    ``v + s (w t + u x t)`` with ``t = u x v`` and ``s = 2 / |q|^2``: the same
    algebra as multiplying by ``to_matrix(q)``, with the scale ``2/|q|^2``
    instead of ``2`` so that input that is unit only to rounding (or not at
    all) still gives an exact rotation.
    """
    s = 2.0 / (w * w + x * x + y * y + z * z)
    tx = y * vz - z * vy
    ty = z * vx - x * vz
    tz = x * vy - y * vx
    return (
        vx + s * (w * tx + (y * tz - z * ty)),
        vy + s * (w * ty + (z * tx - x * tz)),
        vz + s * (w * tz + (x * ty - y * tx)),
    )


@jit
def to_matrix(w, x, y, z):
    """Row-major 3x3 matrix of ``q`` (columns are the rotated axes), scaled by 2/|q|^2."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    xx = x * x
    yy = y * y
    zz = z * z
    xy = x * y
    xz = x * z
    yz = y * z
    wx = w * x
    wy = w * y
    wz = w * z
    return (
        1.0 - s * (yy + zz), s * (xy - wz), s * (xz + wy),
        s * (xy + wz), 1.0 - s * (xx + zz), s * (yz - wx),
        s * (xz - wy), s * (yz + wx), 1.0 - s * (xx + yy),
    )  # fmt: skip


@jit
def from_matrix(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """Unit quaternion (w >= 0) of a rotation matrix, Shepperd/Markley style.

    Branches on the largest of the trace and the three diagonal terms, so the
    component that is computed from a sum (not a difference) is the biggest one
    and no square root of a near-zero number is taken: robust at 180 degrees,
    where the lecture's sqrt-of-diagonal recipe loses signs.
    """
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        w = 1.0 + tr
        x = m21 - m12
        y = m02 - m20
        z = m10 - m01
    elif m00 >= m11 and m00 >= m22:
        x = 1.0 - tr + 2.0 * m00
        y = m10 + m01
        z = m20 + m02
        w = m21 - m12
    elif m11 >= m22:
        x = m10 + m01
        y = 1.0 - tr + 2.0 * m11
        z = m21 + m12
        w = m02 - m20
    else:
        x = m20 + m02
        y = m21 + m12
        z = 1.0 - tr + 2.0 * m22
        w = m10 - m01
    n = sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return w / n, x / n, y / n, z / n


@jit
def det3(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    return (
        m00 * (m11 * m22 - m12 * m21)
        - m01 * (m10 * m22 - m12 * m20)
        + m02 * (m10 * m21 - m11 * m20)
    )


@jit
def vector_norm(x, y, z):
    """``sqrt(x² + y² + z²)`` without underflow or overflow of the squares.

    The plain formula is taken when the sum of squares is a normal number (the
    rule); otherwise the components are first scaled by the largest, so a
    rotation by 1e-170 rad still has a unit axis.
    """
    s2 = x * x + y * y + z * z
    if 1e-290 < s2 < 1e290:
        return sqrt(s2)
    m = max(abs(x), max(abs(y), abs(z)))
    if m == 0.0 or not m < 1e308:  # zero, inf or NaN: nothing to rescale
        return sqrt(s2)
    x, y, z = x / m, y / m, z / m
    return m * sqrt(x * x + y * y + z * z)


@jit
def canonical_sign(w, x, y, z):
    """-1.0 when ``-q`` is the canonical representative of the rotation, else 1.0.

    Canonical means ``w > 0``; on the ``w == 0`` sphere (180-degree turns, either
    sign of zero) the first non-zero of ``x, y, z`` is made positive: scipy's
    ``canonical=True`` rule, which also makes half-turn axes and rotation
    vectors unique.
    """
    if w < 0.0 or (w == 0.0 and (x < 0.0 or (x == 0.0 and (y < 0.0 or (y == 0.0 and z < 0.0))))):
        return -1.0
    return 1.0


@jit
def half_angle(w, x, y, z):
    """``(|v|, atan2(|v|, |w|))``: the accurate half rotation angle in [0, pi/2].

    ``atan2`` keeps full relative accuracy for tiny and near-180-degree angles,
    where ``acos(w)`` loses half the digits; it is also scale invariant, so ``q``
    need not be unit.
    """
    s = vector_norm(x, y, z)
    return s, atan2(s, abs(w))


@jit
def to_rotvec(w, x, y, z):
    """Rotation vector (axis times angle, angle in [0, pi]) of any non-zero ``q``.

    Taken from the canonical sign of ``q``, so a half turn has one rotation
    vector (scipy's choice), not two.
    """
    s, half = half_angle(w, x, y, z)
    if s == 0.0:
        return 0.0 * x, 0.0 * y, 0.0 * z
    f = 2.0 * half / s * canonical_sign(w, x, y, z)
    return f * x, f * y, f * z


@jit
def from_rotvec(rx, ry, rz):
    """Unit quaternion of a rotation vector; a series below 1e-3 rad avoids 0/0."""
    theta2 = rx * rx + ry * ry + rz * rz
    theta = sqrt(theta2)
    if theta <= 1e-3:
        # sin(theta/2)/theta = 1/2 - theta^2/48 + theta^4/3840 - ...; error < 1e-22 here.
        f = 0.5 - theta2 / 48.0 + theta2 * theta2 / 3840.0
    else:
        f = sin(0.5 * theta) / theta
    return cos(0.5 * theta), f * rx, f * ry, f * rz


@jit
def power(w, x, y, z, t):
    """``q^t`` of the rotation ``q`` (its canonical sign, angle in [0, pi]), unit result."""
    s, half = half_angle(w, x, y, z)
    if s == 0.0:
        return 1.0 + 0.0 * w, 0.0 * x, 0.0 * y, 0.0 * z
    h = t * half
    f = sin(h) / s * canonical_sign(w, x, y, z)
    return cos(h), f * x, f * y, f * z


@jit
def slerp_setup(aw, ax, ay, az, bw, bx, by, bz, shortest):
    """What slerp from ``a`` to ``b`` needs whatever ``t``: the unit ends, the angle, its sine.

    Returns ``(a, b, th, st)`` with ``a`` and ``b`` normalized (``b`` negated
    when ``shortest`` and the two are more than 90 degrees apart), ``th`` the
    angle between them from ``2 atan2(|a - b|, |a + b|)`` (accurate at every
    separation) and ``st = sin(th)``; ``th = -1`` marks exact antipodes on the
    long arc. Keyframe tracks compute this once per segment.
    """
    aw, ax, ay, az = unit(aw, ax, ay, az)
    bw, bx, by, bz = unit(bw, bx, by, bz)
    if shortest and aw * bw + ax * bx + ay * by + az * bz < 0.0:
        bw, bx, by, bz = -bw, -bx, -by, -bz
    dw, dx, dy, dz = aw - bw, ax - bx, ay - by, az - bz
    sw, sx, sy, sz = aw + bw, ax + bx, ay + by, az + bz
    ns = sqrt(sw * sw + sx * sx + sy * sy + sz * sz)
    if ns == 0.0:
        return aw, ax, ay, az, bw, bx, by, bz, -1.0, 0.0
    th = 2.0 * atan2(sqrt(dw * dw + dx * dx + dy * dy + dz * dz), ns)
    return aw, ax, ay, az, bw, bx, by, bz, th, sin(th)


@jit
def slerp_eval(aw, ax, ay, az, bw, bx, by, bz, th, st, t):
    """Slerp at ``t`` from what :func:`slerp_setup` returned.

    The weights ``sin((1-t)th)/sin(th)``, ``sin(t th)/sin(th)`` are exactly 1
    and 0 at ``t = 0`` (and 0 and 1 at ``t = 1``), so the ends are the
    normalized inputs bit for bit. Coincident ends give the plain linear
    weights; exact antipodes on the long arc go through a fixed perpendicular
    quaternion (the arc is any great circle there), so no row is NaN.
    """
    if th < 0.0:
        # b == -a: rotate through p = (-x, w, -z, y), which is orthogonal to a.
        if t == 1.0:  # sin(pi) is not 0 in floating point: keep the end exact
            return bw, bx, by, bz
        h = 3.141592653589793 * t
        c0 = cos(h)
        c1 = sin(h)
        return (
            c0 * aw - c1 * ax,
            c0 * ax + c1 * aw,
            c0 * ay - c1 * az,
            c0 * az + c1 * ay,
        )
    if st == 0.0:
        c0 = 1.0 - t
        c1 = t
    else:
        c0 = sin((1.0 - t) * th) / st
        c1 = sin(t * th) / st
    return c0 * aw + c1 * bw, c0 * ax + c1 * bx, c0 * ay + c1 * by, c0 * az + c1 * bz


@jit
def slerp(aw, ax, ay, az, bw, bx, by, bz, t, shortest):
    """Spherical linear interpolation between the unit directions of ``a`` and ``b``.

    ``slerp_eval(*slerp_setup(a, b, shortest), t)``: see those two for the
    accuracy, the exact ends and the degenerate cases.
    """
    aw, ax, ay, az, bw, bx, by, bz, th, st = slerp_setup(aw, ax, ay, az, bw, bx, by, bz, shortest)
    return slerp_eval(aw, ax, ay, az, bw, bx, by, bz, th, st, t)


@jit
def nlerp(aw, ax, ay, az, bw, bx, by, bz, t, shortest):
    """Normalized linear blend of the unit directions of ``a`` and ``b``.

    Exact (normalized) ends at ``t = 0, 1``; the blend is zero only for
    antipodes at ``t = 1/2`` on the long arc, which gives NaN for the caller to
    report.
    """
    aw, ax, ay, az = unit(aw, ax, ay, az)
    bw, bx, by, bz = unit(bw, bx, by, bz)
    if shortest and aw * bw + ax * bx + ay * by + az * bz < 0.0:
        bw, bx, by, bz = -bw, -bx, -by, -bz
    if t == 0.0:
        return aw, ax, ay, az
    if t == 1.0:
        return bw, bx, by, bz
    c0 = 1.0 - t
    return unit(c0 * aw + t * bw, c0 * ax + t * bx, c0 * ay + t * by, c0 * az + t * bz)
