"""How key values are stored in a file, and what a reader decodes from them.

glTF stores animation outputs as float32 or, for rotations (and morph
weights), as normalized integers: ``int16`` with ``c = round(f * 32767)``,
decoded as ``max(c / 32767, -1)``; ``int8`` with ``c = round(f * 127)``,
decoded as ``max(c / 127, -1)`` (glTF 2.0, "Animations" and the accessor
rules for normalized data). A writer and an error check that must agree on
what a reader sees both use these functions: :func:`quatbatch.reduce_keys`
measures its bound on :func:`as_stored` values, and the glTF writer encodes
with :func:`encode_normalized`.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "QUANTIZED",
    "STORAGE",
    "as_stored",
    "check_quantize",
    "decode_normalized",
    "encode_normalized",
]

#: Every storage type, as the ``storage`` arguments name them.
STORAGE = ("float64", "float32", "int16", "int8")
#: Normalized integer types: their NumPy dtype and scale (keyed by what
#: :func:`check_quantize` returns: None, no quantized type, is no key).
QUANTIZED: dict[str | None, tuple[np.dtype[np.signedinteger], float]] = {
    "int16": (np.dtype("<i2"), 32767.0),
    "int8": (np.dtype("i1"), 127.0),
}

Quantize = Literal["int16", "int8"]


def check_quantize(quantize: Any, name: str = "quantize") -> Quantize | None:
    """`quantize` if it is None, ``"int16"`` or ``"int8"``; else a ValueError naming `name`.

    Examples
    --------
    >>> check_quantize("int8")
    'int8'
    >>> check_quantize("int4")
    Traceback (most recent call last):
    ...
    ValueError: `quantize` must be None, 'int16' or 'int8', got 'int4'.
    """
    if quantize is not None and quantize not in QUANTIZED:
        raise ValueError(f"`{name}` must be None, 'int16' or 'int8', got {quantize!r}.")
    checked: Quantize | None = quantize
    return checked


def _check_storage(storage: Any) -> str:
    if storage not in STORAGE:
        names = ", ".join(repr(s) for s in STORAGE)
        raise ValueError(f"`storage` must be one of {names}, got {storage!r}.")
    checked: str = storage
    return checked


def encode_normalized(
    x: ArrayLike, quantize: Quantize, where: str = "`values`"
) -> NDArray[np.signedinteger]:
    """Normalized integers ``round(x * scale)`` for values in [-1, 1].

    Raises
    ------
    ValueError
        A value outside [-1, 1] (or NaN): it has no normalized integer.

    Examples
    --------
    >>> encode_normalized([1.0, -0.5, 0.0], "int8")
    array([127, -64,   0], dtype=int8)
    """
    dtype, scale = QUANTIZED[check_quantize(quantize)]
    a = np.asarray(x, dtype=np.float64)
    if not np.all(np.abs(a) <= 1.0):
        raise ValueError(
            f"{where} must lie in [-1, 1] to be quantized "
            "(cubic-spline tangents often do not); save them as float."
        )
    return np.round(a * scale).astype(dtype)


def as_stored(x: ArrayLike, storage: str) -> NDArray[np.floating]:
    """The values a reader decodes after `x` is stored as `storage`.

    ``"float64"`` returns float64 values unchanged, ``"float32"`` rounds to
    float32, ``"int16"`` / ``"int8"`` encode as normalized integers and decode
    as a glTF reader does (float32 results, as the reader returns them).

    Examples
    --------
    >>> as_stored([0.7071067811865476], "int8")
    array([0.70866144], dtype=float32)
    >>> float(as_stored([0.1], "float32")[0]) == float(np.float32(0.1))
    True
    """
    storage = _check_storage(storage)
    if storage == "float64":
        return np.asarray(x, dtype=np.float64)
    if storage == "float32":
        return np.asarray(x, dtype=np.float64).astype(np.float32)
    c = encode_normalized(x, storage)  # type: ignore[arg-type]
    return decode_normalized(c, QUANTIZED[storage][1], signed=True)


def decode_normalized(c: NDArray[np.integer], scale: float, *, signed: bool) -> NDArray[np.float32]:
    """Float32 values of normalized integers: ``c / scale``, clamped at -1 when `signed`.

    The division is made in float64 and rounded once to float32.

    Examples
    --------
    >>> decode_normalized(np.array([-128, -127, 127], dtype=np.int8), 127.0, signed=True)
    array([-1., -1.,  1.], dtype=float32)
    """
    out = np.asarray(c).astype(np.float64) / scale
    if signed:
        np.maximum(out, -1.0, out=out)
    return out.astype(np.float32)
