"""Reading BVH: the hierarchy tokenizer and parser, the MOTION block, :func:`load`, :func:`loads`.

The hierarchy is read token by token (:class:`_Tokens` keeps the line
numbers for the messages), one small handler per keyword; the MOTION block in
one call of NumPy's C text reader, with a row-by-row pass only to locate a bad
row. Every error is a :class:`ValueError` naming the source and the line.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .model import CHANNEL_NAMES, Motion, canonical_channels, layout, rotation_order

__all__ = ["load", "loads"]

#: With no channels there are no rows to count: the header's count is used, up to this.
_MAX_EMPTY_FRAMES = 10**6

_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_FRAMES = re.compile(r"frames\s*:\s*(.*)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s+time\s*:\s*(.*)", re.IGNORECASE)
_NOT_CONVERTED = re.compile(r"could not convert string (.+?) to float")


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


def _number(tz: _Tokens, tok: str, what: str, label: str) -> float:
    """A decimal number (no nan, inf or hex), finite as a float64 (``1e309`` is refused)."""
    if not _NUMBER.fullmatch(tok):
        raise tz.error(tz.line, f"expected a number in {what}, got {tok!r} ({label}).")
    value = float(tok)
    if not np.isfinite(value):
        raise tz.error(
            tz.line, f"expected a finite number in {what}, got {tok!r}, beyond float64 ({label})."
        )
    return value


@dataclass
class _Hierarchy:
    """The joints and end sites read so far, and the open braces (innermost last)."""

    tz: _Tokens
    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float]] = field(default_factory=list)
    channels: list[list[str]] = field(default_factory=list)
    es_parents: list[int] = field(default_factory=list)
    es_offsets: list[list[float]] = field(default_factory=list)
    stack: list[_Node] = field(default_factory=list)

    @property
    def top(self) -> _Node | None:
        return self.stack[-1] if self.stack else None

    def open_brace(self, after: str) -> int:
        """Read the '{' after a ROOT, JOINT or End Site; its line."""
        tz = self.tz
        brace = tz.next()
        if brace != "{":
            got = "the end of the file" if brace is None else repr(brace)
            raise tz.error(tz.line, f"expected '{{' after {after}, got {got}.")
        return tz.line

    def joint(self, tok: str, line: int) -> None:
        tz, top, word = self.tz, self.top, tok.upper()
        if word == "ROOT" and top is not None:
            raise tz.error(line, f"ROOT inside {top.label} (line {top.line}).")
        if word == "JOINT" and top is None:
            raise tz.error(line, "JOINT outside any ROOT.")
        if top is not None and top.joint < 0:
            raise tz.error(line, f"JOINT inside {top.label} (line {top.line}).")
        name = tz.name()
        if not name:
            raise tz.error(line, f"{tok} without a name.")
        brace = self.open_brace(f"{tok} {name!r}")
        if top is not None:
            top.children = True
        self.names.append(name)
        self.parents.append(-1 if top is None else top.joint)
        self.offsets.append([0.0, 0.0, 0.0])
        self.channels.append([])
        self.stack.append(_Node(len(self.names) - 1, f"joint {name!r}", line, brace))

    def end_site(self, tok: str, line: int) -> None:
        tz, top = self.tz, self.top
        if top is None or top.joint < 0:
            where = "outside any joint" if top is None else f"inside {top.label}"
            raise tz.error(line, f"End Site {where}.")
        site = tz.next()
        if site is None or site.upper() != "SITE" or tz.line != line:
            raise tz.error(line, f"expected 'End Site', got {tok!r} {site!r}.")
        tz.name()  # some exporters name their end sites; the name is not kept
        brace = self.open_brace("End Site")
        top.children = True
        self.es_parents.append(top.joint)
        self.es_offsets.append([0.0, 0.0, 0.0])
        label = f"the End Site of joint {self.names[top.joint]!r}"
        self.stack.append(_Node(-1, label, line, brace))

    def offset(self, tok: str, line: int) -> None:
        tz, top = self.tz, self.top
        if top is None:
            raise tz.error(line, "OFFSET outside any joint.")
        if top.offset:
            raise tz.error(line, f"a second OFFSET in {top.label}.")
        vals = tz.take(3)
        if len(vals) != 3:
            raise tz.error(line, f"expected 3 numbers after OFFSET, got {len(vals)}.")
        xyz = [_number(tz, v, "OFFSET", top.label) for v in vals]
        (self.offsets[top.joint] if top.joint >= 0 else self.es_offsets[-1])[:] = xyz
        top.offset = True

    def channel_list(self, tok: str, line: int) -> None:
        tz, top = self.tz, self.top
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
        while more and more[0].group().lower() in CHANNEL_NAMES:
            vals.append(more.pop(0).group())
        if int(count[0]) != len(vals):
            raise tz.error(line, f"CHANNELS {count[0]} is followed by {len(vals)} channel names.")
        try:
            chs = canonical_channels(vals, top.label)
            rotation_order(chs, top.label)
        except ValueError as e:
            raise tz.error(line, str(e)) from None
        self.channels[top.joint] = chs
        top.channels = True

    def close(self, tok: str, line: int) -> None:
        tz, top = self.tz, self.top
        if top is None:
            raise tz.error(line, "'}' without a matching '{' (unbalanced braces).")
        if not top.offset:
            raise tz.error(line, f"{top.label} (line {top.line}) has no OFFSET.")
        self.stack.pop()

    def stray_brace(self, tok: str, line: int) -> None:
        raise self.tz.error(
            line, "unexpected '{' (expected it only after ROOT, JOINT or End Site)."
        )

    def motion(self, line: int) -> None:
        """Check that the hierarchy is complete where ``MOTION`` starts."""
        tz, top = self.tz, self.top
        if top is not None:
            raise tz.error(
                line,
                f"MOTION inside {top.label}: its '{{' at line {top.brace} is not closed "
                "(unbalanced braces).",
            )
        if not self.names:
            raise tz.error(line, "no joints: expected a ROOT before MOTION.")
        extra = tz.rest()
        if extra:
            raise tz.error(line, f"unexpected {' '.join(extra)!r} after MOTION.")

    def unexpected(self, tok: str, line: int) -> None:
        expected = (
            "ROOT or MOTION" if self.top is None else "JOINT, End Site, OFFSET, CHANNELS or '}'"
        )
        raise self.tz.error(line, f"unexpected {tok!r}; expected {expected}.")

    def end_of_file(self) -> ValueError:
        """The error for a file that ends before ``MOTION``."""
        tz, top = self.tz, self.top
        if top is not None:
            return tz.error(
                tz.line,
                f"the file ends inside {top.label} (its '{{' at line {top.brace} is never "
                "closed): unbalanced braces.",
            )
        return tz.error(tz.line, "missing MOTION section (the file ends after the hierarchy).")


#: The handler of each hierarchy keyword (upper case) or brace.
_HANDLERS = {
    "ROOT": _Hierarchy.joint,
    "JOINT": _Hierarchy.joint,
    "END": _Hierarchy.end_site,
    "OFFSET": _Hierarchy.offset,
    "CHANNELS": _Hierarchy.channel_list,
    "}": _Hierarchy.close,
    "{": _Hierarchy.stray_brace,
}


def _parse_hierarchy(tz: _Tokens) -> _Hierarchy:
    """Read from ``HIERARCHY`` to ``MOTION`` (the tokenizer is left on the MOTION line)."""
    tok = tz.next()
    if tok is None:
        raise tz.error(1, "the file is empty (expected HIERARCHY).")
    if tok.upper() != "HIERARCHY":
        raise tz.error(tz.line, f"expected HIERARCHY at the start of the file, got {tok!r}.")
    h = _Hierarchy(tz)
    while (tok := tz.next()) is not None:
        word = tok.upper()
        if word == "MOTION":
            h.motion(tz.line)
            return h
        _HANDLERS.get(word, _Hierarchy.unexpected)(h, tok, tz.line)
    raise h.end_of_file()


def _next_nonblank(lines: list[str], i: int) -> int:
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def _motion_header(lines: list[str], i: int, err: Any) -> tuple[int, int, float, int]:
    """Read ``Frames:`` and ``Frame Time:`` from line index ``i`` on.

    Returns the header's frame count, the line number of ``Frames:``, the
    frame time and the index of the first row line.
    """
    i = _next_nonblank(lines, i)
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
    if not _NUMBER.fullmatch(ft) or not 0 < float(ft) < np.inf or not np.isfinite(1.0 / float(ft)):
        raise err(
            i + 1,
            "expected a positive number of seconds (finite, with a finite frame rate 1/T) "
            f"after 'Frame Time:', got {ft[:40]!r}.",
        )
    return n_header, frames_line, float(ft), i + 1


def _motion_rows(
    lines: list[str], start: int, labels: list[str], n_header: int, frames_line: int, err: Any
) -> np.ndarray:
    """The MOTION rows from line index ``start`` on, shape (F, n_ch), finite.

    ``labels`` names the columns (``Joint.Xrotation``) for the messages.
    """
    n_ch = len(labels)
    data_lines = lines[start:]
    has_data = any(line.strip(" \t") for line in data_lines)
    if n_ch == 0:
        if has_data:
            j = _next_nonblank(lines, start)
            raise err(j + 1, "values in the MOTION block, but the hierarchy has no channels.")
        if n_header > _MAX_EMPTY_FRAMES:
            raise err(frames_line, f"{n_header} frames in a file without channels.")
        return np.empty((n_header, 0))
    if not has_data:
        return np.empty((0, n_ch))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt(data_lines, dtype=np.float64, comments=None, ndmin=2)
    except Exception as e:  # located and explained below
        _raise_row_error(data_lines, start, n_ch, err, e)
    if data.shape[0] == 0:
        return np.empty((0, n_ch))
    if data.shape[1] != n_ch:
        _raise_row_error(data_lines, start, n_ch, err, None)
    if not np.isfinite(data).all():
        _raise_not_finite(data, data_lines, start, labels, err)
    return data


def _raise_not_finite(
    data: np.ndarray, lines: list[str], start: int, labels: list[str], err: Any
) -> NoReturn:
    """Raise for the first NaN or infinite value (``nan``, ``inf``, ``1e309``) of the rows."""
    r, c = (int(i) for i in np.argwhere(~np.isfinite(data))[0])
    rows = [idx for idx, line in enumerate(lines) if line.split()]  # the reader skips blank ones
    tok = lines[rows[r]].split()[c]
    raise err(
        start + rows[r] + 1,
        f"frame index {r}, channel {labels[c]}: {tok[:40]!r} is not a finite number "
        "(MOTION values must be finite).",
    )


def _parse(text: str, source: str) -> tuple[Motion, list[str]]:
    """Parse BVH text; return the motion and the warning messages to emit."""
    if text.startswith("\ufeff"):
        text = text[1:]
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    tz = _Tokens(lines, source)
    h = _parse_hierarchy(tz)
    n_header, frames_line, frame_time, start = _motion_header(lines, tz.i + 1, tz.error)
    channels = h.channels
    labels = [f"{name}.{c}" for name, chs in zip(h.names, channels, strict=True) for c in chs]
    data = _motion_rows(lines, start, labels, n_header, frames_line, tz.error)
    messages = []
    if data.shape[0] != n_header:
        messages.append(
            f"{source}: the header says {n_header} frames (line {frames_line}) but the MOTION "
            f"block has {data.shape[0]} rows; using the {data.shape[0]} rows."
        )
    nj = len(h.names)
    f = data.shape[0]
    offsets = np.array(h.offsets, dtype=np.float64).reshape(nj, 3)
    rj, rk, rc, pj, pa, pc = layout(channels)
    euler = np.zeros((f, nj, 3))
    euler[:, rj, rk] = data[:, rc]
    positions = np.repeat(offsets[None], f, axis=0)
    positions[:, pj, pa] = data[:, pc]
    motion = Motion(
        names=h.names,
        parents=np.array(h.parents, dtype=np.int64),
        offsets=offsets,
        channels=channels,
        frame_time=frame_time,
        euler=euler,
        positions=positions,
        end_site_parents=np.array(h.es_parents, dtype=np.int64),
        end_site_offsets=np.array(h.es_offsets, dtype=np.float64).reshape(-1, 3),
    )
    return motion, messages


def _raise_row_error(lines: list[str], start: int, n_ch: int, err: Any, cause: Any) -> NoReturn:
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
        Malformed file: truncated or over-long rows, non-numbers, values
        that are not finite (``nan``, ``inf``, ``1e309`` in a MOTION row, with
        the frame index and the channel as ``Joint.Xrotation``; an OFFSET
        beyond float64), unbalanced braces, unknown channels, a missing MOTION
        section or ``Frames:`` / ``Frame Time:`` line, a Frame Time that is
        not positive and finite (or whose 1/T overflows), no joints. The
        message names the file and line.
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
