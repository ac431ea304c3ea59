"""The element-wise functions on Dask arrays: every output row from the matching input rows.

Each function is one ``dask.array.apply_gufunc`` call: the core shapes of its
array parameters (``q`` is ``(4,)``, ``m`` is ``(3, 3)``, ``t`` is ``()``;
a name, ``"M"``, is a size the operands share: the points of a set) make the
signature, leading axes broadcast like NumPy, NumPy arrays and
scalars mix with Dask ones, and several outputs (``to_axis_angle``) come back
as a tuple of Dask arrays. Other parameters (``seq``, ``degrees``,
``shortest``) pass through. The output dtypes and core shapes, and any error
in the other parameters, come from one call on one-row probes.

A block also receives the row numbers of its rows along each leading axis
(small ``arange`` operands), the offset that value errors add to their index.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import dask.array as da
import numpy as np

from .. import algebra, convert, euler, fitting, interp
from .._dispatch import register
from .._validate import broadcast_rows
from .blocks import (
    as_dask,
    bind,
    check_meta,
    in_block,
    numpy_function,
    one_chunk,
    operand,
    probe,
    stand_in,
)

__all__ = ["CORES", "elementwise"]

#: The element-wise functions and the core shape of each of their array parameters.
CORES: dict[Callable[..., Any], dict[str, tuple[int | str, ...]]] = {
    algebra.norm: {"q": (4,)},
    algebra.normalize: {"q": (4,)},
    algebra.conjugate: {"q": (4,)},
    algebra.inverse: {"q": (4,)},
    algebra.multiply: {"p": (4,), "q": (4,)},
    algebra.rotate: {"q": (4,), "v": (3,)},
    algebra.canonicalize: {"q": (4,)},
    convert.to_matrix: {"q": (4,)},
    convert.from_matrix: {"m": (3, 3)},
    convert.to_axis_angle: {"q": (4,)},
    convert.from_axis_angle: {"axis": (3,), "angle": ()},
    convert.to_rotvec: {"q": (4,)},
    convert.from_rotvec: {"r": (3,)},
    convert.to_xyzw: {"q": (4,)},
    convert.from_xyzw: {"a": (4,)},
    euler.from_euler: {"angles": (3,)},
    euler.to_euler: {"q": (4,)},
    interp.slerp: {"q0": (4,), "q1": (4,), "t": ()},
    interp.nlerp: {"q0": (4,), "q1": (4,), "t": ()},
    interp.power: {"q": (4,), "t": ()},
    interp.angle_between: {"p": (4,), "q": (4,)},
    fitting.fit_rotation: {"src": ("M", 3), "dst": ("M", 3), "weights": ("M",)},
    fitting.fit_rigid: {"src": ("M", 3), "dst": ("M", 3), "weights": ("M",)},
    fitting.nearest_rotation: {"m": (3, 3)},
    fitting.from_two_vectors: {"u": (3,), "v": (3,)},
    fitting.to_6d: {"q": (4,)},
    fitting.from_6d: {"x": (6,)},
}


def elementwise(
    public: Callable[..., Any], core: Mapping[str, tuple[int | str, ...]], *args: Any,
    **kwargs: Any,
) -> Any:
    """``public(*args, **kwargs)`` with Dask arguments: a lazy Dask array (or a tuple of them)."""
    values = bind(public, args, kwargs)
    func = numpy_function(public)  # the NumPy function: blocks do not go through the dispatcher
    if not any(isinstance(values[n], da.Array) for n in core):
        return func(**values)  # a Dask array in another parameter (`out=`): the NumPy answer
    if values.get("out") is not None:
        raise TypeError(
            "`out=` takes a NumPy array; with Dask input the result is a new Dask array."
        )

    arrays: dict[str, Any] = {}
    cores: dict[str, tuple[int, ...]] = {}
    for name, shape in core.items():
        if values[name] is None:  # an optional operand left out (weights): passes as it is
            continue
        arrays[name] = x = operand(values[name], name)
        fixed = tuple(d for d in shape if not isinstance(d, str))  # after any named size
        check_meta(x, name, fixed)
        cores[name] = tuple(x.shape[x.ndim - len(shape) + j] if isinstance(d, str) else d
                            for j, d in enumerate(shape))  # fmt: skip
    if any(x.ndim < len(core[n]) for n, x in arrays.items()):  # a named axis missing:
        func(**{**values, **{n: stand_in(x) for n, x in arrays.items()}})  # NumPy's message
    names = {n: core[n] for n in arrays}  # the core shapes as declared, sizes named
    core = cores
    statics = {k: v for k, v in values.items() if k not in core}
    leads = {n: x.shape[: x.ndim - len(core[n])] for n, x in arrays.items()}
    try:
        lead = np.broadcast_shapes(*leads.values())
    except TypeError:  # unknown (NaN) sizes: blockwise aligns the chunks itself
        lead = max(leads.values(), key=len)
    except ValueError:
        stand_ins = [(stand_in(x), len(core[n])) for n, x in arrays.items()]
        broadcast_rows(stand_ins, list(arrays))  # raises the NumPy path's message
        raise
    result = func(**{n: probe(cores[n], x.dtype) for n, x in arrays.items()}, **statics)
    outs = result if isinstance(result, tuple) else (result,)

    operands, signature = [], []
    for n, x in arrays.items():
        nc = len(core[n])
        operands.append(one_chunk(as_dask(x), range(x.ndim - nc, x.ndim)))
        dims = [d if isinstance(d, str) else f"{n}_{j}" for j, d in enumerate(names[n])]
        signature.append("(" + ",".join(dims) + ")")
    rows = _row_numbers(lead, operands, leads)
    signature += ["()"] * len(rows)
    out_dims = [[f"out{i}_{j}" for j in range(o.ndim)] for i, o in enumerate(outs)]
    sizes = {d: s for dims, o in zip(out_dims, outs) for d, s in zip(dims, o.shape)}
    signature_out = ",".join("(" + ",".join(dims) + ")" for dims in out_dims)
    meta = tuple(np.empty((0,) * (len(lead) + o.ndim), o.dtype) for o in outs)
    whole = tuple(n for n, s in leads.items() if s == lead)
    block = functools.partial(_block, public, tuple(arrays), statics, whole)
    return da.apply_gufunc(
        block,
        ",".join(signature) + "->" + signature_out,
        *operands,
        *rows,
        meta=meta if isinstance(result, tuple) else meta[0],
        output_sizes=sizes,
        allow_rechunk=True,  # leading chunks may differ between operands; core axes are whole
    )


def _row_numbers(lead: tuple[Any, ...], operands: list[Any], leads: dict[str, Any]) -> list[Any]:
    """Per leading axis ``i``, the row numbers ``arange(lead[i])`` shaped to broadcast along ``i``.

    Chunked like the operand with the most chunks along the axis (blockwise
    refines the chunks anyway, and the numbers stay the rows' own). None when
    a size is unknown: errors then say that their index is within the block.
    """
    if any(s != s for s in lead):
        return []
    nl = len(lead)
    rows = []
    for i, n in enumerate(lead):
        chunks: Any = n
        for x, lx in zip(operands, leads.values()):
            j = i - (nl - len(lx))
            if j >= 0 and lx[j] == n and (chunks == n or len(x.chunks[j]) > len(chunks)):
                chunks = x.chunks[j]
        rows.append(da.arange(n, chunks=chunks)[(slice(None),) + (None,) * (nl - 1 - i)])
    return rows


def _block(
    public: Callable[..., Any],
    names: tuple[Any, ...],
    statics: dict[str, Any],
    whole: tuple[Any, ...],
    *blocks: np.ndarray,
) -> Any:
    arrays, rows = blocks[: len(names)], blocks[len(names) :]
    start = tuple(int(r.flat[0]) if r.size else 0 for r in rows) if rows else None
    with in_block(start, whole):
        return numpy_function(public)(**dict(zip(names, arrays)), **statics)


for _public, _core in CORES.items():
    register(_public, functools.partial(elementwise, _public, _core))
