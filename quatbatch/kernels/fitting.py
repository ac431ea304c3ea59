"""Batch loops for rotations fitted to data: point sets, matrices, vector pairs, 6D vectors.

One numerical core serves the point-set fits and the nearest rotation: the
rotation ``R`` maximizing ``tr(Rᵀ B)`` for a 3x3 "attitude profile" matrix
``B`` (``Σ w dst srcᵀ`` for a fit, the matrix itself for the nearest
rotation), from the SVD of ``B`` by one-sided (Hestenes) Jacobi rotations of
its columns, in registers, with the sign fix. Measured against a 50-digit
q-method reference on sets whose relative eigen-gap goes down to 1e-8 (points
nearly on a line), it stays at scipy's accuracy (1369 against scipy's 1909 eps
at worst, at a gap of 1e-8), where the eigenvector of Horn's 4x4 matrix by
two-sided Jacobi lost ``eps / gap`` (2e7 eps): forming Horn's matrix adds the
large and small entries of ``B``, the SVD keeps the small ones' own accuracy.
(A characteristic-polynomial root, as in QCP, loses more still.)

Inputs are C-contiguous: sets ``(rows, M, 3)``, weights ``(rows, M)``,
matrices ``(rows, 3, 3)``, vectors ``(rows, 3)``, 6D vectors ``(rows, 6)``. An
operand with one row is reused for every row (stride 0). Kernels that meet
rows with no answer (negative weights, zero vectors) return how many there
were; the wrapper finds and names the first one.
"""

from __future__ import annotations

from math import sqrt

import numpy as np

from .._jit import inline, jit, row_twins
from . import scalar
from . import vmath as vm
from .algebra import blocks, part

#: Jacobi sweeps before giving up (3x3 columns reach rounding level in 3 to 6).
MAX_SWEEPS = 30

#: A singular value tied with zero: within this many eps of the largest.
TIE_EPS = 64.0


@inline
def _orthogonalize(px, py, pz, qx, qy, qz, vpx, vpy, vpz, vqx, vqy, vqz, eps):
    """One Hestenes (one-sided Jacobi) rotation making columns ``p`` and ``q`` orthogonal.

    The same rotation goes to the columns ``vp``, ``vq`` of ``V``. Skipped (the
    last item False) when they are already orthogonal to ``eps`` relative to
    their lengths: the relative test is what keeps small singular values
    accurate (Demmel and Veselić 1992).
    """
    alpha = px * px + py * py + pz * pz
    beta = qx * qx + qy * qy + qz * qz
    gamma = px * qx + py * qy + pz * qz
    if not abs(gamma) > eps * sqrt(alpha * beta):
        return px, py, pz, qx, qy, qz, vpx, vpy, vpz, vqx, vqy, vqz, False
    one = vm.like(px, 1.0)
    zeta = (beta - alpha) / (vm.like(px, 2.0) * gamma)
    if abs(zeta) > vm.by_type(px, 1e8, 1e4):
        t = vm.like(px, 0.5) / zeta  # zeta² would overflow, or add nothing to 1
    else:
        t = one / (abs(zeta) + sqrt(one + zeta * zeta))
        t = -t if zeta < vm.like(px, 0.0) else t
    c = one / sqrt(one + t * t)
    s = c * t
    return (
        c * px - s * qx, c * py - s * qy, c * pz - s * qz,
        s * px + c * qx, s * py + c * qy, s * pz + c * qz,
        c * vpx - s * vqx, c * vpy - s * vqy, c * vpz - s * vqz,
        s * vpx + c * vqx, s * vpy + c * vqy, s * vpz + c * vqz,
        True,
    )  # fmt: skip


@jit
def best_rotation(b00, b01, b02, b10, b11, b12, b20, b21, b22):
    """The unit quaternion (``w >= 0``) of the rotation maximizing ``tr(Rᵀ B)``, and its gap.

    The SVD ``B = U Σ Vᵀ`` by one-sided Jacobi on the columns of ``B`` (after an
    exact power-of-two scaling), then ``R = u1 v1ᵀ + u2 v2ᵀ + (u1 × u2)(v1 × v2)ᵀ``
    from the two largest singular pairs: that is ``U diag(1, 1, det(U Vᵀ)) Vᵀ``,
    a proper rotation whatever the sign of ``det B``. The gap is
    ``(σ2 + d σ3) / (σ1 + σ2)`` with ``d = sign(det B)``: the relative gap
    ``(λ1 - λ2) / (λ1 - λ4)`` of Horn's 4x4 matrix, in [0, 1]; 0 when the
    rotation is not unique. Where ``σ2`` ties with zero (all vectors on one
    line) the minimal rotation from ``v1`` to ``u1`` is returned
    (:func:`two_vectors`), and the identity for ``B = 0``. A non-finite ``B``
    gives NaN.
    """
    zero = vm.like(b00, 0.0)
    one = vm.like(b00, 1.0)
    nan = vm.like(b00, np.nan)
    top = max(max(max(abs(b00), abs(b01)), max(abs(b02), abs(b10))), max(abs(b11), abs(b12)))
    top = max(top, max(max(abs(b20), abs(b21)), abs(b22)))
    total = b00 + b01 + b02 + b10 + b11 + b12 + b20 + b21 + b22
    if not (top < vm.like(b00, np.inf) and total == total):  # (max() drops a NaN)
        return nan, nan, nan, nan, nan
    if top == zero:  # nothing to fit: the identity
        return one, zero, zero, zero, zero
    g = vm.inv_scale(top)  # a power of two: exact
    # the columns of B, and of V = I
    ax, ay, az = b00 * g, b10 * g, b20 * g
    bx, by, bz = b01 * g, b11 * g, b21 * g
    cx, cy, cz = b02 * g, b12 * g, b22 * g
    pa, pb, pc = (one, zero, zero), (zero, one, zero), (zero, zero, one)
    eps = vm.by_type(b00, 2.0**-52, 2.0**-23)
    for _ in range(MAX_SWEEPS):
        ax, ay, az, bx, by, bz, a0, a1, a2, c0, c1, c2, r1 = _orthogonalize(
            ax, ay, az, bx, by, bz, pa[0], pa[1], pa[2], pb[0], pb[1], pb[2], eps
        )
        pa, pb = (a0, a1, a2), (c0, c1, c2)
        ax, ay, az, cx, cy, cz, a0, a1, a2, c0, c1, c2, r2 = _orthogonalize(
            ax, ay, az, cx, cy, cz, pa[0], pa[1], pa[2], pc[0], pc[1], pc[2], eps
        )
        pa, pc = (a0, a1, a2), (c0, c1, c2)
        bx, by, bz, cx, cy, cz, a0, a1, a2, c0, c1, c2, r3 = _orthogonalize(
            bx, by, bz, cx, cy, cz, pb[0], pb[1], pb[2], pc[0], pc[1], pc[2], eps
        )
        pb, pc = (a0, a1, a2), (c0, c1, c2)
        if not (r1 or r2 or r3):
            break
    sa = sqrt(ax * ax + ay * ay + az * az)
    sb = sqrt(bx * bx + by * by + bz * bz)
    sc = sqrt(cx * cx + cy * cy + cz * cz)
    # the singular pairs in decreasing order (a, b, c)
    if sb > sa:
        ax, ay, az, bx, by, bz, sa, sb, pa, pb = bx, by, bz, ax, ay, az, sb, sa, pb, pa
    if sc > sa:
        ax, ay, az, cx, cy, cz, sa, sc, pa, pc = cx, cy, cz, ax, ay, az, sc, sa, pc, pa
    if sc > sb:
        bx, by, bz, cx, cy, cz, sb, sc, pb, pc = cx, cy, cz, bx, by, bz, sc, sb, pc, pb
    ux, uy, uz = ax / sa, ay / sa, az / sa
    if sb <= vm.like(b00, TIE_EPS) * eps * sa:  # rank one: the minimal rotation v1 -> u1
        w, x, y, z = two_vectors(pa[0], pa[1], pa[2], ux, uy, uz)
        return w, x, y, z, zero
    tx, ty, tz = bx / sb, by / sb, bz / sb
    # u3 = u1 × u2 and v3 = v1 × v2: U and V proper, d = sign(det B) on σ3
    wx, wy, wz = uy * tz - uz * ty, uz * tx - ux * tz, ux * ty - uy * tx
    p0, p1, p2 = pa
    q0, q1, q2 = pb
    r0, r1_, r2_ = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
    d = one if cx * wx + cy * wy + cz * wz >= zero else -one
    gap = max((sb + d * sc) / (sa + sb), zero)
    w, x, y, z = scalar.from_matrix(
        ux * p0 + tx * q0 + wx * r0, ux * p1 + tx * q1 + wx * r1_, ux * p2 + tx * q2 + wx * r2_,
        uy * p0 + ty * q0 + wy * r0, uy * p1 + ty * q1 + wy * r1_, uy * p2 + ty * q2 + wy * r2_,
        uz * p0 + tz * q0 + wz * r0, uz * p1 + tz * q1 + wz * r1_, uz * p2 + tz * q2 + wz * r2_,
    )  # fmt: skip
    f = scalar.canonical_sign(w, x, y, z)
    return f * w, f * x, f * y, f * z, gap


@inline
def half_turn_normal_to(ux, uy, uz):
    """The half turn about ``u × e``, ``e`` the coordinate axis least aligned with ``u``.

    Ties go to the first axis (x, then y).
    """
    ax, ay, az = abs(ux), abs(uy), abs(uz)
    zero = vm.like(ux, 0.0)
    if ax <= ay and ax <= az:  # e = x: u × x = (0, uz, -uy)
        cx, cy, cz = zero, uz, zero - uy  # (0 - 0 is +0: no -0 in the axis)
    elif ay <= az:  # e = y: u × y = (-uz, 0, ux)
        cx, cy, cz = zero - uz, zero, ux
    else:  # e = z: u × z = (uy, -ux, 0)
        cx, cy, cz = uy, zero - ux, zero
    cx, cy, cz, _ = scalar.unit_vector(cx, cy, cz)
    return zero, cx, cy, cz


@row_twins(count=4)
def fit_rotation(src, dst, w, full, q, rssd, gap):
    """Per set: the rotation fitting ``src`` onto ``dst``; with ``full`` its residual and gap.

    Without ``full``, ``rssd`` and ``gap`` may be empty (they are not written).
    Returns the number of negative or infinite weights.
    """
    m = src.shape[1]
    ss = 1 if src.shape[0] > 1 else 0
    sd = 1 if dst.shape[0] > 1 else 0
    sw = 1 if w.shape[0] > 1 else 0
    mw = 1 if w.shape[1] > 1 else 0
    zero = vm.elem(q, 0.0)
    inf = vm.elem(q, np.inf)
    nbad = 0
    for i in range(q.shape[0]):
        b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = zero
        for k in range(m):
            wk = w[i * sw, k * mw]
            if wk < zero or wk == inf:
                nbad += 1
            sx, sy, sz = src[i * ss, k, 0], src[i * ss, k, 1], src[i * ss, k, 2]
            dx, dy, dz = wk * dst[i * sd, k, 0], wk * dst[i * sd, k, 1], wk * dst[i * sd, k, 2]
            b00 += dx * sx
            b01 += dx * sy
            b02 += dx * sz
            b10 += dy * sx
            b11 += dy * sy
            b12 += dy * sz
            b20 += dz * sx
            b21 += dz * sy
            b22 += dz * sz
        qw, qx, qy, qz, g = best_rotation(b00, b01, b02, b10, b11, b12, b20, b21, b22)
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = qw, qx, qy, qz
        if full:
            r = zero
            for k in range(m):
                px, py, pz = scalar.rotate(
                    qw, qx, qy, qz, src[i * ss, k, 0], src[i * ss, k, 1], src[i * ss, k, 2]
                )
                ex = dst[i * sd, k, 0] - px
                ey = dst[i * sd, k, 1] - py
                ez = dst[i * sd, k, 2] - pz
                r += w[i * sw, k * mw] * (ex * ex + ey * ey + ez * ez)
            rssd[i] = sqrt(r) + zero * qw  # NaN with the rotation
            gap[i] = g
    return nbad


@row_twins(count=5)
def fit_rigid(src, dst, w, with_scale, full, q, t, scale, rssd, gap):
    """Per set: the rotation, translation (and scale) fitting ``src`` onto ``dst`` (Umeyama).

    Centroids first, then ``B`` of the centered points (two passes: no
    cancellation between the raw second moments and the centroids'). A set of
    zero total weight fits anything: the identity, no translation, scale 1.
    Returns the number of negative or infinite weights.
    """
    m = src.shape[1]
    ss = 1 if src.shape[0] > 1 else 0
    sd = 1 if dst.shape[0] > 1 else 0
    sw = 1 if w.shape[0] > 1 else 0
    mw = 1 if w.shape[1] > 1 else 0
    zero = vm.elem(q, 0.0)
    one = vm.elem(q, 1.0)
    inf = vm.elem(q, np.inf)
    nbad = 0
    for i in range(q.shape[0]):
        tw = raw_s = raw_d = zero
        csx = csy = csz = cdx = cdy = cdz = zero
        for k in range(m):
            wk = w[i * sw, k * mw]
            if wk < zero or wk == inf:
                nbad += 1
            tw += wk
            raw_s += wk * (src[i * ss, k, 0] ** 2 + src[i * ss, k, 1] ** 2 + src[i * ss, k, 2] ** 2)
            raw_d += wk * (dst[i * sd, k, 0] ** 2 + dst[i * sd, k, 1] ** 2 + dst[i * sd, k, 2] ** 2)
            csx += wk * src[i * ss, k, 0]
            csy += wk * src[i * ss, k, 1]
            csz += wk * src[i * ss, k, 2]
            cdx += wk * dst[i * sd, k, 0]
            cdy += wk * dst[i * sd, k, 1]
            cdz += wk * dst[i * sd, k, 2]
        f = one / tw if tw > zero else zero
        nan = zero * tw  # NaN for a NaN weight
        csx, csy, csz = csx * f + nan, csy * f + nan, csz * f + nan
        cdx, cdy, cdz = cdx * f + nan, cdy * f + nan, cdz * f + nan
        b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = zero
        var = var_d = zero
        for k in range(m):
            wk = w[i * sw, k * mw]
            sx = src[i * ss, k, 0] - csx
            sy = src[i * ss, k, 1] - csy
            sz = src[i * ss, k, 2] - csz
            dx = wk * (dst[i * sd, k, 0] - cdx)
            dy = wk * (dst[i * sd, k, 1] - cdy)
            dz = wk * (dst[i * sd, k, 2] - cdz)
            var += wk * (sx * sx + sy * sy + sz * sz)
            var_d += wk * (dst[i * sd, k, 0] - cdx) ** 2 + wk * (dst[i * sd, k, 1] - cdy) ** 2
            var_d += wk * (dst[i * sd, k, 2] - cdz) ** 2
            b00 += dx * sx
            b01 += dx * sy
            b02 += dx * sz
            b10 += dy * sx
            b11 += dy * sy
            b12 += dy * sz
            b20 += dz * sx
            b21 += dz * sy
            b22 += dz * sz
        # coincident points (a spread at rounding level about their centroid): no direction
        # to fit, B is rounding noise; zeroed, it gives the identity and gap 0
        lim = vm.by_type(tw, (TIE_EPS * 2.0**-52) ** 2, (TIE_EPS * 2.0**-23) ** 2)
        if var <= lim * raw_s or var_d <= lim * raw_d:
            b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = zero * var * var_d
        qw, qx, qy, qz, g = best_rotation(b00, b01, b02, b10, b11, b12, b20, b21, b22)
        c = one
        if with_scale:
            # Umeyama: s = tr(Rᵀ B) / Σ w |src - c_src|² (the trace of the rotated B)
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = scalar.to_matrix(qw, qx, qy, qz)
            tr = (r00 * b00 + r10 * b10 + r20 * b20 + r01 * b01 + r11 * b11 + r21 * b21
                  + r02 * b02 + r12 * b12 + r22 * b22)  # fmt: skip
            c = tr / var if var > zero else one + zero * tr
        px, py, pz = scalar.rotate(qw, qx, qy, qz, csx, csy, csz)
        tx, ty, tz = cdx - c * px, cdy - c * py, cdz - c * pz
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = qw, qx, qy, qz
        t[i, 0], t[i, 1], t[i, 2] = tx, ty, tz
        scale[i] = c
        if full:
            r = zero
            for k in range(m):
                px, py, pz = scalar.rotate(
                    qw, qx, qy, qz, src[i * ss, k, 0], src[i * ss, k, 1], src[i * ss, k, 2]
                )
                ex = dst[i * sd, k, 0] - (c * px + tx)
                ey = dst[i * sd, k, 1] - (c * py + ty)
                ez = dst[i * sd, k, 2] - (c * pz + tz)
                r += w[i * sw, k * mw] * (ex * ex + ey * ey + ez * ez)
            rssd[i] = sqrt(r) + zero * qw
            gap[i] = g
    return nbad


@row_twins(scale=2)
def nearest_rotation(m, q):
    """Per matrix: the quaternion of the proper rotation nearest in the Frobenius norm."""
    for i in range(q.shape[0]):
        qw, qx, qy, qz, _ = best_rotation(
            m[i, 0, 0], m[i, 0, 1], m[i, 0, 2],
            m[i, 1, 0], m[i, 1, 1], m[i, 1, 2],
            m[i, 2, 0], m[i, 2, 1], m[i, 2, 2],
        )  # fmt: skip
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = qw, qx, qy, qz


@inline
def two_vectors(ux, uy, uz, vx, vy, vz):
    """The smallest rotation taking direction ``u`` to direction ``v`` (unit input), ``w >= 0``.

    ``(1 + u·v, u × v)`` normalized, its ``w`` as ``|u × v|² / (1 - u·v)``
    when ``u·v < 0`` (no cancellation in ``1 + u·v`` near a half turn). For
    exactly opposite directions, the half turn of :func:`half_turn_normal_to`.
    """
    d = ux * vx + uy * vy + uz * vz
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    c2 = cx * cx + cy * cy + cz * cz
    one = vm.like(ux, 1.0)
    w = one + d if d >= vm.like(ux, 0.0) else c2 / (one - d)
    n2 = w * w + c2
    hw, hx, hy, hz = half_turn_normal_to(ux, uy, uz)
    if n2 == vm.like(ux, 0.0):  # opposite: no axis from the pair itself
        w, cx, cy, cz, n2 = hw, hx, hy, hz, hx * hx + hy * hy + hz * hz
    n = sqrt(n2) * scalar.canonical_sign(w, cx, cy, cz)
    return w / n, cx / n, cy / n, cz / n


@row_twins(scale=2)
def from_two_vectors(u, v, out):
    """Per row: the smallest rotation from ``u`` to ``v``. Returns the number of zero vectors."""
    su = 1 if u.shape[0] > 1 else 0
    sv = 1 if v.shape[0] > 1 else 0
    zero = vm.elem(out, 0.0)
    zeros = 0
    for i in range(out.shape[0]):
        ux, uy, uz, nu = scalar.unit_vector(u[i * su, 0], u[i * su, 1], u[i * su, 2])
        vx, vy, vz, nv = scalar.unit_vector(v[i * sv, 0], v[i * sv, 1], v[i * sv, 2])
        if nu == zero or nv == zero:
            zeros += 1
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = two_vectors(ux, uy, uz, vx, vy, vz)
    return zeros


@inline
def _to_6d_rows(q, rows, out):
    zero = vm.elem(q, 0.0)
    zeros = False
    for i in range(out.shape[0] // 6):
        a = 4 * i
        b = 6 * i
        w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
        zeros |= scalar.norm2(w, x, y, z) == zero
        m00, m01, m02, m10, m11, m12, m20, m21, _ = scalar.to_matrix(w, x, y, z)
        if rows:
            out[b], out[b + 1], out[b + 2] = m00, m01, m02
            out[b + 3], out[b + 4], out[b + 5] = m10, m11, m12
        else:
            out[b], out[b + 1], out[b + 2] = m00, m10, m20
            out[b + 3], out[b + 4], out[b + 5] = m01, m11, m21
    return zeros


@row_twins(scale=16)
def to_6d(q, rows, out):
    """The first two columns (or rows) of each rotation matrix. Returns whether a ``q`` was zero."""
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    zeros = 0
    for b in range(blocks(n)):
        zeros += _to_6d_rows(part(qf, 4, b, n), rows, part(of, 6, b, n))
    return zeros


@row_twins(scale=4)
def from_6d(x, rows, out):
    """Per row: Gram-Schmidt on the two 3-vectors, then the quaternion of the matrix they make.

    The basis ``b1, b2, b3 = b1 × b2`` is the matrix's columns (Zhou et al.) or
    its rows (``rows``, pytorch3d). Returns the number of rows with a zero first
    vector or a second vector parallel to it.
    """
    zero = vm.elem(out, 0.0)
    bad = 0
    for i in range(out.shape[0]):
        a1x, a1y, a1z, n1 = scalar.unit_vector(x[i, 0], x[i, 1], x[i, 2])
        a2x, a2y, a2z = x[i, 3], x[i, 4], x[i, 5]
        d = a1x * a2x + a1y * a2y + a1z * a2z
        b2x, b2y, b2z, n2 = scalar.unit_vector(a2x - d * a1x, a2y - d * a1y, a2z - d * a1z)
        if n1 == zero or n2 == zero:
            bad += 1
        b3x = a1y * b2z - a1z * b2y
        b3y = a1z * b2x - a1x * b2z
        b3z = a1x * b2y - a1y * b2x
        if rows:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = scalar.from_matrix(
                a1x, a1y, a1z, b2x, b2y, b2z, b3x, b3y, b3z
            )
        else:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = scalar.from_matrix(
                a1x, b2x, b3x, a1y, b2y, b3y, a1z, b2z, b3z
            )
    return bad
