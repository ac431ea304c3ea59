"""Batch loops for the conversions: matrices, axis-angle and rotation vectors.

Inputs are C-contiguous arrays with one row per rotation: quaternions
``(rows, 4)``, matrices ``(rows, 3, 3)``, vectors ``(rows, 3)``, angles
``(rows,)``. In ``from_axis_angle`` either operand may have a single row, which
is then reused for every output row (stride 0). Kernels that meet rows with no
answer (zero quaternions, matrices with determinant <= 0) return how many there
were (or, in the vectorized kernels, a non-zero count of blocks that had any:
see kernels/algebra.py); the wrapper finds and names the first one.

In a vectorized loop every flag is or-ed into a bool: an int64 counter would be
the loop's widest type and hold float32 to 4 lanes (xmm) instead of 8 (ymm).
"""

from __future__ import annotations

from math import cos, sin, sqrt

from .._jit import inline, jit, row_twins
from . import scalar
from . import vmath as vm
from .algebra import blocks, part


@inline
def _to_matrix_rows(q, out):
    zero = vm.elem(q, 0.0)
    zeros = False
    for i in range(out.shape[0] // 9):
        a = 4 * i
        b = 9 * i
        w, x, y, z = q[a], q[a + 1], q[a + 2], q[a + 3]
        zeros |= scalar.norm2(w, x, y, z) == zero
        (
            out[b], out[b + 1], out[b + 2],
            out[b + 3], out[b + 4], out[b + 5],
            out[b + 6], out[b + 7], out[b + 8],
        ) = scalar.to_matrix(w, x, y, z)  # fmt: skip
    return zeros


@row_twins(scale=16)
def to_matrix(q, out):
    """Row blocks around a vectorized row loop, as in kernels/algebra.py.

    The arithmetic is packed; the nine stores per row are not (an interleaved
    store group of 9 is beyond LLVM's largest, 8): element-wise extracts.
    """
    n = out.shape[0]
    qf, of = q.reshape(-1), out.reshape(-1)
    zeros = 0
    for b in range(blocks(n)):
        zeros += _to_matrix_rows(part(qf, 4, b, n), part(of, 9, b, n))
    return zeros


@row_twins(scale=4)
def from_matrix(m, out):
    """Quaternion of each matrix after dividing it by its RMS column length.

    ``|m|_F / sqrt(3)`` is exactly ``s`` for a uniformly scaled rotation ``s R``,
    so that gives the quaternion of ``R`` (``scalar.from_matrix`` assumes the
    "1" of a unit-scale matrix); for a rotation it changes nothing beyond one
    rounding. It agrees with ``cbrt(det)`` to first order for perturbed
    matrices, at a sqrt instead of a pow. Rows with ``det <= 0`` are counted
    (NaN rows are not: they give NaN).
    """
    bad = 0
    for i in range(m.shape[0]):
        m00, m01, m02 = m[i, 0, 0], m[i, 0, 1], m[i, 0, 2]
        m10, m11, m12 = m[i, 1, 0], m[i, 1, 1], m[i, 1, 2]
        m20, m21, m22 = m[i, 2, 0], m[i, 2, 1], m[i, 2, 2]
        det = scalar.det3(m00, m01, m02, m10, m11, m12, m20, m21, m22)
        if det <= 0.0:
            bad += 1
        f2 = (
            m00 * m00 + m01 * m01 + m02 * m02
            + m10 * m10 + m11 * m11 + m12 * m12
            + m20 * m20 + m21 * m21 + m22 * m22
        )  # fmt: skip
        c = sqrt(3.0 / f2)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = scalar.from_matrix(
            c * m00, c * m01, c * m02, c * m10, c * m11, c * m12, c * m20, c * m21, c * m22
        )
    return bad


@jit
def first_nonpositive_det(m):
    """Index of the first row of ``m`` (rows, 3, 3) whose determinant is <= 0, else -1."""
    for i in range(m.shape[0]):
        det = scalar.det3(
            m[i, 0, 0], m[i, 0, 1], m[i, 0, 2],
            m[i, 1, 0], m[i, 1, 1], m[i, 1, 2],
            m[i, 2, 0], m[i, 2, 1], m[i, 2, 2],
        )  # fmt: skip
        if det <= 0.0:
            return i
    return -1


@row_twins(scale=4)
def to_axis_angle(q, axis, angle):
    zeros = 0
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        s, half = scalar.half_angle(w, x, y, z)
        if s == 0.0:
            # No rotation (or a zero quaternion, reported): any axis, angle 0.
            # ``0 |w|`` is +0, or NaN when w is NaN, so a NaN row stays NaN.
            if w == 0.0:
                zeros += 1
            nan = 0.0 * abs(w)
            axis[i, 0], axis[i, 1], axis[i, 2] = 1.0 + nan, nan, nan
            angle[i] = nan
        else:
            # the canonical sign of q: angle in [0, pi], one axis for a half turn
            # x / s, not x * (1 / s): 1 / s overflows for a subnormal |v| (2e-311)
            # (scaled first: x / s loses bits when |v| is subnormal, 5e-320)
            f = scalar.canonical_sign(w, x, y, z)
            ux, uy, uz, _ = scalar.unit_vector(x, y, z)
            axis[i, 0], axis[i, 1], axis[i, 2] = f * ux, f * uy, f * uz
            angle[i] = 2.0 * half
    return zeros


@row_twins(scale=4)
def from_axis_angle(axis, angle, out):
    sa = 1 if axis.shape[0] > 1 else 0
    st = 1 if angle.shape[0] > 1 else 0
    for i in range(out.shape[0]):
        a = i * sa
        ax, ay, az = axis[a, 0], axis[a, 1], axis[a, 2]
        h = 0.5 * angle[i * st]
        # scaled: an axis whose squares underflow (1e-200) or overflow (1e200) is still an axis
        ux, uy, uz, n = scalar.unit_vector(ax, ay, az)
        if n == 0.0:  # a zero axis is no rotation
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = 1.0, 0.0, 0.0, 0.0
        else:
            f = sin(h)
            # ``+ 0 n`` makes w NaN too for a NaN (or infinite) axis: the whole row is NaN.
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = cos(h) + 0.0 * n, f * ux, f * uy, f * uz


@row_twins
def to_rotvec(q, scale, out):
    n = q.shape[0]
    qf = q.reshape(-1)
    of = out.reshape(-1)
    f = vm.elem(q, scale)
    zero = vm.elem(q, 0.0)
    zeros = False  # a bool, not an int64 count: see the module docstring
    for i in range(n):
        w, x, y, z = qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3]
        zeros |= scalar.norm2(w, x, y, z) == zero
        rx, ry, rz = scalar.to_rotvec(w, x, y, z)
        nan = zero * abs(w)  # +0, or NaN for a NaN w (to_rotvec gives 0 when x = y = z = 0)
        of[3 * i], of[3 * i + 1], of[3 * i + 2] = f * rx + nan, f * ry + nan, f * rz + nan
    return zeros


#: The rare libm pass's row function, in :func:`from_rotvec_libm`: compiled once as a
#: call, only by a call with a half angle beyond the fast range.
_from_rotvec_libm = jit(scalar.from_rotvec.py_func)


@row_twins
def from_rotvec(r, scale, out):
    """Quaternions of rotation vectors into ``out``. Returns whether a half angle is beyond
    ``vmath.FAST_MAX``: those rows must then be redone by :func:`from_rotvec_libm` (rare)."""
    n = r.shape[0]
    rf = r.reshape(-1)
    of = out.reshape(-1)
    f = vm.elem(r, scale)
    big = False
    for i in range(n):
        rx, ry, rz = f * rf[3 * i], f * rf[3 * i + 1], f * rf[3 * i + 2]
        of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = scalar.from_rotvec(rx, ry, rz)
        big |= scalar.rotvec_needs_libm(rx, ry, rz)
    return big


@row_twins
def from_rotvec_libm(r, scale, out):
    """The rows of :func:`from_rotvec` with a half angle beyond the fast range, with libm."""
    rf = r.reshape(-1)
    of = out.reshape(-1)
    f = vm.elem(r, scale)
    for i in range(r.shape[0]):
        rx, ry, rz = f * rf[3 * i], f * rf[3 * i + 1], f * rf[3 * i + 2]
        if scalar.rotvec_needs_libm(rx, ry, rz):
            of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = _from_rotvec_libm(
                rx, ry, rz, True
            )
