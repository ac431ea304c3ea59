"""Batch loops for rotations fitted to data: point sets, matrices, vector pairs, 6D vectors.

The point-set fits and the nearest rotation share one core, :mod:`.svd3`: the
rotation ``R`` maximizing ``tr(Rᵀ B)`` for a 3x3 "attitude profile" matrix
``B`` (``Σ w dst srcᵀ`` for a fit, the matrix itself for the nearest
rotation). Each kernel fills a block of ``B``'s, runs the block's vectorized
sweeps (``svd3.lanes``) and their finish (``svd3.finish``, vectorized too); the scratch
arrays are allocated once per call, not per row.

The thread threshold's ``scale`` (``_jit.PARALLEL_THRESHOLD`` times it) follows
each kernel's serial cost (measured, float64, 1e5-1e6 rows): fit_rotation 90-115 ns
a set of 16 points, fit_rigid 150 and nearest_rotation 63 ns (1), from_two_vectors 9.5
and from_6d 7.2 ns (8), to_6d 1.9 ns (32): about 200 µs of serial work before the threads.

Inputs are C-contiguous: sets ``(rows, M, 3)``, weights ``(rows, M)``,
matrices ``(rows, 3, 3)``, vectors ``(rows, 3)``, 6D vectors ``(rows, 6)``. An
operand with one row is reused for every row (stride 0). Kernels that meet
rows with no answer (negative weights, zero vectors) return how many there
were; the wrapper finds and names the first one.
"""

from __future__ import annotations

from math import sqrt

import numpy as np

from .._jit import inline, row_twins
from . import scalar, svd3
from . import vmath as vm
from .algebra import blocks, part
from .vectors import matrix_quaternion, two_vectors


@inline
def _b_row(bs, j, b00, b01, b02, b10, b11, b12, b20, b21, b22):
    bs[0, j], bs[1, j], bs[2, j] = b00, b01, b02
    bs[3, j], bs[4, j], bs[5, j] = b10, b11, b12
    bs[6, j], bs[7, j], bs[8, j] = b20, b21, b22


@row_twins(count=4)
def fit_rotation(src, dst, w, full, q, rssd, gap):
    """Per set: the rotation fitting ``src`` onto ``dst``; with ``full`` its residual and gap.

    Without ``full``, ``rssd`` and ``gap`` may be empty (they are not written).
    Returns the number of negative or infinite weights.
    """
    bs = np.empty((9, svd3.BLOCK), q.dtype)
    st = np.empty((19, svd3.BLOCK), q.dtype)
    qs = np.empty((5, svd3.BLOCK), q.dtype)
    n, m = q.shape[0], src.shape[1]
    ss = 1 if src.shape[0] > 1 else 0
    sd = 1 if dst.shape[0] > 1 else 0
    sw = 1 if w.shape[0] > 1 else 0
    mw = 1 if w.shape[1] > 1 else 0
    zero = vm.elem(q, 0.0)
    inf = vm.elem(q, np.inf)
    nbad = 0
    for lo in range(0, n, svd3.BLOCK):
        nb = min(svd3.BLOCK, n - lo)
        for j in range(nb):
            i = lo + j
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
            _b_row(bs, j, b00, b01, b02, b10, b11, b12, b20, b21, b22)
        svd3.lanes(bs, st, nb)
        svd3.finish(bs, st, qs, nb)
        for j in range(nb):
            i = lo + j
            qw, qx, qy, qz, g = qs[0, j], qs[1, j], qs[2, j], qs[3, j], qs[4, j]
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
    bs = np.empty((9, svd3.BLOCK), q.dtype)
    st = np.empty((19, svd3.BLOCK), q.dtype)
    qs = np.empty((5, svd3.BLOCK), q.dtype)
    cs = np.empty((7, svd3.BLOCK), q.dtype)  # the centroids and the source's spread
    lim = vm.by_type(zero, (svd3.TIE_EPS * 2.0**-52) ** 2, (svd3.TIE_EPS * 2.0**-23) ** 2)
    nbad = 0
    n = q.shape[0]
    for lo in range(0, n, svd3.BLOCK):
        nb = min(svd3.BLOCK, n - lo)
        for j in range(nb):
            i = lo + j
            tw = raw_s = raw_d = zero
            csx = csy = csz = cdx = cdy = cdz = zero
            for k in range(m):
                wk = w[i * sw, k * mw]
                if wk < zero or wk == inf:
                    nbad += 1
                tw += wk
                sx, sy, sz = src[i * ss, k, 0], src[i * ss, k, 1], src[i * ss, k, 2]
                dx, dy, dz = dst[i * sd, k, 0], dst[i * sd, k, 1], dst[i * sd, k, 2]
                raw_s += wk * (sx * sx + sy * sy + sz * sz)
                raw_d += wk * (dx * dx + dy * dy + dz * dz)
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
                ex = dst[i * sd, k, 0] - cdx
                ey = dst[i * sd, k, 1] - cdy
                ez = dst[i * sd, k, 2] - cdz
                var += wk * (sx * sx + sy * sy + sz * sz)
                var_d += wk * (ex * ex + ey * ey + ez * ez)
                dx, dy, dz = wk * ex, wk * ey, wk * ez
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
            if var <= lim * raw_s or var_d <= lim * raw_d:
                b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = zero * var * var_d
            _b_row(bs, j, b00, b01, b02, b10, b11, b12, b20, b21, b22)
            cs[0, j], cs[1, j], cs[2, j], cs[3, j] = csx, csy, csz, cdx
            cs[4, j], cs[5, j], cs[6, j] = cdy, cdz, var
        svd3.lanes(bs, st, nb)
        svd3.finish(bs, st, qs, nb)
        for j in range(nb):
            i = lo + j
            qw, qx, qy, qz, g = qs[0, j], qs[1, j], qs[2, j], qs[3, j], qs[4, j]
            b00, b01, b02, b10, b11 = bs[0, j], bs[1, j], bs[2, j], bs[3, j], bs[4, j]
            b12, b20, b21, b22 = bs[5, j], bs[6, j], bs[7, j], bs[8, j]
            csx, csy, csz, cdx = cs[0, j], cs[1, j], cs[2, j], cs[3, j]
            cdy, cdz, var = cs[4, j], cs[5, j], cs[6, j]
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


@row_twins
def nearest_rotation(m, q):
    """Per matrix: the quaternion of the proper rotation nearest in the Frobenius norm."""
    bs = np.empty((9, svd3.BLOCK), q.dtype)
    st = np.empty((19, svd3.BLOCK), q.dtype)
    qs = np.empty((5, svd3.BLOCK), q.dtype)
    n = q.shape[0]
    for lo in range(0, n, svd3.BLOCK):
        nb = min(svd3.BLOCK, n - lo)
        for j in range(nb):
            i = lo + j
            _b_row(bs, j, m[i, 0, 0], m[i, 0, 1], m[i, 0, 2], m[i, 1, 0], m[i, 1, 1], m[i, 1, 2],
                   m[i, 2, 0], m[i, 2, 1], m[i, 2, 2])  # fmt: skip
        svd3.lanes(bs, st, nb)
        svd3.finish(bs, st, qs, nb)
        for j in range(nb):
            i = lo + j
            q[i, 0], q[i, 1], q[i, 2], q[i, 3] = qs[0, j], qs[1, j], qs[2, j], qs[3, j]


@inline
def _two_vectors_lanes(xs, qs, n):
    """The smallest rotations from ``xs[:3, j]`` to ``xs[3:, j]``, ``j < n`` (SoA)."""
    zero = vm.elem(qs, 0.0)
    zeros = False
    for j in range(n):
        ux, uy, uz, nu = scalar.unit_vector(xs[0, j], xs[1, j], xs[2, j])
        vx, vy, vz, nv = scalar.unit_vector(xs[3, j], xs[4, j], xs[5, j])
        zeros |= (nu == zero) | (nv == zero)
        qs[0, j], qs[1, j], qs[2, j], qs[3, j] = two_vectors(ux, uy, uz, vx, vy, vz)
    return zeros


@row_twins(scale=8)
def from_two_vectors(u, v, out):
    """Per row: the smallest rotation from ``u`` to ``v``. Returns whether a vector was zero.

    In blocks of one array per component, as :func:`from_6d` (the loop vectorizes).
    """
    xs = np.empty((6, svd3.BLOCK), out.dtype)
    qs = np.empty((4, svd3.BLOCK), out.dtype)
    su = 1 if u.shape[0] > 1 else 0
    sv = 1 if v.shape[0] > 1 else 0
    n = out.shape[0]
    zeros = False
    for lo in range(0, n, svd3.BLOCK):
        nb = min(svd3.BLOCK, n - lo)
        for j in range(nb):
            for k in range(3):
                xs[k, j] = u[(lo + j) * su, k]
                xs[k + 3, j] = v[(lo + j) * sv, k]
        zeros |= _two_vectors_lanes(xs, qs, nb)
        for j in range(nb):
            for k in range(4):
                out[lo + j, k] = qs[k, j]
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


@row_twins(scale=32)
def to_6d(q, rows, out):
    """The first two columns (or rows) of each rotation matrix. Returns whether a ``q`` was zero."""
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    zeros = 0
    for b in range(blocks(n)):
        zeros += _to_6d_rows(part(qf, 4, b, n), rows, part(of, 6, b, n))
    return zeros


@inline
def _from_6d_lanes(xs, qs, n, rows):
    """Gram-Schmidt and the quaternion for the 6D vectors ``xs[:, j]``, ``j < n`` (SoA)."""
    zero = vm.elem(qs, 0.0)
    bad = False
    for j in range(n):
        a1x, a1y, a1z, n1 = scalar.unit_vector(xs[0, j], xs[1, j], xs[2, j])
        a2x, a2y, a2z = xs[3, j], xs[4, j], xs[5, j]
        d = a1x * a2x + a1y * a2y + a1z * a2z
        b2x, b2y, b2z, n2 = scalar.unit_vector(a2x - d * a1x, a2y - d * a1y, a2z - d * a1z)
        bad |= (n1 == zero) | (n2 == zero)
        b3x = a1y * b2z - a1z * b2y
        b3y = a1z * b2x - a1x * b2z
        b3z = a1x * b2y - a1y * b2x
        if rows:
            w, x, y, z = matrix_quaternion(a1x, a1y, a1z, b2x, b2y, b2z, b3x, b3y, b3z)
        else:
            w, x, y, z = matrix_quaternion(a1x, b2x, b3x, a1y, b2y, b3y, a1z, b2z, b3z)
        qs[0, j], qs[1, j], qs[2, j], qs[3, j] = w, x, y, z
    return bad


@row_twins(scale=8)
def from_6d(x, rows, out):
    """Per row: Gram-Schmidt on the two 3-vectors, then the quaternion of the matrix they make.

    The basis ``b1, b2, b3 = b1 × b2`` is the matrix's columns (Zhou et al.) or
    its rows (``rows``, pytorch3d). Returns whether a row had a zero first
    vector or a second vector parallel to it. The rows go through blocks
    turned into one array per component (the loop over a block vectorizes;
    over the interleaved rows it did not).
    """
    xs = np.empty((6, svd3.BLOCK), out.dtype)
    qs = np.empty((4, svd3.BLOCK), out.dtype)
    n = out.shape[0]
    bad = False
    for lo in range(0, n, svd3.BLOCK):
        nb = min(svd3.BLOCK, n - lo)
        for j in range(nb):
            for k in range(6):
                xs[k, j] = x[lo + j, k]
        bad |= _from_6d_lanes(xs, qs, nb, rows)
        for j in range(nb):
            for k in range(4):
                out[lo + j, k] = qs[k, j]
    return bad
