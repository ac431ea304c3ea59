"""Slow, obviously correct references in plain NumPy (independent of quatbatch's kernels)."""

from __future__ import annotations

import numpy as np


def hamilton(p: np.ndarray, q: np.ndarray, dtype=float) -> np.ndarray:
    """Hamilton product from the lecture's formula (w1w2 - v1.v2, w1 v2 + w2 v1 + v1 x v2).

    Computed in `dtype` (float64 by default; ``np.longdouble`` for references of references).
    """
    p, q = np.broadcast_arrays(np.asarray(p, dtype), np.asarray(q, dtype))
    w1, v1 = p[..., 0], p[..., 1:]
    w2, v2 = q[..., 0], q[..., 1:]
    w = w1 * w2 - np.sum(v1 * v2, axis=-1)
    v = w1[..., None] * v2 + w2[..., None] * v1 + np.cross(v1, v2)
    return np.concatenate([w[..., None], v], axis=-1)


def conj(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, float) * np.array([1.0, -1.0, -1.0, -1.0])


def rotate_by_product(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q v q^-1 as two Hamilton products with the pure quaternion (0, v)."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    pure = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)
    inv = conj(q) / np.sum(q * q, axis=-1, keepdims=True)
    return hamilton(hamilton(q, pure), inv)[..., 1:]
