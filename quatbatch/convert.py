"""Conversions: rotation matrices, axis-angle, rotation vectors, scalar-last order, scipy.

Quaternions are the last axis of a float array, scalar first ``(w, x, y, z)``.
Every function accepts any leading shape, keeps float32 as float32 (other real
input becomes float64) and never modifies its inputs. ``to_*`` functions
accept quaternions that are not unit (they describe the rotation of ``q/|q|``)
but not zero ones; ``from_*`` functions return unit quaternions.

``to_xyzw``/``from_xyzw`` and ``to_scipy``/``from_scipy`` are the only doors to
the scalar-last world (scipy, glTF, Eigen's storage order).
"""

from __future__ import annotations

from math import pi
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _jit
from ._dispatch import dask_dispatch
from ._validate import (
    IndexedMessage,
    apart,
    broadcast_rows,
    float_array,
    output,
    raise_zero_norm,
    ready_lists,
    ready_rows,
)
from .kernels import convert as k
from .kernels import scalar

__all__ = [
    "from_axis_angle",
    "from_matrix",
    "from_rotvec",
    "from_scipy",
    "from_xyzw",
    "to_axis_angle",
    "to_matrix",
    "to_rotvec",
    "to_scipy",
    "to_xyzw",
]


def to_matrix(q: ArrayLike, *, out: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
    """Rotation matrices of quaternions.

    The columns of ``R`` are the rotated coordinate axes, so
    ``R @ v == rotate(q, v)`` and ``to_matrix(multiply(p, q)) ==
    to_matrix(p) @ to_matrix(q)``. The matrix is built with the scale
    ``2 / |q|²`` instead of ``2``, so a quaternion that is unit only to rounding
    (or not at all) still gives an orthogonal matrix: that of ``q / |q|``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions ``(w, x, y, z)``; a zero one is a ``ValueError``
        naming its index. NaN rows give NaN matrices.
    out : ndarray, shape (..., 3, 3), optional
        Where to write the result: C-contiguous, the result's dtype (a ``q``
        that overlaps it is copied first, as NumPy does).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> quarter_turn_z = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    >>> qb.to_matrix(quarter_turn_z).round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    >>> qb.to_matrix([2.0, 0.0, 0.0, 0.0])     # not unit: the rotation of q/|q|
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    n = ready_rows(q) if out is None else -1
    if n < 0 and out is None:
        q, _, n = ready_lists(q)
    if n >= 0:  # nothing to coerce or reshape: straight to the kernel
        if TYPE_CHECKING:  # ready_rows / ready_lists give n >= 0 for float ndarrays only
            assert isinstance(q, np.ndarray)
        dt = q.dtype
        run = k.to_matrix.entries.get(dt) if n < _jit.PARALLEL_THRESHOLD else None
        run = run or k.to_matrix(n, dt)
        if q.ndim == 2:
            out = np.empty((n, 3, 3), dt)
            zeros = run(q, out)
        else:
            out = np.empty((3, 3), dt)
            zeros = run(q[None], out[None])
        if zeros:
            raise_zero_norm(q, "q", "a rotation matrix needs a non-zero quaternion")
        return out
    return _to_matrix(q, out=out)


@dask_dispatch(public=to_matrix)
def _to_matrix(q: ArrayLike, *, out: NDArray[np.floating] | None = None) -> NDArray[np.floating]:
    """:func:`to_matrix` for every input its small-call path does not take."""
    q = float_array(q, "q")
    flat = q.reshape(-1, 4)
    res = output(out, (*q.shape[:-1], 3, 3), q.dtype)
    dest = res.reshape(-1, 3, 3)
    if out is not None:  # `q` overlapping `out` (never the same view): copied first
        (flat,) = apart(dest, flat)
    if k.to_matrix(flat.shape[0])(flat, dest):
        raise_zero_norm(q, "q", "a rotation matrix needs a non-zero quaternion")
    return res


@dask_dispatch
def from_matrix(m: ArrayLike) -> NDArray[np.floating]:
    """Unit quaternions (``w >= 0``) of rotation matrices.

    The method is Shepperd's, as refined by Markley: of the trace and the three
    diagonal terms, the largest picks which quaternion component is computed
    from a sum (it is then at least 1/2 in size) and the other three come from
    sums and differences of off-diagonal terms. No square root of a near-zero
    number is taken, so every rotation, 180° turns included, keeps full
    accuracy and its signs. (Square roots of diagonal terms alone,
    ``w = sqrt(1 + trace) / 2`` and ``x = sqrt((M00 + 1 - 2w²) / 2)`` and so
    on, cannot recover the signs of ``x, y, z`` and divide rounding errors by
    a vanishing ``w`` near 180°: they fail there.)

    The input is assumed orthogonal to rounding. It is first divided by its
    RMS column length ``|m|_F / sqrt(3)``, so a uniformly scaled rotation
    ``s R`` (``s > 0``, from about 1e-100 to 1e100) gives the quaternion of
    ``R``. A matrix that is not orthogonal (sheared,
    perturbed) gives Markley's approximation, not the nearest rotation:
    ``scipy``'s ``Rotation.from_matrix`` first projects such a matrix onto
    SO(3) by an SVD. For ``m = R + E`` with random Gaussian ``E`` of size
    ``δ`` per entry, the two answers differ by a rotation angle of about
    ``0.5 δ`` on average and at most about ``2.5 δ`` (measured on 20,000
    random rotations for δ from 1e-8 to 1e-2); project first (``U @ Vt`` of
    ``np.linalg.svd``) if that matters.

    Parameters
    ----------
    m : array_like, shape (..., 3, 3)
        Rotation matrices (columns are the rotated axes). A matrix with
        determinant <= 0 (a reflection, or singular) is a ``ValueError`` naming
        its index; NaN matrices give NaN quaternions.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions ``(w, x, y, z)`` with ``w >= 0``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> half_turn_x = np.diag([1.0, -1.0, -1.0])
    >>> qb.from_matrix(half_turn_x)
    array([0., 1., 0., 0.])
    >>> quarter_turn_z = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    >>> qb.from_matrix(quarter_turn_z) ** 2
    array([0.5, 0. , 0. , 0.5])
    >>> qb.from_matrix(np.diag([1.0, 1.0, -1.0]))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: `m` has a matrix with determinant <= 0 (got -1.0): ...
    """
    m = float_array(m, "m", (3, 3))
    flat = m.reshape(-1, 3, 3)
    out = np.empty((*m.shape[:-2], 4), dtype=m.dtype)
    if k.from_matrix(flat.shape[0])(flat, out.reshape(-1, 4)):
        i = k.first_nonpositive_det(flat)
        index = None
        if m.ndim > 2:
            index = tuple(int(j) for j in np.unravel_index(i, m.shape[:-2]))
        det = float(scalar.det3(*flat[i].ravel()))  # the kernel's formula, in its dtype
        raise IndexedMessage(
            f"`m` has a matrix with determinant <= 0 (got {det!r})",
            index,
            ": a rotation matrix has determinant +1; reflections and singular matrices have "
            "no quaternion.",
            "m",
        ).error()
    return out


@dask_dispatch
def to_axis_angle(q: ArrayLike) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
    """Unit rotation axes and angles in [0, π].

    The angle is ``2 atan2(|v|, |w|)`` with ``v = (x, y, z)``: it has full
    relative accuracy at every angle, where ``2 acos(w)`` loses half the
    digits near 0 and 360° (``|w|`` near 1; and it needs ``|q| = 1`` exactly). The axis is
    ``v / |v|``, negated when ``w < 0`` so that the angle stays in [0, π]: the
    scale that divides ``v`` is its norm ``sqrt(x² + y² + z²)``, not
    ``x² + y² + z²``. Both are scale invariant, so
    ``q`` need not be unit. The identity (``v = 0``) has no axis: it gives the
    axis ``(1, 0, 0)`` and the angle 0. A turn of exactly 180° (``w == 0``)
    has two axes, ``±n``: the one whose first non-zero component is positive
    is returned (scipy's canonical choice).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions ``(w, x, y, z)``; a zero one is a ``ValueError``
        naming its index.

    Returns
    -------
    axis : ndarray, shape (..., 3)
        Unit vectors.
    angle : ndarray, shape (...)
        Radians in [0, π].

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> axis, angle = qb.to_axis_angle([np.cos(0.3), 0, np.sin(0.3), 0])
    >>> axis, angle
    (array([0., 1., 0.]), array(0.6))
    >>> axis, angle = qb.to_axis_angle([[-1.0, 0, 0, 0], [0.0, 0, 0, 5.0]])
    >>> axis
    array([[1., 0., 0.],
           [0., 0., 1.]])
    >>> angle / np.pi
    array([0., 1.])
    """
    q = float_array(q, "q")
    flat = q.reshape(-1, 4)
    axis = np.empty((*q.shape[:-1], 3), dtype=q.dtype)
    angle = np.empty(q.shape[:-1], dtype=q.dtype)
    if k.to_axis_angle(flat.shape[0])(flat, axis.reshape(-1, 3), angle.reshape(-1)):
        raise_zero_norm(q, "q", "the identity is the only rotation without an axis")
    return axis, angle


@dask_dispatch
def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> NDArray[np.floating]:
    """Unit quaternions ``(cos(θ/2), sin(θ/2) a)`` of rotations by ``angle`` about ``axis``.

    Axes need not be unit: ``a = axis / |axis|``. A zero axis gives the
    identity (no axis, no rotation). Any real angle
    works, negative ones turning the other way; angles take the dtype of
    ``axis``. The leading shapes of ``axis`` and ``angle`` broadcast.

    Parameters
    ----------
    axis : array_like, shape (..., 3)
    angle : array_like, shape (...)
        Radians.

    Returns
    -------
    ndarray, shape (broadcast(...), 4)
        Unit quaternions ``(w, x, y, z)``; ``w < 0`` when ``|angle| > π``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> qb.from_axis_angle([0, 0, 2], np.pi / 2) ** 2
    array([0.5, 0. , 0. , 0.5])
    >>> qb.from_axis_angle([1, 0, 0], [0.0, np.pi]).round(12)
    array([[1., 0., 0., 0.],
           [0., 1., 0., 0.]])
    >>> qb.from_axis_angle([0, 0, 0], 1.0)
    array([1., 0., 0., 0.])
    """
    axis = float_array(axis, "axis", (3,))
    angle = float_array(angle, "angle", (), dtype=axis.dtype)
    shape, (af, tf) = broadcast_rows(((axis, 1), (angle, 0)), ("axis", "angle"))
    out = np.empty((*shape, 4), dtype=axis.dtype)
    flat = out.reshape(-1, 4)
    k.from_axis_angle(flat.shape[0])(af, tf, flat)
    return out


@dask_dispatch
def to_rotvec(q: ArrayLike, *, degrees: bool = False) -> NDArray[np.floating]:
    """Rotation vectors: the unit axis times the angle in [0, π].

    The same axis and angle as :func:`to_axis_angle` (``2 atan2(|v|, |w|)``,
    the axis of ``-q`` when ``w < 0``, scipy's choice of ``±n`` at exactly
    180°), so the identity is the zero vector.
    ``q`` need not be unit. Matches ``scipy``'s ``Rotation.as_rotvec``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions ``(w, x, y, z)``; a zero one is a ``ValueError``
        naming its index.
    degrees : bool, default False
        Give the length of the vectors in degrees instead of radians.

    Returns
    -------
    ndarray, shape (..., 3)

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> qb.to_rotvec([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]) / np.pi
    array([0. , 0. , 0.5])
    >>> qb.to_rotvec([[0, 1, 0, 0], [-1, 0, 0, 0]], degrees=True)
    array([[180.,   0.,   0.],
           [  0.,   0.,   0.]])
    """
    q = float_array(q, "q")
    flat = q.reshape(-1, 4)
    out = np.empty((*q.shape[:-1], 3), dtype=q.dtype)
    scale = 180.0 / pi if degrees else 1.0
    if k.to_rotvec(flat.shape[0])(flat, scale, out.reshape(-1, 3)):
        raise_zero_norm(q, "q", "a rotation vector needs a non-zero quaternion")
    return out


@dask_dispatch
def from_rotvec(r: ArrayLike, *, degrees: bool = False) -> NDArray[np.floating]:
    """Unit quaternions of rotation vectors (axis times angle).

    ``(cos(θ/2), sin(θ/2) r / θ)`` with ``θ = |r|``; below 1e-3 rad a series
    replaces ``sin(θ/2) / θ``, so tiny and zero vectors are exact (zero gives
    the identity). Any length works; ``w < 0`` when ``θ > π``. Matches
    ``scipy``'s ``Rotation.from_rotvec``.

    Parameters
    ----------
    r : array_like, shape (..., 3)
    degrees : bool, default False
        Read the length of the vectors in degrees instead of radians.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions ``(w, x, y, z)``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> qb.from_rotvec([0, 0, np.pi / 2]) ** 2
    array([0.5, 0. , 0. , 0.5])
    >>> qb.from_rotvec([[180, 0, 0], [0, 0, 0]], degrees=True).round(12)
    array([[0., 1., 0., 0.],
           [1., 0., 0., 0.]])
    """
    r = float_array(r, "r", (3,))
    flat = r.reshape(-1, 3)
    out = np.empty((*r.shape[:-1], 4), dtype=r.dtype)
    scale = pi / 180.0 if degrees else 1.0
    args = flat, scale, out.reshape(-1, 4)
    if k.from_rotvec(flat.shape[0])(*args):  # half angles beyond the fast range (rare)
        k.from_rotvec_libm(flat.shape[0])(*args)
    return out


@dask_dispatch
def to_xyzw(q: ArrayLike) -> NDArray[np.floating]:
    """Reorder scalar-first ``(w, x, y, z)`` quaternions to scalar-last ``(x, y, z, w)``.

    The order of ``scipy`` (without ``scalar_first=True``), glTF and Eigen's
    storage. No normalization. The result is a new C-contiguous array.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.to_xyzw([1.0, 2.0, 3.0, 4.0])
    array([2., 3., 4., 1.])
    """
    q = float_array(q, "q")
    out = np.empty_like(q)
    out[..., :3] = q[..., 1:]
    out[..., 3] = q[..., 0]
    return out


@dask_dispatch
def from_xyzw(a: ArrayLike) -> NDArray[np.floating]:
    """Reorder scalar-last ``(x, y, z, w)`` quaternions to scalar-first ``(w, x, y, z)``.

    The inverse of :func:`to_xyzw`. No normalization. The result is a new
    C-contiguous array.

    Parameters
    ----------
    a : array_like, shape (..., 4)
        Quaternions ``(x, y, z, w)`` as stored by scipy, glTF or Eigen.

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> import quatbatch as qb
    >>> qb.from_xyzw([2.0, 3.0, 4.0, 1.0])
    array([1., 2., 3., 4.])
    """
    a = float_array(a, "a")
    out = np.empty_like(a)
    out[..., 0] = a[..., 3]
    out[..., 1:] = a[..., :3]
    return out


def _rotation_class(func: str) -> Any:
    try:
        from scipy.spatial.transform import Rotation
    except ImportError:
        raise ImportError(
            f"`{func}` needs scipy, which is not installed: pip install quatbatch[scipy]"
        ) from None
    return Rotation


def to_scipy(q: ArrayLike) -> Any:
    """A ``scipy.spatial.transform.Rotation`` holding the rotations of ``q``.

    A quaternion of shape ``(4,)`` gives a single rotation, ``(N, 4)`` a stack
    of ``N``; more leading axes need scipy >= 1.16 (the Rotation then has that
    shape). scipy normalizes ``q``; a zero quaternion is a ``ValueError``
    naming its index. Needs scipy (``pip install quatbatch[scipy]``).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Non-zero quaternions ``(w, x, y, z)``.

    Returns
    -------
    scipy.spatial.transform.Rotation

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> r = qb.to_scipy([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    >>> r.as_rotvec() / np.pi
    array([0. , 0. , 0.5])
    """
    rotation = _rotation_class("to_scipy")
    q = float_array(q, "q")
    if not np.all(np.any(q != 0, axis=-1)):
        raise_zero_norm(q, "q", "a rotation needs a non-zero quaternion")
    if q.ndim > 2 and not hasattr(rotation, "shape"):
        raise ValueError(
            f"Expected `q` to have shape (4,) or (N, 4) for this scipy version "
            f"(multi-dimensional Rotation needs scipy >= 1.16), got {q.shape}."
        )
    return rotation.from_quat(q, scalar_first=True)


def from_scipy(rotation: Any) -> NDArray[np.floating]:
    """Scalar-first quaternions ``(w, x, y, z)`` of a ``scipy`` ``Rotation``.

    The result has the Rotation's shape plus the quaternion axis: ``(4,)`` for
    a single rotation, ``(N, 4)`` for a stack (and ``(*shape, 4)`` for the
    multi-dimensional Rotations of scipy >= 1.16). The sign is scipy's (no
    canonicalization), the dtype scipy's (float64). Needs scipy.

    Parameters
    ----------
    rotation : scipy.spatial.transform.Rotation

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions ``(w, x, y, z)``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> from scipy.spatial.transform import Rotation
    >>> qb.from_scipy(Rotation.from_rotvec([0, 0, np.pi / 2])) ** 2
    array([0.5, 0. , 0. , 0.5])
    >>> qb.from_scipy(Rotation.identity(2))
    array([[1., 0., 0., 0.],
           [1., 0., 0., 0.]])
    """
    cls = _rotation_class("from_scipy")
    if not isinstance(rotation, cls):
        raise TypeError(
            "Expected `rotation` to be a scipy.spatial.transform.Rotation, "
            f"got {type(rotation).__name__}."
        )
    return np.array(rotation.as_quat(scalar_first=True), order="C")
