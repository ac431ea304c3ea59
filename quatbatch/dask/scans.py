"""``cumprod`` and ``unflip`` on Dask arrays: scans along a leading axis split into chunks.

Three steps, all ``map_blocks``: each chunk is summarized on its own (in
parallel); the summaries, a few rows per chunk, are carried from chunk to
chunk in one sequential pass; then every chunk after the first is scanned
again from its carried start (in parallel). The summaries and the rescans
are the NumPy functions themselves.

``cumprod`` carries the exclusive prefix product of the chunk products in
float64 (quaternion multiplication is associative), so the first two chunks
are bit for bit the NumPy result and later ones agree to a few eps (the
product is only regrouped). ``unflip`` carries the reference quaternion and
is bit for bit the NumPy result everywhere.

Not ``dask.array.cumreduction``: it combines a carried prefix with a chunk's
*scanned* values (``binop(prefix, scan(chunk))``), which regroups every
chunk after the first (and ``unflip``'s carried reference, the last row that
is neither zero nor NaN, is not a function of a chunk's last row alone).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, overload

import dask.array as da
import numpy as np

from .. import _jit, algebra, sequences
from .._dispatch import register
from .._validate import check_axis, float_array
from .blocks import bind, check_meta, known_sizes, numpy_function, one_chunk

__all__ = ["scan"]


def scan(public: Callable[..., Any], phases: tuple[Any, ...], *args: Any, **kwargs: Any) -> Any:
    """``public(q, axis)`` (``cumprod`` or ``unflip``) on a Dask ``q``: a lazy Dask array."""
    values = bind(public, args, kwargs)
    q, axis = values["q"], values["axis"]
    func = numpy_function(public)  # (the blocks get `public`: it pickles by reference)
    if not isinstance(q, da.Array):
        return func(q, axis=axis)
    check_meta(q, "q", (4,))
    known_sizes(q, "q")
    # The leading-axis and `axis` errors, and the output dtype, from a zero-size stand-in.
    dtype = func(np.zeros((0,) * (q.ndim - 1) + (4,), q.dtype), axis=axis).dtype
    ax = check_axis(axis, q.ndim - 1)
    q = one_chunk(q, [q.ndim - 1])
    sizes = q.chunks[ax]
    if 0 in sizes and len(sizes) > 1:  # empty chunks carry nothing and would need a special case
        q = q.rechunk({ax: tuple(c for c in sizes if c) or (0,)})
    meta = np.empty((0,) * q.ndim, dtype=dtype)
    whole = functools.partial(_scanned, public, ax)
    if len(q.chunks[ax]) == 1:
        return q.map_blocks(whole, meta=meta, dtype=dtype)
    summary, carry, resume, rows, summary_dtype = phases
    # 1. one small summary per chunk (in parallel)
    summ = q.map_blocks(
        functools.partial(summary, public, ax),
        chunks=_along(q.chunks, ax, (rows,) * len(q.chunks[ax])),
        meta=np.empty((0,) * q.ndim, dtype=summary_dtype or dtype),
    )
    # 2. the carried start of each chunk: a sequential pass over the summaries only
    nb = len(q.chunks[ax])
    carried = summ.rechunk({ax: -1}).map_blocks(
        functools.partial(carry, public, ax),
        chunks=_along(summ.chunks, ax, (nb,)),
        meta=np.empty((0,) * q.ndim, dtype=summ.dtype),
    )
    carried = carried.rechunk({ax: 1})
    # 3. every chunk but the first scanned again from its carried start (in parallel)
    first = q.chunks[ax][0]
    head = _take(q, ax, slice(0, first)).map_blocks(whole, meta=meta, dtype=dtype)
    rest = _take(q, ax, slice(first, None))
    rest = da.map_blocks(
        functools.partial(resume, public, ax, dtype),
        rest,
        _take(carried, ax, slice(1, None)),
        chunks=rest.chunks,
        meta=meta,
        dtype=dtype,
    )
    return da.concatenate([head, rest], axis=ax)


def _along(chunks: tuple[Any, ...], ax: int, new: tuple[Any, ...]) -> tuple[Any, ...]:
    return tuple(new if d == ax else c for d, c in enumerate(chunks))


@overload
def _take(x: np.ndarray, ax: int, index: Any) -> np.ndarray: ...
@overload
def _take(x: da.Array, ax: int, index: Any) -> da.Array: ...
def _take(x: Any, ax: int, index: Any) -> Any:
    """``x[..., index, ...]`` with ``index`` on axis ``ax``."""
    return x[(slice(None),) * ax + (index,)]


def _scanned(public: Callable[..., Any], ax: int, block: np.ndarray) -> np.ndarray:
    """The NumPy function on a block, with the serial kernels."""
    with _jit.serial_only():
        result: np.ndarray = numpy_function(public)(block, axis=ax)
        return result


# --------------------------------------------------------------------------- cumprod


def _cumprod_total(public: Callable[..., Any], ax: int, block: np.ndarray) -> np.ndarray:
    """The float64 product of a chunk along ``ax`` (its last running product), keeping ``ax``."""
    running = _scanned(public, ax, float_array(block, "q").astype(np.float64))
    n = running.shape[ax]
    return _take(running, ax, slice(n - 1, n))


def _cumprod_carry(public: Callable[..., Any], ax: int, totals: np.ndarray) -> np.ndarray:
    """Exclusive prefix products of the chunk totals: entry ``i`` is the product of chunks < i."""
    running = _scanned(public, ax, totals)
    # entry 0 is never used (the first chunk has nothing before it)
    return np.concatenate([_take(running, ax, slice(0, 1)), _take(running, ax, slice(0, -1))], ax)


def _cumprod_resume(
    public: Callable[..., Any],
    ax: int,
    dtype: np.dtype[np.floating],
    block: np.ndarray,
    prefix: np.ndarray,
) -> np.ndarray:
    """The running product of a chunk continued from ``prefix`` (float64), in ``dtype``."""
    x = float_array(block, "q").astype(np.float64)
    running = _scanned(public, ax, np.concatenate([prefix, x], axis=ax))
    return _take(running, ax, slice(1, None)).astype(dtype)


# --------------------------------------------------------------------------- unflip


def _valid(x: np.ndarray) -> np.ndarray:
    """The rows ``unflip`` takes as reference: ``|q|²`` (float64, as the kernel's) not 0 nor NaN."""
    n = algebra.norm(x.astype(np.float64, copy=False))  # the kernels' norm2, square-rooted
    valid: np.ndarray = (n != 0.0) & (n == n)
    return valid


def _row(x: np.ndarray, ax: int, index: np.ndarray) -> np.ndarray:
    """Row ``index[...]`` of each column of ``x`` along ``ax`` (``index`` has ``ax`` of size 1)."""
    return np.take_along_axis(x, index[..., None], axis=ax)


def _unflip_summary(public: Callable[..., Any], ax: int, block: np.ndarray) -> np.ndarray:
    """Per column: the first valid row, and the last reference when it is kept and when flipped.

    Stacked along ``ax`` (3 rows); NaN rows for a column without a valid row.
    Which of the two last references holds depends only on whether the first
    valid row is flipped against the reference carried into the chunk.
    """
    x = float_array(block, "q")
    valid = _valid(x)
    has: np.ndarray = np.any(valid, axis=ax, keepdims=True)
    k = x.shape[ax]
    first = np.argmax(valid, axis=ax, keepdims=True)
    last = k - 1 - np.argmax(np.flip(valid, axis=ax), axis=ax, keepdims=True)
    f = np.where(has[..., None], _row(x, ax, first), np.nan).astype(x.dtype)
    kept = _scanned(public, ax, x)
    flipped = _scanned(public, ax, np.concatenate([-f, x], axis=ax))  # -f forces f to flip
    out = np.concatenate([f, _row(kept, ax, last), _row(flipped, ax, last + 1)], axis=ax)
    return np.where(np.repeat(has, 3, axis=ax)[..., None], out, np.nan).astype(x.dtype)


def _unflip_carry(public: Callable[..., Any], ax: int, summ: np.ndarray) -> np.ndarray:
    """The reference carried into each chunk (NaN where none yet), a sequential pass over chunks."""
    nb = summ.shape[ax] // 3
    ref = np.full(_take(summ, ax, slice(0, 1)).shape, np.nan, dtype=summ.dtype)
    refs = []
    for i in range(nb):
        refs.append(ref)
        f, l_kept, l_flipped = (_take(summ, ax, slice(3 * i + j, 3 * i + j + 1)) for j in range(3))
        # the kernel itself decides whether f flips against ref
        decided = _take(_scanned(public, ax, np.concatenate([ref, f], axis=ax)), ax, slice(1, 2))
        flip = (decided != f).any(axis=-1, keepdims=True)
        has = ~np.isnan(f[..., :1])
        ref = np.where(has, np.where(flip, l_flipped, l_kept), ref)
    return np.concatenate(refs, axis=ax)


def _unflip_resume(
    public: Callable[..., Any],
    ax: int,
    dtype: np.dtype[np.floating],
    block: np.ndarray,
    ref: np.ndarray,
) -> np.ndarray:
    """``unflip`` of a chunk with the carried reference in front of it (then dropped)."""
    x = float_array(block, "q")
    out = _scanned(public, ax, np.concatenate([ref.astype(x.dtype), x], axis=ax))
    return _take(out, ax, slice(1, None))


#: Per function: summary, carry, resume, the summary's rows per chunk and its dtype
#: (None: the result's).
PHASES = {
    sequences.cumprod: (_cumprod_total, _cumprod_carry, _cumprod_resume, 1, np.float64),
    sequences.unflip: (_unflip_summary, _unflip_carry, _unflip_resume, 3, None),
}

for _public, _phases in PHASES.items():
    register(_public, functools.partial(scan, _public, _phases))
