"""Batch loops for motion: the Euler filter, forward kinematics, angular velocity.

Every kernel is a scan (along frames, or down a joint tree) inside a loop over
independent rows: tracks for the Euler filter and for integration, frames for
forward kinematics, output samples for angular velocity. Forward kinematics has
two kernels: :func:`forward_kinematics` on quaternions and offsets (the public
function's) and :func:`world_transforms` on 3x4 affines with scale, in float64
(the shell error's; why not one, see its docstring). The parallel twins
run the serial kernel in threads (``_jit.RowBlocks``): on blocks of frames for
forward kinematics, on ranges ``lo .. hi`` of the independent rows (the
kernels' last two arguments) for the others. The per-row
quaternion algebra is ``scalar.mul``, ``scalar.rotate``, ``scalar.to_rotvec`` and
``scalar.from_rotvec``; what is specific to this module is the nearest-angle
helper of the Euler filter. Kernels that meet zero-norm quaternions return how
many; the wrapper names the first one.
"""

from __future__ import annotations

import numpy as np

from .._jit import jit, row_twins
from . import scalar


@jit
def _nearest(x, ref, full):
    """``x + n * full`` for the integer ``n`` that brings it closest to ``ref``."""
    return x + full * np.floor((ref - x) / full + 0.5)


@row_twins(tasks=True, scale=2)
def unwrap_euler(a, full, half, symmetric, out, lo, hi):
    """Euler filter along axis 1 of ``a`` (shape ``(before, frames, after, 3)``).

    ``full`` is a turn (2 pi or 360) and ``half`` half of it, in the dtype of
    the angles, so that in degrees every shift is an exact multiple of 360.
    Frames with a non-finite angle are copied and skipped: the next frame is
    filtered against the last finite one.
    """
    nk = a.shape[1]
    na = a.shape[2]
    for r in range(lo, hi):  # of before * after
        i = r // na
        j = r - i * na
        have = False
        p0 = p1 = p2 = 0.0
        for k in range(nk):
            x0 = a[i, k, j, 0]
            x1 = a[i, k, j, 1]
            x2 = a[i, k, j, 2]
            if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2)):
                out[i, k, j, 0] = x0
                out[i, k, j, 1] = x1
                out[i, k, j, 2] = x2
                continue
            if have:
                # The triple itself, and the other solution of the sequence.
                u0 = _nearest(x0, p0, full)
                u1 = _nearest(x1, p1, full)
                u2 = _nearest(x2, p2, full)
                v0 = _nearest(x0 + half, p0, full)
                v1 = _nearest(-x1 if symmetric else half - x1, p1, full)
                v2 = _nearest(x2 + half, p2, full)
                du = abs(u0 - p0) + abs(u1 - p1) + abs(u2 - p2)
                dv = abs(v0 - p0) + abs(v1 - p1) + abs(v2 - p2)
                if dv < du:
                    x0, x1, x2 = v0, v1, v2
                else:
                    x0, x1, x2 = u0, u1, u2
            out[i, k, j, 0] = x0
            out[i, k, j, 1] = x1
            out[i, k, j, 2] = x2
            p0, p1, p2 = out[i, k, j, 0], out[i, k, j, 1], out[i, k, j, 2]
            have = True


@row_twins(split=(0, 3, 4, 5, 6), count=5)  # frames: rot, off, root and both outputs
def forward_kinematics(rot, order, parents, off, root, out_rot, out_pos):
    """Global rotations (and positions when ``out_pos`` has rows) of each frame.

    ``rot`` ``(F or 1, J, 4)``; ``order`` a topological order of the joints
    (parents first); ``off`` ``(F or 1, J, 3)``; ``root`` ``(F or 1, 3)``. A
    1-row operand is reused for every frame. Returns the number of zero-norm
    local rotations met.
    """
    nf = out_rot.shape[0]
    nj = out_rot.shape[1]
    with_pos = out_pos.shape[0] > 0
    sr = 1 if rot.shape[0] > 1 else 0
    so = 1 if off.shape[0] > 1 else 0
    sp = 1 if root.shape[0] > 1 else 0
    zeros = 0
    for f in range(nf):
        a = f * sr
        b = f * so
        c = f * sp
        for jj in range(nj):
            j = order[jj]
            w, x, y, z = rot[a, j, 0], rot[a, j, 1], rot[a, j, 2], rot[a, j, 3]
            if scalar.norm2(w, x, y, z) == 0.0:
                zeros += 1
            p = parents[j]
            if p < 0:
                out_rot[f, j, 0], out_rot[f, j, 1], out_rot[f, j, 2], out_rot[f, j, 3] = w, x, y, z
                if with_pos:
                    out_pos[f, j, 0] = root[c, 0] + off[b, j, 0]
                    out_pos[f, j, 1] = root[c, 1] + off[b, j, 1]
                    out_pos[f, j, 2] = root[c, 2] + off[b, j, 2]
            else:
                gw, gx, gy, gz = (
                    out_rot[f, p, 0],
                    out_rot[f, p, 1],
                    out_rot[f, p, 2],
                    out_rot[f, p, 3],
                )
                out_rot[f, j, 0], out_rot[f, j, 1], out_rot[f, j, 2], out_rot[f, j, 3] = scalar.mul(
                    gw, gx, gy, gz, w, x, y, z
                )
                if with_pos:
                    vx, vy, vz = scalar.rotate(
                        gw, gx, gy, gz, off[b, j, 0], off[b, j, 1], off[b, j, 2]
                    )
                    out_pos[f, j, 0] = out_pos[f, p, 0] + vx
                    out_pos[f, j, 1] = out_pos[f, p, 1] + vy
                    out_pos[f, j, 2] = out_pos[f, p, 2] + vz
    return zeros


@row_twins(split=(2, 3, 4, 5), count=5, scale=2)  # row blocks of frames: t, r, s and out
def world_transforms(order, parents, t, r, s, out):
    """``out[f, j]``: joint ``j``'s object-space 3x4 affine ``W_parent · T R S`` (row-major).

    ``order`` a topological order of the joints (parents first); ``t``, ``r``
    and ``s`` ``(F, J, 3 / 4 / 3)`` float64 local translations, unit rotations
    and scales; ``out`` ``(F, J, 12)`` float64. The shell error's forward
    kinematics (``quatbatch.compress``), beside :func:`forward_kinematics`
    rather than merged with it: non-uniform scale under a rotation shears, which
    no quaternion and offset represent, and with unit scale the quaternion chain
    then ``to_matrix`` rounds differently from this matrix chain, whose bits the
    written files' error bound and the tests' figures are.
    """
    nf = t.shape[0]
    for f in range(nf):
        for i in range(order.shape[0]):
            j = order[i]
            m = scalar.to_matrix(r[f, j, 0], r[f, j, 1], r[f, j, 2], r[f, j, 3])
            sx, sy, sz = s[f, j, 0], s[f, j, 1], s[f, j, 2]
            p = parents[j]
            if p < 0:
                for row in range(3):
                    out[f, j, 4 * row] = m[3 * row] * sx
                    out[f, j, 4 * row + 1] = m[3 * row + 1] * sy
                    out[f, j, 4 * row + 2] = m[3 * row + 2] * sz
                    out[f, j, 4 * row + 3] = t[f, j, row]
                continue
            for row in range(3):
                a0 = out[f, p, 4 * row]
                a1 = out[f, p, 4 * row + 1]
                a2 = out[f, p, 4 * row + 2]
                out[f, j, 4 * row] = (a0 * m[0] + a1 * m[3] + a2 * m[6]) * sx
                out[f, j, 4 * row + 1] = (a0 * m[1] + a1 * m[4] + a2 * m[7]) * sy
                out[f, j, 4 * row + 2] = (a0 * m[2] + a1 * m[5] + a2 * m[8]) * sz
                out[f, j, 4 * row + 3] = (
                    a0 * t[f, j, 0] + a1 * t[f, j, 1] + a2 * t[f, j, 2] + out[f, p, 4 * row + 3]
                )


@row_twins(tasks=True)
def angular_velocity(t, q, body, out, lo, hi):
    """Central differences of the log map: ``q`` ``(K, M, 4)``, ``t`` ``(K,)`` float64.

    World frame: ``rotvec(q[k+1] q[k-1]^-1) / (t[k+1] - t[k-1])``; body frame:
    ``rotvec(q[k-1]^-1 q[k+1]) / (...)``; one-sided at both ends. The inverse
    is the conjugate (``to_rotvec`` is scale invariant, so ``q`` need not be
    unit). Returns the number of samples whose quaternions had zero norm.
    """
    nk = q.shape[0]
    nm = q.shape[1]
    zeros = 0
    for r in range(lo, hi):  # of nk * nm
        k = r // nm
        m = r - k * nm
        kp = k - 1 if k > 0 else 0
        kn = k + 1 if k < nk - 1 else nk - 1
        aw, ax, ay, az = q[kp, m, 0], q[kp, m, 1], q[kp, m, 2], q[kp, m, 3]
        bw, bx, by, bz = q[kn, m, 0], q[kn, m, 1], q[kn, m, 2], q[kn, m, 3]
        if body:
            dw, dx, dy, dz = scalar.mul(aw, -ax, -ay, -az, bw, bx, by, bz)
        else:
            dw, dx, dy, dz = scalar.mul(bw, bx, by, bz, aw, -ax, -ay, -az)
        if scalar.norm2(dw, dx, dy, dz) == 0.0:
            zeros += 1
        rx, ry, rz = scalar.to_rotvec(dw, dx, dy, dz)
        inv = 1.0 / (t[kn] - t[kp])
        out[k, m, 0] = rx * inv
        out[k, m, 1] = ry * inv
        out[k, m, 2] = rz * inv
    return zeros


@row_twins(tasks=True)
def integrate_angular_velocity(q0, omega, dt, body, out, lo, hi):
    """``out[k+1] = exp(omega[k] dt[k]) out[k]`` (world) or ``out[k] exp(...)`` (body).

    ``q0`` ``(M or 1, 4)``, ``omega`` ``(K, M or 1, 3)``, ``dt`` ``(K or 1,)``,
    ``out`` ``(K + 1, M, 4)``. Returns the number of zero-norm rows of ``q0``.
    """
    nk = omega.shape[0]
    s0 = 1 if q0.shape[0] > 1 else 0
    sw = 1 if omega.shape[1] > 1 else 0
    st = 1 if dt.shape[0] > 1 else 0
    zeros = 0
    for m in range(lo, hi):  # of out.shape[1]
        a = m * s0
        b = m * sw
        w, x, y, z = q0[a, 0], q0[a, 1], q0[a, 2], q0[a, 3]
        if scalar.norm2(w, x, y, z) == 0.0:
            zeros += 1
        out[0, m, 0], out[0, m, 1], out[0, m, 2], out[0, m, 3] = w, x, y, z
        for k in range(nk):
            h = dt[k * st]
            ew, ex, ey, ez = scalar.from_rotvec(
                omega[k, b, 0] * h, omega[k, b, 1] * h, omega[k, b, 2] * h
            )
            if body:
                w, x, y, z = scalar.mul(w, x, y, z, ew, ex, ey, ez)
            else:
                w, x, y, z = scalar.mul(ew, ex, ey, ez, w, x, y, z)
            out[k + 1, m, 0], out[k + 1, m, 1], out[k + 1, m, 2], out[k + 1, m, 3] = w, x, y, z
    return zeros
