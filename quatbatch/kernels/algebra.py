"""Batch loops for the quaternion algebra: products, norms, inverses, rotation.

Inputs are C-contiguous 2-D arrays ``(rows, 4)`` (or ``(rows, 3)`` vectors); an
operand of a binary kernel may have a single row, which is then reused for
every output row (stride 0), so "one rotation, many vectors" copies nothing.
Kernels that need a non-zero norm return how many rows had a zero norm; the
wrapper finds and names the first one (a rare path, so it may be slow).
"""

from __future__ import annotations

from math import sqrt

from numba import prange

from .._jit import twins
from . import scalar


@twins
def multiply(p, q, out):
    sp = 1 if p.shape[0] > 1 else 0
    sq = 1 if q.shape[0] > 1 else 0
    for i in prange(out.shape[0]):
        a = i * sp
        b = i * sq
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = scalar.mul(
            p[a, 0], p[a, 1], p[a, 2], p[a, 3], q[b, 0], q[b, 1], q[b, 2], q[b, 3]
        )


@twins
def rotate(q, v, out):
    sq = 1 if q.shape[0] > 1 else 0
    sv = 1 if v.shape[0] > 1 else 0
    zeros = 0
    for i in prange(out.shape[0]):
        a = i * sq
        b = i * sv
        if scalar.norm2(q[a, 0], q[a, 1], q[a, 2], q[a, 3]) == 0.0:
            zeros += 1
        out[i, 0], out[i, 1], out[i, 2] = scalar.rotate(
            q[a, 0], q[a, 1], q[a, 2], q[a, 3], v[b, 0], v[b, 1], v[b, 2]
        )
    return zeros


@twins
def norm(q, out):
    for i in prange(q.shape[0]):
        out[i] = sqrt(scalar.norm2(q[i, 0], q[i, 1], q[i, 2], q[i, 3]))


@twins
def conjugate(q, out):
    for i in prange(q.shape[0]):
        out[i, 0] = q[i, 0]
        out[i, 1] = -q[i, 1]
        out[i, 2] = -q[i, 2]
        out[i, 3] = -q[i, 3]


@twins
def normalize(q, out):
    zeros = 0
    for i in prange(q.shape[0]):
        if scalar.norm2(q[i, 0], q[i, 1], q[i, 2], q[i, 3]) == 0.0:
            zeros += 1
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = scalar.unit(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
    return zeros


@twins
def inverse(q, out):
    zeros = 0
    for i in prange(q.shape[0]):
        n2 = scalar.norm2(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        if n2 == 0.0:
            zeros += 1
        out[i, 0] = q[i, 0] / n2
        out[i, 1] = -q[i, 1] / n2
        out[i, 2] = -q[i, 2] / n2
        out[i, 3] = -q[i, 3] / n2
    return zeros


@twins
def canonicalize(q, out):
    for i in prange(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        if (
            scalar.canonical_sign(w, x, y, z) < 0.0
        ):  # 0 - a, not -a: no negative zeros in the representative
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = 0.0 - w, 0.0 - x, 0.0 - y, 0.0 - z
        else:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = w, x, y, z
