"""Quaternion algebra: construction, norms, products, inverses, rotating vectors.

Quaternions are the last axis of a float array, scalar first ``(w, x, y, z)``.
Every function accepts any leading shape, keeps float32 as float32 (other real
input becomes float64) and never modifies its inputs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from . import _jit
from ._dispatch import dask_dispatch
from ._validate import (
    apart,
    broadcast_rows,
    float_array,
    output,
    raise_zero_norm,
    ready_lists,
    ready_rows,
    same_dtype,
)
from .kernels import algebra as k

__all__ = [
    "canonicalize",
    "conjugate",
    "identity",
    "inverse",
    "multiply",
    "norm",
    "normalize",
    "random",
    "rotate",
]


def _quaternion_map(kernel: Any, q: ArrayLike, out: Any, why: str | None = None) -> np.ndarray:
    """The wrapper pattern for quaternion-to-quaternion kernels: coerce, allocate, call, check.

    The kernel returns how many rows had a zero norm; ``why`` (for the kernels
    that need a non-zero quaternion) is the reason given in the error.
    """
    q = float_array(q, "q")
    res = output(out, q.shape, q.dtype)
    flat, dest = q.reshape(-1, 4), res.reshape(-1, 4)
    if out is not None:  # a view of `q` other than `q` itself: copied first
        (flat,) = apart(dest, flat)
    if kernel(flat.shape[0])(flat, dest) and why:
        raise_zero_norm(q, "q", why)
    return res


def _float_dtype(dtype: DTypeLike) -> np.dtype:
    dt = np.dtype(dtype)
    if dt not in (np.float32, np.float64):
        raise TypeError(f"Expected `dtype` to be float32 or float64, got {dt}.")
    return dt


def identity(
    shape: int | tuple[int, ...] = (), dtype: DTypeLike = np.float64
) -> NDArray[np.floating]:
    """Identity quaternions ``(1, 0, 0, 0)``.

    Parameters
    ----------
    shape : int or tuple of int, default ()
        Leading shape; the result has shape ``(*shape, 4)``.
    dtype : float32 or float64, default float64

    Returns
    -------
    ndarray, shape ``(*shape, 4)``

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.identity()
    array([1., 0., 0., 0.])
    >>> qb.identity(2, dtype="float32")
    array([[1., 0., 0., 0.],
           [1., 0., 0., 0.]], dtype=float32)
    """
    dims = (shape,) if isinstance(shape, (int, np.integer)) else shape
    if not isinstance(dims, (tuple, list)) or not all(
        isinstance(d, (int, np.integer)) and not isinstance(d, (bool, np.bool_)) for d in dims
    ):
        raise TypeError(f"Expected `shape` to be an int or a tuple of ints, got {shape!r}.")
    if any(d < 0 for d in dims):
        raise ValueError(f"Expected `shape` to have no negative size, got {shape!r}.")
    out = np.zeros((*dims, 4), dtype=_float_dtype(dtype))
    out[..., 0] = 1.0
    return out


def random(n: int, *, rng: Any = None, dtype: DTypeLike = np.float64) -> NDArray[np.floating]:
    """Unit quaternions uniformly distributed on SO(3) (Shoemake's method).

    Parameters
    ----------
    n : int
        Number of quaternions.
    rng : numpy.random.Generator, int or None
        A generator, or a seed for :func:`numpy.random.default_rng`.
    dtype : float32 or float64, default float64

    Returns
    -------
    ndarray, shape (n, 4)
        Unit quaternions ``(w, x, y, z)``; both signs of ``w`` occur.

    Examples
    --------
    >>> import quatbatch as qb
    >>> q = qb.random(3, rng=0)
    >>> q.shape, bool(np.allclose(qb.norm(q), 1.0))
    ((3, 4), True)
    """
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"Expected `n` to be a non-negative integer, got {n!r}.")
    dt = _float_dtype(dtype)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    u1, u2, u3 = gen.random((3, int(n)))
    a = np.sqrt(1.0 - u1)
    b = np.sqrt(u1)
    out = np.empty((int(n), 4))
    out[:, 0] = a * np.sin(2.0 * np.pi * u2)
    out[:, 1] = a * np.cos(2.0 * np.pi * u2)
    out[:, 2] = b * np.sin(2.0 * np.pi * u3)
    out[:, 3] = b * np.cos(2.0 * np.pi * u3)
    return out.astype(dt, copy=False)


@dask_dispatch
def norm(q: ArrayLike) -> NDArray[np.floating]:
    """Euclidean norm ``sqrt(w² + x² + y² + z²)`` of each quaternion.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.norm([[1, 2, 2, 4], [0, 0, 0, 0]])
    array([5., 0.])
    """
    q = float_array(q, "q")
    flat = q.reshape(-1, 4)
    out = np.empty(flat.shape[0], dtype=q.dtype)
    k.norm(flat.shape[0])(flat, out)
    return out.reshape(q.shape[:-1])


@dask_dispatch
def normalize(q: ArrayLike, *, out: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
    """Unit quaternions ``q / |q|``.

    A zero quaternion has no direction: it is a ``ValueError`` that names its
    index. NaN input gives NaN rows.

    Parameters
    ----------
    q : array_like, shape (..., 4)
    out : ndarray, shape (..., 4), optional
        Where to write the result: C-contiguous, the result's dtype (it may be
        the input itself; a view that overlaps the input otherwise is written
        as NumPy would, from a copy of the input). Saves allocating the result
        for big batches.

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.normalize([0, 0, 3, 4])
    array([0. , 0. , 0.6, 0.8])
    """
    return _quaternion_map(k.normalize, q, out, "normalizing needs a non-zero quaternion")


@dask_dispatch
def conjugate(q: ArrayLike, *, out: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
    """Conjugate ``(w, -x, -y, -z)``: the inverse rotation of a unit quaternion.

    Negating ``w`` alone gives ``(-w, x, y, z) = -conjugate(q)``: the same
    inverse rotation, not a 180-degree turn.

    Parameters
    ----------
    q : array_like, shape (..., 4)
    out : ndarray, shape (..., 4), optional
        Where to write the result: C-contiguous, the result's dtype (it may be
        the input itself; a view that overlaps the input otherwise is written
        as NumPy would, from a copy of the input). Saves allocating the result
        for big batches.

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.conjugate([1.0, 2.0, 3.0, 4.0])
    array([ 1., -2., -3., -4.])
    """
    return _quaternion_map(k.conjugate, q, out)


@dask_dispatch
def inverse(q: ArrayLike, *, out: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
    """Multiplicative inverse ``conjugate(q) / |q|²`` (no unit norm assumed).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions; a zero one is a ``ValueError`` naming its index.
    out : ndarray, shape (..., 4), optional
        Where to write the result: C-contiguous, the result's dtype (it may be
        the input itself; a view that overlaps the input otherwise is written
        as NumPy would, from a copy of the input). Saves allocating the result
        for big batches.

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.inverse([0.0, 2.0, 0.0, 0.0])
    array([ 0. , -0.5, -0. , -0. ])
    """
    return _quaternion_map(k.inverse, q, out, "the inverse needs a non-zero quaternion")


def multiply(
    p: ArrayLike, q: ArrayLike, *, out: NDArray[np.floating] | None = None
) -> NDArray[np.floating]:
    """Hamilton product ``p q = (wp wq - vp·vq, wp vq + wq vp + vp × vq)``.

    As rotations, ``multiply(p, q)`` applies ``q`` first, then ``p``:
    ``to_matrix(multiply(p, q)) == to_matrix(p) @ to_matrix(q)``. Leading axes
    broadcast like NumPy. No renormalization: the product of unit quaternions is
    unit to rounding.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
    out : ndarray, shape (broadcast(...), 4), optional
        Where to write the result: C-contiguous, the result's dtype (it may be
        ``p`` or ``q`` when they have the result's shape; an operand that
        overlaps it otherwise is copied first, as NumPy does).

    Returns
    -------
    ndarray, shape (broadcast(...), 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> i, j = [0, 1, 0, 0], [0, 0, 1, 0]
    >>> qb.multiply(i, j)        # i j = k
    array([0., 0., 0., 1.])
    >>> qb.multiply(j, i)        # j i = -k
    array([ 0.,  0.,  0., -1.])
    """
    n = ready_rows(p, q) if out is None else -1
    if n < 0 and out is None:
        p, q, n = ready_lists(p, q)
    if n >= 0:  # nothing to coerce or broadcast: straight to the kernel
        if TYPE_CHECKING:  # ready_rows / ready_lists give n >= 0 for float ndarrays only
            assert isinstance(p, np.ndarray) and isinstance(q, np.ndarray)
        dt = p.dtype
        out = np.empty(p.shape, dt)
        run = k.multiply.entries.get(dt) if n < _jit.PARALLEL_THRESHOLD else None
        run = run or k.multiply(n, dt)
        if out.ndim == 2:
            run(p, q, out)
        else:
            run(p[None], q[None], out[None])  # (4,): (1, 4) views
        return out
    return _multiply(p, q, out=out)


@dask_dispatch(public=multiply)
def _multiply(
    p: ArrayLike, q: ArrayLike, *, out: NDArray[np.floating] | None = None
) -> NDArray[np.floating]:
    """:func:`multiply` for every input its small-call path does not take."""
    p, q = same_dtype(float_array(p, "p"), float_array(q, "q"))
    shape, (pf, qf) = broadcast_rows(((p, 1), (q, 1)), ("p", "q"))
    res = output(out, (*shape, 4), p.dtype)
    flat = res.reshape(-1, 4)
    if out is not None:  # operands overlapping `out` other than as `out` itself: copied first
        pf, qf = apart(flat, pf, qf)
    k.multiply(flat.shape[0])(pf, qf, flat)
    return res


def rotate(
    q: ArrayLike, v: ArrayLike, *, out: NDArray[np.floating] | None = None
) -> NDArray[np.floating]:
    """Rotate vectors: ``q v q⁻¹``.

    ``q`` need not be unit (the scale cancels in ``q v q⁻¹``), but must be
    non-zero. Leading axes broadcast: one rotation with many vectors, many
    rotations with one vector, or pairwise.

    Parameters
    ----------
    q : array_like, shape (..., 4)
    v : array_like, shape (..., 3)
    out : ndarray, shape (broadcast(...), 3), optional
        Where to write the result: C-contiguous, the result's dtype (it may be
        ``v`` when it has the result's shape; an operand that overlaps it
        otherwise is copied first, as NumPy does).

    Returns
    -------
    ndarray, shape (broadcast(...), 3)

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> quarter_turn_z = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> qb.rotate(quarter_turn_z, [[1, 0, 0], [0, 1, 0]]).round(12)
    array([[ 0.,  1.,  0.],
           [-1.,  0.,  0.]])
    """
    n = ready_rows(q, v, 3) if out is None else -1
    if n < 0 and out is None:
        q, v, n = ready_lists(q, v, 3)
    if n >= 0:  # nothing to coerce or broadcast: straight to the kernel
        if TYPE_CHECKING:  # ready_rows / ready_lists give n >= 0 for float ndarrays only
            assert isinstance(q, np.ndarray) and isinstance(v, np.ndarray)
        dt = v.dtype
        out = np.empty(v.shape, dt)
        run = k.rotate.entries.get(dt) if n < _jit.PARALLEL_THRESHOLD else None
        run = run or k.rotate(n, dt)
        if run(q, v, out) if out.ndim == 2 else run(q[None], v[None], out[None]):
            raise_zero_norm(q, "q", "rotating needs a non-zero quaternion")
        return out
    return _rotate(q, v, out=out)


@dask_dispatch(public=rotate)
def _rotate(
    q: ArrayLike, v: ArrayLike, *, out: NDArray[np.floating] | None = None
) -> NDArray[np.floating]:
    """:func:`rotate` for every input its small-call path does not take."""
    q, v = same_dtype(float_array(q, "q"), float_array(v, "v", (3,)))
    shape, (qf, vf) = broadcast_rows(((q, 1), (v, 1)), ("q", "v"))
    res = output(out, (*shape, 3), q.dtype)
    flat = res.reshape(-1, 3)
    if out is not None:  # operands overlapping `out` other than as `out` itself: copied first
        qf, vf = apart(flat, qf, vf)
    if k.rotate(flat.shape[0])(qf, vf, flat):
        raise_zero_norm(q, "q", "rotating needs a non-zero quaternion")
    return res


@dask_dispatch
def canonicalize(q: ArrayLike, *, out: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
    """The sign representative with ``w > 0`` (``q`` and ``-q`` are one rotation).

    Where ``w == 0`` the first non-zero of ``x, y, z`` is made positive, so the
    representative is unique (the same rule as scipy's ``canonical=True``).

    Parameters
    ----------
    q : array_like, shape (..., 4)
    out : ndarray, shape (..., 4), optional
        Where to write the result: C-contiguous, the result's dtype (it may be
        the input itself; a view that overlaps the input otherwise is written
        as NumPy would, from a copy of the input). Saves allocating the result
        for big batches.

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.canonicalize([[-0.5, 0.5, 0.5, 0.5], [0.0, -1.0, 0.0, 0.0]])
    array([[ 0.5, -0.5, -0.5, -0.5],
           [ 0. ,  1. ,  0. ,  0. ]])
    """
    return _quaternion_map(k.canonicalize, q, out)
