"""Straightforward vectorized NumPy formulas: the "numpy" peer of every benchmarked operation.

What a user without a quaternion library would write: the textbook formula on
whole arrays, scalar first ``(w, x, y, z)``, float64 or float32 as given.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "np_angle_between",
    "np_canonicalize",
    "np_conjugate",
    "np_from_euler",
    "np_from_matrix",
    "np_from_rotvec",
    "np_inverse",
    "np_mean",
    "np_multiply",
    "np_nlerp",
    "np_normalize",
    "np_power",
    "np_rotate",
    "np_slerp",
    "np_to_euler",
    "np_to_matrix",
    "np_to_rotvec",
]


def np_multiply(p, q):
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def np_rotate(q, v):
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + q[..., :1] * t + np.cross(u, t)


def np_to_matrix(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )  # fmt: skip
    return m.reshape((*q.shape[:-1], 3, 3))


def np_from_matrix(m):
    """Shepperd's method: the largest of w², x², y², z² decides the branch."""
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    decision = np.stack([m00, m11, m22, m00 + m11 + m22], axis=1)
    choice = np.argmax(decision, axis=1)
    q = np.empty((m.shape[0], 4), dtype=m.dtype)
    w = choice == 3
    q[w, 0] = 1 + decision[w, 3]
    q[w, 1] = m[w, 2, 1] - m[w, 1, 2]
    q[w, 2] = m[w, 0, 2] - m[w, 2, 0]
    q[w, 3] = m[w, 1, 0] - m[w, 0, 1]
    for i in range(3):
        s = choice == i
        j, k = (i + 1) % 3, (i + 2) % 3
        q[s, 1 + i] = 1 - decision[s, 3] + 2 * m[s, i, i]
        q[s, 1 + j] = m[s, j, i] + m[s, i, j]
        q[s, 1 + k] = m[s, k, i] + m[s, i, k]
        q[s, 0] = m[s, k, j] - m[s, j, k]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def np_from_euler(angles, seq):
    extrinsic = seq.islower()
    half = 0.5 * angles
    c, s = np.cos(half), np.sin(half)
    n = angles.shape[0]
    parts = []
    for i, axis in enumerate(seq.lower()):
        e = np.zeros((n, 4), dtype=angles.dtype)
        e[:, 0] = c[:, i]
        e[:, 1 + "xyz".index(axis)] = s[:, i]
        parts.append(e)
    a, b, c3 = parts
    return np_multiply(np_multiply(c3, b), a) if extrinsic else np_multiply(np_multiply(a, b), c3)


def np_to_euler(q, seq):
    """Bernardes & Viollet (2022), vectorized (scipy's algorithm, gimbal lock ignored)."""
    extrinsic = seq.islower()
    i, j, k = ("xyz".index(a) for a in seq.lower())
    if not extrinsic:
        i, k = k, i
    symmetric = i == k
    if symmetric:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2
    w, v = q[:, 0], q[:, 1:]
    if symmetric:
        a, b, c, d = w, v[:, i], v[:, j], v[:, k] * sign
    else:
        a, b = w - v[:, j], v[:, i] + v[:, k] * sign
        c, d = v[:, j] + w, v[:, k] * sign - v[:, i]
    out = np.empty((q.shape[0], 3), dtype=q.dtype)
    out[:, 1] = 2 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
    half_sum, half_diff = np.arctan2(b, a), np.arctan2(d, c)
    out[:, 0] = half_sum - half_diff
    out[:, 2] = half_sum + half_diff
    if not symmetric:
        out[:, 2] *= sign
        out[:, 1] -= np.pi / 2
    if not extrinsic:
        out[:, [0, 2]] = out[:, [2, 0]]
    out[out < -np.pi] += 2 * np.pi
    out[out > np.pi] -= 2 * np.pi
    return out


def np_to_rotvec(q):
    q = np.where(q[:, :1] < 0, -q, q)
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1)
    angle = 2 * np.arctan2(s, q[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(s > 1e-12, angle / s, 2.0 / q[:, 0])
    return v * scale[:, None]


def np_from_rotvec(r):
    theta = np.linalg.norm(r, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(theta > 1e-6, np.sin(0.5 * theta) / theta, 0.5 - theta**2 / 48)
    return np.concatenate([np.cos(0.5 * theta)[:, None], r * scale[:, None]], axis=1)


def np_slerp(p, q, t):
    d = np.sum(p * q, axis=1)
    q = np.where(d[:, None] < 0, -q, q)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(s > 1e-9, np.sin((1 - t) * theta) / s, 1 - t)
        b = np.where(s > 1e-9, np.sin(t * theta) / s, t)
    out = a[:, None] * p + b[:, None] * q
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def np_nlerp(p, q, t):
    d = np.sum(p * q, axis=1)
    q = np.where(d[:, None] < 0, -q, q)
    out = (1 - t)[:, None] * p + t[:, None] * q
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def np_normalize(q):
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def np_conjugate(q):
    return q * np.array([1, -1, -1, -1], dtype=q.dtype)


def np_inverse(q):
    return np_conjugate(q) / np.sum(q * q, axis=-1, keepdims=True)


def np_canonicalize(q):
    first = np.argmax(q != 0, axis=-1)
    neg = np.take_along_axis(q, first[..., None], axis=-1) < 0
    return np.where(neg, -q, q)


def np_power(q, t):
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1)
    half = np.arctan2(s, q[:, 0])  # half the rotation angle, w >= 0 given
    with np.errstate(divide="ignore", invalid="ignore"):
        axis = np.where(s[:, None] > 0, v / s[:, None], 0.0)
    return np.concatenate([np.cos(t * half)[:, None], axis * np.sin(t * half)[:, None]], axis=1)


def np_angle_between(p, q):
    return 2 * np.arccos(np.clip(np.abs(np.sum(p * q, axis=-1)), 0.0, 1.0))


def np_mean(q):
    _, v = np.linalg.eigh(q.T @ q)
    return v[:, -1]
