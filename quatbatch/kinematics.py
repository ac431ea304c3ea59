"""Skeletons and motion: the Euler filter, forward kinematics, angular velocity.

Quaternions are the last axis of a float array, scalar first ``(w, x, y, z)``.
Frames (time samples) are the first axis unless a function says otherwise.
Every function keeps float32 as float32 (other real input becomes float64),
accepts any memory layout and never modifies its inputs.
"""

from __future__ import annotations

from math import pi, prod
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._parents import parents_problem, topological_order
from ._validate import (
    asarray,
    broadcast_rows,
    check_axis,
    float_array,
    raise_zero_norm,
    same_dtype,
    time_order_problem,
)
from .euler import _check_seq
from .kernels import kinematics as k

__all__ = ["angular_velocity", "forward_kinematics", "integrate_angular_velocity", "unwrap_euler"]


# --------------------------------------------------------------------------- helpers


def _check_frame(frame: Any) -> bool:
    """Return True for the body frame, False for the world frame."""
    if not isinstance(frame, str) or frame not in ("world", "body"):
        raise ValueError(f"Expected `frame` to be 'world' or 'body', got {frame!r}.")
    return frame == "body"


def checked_parents(parents: Any, n_joints: int) -> np.ndarray:
    """``parents`` as int64, checked: in range, no joint its own parent, no cycle.

    The errors name the arguments of :func:`forward_kinematics` (``parents``,
    one entry per joint of ``local_rotations``); :class:`quatbatch.skeleton.Skeleton`
    checks its own ``parents`` with it too.
    """
    arr = asarray(parents, "parents")  # (ragged lists and masked values refused by name)
    if arr.dtype.kind not in "iu":
        raise TypeError(f"Expected `parents` to be an array of integers, got dtype {arr.dtype}.")
    if arr.shape != (n_joints,):
        raise ValueError(
            f"Expected `parents` to have shape ({n_joints},), one entry per joint of "
            f"`local_rotations`, got {arr.shape}."
        )
    arr = arr.astype(np.int64)
    bad = parents_problem(arr)
    if bad is None:
        return arr
    if bad.kind == "range":
        raise ValueError(
            f"Expected `parents` entries in [-1, {n_joints - 1}] (-1 for a root), "
            f"got parents[{bad.joint}] = {bad.parent}."
        )
    if bad.kind == "self":
        raise ValueError(f"`parents[{bad.joint}]` = {bad.joint}: a joint cannot be its own parent.")
    joints = " -> ".join(str(c) for c in bad.cycle)
    raise ValueError(f"`parents` has a cycle: {joints}; a skeleton must be a forest.")


# --------------------------------------------------------------------------- public


def unwrap_euler(
    angles: ArrayLike, seq: str, *, axis: int = 0, degrees: bool = False
) -> NDArray[np.floating]:
    """The Euler filter: remove ±180° and ±360° jumps from Euler angle curves.

    Every rotation has, besides 2π shifts of each angle, a second Euler triple:
    ``(a + π, π − b, c + π)`` for the asymmetric sequences (``"xyz"``, ``"ZYX"``,
    …) and ``(a + π, −b, c + π)`` for the symmetric ones (``"zxz"``, …).
    Decomposers such as :func:`to_euler` or scipy's ``as_euler`` return angles
    wrapped to a principal range, so a smooth motion comes back with jumps.
    Walking along ``axis``, this function replaces each frame by the equivalent
    triple (either solution, each angle shifted by any multiple of 2π) closest
    to the previous *filtered* frame, in the sum of absolute differences — the
    filter of Blender and Maya. The first frame is kept as it is; every frame
    still encodes exactly the same rotation (up to the rounding of the shifts).

    Frames with a NaN or infinite angle are copied unchanged and skipped: the
    frame after them is filtered against the last finite one. At gimbal lock
    (middle angle at ±90° for asymmetric, 0 or 180° for symmetric sequences)
    the first and third angles are not separately defined; the filter does not
    redistribute them.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Euler angles, the last axis in the order of ``seq``; at least one
        leading axis (the frames).
    seq : str
        Euler sequence, as in :func:`from_euler` and scipy: three of ``"xyz"``
        (extrinsic) or of ``"XYZ"`` (intrinsic), consecutive axes different.
        The filter depends only on whether the sequence is symmetric.
    axis : int, default 0
        The frame axis, among the leading axes of ``angles``; the filter runs
        independently along it for every other index.
    degrees : bool, default False
        Angles in degrees (shifts are then exact multiples of 360).

    Returns
    -------
    ndarray, shape (..., 3)
        Filtered angles, same shape and dtype as ``angles``.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> wrapped = [[170, 0, 0], [-175, 0, 0], [-160, 0, 0]]   # one turn about x
    >>> qb.unwrap_euler(wrapped, "xyz", degrees=True)
    array([[170.,   0.,   0.],
           [185.,   0.,   0.],
           [200.,   0.,   0.]])

    Pitch past 90° makes a decomposer switch to the other solution; the filter
    switches back:

    >>> qb.unwrap_euler([[0, 80, 0], [180, 80, 180]], "ZYX", degrees=True)
    array([[  0.,  80.,   0.],
           [  0., 100.,   0.]])
    """
    first, _, last, _ = _check_seq(seq, angles)  # the Euler module's rules and messages
    symmetric = first == last
    a = float_array(angles, "angles", (3,))
    if a.ndim < 2:
        raise ValueError(
            f"Expected `angles` to have shape (..., 3) with at least one frame axis, got {a.shape}."
        )
    ax = check_axis(axis, a.ndim - 1)
    lead = a.shape[:-1]
    grid = a.reshape(prod(lead[:ax]), lead[ax], prod(lead[ax + 1 :]), 3)
    out = np.empty_like(grid)
    full = a.dtype.type(360.0 if degrees else 2.0 * pi)
    half = a.dtype.type(180.0 if degrees else pi)
    columns = grid.shape[0] * grid.shape[2]
    k.unwrap_euler(grid.size // 3)(grid, full, half, symmetric, out, 0, columns)
    return out.reshape(a.shape)


@overload
def forward_kinematics(
    local_rotations: ArrayLike,
    parents: ArrayLike,
    *,
    offsets: None = None,
    root_positions: ArrayLike | None = None,
) -> NDArray[np.floating]: ...
@overload
def forward_kinematics(
    local_rotations: ArrayLike,
    parents: ArrayLike,
    *,
    offsets: ArrayLike,
    root_positions: ArrayLike | None = None,
) -> tuple[NDArray[np.floating], NDArray[np.floating]]: ...
def forward_kinematics(
    local_rotations: ArrayLike,
    parents: ArrayLike,
    *,
    offsets: ArrayLike | None = None,
    root_positions: ArrayLike | None = None,
) -> NDArray[np.floating] | tuple[NDArray[np.floating], NDArray[np.floating]]:
    """Global joint rotations (and positions) of a skeleton, frame by frame.

    ``global[j] = global[parents[j]] · local[j]`` (Hamilton product: the local
    rotation is applied first, in the parent's frame), and with ``offsets``
    ``pos[j] = pos[parents[j]] + rotate(global[parents[j]], offsets[j])``; a
    root (``parents[j] == -1``) has ``global = local`` and
    ``pos = root_positions + offsets[j]``. This is the BVH / glTF convention:
    an offset is where the joint sits in its parent's frame.

    The joints may come in any order whose parents form a forest: an order in
    which parents precede children is used as it is; any other is sorted once
    (by depth) before the kernel runs. No renormalization: unit local
    rotations give unit global ones to rounding.

    Parameters
    ----------
    local_rotations : array_like, shape (F, J, 4)
        Local rotation of each joint in each frame, relative to its parent.
        More leading axes are allowed, ``(..., J, 4)``; they broadcast with
        those of ``offsets`` and ``root_positions``.
    parents : array_like of int, shape (J,)
        Parent index of each joint, ``-1`` for a root.
    offsets : array_like, shape (J, 3), optional
        Position of each joint in its parent's frame (for a root: relative to
        ``root_positions``). Given, positions are computed too.
    root_positions : array_like, shape (F, 3), optional
        Translation of the roots per frame (BVH's root position channels);
        zeros when left out. Needs ``offsets``.

    Returns
    -------
    rotations : ndarray, shape (F, J, 4)
        Global rotations (joint frame to world).
    positions : ndarray, shape (F, J, 3)
        Global joint positions; returned (as the second item of a tuple) only
        when ``offsets`` is given.

    Raises
    ------
    ValueError
        A parent out of ``[-1, J - 1]``, a joint that is its own parent, a
        cycle, or a zero-norm local rotation.

    Examples
    --------
    A two-bone arm: the shoulder turns 90° about z, the elbow another 90°.

    >>> import numpy as np, quatbatch as qb
    >>> c = np.cos(np.pi / 4)
    >>> local = [[[c, 0, 0, c], [c, 0, 0, c], [1, 0, 0, 0]]]      # one frame, 3 joints
    >>> rot, pos = qb.forward_kinematics(local, [-1, 0, 1],
    ...                                  offsets=[[0, 0, 0], [1, 0, 0], [1, 0, 0]])
    >>> rot[0, 2].round(12)                   # 180° about z
    array([0., 0., 0., 1.])
    >>> pos[0].round(12) + 0.0
    array([[ 0.,  0.,  0.],
           [ 0.,  1.,  0.],
           [-1.,  1.,  0.]])
    """
    rot = float_array(local_rotations, "local_rotations")
    if rot.ndim < 2:
        raise ValueError(f"Expected `local_rotations` to have shape (F, J, 4), got {rot.shape}.")
    nj = rot.shape[-2]
    par = checked_parents(parents, nj)
    order = topological_order(par)
    if offsets is None:
        if root_positions is not None:
            raise ValueError("`root_positions` needs `offsets`: positions are computed from them.")
        shape, (rf,) = broadcast_rows(((rot, 2),), ("local_rotations",))
        out_rot = np.empty((*shape, nj, 4), dtype=rot.dtype)
        dummy_off = np.zeros((1, nj, 3), dtype=rot.dtype)
        dummy_root = np.zeros((1, 3), dtype=rot.dtype)
        out_pos = np.empty((0, nj, 3), dtype=rot.dtype)
        fr = out_rot.reshape(prod(shape), nj, 4)
        if k.forward_kinematics(fr.shape[0] * nj)(
            rf, order, par, dummy_off, dummy_root, fr, out_pos
        ):
            raise_zero_norm(rot, "local_rotations", "a joint rotation must be non-zero")
        return out_rot
    off = float_array(offsets, "offsets", (3,))
    if off.ndim < 2 or off.shape[-2] != nj:
        raise ValueError(
            f"Expected `offsets` to have shape ({nj}, 3), one row per joint, got {off.shape}."
        )
    if root_positions is None:
        root = np.zeros((3,), dtype=off.dtype)
    else:
        root = float_array(root_positions, "root_positions", (3,))
    rot, off, root = same_dtype(rot, off, root)
    shape, (rf, of, pf) = broadcast_rows(
        ((rot, 2), (off, 2), (root, 1)), ("local_rotations", "offsets", "root_positions")
    )
    out_rot = np.empty((*shape, nj, 4), dtype=rot.dtype)
    out_pos = np.empty((*shape, nj, 3), dtype=rot.dtype)
    fr = out_rot.reshape(prod(shape), nj, 4)
    fp = out_pos.reshape(prod(shape), nj, 3)
    if k.forward_kinematics(fr.shape[0] * nj)(rf, order, par, of, pf, fr, fp):
        raise_zero_norm(rot, "local_rotations", "a joint rotation must be non-zero")
    return out_rot, out_pos


def _times(times: Any, n: int) -> np.ndarray:
    t = float_array(times, "times", (), dtype=np.float64)
    shape = t.shape
    if shape != (n,):
        raise ValueError(
            f"Expected `times` to have shape ({n},), one time per frame of `q`, got {shape}."
        )
    if n and time_order_problem(t) is not None:
        raise ValueError("Expected `times` to be strictly increasing (and not NaN).")
    return t


def angular_velocity(
    times: ArrayLike, q: ArrayLike, *, frame: str = "world"
) -> NDArray[np.floating]:
    """Angular velocity of a sampled rotation track, by central differences.

    With ``log`` the rotation vector of the shortest arc (angle in [0, π], so
    the sign of each quaternion does not matter):

    - world frame: ``ω_k = log(q[k+1] · q[k-1]⁻¹) / (t[k+1] − t[k-1])``, the
      angular velocity expressed in the fixed (world) axes;
    - body frame: ``ω_k = log(q[k-1]⁻¹ · q[k+1]) / (t[k+1] − t[k-1])``, in the
      rotating (body) axes;

    and one-sided differences over ``[t0, t1]`` and ``[t_{K-2}, t_{K-1}]`` at
    the two ends. A rotation at constant angular velocity gives it exactly.
    On smooth motion the error is O(h²) for uniform steps ``h`` (O(h) at the
    ends and where consecutive steps differ); the rotation between
    ``q[k-1]`` and ``q[k+1]`` must be below 180° (no aliasing).

    Parameters
    ----------
    times : array_like, shape (K,)
        Sample times in seconds, strictly increasing. Differences are taken in
        float64 whatever the dtype of ``q``.
    q : array_like, shape (K, ..., 4)
        Rotations, the first axis is time; ``K >= 2``. Need not be unit (each
        is the rotation of ``q / |q|``), but non-zero.
    frame : {"world", "body"}, default "world"

    Returns
    -------
    ndarray, shape (K, ..., 3)
        Angular velocity in rad/s, in the dtype of ``q``.

    Examples
    --------
    A quarter turn per second about z, sampled at uneven times:

    >>> import numpy as np, quatbatch as qb
    >>> t = np.array([0.0, 0.1, 0.3, 0.4])
    >>> q = np.stack([np.cos(np.pi / 4 * t), 0 * t, 0 * t, np.sin(np.pi / 4 * t)], axis=-1)
    >>> qb.angular_velocity(t, q).round(12) + 0.0
    array([[0.      , 0.      , 1.570796],
           [0.      , 0.      , 1.570796],
           [0.      , 0.      , 1.570796],
           [0.      , 0.      , 1.570796]])
    """
    body = _check_frame(frame)
    qa = float_array(q, "q")
    if qa.ndim < 2:
        raise ValueError(
            f"Expected `q` to have shape (K, ..., 4) with a time axis, got {qa.shape}."
        )
    nk = qa.shape[0]
    if nk < 2:
        raise ValueError(f"Expected `q` to have at least 2 samples along axis 0, got {nk}.")
    t = _times(times, nk)
    qf = qa.reshape(nk, -1, 4)
    out = np.empty((*qa.shape[:-1], 3), dtype=qa.dtype)
    of = out.reshape(nk, -1, 3)
    rows = of.shape[0] * of.shape[1]
    if k.angular_velocity(rows)(t, qf, body, of, 0, rows):
        raise_zero_norm(qa, "q", "angular velocity needs non-zero quaternions")
    return out


def integrate_angular_velocity(
    q0: ArrayLike, omega: ArrayLike, dt: ArrayLike, *, frame: str = "world"
) -> NDArray[np.floating]:
    """Integrate piecewise-constant angular velocity into a rotation track.

    The incremental update, free of gimbal lock: each step's
    rotation ``exp(ω_k dt_k)`` (the unit quaternion of the rotation vector
    ``ω_k dt_k``) is composed exactly,

    - world frame (``ω`` in fixed axes): ``q[k+1] = exp(ω_k dt_k) · q[k]``;
    - body frame (``ω`` in the rotating axes): ``q[k+1] = q[k] · exp(ω_k dt_k)``
      (post-multiplication).

    No renormalization: ``|q[k]| = |q0|`` to rounding (the drift grows like
    the number of steps times eps). :func:`angular_velocity` on the result gives
    back a constant ``ω`` exactly. ``dt`` may be negative (integrating back).

    Parameters
    ----------
    q0 : array_like, shape (..., 4)
        Initial rotations, non-zero (normally unit).
    omega : array_like, shape (K, ..., 3)
        Angular velocity in rad/s during each of the ``K`` steps; its leading
        axes after the first broadcast with those of ``q0``.
    dt : float or array_like, shape (K,)
        Step durations in seconds, one for all steps or one per step.
    frame : {"world", "body"}, default "world"

    Returns
    -------
    ndarray, shape (K + 1, ..., 4)
        ``q0`` followed by the rotation after each step.

    Examples
    --------
    Two steps of half a second at π rad/s about x: a quarter turn each.

    >>> import numpy as np, quatbatch as qb
    >>> qb.integrate_angular_velocity([1, 0, 0, 0], [[np.pi, 0, 0], [np.pi, 0, 0]], 0.5).round(12)
    array([[1.        , 0.        , 0.        , 0.        ],
           [0.70710678, 0.70710678, 0.        , 0.        ],
           [0.        , 1.        , 0.        , 0.        ]])
    """
    body = _check_frame(frame)
    qa = float_array(q0, "q0")
    w = float_array(omega, "omega", (3,))
    if w.ndim < 2:
        raise ValueError(
            f"Expected `omega` to have shape (K, ..., 3) with a step axis, got {w.shape}."
        )
    qa, w = same_dtype(qa, w)
    nk = w.shape[0]
    d = float_array(dt, "dt", (), dtype=qa.dtype)
    dshape = d.shape
    if dshape not in ((), (nk,)):
        raise ValueError(
            f"Expected `dt` to be a scalar or have shape ({nk},), one per step of `omega`, "
            f"got {dshape}."
        )
    d = d.reshape(-1)
    try:
        shape = np.broadcast_shapes(qa.shape[:-1], w.shape[1:-1])
    except ValueError:
        raise ValueError(
            f"Leading shapes do not broadcast: `q0` {qa.shape}, `omega` {w.shape} "
            "(after its step axis)."
        ) from None
    n = prod(shape)
    if qa.shape[:-1] == shape:
        qf = qa.reshape(n, 4)
    elif qa.size == 4:
        qf = qa.reshape(1, 4)
    else:
        qf = np.ascontiguousarray(np.broadcast_to(qa, (*shape, 4))).reshape(n, 4)
    if w.shape[1:-1] == shape:
        wf = w.reshape(nk, n, 3)
    elif prod(w.shape[1:-1]) == 1:
        wf = w.reshape(nk, 1, 3)
    else:
        wf = np.ascontiguousarray(np.broadcast_to(w, (nk, *shape, 3))).reshape(nk, n, 3)
    out = np.empty((nk + 1, *shape, 4), dtype=qa.dtype)
    of = out.reshape(nk + 1, n, 4)
    if k.integrate_angular_velocity(n * max(nk, 1))(qf, wf, d, body, of, 0, n):
        raise_zero_norm(qa, "q0", "the initial rotation must be non-zero")
    return out
