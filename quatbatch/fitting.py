"""Rotations fitted to data: point sets, nearest rotations, vector pairs, the 6D representation.

Quaternions are the last axis of a float array, scalar first ``(w, x, y, z)``.
Every function broadcasts over the leading axes, keeps float32 as float32
(other real input becomes float64), never modifies its inputs and returns
canonical unit quaternions (``w >= 0``).

``fit_rotation``, ``fit_rigid`` and ``nearest_rotation`` share one core
(:mod:`quatbatch.kernels.fitting`): the rotation ``R`` maximizing
``tr(Rᵀ B)`` for the 3x3 matrix ``B = Σ wᵢ dstᵢ srcᵢᵀ`` (or the given
matrix), from the SVD of ``B`` by one-sided Jacobi rotations, with the sign
fix that keeps ``det R = +1``. Sets of different sizes are batched by padding
the shorter ones with points of weight zero: a zero-weight point changes
nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._dispatch import dask_dispatch
from ._validate import (
    IndexedMessage,
    first_index,
    float_array,
    point_sets,
    raise_zero_norm,
    vector_pairs,
)
from .kernels import fitting as k

__all__ = ["fit_rigid", "fit_rotation", "from_6d", "from_two_vectors", "nearest_rotation", "to_6d"]

_NO_ROWS = np.empty(0)


@dask_dispatch
def fit_rotation(
    src: ArrayLike, dst: ArrayLike, weights: ArrayLike | None = None, *, full: bool = False
) -> NDArray[np.floating] | tuple[NDArray[np.floating], ...]:
    """The rotation best fitting point (or vector) sets: ``Σ wᵢ ‖dstᵢ - rotate(q, srcᵢ)‖²`` least.

    Wahba's problem, solved per set from the SVD of ``B = Σ wᵢ dstᵢ srcᵢᵀ``
    (one-sided Jacobi, with the sign fix: Kabsch/Markley), as accurate as
    scipy's also when the two largest eigenvalues of Davenport's q-method
    matrix nearly meet (points nearly on a line). No centering: for point clouds whose
    translation is unknown use :func:`fit_rigid`. ``fit_rotation(b, a, w)`` is
    scipy's ``Rotation.align_vectors(a, b, w)`` (which rotates ``b`` onto
    ``a``), for a whole batch of sets at once.

    When the rotation is not unique, a documented one is returned: for one
    direction pair (or pairs all along one line) the minimal rotation between
    the directions, as scipy's, with :func:`from_two_vectors`'s half turn
    for opposite directions; the identity when nothing constrains it (all
    weights zero, all points at the origin). No warning is given (a batch of
    a million sets would give a million): ``full=True`` returns the gap of
    each set, 0 for such sets.

    Parameters
    ----------
    src, dst : array_like, shape (..., M, 3)
        Corresponding vectors, ``M >= 1`` per set; leading axes broadcast.
        A set with a NaN or infinite value gives a NaN row.
    weights : array_like, shape (..., M), optional
        Non-negative, finite weights (dtype of ``src``); default 1. Zero
        weights pad sets of different sizes to one ``M``. A negative or
        infinite weight is a ``ValueError`` naming its index; NaN gives a NaN row.
    full : bool, default False
        Also return the residual and the gap.

    Returns
    -------
    q : ndarray, shape (..., 4)
        Unit quaternions, ``w >= 0``.
    rssd : ndarray, shape (...)
        With ``full``: ``sqrt(Σ wᵢ ‖dstᵢ - rotate(q, srcᵢ)‖²)``, scipy's ``rssd``
        (computed from the residuals, not from the eigenvalue: no cancellation).
    gap : ndarray, shape (...)
        With ``full``: how well the rotation is defined, the relative gap
        ``(λ1 - λ2) / (λ1 - λ4)`` of Davenport's (Horn's) 4x4 matrix, which is
        ``(σ2 + d σ3) / (σ1 + σ2)`` for the singular values of ``B`` and
        ``d = sign(det B)``, in [0, 1]. 0: not unique; the rotation's
        sensitivity to a relative change ``δ`` of the data is about ``δ / gap``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> src = np.eye(3)
    >>> quarter_turn_z = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> q = qb.fit_rotation(src, qb.rotate(quarter_turn_z, src))
    >>> bool(np.allclose(q, quarter_turn_z))
    True
    >>> q, rssd, gap = qb.fit_rotation([[1.0, 0, 0]], [[0.0, 2, 0]], full=True)
    >>> q.round(12), float(gap)                  # one pair: the minimal rotation, not unique
    (array([0.70710678, 0.        , 0.        , 0.70710678]), 0.0)
    """
    dtype, lead, (s, d, w) = point_sets(src, dst, weights)
    full = bool(full)  # (one compiled kernel: a 0 or 1 would be typed as an int)
    q = np.empty((*lead, 4), dtype)
    rows = q.reshape(-1, 4)
    rssd = np.empty(lead, dtype) if full else _NO_ROWS.astype(dtype)
    gap = np.empty(lead, dtype) if full else _NO_ROWS.astype(dtype)
    if k.fit_rotation(rows.shape[0])(s, d, w, full, rows, rssd.reshape(-1), gap.reshape(-1)):
        _raise_bad_weight(weights, dtype)
    return (q, rssd, gap) if full else q


@dask_dispatch
def fit_rigid(
    src: ArrayLike,
    dst: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    scale: bool = False,
    full: bool = False,
) -> tuple[NDArray[np.floating], ...]:
    """The rigid (or similarity) transform best fitting point sets: Umeyama's method, batched.

    Minimizes ``Σ wᵢ ‖dstᵢ - (s rotate(q, srcᵢ) + t)‖²``: the weighted
    centroids give ``t``, the centered points the rotation (the core of
    :func:`fit_rotation`) and, with ``scale``, ``s = tr(Rᵀ B) / Σ wᵢ ‖srcᵢ -
    c‖²`` (Umeyama 1991). Degenerate sets (zero total weight, coincident
    points, points on a line) get :func:`fit_rotation`'s choice of rotation
    and gap 0; zero total weight gives ``t = 0``, and coincident source points
    scale 1.

    Parameters
    ----------
    src, dst : array_like, shape (..., M, 3)
        Corresponding points, ``M >= 1`` per set; leading axes broadcast.
    weights : array_like, shape (..., M), optional
        As for :func:`fit_rotation`.
    scale : bool, default False
        Fit a uniform scale too (a similarity transform); otherwise ``s = 1``.
    full : bool, default False
        Also return the residual and the gap, as :func:`fit_rotation` does.

    Returns
    -------
    q : ndarray, shape (..., 4)
    t : ndarray, shape (..., 3)
    s : ndarray, shape (...)
    rssd, gap : ndarray, shape (...)
        With ``full``: ``sqrt(Σ wᵢ ‖dstᵢ - (s rotate(q, srcᵢ) + t)‖²)``, and the gap.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> src = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> quarter_turn_x = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    >>> dst = 2.0 * qb.rotate(quarter_turn_x, src) + [1.0, 2.0, 3.0]
    >>> q, t, s = qb.fit_rigid(src, dst, scale=True)
    >>> bool(np.allclose(q, quarter_turn_x)), t.round(12), s.round(12)
    (True, array([1., 2., 3.]), np.float64(2.0))
    """
    dtype, lead, (s, d, w) = point_sets(src, dst, weights)
    full, scale = bool(full), bool(scale)  # (one compiled kernel: 0 and 1 are typed as ints)
    q = np.empty((*lead, 4), dtype)
    t = np.empty((*lead, 3), dtype)
    c = np.empty(lead, dtype)
    rows = q.reshape(-1, 4)
    rssd = np.empty(lead, dtype) if full else _NO_ROWS.astype(dtype)
    gap = np.empty(lead, dtype) if full else _NO_ROWS.astype(dtype)
    kernel = k.fit_rigid(rows.shape[0])
    if kernel(s, d, w, scale, full, rows, t.reshape(-1, 3), c.reshape(-1), rssd.reshape(-1),
              gap.reshape(-1)):  # fmt: skip
        _raise_bad_weight(weights, dtype)
    return (q, t, c, rssd, gap) if full else (q, t, c)


def _raise_bad_weight(weights: ArrayLike | None, dtype: np.dtype[Any]) -> None:
    """The error for the first negative or infinite weight (the kernel counted some)."""
    w = float_array(weights, "weights", (), dtype=dtype)
    index = first_index((w < 0) | np.isinf(w))
    assert index is not None  # (the kernel counted one)
    raise IndexedMessage(
        f"`weights` has a negative or infinite weight (got {float(w[index])!r}) at point "
        f"{index[-1]}",
        index[:-1] or None,
        ": weights must be non-negative and finite.",
        "weights",
        " of the set at index",
    ).error()


@dask_dispatch
def nearest_rotation(m: ArrayLike) -> NDArray[np.floating]:
    """The proper rotation nearest to each 3x3 matrix in the Frobenius norm, as a quaternion.

    The special orthogonal Procrustes problem: ``R`` maximizing ``tr(Rᵀ m)``,
    ``U diag(1, 1, det(U Vᵀ)) Vᵀ`` of the SVD ``m = U Σ Vᵀ``, here by the
    core of :func:`fit_rotation` (no SVD). A matrix with a negative
    determinant (a reflection) gives the nearest *proper* rotation, never one
    with determinant -1. For a rotation perturbed by noise it is the
    projection that scipy's ``Rotation.from_matrix`` applies (``from_matrix``
    here does not project). Where the nearest rotation is not unique: for a
    rank-one ``m`` the minimal rotation taking its right singular vector to
    its left one, the identity for the zero matrix, and one of the nearest
    otherwise; NaN or infinite matrices give NaN.

    Parameters
    ----------
    m : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions, ``w >= 0``; ``to_matrix`` gives the matrix.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> noisy = np.eye(3) + [[0, -0.5, 0], [0.5, 0, 0], [0, 0, 0.01]]
    >>> q = qb.nearest_rotation(noisy)
    >>> float(np.degrees(2 * np.arctan2(q[3], q[0])).round(6))   # atan(0.5) about z
    26.565051
    >>> qb.nearest_rotation(np.diag([1.0, 1.0, -1.0]))        # a reflection: a proper rotation
    array([1., 0., 0., 0.])
    """
    m = float_array(m, "m", (3, 3))
    out = np.empty((*m.shape[:-2], 4), m.dtype)
    flat = m.reshape(-1, 3, 3)
    k.nearest_rotation(flat.shape[0])(flat, out.reshape(-1, 4))
    return out


@dask_dispatch
def from_two_vectors(u: ArrayLike, v: ArrayLike) -> NDArray[np.floating]:
    """The smallest rotation taking the direction of ``u`` to the direction of ``v``.

    ``rotate(q, u / |u|) == v / |v|``, about the axis ``u × v`` by the angle
    between them (Eigen's ``Quaternion::FromTwoVectors``, three.js
    ``setFromUnitVectors``, Unity's ``FromToRotation``). Lengths do not
    matter (the directions are taken with an exact power-of-two scaling, so
    tiny and huge vectors work). Near a half turn ``w = |û × v̂|² / (1 - û·v̂)``
    replaces ``1 + û·v̂``, which cancels there. For exactly opposite
    directions the axis is not defined by the pair; the choice is ``û × e``
    normalized, with ``e`` the coordinate axis along which ``û`` has its
    smallest absolute component (the first such: x, then y): ``(1, 0, 0)``
    to ``(-1, 0, 0)`` is the half turn about z.

    Parameters
    ----------
    u, v : array_like, shape (..., 3)
        Non-zero vectors; leading axes broadcast. A zero vector is a
        ``ValueError`` naming its index; NaN gives a NaN row.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions, ``w >= 0``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> qb.from_two_vectors([1.0, 0, 0], [0.0, 5, 0]).round(12)   # a quarter turn about z
    array([0.70710678, 0.        , 0.        , 0.70710678])
    >>> qb.from_two_vectors([1.0, 0, 0], [-1.0, 0, 0])           # opposite: about x × y = z
    array([0., 0., 0., 1.])
    """
    lead, (a, b) = vector_pairs(u, v)
    out = np.empty((*lead, 4), a.dtype)
    rows = out.reshape(-1, 4)
    if k.from_two_vectors(rows.shape[0])(a, b, rows):
        for name, x in (("u", u), ("v", v)):
            x = float_array(x, name, (3,), dtype=a.dtype)
            index = first_index(~np.any(x != 0.0, axis=-1))
            if index is not None or (x.ndim == 1 and not np.any(x != 0.0)):
                raise IndexedMessage(
                    f"`{name}` has a zero vector", index, ": a direction needs a non-zero vector.",
                    name,
                ).error()  # fmt: skip
    return out


#: The 6D layouts: the first two columns of the matrix (Zhou et al.) or its first two rows.
LAYOUTS = ("columns", "rows")


def _rows_layout(layout: str) -> bool:
    if layout not in LAYOUTS:
        raise ValueError(f"Expected `layout` to be 'columns' or 'rows', got {layout!r}.")
    return layout == "rows"


@dask_dispatch
def to_6d(q: ArrayLike, *, layout: str = "columns") -> NDArray[np.floating]:
    """The continuous 6D representation of rotations: two basis vectors of the matrix.

    Zhou et al. (CVPR 2019, "On the continuity of rotation representations in
    neural networks") take the first two *columns* of the rotation matrix
    ``R = to_matrix(q)``: ``(R[:, 0], R[:, 1])``, the default here.
    pytorch3d's ``matrix_to_rotation_6d`` takes the first two *rows*,
    ``(R[0], R[1])``: ``layout="rows"``. Both are the six numbers in that order.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions (need not be unit); a zero one is a ``ValueError``
        naming its index.
    layout : {"columns", "rows"}, default "columns"

    Returns
    -------
    ndarray, shape (..., 6)

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> quarter_turn_z = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> qb.to_6d(quarter_turn_z).round(12) + 0.0     # R x = y, R y = -x
    array([ 0.,  1.,  0., -1.,  0.,  0.])
    >>> qb.to_6d(quarter_turn_z, layout="rows").round(12) + 0.0
    array([ 0., -1.,  0.,  1.,  0.,  0.])
    """
    rows = _rows_layout(layout)
    q = float_array(q, "q")
    out = np.empty((*q.shape[:-1], 6), q.dtype)
    flat = q.reshape(-1, 4)
    if k.to_6d(flat.shape[0])(flat, rows, out.reshape(-1, 6)):
        raise_zero_norm(q, "q", "a rotation matrix needs a non-zero quaternion")
    return out


@dask_dispatch
def from_6d(x: ArrayLike, *, layout: str = "columns") -> NDArray[np.floating]:
    """Rotations of 6D vectors (say, a network's output), by Gram-Schmidt.

    With ``a1, a2 = x[..., :3], x[..., 3:]``: ``b1 = a1 / |a1|``, ``b2`` the
    part of ``a2`` normal to ``b1``, normalized, ``b3 = b1 × b2``; the
    rotation matrix has ``b1, b2, b3`` as its columns (Zhou et al., the
    default) or as its rows (``layout="rows"``, pytorch3d's
    ``rotation_6d_to_matrix``). The inverse of :func:`to_6d` with the same
    layout; any 6D vector whose halves are not parallel gives a rotation.

    Parameters
    ----------
    x : array_like, shape (..., 6)
        A zero first half, or a second half parallel to it, is a ``ValueError``
        naming its index; NaN gives a NaN row.
    layout : {"columns", "rows"}, default "columns"

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions, ``w >= 0``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> qb.from_6d([0.0, 3, 0, -1, 1, 0]).round(12)   # columns y and -x: a quarter turn about z
    array([0.70710678, 0.        , 0.        , 0.70710678])
    """
    rows = _rows_layout(layout)
    x = float_array(x, "x", (6,))
    out = np.empty((*x.shape[:-1], 4), x.dtype)
    flat = x.reshape(-1, 6)
    if k.from_6d(flat.shape[0])(flat, rows, out.reshape(-1, 4)):
        a1, a2 = x[..., :3], x[..., 3:]
        with np.errstate(all="ignore"):
            normal = np.cross(a1, a2)
            bad = ~np.any(a1 != 0.0, axis=-1) | ~np.any(normal != 0.0, axis=-1)
        raise IndexedMessage(
            "`x` has a 6D vector with no rotation", first_index(bad),
            ": its first half must be non-zero and its second half not parallel to it.", "x",
        ).error()  # fmt: skip
    return out
