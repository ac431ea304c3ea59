"""The core of the fits: the rotation maximizing ``tr(Rᵀ B)`` for 3x3 matrices ``B``, in batches.

The SVD ``B = U Σ Vᵀ`` by one-sided (Hestenes) Jacobi rotations of the
columns of ``B``, then ``R = U diag(1, 1, det(U Vᵀ)) Vᵀ``. Measured against a
50-digit q-method reference on sets whose relative eigen-gap goes down to
1e-8 (points nearly on a line), it stays at scipy's accuracy (1506 against
scipy's 1909 eps at worst, 40 sets at a gap of 1e-8), where the eigenvector of
Horn's 4x4 matrix by two-sided Jacobi lost ``eps / gap`` (2e7 eps): forming
Horn's matrix adds the large and small entries of ``B``, the SVD keeps the
small ones' own accuracy. (A characteristic-polynomial root of Horn's matrix,
as in QCP, was not tried: the matrix itself already holds the loss.) The SVD
was also the faster: 163 against 477 ns a set of 16 points (serial, float64).

Batches go through :func:`lanes` a block at a time: :data:`FIXED_SWEEPS`
sweeps written out without a branch on the data, so that LLVM vectorizes the
loop over the block's matrices (a Jacobi sweep is a chain of square roots and
divisions: one matrix at a time waits on their latency, a vector of them does
not); :func:`finish` then takes each matrix on, with more sweeps where those
did not reach rounding level (rare), the ordering of the singular pairs, the
degenerate cases and the quaternion.
"""

from __future__ import annotations

from math import sqrt

import numpy as np

from .._jit import inline, jit
from . import scalar
from . import vmath as vm
from .vectors import matrix_quaternion, two_vectors

#: Sweeps of the vectorized stage, float64 and float32. Measured on 1e5 fitted, noisy-rotation
#: and random matrices: in float64 the fourth or fifth sweep is the first that rotates nothing
#: (65 % and 34 %; 6 in 1e5 need a sixth), in float32 the third or fourth (17-25 %, 75-82 %;
#: 0.3-1.4 % the fifth): the few left go on in :func:`finish`.
FIXED_SWEEPS = (5, 4)

#: Sweeps :func:`finish` adds at most where the fixed ones did not converge.
MAX_SWEEPS = 30

#: A singular value tied with zero: within this many eps of the largest.
TIE_EPS = 64.0

#: Matrices per block of :func:`lanes` (its scratch: 19 numbers each).
BLOCK = 128


@inline
def orthogonalize(px, py, pz, qx, qy, qz, vpx, vpy, vpz, vqx, vqy, vqz, eps2):
    """One Hestenes rotation making columns ``p`` and ``q`` orthogonal, without a branch.

    The same rotation goes to the columns ``vp``, ``vq`` of ``V``. None is made
    (``t = 0``: an exact no-op) when they are already orthogonal to ``eps``
    relative to their lengths, the test that keeps small singular values
    accurate (Demmel and Veselić 1992); the last item says whether one was.
    ``t = tan θ`` is ``2γ sign(β - α) / (|β - α| + hypot(β - α, 2γ))``, the
    smaller root, with one division fewer than through ``ζ = (β - α) / 2γ``.
    """
    alpha = px * px + py * py + pz * pz
    beta = qx * qx + qy * qy + qz * qz
    gamma = px * qx + py * qy + pz * qz
    rotate = gamma * gamma > eps2 * (alpha * beta)
    one = vm.like(px, 1.0)
    d = beta - alpha
    g2 = gamma + gamma
    t = g2 / (abs(d) + sqrt(d * d + g2 * g2))
    t = -t if d < vm.like(px, 0.0) else t
    t = t if rotate else vm.like(px, 0.0)
    c = one / sqrt(one + t * t)
    s = c * t
    return (
        c * px - s * qx, c * py - s * qy, c * pz - s * qz,
        s * px + c * qx, s * py + c * qy, s * pz + c * qz,
        c * vpx - s * vqx, c * vpy - s * vqy, c * vpz - s * vqz,
        s * vpx + c * vqx, s * vpy + c * vqy, s * vpz + c * vqz,
        rotate,
    )  # fmt: skip


@inline
def sweep(a, b, c, pa, pb, pc, eps2):
    """One cyclic sweep, (a, b), (a, c), (b, c), over columns and ``V``'s (3-tuples)."""
    ax, ay, az, bx, by, bz, a0, a1, a2, b0, b1, b2, r1 = orthogonalize(
        a[0], a[1], a[2], b[0], b[1], b[2], pa[0], pa[1], pa[2], pb[0], pb[1], pb[2], eps2
    )
    ax, ay, az, cx, cy, cz, a0, a1, a2, c0, c1, c2, r2 = orthogonalize(
        ax, ay, az, c[0], c[1], c[2], a0, a1, a2, pc[0], pc[1], pc[2], eps2
    )
    bx, by, bz, cx, cy, cz, b0, b1, b2, c0, c1, c2, r3 = orthogonalize(
        bx, by, bz, cx, cy, cz, b0, b1, b2, c0, c1, c2, eps2
    )
    return (
        (ax, ay, az), (bx, by, bz), (cx, cy, cz), (a0, a1, a2), (b0, b1, b2), (c0, c1, c2),
        r1 | r2 | r3,
    )  # fmt: skip


@inline
def scaled_columns(b00, b01, b02, b10, b11, b12, b20, b21, b22):
    """The columns of ``B`` times an exact power of two that brings its largest entry to [2, 4)."""
    top = max(max(max(abs(b00), abs(b01)), max(abs(b02), abs(b10))), max(abs(b11), abs(b12)))
    g = vm.inv_scale(max(top, max(max(abs(b20), abs(b21)), abs(b22))))
    return (b00 * g, b10 * g, b20 * g), (b01 * g, b11 * g, b21 * g), (b02 * g, b12 * g, b22 * g)


@inline
def lanes(bs, st, n):
    """:data:`FIXED_SWEEPS` sweeps for the matrices ``bs[:, j]`` (rows of B, SoA), ``j < n``.

    Writes the scaled columns (9), ``V``'s columns (9) and whether the last
    sweep still rotated (1 or 0) into ``st[:, j]``. Branch-free: vectorized.
    """
    one = vm.elem(bs, 1.0)
    zero = vm.elem(bs, 0.0)
    eps = vm.by_type(one, 2.0**-52, 2.0**-23)
    eps2 = eps * eps
    fifth = vm.by_type(one, float(FIXED_SWEEPS[0] - 4), float(FIXED_SWEEPS[1] - 4)) > zero
    for j in range(n):
        a, b, c = scaled_columns(bs[0, j], bs[1, j], bs[2, j], bs[3, j], bs[4, j], bs[5, j],
                                 bs[6, j], bs[7, j], bs[8, j])  # fmt: skip
        pa, pb, pc = (one, zero, zero), (zero, one, zero), (zero, zero, one)
        a, b, c, pa, pb, pc, _ = sweep(a, b, c, pa, pb, pc, eps2)
        a, b, c, pa, pb, pc, _ = sweep(a, b, c, pa, pb, pc, eps2)
        a, b, c, pa, pb, pc, _ = sweep(a, b, c, pa, pb, pc, eps2)
        a, b, c, pa, pb, pc, more = sweep(a, b, c, pa, pb, pc, eps2)
        if fifth:  # (a constant in each compiled version: no branch is left)
            a, b, c, pa, pb, pc, more = sweep(a, b, c, pa, pb, pc, eps2)
        st[0, j], st[1, j], st[2, j] = a
        st[3, j], st[4, j], st[5, j] = b
        st[6, j], st[7, j], st[8, j] = c
        st[9, j], st[10, j], st[11, j] = pa
        st[12, j], st[13, j], st[14, j] = pb
        st[15, j], st[16, j], st[17, j] = pc
        st[18, j] = one if more else zero


@jit
def more_sweeps(st, j):
    """Matrix ``j``'s sweeps on from where :func:`lanes` left them, to rounding level (rare)."""
    one = st[0, j] * 0 + 1
    eps = vm.by_type(one, 2.0**-52, 2.0**-23)
    a, b, c = (st[0, j], st[1, j], st[2, j]), (st[3, j], st[4, j], st[5, j]), (st[6, j], st[7, j],
                                                                           st[8, j])  # fmt: skip
    pa, pb = (st[9, j], st[10, j], st[11, j]), (st[12, j], st[13, j], st[14, j])
    pc = (st[15, j], st[16, j], st[17, j])
    for _ in range(MAX_SWEEPS):
        a, b, c, pa, pb, pc, more = sweep(a, b, c, pa, pb, pc, eps * eps)
        if not more:
            break
    st[0, j], st[1, j], st[2, j] = a
    st[3, j], st[4, j], st[5, j] = b
    st[6, j], st[7, j], st[8, j] = c
    st[9, j], st[10, j], st[11, j] = pa
    st[12, j], st[13, j], st[14, j] = pb
    st[15, j], st[16, j], st[17, j] = pc


@inline
def _either(cond, x, y):
    """``x if cond else y`` for 3-tuples, component by component (selects)."""
    return (x[0] if cond else y[0], x[1] if cond else y[1], x[2] if cond else y[2])


@inline
def finish(bs, st, qs, n):
    """Per matrix ``j < n`` after :func:`lanes`: the quaternion and gap into ``qs[:, j]`` (5 rows).

    ``R = u1 v1ᵀ + u2 v2ᵀ + (u1 × u2)(v1 × v2)ᵀ`` from the two largest
    singular pairs, which is ``U diag(1, 1, det(U Vᵀ)) Vᵀ``: a proper rotation
    whatever the sign of ``det B``; as a unit quaternion, ``w >= 0``. The gap
    is ``(σ2 + d σ3) / (σ1 + σ2)`` with ``d = sign(det B)``: the relative gap
    ``(λ1 - λ2) / (λ1 - λ4)`` of Davenport's (Horn's) 4x4 matrix, in [0, 1];
    0 when the rotation is not unique. Where ``σ2`` ties with zero (all vectors
    on one line) the minimal rotation from ``v1`` to ``u1`` is returned
    (:func:`two_vectors`), and the identity for ``B = 0``; a non-finite ``B``
    gives NaN. Matrices whose fixed sweeps did not reach rounding level get
    :func:`more_sweeps` first; the rest is selects: the loop vectorizes.
    """
    zero = vm.elem(bs, 0.0)
    one = vm.elem(bs, 1.0)
    nan = vm.elem(bs, np.nan)
    for j in range(n):
        if st[18, j] != zero:
            more_sweeps(st, j)
    tie = vm.elem(bs, TIE_EPS) * vm.by_type(one, 2.0**-52, 2.0**-23)
    for j in range(n):
        top = max(max(max(abs(bs[0, j]), abs(bs[1, j])), max(abs(bs[2, j]), abs(bs[3, j]))),
                  max(max(abs(bs[4, j]), abs(bs[5, j])), max(abs(bs[6, j]), abs(bs[7, j]))))
        top = max(top, abs(bs[8, j]))
        total = (bs[0, j] + bs[1, j] + bs[2, j] + bs[3, j] + bs[4, j] + bs[5, j] + bs[6, j]
                 + bs[7, j] + bs[8, j])  # (max() drops a NaN; the sum keeps it)
        finite = (top < vm.elem(bs, np.inf)) & (total == total)
        a, b, c = (st[0, j], st[1, j], st[2, j]), (st[3, j], st[4, j], st[5, j]), (
            st[6, j], st[7, j], st[8, j])  # fmt: skip
        pa, pb = (st[9, j], st[10, j], st[11, j]), (st[12, j], st[13, j], st[14, j])
        pc = (st[15, j], st[16, j], st[17, j])
        sa = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        sb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
        sc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        # the singular pairs in decreasing order (a, b, c), by selects
        k = sb > sa
        a, b, pa, pb, sa, sb = (_either(k, b, a), _either(k, a, b), _either(k, pb, pa),
                                _either(k, pa, pb), sb if k else sa, sa if k else sb)  # fmt: skip
        k = sc > sa
        a, c, pa, pc, sa, sc = (_either(k, c, a), _either(k, a, c), _either(k, pc, pa),
                                _either(k, pa, pc), sc if k else sa, sa if k else sc)  # fmt: skip
        k = sc > sb
        b, c, pb, pc, sb, sc = (_either(k, c, b), _either(k, b, c), _either(k, pc, pb),
                                _either(k, pb, pc), sc if k else sb, sb if k else sc)  # fmt: skip
        ra = one / sa  # (one division, three products)
        ux, uy, uz = a[0] * ra, a[1] * ra, a[2] * ra
        rank1 = sb <= tie * sa  # the minimal rotation v1 -> u1
        lw, lx, ly, lz = two_vectors(pa[0], pa[1], pa[2], ux, uy, uz)
        rb = one / sb
        tx, ty, tz = b[0] * rb, b[1] * rb, b[2] * rb
        # u3 = u1 × u2 and v3 = v1 × v2: U and V proper, d = sign(det B) on σ3
        wx, wy, wz = uy * tz - uz * ty, uz * tx - ux * tz, ux * ty - uy * tx
        p0, p1, p2 = pa
        q0, q1, q2 = pb
        r0, r1, r2 = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
        d = one if c[0] * wx + c[1] * wy + c[2] * wz >= zero else -one
        gap = max((sb + d * sc) / (sa + sb), zero)
        w, x, y, z = matrix_quaternion(
            ux * p0 + tx * q0 + wx * r0, ux * p1 + tx * q1 + wx * r1, ux * p2 + tx * q2 + wx * r2,
            uy * p0 + ty * q0 + wy * r0, uy * p1 + ty * q1 + wy * r1, uy * p2 + ty * q2 + wy * r2,
            uz * p0 + tz * q0 + wz * r0, uz * p1 + tz * q1 + wz * r1, uz * p2 + tz * q2 + wz * r2,
        )  # fmt: skip
        f = scalar.canonical_sign(w, x, y, z)
        w, x, y, z = f * w, f * x, f * y, f * z
        w, x, y, z, gap = (lw if rank1 else w, lx if rank1 else x, ly if rank1 else y,
                           lz if rank1 else z, zero if rank1 else gap)  # fmt: skip
        empty = top == zero  # nothing to fit: the identity
        w, x, y, z, gap = (one if empty else w, zero if empty else x, zero if empty else y,
                           zero if empty else z, zero if empty else gap)  # fmt: skip
        qs[0, j] = w if finite else nan
        qs[1, j] = x if finite else nan
        qs[2, j] = y if finite else nan
        qs[3, j] = z if finite else nan
        qs[4, j] = gap if finite else nan
