"""The one skeleton model: joints, parents, rest transforms, and what a pose is.

A :class:`Skeleton` is a forest of joints (every node of a glTF file, or the
joints and end sites of a BVH file) with each joint's name, parent, rest
translation, rotation ``(w, x, y, z)`` and scale, and a topological order
(parents first). The BVH <-> glTF bridges (:mod:`quatbatch.io.skeleton`),
compression (:mod:`quatbatch.compress`) and its world transforms read it. A
:class:`Pose` is every joint's local translation, rotation and scale at F
times; :func:`local_pose` samples animation channels
(:class:`quatbatch.io.gltf.Channel` objects whose ``node`` is a joint index)
into one, with the reader's sampling rules (the channel's own
:meth:`~quatbatch.io.gltf.Channel.sample`); a joint without a channel for a
path keeps its rest value. This module sits on the core's floor: it reads
nodes and channels by their attributes and imports nothing of ``io``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._parents import topological_order
from .kinematics import checked_parents

__all__ = ["Pose", "Skeleton", "local_pose"]


def _rest(x: Any, n: int, width: int, default: list[float], name: str) -> np.ndarray:
    if x is None:
        return np.tile(np.asarray(default, dtype=np.float64), (n, 1))
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"Expected `{name}` to be a real array, got dtype {arr.dtype}.")
    arr = arr.astype(np.float64)
    if arr.shape != (n, width) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"Expected `{name}` to be finite with shape ({n}, {width}), got {arr.shape}."
        )
    return arr


@dataclass(eq=False)
class Skeleton:
    """Joints, their parents and rest transforms (glTF's ``T * R * S`` per node).

    Parameters
    ----------
    parents : array_like of int, shape (J,)
        Parent of each joint, ``-1`` for a root; any order whose parents form
        a forest (a cycle is a ValueError).
    translation, scale : array_like, shape (J, 3), optional
        Rest translation (default 0) and scale (default 1).
    rotation : array_like, shape (J, 4), optional
        Rest rotation ``(w, x, y, z)``, normalized here (default identity).
    names : sequence of str, optional

    Attributes
    ----------
    order : ndarray of int64, shape (J,)
        The joints, each after its parent (``parents[j] < j``: ``0 .. J - 1``).
    n_joints : int

    Examples
    --------
    >>> from quatbatch.skeleton import Skeleton
    >>> arm = Skeleton([-1, 0, 1], translation=[[0, 0, 0], [1, 0, 0], [1, 0, 0]])
    >>> arm.n_joints, arm.order.tolist(), arm.children()
    (3, [0, 1, 2], [[1], [2], []])
    """

    if TYPE_CHECKING:  # the arguments as given, and the attributes __post_init__ makes of them

        def __init__(
            self,
            parents: ArrayLike,
            translation: ArrayLike | None = None,
            rotation: ArrayLike | None = None,
            scale: ArrayLike | None = None,
            names: Sequence[str | None] | None = None,
        ) -> None: ...

        parents: NDArray[np.int64]
        translation: NDArray[np.float64]
        rotation: NDArray[np.float64]
        scale: NDArray[np.float64]
        names: list[str | None]
    else:
        parents: NDArray[np.int64]
        translation: NDArray[np.float64] | None = None
        rotation: NDArray[np.float64] | None = None
        scale: NDArray[np.float64] | None = None
        names: Sequence[str | None] | None = None

    def __post_init__(self) -> None:
        arr = np.asarray(self.parents)
        if arr.ndim != 1:
            raise ValueError(f"Expected `parents` to have shape (J,), got {arr.shape}.")
        n = arr.shape[0]
        self.parents = checked_parents(arr, n)  # ValueError on a cycle
        self.order = topological_order(self.parents)
        self.translation = _rest(self.translation, n, 3, [0.0, 0.0, 0.0], "translation")
        rot = _rest(self.rotation, n, 4, [1.0, 0.0, 0.0, 0.0], "rotation")
        norm = np.linalg.norm(rot, axis=1, keepdims=True)
        if np.any(norm == 0.0):
            raise ValueError("Expected `rotation` to have no zero quaternion.")
        self.rotation = rot / norm
        self.scale = _rest(self.scale, n, 3, [1.0, 1.0, 1.0], "scale")
        self.names = list(self.names) if self.names is not None else [None] * n
        if len(self.names) != n:
            raise ValueError(f"Expected `names` to have {n} entries, got {len(self.names)}.")

    @property
    def n_joints(self) -> int:
        return int(self.parents.shape[0])

    def ancestors(self, j: int) -> list[int]:
        """`j` and its ancestors, `j` first."""
        out = [j]
        while self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return out

    def children(self) -> list[list[int]]:
        """Each joint's children, in joint order."""
        out: list[list[int]] = [[] for _ in range(self.n_joints)]
        for j, p in enumerate(self.parents.tolist()):
            if p >= 0:
                out[p].append(j)
        return out

    @classmethod
    def from_nodes(cls, nodes: Sequence[Any]) -> Skeleton:
        """The skeleton of a glTF node list (:func:`quatbatch.io.gltf.load_nodes`).

        Each :class:`quatbatch.io.gltf.Node` gives a joint its name, parent
        and rest transform (a None field: the default).
        """
        n = len(nodes)

        def field(name: str, default: list[float]) -> np.ndarray:
            rows = [default if getattr(nd, name) is None else getattr(nd, name) for nd in nodes]
            return np.asarray(rows, dtype=np.float64).reshape(n, len(default))

        return cls(
            np.array([nd.parent for nd in nodes], dtype=np.int64),
            translation=field("translation", [0.0, 0.0, 0.0]),
            rotation=field("rotation", [1.0, 0.0, 0.0, 0.0]),
            scale=field("scale", [1.0, 1.0, 1.0]),
            names=[nd.name for nd in nodes],
        )


@dataclass(eq=False)
class Pose:
    """Local transforms of every joint at F times.

    ``t`` (F, J, 3) translations, ``r`` (F, J, 4) unit rotations ``(w, x, y, z)``,
    ``s`` (F, J, 3) scales.
    """

    t: NDArray[np.float64]
    r: NDArray[np.float64]
    s: NDArray[np.float64]


def local_pose(skeleton: Skeleton, channels: Sequence[Any], times: ArrayLike) -> Pose:
    """Every joint's local translation, unit rotation and scale at `times` (float64).

    Channels are sampled with :meth:`quatbatch.io.gltf.Channel.sample` (the
    glTF rules, times in the channel's dtype, as a reader computes them);
    joints without a channel for a path keep their rest value; ``weights``
    channels are ignored (they do not move joints).

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io.gltf import Channel
    >>> from quatbatch.skeleton import Skeleton, local_pose
    >>> sk = Skeleton([-1, 0], translation=[[0, 0, 0], [1, 0, 0]])
    >>> move = Channel(0, None, "translation", "LINEAR", np.array([0.0, 1.0]),
    ...                np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    >>> local_pose(sk, [move], [0.5]).t[0].tolist()
    [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    """
    tt = np.asarray(times, dtype=np.float64).reshape(-1)
    f, n = tt.shape[0], skeleton.n_joints
    t = np.broadcast_to(skeleton.translation, (f, n, 3)).copy()
    r = np.broadcast_to(skeleton.rotation, (f, n, 4)).copy()
    s = np.broadcast_to(skeleton.scale, (f, n, 3)).copy()
    target = {"translation": t, "rotation": r, "scale": s}
    for c, ch in enumerate(channels):
        if ch.path == "weights":
            continue
        if not 0 <= int(ch.node) < n:
            raise ValueError(f"`channels[{c}]`: node {ch.node} is not a joint (J = {n}).")
        target[ch.path][:, ch.node] = ch.sample(tt)
    if f and not np.all(np.isfinite(r)):
        raise ValueError("a rotation channel samples to a non-finite quaternion (a zero key?).")
    return Pose(t, r, s)
