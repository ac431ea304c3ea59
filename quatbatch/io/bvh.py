"""BVH (Biovision Hierarchy) motion files: :func:`load`, :func:`save`, :class:`Motion`.

No dependency beyond NumPy. A BVH file has a ``HIERARCHY`` (joints, each
with an ``OFFSET`` from its parent and a list of ``CHANNELS``) and a
``MOTION`` block (one row of channel values per frame). This module reads it
into a :class:`Motion` and writes one back:

* **Joints** are the ``ROOT`` and ``JOINT`` entries, in the order of the file
  (depth first, so ``parents[j] < j``). ``End Site`` entries are *not*
  joints: they have no channels and no rotation. Their offsets are kept in
  ``end_site_offsets`` (with the joint each hangs from in ``end_site_parents``)
  so that :func:`save` writes them back and :meth:`Motion.end_site_positions`
  can place them.
* **Rotations**: a joint's rotation channels, in the order listed, are the
  *intrinsic* Euler sequence of the same letters, in degrees:
  ``Zrotation Xrotation Yrotation`` is ``"ZXY"``, i.e. ``R = Rz · Rx · Ry``
  (scipy's ``Rotation.from_euler("ZXY", angles, degrees=True)``). Several
  orders may be mixed in one file. A joint with fewer than three rotation
  channels gets the missing axes appended with angle 0 (``Zrotation`` alone is
  ``"ZXY"`` with two zero angles); one with none is ``"XYZ"``, all zero.
* **Positions**: a joint's local translation (in its parent's frame) is its
  ``OFFSET``, except for the components that it has a position channel for,
  which the channel *replaces* per frame (the usual reading for the root, and
  the one used for 6-channel non-root joints too). ``positions`` holds the
  result for every joint, ``root_positions`` that of the first root.
* Global rotations and positions come from :func:`quatbatch.forward_kinematics`:
  ``forward_kinematics(m.rotations, m.parents, offsets=m.positions)``, which
  :meth:`Motion.global_rotations` and :meth:`Motion.global_positions` wrap.

Quaternions are scalar first ``(w, x, y, z)``; every array is float64.

Reading tolerates what real files contain: CRLF or CR line endings, tabs,
mixed rotation orders, 6-channel non-root joints, angles beyond ±360°, a
byte-order mark, Latin-1 names, blank lines, and a header frame count that
disagrees with the rows (a warning names both counts; the rows win).
Malformed files raise :class:`ValueError` naming the file and the line.

Examples
--------
>>> import numpy as np
>>> from quatbatch.io import bvh
>>> text = '''HIERARCHY
... ROOT Hips
... {
...   OFFSET 0 0 0
...   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
...   JOINT Knee
...   {
...     OFFSET 0 -10 0
...     CHANNELS 3 Xrotation Yrotation Zrotation
...     End Site
...     {
...       OFFSET 0 -10 0
...     }
...   }
... }
... MOTION
... Frames: 2
... Frame Time: 0.04
... 1 90 0 90 0 0 0 0 0
... 2 90 0 90 0 0 90 0 0
... '''
>>> m = bvh.loads(text)
>>> m
Motion(2 joints, 2 frames, frame_time=0.04)
>>> m.names, m.orders, m.parents
(['Hips', 'Knee'], ['ZXY', 'XYZ'], array([-1,  0]))
>>> m.root_positions
array([[ 1., 90.,  0.],
       [ 2., 90.,  0.]])
>>> m.global_positions()[1].round(12) + 0.0     # frame 1: hips turned 90° about z
array([[ 2., 90.,  0.],
       [12., 90.,  0.]])
>>> m.end_site_positions()[1].round(12) + 0.0   # the knee bent 90° about x
array([[ 12.,  90., -10.]])
"""

from __future__ import annotations

import itertools
import os
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..algebra import rotate
from ..euler import from_euler, to_euler
from ..kinematics import forward_kinematics, unwrap_euler
from ._atomic import atomic_open

__all__ = ["Motion", "dumps", "load", "loads", "save"]

#: Channel names, matched case-insensitively, stored in this spelling.
_CHANNEL_NAMES = {
    name.lower(): name
    for name in (
        "Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation",
    )
}  # fmt: skip
_AXIS = {"X": 0, "Y": 1, "Z": 2}
#: Frames formatted per chunk by :func:`save` (a module constant so tests can shrink it).
_CHUNK_FRAMES = 1024
#: With no channels there are no rows to count: the header's count is used, up to this.
_MAX_EMPTY_FRAMES = 10**6

_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_FRAMES = re.compile(r"frames\s*:\s*(.*)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s+time\s*:\s*(.*)", re.IGNORECASE)
_NOT_CONVERTED = re.compile(r"could not convert string (.+?) to float")


# --------------------------------------------------------------------------- channels


def _canonical_channels(chs: Any, where: str) -> list[str]:
    """Channel names in the canonical spelling, or ValueError naming ``where``."""
    if isinstance(chs, str) or not hasattr(chs, "__iter__"):
        raise TypeError(f"Expected {where} to be a list of channel names, got {chs!r}.")
    out = []
    for c in chs:
        name = _CHANNEL_NAMES.get(c.lower()) if isinstance(c, str) else None
        if name is None:
            raise ValueError(
                f"Unknown channel {c!r} in {where} (expected Xposition, Yposition, Zposition, "
                "Xrotation, Yrotation or Zrotation)."
            )
        out.append(name)
    return out


def _rotation_order(chs: list[str], where: str) -> str:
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


def _layout(channels: list[list[str]]) -> tuple[np.ndarray, ...]:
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


def _check_order(order: Any) -> str:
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
        Seconds per frame, positive.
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
        bad = np.flatnonzero((parents < -1) | (parents >= np.arange(nj)))
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"Expected `parents[j]` in [-1, j - 1] (parents precede their children), "
                f"got parents[{j}] = {int(parents[j])}."
            )
        put("parents", parents)
        put("offsets", _float_field(self.offsets, "offsets", (nj, 3)))
        if isinstance(self.channels, str) or not hasattr(self.channels, "__iter__"):
            raise TypeError("Expected `channels` to be a list of lists of channel names.")
        chans = [_canonical_channels(c, f"`channels[{j}]`") for j, c in enumerate(self.channels)]
        if len(chans) != nj:
            raise ValueError(
                f"Expected `channels` to have {nj} entries (one per joint), got {len(chans)}."
            )
        orders = [_rotation_order(c, f"`channels[{j}]`") for j, c in enumerate(chans)]
        put("channels", chans)
        self.__dict__["orders"] = orders
        try:
            ft = float(self.frame_time)
        except (TypeError, ValueError):
            raise TypeError(
                f"Expected `frame_time` to be a number, got {self.frame_time!r}."
            ) from None
        if not (np.isfinite(ft) and ft > 0):
            raise ValueError(f"Expected `frame_time` to be positive and finite, got {ft!r}.")
        put("frame_time", ft)
        euler = _float_field(self.euler, "euler", (None, nj, 3))
        put("euler", euler)
        put("positions", _float_field(self.positions, "positions", (euler.shape[0], nj, 3)))
        ep = _int_field(
            [] if self.end_site_parents is None else self.end_site_parents, "end_site_parents", None
        )
        bad = np.flatnonzero((ep < 0) | (ep >= nj))
        if bad.size:
            e = int(bad[0])
            raise ValueError(
                f"Expected `end_site_parents` entries in [0, {nj - 1}], "
                f"got end_site_parents[{e}] = {int(ep[e])}."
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
        return [_rotation_order(c, f"`channels[{j}]`") for j, c in enumerate(self.channels)]

    @cached_property
    def rotations(self) -> NDArray[np.float64]:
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

    def global_rotations(self) -> NDArray[np.float64]:
        """Global (joint-to-world) rotations, shape (F, J, 4).

        Same as ``quatbatch.forward_kinematics(m.rotations, m.parents)``.
        """
        return forward_kinematics(self.rotations, self.parents)

    def global_positions(self) -> NDArray[np.float64]:
        """World positions of the joints, shape (F, J, 3).

        Same as ``quatbatch.forward_kinematics(m.rotations, m.parents,
        offsets=m.positions)[1]``: each joint sits at its parent's position
        plus its local translation turned by its parent's global rotation.
        """
        return forward_kinematics(self.rotations, self.parents, offsets=self.positions)[1]

    def end_site_positions(self) -> NDArray[np.float64]:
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
        seq = _check_order(order)
        keep = [
            j for j, (o, c) in enumerate(zip(self.orders, self.channels, strict=True))
            if o == seq and sum(ch.endswith("rotation") for ch in c) == 3
        ]  # fmt: skip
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
        chans = [_canonical_channels(c, f"`channels[{j}]`") for j, c in enumerate(channels)]
        orders = [_rotation_order(c, f"`channels[{j}]`") for j, c in enumerate(chans)]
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


class _Tokens:
    """Hierarchy tokens with their line numbers, read lazily line by line."""

    def __init__(self, lines: list[str], source: str) -> None:
        self.lines = lines
        self.source = source
        self.i = -1  # index of the current line
        self.toks: list[re.Match[str]] = []
        self.k = 0

    def error(self, line: int, msg: str) -> ValueError:
        return ValueError(f"{self.source}, line {line}: {msg}")

    @property
    def line(self) -> int:
        """1-based number of the current line (the last one at the end of the file)."""
        return max(min(self.i, len(self.lines) - 1), 0) + 1

    def next(self) -> str | None:
        while self.k >= len(self.toks):
            self.i += 1
            if self.i >= len(self.lines):
                return None
            self.toks = list(_TOKEN.finditer(self.lines[self.i]))
            self.k = 0
        tok = self.toks[self.k].group()
        self.k += 1
        return tok

    def take(self, n: int) -> list[str]:
        """Up to ``n`` more tokens of the current line, stopping at a brace (consumed)."""
        out: list[str] = []
        while len(out) < n and self.k < len(self.toks) and self.toks[self.k].group() not in "{}":
            out.append(self.toks[self.k].group())
            self.k += 1
        return out

    def rest(self) -> list[str]:
        """The remaining tokens of the current line (consumed)."""
        out = [m.group() for m in self.toks[self.k :]]
        self.k = len(self.toks)
        return out

    def name(self) -> str:
        """The raw text from here to a brace or the end of the line (consumed, spaces kept)."""
        start = self.k
        while self.k < len(self.toks) and self.toks[self.k].group() not in "{}":
            self.k += 1
        if self.k == start:
            return ""
        return self.lines[self.i][self.toks[start].start() : self.toks[self.k - 1].end()]


@dataclass
class _Node:
    joint: int  # joint index, or -1 for an end site
    label: str
    line: int  # of the ROOT / JOINT / End Site keyword
    brace: int  # of its '{'
    offset: bool = False
    channels: bool = False
    children: bool = False


def _number(tz: _Tokens, tok: str, what: str) -> float:
    if not _NUMBER.fullmatch(tok):
        raise tz.error(tz.line, f"expected a number in {what}, got {tok!r}.")
    return float(tok)


def _parse_hierarchy(tz: _Tokens) -> dict[str, Any]:
    tok = tz.next()
    if tok is None:
        raise tz.error(1, "the file is empty (expected HIERARCHY).")
    if tok.upper() != "HIERARCHY":
        raise tz.error(tz.line, f"expected HIERARCHY at the start of the file, got {tok!r}.")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    es_parents: list[int] = []
    es_offsets: list[list[float]] = []
    stack: list[_Node] = []
    while True:
        tok = tz.next()
        if tok is None:
            if stack:
                node = stack[-1]
                raise tz.error(
                    tz.line,
                    f"the file ends inside {node.label} (its '{{' at line {node.brace} is never "
                    "closed): unbalanced braces.",
                )
            raise tz.error(tz.line, "missing MOTION section (the file ends after the hierarchy).")
        word = tok.upper()
        line = tz.line
        top = stack[-1] if stack else None
        if word == "MOTION":
            if top is not None:
                raise tz.error(
                    line,
                    f"MOTION inside {top.label}: its '{{' at line {top.brace} is not closed "
                    "(unbalanced braces).",
                )
            if not names:
                raise tz.error(line, "no joints: expected a ROOT before MOTION.")
            extra = tz.rest()
            if extra:
                raise tz.error(line, f"unexpected {' '.join(extra)!r} after MOTION.")
            return {
                "names": names,
                "parents": parents,
                "offsets": offsets,
                "channels": channels,
                "es_parents": es_parents,
                "es_offsets": es_offsets,
                "next_line": tz.i + 1,  # index of the line after MOTION
            }
        if word in ("ROOT", "JOINT"):
            if word == "ROOT" and top is not None:
                raise tz.error(line, f"ROOT inside {top.label} (line {top.line}).")
            if word == "JOINT" and top is None:
                raise tz.error(line, "JOINT outside any ROOT.")
            if top is not None and top.joint < 0:
                raise tz.error(line, f"JOINT inside {top.label} (line {top.line}).")
            name = tz.name()
            if not name:
                raise tz.error(line, f"{tok} without a name.")
            brace = tz.next()
            if brace != "{":
                got = "the end of the file" if brace is None else repr(brace)
                raise tz.error(tz.line, f"expected '{{' after {tok} {name!r}, got {got}.")
            if top is not None:
                top.children = True
            names.append(name)
            parents.append(-1 if top is None else top.joint)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            stack.append(_Node(len(names) - 1, f"joint {name!r}", line, tz.line))
        elif word == "END":
            if top is None or top.joint < 0:
                where = "outside any joint" if top is None else f"inside {top.label}"
                raise tz.error(line, f"End Site {where}.")
            site = tz.next()
            if site is None or site.upper() != "SITE" or tz.line != line:
                raise tz.error(line, f"expected 'End Site', got {tok!r} {site!r}.")
            tz.name()  # some exporters name their end sites; the name is not kept
            brace = tz.next()
            if brace != "{":
                got = "the end of the file" if brace is None else repr(brace)
                raise tz.error(tz.line, f"expected '{{' after End Site, got {got}.")
            top.children = True
            es_parents.append(top.joint)
            es_offsets.append([0.0, 0.0, 0.0])
            stack.append(_Node(-1, f"the End Site of joint {names[top.joint]!r}", line, tz.line))
        elif word == "OFFSET":
            if top is None:
                raise tz.error(line, "OFFSET outside any joint.")
            if top.offset:
                raise tz.error(line, f"a second OFFSET in {top.label}.")
            vals = tz.take(3)
            if len(vals) != 3:
                raise tz.error(line, f"expected 3 numbers after OFFSET, got {len(vals)}.")
            xyz = [_number(tz, v, "OFFSET") for v in vals]
            (offsets[top.joint] if top.joint >= 0 else es_offsets[-1])[:] = xyz
            top.offset = True
        elif word == "CHANNELS":
            if top is None or top.joint < 0:
                where = "outside any joint" if top is None else f"inside {top.label}"
                raise tz.error(line, f"CHANNELS {where}.")
            if top.channels:
                raise tz.error(line, f"a second CHANNELS in {top.label}.")
            if top.children:
                raise tz.error(line, f"CHANNELS after the children of {top.label}.")
            count = tz.take(1)
            if not count or not (count[0].isascii() and count[0].isdigit() and len(count[0]) < 6):
                got = repr(count[0]) if count else "nothing"
                raise tz.error(line, f"expected the number of channels after CHANNELS, got {got}.")
            vals = tz.take(int(count[0]))
            more = tz.toks[tz.k :]
            while more and more[0].group().lower() in _CHANNEL_NAMES:
                vals.append(more.pop(0).group())
            if int(count[0]) != len(vals):
                raise tz.error(
                    line, f"CHANNELS {count[0]} is followed by {len(vals)} channel names."
                )
            where = f"{top.label}"
            try:
                chs = _canonical_channels(vals, where)
                _rotation_order(chs, where)
            except ValueError as e:
                raise tz.error(line, str(e)) from None
            channels[top.joint] = chs
            top.channels = True
        elif tok == "}":
            if top is None:
                raise tz.error(line, "'}' without a matching '{' (unbalanced braces).")
            if not top.offset:
                raise tz.error(line, f"{top.label} (line {top.line}) has no OFFSET.")
            stack.pop()
        elif tok == "{":
            raise tz.error(line, "unexpected '{' (expected it only after ROOT, JOINT or End Site).")
        else:
            expected = (
                "ROOT or MOTION" if top is None else "JOINT, End Site, OFFSET, CHANNELS or '}'"
            )
            raise tz.error(line, f"unexpected {tok!r}; expected {expected}.")


def _next_nonblank(lines: list[str], i: int) -> int:
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def _parse(text: str, source: str) -> tuple[Motion, list[str]]:
    """Parse BVH text; return the motion and the warning messages to emit."""
    if text.startswith("\ufeff"):
        text = text[1:]
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    tz = _Tokens(lines, source)
    h = _parse_hierarchy(tz)
    err = tz.error

    i = _next_nonblank(lines, h["next_line"])
    if i >= len(lines):
        raise err(len(lines), "expected 'Frames: N' after MOTION, got the end of the file.")
    m = _FRAMES.fullmatch(lines[i].strip())
    if m is None:
        raise err(i + 1, f"expected 'Frames: N' after MOTION, got {lines[i].strip()[:40]!r}.")
    count = m.group(1).strip()
    if not (count.isascii() and count.isdigit() and len(count) < 16):
        raise err(i + 1, f"expected a whole number of frames, got {count[:40]!r}.")
    n_header, frames_line = int(count), i + 1
    i = _next_nonblank(lines, i + 1)
    if i >= len(lines):
        raise err(len(lines), "expected 'Frame Time: T' after 'Frames:', got the end of the file.")
    m = _FRAME_TIME.fullmatch(lines[i].strip())
    if m is None:
        raise err(
            i + 1, f"expected 'Frame Time: T' after 'Frames:', got {lines[i].strip()[:40]!r}."
        )
    ft = m.group(1).strip()
    if not _NUMBER.fullmatch(ft) or not float(ft) > 0 or not np.isfinite(float(ft)):
        raise err(
            i + 1, f"expected a positive number of seconds after 'Frame Time:', got {ft[:40]!r}."
        )
    frame_time = float(ft)
    start = i + 1

    channels = h["channels"]
    n_ch = sum(len(c) for c in channels)
    data_lines = lines[start:]
    has_data = any(line.strip(" \t") for line in data_lines)
    messages = []
    if n_ch == 0:
        if has_data:
            j = _next_nonblank(lines, start)
            raise err(j + 1, "values in the MOTION block, but the hierarchy has no channels.")
        if n_header > _MAX_EMPTY_FRAMES:
            raise err(frames_line, f"{n_header} frames in a file without channels.")
        data = np.empty((n_header, 0))
    elif not has_data:
        data = np.empty((0, n_ch))
    else:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                data = np.loadtxt(data_lines, dtype=np.float64, comments=None, ndmin=2)
        except Exception as e:  # located and explained below
            _raise_row_error(data_lines, start, n_ch, err, e)
        if data.shape[0] == 0:
            data = np.empty((0, n_ch))
        elif data.shape[1] != n_ch:
            _raise_row_error(data_lines, start, n_ch, err, None)
    if data.shape[0] != n_header:
        messages.append(
            f"{source}: the header says {n_header} frames (line {frames_line}) but the MOTION "
            f"block has {data.shape[0]} rows; using the {data.shape[0]} rows."
        )
    nj = len(h["names"])
    f = data.shape[0]
    offsets = np.array(h["offsets"], dtype=np.float64).reshape(nj, 3)
    rj, rk, rc, pj, pa, pc = _layout(channels)
    euler = np.zeros((f, nj, 3))
    euler[:, rj, rk] = data[:, rc]
    positions = np.repeat(offsets[None], f, axis=0)
    positions[:, pj, pa] = data[:, pc]
    motion = Motion(
        names=h["names"],
        parents=np.array(h["parents"], dtype=np.int64),
        offsets=offsets,
        channels=channels,
        frame_time=frame_time,
        euler=euler,
        positions=positions,
        end_site_parents=np.array(h["es_parents"], dtype=np.int64),
        end_site_offsets=np.array(h["es_offsets"], dtype=np.float64).reshape(-1, 3),
    )
    return motion, messages


def _raise_row_error(lines: list[str], start: int, n_ch: int, err: Any, cause: Any) -> None:
    """Find the first bad MOTION row with the same parser, row by row, and raise for it."""
    for idx, line in enumerate(lines):
        if not line.strip(" \t"):
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                row = np.loadtxt([line], dtype=np.float64, comments=None, ndmin=2)
        except Exception as e:
            found = _NOT_CONVERTED.search(str(e))
            what = f" {found.group(1)[:40]}" if found else ""
            raise err(start + idx + 1, f"not a number{what} in the MOTION block.") from None
        if row.shape[0] and row.shape[1] != n_ch:
            raise err(
                start + idx + 1,
                f"expected {n_ch} values (one per channel), got {row.shape[1]}"
                f"{' (a truncated row?)' if row.shape[1] < n_ch else ''}.",
            )
    raise err(start + 1, f"could not read the MOTION block: {cause}")


def _read_text(path: str | os.PathLike[str]) -> str:
    raw = Path(path).read_bytes()
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def loads(text: str, *, source: str = "<string>") -> Motion:
    """Parse BVH text (the contents of a file) into a :class:`Motion`.

    Parameters
    ----------
    text : str
        The whole file. Any line endings.
    source : str, default "<string>"
        What error messages and warnings call the text.

    Returns
    -------
    Motion

    Raises
    ------
    ValueError
        Malformed text; the message gives ``source`` and the line number.

    Warns
    -----
    UserWarning
        The ``Frames:`` count differs from the number of rows (the rows are used).
    """
    if not isinstance(text, str):
        raise TypeError(f"Expected `text` to be a str, got {type(text).__name__}.")
    motion, messages = _parse(text, str(source))
    for msg in messages:
        warnings.warn(msg, UserWarning, stacklevel=2)
    return motion


def load(path: str | os.PathLike[str]) -> Motion:
    """Read a BVH file into a :class:`Motion`.

    The text is decoded as UTF-8 (Latin-1 if that fails). The MOTION block is
    parsed in one call of NumPy's C text reader; a 4,511-frame, 31-joint file
    takes well under a second.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Motion

    Raises
    ------
    ValueError
        Malformed file: truncated or over-long rows, non-numbers, unbalanced
        braces, unknown channels, a missing MOTION section or ``Frames:`` /
        ``Frame Time:`` line, no joints. The message names the file and line.
    OSError
        The file cannot be read.

    Warns
    -----
    UserWarning
        The ``Frames:`` count differs from the number of rows (the rows are used).
    """
    motion, messages = _parse(_read_text(path), os.fspath(path))
    for msg in messages:
        warnings.warn(msg, UserWarning, stacklevel=2)
    return motion


# --------------------------------------------------------------------------- writing


def _fmt(x: float) -> str:
    """Shortest text that reads back as exactly ``x``, without an exponent."""
    r = repr(float(x))
    if "e" in r:
        r = np.format_float_positional(float(x), unique=True, trim="-")
    return r


def _format_rows(block: np.ndarray) -> str:
    """MOTION rows of ``block`` (n, C): shortest round-trip numbers, one row per line."""
    rows = [" ".join(map(repr, r)) for r in block.tolist()]
    for i, s in enumerate(rows):
        if "e" in s:
            rows[i] = " ".join(_fmt(float(t)) if "e" in t else t for t in s.split(" "))
    return "\n".join(rows) + "\n" if rows else ""


def _check_name(name: str, j: int) -> None:
    if not name or name != name.strip() or any(c in name for c in "{}\n\r"):
        raise ValueError(
            f"`names[{j}]` = {name!r} cannot be written to BVH: a name must be non-empty, "
            "without surrounding spaces, braces or line breaks."
        )


def _header(m: Motion) -> str:
    nj = m.n_joints
    children: list[list[int]] = [[] for _ in range(nj)]
    roots = []
    for j, p in enumerate(m.parents.tolist()):
        (roots if p < 0 else children[p]).append(j)
    ends: list[list[int]] = [[] for _ in range(nj)]
    for e, p in enumerate(m.end_site_parents.tolist()):
        ends[p].append(e)
    out = ["HIERARCHY"]
    visited = []
    stack: list[tuple[str, int, int]] = [("joint", r, 0) for r in reversed(roots)]
    while stack:
        kind, idx, depth = stack.pop()
        ind = "\t" * depth
        if kind == "close":
            out.append(ind + "}")
        elif kind == "end":
            off = " ".join(_fmt(v) for v in m.end_site_offsets[idx].tolist())
            out += [f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET {off}", f"{ind}}}"]
        else:
            visited.append(idx)
            _check_name(m.names[idx], idx)
            off = " ".join(_fmt(v) for v in m.offsets[idx].tolist())
            chs = m.channels[idx]
            out += [
                f"{ind}{'ROOT' if m.parents[idx] < 0 else 'JOINT'} {m.names[idx]}",
                f"{ind}{{",
                f"{ind}\tOFFSET {off}",
                f"{ind}\tCHANNELS {len(chs)}{''.join(' ' + c for c in chs)}",
            ]
            stack.append(("close", idx, depth))
            stack += [("end", e, depth + 1) for e in reversed(ends[idx])]
            stack += [("joint", c, depth + 1) for c in reversed(children[idx])]
    if visited != list(range(nj)):
        raise ValueError(
            "Expected the joints of `motion` in depth-first order (each joint's descendants "
            "right after it, as in a BVH file), so that the channel columns follow them."
        )
    out += ["MOTION", f"Frames: {m.n_frames}", f"Frame Time: {_fmt(m.frame_time)}", ""]
    return "\n".join(out)


def _chunks(motion: Any, order: str | None) -> Iterator[str]:
    """The file text in pieces: the header first (all checks done), then row blocks."""
    if not isinstance(motion, Motion):
        raise TypeError(f"Expected `motion` to be a Motion, got {type(motion).__name__}.")
    m = motion if order is None else motion.with_order(order)
    header = _header(m)

    def rows() -> Iterator[str]:
        rj, rk, rc, pj, pa, pc = _layout(m.channels)
        n_ch = sum(len(c) for c in m.channels)
        if n_ch == 0:
            return
        for s in range(0, m.n_frames, _CHUNK_FRAMES):
            e = min(s + _CHUNK_FRAMES, m.n_frames)
            block = np.empty((e - s, n_ch))
            block[:, rc] = m.euler[s:e, rj, rk]
            block[:, pc] = m.positions[s:e, pj, pa]
            yield _format_rows(block)

    yield header
    yield from rows()


def dumps(motion: Motion, *, order: str | None = None) -> str:
    """The BVH text of a :class:`Motion` (what :func:`save` writes).

    Numbers are written with the fewest digits that read back exactly (no
    exponents), so ``loads(dumps(m))`` gives back the same angles and
    positions bit for bit.

    Parameters
    ----------
    motion : Motion
    order : str, optional
        Convert every joint to this intrinsic rotation order first (see
        :meth:`Motion.with_order`). By default each joint keeps its channels
        and its angles are written as they are.

    Returns
    -------
    str
    """
    return "".join(_chunks(motion, order))


def save(path: str | os.PathLike[str], motion: Motion, *, order: str | None = None) -> Path:
    """Write a :class:`Motion` to a BVH file, atomically.

    The text goes to a temporary file in the same folder, which then replaces
    ``path`` (:func:`os.replace`); on any failure the temporary file is
    removed, so ``path`` is either the complete new file or untouched.
    ``load(save(path, m))`` reproduces the angles exactly, hence the rotations
    to rounding (a few 1e-16 rad); with ``order`` the rotations agree to about
    1e-15 rad.

    Parameters
    ----------
    path : str or os.PathLike
    motion : Motion
    order : str, optional
        Convert every joint to this intrinsic rotation order (such as
        ``"ZYX"``) first, through :func:`quatbatch.to_euler` and
        :func:`quatbatch.unwrap_euler` so the written curves stay continuous.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        A bad ``order``, a joint name that BVH cannot hold, joints not in
        depth-first order.
    """
    chunks = _chunks(motion, order)
    header = next(chunks)  # every check happens before the file system is touched
    target = Path(path)
    with atomic_open(target, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(header)
        for chunk in chunks:
            fh.write(chunk)
    return target
