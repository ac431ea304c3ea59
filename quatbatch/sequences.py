"""Sequences along an axis: cumprod, unflip, mean.

Quaternions are the last axis of a float array, scalar first ``(w, x, y, z)``;
the sequence runs along one leading axis (``axis``, default 0) of any leading
shape. float32 stays float32 (other real input becomes float64), ``weights``
are taken in the dtype of the quaternions, and inputs are never modified.
``cumprod`` and ``unflip`` work on the values as given; ``mean`` on the
rotations (sign-blind). The Dask wing (:mod:`quatbatch.dask.scans`,
:mod:`quatbatch.dask.mean`) runs the same kernels blockwise and uses the
building blocks of :func:`mean` below.
"""

from __future__ import annotations

from math import prod

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._dispatch import dask_dispatch
from ._jit import threads as jit_threads
from ._validate import IndexedMessage, check_axis, first_index, float_array, raise_zero_norm
from .algebra import canonicalize
from .kernels import sequences as k

__all__ = ["cumprod", "mean", "unflip"]


def _scan_view(q: ArrayLike, axis: int, func: str) -> tuple[np.ndarray, np.ndarray]:
    """``q`` as float array and its ``(A, K, B, 4)`` view around leading axis ``axis``."""
    q = float_array(q, "q")
    lead = q.shape[:-1]
    if not lead:
        raise ValueError(
            f"Expected `q` to have at least one leading axis for {func}, shape (N, ..., 4), "
            f"got {q.shape}."
        )
    ax = check_axis(axis, len(lead))
    view = q.reshape(prod(lead[:ax]), lead[ax], prod(lead[ax + 1 :]), 4)
    return q, view


def _columns(view: np.ndarray) -> int:
    """The independent columns ``A * B`` of a ``(A, K, B, 4)`` view (the kernels' tasks)."""
    columns: int = view.shape[0] * view.shape[2]
    return columns


def _scan_rows(view: np.ndarray) -> int:
    """Rows to choose a twin by: parallel only pays when there are several columns."""
    a, n, b, _ = view.shape
    return a * n * b if a * b > 1 else 0


@dask_dispatch
def cumprod(q: ArrayLike, axis: int = 0) -> NDArray[np.floating]:
    """Running Hamilton product ``q[0] q[1] … q[k]`` along a leading axis.

    Each new factor multiplies on the right (post-multiplication): the
    incremental update, free of gimbal lock. With ``q[0]`` the starting
    orientation and ``q[1:]`` increments expressed in the moving (body) frame,
    ``cumprod(q)[k]`` is the orientation after ``k`` increments. (For
    increments in the fixed frame, reverse the order of the product:
    pre-multiply.)

    The product is accumulated in float64 (also for float32 input) and stored
    in the input dtype. It is not renormalized: for unit input the norms drift
    only by rounding (a few eps times ``sqrt(K)`` typically, ``K`` eps at
    worst); call :func:`quatbatch.normalize` on the result if you need unit
    quaternions exactly.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        At least one leading axis.
    axis : int, default 0
        The leading axis along which to multiply (negative counts from the
        last leading axis; the quaternion axis is not a candidate).

    Returns
    -------
    ndarray, shape (..., 4)
        Same shape and dtype as ``q``.

    Examples
    --------
    Four quarter turns about z are a full turn (``-1`` as a quaternion):

    >>> import numpy as np, quatbatch as qb
    >>> quarter = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> qb.cumprod([quarter] * 4).round(12)
    array([[ 0.707107,  0.      ,  0.      ,  0.707107],
           [ 0.      ,  0.      ,  0.      ,  1.      ],
           [-0.707107,  0.      ,  0.      ,  0.707107],
           [-1.      ,  0.      ,  0.      ,  0.      ]])
    """
    q, view = _scan_view(q, axis, "cumprod")
    out = np.empty_like(q)
    k.cumprod(_scan_rows(view))(view, out.reshape(view.shape), 0, _columns(view))
    return out


@dask_dispatch
def unflip(q: ArrayLike, axis: int = 0) -> NDArray[np.floating]:
    """Make the sign of a quaternion sequence continuous along a leading axis.

    ``q`` and ``-q`` are the same rotation, but a sequence that jumps between
    the two (as conversions from matrices do) interpolates badly. Each
    quaternion is replaced by whichever of ``±q`` has a non-negative dot
    product with its (already unflipped) predecessor; the first is kept.
    A NaN or zero quaternion is copied as is and skipped as predecessor, so
    the quaternions after it are compared with the last valid one.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        At least one leading axis; need not be unit.
    axis : int, default 0
        The leading axis along which the sequence runs.

    Returns
    -------
    ndarray, shape (..., 4)
        Same shape and dtype as ``q``; each quaternion equals ``q`` or ``-q``.

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.unflip([[1.0, 0, 0, 0], [-0.8, -0.6, 0, 0], [0.6, 0.8, 0, 0]])
    array([[1. , 0. , 0. , 0. ],
           [0.8, 0.6, 0. , 0. ],
           [0.6, 0.8, 0. , 0. ]])
    """
    q, view = _scan_view(q, axis, "unflip")
    out = np.empty_like(q)
    k.unflip(_scan_rows(view))(view, out.reshape(view.shape), 0, _columns(view))
    return out


@dask_dispatch
def mean(
    q: ArrayLike, weights: ArrayLike | None = None, *, axis: int | None = None
) -> NDArray[np.floating]:
    """The chordal L2 mean rotation (the same as scipy's ``Rotation.mean``).

    The rotation ``M`` minimizing ``Σ wᵢ ‖Aᵢ - M‖²`` over rotation matrices;
    as a quaternion it is the eigenvector of the largest eigenvalue of
    ``Σ wᵢ q̂ᵢ q̂ᵢᵀ`` with ``q̂ = q / |q|`` (sign blind, so no representation
    needs to be chosen first). The 4x4 sums are accumulated in float64 by a
    kernel and solved with :func:`numpy.linalg.eigh`. When the largest
    eigenvalue is repeated (e.g. two rotations 180 degrees apart with equal
    weights) the mean is not unique and one of them is returned.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions (a zero one is a ``ValueError``); need not be unit.
    weights : array_like, shape broadcastable to q.shape[:-1], optional
        Non-negative, finite relative weights (dtype of ``q``); default equal.
        A set whose weights are all zero is a ``ValueError``.
    axis : int or None, default None
        None reduces all leading axes (the result has shape ``(4,)``); an int
        reduces that leading axis only.

    Returns
    -------
    ndarray, shape (4,) or q.shape[:-1] without axis, plus (4,)
        Unit quaternions with ``w >= 0`` (canonical), dtype of ``q``. A set
        containing NaN gives a NaN row.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> a = np.radians(10)
    >>> about_z = [[np.cos(s * a / 2), 0, 0, np.sin(s * a / 2)] for s in (-1, 1, 3)]
    >>> m = qb.mean(about_z)          # the mean of -10, 10, 30 degrees about z
    >>> float(np.degrees(2 * np.arctan2(m[3], m[0])).round(6))
    10.0
    >>> m = qb.mean(about_z, weights=[1, 1, 0])
    >>> float(np.degrees(2 * np.arctan2(m[3], m[0])).round(6))
    0.0
    """
    q = float_array(q, "q")
    view, result_shape = mean_view(q, axis)
    na, nk, nb, _ = view.shape
    if nk == 0 and na * nb:
        raise ValueError(
            f"`q` of shape {q.shape} has no quaternions to average"
            + ("" if axis is None else f" along `axis`={axis}")
            + ": the mean of an empty set is undefined."
        )
    w = mean_weights(weights, q.shape[:-1], q.dtype, view.shape[:3])
    mats, wsum = mean_sums(q, view, w)
    return mean_of_sums(mats, wsum, result_shape, q.dtype)


# The steps of `mean`, shared with its Dask implementation (quatbatch/dask/mean.py), which
# runs the first three on each block and the last on the sums of the blocks.


def mean_view(q: np.ndarray, axis: int | None) -> tuple[np.ndarray, tuple[int, ...]]:
    """``q`` as ``(A, K, B, 4)`` with the reduced axis as ``K``, and the shape of the result."""
    lead = q.shape[:-1]
    if axis is None:
        return q.reshape(1, prod(lead), 1, 4), ()
    ax = check_axis(axis, len(lead))
    view = q.reshape(prod(lead[:ax]), lead[ax], prod(lead[ax + 1 :]), 4)
    return view, lead[:ax] + lead[ax + 1 :]


def check_weights_shape(shape: tuple[int, ...], lead: tuple[int, ...]) -> None:
    """Raise unless weights of ``shape`` broadcast to the leading shape ``lead`` of ``q``."""
    try:
        ok = np.broadcast_shapes(shape, lead) == lead
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(
            f"Expected `weights` to broadcast to the leading shape {lead} of `q`, got {shape}."
        )


def mean_weights(
    weights: ArrayLike | None,
    lead: tuple[int, ...],
    dtype: np.dtype,
    view_shape: tuple[int, ...],
    top: float | None = None,
) -> np.ndarray:
    """Validated weights as a ``(A, K, B)`` array, or ``(1, 1, 1)`` for one common weight.

    They are divided by ``top``, by default their maximum (the mean is scale
    invariant; this keeps huge weights from overflowing); a caller holding
    part of the weights passes the maximum of all of them.
    """
    if weights is None:
        return np.ones((1, 1, 1), dtype=dtype)
    w = float_array(weights, "weights", (), dtype=dtype)
    check_weights_shape(w.shape, lead)
    if not np.isfinite(w).all() or (w < 0).any():
        raise ValueError("Expected `weights` to be non-negative and finite.")
    if top is None:
        top = w.max() if w.size else 0.0
    if top > 0:
        w = w / top
    if w.size == 1:
        return w.reshape(1, 1, 1)
    return np.ascontiguousarray(np.broadcast_to(w, lead)).reshape(view_shape)


def mean_sums(q: np.ndarray, view: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per set (``A * B`` of them): ``Σ w q̂ q̂ᵀ`` (4x4, float64) and ``Σ w``, by the kernel."""
    na, nk, nb, _ = view.shape
    groups = na * nb
    kern = k.mean(na * nk * nb)
    chunks = 1
    threads = jit_threads()
    if kern is not k.mean.serial and groups < threads and nk >= 2 * threads:
        chunks = 4 * threads  # too few columns to keep the threads busy: split K too
    mats = np.empty((groups * chunks, 4, 4))
    wsum = np.empty(groups * chunks)
    if kern(view, w, chunks, mats, wsum, 0, groups * chunks):
        raise_zero_norm(q, "q", "the mean needs non-zero quaternions")
    if chunks > 1:
        mats = mats.reshape(groups, chunks, 4, 4).sum(axis=1)
        wsum = wsum.reshape(groups, chunks).sum(axis=1)
    return mats, wsum


def mean_of_sums(
    mats: np.ndarray, wsum: np.ndarray, result_shape: tuple[int, ...], dtype: np.dtype
) -> np.ndarray:
    """The mean of each set from its sums: the eigenvector, with the canonical sign (``w >= 0``).

    A set of total weight zero is an error naming its index in ``result_shape``.
    """
    zero = wsum == 0.0
    if zero.any():
        raise IndexedMessage(
            "`weights` are all zero",
            first_index(zero.reshape(result_shape)),
            ": the mean needs a positive total weight.",
            phrase=" for the set at index",
        ).error()
    vec = np.full((wsum.shape[0], 4), np.nan)
    good = np.isfinite(mats).all(axis=(1, 2))
    if good.any():
        vec[good] = np.linalg.eigh(mats[good])[1][..., -1]
    out = canonicalize(vec.astype(dtype))
    return out.reshape((*result_shape, 4))
