"""Dask arrays in, lazy Dask arrays out: the one decorator behind every public array function.

``@dask_aware(...)`` sits above each public function of the core API. A call
with NumPy input (or lists, scalars) goes straight to the function: the check
is one dictionary look-up while Dask is not imported, plus a type test per
array parameter once it is; Dask itself is never imported by quatbatch.
When an array argument is a ``dask.array.Array`` the function is not run:
a lazy Dask array is returned instead, whose blocks are computed by the same
NumPy function (so element-wise results are bit for bit those of the NumPy
path), chunked along the leading axes like the inputs; the component axis (4,
3 or 3x3) is always one chunk (an input that splits it is rechunked).

Three kinds of function:

``rows`` (the default)
    Every output row depends on the matching input rows only: ``norm``,
    ``multiply``, ``slerp``, conversions, Euler angles... ``dask_aware(q=(4,),
    t=())`` names the array parameters and the trailing (core) shape of each;
    other parameters (``seq``, ``degrees``, ``shortest``) pass through.
    Leading axes broadcast like NumPy; NumPy and scalar arguments mix with
    Dask ones. Functions with several outputs (``to_axis_angle``) return a
    tuple of Dask arrays.
``cumprod`` / ``unflip``
    Scans along a leading axis that may be split into chunks: each chunk is
    scanned on its own, the chunk summaries are propagated sequentially (only
    a few rows per chunk), then each chunk is scanned again from its carried
    start. ``cumprod`` carries the exclusive prefix product of the chunk
    products (quaternion multiplication is associative), so the first two
    chunks are bit for bit the NumPy result and later ones agree to a few eps
    (the float64 product is only regrouped). ``unflip`` carries the reference
    quaternion and is bit for bit the NumPy result everywhere.
``mean``
    A reduction: each chunk sums its ``w q̂ q̂ᵀ`` (4x4, float64) and weights,
    the sums are added in a tree and the eigenvector is taken at the end;
    within a few eps of the NumPy result (the sum is regrouped).

Validation that needs only shapes and dtypes (core shapes, dtypes, ``seq``,
``axis``, broadcasting, ``weights`` shape) raises when the graph is built,
with the NumPy path's message; errors that depend on values (zero norms,
negative weights) raise at compute, with the index of the bad row in the
whole array.

Inside a block every kernel runs its serial twin: Dask's threads (or
workers) are the parallelism, and Numba's ``prange`` threads on top of them
would oversubscribe the cores (and the ``workqueue`` threading layer does
not allow parallel kernels launched from several threads at once). The
kernels release the GIL, so the threaded scheduler uses every core.
"""

from __future__ import annotations

import functools
import inspect
import linecache
import re
import sys
import types
from collections.abc import Callable
from math import prod
from typing import Any

import numpy as np

from . import _jit
from ._validate import (
    _asarray,
    _shape_name,
    broadcast_rows,
    check_axis,
    float_array,
    raise_zero_norm,
)

__all__ = ["dask_aware"]

_KINDS = ("rows", "cumprod", "unflip", "mean")
_SCAN_ARRAYS = {"cumprod": ("q",), "unflip": ("q",), "mean": ("q", "weights")}


def dask_aware(kind: str = "rows", **core: tuple[int, ...]) -> Callable[[Callable], Callable]:
    """Make a public NumPy function accept Dask arrays and return lazy Dask arrays.

    Parameters
    ----------
    kind : {"rows", "cumprod", "unflip", "mean"}
        How the function maps onto blocks (see the module docstring).
    **core : tuple of int
        For ``kind="rows"``: the array parameters and the trailing shape each
        must have, e.g. ``q=(4,), t=()``. The output shapes are found by
        calling the function once on one-row probes.

    The wrapper has the function's exact parameter list (it is generated, one
    code object per parameter list), so a NumPy call costs one extra Python
    call and one dictionary look-up (benchmarks/bench_dask.py measures it).
    """
    if kind not in _KINDS:
        raise ValueError(f"Expected `kind` to be one of {_KINDS}, got {kind!r}.")
    if kind == "rows":
        if not core:
            raise ValueError("`dask_aware` needs the core shape of each array parameter.")
        arrays = tuple(core)
        core = {name: tuple(shape) for name, shape in core.items()}
    else:
        if core:
            raise ValueError(f"`dask_aware(kind={kind!r})` takes no core shapes.")
        arrays = _SCAN_ARRAYS[kind]

    def decorate(func: Callable) -> Callable:
        return _wrap(func, kind, core, arrays)

    return decorate


# --------------------------------------------------------------------------- the wrapper


def _wrap(func: Callable, kind: str, core: dict, arrays: tuple[str, ...]) -> Callable:
    """A wrapper with ``func``'s own parameters (generated, so no ``*args`` are packed)."""
    code = func.__code__
    if code.co_flags & (inspect.CO_VARARGS | inspect.CO_VARKEYWORDS) or code.co_posonlyargcount:
        raise TypeError(f"dask_aware cannot wrap `{func.__name__}`: its parameters are not plain.")
    names = code.co_varnames[: code.co_argcount + code.co_kwonlyargcount]
    missing = [a for a in arrays if a not in names]
    if missing:
        raise TypeError(f"`{func.__name__}` has no parameter(s) {missing} named in dask_aware.")
    template = _template(names[: code.co_argcount], names[code.co_argcount :], arrays)
    ns: dict[str, Any] = {"_modules": sys.modules, "_ndarray": np.ndarray, "_func": func}
    wrapper = types.FunctionType(
        template.replace(co_name=func.__name__, co_qualname=func.__qualname__),
        ns,
        func.__name__,
        func.__defaults__,
    )
    wrapper.__kwdefaults__ = dict(func.__kwdefaults__) if func.__kwdefaults__ else None
    functools.update_wrapper(wrapper, func)
    ns["_dispatch"] = functools.partial(_ROUTES[kind], wrapper, func, core)
    return wrapper


@functools.cache
def _template(positional: tuple[str, ...], keyword: tuple[str, ...], arrays: tuple[str, ...]):
    """The code of a wrapper for one parameter list, compiled once and shared by name."""
    heads = list(positional) + (["*", *keyword] if keyword else [])
    calls = list(positional) + [f"{k}={k}" for k in keyword]
    # ndarrays, the common case, skip the isinstance call
    test = " or ".join(f"(type({a}) is not _ndarray and isinstance({a}, _array))" for a in arrays)
    values = ", ".join(f"{p!r}: {p}" for p in positional + keyword)
    src = (
        f"def _wrapper({', '.join(heads)}):\n"
        f"    if 'dask.array' in _modules:\n"
        f"        _array = _modules['dask.array'].Array\n"
        f"        if {test}:\n"
        f"            return _dispatch({{{values}}})\n"
        f"    return _func({', '.join(calls)})\n"
    )
    filename = f"<quatbatch dask_aware wrapper ({', '.join(heads)})>"
    ns: dict[str, Any] = {}
    exec(compile(src, filename, "exec"), ns)
    linecache.cache[filename] = (len(src), None, src.splitlines(True), filename)
    return ns["_wrapper"].__code__


def _check_meta(x: Any, name: str, core: tuple[int, ...]) -> None:
    """Raise the NumPy path's error if ``x`` (NumPy or Dask) has a wrong dtype or core shape.

    The message comes from ``float_array`` itself, called on a zero-strided
    stand-in of ``x``'s shape: both of its checks come before any copy.
    """
    nc = len(core)
    if x.dtype.kind in "iuf" and x.ndim >= nc and tuple(x.shape[x.ndim - nc :]) == core:
        return
    if any(s != s for s in x.shape):  # unknown (NaN) chunk sizes
        raise ValueError(
            f"Expected `{name}` to have shape {_shape_name(core)} with known sizes, got {x.shape}: "
            "call `compute_chunk_sizes()` on it first."
        )
    float_array(_stand_in(x), name, core)
    raise AssertionError("unreachable: float_array accepted what _check_meta refused")


def _stand_in(x: Any) -> np.ndarray:
    """A zero-strided NumPy array of ``x``'s shape and dtype (no memory): for error messages."""
    return np.broadcast_to(np.zeros((), x.dtype), x.shape)


def _probe(core: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """One harmless value of a core shape: a unit quaternion, the identity matrix, zeros."""
    if core == (4,):
        return np.array([1, 0, 0, 0], dtype=dtype)
    if core == (3, 3):
        return np.eye(3, dtype=dtype)
    return np.zeros(core, dtype=dtype)


def _as_dask(da: Any, x: Any, name: str) -> Any:
    """A Dask array of ``x`` (one chunk if it is NumPy); lists go through ``np.asarray`` first."""
    if isinstance(x, da.Array):
        return x
    return da.from_array(_asarray(x, name), chunks=-1, name=False)


def _one_chunk(x: Any, axes: range) -> Any:
    """``x`` rechunked so that each of ``axes`` is a single chunk (a no-op when already so)."""
    split = [a for a in axes if len(x.chunks[a]) > 1]
    return x.rechunk({a: -1 for a in split}) if split else x


def _locator(da: Any, chunks: tuple[tuple[int, ...], ...]) -> list[Any]:
    """Blockwise arguments giving each block the start index of that block in the whole array.

    A Dask object array with one element per block, indexed like the leading
    axes; ``[None, None]`` (no argument) when there are no leading axes or a
    chunk size is unknown.
    """
    from dask.base import tokenize

    if not chunks or any(s != s for c in chunks for s in c):
        return [None, None]
    starts = [np.cumsum((0, *c[:-1])) for c in chunks]
    grid = np.empty(tuple(len(c) for c in chunks), dtype=object)
    for idx in np.ndindex(grid.shape):
        grid[idx] = tuple(int(s[i]) for s, i in zip(starts, idx))
    name = f"quatbatch-block-start-{tokenize(chunks)}"
    return [da.from_array(grid, chunks=1, name=name), _ix(0, len(chunks))]


def _known_sizes(x: Any, name: str) -> None:
    """Scans and reductions need every chunk size: raise if one is unknown (NaN)."""
    if any(s != s for s in x.shape):
        raise ValueError(
            f"Expected `{name}` to have known chunk sizes, got shape {x.shape}: "
            "call `compute_chunk_sizes()` on it first."
        )


_AT = re.compile(r" at index \(([0-9, ]*)\)")
_NAMED = re.compile(r"^`(\w+)`")


def _relocated(exc: Exception, start: tuple[int, ...] | None) -> Exception:
    """``exc`` with the block-relative index in its message made an index of the whole array.

    ``start`` (the block's first index) is None where the index cannot be
    mapped (a broadcast operand, unknown chunk sizes): the message then says
    that the index is within the block.
    """
    msg = str(exc)
    m = _AT.search(msg)
    if m is None:
        return type(exc)(msg)
    local = tuple(int(s) for s in m.group(1).split(",") if s.strip())
    if start is not None and len(local) == len(start):
        index = tuple(a + b for a, b in zip(local, start))
        return type(exc)(f"{msg[: m.start()]} at index {index}{msg[m.end() :]}")
    return type(exc)(f"{msg[: m.end()]} within its Dask block{msg[m.end() :]}")


def _ix(start: int, stop: int) -> tuple[str, ...]:
    """Blockwise index names of leading axes ``start..stop-1`` (core axes get other names)."""
    return tuple(f"l{i}" for i in range(start, stop))


def _along(x: np.ndarray, ax: int, index: Any) -> np.ndarray:
    """``x[..., index, ...]`` with ``index`` on axis ``ax``."""
    return x[(slice(None),) * ax + (index,)]


# --------------------------------------------------------------------------- rows


def _rows(public: Callable, func: Callable, core: dict, values: dict) -> Any:
    import dask.array as da

    if values.get("out") is not None:
        raise TypeError(
            "`out=` takes a NumPy array; with Dask input the result is a new Dask array."
        )

    arrays = {}
    for name, shape in core.items():
        x = values[name]
        x = x if isinstance(x, da.Array) else _asarray(x, name)
        _check_meta(x, name, shape)
        arrays[name] = x
    statics = {k: v for k, v in values.items() if k not in core}
    leads = {n: x.shape[: x.ndim - len(core[n])] for n, x in arrays.items()}
    try:
        lead = np.broadcast_shapes(*leads.values())
    except TypeError:  # unknown (NaN) sizes: blockwise aligns the chunks itself
        lead = max(leads.values(), key=len)
    except ValueError:
        stand_ins = [(_stand_in(x), len(core[n])) for n, x in arrays.items()]
        broadcast_rows(stand_ins, list(arrays))  # raises the NumPy path's message
        raise
    # The output dtypes and core shapes, and any error in the other parameters (seq, ...).
    result = func(**{n: _probe(core[n], x.dtype) for n, x in arrays.items()}, **statics)
    outs = result if isinstance(result, tuple) else (result,)
    dtype = np.result_type(*outs)

    nl = len(lead)
    pairs: list[Any] = []
    for n, x in arrays.items():
        nc = len(core[n])
        x = _one_chunk(_as_dask(da, x, n), range(x.ndim - nc, x.ndim))
        pairs += [x, _ix(nl - (x.ndim - nc), nl) + tuple(f"{n}:{j}" for j in range(nc))]
    chunkss, unified = da.unify_chunks(*pairs)
    lead_chunks = tuple(chunkss[i] for i in _ix(0, nl))
    if len(outs) == 1:
        out_core = outs[0].shape
        sizes: tuple[int, ...] = ()
    else:  # several outputs travel packed along one last axis
        sizes = tuple(o.size for o in outs)
        out_core = (sum(sizes),)
    new_axes = {f"out:{j}": s for j, s in enumerate(out_core)}
    # Where an operand is not broadcast, an index in an error message maps to the whole array.
    whole = frozenset(n for n, s in leads.items() if s == lead)
    packing = tuple((o.ndim, o.size) for o in outs) if sizes else ()
    block = functools.partial(_rows_block, public, tuple(arrays), statics, packing, whole)
    args: list[Any] = []
    for x, ind in zip(unified, pairs[1::2]):
        args += [x, ind]
    args += _locator(da, lead_chunks)
    res = da.blockwise(
        block,
        _ix(0, nl) + tuple(new_axes),
        *args,
        new_axes=new_axes,
        concatenate=True,
        align_arrays=False,
        dtype=dtype,
        meta=np.empty((0,) * (nl + len(out_core)), dtype=dtype),
        token=public.__name__,
    )
    if not sizes:
        return res
    parts, at = [], 0
    for o, size in zip(outs, sizes):
        part = res[..., at : at + size]
        parts.append(part.reshape(part.shape[:-1] + o.shape).astype(o.dtype, copy=False))
        at += size
    return tuple(parts)


def _rows_block(public, names, statics, packing, whole, *blocks):
    """One block of a ``rows`` function; several outputs are packed along a last axis."""
    *arrays, loc = blocks
    start = loc.flat[0] if loc is not None else None
    try:
        with _jit.serial_only():
            result = public(**dict(zip(names, arrays)), **statics)
    except ValueError as exc:
        named = _NAMED.match(str(exc))
        raise _relocated(exc, start if named and named.group(1) in whole else None) from None
    if not packing:
        return result
    parts = [o.reshape(*o.shape[: o.ndim - nd], size) for o, (nd, size) in zip(result, packing)]
    return np.concatenate(parts, axis=-1)


# --------------------------------------------------------------------------- scans


def _scan(kind: str, public: Callable, func: Callable, core: dict, values: dict) -> Any:
    import dask.array as da

    q, axis = values["q"], values["axis"]
    q = q if isinstance(q, da.Array) else _asarray(q, "q")
    _check_meta(q, "q", (4,))
    _known_sizes(q, "q")
    # The leading-axis and `axis` errors, and the output dtype, from a zero-size stand-in.
    dtype = func(np.zeros((0,) * (q.ndim - 1) + (4,), q.dtype), axis=axis).dtype
    ax = check_axis(axis, q.ndim - 1)
    q = _one_chunk(_as_dask(da, q, "q"), range(q.ndim - 1, q.ndim))
    sizes = q.chunks[ax]
    if 0 in sizes and len(sizes) > 1:  # empty chunks carry nothing and would need a special case
        q = q.rechunk({ax: tuple(c for c in sizes if c) or (0,)})
    ind = tuple(range(q.ndim))
    meta = np.empty((0,) * q.ndim, dtype=dtype)
    scan = functools.partial(_scan_block, public, ax)
    if len(q.chunks[ax]) == 1:
        return da.blockwise(scan, ind, q, ind, meta=meta, token=public.__name__)
    summary, carry, apply = _SCAN_PHASES[kind]
    # 1. one small summary per chunk (in parallel)
    summ = da.blockwise(
        functools.partial(summary, public, ax),
        ind,
        q,
        ind,
        adjust_chunks={ax: 3 if kind == "unflip" else 1},
        meta=meta if kind == "unflip" else meta.astype(np.float64),
        token=f"{public.__name__}-summary",
    )
    # 2. the carried start of each chunk: a sequential pass over the summaries only
    nb = len(q.chunks[ax])
    carried = summ.rechunk({ax: -1}).map_blocks(
        functools.partial(carry, public, ax),
        chunks=tuple((nb,) if d == ax else c for d, c in enumerate(summ.chunks)),
        meta=np.empty((0,) * q.ndim, dtype=summ.dtype),
        token=f"{public.__name__}-carry",
    )
    carried = carried.rechunk({ax: 1})
    # 3. every chunk but the first scanned again from its carried start (in parallel)
    first = q.chunks[ax][0]
    head = _along(q, ax, slice(0, first))
    head = da.blockwise(scan, ind, head, ind, meta=meta, token=public.__name__)
    rest = da.blockwise(
        functools.partial(apply, public, ax, dtype),
        ind,
        _along(q, ax, slice(first, None)),
        ind,
        _along(carried, ax, slice(1, None)),
        ind,
        align_arrays=False,
        meta=meta,
        token=public.__name__,
    )
    return da.concatenate([head, rest], axis=ax)


def _scan_block(public, ax, block):
    with _jit.serial_only():
        return public(block, axis=ax)


def _cumprod_total(public, ax, block):
    """The float64 product of a chunk along ``ax`` (its last running product), keeping ``ax``."""
    with _jit.serial_only():
        running = public(float_array(block, "q").astype(np.float64), axis=ax)
    n = running.shape[ax]
    return _along(running, ax, slice(n - 1, n))


def _cumprod_carry(public, ax, totals):
    """Exclusive prefix products of the chunk totals: entry ``i`` is the product of chunks < i."""
    with _jit.serial_only():
        running = public(totals, axis=ax)
    # entry 0 is never used (the first chunk has nothing before it)
    return np.concatenate([_along(running, ax, slice(0, 1)), _along(running, ax, slice(0, -1))], ax)


def _cumprod_apply(public, ax, dtype, block, prefix):
    """The running product of a chunk continued from ``prefix`` (float64), in ``dtype``."""
    x = float_array(block, "q").astype(np.float64)
    with _jit.serial_only():
        running = public(np.concatenate([prefix, x], axis=ax), axis=ax)
    return _along(running, ax, slice(1, None)).astype(dtype)


def _valid(x: np.ndarray) -> np.ndarray:
    """The rows ``unflip`` takes as reference: squared norm (in float64) neither 0 nor NaN."""
    n2 = _norm2(x.astype(np.float64, copy=False))
    return (n2 != 0.0) & (n2 == n2)


def _norm2(x: np.ndarray) -> np.ndarray:
    """``w² + x² + y² + z²`` summed in the kernels' order (scalar.norm2)."""
    w, x, y, z = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    return w * w + x * x + y * y + z * z


def _take(x: np.ndarray, ax: int, index: np.ndarray) -> np.ndarray:
    """Row ``index[...]`` of each column of ``x`` along ``ax`` (``index`` has ``ax`` of size 1)."""
    return np.take_along_axis(x, index[..., None], axis=ax)


def _unflip_summary(public, ax, block):
    """Per column: the first valid row, and the last reference when it is kept and when flipped.

    Stacked along ``ax`` (3 rows); NaN rows for a column without a valid row.
    Which of the two last references holds depends only on whether the first
    valid row is flipped against the reference carried into the chunk.
    """
    x = float_array(block, "q")
    valid = _valid(x)
    has = valid.any(axis=ax, keepdims=True)
    k = x.shape[ax]
    first = np.argmax(valid, axis=ax, keepdims=True)
    last = k - 1 - np.argmax(np.flip(valid, axis=ax), axis=ax, keepdims=True)
    f = np.where(has[..., None], _take(x, ax, first), np.nan).astype(x.dtype)
    with _jit.serial_only():
        kept = public(x, axis=ax)
        flipped = public(np.concatenate([-f, x], axis=ax), axis=ax)  # -f forces f to flip
    l_kept = _take(kept, ax, last)
    l_flipped = _take(flipped, ax, last + 1)
    out = np.concatenate([f, l_kept, l_flipped], axis=ax)
    return np.where(np.repeat(has, 3, axis=ax)[..., None], out, np.nan).astype(x.dtype)


def _unflip_carry(public, ax, summ):
    """The reference carried into each chunk (NaN where none yet), a sequential pass over chunks."""
    nb = summ.shape[ax] // 3
    ref = np.full(_along(summ, ax, slice(0, 1)).shape, np.nan, dtype=summ.dtype)
    refs = []
    for i in range(nb):
        refs.append(ref)
        f, l_kept, l_flipped = (_along(summ, ax, slice(3 * i + j, 3 * i + j + 1)) for j in range(3))
        with _jit.serial_only():  # the kernel itself decides whether f flips against ref
            decided = _along(public(np.concatenate([ref, f], axis=ax), axis=ax), ax, slice(1, 2))
        flip = (decided != f).any(axis=-1, keepdims=True)
        has = ~np.isnan(f[..., :1])
        ref = np.where(has, np.where(flip, l_flipped, l_kept), ref)
    return np.concatenate(refs, axis=ax)


def _unflip_apply(public, ax, dtype, block, ref):
    """``unflip`` of a chunk with the carried reference in front of it (then dropped)."""
    x = float_array(block, "q")
    with _jit.serial_only():
        out = public(np.concatenate([ref.astype(x.dtype), x], axis=ax), axis=ax)
    return _along(out, ax, slice(1, None))


_SCAN_PHASES = {
    "cumprod": (_cumprod_total, _cumprod_carry, _cumprod_apply),
    "unflip": (_unflip_summary, _unflip_carry, _unflip_apply),
}


# --------------------------------------------------------------------------- mean


def _mean(public: Callable, func: Callable, core: dict, values: dict) -> Any:
    import dask.array as da

    q, weights, axis = values["q"], values["weights"], values["axis"]
    q = q if isinstance(q, da.Array) else _asarray(q, "q")
    _check_meta(q, "q", (4,))
    _known_sizes(q, "q")
    lead = q.shape[:-1]
    nl = len(lead)
    if axis is not None:
        ax = check_axis(axis, nl)
    w = None
    if weights is not None:
        w = weights if isinstance(weights, da.Array) else _asarray(weights, "weights")
        _check_meta(w, "weights", ())
        _known_sizes(w, "weights")
        try:
            ok = np.broadcast_shapes(w.shape, lead) == lead
        except ValueError:
            ok = False
        if not ok:  # the message of interp._mean_weights
            raise ValueError(
                f"Expected `weights` to broadcast to the leading shape {lead} of `q`, "
                f"got {w.shape}."
            )
    if prod(q.shape) == 0:  # no values: the NumPy function decides (an error, or an empty result)
        w_np = w if w is None or isinstance(w, np.ndarray) else np.ones(w.shape, w.dtype)
        return da.from_array(func(np.zeros(q.shape, q.dtype), w_np, axis=axis), name=False)
    dtype = func(_probe((4,), q.dtype)).dtype
    reduced = tuple(range(nl)) if axis is None else (ax,)

    q = _one_chunk(_as_dask(da, q, "q"), range(nl, nl + 1))
    pairs: list[Any] = [q, (*_ix(0, nl), "q:0")]
    if w is not None:
        w = _as_dask(da, w, "weights")
        pairs += [w, _ix(nl - w.ndim, nl)]
    chunkss, unified = da.unify_chunks(*pairs)
    lead_chunks = tuple(chunkss[i] for i in _ix(0, nl))
    args: list[Any] = [unified[0], pairs[1]]
    if w is not None:
        wf = unified[1].astype(dtype)
        args += [wf, pairs[3], wf.max(), ()]
    else:
        args += [None, None, None, None]
    args += _locator(da, lead_chunks)
    partial = da.blockwise(
        functools.partial(_mean_block, dtype, reduced),
        (*_ix(0, nl), "m"),
        *args,
        new_axes={"m": 17},
        adjust_chunks={i: 1 for i in _ix(0, nl) if int(i[1:]) in reduced},
        align_arrays=False,
        concatenate=True,
        dtype=np.float64,
        meta=np.empty((0,) * (nl + 1)),
        token="mean-partial",
    )
    total = partial.sum(axis=reduced, dtype=np.float64)
    kept = tuple(i for i in range(nl) if i not in reduced)
    result_chunks = tuple(lead_chunks[i] for i in kept)
    finish = _locator(da, result_chunks)
    return da.blockwise(
        functools.partial(_mean_finish, dtype, len(kept) > 0),
        (*_ix(0, len(kept)), "c"),
        total,
        (*_ix(0, len(kept)), "m"),
        *finish,
        new_axes={"c": 4},
        align_arrays=False,
        concatenate=True,
        dtype=dtype,
        meta=np.empty((0,) * (len(kept) + 1), dtype=dtype),
        token="mean",
    )


def _mean_block(dtype, reduced, qb, wb, top, loc):
    """Partial sums of one chunk: ``Σ w q̂ q̂ᵀ`` (16 values) and ``Σ w``, reduced axes kept as 1.

    The same terms as the NumPy path's kernel (``q̂ = q / |q|`` in float64,
    weights in the dtype of ``q`` divided by their overall maximum), summed
    in a different order.
    """
    start = loc.flat[0] if loc is not None else None
    q = float_array(qb, "q")
    x = q.astype(np.float64)
    n2 = _norm2(x)
    if (n2 == 0.0).any():
        try:
            raise_zero_norm(q, "q", "the mean needs non-zero quaternions")
        except ValueError as exc:
            raise _relocated(exc, start) from None
    with np.errstate(divide="ignore", invalid="ignore"):
        u = x * (1.0 / np.sqrt(n2))[..., None]
    lead = q.shape[:-1]
    if wb is None:
        wt = np.ones(lead)
    else:
        wt = np.asarray(wb, dtype=dtype)
        if not np.isfinite(wt).all() or (wt < 0).any():  # the message of interp._mean_weights
            raise ValueError("Expected `weights` to be non-negative and finite.")
        if top > 0:
            wt = wt / top
        wt = np.broadcast_to(wt, lead).astype(np.float64)
    kept = tuple(i for i in range(len(lead)) if i not in reduced)
    order = kept + reduced
    other = tuple(lead[i] for i in kept)
    u = np.transpose(u, (*order, len(lead))).reshape((*other, -1, 4))
    wt = np.transpose(wt, order).reshape((*other, -1))
    mats = np.matmul(np.swapaxes(u * wt[..., None], -1, -2), u)
    out = np.concatenate([mats.reshape((*other, 16)), wt.sum(axis=-1)[..., None]], axis=-1)
    for r in reduced:  # back to the block's axes, reduced ones of length 1
        out = np.expand_dims(out, r)
    return out


def _mean_finish(dtype, indexed, total, loc):
    """Eigenvectors of the summed 4x4 matrices: the NumPy path's last step (interp.mean)."""
    from .algebra import canonicalize

    start = loc.flat[0] if loc is not None else None
    shape = total.shape[:-1]
    mats = total[..., :16].reshape(-1, 4, 4)
    wsum = total[..., 16].reshape(-1)
    empty = np.flatnonzero(wsum == 0.0)
    if empty.size:
        at = ""
        if indexed:
            index = tuple(int(i) for i in np.unravel_index(empty[0], shape))
            index = tuple(i + s for i, s in zip(index, start or (0,) * len(index)))
            at = f" for the set at index {index}"
        raise ValueError(f"`weights` are all zero{at}: the mean needs a positive total weight.")
    vec = np.full((mats.shape[0], 4), np.nan)
    good = np.isfinite(mats).all(axis=(1, 2))
    if good.any():
        vec[good] = np.linalg.eigh(mats[good])[1][..., -1]
    return canonicalize(vec.astype(dtype)).reshape((*shape, 4))


_ROUTES = {
    "rows": _rows,
    "cumprod": functools.partial(_scan, "cumprod"),
    "unflip": functools.partial(_scan, "unflip"),
    "mean": _mean,
}
