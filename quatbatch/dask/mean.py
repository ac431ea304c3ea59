"""``mean`` on Dask arrays: a reduction over chunks with the NumPy path's own steps.

Each chunk runs the steps of :func:`quatbatch.mean` up to the sums
(``sequences.mean_view``, ``mean_weights``, ``mean_sums``: the same kernel, the
same terms), the 4x4 sums and the total weights of the chunks are added by
Dask's ``sum`` (a tree), and ``sequences.mean_of_sums`` takes the eigenvector
and the canonical sign at the end. Within a few eps of the NumPy result (the
sums are regrouped). Weights are divided by their overall maximum, as on the
NumPy path.

Not ``dask.array.reduction``: its chunk function sees one array and not its
block's place, and the sums need the weights beside ``q`` and the place (for
the index of a zero quaternion); ``map_blocks`` gives both (``block_info``).
"""

from __future__ import annotations

import functools
from math import prod
from typing import Any

import dask.array as da
import numpy as np

from .. import sequences
from .._dispatch import register
from .._validate import check_axis, float_array
from .blocks import (
    as_dask,
    bind,
    check_meta,
    in_block,
    known_sizes,
    numpy_function,
    one_chunk,
    operand,
    probe,
)

__all__ = ["mean"]

#: Per set: the 16 entries of ``Σ w q̂ q̂ᵀ`` and ``Σ w``.
_SUMS = 17


def mean(*args: Any, **kwargs: Any) -> Any:
    """``quatbatch.mean`` with Dask arguments: a lazy Dask array."""
    public = sequences.mean
    values = bind(public, args, kwargs)
    q, weights, axis = values["q"], values["weights"], values["axis"]
    if not isinstance(q, da.Array) and not isinstance(weights, da.Array):
        return numpy_function(public)(q, weights, axis=axis)
    q = operand(q, "q")
    check_meta(q, "q", (4,))
    known_sizes(q, "q")
    lead = q.shape[:-1]
    nl = len(lead)
    reduced = tuple(range(nl)) if axis is None else (check_axis(axis, nl),)
    w = None
    if weights is not None:
        w = operand(weights, "weights")
        check_meta(w, "weights", ())
        known_sizes(w, "weights")
        sequences.check_weights_shape(w.shape, lead)
    if prod(q.shape) == 0:  # no values: the NumPy function decides (an error, or an empty result)
        w_np = w if w is None or isinstance(w, np.ndarray) else np.ones(w.shape, w.dtype)
        return da.from_array(numpy_function(public)(np.zeros(q.shape, q.dtype), w_np, axis=axis))
    dtype = numpy_function(public)(probe((4,), q.dtype)).dtype

    q = one_chunk(as_dask(q), [nl])
    args_: list[Any] = [q]
    if w is not None:
        # the weights follow the chunks of q (a trailing axis of 1 aligns them with its last axis)
        w = as_dask(w).astype(dtype)
        chunks = q.chunks[nl - w.ndim : nl]
        w = w.rechunk(tuple(c if s != 1 else -1 for c, s in zip(chunks, w.shape)))
        args_ += [w[..., None], w.max()]
    chunks = tuple((1,) * len(c) if i in reduced else c for i, c in enumerate(q.chunks[:nl]))
    partial = da.map_blocks(
        functools.partial(_sums, reduced, dtype),
        *args_,
        chunks=(*chunks, (_SUMS,)),
        meta=np.empty((0,) * (nl + 1)),
        dtype=np.float64,
    )
    total = partial.sum(axis=reduced, dtype=np.float64)
    return total.map_blocks(
        functools.partial(_finish, dtype),
        chunks=(*total.chunks[:-1], (4,)),
        meta=np.empty((0,) * total.ndim, dtype=dtype),
        dtype=dtype,
    )


def _start(
    block_info: dict[int | None, dict[str, Any]] | None, ndim: int
) -> tuple[int, ...] | None:
    """The first index of the block of the first argument, along its first ``ndim`` axes."""
    if not block_info or 0 not in block_info:
        return None
    return tuple(int(lo) for lo, _ in block_info[0]["array-location"][:ndim])


def _sums(
    reduced: tuple[int, ...],
    dtype: np.dtype[np.floating],
    qb: np.ndarray,
    wb: np.ndarray | None = None,
    top: Any = None,
    block_info: dict[int | None, dict[str, Any]] | None = None,
) -> np.ndarray:
    """A chunk's sums per set, reduced axes kept with length 1, sums along a last axis of 17."""
    lead = qb.shape[:-1]
    with in_block(_start(block_info, len(lead)), ("q",)):
        q = float_array(qb, "q")
        axis = None if len(reduced) == len(lead) else reduced[0]
        view, _ = sequences.mean_view(q, axis)
        w = None if wb is None else wb[..., 0]
        w = sequences.mean_weights(w, lead, dtype, view.shape[:3], top=top)
        mats, wsum = sequences.mean_sums(q, view, w)
    out = np.concatenate([mats.reshape(-1, 16), wsum[:, None]], axis=-1)
    return out.reshape((*(1 if i in reduced else s for i, s in enumerate(lead)), _SUMS))


def _finish(
    dtype: np.dtype[np.floating],
    total: np.ndarray,
    block_info: dict[int | None, dict[str, Any]] | None = None,
) -> np.ndarray:
    """The means of the summed sets of one block of the result."""
    with in_block(_start(block_info, total.ndim - 1)):
        return sequences.mean_of_sums(
            total[..., :16].reshape(-1, 4, 4), total[..., 16].reshape(-1), total.shape[:-1], dtype
        )


register(sequences.mean, mean)
