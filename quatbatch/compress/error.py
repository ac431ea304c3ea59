"""The object-space error of an animation: how far virtual skin vertices move.

The metric of the Animation Compression Library (ACL): every joint carries
three virtual vertices at the *shell distance* ``D`` along its local x, y and
z axes, ``v_k = W_j (D e_k)`` where ``W_j`` is the joint's object-space
(world) affine transform ``W_parent · T · R · S``; the error of a candidate
animation at a frame and joint is the largest distance between a vertex under
the original and under the candidate. Through the hierarchy, an error at a
parent moves every descendant's vertices.

Two Numba kernels do the work, a loop over frames (in threads on blocks of
frames for a large animation): :func:`quatbatch.kernels.kinematics.world_transforms`
composes the world transforms (3x4 affine, so non-uniform scale composes
exactly), :func:`quatbatch.kernels.shell.shell_errors` measures the vertex
displacements. :class:`ShellEvaluator` keeps the original's transforms, so
that a search can score many candidates cheaply.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import positive_number
from ..io.gltf import Channel
from ..kernels import kinematics as k
from ..kernels.shell import shell_errors
from ..skeleton import Pose, Skeleton, local_pose

__all__ = ["ShellError", "ShellEvaluator", "shell_error", "world_transforms"]


def world_transforms(skeleton: Skeleton, pose: Pose) -> NDArray[np.float64]:
    """Object-space 3x4 affine transforms of every joint, shape (F, J, 3, 4).

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.compress import Skeleton, local_pose, world_transforms
    >>> sk = Skeleton([-1, 0], translation=[[0, 0, 0], [2, 0, 0]], scale=[[3, 3, 3], [1, 1, 1]])
    >>> world_transforms(sk, local_pose(sk, [], [0.0]))[0, 1, :, 3].tolist()
    [6.0, 0.0, 0.0]
    """
    nf, nj = pose.t.shape[0], pose.t.shape[1]
    out = np.empty((nf, nj, 12))
    if out.size:
        args = [np.ascontiguousarray(x, dtype=np.float64) for x in (pose.t, pose.r, pose.s)]
        k.world_transforms(nf * nj)(skeleton.order, skeleton.parents, *args, out)
    return out.reshape(nf, nj, 3, 4)


class ShellError(NamedTuple):
    """The shell error of a candidate animation (lengths in the skeleton's units).

    ``max`` and ``p99`` (the 99th percentile over every frame and joint of the
    largest of its three vertex displacements), where the max is (``frame``
    index, ``joint`` index, ``time``), and ``errors`` (F, J), each frame's and
    joint's displacement.
    """

    max: float
    p99: float
    frame: int
    joint: int
    time: float
    errors: NDArray[np.float64]


class ShellEvaluator:
    """Scores candidate poses against one original: its world transforms are computed once.

    Parameters
    ----------
    skeleton : Skeleton
    original : Pose
        The reference local transforms at the frames to test.
    shell : float
        The shell distance ``D`` (> 0), in the skeleton's length units.
    times : array_like, shape (F,), optional
        The frames' times, for the report.
    """

    def __init__(
        self, skeleton: Skeleton, original: Pose, shell: float, times: ArrayLike | None = None
    ) -> None:
        self.skeleton = skeleton
        self.shell = positive_number(shell, "shell")
        self.world = world_transforms(skeleton, original).reshape(original.t.shape[0], -1, 12)
        nf = self.world.shape[0]
        self.times = np.arange(nf, dtype=np.float64) if times is None else np.asarray(times)

    def errors(self, candidate: Pose) -> NDArray[np.float64]:
        """Each frame's and joint's largest vertex displacement, shape (F, J)."""
        w = world_transforms(self.skeleton, candidate).reshape(self.world.shape)
        out = np.empty(w.shape[:2])
        if out.size:
            shell_errors(out.size)(self.world, w, self.shell, out)
        return out

    def summary(self, errors: NDArray[np.float64]) -> ShellError:
        """Max, 99th percentile and the place of the max of an :meth:`errors` array."""
        if errors.size == 0:
            return ShellError(0.0, 0.0, 0, 0, 0.0, errors)
        flat = int(np.argmax(errors))
        f, j = divmod(flat, errors.shape[1])
        p99 = float(np.percentile(errors, 99.0))
        return ShellError(float(errors.flat[flat]), p99, f, j, float(self.times[f]), errors)


def shell_error(
    skeleton: Skeleton,
    original: Sequence[Channel],
    candidate: Sequence[Channel],
    times: ArrayLike,
    *,
    shell: float,
) -> ShellError:
    """Object-space displacement of virtual vertices between two animations (ACL's metric).

    Each joint ``j`` carries three virtual vertices at distance `shell` along
    its local axes; at each of `times` both animations are sampled with the
    glTF rules (rest values where a joint has no channel), composed down the
    hierarchy (translation, rotation and scale, ``W_j = W_parent · T R S``)
    and every vertex's displacement ``|W_j (D e_k) - W'_j (D e_k)|`` measured.

    Parameters
    ----------
    skeleton : Skeleton
    original, candidate : sequence of quatbatch.io.gltf.Channel
        Channels whose ``node`` indexes the skeleton's joints (any
        interpolation, their own key times).
    times : array_like, shape (F,)
        The frames to test, in seconds.
    shell : float
        Shell distance ``D`` > 0, in the skeleton's length units.

    Returns
    -------
    ShellError
        ``max``, ``p99``, ``frame``, ``joint``, ``time`` of the max, and the
        (F, J) ``errors``.

    Raises
    ------
    ValueError
        `shell` not finite and > 0; a channel node outside the skeleton.

    Examples
    --------
    One joint turned by 90 degrees moves its vertices on the turned axes by
    ``2 D sin(45 deg)``:

    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Channel
    >>> from quatbatch.compress import Skeleton, shell_error
    >>> sk = Skeleton([-1])
    >>> turn = Channel(0, None, "rotation", "LINEAR", np.array([0.0]),
    ...                qb.from_axis_angle([0.0, 0.0, 1.0], [np.pi / 2]))
    >>> err = shell_error(sk, [], [turn], [0.0], shell=3.0)
    >>> bool(np.isclose(err.max, 2 * 3.0 * np.sin(np.pi / 4)))
    True
    """
    tt = np.asarray(times, dtype=np.float64).reshape(-1)
    ev = ShellEvaluator(skeleton, local_pose(skeleton, original, tt), shell, tt)
    return ev.summary(ev.errors(local_pose(skeleton, candidate, tt)))
