"""The BVH data model: :class:`Motion` and the channel rules it checks.

A joint's channels in file order decide its intrinsic Euler sequence
(:func:`rotation_order`); :func:`layout` maps the MOTION columns to the
joints' angle slots and position axes, for the parser and the writer alike.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..._parents import parents_problem
from ...algebra import rotate
from ...euler import from_euler, to_euler
from ...kinematics import forward_kinematics, unwrap_euler

__all__ = ["CHANNEL_NAMES", "Motion", "canonical_channels", "layout", "rotation_order"]

#: Channel names, matched case-insensitively, stored in this spelling.
CHANNEL_NAMES = {
    name.lower(): name
    for name in (
        "Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation",
    )
}  # fmt: skip
_AXIS = {"X": 0, "Y": 1, "Z": 2}


# --------------------------------------------------------------------------- channels


def canonical_channels(chs: Any, where: str) -> list[str]:
    """Channel names in the canonical spelling, or ValueError naming ``where``."""
    if isinstance(chs, str) or not hasattr(chs, "__iter__"):
        raise TypeError(f"Expected {where} to be a list of channel names, got {chs!r}.")
    out = []
    for c in chs:
        name = CHANNEL_NAMES.get(c.lower()) if isinstance(c, str) else None
        if name is None:
            raise ValueError(
                f"Unknown channel {c!r} in {where} (expected Xposition, Yposition, Zposition, "
                "Xrotation, Yrotation or Zrotation)."
            )
        out.append(name)
    return out


def rotation_order(chs: list[str], where: str) -> str:
    """The intrinsic Euler sequence of a joint's (canonical) channels, padded to 3 axes."""
    pos = [c[0] for c in chs if c.endswith("position")]
    if len(set(pos)) != len(pos):
        raise ValueError(f"Repeated position channel in {where}: {' '.join(chs)}.")
    rot = "".join(c[0] for c in chs if c.endswith("rotation"))
    if len(rot) > 3:
        raise ValueError(f"More than 3 rotation channels in {where}: {' '.join(chs)}.")
    if any(a == b for a, b in itertools.pairwise(rot)):
        raise ValueError(
            f"Consecutive rotation channels about the same axis in {where}: {' '.join(chs)}."
        )
    for a in "XYZ":
        if len(rot) == 3:
            break
        if a not in rot:
            rot += a
    return rot


def layout(channels: list[list[str]]) -> tuple[np.ndarray, ...]:
    """Column index arrays: (rot_joint, rot_slot, rot_col, pos_joint, pos_axis, pos_col)."""
    rj, rk, rc, pj, pa, pc = [], [], [], [], [], []
    col = 0
    for j, chs in enumerate(channels):
        slot = 0
        for c in chs:
            if c.endswith("rotation"):
                rj.append(j)
                rk.append(slot)
                rc.append(col)
                slot += 1
            else:
                pj.append(j)
                pa.append(_AXIS[c[0]])
                pc.append(col)
            col += 1
    return tuple(np.array(x, dtype=np.intp) for x in (rj, rk, rc, pj, pa, pc))


def check_order(order: Any) -> str:
    if not isinstance(order, str):
        raise TypeError(f"Expected `order` to be a str such as 'ZYX', got {type(order).__name__}.")
    if (
        len(order) != 3
        or any(a not in "XYZ" for a in order)
        or order[0] == order[1]
        or (order[1] == order[2])
    ):
        raise ValueError(
            "Expected `order` to be an intrinsic (upper-case) rotation order of three of X, Y, Z "
            f"with consecutive axes different, such as 'ZYX' or 'ZXY', got {order!r}."
        )
    return order


def _float_field(value: Any, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """A read-only float64 copy of ``value`` with the given shape (None: any length)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"Expected `{name}` to be an array of real numbers.") from None
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=False)
    ):
        want = ", ".join("F" if s is None else str(s) for s in shape)
        raise ValueError(f"Expected `{name}` to have shape ({want}), got {arr.shape}.")
    arr.setflags(write=False)
    return arr


def _int_field(value: Any, name: str, n: int | None) -> np.ndarray:
    arr = np.array(value)
    if arr.size == 0:
        arr = arr.astype(np.int64)
    if arr.dtype.kind not in "iu":
        raise TypeError(f"Expected `{name}` to be an array of integers, got dtype {arr.dtype}.")
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        raise ValueError(
            f"Expected `{name}` to have shape ({'E' if n is None else n},), got {arr.shape}."
        )
    arr = arr.astype(np.int64)
    arr.setflags(write=False)
    return arr


# --------------------------------------------------------------------------- Motion


@dataclass(frozen=True, eq=False, repr=False)
class Motion:
    """A skeleton and its animation, as stored in a BVH file.

    Fields cannot be reassigned (make a changed copy with
    :func:`dataclasses.replace`) and the arrays are read-only copies. The
    construction checks every shape and the channel lists. ``F`` is the
    number of frames, ``J`` of joints, ``E`` of end sites.

    Parameters
    ----------
    names : list of str, length J
        Joint names (``ROOT`` and ``JOINT`` entries; end sites are not joints).
    parents : array_like of int, shape (J,)
        Parent of each joint, ``-1`` for a root; ``parents[j] < j``.
    offsets : array_like, shape (J, 3)
        Each joint's ``OFFSET``: its position in its parent's frame.
    channels : list of list of str, length J
        Each joint's channels in file order, e.g. ``["Zrotation", "Yrotation",
        "Xrotation"]`` (matched case-insensitively, stored in this spelling).
    frame_time : float
        Seconds per frame, positive (and not so small that ``1 / frame_time``
        overflows).
    euler : array_like, shape (F, J, 3)
        Each joint's rotation channels in degrees, in the joint's own order
        (``orders[j]``), as in the file; a joint with fewer than 3 rotation
        channels has zeros in the slots it lacks.
    positions : array_like, shape (F, J, 3)
        Each joint's local translation: ``offsets`` overridden by its
        position channels, per frame.
    end_site_parents : array_like of int, shape (E,), optional
        The joint each end site hangs from.
    end_site_offsets : array_like, shape (E, 3), optional
        Each end site's ``OFFSET`` in its joint's frame.

    Attributes
    ----------
    orders : list of str
        Each joint's intrinsic Euler sequence (upper case, such as ``"ZXY"``).
    rotations : ndarray, shape (F, J, 4)
        Local rotations, unit quaternions ``(w, x, y, z)``, from ``euler`` and
        ``orders`` (computed once, on first access).
    root_positions : ndarray, shape (F, 3)
        ``positions`` of the first root.
    n_frames, n_joints : int
    fps : float
        ``1 / frame_time``.
    """

    names: list[str]
    parents: NDArray[np.int64]
    offsets: NDArray[np.float64]
    channels: list[list[str]]
    frame_time: float
    euler: NDArray[np.float64]
    positions: NDArray[np.float64]
    if TYPE_CHECKING:  # the arguments as given, and the attributes __post_init__ makes of them
        end_site_parents: NDArray[np.int64]
        end_site_offsets: NDArray[np.float64]

        def __init__(
            self,
            names: Sequence[str],
            parents: ArrayLike,
            offsets: ArrayLike,
            channels: Sequence[Sequence[str]],
            frame_time: float,
            euler: ArrayLike,
            positions: ArrayLike,
            end_site_parents: ArrayLike | None = None,
            end_site_offsets: ArrayLike | None = None,
        ) -> None: ...
    else:
        end_site_parents: NDArray[np.int64] | None = None
        end_site_offsets: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if isinstance(self.names, str) or not hasattr(self.names, "__iter__"):
            raise TypeError("Expected `names` to be a list of str.")
        names = list(self.names)
        if not all(isinstance(n, str) for n in names):
            raise TypeError("Expected `names` to be a list of str.")
        nj = len(names)
        put("names", names)
        parents = _int_field(self.parents, "parents", nj)
        bad = parents_problem(parents, ordered=True)
        if bad is not None:
            raise ValueError(
                f"Expected `parents[j]` in [-1, j - 1] (parents precede their children), "
                f"got parents[{bad.joint}] = {bad.parent}."
            )
        put("parents", parents)
        put("offsets", _float_field(self.offsets, "offsets", (nj, 3)))
        if isinstance(self.channels, str) or not hasattr(self.channels, "__iter__"):
            raise TypeError("Expected `channels` to be a list of lists of channel names.")
        chans = [canonical_channels(c, f"`channels[{j}]`") for j, c in enumerate(self.channels)]
        if len(chans) != nj:
            raise ValueError(
                f"Expected `channels` to have {nj} entries (one per joint), got {len(chans)}."
            )
        orders = [rotation_order(c, f"`channels[{j}]`") for j, c in enumerate(chans)]
        put("channels", chans)
        self.__dict__["orders"] = orders
        try:
            ft = float(self.frame_time)
        except (TypeError, ValueError):
            raise TypeError(
                f"Expected `frame_time` to be a number, got {self.frame_time!r}."
            ) from None
        if not (0 < ft < np.inf and np.isfinite(1.0 / ft)):
            raise ValueError(
                f"Expected `frame_time` to be positive and finite, with a finite frame rate "
                f"1 / frame_time, got {ft!r}."
            )
        put("frame_time", ft)
        euler = _float_field(self.euler, "euler", (None, nj, 3))
        put("euler", euler)
        put("positions", _float_field(self.positions, "positions", (euler.shape[0], nj, 3)))
        ep = _int_field(
            [] if self.end_site_parents is None else self.end_site_parents, "end_site_parents", None
        )
        bad = parents_problem(ep, nj, roots=False)
        if bad is not None:
            raise ValueError(
                f"Expected `end_site_parents` entries in [0, {nj - 1}], "
                f"got end_site_parents[{bad.joint}] = {bad.parent}."
            )
        put("end_site_parents", ep)
        eo = np.zeros((0, 3)) if self.end_site_offsets is None else self.end_site_offsets
        put("end_site_offsets", _float_field(eo, "end_site_offsets", (ep.shape[0], 3)))

    def __repr__(self) -> str:
        return (
            f"Motion({self.n_joints} joints, {self.n_frames} frames, "
            f"frame_time={self.frame_time!r})"
        )

    @property
    def n_frames(self) -> int:
        return int(self.euler.shape[0])

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @cached_property
    def orders(self) -> list[str]:  # set in __post_init__; kept for the docs and type checkers
        return [rotation_order(c, f"`channels[{j}]`") for j, c in enumerate(self.channels)]

    @cached_property
    def rotations(self) -> NDArray[np.floating]:
        f, nj = self.euler.shape[:2]
        groups: dict[str, list[int]] = {}
        for j, o in enumerate(self.orders):
            groups.setdefault(o, []).append(j)
        if len(groups) == 1:
            out = from_euler(self.euler, self.orders[0], degrees=True)
        else:
            out = np.empty((f, nj, 4))
            for o, idx in groups.items():
                out[:, idx] = from_euler(self.euler[:, idx], o, degrees=True)
        out.setflags(write=False)
        return out

    @property
    def root_positions(self) -> NDArray[np.float64]:
        roots = np.flatnonzero(self.parents < 0)
        return self.positions[:, int(roots[0])]

    def global_rotations(self) -> NDArray[np.floating]:
        """Global (joint-to-world) rotations, shape (F, J, 4).

        Same as ``quatbatch.forward_kinematics(m.rotations, m.parents)``.
        """
        return forward_kinematics(self.rotations, self.parents)

    def global_positions(self) -> NDArray[np.floating]:
        """World positions of the joints, shape (F, J, 3).

        Same as ``quatbatch.forward_kinematics(m.rotations, m.parents,
        offsets=m.positions)[1]``: each joint sits at its parent's position
        plus its local translation turned by its parent's global rotation.
        """
        return forward_kinematics(self.rotations, self.parents, offsets=self.positions)[1]

    def end_site_positions(self) -> NDArray[np.floating]:
        """World positions of the end sites, shape (F, E, 3)."""
        rot, pos = forward_kinematics(self.rotations, self.parents, offsets=self.positions)
        p = self.end_site_parents
        return pos[:, p] + rotate(rot[:, p], self.end_site_offsets)

    def with_order(self, order: str) -> Motion:
        """The same motion with every joint's rotation channels in one order.

        Each joint gets its position channels (unchanged) followed by three
        rotation channels in ``order``; the angles come from
        :func:`quatbatch.to_euler` of :attr:`rotations` and then
        :func:`quatbatch.unwrap_euler` along the frames, so the curves stay
        continuous (no 360° wraps, no flips to the other Euler solution).
        Joints that already have all three channels in ``order`` are not
        decomposed again: their own angles go through the filter, which keeps
        the first frame and changes the others only by whole turns or by a
        switch to the other Euler solution of the same rotation.

        Parameters
        ----------
        order : str
            Intrinsic sequence, upper case, such as ``"ZYX"`` or ``"ZXY"``.

        Returns
        -------
        Motion
        """
        seq = check_order(order)
        keep = [
            j for j, (o, c) in enumerate(zip(self.orders, self.channels, strict=True))
            if o == seq and sum(ch.endswith("rotation") for ch in c) == 3
        ]  # fmt: skip
        euler: NDArray[np.floating]
        if len(keep) == self.n_joints:
            euler = self.euler
        else:
            euler = to_euler(self.rotations, seq, degrees=True)
            euler[:, keep] = self.euler[:, keep]
        euler = unwrap_euler(euler, seq, degrees=True)
        rot = [f"{a}rotation" for a in seq]
        channels = [[c for c in chs if c.endswith("position")] + rot for chs in self.channels]
        return Motion(
            names=self.names,
            parents=self.parents,
            offsets=self.offsets,
            channels=channels,
            frame_time=self.frame_time,
            euler=euler,
            positions=self.positions,
            end_site_parents=self.end_site_parents,
            end_site_offsets=self.end_site_offsets,
        )

    @classmethod
    def from_rotations(
        cls,
        names: list[str],
        parents: Any,
        offsets: Any,
        channels: list[list[str]],
        frame_time: float,
        rotations: Any,
        positions: Any,
        end_site_parents: Any = None,
        end_site_offsets: Any = None,
    ) -> Motion:
        """A :class:`Motion` from local rotations as quaternions instead of Euler angles.

        Each joint's angles come from :func:`quatbatch.to_euler` of its
        rotations in its order (``channels`` decide it, as in a file), then
        :func:`quatbatch.unwrap_euler` along the frames, so the curves are
        continuous. A joint with fewer than three rotation channels whose
        rotations need the missing axes (an angle above 1e-9 degrees in a
        missing slot) gets the missing rotation channels appended; otherwise
        its channels are kept. The other parameters are those of
        :class:`Motion`; only the components of ``positions`` that a joint has
        position channels for are written to a file (the rest should equal
        ``offsets``).

        Parameters
        ----------
        rotations : array_like, shape (F, J, 4)
            Local rotations ``(w, x, y, z)``, not necessarily unit.

        Returns
        -------
        Motion

        Examples
        --------
        >>> import numpy as np, quatbatch as qb
        >>> from quatbatch.io.bvh import Motion
        >>> q = qb.from_euler([[[30.0, 0.0, 0.0]], [[170.0, 0.0, 0.0]], [[190.0, 0.0, 0.0]]],
        ...                   "ZXY", degrees=True)
        >>> m = Motion.from_rotations(["Hips"], [-1], [[0, 0, 0]], [["Zrotation"]], 0.1,
        ...                           q, np.zeros((3, 1, 3)))
        >>> m.channels, m.euler[:, 0, 0].round(9)       # continuous past 180°
        ([['Zrotation']], array([ 30., 170., 190.]))
        """
        chans = [canonical_channels(c, f"`channels[{j}]`") for j, c in enumerate(channels)]
        orders = [rotation_order(c, f"`channels[{j}]`") for j, c in enumerate(chans)]
        rot = np.asarray(rotations, dtype=np.float64)
        nj = len(chans)
        if rot.ndim != 3 or rot.shape[1:] != (nj, 4):
            raise ValueError(f"Expected `rotations` to have shape (F, {nj}, 4), got {rot.shape}.")
        euler = np.zeros((*rot.shape[:2], 3))
        groups: dict[str, list[int]] = {}
        for j, o in enumerate(orders):
            groups.setdefault(o, []).append(j)
        for o, idx in groups.items():
            euler[:, idx] = unwrap_euler(to_euler(rot[:, idx], o, degrees=True), o, degrees=True)
        for j, chs in enumerate(chans):
            have = sum(c.endswith("rotation") for c in chs)
            if have < 3 and np.any(np.abs(euler[:, j, have:]) > 1e-9):
                chans[j] = [*chs, *(f"{a}rotation" for a in orders[j][have:])]
            else:
                euler[:, j, have:] = 0.0
        return cls(
            names=names,
            parents=parents,
            offsets=offsets,
            channels=chans,
            frame_time=frame_time,
            euler=euler,
            positions=positions,
            end_site_parents=end_site_parents,
            end_site_offsets=end_site_offsets,
        )


# --------------------------------------------------------------------------- reading
