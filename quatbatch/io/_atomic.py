"""Atomic file writes, shared by the BVH and glTF writers and the command line; safe reads.

One file (:func:`atomic_open`, :func:`atomic_write`): the data goes to a
temporary file in the target's folder, created exclusively, is flushed to
disk, takes the permission bits of the file it replaces (a new file gets the
umask default), and then replaces the target with :func:`os.replace`, which is
atomic on one file system. On any failure, an interrupt included, the
temporary file is removed: the target is either the complete new file or
untouched.

A set of files (:func:`commit_files`: a ``.gltf`` and its ``.bin`` and
images): the other files must have names that no file of the old set uses for
other bytes (the glTF writer names them by their content), so they are put in
place first without touching the old set; the main file is replaced last (the
commit: one rename); then the old set's own files are removed. A kill at any
moment leaves the old set or the new one, each complete; at worst a file of
either set that nothing refers to stays behind.

Temporary names are ``.NAME.PID-HOST-RANDOM.tmp``: the writer's process id,
the CRC-32 of its host name (8 hex digits) and 48 random bits (12 hex
digits). A process's first write into a folder removes the temporaries there
whose writer ran on this host and is no longer running (after a kill). A
liveness test, not an age: a slow or suspended writer keeps its file however
old it is, and a reused process id can only delay a removal. Names from
another host (a shared folder) are left alone, since their writer cannot be
tested from here, and so is every name of another pattern.

Reading (:func:`read_regular`): a regular file only (a FIFO or a device
named by a file is refused, and can never block), exactly the bytes asked for.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import socket
import stat
import zlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any, TypeVar

__all__ = ["ShortFile", "atomic_open", "atomic_write", "commit_files", "read_regular"]

T = TypeVar("T")

_HOST = f"{zlib.crc32(socket.gethostname().encode('utf-8', 'replace')):08x}"
_STALE = re.compile(r"\..+\.(?P<pid>\d+)-(?P<host>[0-9a-f]{8})-[0-9a-f]{12}\.tmp")
#: Folders whose stale temporaries this process has removed already (once each).
_CLEANED: set[str] = set()


def _alive(pid: int) -> bool:
    """Whether process `pid` of this host runs (True when that cannot be told)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # PermissionError: another user's; a number too large
        return True
    return True


def remove_stale(folder: Path) -> None:
    """Remove the temporaries in `folder` left by writers of this host that no longer run."""
    if os.name == "nt":  # os.kill(pid, 0) would terminate the process there
        return
    key = os.path.abspath(folder)
    if key in _CLEANED:
        return
    _CLEANED.add(key)
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            m = _STALE.fullmatch(entry.name)
            if m and m["host"] == _HOST and not _alive(int(m["pid"])):
                with contextlib.suppress(OSError):
                    if entry.is_file(follow_symlinks=False):
                        os.unlink(entry.path)


def _temporary(target: Path) -> tuple[int, Path]:
    """Create the temporary file beside ``target``; return its descriptor and path."""
    remove_stale(target.parent)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    name = target.name if len(target.name) <= 60 else target.name[:60]  # NAME_MAX: 255 bytes
    while True:
        tmp = target.with_name(f".{name}.{os.getpid()}-{_HOST}-{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:  # pragma: no cover - 48 random bits
            continue
        except OSError as exc:  # name the file asked for, not the temporary
            raise type(exc)(exc.errno, exc.strerror, str(target)) from None


def _permissions(fd: int, tmp: Path, like: Path) -> None:
    """Give the temporary the permission bits of `like` when it is a file (else: the umask's)."""
    try:
        st = os.stat(like)
    except (OSError, ValueError):
        return
    if stat.S_ISREG(st.st_mode):
        bits = stat.S_IMODE(st.st_mode) & 0o777
        if hasattr(os, "fchmod"):
            os.fchmod(fd, bits)
        else:  # pragma: no cover - Windows before Python 3.13
            os.chmod(tmp, bits)


def _sync_folder(folder: Path) -> None:
    """Make the renames in `folder` durable (POSIX; where folders cannot be synced, nothing)."""
    if os.name == "nt":
        return
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def _staged(target: Path, mode: str, like: Path | None, ready: Callable[[Path], Any] | None,
            **kwargs: Any) -> Iterator[IO[Any]]:  # fmt: skip
    """The temporary file of `target`: written by the block, synced, checked, then moved."""
    if mode not in ("wb", "w"):
        raise ValueError(f"Expected `mode` to be 'wb' or 'w', got {mode!r}.")
    fd, tmp = _temporary(target)
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            _permissions(fh.fileno(), tmp, target if like is None else like)
            os.fsync(fh.fileno())
        if ready is not None:
            ready(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "wb", *, like: str | os.PathLike[str] | None = None,
    **kwargs: Any,
) -> Iterator[IO[Any]]:  # fmt: skip
    """Open a temporary file that replaces ``path`` when the ``with`` block ends without error.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder must exist.
    mode : {"wb", "w"}
        Binary or text; ``kwargs`` (``encoding``, ``newline``) go to :func:`os.fdopen`.
    like : str or os.PathLike, optional
        The file whose permission bits the new file takes when it exists
        (default: `path` itself, so that a replaced file keeps its mode).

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
    with _staged(Path(path), mode, None if like is None else Path(like), None, **kwargs) as fh:
        yield fh


def atomic_write(
    path: str | os.PathLike[str], data: bytes, *, like: str | os.PathLike[str] | None = None
) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`); return the path."""
    with atomic_open(path, "wb", like=like) as fh:
        fh.write(data)
    return Path(path)


def commit_files(
    main: Path,
    payload: bytes,
    others: dict[Path, bytes],
    *,
    remove: Iterable[Path] = (),
    check: Callable[[Path], T] | None = None,
) -> T | None:
    """Write `main` and the files it needs; a kill at any moment leaves the old set or the new.

    Parameters
    ----------
    main : Path
        The file that refers to the others (a ``.gltf``): replaced last.
    payload : bytes
        Its new content.
    others : dict of Path to bytes
        The files `main` needs. Each name must be one that the old set does
        not use for other bytes (a name derived from the content, or a file
        created only where none exists): it is written (atomically, with
        `main`'s permission bits when `main` exists) unless it holds these
        bytes already. Missing folders are created.
    remove : iterable of Path
        Files of the old set to remove once `main` is replaced (those that
        are not in `others`).
    check : callable, optional
        Called with the temporary file of `main` (the others in place) before
        it replaces `main`; an exception aborts the commit. Its result is
        returned.

    On an error before the commit, the files this call created are removed
    and `main` is untouched.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from quatbatch.io._atomic import commit_files
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = commit_files(folder / "a.txt", b"see a.1", {folder / "a.1": b"one"})
    >>> _ = commit_files(folder / "a.txt", b"see a.2", {folder / "a.2": b"two"},
    ...                  remove=[folder / "a.1"])
    >>> sorted(p.name for p in folder.iterdir()), (folder / "a.txt").read_bytes()
    (['a.2', 'a.txt'], b'see a.2')
    """
    created: list[Path] = []
    outcome: list[T] = []
    try:
        for target, content in others.items():
            if _holds(target, content):
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            existed = os.path.lexists(target)
            atomic_write(target, content, like=main)
            if not existed:
                created.append(target)
        for folder in {t.parent for t in others}:
            _sync_folder(folder)
        ready = None if check is None else (lambda tmp: outcome.append(check(tmp)))
        with _staged(main, "wb", None, ready) as fh:
            fh.write(payload)
    except BaseException:
        for target in created:
            with contextlib.suppress(OSError):
                os.unlink(target)
        raise
    _sync_folder(main.parent)
    keep = {os.path.abspath(p) for p in (main, *others)}
    for old in remove:
        if os.path.abspath(old) not in keep:
            with contextlib.suppress(OSError):
                os.unlink(old)
    return outcome[0] if outcome else None


def _holds(path: Path, data: bytes) -> bool:
    """Whether `path` is a regular file holding exactly `data`."""
    try:
        return os.stat(path).st_size == len(data) and read_regular(path, len(data)) == data
    except (OSError, ValueError, ShortFile):
        return False


# -- reading


class ShortFile(Exception):
    """A file shorter than the bytes asked for."""

    def __init__(self, size: int):
        super().__init__(f"the file has {size} bytes")
        self.size = size


def read_regular(file: Path, length: int | None = None) -> bytes:
    """The first `length` bytes (all when None) of `file`, which must be a regular file.

    Raises OSError when it cannot be opened or read, ValueError (saying what
    it is) when it is not a regular file (checked by name, then on the opened
    descriptor, which is opened non-blocking so that a FIFO swapped in cannot
    block), ShortFile when it has fewer than `length` bytes.
    """
    _regular(os.stat(file))
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    fd = os.open(file, flags | getattr(os, "O_BINARY", 0))
    with open(fd, "rb", closefd=True) as fh:
        size = _regular(os.fstat(fd))
        if length is not None and size < length:
            raise ShortFile(size)
        data = fh.read(size if length is None else length)
    if length is not None and len(data) < length:  # it shrank while being read
        raise ShortFile(len(data))
    return data


def _regular(st: os.stat_result) -> int:
    """The size of a regular file's stat; ValueError naming any other kind of file."""
    if stat.S_ISREG(st.st_mode):
        return st.st_size
    kind = ("a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
            else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a file")  # fmt: skip
    raise ValueError(f"{kind}, not a regular file")
