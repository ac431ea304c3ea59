"""Per-quaternion helpers, written once and called by every batch loop.

Each helper takes and returns plain scalars (a quaternion is four of them,
``w, x, y, z``) so that Numba keeps everything in registers: no array is
allocated per row. Batch kernels in the sibling modules read a row, call one of
these, and write the row back.

The helpers are inlined into their callers (``_jit.inline``) and written without
branches on the data (selects, and the transcendental functions of
:mod:`.vmath`), so a loop over rows that calls them can be vectorized. They
compute in the type of their arguments: float32 in, float32 arithmetic
(constants go through ``vm.like``). Helpers with a ``libm`` flag take libm's sine
and cosine when it is true: kernels use that in a rare second pass for rows
whose angle is beyond ``vmath.FAST_MAX``; left out, the flag is a compile-time
False and the branch is pruned.
"""

from __future__ import annotations

from math import sqrt

from .._jit import inline as jit
from . import vmath as vm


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
    s = vm.like(w, 2.0) / (w * w + x * x + y * y + z * z)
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
    s = vm.like(w, 2.0) / (w * w + x * x + y * y + z * z)
    one = vm.like(w, 1.0)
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
        one - s * (yy + zz), s * (xy - wz), s * (xz + wy),
        s * (xy + wz), one - s * (xx + zz), s * (yz - wx),
        s * (xz - wy), s * (yz + wx), one - s * (xx + yy),
    )  # fmt: skip


@jit
def from_matrix(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """Unit quaternion (w >= 0) of a rotation matrix, Shepperd/Markley style.

    Branches on the largest of the trace and the three diagonal terms, so the
    component that is computed from a sum (not a difference) is the biggest one
    and no square root of a near-zero number is taken: robust at 180 degrees,
    where taking every component as a square root of diagonal terms loses the
    signs.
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
    rule, and then bit for bit the plain formula); otherwise the components are
    first scaled by 2**±600 (float32: 2**±100, exact), so a rotation by 1e-170 rad still
    has a unit axis. A select, not a branch: the loop stays vectorizable.
    """
    s2 = x * x + y * y + z * z
    up = vm.by_type(x, 2.0**600, 2.0**100)
    down = vm.by_type(x, 2.0**-600, 2.0**-100)
    f = up if s2 <= vm.by_type(x, 1e-290, 1e-30) else vm.like(x, 1.0)
    f = down if s2 >= vm.by_type(x, 1e290, 1e30) else f
    g = down if s2 <= vm.by_type(x, 1e-290, 1e-30) else vm.like(x, 1.0)
    g = up if s2 >= vm.by_type(x, 1e290, 1e30) else g
    x, y, z = x * f, y * f, z * f
    return sqrt(x * x + y * y + z * z) * g


@jit
def unit_vector(x, y, z):
    """``(x, y, z) / |(x, y, z)|`` and ``|(x, y, z)|``, scaled like :func:`vector_norm`.

    The components are divided after the same exact power-of-two scaling, so
    the direction of a vector whose length is subnormal (5e-320) or whose
    squares overflow keeps every bit a normal one has; a zero vector gives NaN
    components (callers test the length first).
    """
    s2 = x * x + y * y + z * z
    up = vm.by_type(x, 2.0**600, 2.0**100)
    down = vm.by_type(x, 2.0**-600, 2.0**-100)
    f = up if s2 <= vm.by_type(x, 1e-290, 1e-30) else vm.like(x, 1.0)
    f = down if s2 >= vm.by_type(x, 1e290, 1e30) else f
    g = down if s2 <= vm.by_type(x, 1e-290, 1e-30) else vm.like(x, 1.0)
    g = up if s2 >= vm.by_type(x, 1e290, 1e30) else g
    x, y, z = x * f, y * f, z * f
    n = sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n, n * g


@jit
def canonical_sign(w, x, y, z):
    """-1 when ``-q`` is the canonical representative of the rotation, else 1 (type of ``w``).

    Canonical means ``w > 0``; on the ``w == 0`` sphere (180-degree turns, either
    sign of zero) the first non-zero of ``x, y, z`` is made positive: scipy's
    ``canonical=True`` rule, which also makes half-turn axes and rotation
    vectors unique. Bitwise ``&``/``|`` on the comparisons: no branches.
    """
    zero = vm.like(w, 0.0)
    neg = (w < zero) | (
        (w == zero) & ((x < zero) | ((x == zero) & ((y < zero) | ((y == zero) & (z < zero)))))
    )
    return vm.like(w, -1.0) if neg else vm.like(w, 1.0)


@jit
def half_angle(w, x, y, z):
    """``(|v|, atan2(|v|, |w|))``: the accurate half rotation angle in [0, pi/2].

    ``atan2`` keeps full relative accuracy for tiny and near-180-degree angles,
    where ``acos(w)`` loses half the digits; it is also scale invariant, so ``q``
    need not be unit.
    """
    s = vector_norm(x, y, z)
    return s, vm.atan2(s, abs(w))


@jit
def to_rotvec(w, x, y, z):
    """Rotation vector (axis times angle, angle in [0, pi]) of any non-zero ``q``.

    Taken from the canonical sign of ``q``, so a half turn has one rotation
    vector (scipy's choice), not two. ``x = y = z = 0`` gives ``0 x`` etc.
    """
    s, half = half_angle(w, x, y, z)
    f = vm.like(w, 2.0) * half / s * canonical_sign(w, x, y, z)
    f = vm.like(w, 0.0) if s == vm.like(w, 0.0) else f
    return f * x, f * y, f * z


@jit
def from_rotvec(rx, ry, rz, libm=False):
    """Unit quaternion of a rotation vector; a series below 1e-3 rad avoids 0/0.

    ``libm=True`` takes the sine and cosine from libm (for half angles beyond
    ``vmath.FAST_MAX``; see :func:`rotvec_needs_libm`).
    """
    theta2 = rx * rx + ry * ry + rz * rz
    theta = sqrt(theta2)
    h = vm.like(rx, 0.5) * theta
    if libm:
        sn, cs = vm.libm_sincos(h)
    else:
        sn, cs = vm.sincos(h)
    # sin(theta/2)/theta = 1/2 - theta^2/48 + theta^4/3840 - ...; error < 1e-22 here.
    series = vm.like(rx, 0.5) - theta2 / vm.like(rx, 48.0) + theta2 * theta2 / vm.like(rx, 3840.0)
    f = series if theta <= vm.like(rx, 1e-3) else sn / theta
    return cs, f * rx, f * ry, f * rz


@jit
def rotvec_needs_libm(rx, ry, rz):
    """True where :func:`from_rotvec` must take ``libm=True`` (half angle beyond the fast range)."""
    return vm.needs_libm(vm.like(rx, 0.5) * sqrt(rx * rx + ry * ry + rz * rz))


@jit
def power(w, x, y, z, t, libm=False):
    """``q^t`` of the rotation ``q`` (its canonical sign, angle in [0, pi]), unit result.

    ``libm=True``: libm's sine and cosine, for ``|t half|`` beyond ``vmath.FAST_MAX``.
    """
    s, half = half_angle(w, x, y, z)
    h = t * half
    if libm:
        sn, cs = vm.libm_sincos(h)
    else:
        sn, cs = vm.sincos(h)
    zero = vm.like(w, 0.0)
    f = sn / s * canonical_sign(w, x, y, z)
    ident = s == zero
    f = zero if ident else f
    cs = (vm.like(w, 1.0) + zero * w) if ident else cs
    return cs, f * x, f * y, f * z


@jit
def slerp_setup(aw, ax, ay, az, bw, bx, by, bz, shortest):
    """What slerp from ``a`` to ``b`` needs whatever ``t``: the unit ends, the angle, its sine.

    Returns ``(a, b, th, st)`` with ``a`` and ``b`` normalized (``b`` negated
    when ``shortest`` and the two are more than 90 degrees apart), ``th`` the
    angle between them from ``2 atan2(|a - b|, |a + b|)`` (accurate at every
    separation) and ``st = sin(th)``; ``th = -1`` marks exact antipodes on the
    long arc. Keyframe tracks compute this once per segment.
    """
    zero = vm.like(aw, 0.0)
    aw, ax, ay, az = unit(aw, ax, ay, az)
    bw, bx, by, bz = unit(bw, bx, by, bz)
    flip = shortest & (aw * bw + ax * bx + ay * by + az * bz < zero)
    g = vm.like(aw, -1.0) if flip else vm.like(aw, 1.0)
    bw, bx, by, bz = g * bw, g * bx, g * by, g * bz
    dw, dx, dy, dz = aw - bw, ax - bx, ay - by, az - bz
    sw, sx, sy, sz = aw + bw, ax + bx, ay + by, az + bz
    ns = sqrt(sw * sw + sx * sx + sy * sy + sz * sz)
    th = vm.like(aw, 2.0) * vm.atan2(sqrt(dw * dw + dx * dx + dy * dy + dz * dz), ns)
    st = vm.sincos(th)[0]
    anti = ns == zero
    th = vm.like(aw, -1.0) if anti else th
    st = zero if anti else st
    return aw, ax, ay, az, bw, bx, by, bz, th, st


@jit
def slerp_eval(aw, ax, ay, az, bw, bx, by, bz, th, st, t, libm=False):
    """Slerp at ``t`` from what :func:`slerp_setup` returned.

    The weights ``sin((1-t)th)/sin(th)``, ``sin(t th)/sin(th)`` are exactly 1
    and 0 at ``t = 0`` (and 0 and 1 at ``t = 1``), so the ends are the
    normalized inputs bit for bit. Coincident ends give the plain linear
    weights; exact antipodes on the long arc go through a fixed perpendicular
    quaternion ``p = (-x, w, -z, y)``, orthogonal to ``a`` (the arc is any great
    circle there), so no row is NaN. Every case is computed and selected, and
    ``libm=True`` (for ``|t th|`` beyond ``vmath.FAST_MAX``) takes libm's sines.
    """
    zero = vm.like(aw, 0.0)
    one = vm.like(aw, 1.0)
    anti = th < zero
    u = one - t
    a1 = vm.like(aw, 3.141592653589793) * t if anti else u * th
    a2 = t * th
    if libm:
        s1, c1 = vm.libm_sincos(a1)
        s2 = vm.libm_sincos(a2)[0]
    else:
        s1, c1 = vm.sincos(a1)
        s2 = vm.sincos(a2)[0]
    flat = st == zero
    w0 = u if flat else s1 / st
    w1 = t if flat else s2 / st
    w0 = c1 if anti else w0
    w1 = s1 if anti else w1
    # the far end: b, or p for antipodes (whose t = 1 end is b exactly: sin(pi) != 0)
    end = anti & (t != one)
    ew = -ax if end else bw
    ex = aw if end else bx
    ey = -az if end else by
    ez = ay if end else bz
    w0 = zero if (anti & (t == one)) else w0
    w1 = one if (anti & (t == one)) else w1
    return w0 * aw + w1 * ew, w0 * ax + w1 * ex, w0 * ay + w1 * ey, w0 * az + w1 * ez


@jit
def slerp_needs_libm(th, t):
    """True where :func:`slerp_eval` must take ``libm=True``."""
    return vm.needs_libm(t * th) | vm.needs_libm((vm.like(t, 1.0) - t) * th)


@jit
def slerp(aw, ax, ay, az, bw, bx, by, bz, t, shortest, libm=False):
    """Spherical linear interpolation between the unit directions of ``a`` and ``b``.

    ``slerp_eval(*slerp_setup(a, b, shortest), t)``: see those two for the
    accuracy, the exact ends and the degenerate cases.
    """
    aw, ax, ay, az, bw, bx, by, bz, th, st = slerp_setup(aw, ax, ay, az, bw, bx, by, bz, shortest)
    return slerp_eval(aw, ax, ay, az, bw, bx, by, bz, th, st, t, libm)


@jit
def nlerp(aw, ax, ay, az, bw, bx, by, bz, t, shortest):
    """Normalized linear blend of the unit directions of ``a`` and ``b``.

    Exact (normalized) ends at ``t = 0, 1``; the blend is zero only for
    antipodes at ``t = 1/2`` on the long arc, which gives NaN for the caller to
    report.
    """
    zero = vm.like(aw, 0.0)
    one = vm.like(aw, 1.0)
    aw, ax, ay, az = unit(aw, ax, ay, az)
    bw, bx, by, bz = unit(bw, bx, by, bz)
    flip = shortest & (aw * bw + ax * bx + ay * by + az * bz < zero)
    g = -one if flip else one
    bw, bx, by, bz = g * bw, g * bx, g * by, g * bz
    c0 = one - t
    w, x, y, z = unit(c0 * aw + t * bw, c0 * ax + t * bx, c0 * ay + t * by, c0 * az + t * bz)
    at0 = t == zero
    at1 = t == one
    w = bw if at1 else w
    x = bx if at1 else x
    y = by if at1 else y
    z = bz if at1 else z
    return (aw if at0 else w), (ax if at0 else x), (ay if at0 else y), (az if at0 else z)
