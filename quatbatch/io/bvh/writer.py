"""Writing BVH: the hierarchy text, the MOTION rows in chunks, :func:`dumps`, :func:`save`.

Numbers are written with the fewest digits that read back exactly (no
exponents); :func:`save` writes through a temporary file, so a failure never
leaves a partial file.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_open
from .model import Motion, layout

__all__ = ["dumps", "save"]

#: Frames formatted per chunk by :func:`save` (a module constant so tests can shrink it).
_CHUNK_FRAMES = 1024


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


def _check_finite(m: Motion) -> None:
    """Refuse NaN and infinity in what a file would hold: offsets and the MOTION values."""
    for j in np.flatnonzero(~np.all(np.isfinite(m.offsets), axis=1))[:1].tolist():
        raise ValueError(
            f"`motion.offsets[{j}]` (joint {m.names[j]!r}) is {m.offsets[j].tolist()}: "
            "BVH values must be finite."
        )
    for e in np.flatnonzero(~np.all(np.isfinite(m.end_site_offsets), axis=1))[:1].tolist():
        raise ValueError(
            f"`motion.end_site_offsets[{e}]` (the End Site of joint "
            f"{m.names[m.end_site_parents[e]]!r}) is {m.end_site_offsets[e].tolist()}: "
            "BVH values must be finite."
        )
    rj, rk, rc, pj, pa, pc = layout(m.channels)
    for name, values, j, slot, col in (
        ("euler", m.euler, rj, rk, rc),
        ("positions", m.positions, pj, pa, pc),
    ):
        written = values[:, j, slot]  # (F, columns): what the MOTION rows hold
        if not np.isfinite(written).all():
            f, c = (int(i) for i in np.argwhere(~np.isfinite(written))[0])
            labels = [f"{n}.{ch}" for n, chs in zip(m.names, m.channels, strict=True) for ch in chs]
            raise ValueError(
                f"`motion.{name}` at frame {f}, channel {labels[col[c]]}, is "
                f"{float(written[f, c])!r}: BVH values must be finite."
            )


def _header(m: Motion) -> str:
    nj = m.n_joints
    children: list[list[int]] = [[] for _ in range(nj)]
    roots: list[int] = []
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
    _check_finite(m)
    header = _header(m)

    def rows() -> Iterator[str]:
        rj, rk, rc, pj, pa, pc = layout(m.channels)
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
        depth-first order, a NaN or infinite value among those the file would
        hold (offsets, end-site offsets, the angles and positions of the
        channels), named by frame and channel; nothing is written then.
    """
    chunks = _chunks(motion, order)
    header = next(chunks)  # every check happens before the file system is touched
    target = Path(path)
    with atomic_open(target, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(header)
        for chunk in chunks:
            fh.write(chunk)
    return target
