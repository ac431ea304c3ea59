"""Coercion and shape checks shared by every public wrapper.

The wrapper pattern: validate and coerce once (float32 stays float32, other real
numbers become float64, any layout becomes C-contiguous), flatten the leading
axes to one batch axis, allocate the output, call one kernel, restore the
leading shape. Kernels never validate; they report (an index, a count) and the
functions here turn the report into an error message.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from math import prod
from typing import Any, NamedTuple

import numpy as np


def float_array(x: Any, name: str, core: tuple[int, ...] = (4,), dtype: Any = None) -> np.ndarray:
    """Return ``x`` as a C-contiguous float32/float64 array whose trailing shape is ``core``.

    ``dtype`` forces a result dtype (used to bring operands to a common one).
    The input is never modified: a copy is made whenever it is not already a
    C-contiguous, aligned, native-endian array of the right dtype, and kernels
    only read their inputs. A ready array is returned as it is after a few
    attribute checks: this is most of the per-call overhead at N = 1. A
    read-only one (``np.broadcast_to``, a memory map opened ``"r"``, a BVH
    ``Motion``'s fields) comes back as a writeable view of the same memory
    (:func:`kernel_view`, no copy), so kernels see the type they are compiled
    for instead of compiling a read-only specialization of their own.
    """
    if type(x) is float and not core:  # a scalar parameter (t, angle): skip np.asarray's probing
        return np.array(x, dtype=_FLOAT64 if dtype is None else dtype)
    if type(x) is np.ndarray:
        dt = x.dtype
        flags = x.flags
        if (dt is dtype if dtype is not None else (dt is _FLOAT64 or dt is _FLOAT32)) and (
            flags.c_contiguous
        ):
            shape = x.shape
            if len(shape) >= len(core) and shape[len(shape) - len(core) :] == core:
                return x if flags.carray else kernel_view(x)  # (carray: aligned, writeable)
        arr = x
    else:
        arr = asarray(x, name)
    dt = arr.dtype
    kind = dt.kind
    if dtype is None:
        if kind == "f" and dt.itemsize == 4:
            dtype = _FLOAT32
        elif kind in "iuf":  # float16, longdouble and integers become float64
            dtype = _FLOAT64
        else:
            raise not_real(x, arr, name)
    elif kind not in "iuf":
        raise not_real(x, arr, name)
    nc = len(core)
    shape = arr.shape
    if len(shape) < nc or shape[len(shape) - nc :] != core:
        raise ValueError(f"Expected `{name}` to have shape {shape_name(core)}, got {shape}.")
    # not ascontiguousarray: it turns a 0-d scalar into shape (1,); a native dtype, so a
    # big-endian file's array is byte-swapped here (Numba kernels need native order)
    arr = np.asarray(arr, dtype=np.dtype(dtype).newbyteorder("="), order="C")
    return arr if arr.flags.carray else kernel_view(arr)  # (read-only or unaligned)


def kernel_view(a: np.ndarray) -> np.ndarray:
    """A C-contiguous ``a`` as the kind of array kernels are compiled for: aligned, writeable.

    Numba types a read-only array (and an unaligned one) apart from a writeable
    one, so each would compile every kernel it reaches a second time (seconds
    each, cold). An unaligned ``a`` (rare: bytes viewed at an odd offset) is
    copied, and so is a small read-only one (up to :data:`_COPY_BYTES`: a
    copy is cheaper than a view). A larger read-only one is viewed writeable
    over the same memory (no copy; its flag, and ``a`` itself, stay as they
    are): only as an *input*, which kernels never write (an ``out`` must be
    writeable itself, :func:`output`). Never hand the view to a caller.
    """
    if not a.flags.aligned or a.nbytes <= _COPY_BYTES:
        return a.copy()
    return np.asarray(_WriteableFace(a))


#: Up to this size a read-only input is copied: NumPy's array-interface view costs ~7 us,
#: the time of copying ~64 KiB (measured), against seconds for compiling a specialization.
_COPY_BYTES = 1 << 16


class _WriteableFace:
    """``a``'s array interface with the read-only bit cleared; holds ``a`` (and its memory)."""

    __slots__ = ("__array_interface__", "_owner")

    def __init__(self, a: np.ndarray) -> None:
        face = dict(a.__array_interface__)
        face["data"] = (face["data"][0], False)
        self.__array_interface__ = face
        self._owner = a


_FLOAT32 = np.dtype(np.float32)
_FLOAT64 = np.dtype(np.float64)


def shape_name(core: tuple[int, ...]) -> str:
    return "(" + ", ".join(["..."] + [str(c) for c in core]) + ")"


def asarray(x: Any, name: str) -> np.ndarray:
    if type(x) is not _ndarray and isinstance(x, _ndarray):
        no_masked_values(x, name)
    try:
        return np.asarray(x)  # also turns ndarray subclasses into plain arrays
    except (ValueError, TypeError) as exc:  # ragged nested lists
        raise ValueError(
            f"Expected `{name}` to be a rectangular array of numbers: {str(exc).splitlines()[0]}"
        ) from None


def no_masked_values(x: np.ndarray, name: str) -> None:
    """Refuse a masked array with masked values: ``np.asarray`` would read the data under them.

    (Without masked values it is its data. ``numpy.ma`` is looked up, never imported:
    no masked array exists before it is.)
    """
    ma = sys.modules.get("numpy.ma")
    if ma is not None and isinstance(x, ma.MaskedArray):
        count = int(np.count_nonzero(ma.getmaskarray(x)))
        if count:
            raise ValueError(
                f"Expected `{name}` to have no masked values, got {count} of {x.size} masked: "
                f"pass `{name}.filled(value)` with the value you mean."
            )


def not_real(x: Any, arr: np.ndarray, name: str) -> TypeError:
    """The error for an operand that is no array of real numbers (bool, str, complex, object)."""
    if x is None:
        got = "None"
    elif arr.dtype.kind == "O" and any(
        type(e) is int and not -(2**63) <= e < 2**64 for e in arr.flat
    ):
        got = "an integer beyond the 64-bit range (dtype object)"
    elif arr.dtype.kind == "O" and arr.ndim == 0 and type(x) is not _ndarray:
        got = type(x).__name__
    else:
        got = f"dtype {arr.dtype}"
    return TypeError(f"Expected `{name}` to be an array of real numbers, got {got}.")


def same_dtype(*arrays: np.ndarray) -> list[np.ndarray]:
    """Cast operands to one dtype: float32 only when every one of them is float32."""
    first = arrays[0].dtype
    for a in arrays:  # (a loop, not all() over a generator: this runs on every call)
        if a.dtype is not first:
            break
    else:
        return list(arrays)
    dtype = np.result_type(*arrays)
    return [a if a.dtype == dtype else a.astype(dtype) for a in arrays]


def broadcast_rows(
    operands: Sequence[tuple[np.ndarray, int]], names: Sequence[str]
) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Broadcast the leading axes of several operands and flatten them to one row axis.

    ``operands`` are ``(array, core_ndim)`` pairs. Returns the broadcast leading
    shape and, per operand, a 2-D or higher array of shape ``(rows, *core)`` in
    which ``rows`` is either the full batch or 1 (kernels index a 1-row operand
    with stride 0, so the common "one rotation, many vectors" case copies
    nothing). Only operands that need a true broadcast in the middle of their
    leading shape are materialized.
    """
    if len(operands) == 2:  # the common cases, without the general loop (N = 1 overhead)
        (a, ca), (b, cb) = operands
        lead = a.shape[: a.ndim - ca]
        if lead == b.shape[: b.ndim - cb]:
            if len(lead) == 1:
                return lead, [a, b]
            if not lead:  # two single quaternions (vectors): one row each
                return lead, [a.reshape((1, *a.shape)), b.reshape((1, *b.shape))]
    leads = [a.shape[: a.ndim - c] for a, c in operands]
    shape = leads[0]
    same = True
    for lead in leads:
        if lead != shape:
            same = False
            shape = _broadcast_shapes(leads, operands, names)
            break
    if same and len(shape) == 1:  # the common case: already flat, nothing to reshape
        return shape, [a for a, _ in operands]
    n = prod(shape)
    flat = []
    for (a, c), lead in zip(operands, leads):
        if lead == shape:
            flat.append(a if len(lead) == 1 else a.reshape((n, *a.shape[a.ndim - c :])))
        elif prod(lead) == 1:
            flat.append(a.reshape((1, *a.shape[a.ndim - c :])))
        else:
            core = a.shape[a.ndim - c :]
            flat.append(np.ascontiguousarray(np.broadcast_to(a, shape + core)).reshape((n, *core)))
    return shape, flat


def _broadcast_shapes(
    leads: Sequence[tuple[int, ...]],
    operands: Sequence[tuple[np.ndarray, int]],
    names: Sequence[str],
) -> tuple[int, ...]:
    """NumPy's broadcasting rule on shape tuples (np.broadcast_shapes costs microseconds)."""
    ndim = max(len(lead) for lead in leads)
    shape = []
    for axis in range(ndim, 0, -1):
        size = 1
        for lead in leads:
            if len(lead) >= axis:
                s = lead[len(lead) - axis]
                if s != 1:
                    if size != 1 and s != size:
                        described = ", ".join(
                            f"`{n}` {a.shape}" for n, (a, _) in zip(names, operands)
                        )
                        raise ValueError(f"Leading shapes do not broadcast: {described}.")
                    size = s
        shape.append(size)
    return tuple(shape)


def output(out: Any, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """The array a wrapper writes its result into: ``out`` checked, or a new one.

    ``out`` must be a writeable C-contiguous NumPy array of exactly the result's
    shape and dtype (no casting: a silent cast would defeat the point of
    passing it, which is to skip allocating and first-touching fresh pages).
    It may be one of the inputs: every kernel reads a row before writing it;
    :func:`apart` copies an input that overlaps it otherwise.
    """
    if out is None:
        return np.empty(shape, dtype)
    if type(out) is not np.ndarray:
        raise TypeError(f"Expected `out` to be a numpy.ndarray, got {type(out).__name__}.")
    if out.shape != shape or out.dtype != dtype:
        raise ValueError(
            f"Expected `out` to have shape {shape} and dtype {dtype}, "
            f"got {out.shape} and {out.dtype}."
        )
    if not (out.flags.c_contiguous and out.flags.writeable):
        raise ValueError("Expected `out` to be a writeable C-contiguous array.")
    return out


def apart(out: np.ndarray, *operands: np.ndarray) -> list[np.ndarray]:
    """The operands a kernel may read while it writes the caller's ``out``.

    NumPy's rule for ufuncs: an operand that is ``out`` itself (same first
    element, shape and strides) stays, since every kernel reads a row before
    writing it; one that overlaps ``out`` otherwise (a shifted view, a row of
    it broadcast to every row, a ``(..., 4)`` view under a ``(..., 3)``
    result) would read rows already written, so it is copied first. Operands
    reach here C-contiguous (or as one row), so the bounds test
    ``np.may_share_memory`` is exact. Only for a given ``out``: a new one
    shares nothing.
    """
    return [
        a.copy() if np.may_share_memory(a, out) and not _same_view(a, out) else a for a in operands
    ]


def _same_view(a: np.ndarray, b: np.ndarray) -> bool:
    return (
        a.shape == b.shape
        and a.strides == b.strides
        and a.__array_interface__["data"][0] == b.__array_interface__["data"][0]
    )


def check_axis(axis: Any, ndim: int, name: str = "axis") -> int:
    """Normalize an axis over the leading (batch) axes of an array with ``ndim`` of them."""
    if isinstance(axis, (bool, np.bool_)) or not isinstance(axis, (int, np.integer)):
        raise TypeError(f"Expected `{name}` to be an integer, got {type(axis).__name__}.")
    if not -ndim <= axis < ndim:
        raise ValueError(f"`{name}`={axis} is out of range for an array with {ndim} leading axes.")
    return int(axis) % ndim


class IndexedMessage(NamedTuple):
    """An error message about one element of an array, kept in parts: ``head``, the index, ``tail``.

    Attached to the ``ValueError`` it makes (as ``exc.indexed``), so that a
    caller that ran the function on a piece of a larger array (the Dask wing,
    on one block) can restate the error with the index in the whole array
    instead of parsing the message. ``name`` is the operand whose leading
    shape the index refers to; None means the result's (broadcast) shape.
    """

    head: str
    index: tuple[int, ...] | None  # type: ignore[assignment]  # (the field hides tuple.index)
    tail: str
    name: str | None = None
    phrase: str = " at index"

    def error(self, index: tuple[int, ...] | None = None, where: str = "") -> ValueError:
        """The ``ValueError`` with ``index`` (default: this one's) and ``where`` after it."""
        msg = self if index is None else self._replace(index=index)
        at = "" if msg.index is None else f"{msg.phrase} {msg.index}{where}"
        exc = ValueError(f"{msg.head}{at}{msg.tail}")
        exc.indexed = msg  # type: ignore[attr-defined]
        return exc


def first_index(mask: np.ndarray) -> tuple[int, ...] | None:
    """The index of the first true element of ``mask`` (None when none is, or ``mask`` is 0-d)."""
    flat = np.flatnonzero(mask)
    if mask.ndim == 0 or not flat.size:
        return None
    return tuple(int(i) for i in np.unravel_index(flat[0], mask.shape))


def raise_zero_norm(q: np.ndarray, name: str, why: str = "a non-zero quaternion is needed") -> None:
    """Raise the error for the first zero-norm quaternion of ``q`` (shape ``(..., 4)``).

    Called only after a kernel reported zero norms, so the extra pass is paid
    on the error path alone.
    """
    head = f"`{name}` has a zero-norm quaternion"
    raise IndexedMessage(head, first_index(zero_norms(q)), f": {why}.", name).error()


def zero_norms(q: np.ndarray) -> np.ndarray:
    """Where quaternions ``q`` (shape ``(..., 4)``) have no direction: ``|q|^2 == 0``.

    The kernels' test, in the dtype of ``q``: a quaternion whose squared
    norm underflows (``1e-200`` in float64, ``1e-23`` in float32) counts as
    zero, so ``slerp``, ``sample`` and the rest refuse the same inputs. NaN is
    not zero (NaN rows give NaN results); an overflow to inf is not either.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        zero: np.ndarray = np.sum(q * q, axis=-1) == 0
    return zero


def is_real(x: Any) -> bool:
    """A real scalar (Python or NumPy), not a bool."""
    if isinstance(x, (bool, np.bool_)):
        return False
    return isinstance(x, (int, float, np.integer, np.floating))


def positive_number(x: Any, name: str) -> float:
    """`x` as a float when it is a real number, finite and > 0; else the error naming `name`.

    The one rule of every length, rate and scale argument (``fps``,
    ``precision``, ``shell``, ``scale``); the command line reads the options
    that feed them with it too.

    Examples
    --------
    >>> from quatbatch._validate import positive_number
    >>> positive_number(30, "fps")
    30.0
    >>> positive_number(float("nan"), "precision")
    Traceback (most recent call last):
    ...
    ValueError: Expected `precision` to be finite and > 0, got nan.
    """
    if not is_real(x):
        raise TypeError(f"Expected `{name}` to be a real number, got {type(x).__name__}.")
    v = float(x)
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(f"Expected `{name}` to be finite and > 0, got {x!r}.")
    return v


def nonnegative_number(x: Any, name: str) -> float:
    """`x` as a float when it is a real number, finite and >= 0; else the error naming `name`.

    The one rule of every tolerance (``tolerance`` in degrees or radians,
    ``weights_tolerance``); the command line reads their options with it too.

    Examples
    --------
    >>> from quatbatch._validate import nonnegative_number
    >>> nonnegative_number(0, "tolerance")
    0.0
    >>> nonnegative_number(-1, "tolerance")
    Traceback (most recent call last):
    ...
    ValueError: Expected `tolerance` to be finite and >= 0, got -1.
    """
    if not is_real(x):
        raise TypeError(f"Expected `{name}` to be a real number, got {type(x).__name__}.")
    v = float(x)
    if not (np.isfinite(v) and v >= 0.0):
        raise ValueError(f"Expected `{name}` to be finite and >= 0, got {x!r}.")
    return v


def time_order_problem(times: np.ndarray) -> tuple[str, int] | None:
    """Where 1-D key times break the rule "finite and strictly increasing", first.

    ``("finite", i)`` for a NaN or infinite ``times[i]``, ``("increasing", i)``
    for ``times[i + 1] <= times[i]``, ``("span", len - 1)`` when
    ``times[-1] - times[0]`` overflows (``-1.7e308`` to ``1.7e308``: every
    interval and query offset inside the keys is then finite), None when the
    rule holds. The one test of the rule: each caller words its own message.
    Compared, not subtracted (no overflow warning).
    """
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        return "finite", int(bad[0])
    bad = np.flatnonzero(times[1:] <= times[:-1])
    if bad.size:
        return "increasing", int(bad[0])
    if times.size and not math.isfinite(float(times[-1]) - float(times[0])):
        return "span", times.size - 1
    return None


def key_value_problem(values: np.ndarray, rotation: bool = False) -> tuple[str, int] | None:
    """Where stored key values break the rule "finite, rotations of non-zero norm", first.

    ``values`` has one key per index of its first axis. ``("finite", k)`` for a
    NaN or infinite component of key ``k``, ``("zero norm", k)`` (with
    ``rotation``) for a key quaternion whose components are all zero (the
    keys :func:`key_quaternions` refuses), None when the rule holds. The one
    test of the rule for keys read from or written to a file: each caller
    words its own message.
    """
    if values.size == 0:
        return None
    per_key = values.size // values.shape[0]
    if not np.isfinite(values).all():  # where, only on the error path
        return "finite", int(np.flatnonzero(~np.isfinite(values))[0]) // per_key
    if rotation:
        zero = ~np.any(values != 0.0, axis=-1)
        if zero.any():
            return "zero norm", int(np.flatnonzero(zero)[0]) // (per_key // values.shape[-1])
    return None


def key_times(times: Any, name: str) -> np.ndarray:
    """Float64 key times: 1-D, at least one, finite, strictly increasing, a finite span."""
    arr = float_array(times, name, core=(), dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"Expected `{name}` to have shape (K,), got {arr.shape}.")
    if arr.shape[0] == 0:
        raise ValueError(f"Expected `{name}` to hold at least one key time, got none.")
    problem = time_order_problem(arr)
    if problem is not None:
        kind, i = problem
        if kind == "finite":
            raise ValueError(f"Expected `{name}` to be finite, got {arr[i]} at index {i}.")
        if kind == "span":
            raise ValueError(
                f"Expected `{name}` to span a finite interval, got {name}[0] = "
                f"{float(arr[0])!r} to {name}[{i}] = {float(arr[i])!r} (the difference overflows)."
            )
        raise ValueError(
            f"Expected `{name}` to be strictly increasing, got {name}[{i}] = {float(arr[i])!r} "
            f"followed by {name}[{i + 1}] = {float(arr[i + 1])!r}."
        )
    return arr


def key_quaternions(values: Any, n: int, name: str, dtype: Any = None) -> np.ndarray:
    """Key quaternions of shape (n, ..., 4), none of them zero."""
    arr = float_array(values, name, dtype=dtype)
    if arr.ndim < 2 or arr.shape[0] != n:
        raise ValueError(
            f"Expected `{name}` to have shape (K, ..., 4) with K = {n} (one quaternion per "
            f"key time), got {arr.shape}."
        )
    if arr.size and zero_norms(arr).any():
        raise_zero_norm(arr, name, "a key must be a rotation")
    return arr


#: The second operand of a one-operand wrapper's :func:`ready_rows` (None would be a bad
#: operand: ``multiply(q, None)`` must reach the general path and its TypeError).
ALONE: Any = object()


def ready_rows(a: Any, b: Any = ALONE, core_b: int = 4, core_a: int = 4) -> int:
    """The row count when the operands need no coercion at all, else -1.

    The small-call fast path: ``a`` of shape ``(n, core_a)`` and (optionally) ``b``
    of shape ``(n, core_b)``, both plain C-contiguous, aligned, writeable arrays of one dtype,
    float32 or float64, or both single rows (shapes ``(core_a,)`` and
    ``(core_b,)``: ``n`` is then 1, and the kernel gets ``(1, core)`` views).
    For such operands the general path (:func:`float_array`,
    :func:`same_dtype`, :func:`broadcast_rows`) returns them unchanged, so a
    wrapper may go straight to the kernel; anything else takes the general
    path, with its checks and messages. (Written as few attribute reads as
    possible: at N = 1 this test is a third of the call.) A one-operand wrapper
    leaves ``b`` out (:data:`ALONE`); any other ``b``, None included, is an
    operand, which is ready only as an array.
    """
    if type(a) is not _ndarray:
        return -1
    dt = a.dtype
    if dt is not _FLOAT64 and dt is not _FLOAT32:
        return -1
    if not a.flags.carray:  # C-contiguous, aligned and writeable: one attribute
        return -1
    shape: tuple[int, ...] = a.shape
    if len(shape) == 2:
        if shape[1] != core_a:
            return -1
        if b is not ALONE and not (
            type(b) is _ndarray
            and b.dtype is dt
            and b.shape == (shape[0], core_b)
            and b.flags.carray
        ):
            return -1
        return shape[0]
    if shape != (core_a,):
        return -1
    if b is not ALONE and not (
        type(b) is _ndarray and b.dtype is dt and b.shape == (core_b,) and b.flags.carray
    ):
        return -1
    return 1


_ndarray = np.ndarray


def ready_lists(a: Any, b: Any = ALONE, core_b: int = 4, core_a: int = 4) -> tuple[Any, Any, int]:
    """Python lists among the operands made arrays, then :func:`ready_rows` of them.

    For a wrapper whose operands were not ready: ``np.asarray`` of a list is
    what :func:`float_array` would make of it first, so a list of floats can
    still take the small-call path. A list ``np.asarray`` cannot take (ragged,
    say) is returned as it is, and the general path words the error in its
    own order of operands. Returns ``(a, b, n)``.
    """
    if type(a) is list:
        a = _listed(a)
    if type(b) is list:
        b = _listed(b)
    return a, b, ready_rows(a, b, core_b, core_a)


def _listed(x: list[Any]) -> Any:
    try:
        return np.asarray(x)
    except (ValueError, TypeError):
        return x


def point_sets(
    src: Any, dst: Any, weights: Any
) -> tuple[np.dtype[Any], tuple[int, ...], list[np.ndarray[Any, Any]]]:
    """Corresponding sets ``(..., M, 3)`` and their weights ``(..., M)`` as kernel operands.

    Returns the dtype, the broadcast leading shape and the flat operands
    ``(rows, M, 3)``, ``(rows, M, 3)``, ``(rows, M)`` (one row each where
    they broadcast; default weights are one row of ones).
    """
    s, d = same_dtype(float_array(src, "src", (3,)), float_array(dst, "dst", (3,)))
    for name, a in (("src", s), ("dst", d)):
        if a.ndim < 2:
            raise ValueError(f"Expected `{name}` to have shape (..., M, 3), got {a.shape}.")
    m = s.shape[-2]
    if d.shape[-2] != m:
        raise ValueError(
            f"Expected `src` and `dst` to hold the same number of points per set, got "
            f"`src` {s.shape} and `dst` {d.shape}."
        )
    if m == 0:
        raise ValueError(f"Expected at least one point per set (M >= 1), got `src` {s.shape}.")
    if weights is None:
        w = np.ones(m, s.dtype)
    else:
        w = float_array(weights, "weights", (), dtype=s.dtype)
        if w.ndim < 1 or w.shape[-1] != m:
            raise ValueError(
                f"Expected `weights` to have shape (..., M) with M = {m} (one weight per "
                f"point), got {w.shape}."
            )
    lead, flat = broadcast_rows([(s, 2), (d, 2), (w, 1)], ["src", "dst", "weights"])
    return s.dtype, lead, flat


def vector_pairs(u: Any, v: Any) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Two vector operands ``(..., 3)`` in one dtype, their leading axes broadcast and flat."""
    a, b = same_dtype(float_array(u, "u", (3,)), float_array(v, "v", (3,)))
    return broadcast_rows([(a, 1), (b, 1)], ["u", "v"])
