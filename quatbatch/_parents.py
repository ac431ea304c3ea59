"""The skeleton parents rule, once: parent indices in range, no joint its own parent, no cycle.

Skeletons are parent-index arrays (``parents[j]`` is joint ``j``'s parent,
``-1`` for a root). :func:`parents_problem` finds the first way such an array
breaks the rule and returns it as a :class:`ParentsProblem`; each caller
(forward kinematics, the BVH model, the glTF node reader) turns it into its
own error message, naming its own argument or file. :func:`topological_order`
walks an array that keeps the rule parents first (forward kinematics, the
skeleton model, :class:`quatbatch.skeleton.Skeleton`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ParentsProblem:
    """The first problem found in a parent-index array.

    Attributes
    ----------
    kind : str
        ``"range"`` (an entry outside the allowed range), ``"self"`` (a joint
        that is its own parent) or ``"cycle"`` (a chain of parents that never
        reaches a root).
    joint : int
        The first joint with the problem (for ``"cycle"``: the first joint
        whose chain of parents loops, which need not be on the loop itself).
    parent : int
        ``parents[joint]``.
    cycle : tuple of int
        For ``"cycle"``: the joints of the loop, the first one repeated at the
        end (``(1, 2, 1)``); empty otherwise.
    """

    kind: str
    joint: int
    parent: int
    cycle: tuple[int, ...] = ()


def parents_problem(
    parents: np.ndarray,
    n_joints: int | None = None,
    *,
    ordered: bool = False,
    roots: bool = True,
) -> ParentsProblem | None:
    """The first problem with a parent-index array, or None when it is a forest.

    Checked in this order, each over every entry before the next: the range,
    then self-parents, then cycles (so ``joint`` is the first index with the
    first kind of problem).

    Parameters
    ----------
    parents : ndarray of int, shape (J,)
        Parent indices.
    n_joints : int, optional
        How many joints the entries index (default J); with another value only
        the range is checked (end sites hang from joints of another array).
    ordered : bool, default False
        Parents must precede their children: ``parents[j]`` in ``[-1, j - 1]``
        (a range problem otherwise; no self-parent or cycle is then possible).
    roots : bool, default True
        Whether ``-1`` (a root) is allowed; without it the range starts at 0.

    Returns
    -------
    ParentsProblem or None

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch._parents import parents_problem
    >>> parents_problem(np.array([-1, 0, 1])) is None
    True
    >>> parents_problem(np.array([-1, 2, 1]))
    ParentsProblem(kind='cycle', joint=1, parent=2, cycle=(1, 2, 1))
    >>> parents_problem(np.array([-1, 5]), ordered=True)
    ParentsProblem(kind='range', joint=1, parent=5, cycle=())
    """
    arr = np.asarray(parents, dtype=np.int64)
    n = arr.shape[0]
    count = n if n_joints is None else n_joints
    index = np.arange(n)
    high = index if ordered else count
    bad = np.flatnonzero((arr < (-1 if roots else 0)) | (arr >= high))
    if bad.size:
        j = int(bad[0])
        return ParentsProblem("range", j, int(arr[j]))
    if ordered or n_joints is not None or n == 0 or bool(np.all(arr < index)):
        return None  # parents before children: no self-parent, no cycle
    own = np.flatnonzero(arr == index)
    if own.size:
        j = int(own[0])
        return ParentsProblem("self", j, j)
    return _first_cycle(arr)


def _first_cycle(parents: np.ndarray) -> ParentsProblem | None:
    """The first joint whose chain of parents loops; each joint is walked once."""
    reaches_root = np.zeros(parents.shape[0], dtype=bool)
    for j in range(parents.shape[0]):
        path: list[int] = []
        seen: set[int] = set()
        i = j
        while i >= 0 and not reaches_root[i]:
            if i in seen:
                loop = path[path.index(i) :]
                return ParentsProblem("cycle", j, int(parents[j]), (*loop, i))
            seen.add(i)
            path.append(i)
            i = int(parents[i])
        reaches_root[path] = True
    return None


def topological_order(parents: np.ndarray) -> np.ndarray:
    """A joint order in which every parent precedes its children.

    Already-sorted skeletons (``parents[j] < j``) keep their order; otherwise the
    joints are sorted by depth, stably, which is a valid order.

    Parameters
    ----------
    parents : ndarray of int, shape (J,)
        Parent indices that form a forest (:func:`parents_problem` finds
        nothing).

    Returns
    -------
    ndarray of int64, shape (J,)
        The joints, each after its parent.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch._parents import topological_order
    >>> topological_order(np.array([-1, 0, 1])).tolist()
    [0, 1, 2]
    >>> topological_order(np.array([2, -1, 1])).tolist()    # 1 is the root, then 2, then 0
    [1, 2, 0]
    """
    n = parents.shape[0]
    if n == 0 or bool(np.all(parents < np.arange(n))):
        return np.arange(n, dtype=np.int64)
    depth = np.full(n, -1, dtype=np.int64)
    for j in range(n):
        path: list[int] = []
        i = j
        while i >= 0 and depth[i] < 0:
            path.append(i)
            i = int(parents[i])
        base = -1 if i < 0 else int(depth[i])
        for step, node in enumerate(reversed(path)):
            depth[node] = base + 1 + step
    return np.argsort(depth, kind="stable").astype(np.int64)
