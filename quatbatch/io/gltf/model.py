"""The data model: channels, animations and scene nodes, as NumPy arrays.

Rotations are scalar first ``(w, x, y, z)`` here, glTF's ``(x, y, z, w)`` only
in the file. A channel samples itself with glTF's interpolation rules through
:mod:`quatbatch.tracks`, rotations and other paths alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ... import tracks as _tracks
from ..._validate import key_value_problem, time_order_problem

#: Target paths and the number of components of one key's value (weights: per morph target).
PATHS = {"rotation": 4, "translation": 3, "scale": 3, "weights": 1}
#: glTF interpolation names and the track sampler's names for them.
INTERPOLATIONS = {"STEP": "step", "LINEAR": "linear", "CUBICSPLINE": "cubic"}


@dataclass(eq=False)
class Channel:
    """One animated property of one node: keyframe times and values.

    Attributes
    ----------
    node : int
        Index of the target node in the file's ``nodes``.
    node_name : str or None
        The target node's ``name``, if it has one.
    path : {"rotation", "translation", "scale", "weights"}
    interpolation : {"STEP", "LINEAR", "CUBICSPLINE"}
    times : ndarray, shape (K,)
        Key times in seconds, strictly increasing.
    values : ndarray, shape (K, 4), (K, 3) or (K, M)
        Rotations as quaternions ``(w, x, y, z)`` exactly as stored (not
        renormalized), translations and scales as ``(x, y, z)``, weights of
        the ``M`` morph targets. Loaded arrays are float32, the storage type.
    in_tangents, out_tangents : ndarray, same shape as `values`, or None
        The CUBICSPLINE tangents ``a_k`` and ``b_k`` (in ``(w, x, y, z)``
        order for rotations); None for the other interpolations.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io.gltf import Channel
    >>> ch = Channel(0, "box", "translation", "LINEAR", np.array([0.0, 2.0]),
    ...              np.array([[0.0, 0.0, 0.0], [4.0, 2.0, 0.0]]))
    >>> ch.sample([-1.0, 0.5, 3.0])
    array([[0. , 0. , 0. ],
           [1. , 0.5, 0. ],
           [4. , 2. , 0. ]])
    """

    node: int
    node_name: str | None
    path: str
    interpolation: str
    times: NDArray[np.floating]
    values: NDArray[np.floating]
    in_tangents: NDArray[np.floating] | None = None
    out_tangents: NDArray[np.floating] | None = None

    def sample(self, t: ArrayLike) -> NDArray[np.floating]:
        """The channel's value at times `t`, with the glTF sampler semantics.

        Times before the first key or after the last clamp to the end keys. A
        time equal to a key gives that key's value. Rotations are sampled by
        :func:`quatbatch.tracks.sample` (STEP -> ``"step"``, LINEAR ->
        ``"linear"``, CUBICSPLINE -> ``"cubic"``), which returns unit
        quaternions (stored keys need not be unit), as the spec requires
        before a rotation is applied. Translation, scale and weights are
        interpolated componentwise by :func:`quatbatch.tracks.sample_components`
        (step, linear, or the cubic Hermite spline of the spec's Appendix C);
        NaN times give NaN rows.

        Parameters
        ----------
        t : array_like, shape (...)
            Times in seconds; converted to the dtype of `values`.

        Returns
        -------
        ndarray, shape (..., C)
            ``C`` = 4 for rotations ``(w, x, y, z)``, 3 for translation and
            scale, ``M`` for weights; the dtype of `values`.
        """
        times, values, a, b = checked_channel(self, "channel", stored=False)
        tt = np.asarray(t, dtype=values.dtype)
        sampler = _tracks.sample if self.path == "rotation" else _tracks.sample_components
        return sampler(
            times,
            values,
            tt,
            interpolation=INTERPOLATIONS[self.interpolation],
            in_tangents=a,
            out_tangents=b,
        )


@dataclass(eq=False)
class Animation:
    """A named set of channels (one glTF ``animations`` entry)."""

    name: str | None
    channels: list[Channel] = field(default_factory=list)


@dataclass(eq=False)
class Node:
    """One node of a new scene, for :func:`save_scene`.

    Attributes
    ----------
    name : str or None
    parent : int
        Index of the parent node in the list given to :func:`save_scene`
        (smaller than the node's own index), ``-1`` for a root of the scene.
    translation : array_like, shape (3,), optional
        The node's rest translation in its parent's frame (a BVH ``OFFSET``).
    rotation : array_like, shape (4,), optional
        Rest rotation, ``(w, x, y, z)`` (stored as glTF's ``(x, y, z, w)``).
    scale : array_like, shape (3,), optional
    camera : dict, optional
        A glTF camera object, e.g. ``{"type": "perspective", "perspective":
        {"yfov": 0.8, "znear": 0.05}}``; the node then holds that camera (it
        looks down its local -z axis, +y up).
    extras : dict, optional
        Stored as the node's ``extras`` (application data, JSON).
    mesh : int, optional
        The index of the node's mesh in the file it was read from
        (:func:`load_nodes` fills it in; :func:`save_scene` ignores it and
        writes its own bone meshes).
    skin : list of int, optional
        For a skinned mesh node read by :func:`load_nodes`: the indices of the
        nodes that are its skin's joints (ignored by :func:`save_scene`).
    """

    name: str | None = None
    parent: int = -1
    translation: ArrayLike | None = None
    rotation: ArrayLike | None = None
    scale: ArrayLike | None = None
    camera: dict[str, Any] | None = None
    extras: dict[str, Any] | None = None
    mesh: int | None = None
    skin: list[int] | None = None


def checked_channel(
    ch: Channel, where: str, *, stored: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Validate a channel's fields; return (times, values, in_tangents, out_tangents).

    With `stored` (for writing) also the rule of a file's keys, on the float32
    values a file holds: times, values and tangents finite (a float64 value
    beyond float32's range is refused too), rotation keys of non-zero norm
    (see :func:`check_keys`). Sampling (``stored=False``) leaves NaN keys to
    give NaN rows, as :func:`quatbatch.tracks.sample` does.
    """
    if ch.path not in PATHS:
        raise ValueError(f"{where}: `path` must be one of {sorted(PATHS)}, got {ch.path!r}.")
    if ch.interpolation not in INTERPOLATIONS:
        raise ValueError(
            f"{where}: `interpolation` must be one of {sorted(INTERPOLATIONS)}, "
            f"got {ch.interpolation!r}."
        )
    times = real_array(ch.times, f"{where}: `times`")
    values = real_array(ch.values, f"{where}: `values`")
    if times.ndim != 1 or times.shape[0] == 0:
        raise ValueError(f"{where}: `times` must have shape (K,) with K >= 1, got {times.shape}.")
    k = times.shape[0]
    width = PATHS[ch.path]
    if (
        values.ndim != 2
        or values.shape[0] != k
        or (ch.path != "weights" and values.shape[1] != width)
    ):
        want = f"({k}, M)" if ch.path == "weights" else f"({k}, {width})"
        raise ValueError(
            f"{where}: `values` of a {ch.path} channel must have shape {want}, got {values.shape}."
        )
    if time_order_problem(times) is not None:
        raise ValueError(f"{where}: `times` must be finite and strictly increasing.")
    a = b = None
    if ch.interpolation == "CUBICSPLINE":
        if ch.in_tangents is None or ch.out_tangents is None:
            raise ValueError(
                f"{where}: a CUBICSPLINE channel needs `in_tangents` and `out_tangents`."
            )
        a = real_array(ch.in_tangents, f"{where}: `in_tangents`")
        b = real_array(ch.out_tangents, f"{where}: `out_tangents`")
        for name, tan in (("in_tangents", a), ("out_tangents", b)):
            if tan.shape != values.shape:
                raise ValueError(
                    f"{where}: `{name}` must have the shape of `values` "
                    f"{values.shape}, got {tan.shape}."
                )
    if stored:
        check_keys(times, f"{where}: `times`", float32=True)
        for name, keys in (("values", values), ("in_tangents", a), ("out_tangents", b)):
            if keys is not None:
                rotation = ch.path == "rotation" and name == "values"
                check_keys(keys, f"{where}: `{name}`", rotation=rotation, float32=True)
    return times, values, a, b


def check_keys(
    keys: np.ndarray, where: str, what: str = "value", rotation: bool = False, float32: bool = False
) -> None:
    """Raise the ValueError for the first key of `keys` that a file cannot hold.

    The rule (:func:`quatbatch._validate.key_value_problem`): finite components
    and, for rotation values, a non-zero quaternion. `where` names the channel
    (and the file), `what` the kind of key (``"value"``, ``"in-tangent"``,
    ...). With `float32` the keys are checked as float32 (what a writer
    stores), so a float64 value beyond float32's range is refused as well.
    """
    checked = keys
    if float32 and keys.dtype != np.float32:
        with np.errstate(over="ignore", under="ignore"):
            checked = keys.astype(np.float32)
    problem = key_value_problem(checked, rotation)
    if problem is None:
        return
    kind, k = problem
    if kind == "zero norm":
        raise ValueError(
            f"{where} has a zero-norm quaternion at key {k}: a key must be a rotation."
        )
    row = np.reshape(checked[k], -1)
    value = float(np.reshape(keys[k], -1)[np.flatnonzero(~np.isfinite(row))[0]])
    beyond = ", beyond float32's range" if np.isfinite(value) else ""
    raise ValueError(
        f"{where} has a non-finite {what} at key {k} ({value!r}{beyond}): "
        "key values must be finite."
    )


def real_array(x: ArrayLike, what: str) -> NDArray[np.floating]:
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{what} must be a real array, got dtype {arr.dtype}.")
    if arr.dtype not in (np.float32, np.float64):
        arr = arr.astype(np.float64)
    return arr
