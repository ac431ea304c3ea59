"""Atomic file writes, shared by the BVH and glTF writers and the command line.

The data goes to a temporary file in the target's folder (``.NAME.RANDOM.tmp``,
created exclusively, with the usual permissions), is flushed to disk, and then
replaces the target with :func:`os.replace`, which is atomic on one file
system. On any failure, an interrupt included, the temporary file is removed:
the target is either the complete new file or untouched.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_open", "atomic_write"]


def _temporary(target: Path) -> tuple[int, Path]:
    """Create the temporary file beside ``target``; return its descriptor and path."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:  # pragma: no cover - 48 random bits
            continue


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb", **kwargs: Any) -> Iterator[IO]:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends without error.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder must exist.
    mode : {"wb", "w"}
        Binary or text; ``kwargs`` (``encoding``, ``newline``) go to :func:`os.fdopen`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from quatbatch.io._atomic import atomic_open
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_open(target, "w", encoding="utf-8") as fh:
    ...     _ = fh.write("complete")
    >>> target.read_text(), sorted(p.name for p in target.parent.iterdir())
    ('complete', ['out.txt'])
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"Expected `mode` to be 'wb' or 'w', got {mode!r}.")
    target = Path(path)
    fd, tmp = _temporary(target)
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`); return the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)
