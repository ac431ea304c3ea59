"""Batch loops for sequences along an axis: cumprod, unflip, mean.

The kernels take the quaternions as a C-contiguous ``(A, K, B, 4)`` view:
``K`` is the axis being scanned or reduced, ``A`` and ``B`` are the leading
axes before and after it, so any axis of a C-contiguous array is reached
without a copy. They run serially along ``K`` over the independent columns
``lo .. hi`` of the ``A * B`` (their last two arguments: the parallel twin gives
each thread a range of them, ``_jit.RowBlocks``). They flag what the wrapper must report and never
raise.
"""

from __future__ import annotations

from math import sqrt

import numpy as np

from .._jit import row_twins
from . import scalar


@row_twins(tasks=True, scale=8)
def cumprod(q, out, lo, hi):
    """Running Hamilton product along axis 1 of ``(A, K, B, 4)``, accumulated in float64.

    Columns ``lo .. hi`` of the ``A * B``.
    """
    nk, nb = q.shape[1], q.shape[2]
    for j in range(lo, hi):
        a = j // nb
        b = j % nb
        if nk == 0:
            continue
        w = np.float64(q[a, 0, b, 0])
        x = np.float64(q[a, 0, b, 1])
        y = np.float64(q[a, 0, b, 2])
        z = np.float64(q[a, 0, b, 3])
        out[a, 0, b, 0], out[a, 0, b, 1], out[a, 0, b, 2], out[a, 0, b, 3] = w, x, y, z
        for k in range(1, nk):
            w, x, y, z = scalar.mul(
                w, x, y, z,
                np.float64(q[a, k, b, 0]), np.float64(q[a, k, b, 1]),
                np.float64(q[a, k, b, 2]), np.float64(q[a, k, b, 3]),
            )  # fmt: skip
            out[a, k, b, 0], out[a, k, b, 1], out[a, k, b, 2], out[a, k, b, 3] = w, x, y, z


@row_twins(tasks=True, scale=8)
def unflip(q, out, lo, hi):
    """Sign continuity along axis 1 of ``(A, K, B, 4)``.

    The reference is the last row that was neither NaN nor zero (a NaN or zero
    row is copied and does not break the chain); before it exists rows are kept.
    Columns ``lo .. hi`` of the ``A * B``.
    """
    nk, nb = q.shape[1], q.shape[2]
    for j in range(lo, hi):
        a = j // nb
        b = j % nb
        have = False
        rw = 0.0
        rx = 0.0
        ry = 0.0
        rz = 0.0
        for k in range(nk):
            w, x, y, z = q[a, k, b, 0], q[a, k, b, 1], q[a, k, b, 2], q[a, k, b, 3]
            if have and w * rw + x * rx + y * ry + z * rz < 0.0:
                w, x, y, z = 0.0 - w, 0.0 - x, 0.0 - y, 0.0 - z  # no negative zeros
            out[a, k, b, 0], out[a, k, b, 1], out[a, k, b, 2], out[a, k, b, 3] = w, x, y, z
            n2 = scalar.norm2(w, x, y, z)
            if n2 != 0.0 and n2 == n2:
                have = True
                rw, rx, ry, rz = w, x, y, z


@row_twins(tasks=True, scale=4)
def mean(q, weights, chunks, mats, wsum, lo, hi):
    """Partial sums of ``w q^ q^T`` (q^ = q / |q|) along axis 1 of ``(A, K, B, 4)``.

    Task ``i`` (``lo <= i < hi``) of ``A * B * chunks`` accumulates column ``i // chunks`` over its
    ``i % chunks``-th slice of ``K`` into ``mats[i]`` (4x4, float64) and its
    weights into ``wsum[i]``; the wrapper adds the slices. ``weights`` is either
    ``(A, K, B)`` or ``(1, 1, 1)`` (one weight for all). Returns the number of
    zero-norm quaternions.
    """
    nk, nb = q.shape[1], q.shape[2]
    one = weights.shape[0] == 1 and weights.shape[1] == 1 and weights.shape[2] == 1
    zeros = 0
    for i in range(lo, hi):
        g = i // chunks
        c = i % chunks
        a = g // nb
        b = g % nb
        k0 = c * nk // chunks
        k1 = (c + 1) * nk // chunks
        m00 = m01 = m02 = m03 = m11 = m12 = m13 = m22 = m23 = m33 = 0.0
        sw = 0.0
        for k in range(k0, k1):
            w = np.float64(q[a, k, b, 0])
            x = np.float64(q[a, k, b, 1])
            y = np.float64(q[a, k, b, 2])
            z = np.float64(q[a, k, b, 3])
            n2 = scalar.norm2(w, x, y, z)
            if n2 == 0.0:
                zeros += 1
            r = 1.0 / sqrt(n2)
            w *= r
            x *= r
            y *= r
            z *= r
            wt = np.float64(weights[0, 0, 0]) if one else np.float64(weights[a, k, b])
            sw += wt
            ww = wt * w
            wx = wt * x
            wy = wt * y
            m00 += ww * w
            m01 += ww * x
            m02 += ww * y
            m03 += ww * z
            m11 += wx * x
            m12 += wx * y
            m13 += wx * z
            m22 += wy * y
            m23 += wy * z
            m33 += wt * z * z
        mats[i, 0, 0] = m00
        mats[i, 0, 1] = mats[i, 1, 0] = m01
        mats[i, 0, 2] = mats[i, 2, 0] = m02
        mats[i, 0, 3] = mats[i, 3, 0] = m03
        mats[i, 1, 1] = m11
        mats[i, 1, 2] = mats[i, 2, 1] = m12
        mats[i, 1, 3] = mats[i, 3, 1] = m13
        mats[i, 2, 2] = m22
        mats[i, 2, 3] = mats[i, 3, 2] = m23
        mats[i, 3, 3] = m33
        wsum[i] = sw
    return zeros
