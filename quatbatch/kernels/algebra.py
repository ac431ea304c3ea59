"""Batch loops for the quaternion algebra: products, norms, inverses, rotation.

Inputs are C-contiguous 2-D arrays ``(rows, 4)`` (or ``(rows, 3)`` vectors); an
operand of a binary kernel may have a single row, which is then reused for
every output row (stride 0), so "one rotation, many vectors" copies nothing.
Kernels that need a non-zero norm return how many row blocks had a zero norm
(non-zero when any row had one); the wrapper finds and names the first one (a
rare path, so it may be slow).

Every kernel is a loop over blocks of :data:`BLOCK` rows around a loop over
the rows of one block (the parallel twin runs it on row blocks in threads:
``_jit.RowBlocks``). The row loop indexes
flat views that start at the block's first row, from 0 with a constant stride,
so LLVM proves every index non-negative (no wrap-around select) and vectorizes
it; a ``prange`` over the rows themselves, or a row loop from a non-zero start,
stayed scalar. Zero norms are or-ed into a bool inside the row loop: an int64
counter there would be the loop's widest type and cap float32 at 4 lanes of
256 bits instead of 8.
"""

from __future__ import annotations

from math import sqrt

from .._jit import inline, row_twins
from . import scalar
from . import vmath as vm

#: Rows per block: large enough that the per-block set-up is nothing.
BLOCK = 4096


@inline
def blocks(n):
    """The number of :data:`BLOCK`-row blocks of ``n`` rows."""
    return (n + BLOCK - 1) // BLOCK


@inline
def part(flat, width, b, n):
    """Block ``b`` (of ``n`` rows) of a flat array of ``width``-element rows.

    A one-row operand (broadcast over the batch) is returned whole.
    """
    if flat.shape[0] == width:
        return flat
    lo = b * BLOCK
    return flat[lo * width : min(lo + BLOCK, n) * width]


@inline
def stride(flat, width):
    """``width`` for a block of several rows, 0 for a one-row (broadcast) operand."""
    return width if flat.shape[0] > width else 0


@inline
def _multiply_rows(p, q, out):
    sp = stride(p, 4)
    sq = stride(q, 4)
    n = out.shape[0] // 4
    if sp == 4 and sq == 4:
        for i in range(n):
            a = 4 * i
            out[a], out[a + 1], out[a + 2], out[a + 3] = scalar.mul(
                p[a], p[a + 1], p[a + 2], p[a + 3], q[a], q[a + 1], q[a + 2], q[a + 3]
            )
    else:  # a broadcast operand: a stride known only at run time (scalar code)
        for i in range(n):
            a = i * sp
            b = i * sq
            out[4 * i], out[4 * i + 1], out[4 * i + 2], out[4 * i + 3] = scalar.mul(
                p[a], p[a + 1], p[a + 2], p[a + 3], q[b], q[b + 1], q[b + 2], q[b + 3]
            )


@row_twins(scale=16)
def multiply(p, q, out):
    n = out.shape[0]
    pf, qf, of = p.reshape(-1), q.reshape(-1), out.reshape(-1)
    for b in range(blocks(n)):
        _multiply_rows(part(pf, 4, b, n), part(qf, 4, b, n), part(of, 4, b, n))


@inline
def _rotate_rows(q, v, out):
    sq = stride(q, 4)
    sv = stride(v, 3)
    n = out.shape[0] // 3
    zero = vm.elem(q, 0.0)
    zeros = False
    if sq == 4 and sv == 3:
        for i in range(n):
            a = 4 * i
            b = 3 * i
            w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
            zeros |= scalar.norm2(w, x, y, z) == zero
            out[b], out[b + 1], out[b + 2] = scalar.rotate(w, x, y, z, v[b], v[b + 1], v[b + 2])
    else:
        for i in range(n):
            a = i * sq
            b = i * sv
            w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
            zeros |= scalar.norm2(w, x, y, z) == zero
            out[3 * i], out[3 * i + 1], out[3 * i + 2] = scalar.rotate(
                w, x, y, z, v[b], v[b + 1], v[b + 2]
            )
    return zeros


@row_twins(scale=16)
def rotate(q, v, out):
    n = out.shape[0]
    qf, vf, of = q.reshape(-1), v.reshape(-1), out.reshape(-1)
    zeros = 0
    for b in range(blocks(n)):
        zeros += _rotate_rows(part(qf, 4, b, n), part(vf, 3, b, n), part(of, 3, b, n))
    return zeros


@inline
def _norm_rows(q, out):
    for i in range(out.shape[0]):
        a = 4 * i
        out[i] = sqrt(scalar.norm2(q[a], q[a + 1], q[a + 2], q[a + 3]))


@row_twins(scale=32)
def norm(q, out):
    n = out.shape[0]
    qf = q.reshape(-1)
    for b in range(blocks(n)):
        _norm_rows(part(qf, 4, b, n), part(out, 1, b, n))


@inline
def _conjugate_rows(q, out):
    for i in range(out.shape[0] // 4):
        a = 4 * i
        out[a], out[a + 1], out[a + 2], out[a + 3] = q[a], -q[a + 1], -q[a + 2], -q[a + 3]


@row_twins(scale=32)
def conjugate(q, out):
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    for b in range(blocks(n)):
        _conjugate_rows(part(qf, 4, b, n), part(of, 4, b, n))


@inline
def _normalize_rows(q, out):
    zero = vm.elem(q, 0.0)
    zeros = False
    for i in range(out.shape[0] // 4):
        a = 4 * i
        w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
        zeros |= scalar.norm2(w, x, y, z) == zero
        out[a], out[a + 1], out[a + 2], out[a + 3] = scalar.unit(w, x, y, z)
    return zeros


@row_twins(scale=16)
def normalize(q, out):
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    zeros = 0
    for b in range(blocks(n)):
        zeros += _normalize_rows(part(qf, 4, b, n), part(of, 4, b, n))
    return zeros


@inline
def _inverse_rows(q, out):
    zero = vm.elem(q, 0.0)
    zeros = False
    for i in range(out.shape[0] // 4):
        a = 4 * i
        w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
        n2 = scalar.norm2(w, x, y, z)
        zeros |= n2 == zero
        out[a], out[a + 1], out[a + 2], out[a + 3] = w / n2, -x / n2, -y / n2, -z / n2
    return zeros


@row_twins(scale=16)
def inverse(q, out):
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    zeros = 0
    for b in range(blocks(n)):
        zeros += _inverse_rows(part(qf, 4, b, n), part(of, 4, b, n))
    return zeros


@inline
def _canonicalize_rows(q, out):
    zero = vm.elem(q, 0.0)
    for i in range(out.shape[0] // 4):
        a = 4 * i
        w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
        flip = scalar.canonical_sign(w, x, y, z) < zero
        # 0 - a, not -a: no negative zeros in the representative
        out[a] = (zero - w) if flip else w
        out[a + 1] = (zero - x) if flip else x
        out[a + 2] = (zero - y) if flip else y
        out[a + 3] = (zero - z) if flip else z


@row_twins(scale=32)
def canonicalize(q, out):
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    for b in range(blocks(n)):
        _canonicalize_rows(part(qf, 4, b, n), part(of, 4, b, n))
