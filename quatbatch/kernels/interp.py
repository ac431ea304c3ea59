"""Batch loops for interpolation: slerp, nlerp, power, angle_between.

Row kernels take 2-D ``(rows, 4)`` operands (and 1-D ``(rows,)`` parameters);
an operand with a single row is reused for every output row (stride 0), as in
kernels/algebra.py.

Kernels flag what the wrapper must report (zero norms, zero blends) and return
the flags (row kernels: a bool or a sum of per-block bools, non-zero when any
row had one); they never raise. A flag in a row loop is or-ed into a bool: an
int64 counter would be the loop's widest type and hold float32 to 4 lanes of
256 bits instead of 8.
"""

from __future__ import annotations

from .._jit import inline, jit, row_twins
from . import scalar
from . import vmath as vm

# Each row kernel below is one inlined row function (scalars in, scalars out:
# an array argument would bring reference counting into the loop) and two loops
# over it: one where every operand has a row per output row (a constant stride
# of 4, which LLVM vectorizes as interleaved loads) and one for broadcast
# operands (a stride of 0 or 4 known only at run time: scalar code).


@inline
def _slerp_row(aw, ax, ay, az, bw, bx, by, bz, ti, shortest, libm=False):
    zero = vm.like(aw, 0.0)
    z0 = scalar.norm2(aw, ax, ay, az) == zero
    z1 = scalar.norm2(bw, bx, by, bz) == zero
    aw, ax, ay, az, bw, bx, by, bz, th, sn = scalar.slerp_setup(
        aw, ax, ay, az, bw, bx, by, bz, shortest
    )
    w, x, y, z = scalar.slerp_eval(aw, ax, ay, az, bw, bx, by, bz, th, sn, ti, libm)
    return w, x, y, z, z0, z1, scalar.slerp_needs_libm(th, ti)


#: The row function as one compiled call, for :func:`slerp_rows` (scalar code anyway;
#: ``libm`` a run-time flag): the rows with a broadcast endpoint and the rare libm pass,
#: compiled only by a call that needs them (seconds of cold compilation otherwise).
_slerp_row_call = jit(_slerp_row.py_func)


@row_twins
def slerp(q0, q1, t, t0, shortest, out):
    """Slerp rows into ``out`` when ``q0`` and ``q1`` have a row per output row.

    Returns ``(z0, z1, big)``: whether ``q0``, ``q1`` had a zero row, and whether
    a row has ``|t th|`` beyond ``vmath.FAST_MAX``: those rows must then be
    redone by :func:`slerp_rows` (``redo=True``) with libm. ``t`` has a value
    per row, or one for every row, or none: then every row takes the scalar
    ``t0`` (a Python float from the small-call path, rounded here to the dtype
    as the general path rounds it), so a scalar ``t`` needs neither an array
    nor a compiled signature of its own.
    """
    n = out.shape[0]
    f0 = q0.reshape(-1)
    f1 = q1.reshape(-1)
    of = out.reshape(-1)
    full_t = t.shape[0] > 1
    tc = t[0] if t.shape[0] == 1 else vm.elem(out, t0)  # every row's t, when not full_t
    z0 = False
    z1 = False
    big = False
    for i in range(n):
        a = 4 * i
        w, x, y, z, c0, c1, c2 = _slerp_row(
            f0[a], f0[a + 1], f0[a + 2], f0[a + 3],
            f1[a], f1[a + 1], f1[a + 2], f1[a + 3], t[i] if full_t else tc, shortest,
        )  # fmt: skip
        of[a], of[a + 1], of[a + 2], of[a + 3] = w, x, y, z
        z0 |= c0
        z1 |= c1
        big |= c2
    return z0, z1, big


@row_twins(count=5)  # the rows of `out`
def slerp_rows(q0, q1, t, t0, shortest, out, redo):
    """:func:`slerp` for endpoints of one row reused for every row (strides known at run time).

    With ``redo`` only the rows beyond the fast range are computed, with libm
    (after :func:`slerp` reported some); without it every row is, and then
    those rows again. Returns ``(z0, z1)`` as :func:`slerp` does.
    """
    n = out.shape[0]
    f0 = q0.reshape(-1)
    f1 = q1.reshape(-1)
    of = out.reshape(-1)
    s0 = 4 if q0.shape[0] > 1 else 0
    s1 = 4 if q1.shape[0] > 1 else 0
    full_t = t.shape[0] > 1
    tc = t[0] if t.shape[0] == 1 else vm.elem(out, t0)
    z0 = False
    z1 = False
    big = redo
    libm = n < 0  # False, but not a literal: one compiled _slerp_row_call for both loops
    if not redo:
        for i in range(n):
            a = i * s0
            b = i * s1
            w, x, y, z, c0, c1, c2 = _slerp_row_call(
                f0[a], f0[a + 1], f0[a + 2], f0[a + 3],
                f1[b], f1[b + 1], f1[b + 2], f1[b + 3], t[i] if full_t else tc, shortest, libm,
            )  # fmt: skip
            of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = w, x, y, z
            z0 |= c0
            z1 |= c1
            big |= c2
    if big:
        for i in range(n):
            a = i * s0
            b = i * s1
            w, x, y, z, c0, c1, c2 = _slerp_row_call(
                f0[a], f0[a + 1], f0[a + 2], f0[a + 3],
                f1[b], f1[b + 1], f1[b + 2], f1[b + 3], t[i] if full_t else tc, shortest,
                not libm,
            )  # fmt: skip
            if c2:
                of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = w, x, y, z
    return z0, z1


@inline
def _nlerp_row(aw, ax, ay, az, bw, bx, by, bz, ti, shortest):
    zero = vm.like(aw, 0.0)
    n0 = scalar.norm2(aw, ax, ay, az)
    n1 = scalar.norm2(bw, bx, by, bz)
    w, x, y, z = scalar.nlerp(aw, ax, ay, az, bw, bx, by, bz, ti, shortest)
    # NaN from finite, non-zero input can only be a zero blend (x - x == 0 tests finiteness).
    blend = (
        (w != w) & (n0 != zero) & (n1 != zero) & (n0 - n0 == zero) & (n1 - n1 == zero)
        & (ti - ti == zero)
    )  # fmt: skip
    return w, x, y, z, n0 == zero, n1 == zero, blend


@row_twins
def nlerp(q0, q1, t, shortest, out):
    """Returns (zero-norm q0 rows, zero-norm q1 rows, zero blends of finite input)."""
    n = out.shape[0]
    f0 = q0.reshape(-1)
    f1 = q1.reshape(-1)
    of = out.reshape(-1)
    s0 = 4 if q0.shape[0] > 1 else 0
    s1 = 4 if q1.shape[0] > 1 else 0
    st = 1 if t.shape[0] > 1 else 0
    z0 = False
    z1 = False
    blends = False
    if s0 == 4 and s1 == 4 and st == 1:
        for i in range(n):
            a = 4 * i
            w, x, y, z, c0, c1, c2 = _nlerp_row(
                f0[a], f0[a + 1], f0[a + 2], f0[a + 3],
                f1[a], f1[a + 1], f1[a + 2], f1[a + 3], t[i], shortest,
            )  # fmt: skip
            of[a], of[a + 1], of[a + 2], of[a + 3] = w, x, y, z
            z0 |= c0
            z1 |= c1
            blends |= c2
    else:
        for i in range(n):
            a = i * s0
            b = i * s1
            w, x, y, z, c0, c1, c2 = _nlerp_row(
                f0[a], f0[a + 1], f0[a + 2], f0[a + 3],
                f1[b], f1[b + 1], f1[b + 2], f1[b + 3], t[i * st], shortest,
            )  # fmt: skip
            of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = w, x, y, z
            z0 |= c0
            z1 |= c1
            blends |= c2
    return z0, z1, blends


@inline
def _power_row(w, x, y, z, ti, libm=False):
    zero = scalar.norm2(w, x, y, z) == vm.like(w, 0.0)
    big = vm.needs_libm(ti * scalar.half_angle(w, x, y, z)[1])
    pw, px, py, pz = scalar.power(w, x, y, z, ti, libm)
    return pw, px, py, pz, zero, big


#: The row function as one compiled call, for :func:`power_rows` (a quaternion reused
#: for every row, and the rare libm pass), compiled only by a call that needs it.
_power_row_call = jit(_power_row.py_func)


@row_twins
def power(q, t, out):
    """``q**t`` rows into ``out`` when ``q`` has a row per output row.

    ``t`` has a value per row or one for every row. Returns ``(zeros, big)``:
    whether ``q`` had a zero row, and whether a row has ``|t half|`` beyond
    ``vmath.FAST_MAX``: those rows must then be redone by :func:`power_rows`
    (``redo=True``) with libm.
    """
    n = out.shape[0]
    qf = q.reshape(-1)
    of = out.reshape(-1)
    full_t = t.shape[0] > 1
    tc = t[0] if t.shape[0] == 1 else vm.elem(out, 0.0)  # every row's t, when not full_t
    zeros = False
    big = False
    for i in range(n):
        a = 4 * i
        w, x, y, z, c0, c1 = _power_row(
            qf[a], qf[a + 1], qf[a + 2], qf[a + 3], t[i] if full_t else tc
        )
        of[a], of[a + 1], of[a + 2], of[a + 3] = w, x, y, z
        zeros |= c0
        big |= c1
    return zeros, big


@row_twins(count=2)  # the rows of `out`
def power_rows(q, t, out, redo):
    """:func:`power` for a quaternion of one row reused for every row (strides at run time).

    With ``redo`` only the rows beyond the fast range are computed, with libm
    (after :func:`power` reported some); without it every row is, and then
    those rows again. Returns whether ``q`` had a zero row.
    """
    n = out.shape[0]
    qf = q.reshape(-1)
    of = out.reshape(-1)
    sq = 4 if q.shape[0] > 1 else 0
    st = 1 if t.shape[0] > 1 else 0
    zeros = False
    big = redo
    libm = n < 0  # False, but not a literal: one compiled _power_row_call for both loops
    if not redo:
        for i in range(n):
            a = i * sq
            w, x, y, z, c0, c1 = _power_row_call(
                qf[a], qf[a + 1], qf[a + 2], qf[a + 3], t[i * st], libm
            )
            of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = w, x, y, z
            zeros |= c0
            big |= c1
    if big:
        for i in range(n):
            a = i * sq
            w, x, y, z, c0, c1 = _power_row_call(
                qf[a], qf[a + 1], qf[a + 2], qf[a + 3], t[i * st], not libm
            )
            if c1:
                of[4 * i], of[4 * i + 1], of[4 * i + 2], of[4 * i + 3] = w, x, y, z
    return zeros


@inline
def _angle_row(pw, px, py, pz, qw, qx, qy, qz):
    zero = vm.like(pw, 0.0)
    w, x, y, z = scalar.mul(pw, -px, -py, -pz, qw, qx, qy, qz)
    angle = vm.like(pw, 2.0) * scalar.half_angle(w, x, y, z)[1]
    return angle, scalar.norm2(pw, px, py, pz) == zero, scalar.norm2(qw, qx, qy, qz) == zero


@row_twins
def angle_between(p, q, out):
    n = out.shape[0]
    pf = p.reshape(-1)
    qf = q.reshape(-1)
    sp = 4 if p.shape[0] > 1 else 0
    sq = 4 if q.shape[0] > 1 else 0
    zp = False
    zq = False
    if sp == 4 and sq == 4:
        for i in range(n):
            a = 4 * i
            out[i], c0, c1 = _angle_row(
                pf[a], pf[a + 1], pf[a + 2], pf[a + 3], qf[a], qf[a + 1], qf[a + 2], qf[a + 3]
            )
            zp |= c0
            zq |= c1
    else:
        for i in range(n):
            a = i * sp
            b = i * sq
            out[i], c0, c1 = _angle_row(
                pf[a], pf[a + 1], pf[a + 2], pf[a + 3], qf[b], qf[b + 1], qf[b + 2], qf[b + 3]
            )
            zp |= c0
            zq |= c1
    return zp, zq
