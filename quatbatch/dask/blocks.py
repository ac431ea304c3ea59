"""What the Dask implementations share: arguments, checks before the graph, errors from blocks.

Checks that need only shapes and dtypes run when the graph is built and
raise the NumPy path's own message: the core's validators are called on a
zero-strided stand-in of the Dask array (no memory). Inside a block the
NumPy function runs on NumPy blocks, serially; a ``ValueError`` that names
an index (it carries an :class:`~quatbatch._validate.IndexedMessage`) is
restated with the block's offset added, so that it names the row in the
whole array.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import dask.array as da
import numpy as np

from .. import _jit
from .._validate import asarray, float_array, shape_name

__all__ = [
    "as_dask",
    "bind",
    "check_meta",
    "in_block",
    "known_sizes",
    "numpy_function",
    "one_chunk",
    "operand",
    "probe",
    "stand_in",
]


def numpy_function(public: Callable[..., Any]) -> Callable[..., Any]:
    """The NumPy function behind a public one: the ``__wrapped__`` that dask_dispatch sets."""
    func: Callable[..., Any] = public.__wrapped__  # type: ignore[attr-defined]  # (set at run time)
    return func


def bind(
    public: Callable[..., Any], args: tuple[Any, ...], kwargs: dict[str, Any]
) -> dict[str, Any]:
    """The call's arguments by parameter name, defaults filled in."""
    bound = inspect.signature(public).bind(*args, **kwargs)
    bound.apply_defaults()
    return dict(bound.arguments)


def operand(x: Any, name: str) -> Any:
    """A Dask array as it is; anything else as a NumPy array (lists, scalars)."""
    return x if isinstance(x, da.Array) else asarray(x, name)


def check_meta(x: Any, name: str, core: tuple[int, ...]) -> None:
    """Raise the NumPy path's error if ``x`` (NumPy or Dask) has a wrong dtype or core shape."""
    nc = len(core)
    if x.dtype.kind in "iuf" and x.ndim >= nc and tuple(x.shape[x.ndim - nc :]) == core:
        return
    if any(s != s for s in x.shape):  # unknown (NaN) chunk sizes
        raise ValueError(
            f"Expected `{name}` to have shape {shape_name(core)} with known sizes, got {x.shape}: "
            "call `compute_chunk_sizes()` on it first."
        )
    float_array(stand_in(x), name, core)  # both of its checks come before any copy
    raise AssertionError("unreachable: float_array accepted what check_meta refused")


def known_sizes(x: Any, name: str) -> None:
    """Scans and reductions need every chunk size: raise if one is unknown (NaN)."""
    if any(s != s for s in x.shape):
        raise ValueError(
            f"Expected `{name}` to have known chunk sizes, got shape {x.shape}: "
            "call `compute_chunk_sizes()` on it first."
        )


def stand_in(x: Any) -> np.ndarray:
    """A zero-strided NumPy array of ``x``'s shape and dtype (no memory): for error messages."""
    return np.broadcast_to(np.zeros((), x.dtype), x.shape)


def probe(core: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """One harmless value of a core shape: a unit quaternion, the identity, an axis, zeros."""
    if core == (4,):
        return np.array([1, 0, 0, 0], dtype=dtype)
    if core == (3, 3):
        return np.eye(3, dtype=dtype)
    if core == (3,):  # a direction (from_two_vectors needs a non-zero one)
        return np.array([1, 0, 0], dtype=dtype)
    if core == (6,):  # a 6D rotation: the first two axes
        return np.array([1, 0, 0, 0, 1, 0], dtype=dtype)
    return np.zeros(core, dtype=dtype)


def as_dask(x: Any) -> Any:
    """A Dask array of ``x`` (one chunk if it is NumPy)."""
    if isinstance(x, da.Array):
        return x
    return da.from_array(x, chunks=-1, name=False)


def one_chunk(x: Any, axes: Iterable[int]) -> Any:
    """``x`` rechunked so that each of ``axes`` is a single chunk (a no-op when already so)."""
    split = [a for a in axes if len(x.chunks[a]) > 1]
    return x.rechunk({a: -1 for a in split}) if split else x


@contextmanager
def in_block(start: tuple[int, ...] | None, names: Iterable[str] = ()) -> Iterator[None]:
    """Run NumPy code on one block: serial kernels, and errors restated for the whole array.

    ``start`` is the block's first index along the leading axes (None when
    unknown). An error's index is moved by it when the index refers to the
    result's shape or to an operand in ``names`` (those whose leading shape
    is the whole one); otherwise (a broadcast operand) the message says that
    the index is within the block.
    """
    try:
        with _jit.serial_only():
            yield
    except ValueError as exc:
        msg = getattr(exc, "indexed", None)
        if msg is None or msg.index is None:
            raise
        if start is not None and len(start) == len(msg.index):
            if msg.name is None or msg.name in names:
                raise msg.error(tuple(i + s for i, s in zip(msg.index, start))) from None
        raise msg.error(where=" within its Dask block") from None
