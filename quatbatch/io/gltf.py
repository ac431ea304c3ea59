"""glTF 2.0 animations: keyframe channels in, keyframe channels out.

:func:`load_animations` reads the animations of a ``.gltf`` (external ``.bin``
files or embedded ``data:`` URIs) or ``.glb`` file into :class:`Animation`
objects whose :class:`Channel` s hold NumPy arrays. Rotations come out **scalar
first** ``(w, x, y, z)``, converted from glTF's ``(x, y, z, w)``, exactly as
stored: a stored quaternion of norm 0.99985 stays so (the samplers normalize).
:func:`save_animations` writes a copy of a file whose animations are replaced.

Reading validates the JSON strictly and decodes accessors with NumPy (float,
normalized integer, sparse, strided); it needs nothing beyond NumPy. A
malformed file is a ``ValueError`` that names the file and the problem.
Writing builds the new glTF objects with `pygltflib
<https://pypi.org/project/pygltflib/>`_ (the ``[gltf]`` extra) and splices them
into the file's own JSON, so that everything else (meshes, skins, materials,
images, extensions, unknown properties) keeps its exact values. pygltflib's own
reader and serializer are not used: the reader silently coerces wrong types
(a node index ``1.5`` becomes ``1``), the serializer adds default properties
and drops empty ones.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import struct
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import tracks as _tracks
from ..convert import from_matrix, from_xyzw, to_xyzw
from ..storage import check_quantize, decode_normalized, encode_normalized
from ._atomic import atomic_write

__all__ = [
    "Animation",
    "Channel",
    "Node",
    "load_animations",
    "load_nodes",
    "save_animations",
    "save_scene",
]

#: Target paths and the number of components of one key's value (weights: per morph target).
PATHS = {"rotation": 4, "translation": 3, "scale": 3, "weights": 1}
#: glTF interpolation names and the track sampler's names for them.
INTERPOLATIONS = {"STEP": "step", "LINEAR": "linear", "CUBICSPLINE": "cubic"}

_BYTE, _UBYTE, _SHORT, _USHORT, _UINT, _FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
_COMPONENT_DTYPES = {
    _BYTE: np.dtype("i1"),
    _UBYTE: np.dtype("u1"),
    _SHORT: np.dtype("<i2"),
    _USHORT: np.dtype("<u2"),
    _UINT: np.dtype("<u4"),
    _FLOAT: np.dtype("<f4"),
}
#: Normalized integers: divisor and whether the spec clamps at -1 (signed types).
_NORMALIZED = {
    _BYTE: (127.0, True),
    _UBYTE: (255.0, False),
    _SHORT: (32767.0, True),
    _USHORT: (65535.0, False),
}
_TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
_OUTPUT_TYPE = {"rotation": "VEC4", "translation": "VEC3", "scale": "VEC3", "weights": "SCALAR"}
_OUTPUT_COMPONENTS = {
    "rotation": (_FLOAT, _BYTE, _UBYTE, _SHORT, _USHORT),
    "weights": (_FLOAT, _BYTE, _UBYTE, _SHORT, _USHORT),
    "translation": (_FLOAT,),
    "scale": (_FLOAT,),
}
#: glTF componentType of each normalized-integer storage (``quatbatch.storage``).
_QUANTIZED_TYPE = {"int16": _SHORT, "int8": _BYTE}
_GLB_MAGIC, _CHUNK_JSON, _CHUNK_BIN = b"glTF", 0x4E4F534A, 0x004E4942
#: A bufferView-less accessor is all zeros (plus sparse values): refuse absurd sizes.
_MAX_ZERO_FILL_BYTES = 1 << 30


# --------------------------------------------------------------------------- data model


@dataclass(eq=False)
class Channel:
    """One animated property of one node: keyframe times and values.

    Attributes
    ----------
    node : int
        Index of the target node in the file's ``nodes``.
    node_name : str or None
        The target node's ``name``, if it has one.
    path : {"rotation", "translation", "scale", "weights"}
    interpolation : {"STEP", "LINEAR", "CUBICSPLINE"}
    times : ndarray, shape (K,)
        Key times in seconds, strictly increasing.
    values : ndarray, shape (K, 4), (K, 3) or (K, M)
        Rotations as quaternions ``(w, x, y, z)`` exactly as stored (not
        renormalized), translations and scales as ``(x, y, z)``, weights of
        the ``M`` morph targets. Loaded arrays are float32, the storage type.
    in_tangents, out_tangents : ndarray, same shape as `values`, or None
        The CUBICSPLINE tangents ``a_k`` and ``b_k`` (in ``(w, x, y, z)``
        order for rotations); None for the other interpolations.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io.gltf import Channel
    >>> ch = Channel(0, "box", "translation", "LINEAR", np.array([0.0, 2.0]),
    ...              np.array([[0.0, 0.0, 0.0], [4.0, 2.0, 0.0]]))
    >>> ch.sample([-1.0, 0.5, 3.0])
    array([[0. , 0. , 0. ],
           [1. , 0.5, 0. ],
           [4. , 2. , 0. ]])
    """

    node: int
    node_name: str | None
    path: str
    interpolation: str
    times: NDArray[np.floating]
    values: NDArray[np.floating]
    in_tangents: NDArray[np.floating] | None = None
    out_tangents: NDArray[np.floating] | None = None

    def sample(self, t: ArrayLike) -> NDArray[np.floating]:
        """The channel's value at times `t`, with the glTF sampler semantics.

        Times before the first key or after the last clamp to the end keys. A
        time equal to a key gives that key's value. Rotations are sampled by
        :func:`quatbatch.tracks.sample` (STEP -> ``"step"``, LINEAR ->
        ``"linear"``, CUBICSPLINE -> ``"cubic"``), which returns unit
        quaternions (stored keys need not be unit), as the spec requires
        before a rotation is applied. Translation, scale and weights are
        interpolated componentwise here (step, linear, or the cubic Hermite
        spline of the spec's Appendix C); NaN times give NaN rows.

        Parameters
        ----------
        t : array_like, shape (...)
            Times in seconds; converted to the dtype of `values`.

        Returns
        -------
        ndarray, shape (..., C)
            ``C`` = 4 for rotations ``(w, x, y, z)``, 3 for translation and
            scale, ``M`` for weights; the dtype of `values`.
        """
        times, values, a, b = _checked_arrays(self, "channel")
        tt = np.asarray(t, dtype=values.dtype)
        if self.path == "rotation":
            return _tracks.sample(
                times,
                values,
                tt,
                interpolation=INTERPOLATIONS[self.interpolation],
                in_tangents=a,
                out_tangents=b,
            )
        return _sample_components(times, values, tt, self.interpolation, a, b)


@dataclass(eq=False)
class Animation:
    """A named set of channels (one glTF ``animations`` entry)."""

    name: str | None
    channels: list[Channel] = field(default_factory=list)


def _sample_components(times, values, t, interpolation, a=None, b=None):
    """Componentwise STEP/LINEAR/CUBICSPLINE sampling per glTF Appendix C (NumPy)."""
    x = times.astype(np.float64)
    v = values.astype(np.float64)
    flat = t.reshape(-1).astype(np.float64)
    n_keys = x.shape[0]
    if n_keys == 1:
        out = np.repeat(v[:1], flat.shape[0], axis=0)
    elif interpolation == "STEP":
        i = np.clip(np.searchsorted(x, flat, side="right") - 1, 0, n_keys - 1)
        out = v[i]
    else:
        i = np.clip(np.searchsorted(x, flat, side="right") - 1, 0, n_keys - 2)
        td = (x[i + 1] - x[i])[:, None]
        with np.errstate(invalid="ignore"):
            u = np.clip((flat[:, None] - x[i][:, None]) / td, 0.0, 1.0)
        if interpolation == "LINEAR":
            out = (1.0 - u) * v[i] + u * v[i + 1]
        else:
            u2, u3 = u * u, u * u * u
            out = (
                (2 * u3 - 3 * u2 + 1) * v[i]
                + td * (u3 - 2 * u2 + u) * b[i].astype(np.float64)
                + (-2 * u3 + 3 * u2) * v[i + 1]
                + td * (u3 - u2) * a[i + 1].astype(np.float64)
            )
    out[np.isnan(flat)] = np.nan
    return out.astype(values.dtype).reshape(t.shape + values.shape[1:])


def _checked_arrays(ch: Channel, where: str):
    """Validate a channel's fields; return (times, values, in_tangents, out_tangents)."""
    if ch.path not in PATHS:
        raise ValueError(f"{where}: `path` must be one of {sorted(PATHS)}, got {ch.path!r}.")
    if ch.interpolation not in INTERPOLATIONS:
        raise ValueError(
            f"{where}: `interpolation` must be one of {sorted(INTERPOLATIONS)}, "
            f"got {ch.interpolation!r}."
        )
    times = _real_array(ch.times, f"{where}: `times`")
    values = _real_array(ch.values, f"{where}: `values`")
    if times.ndim != 1 or times.shape[0] == 0:
        raise ValueError(f"{where}: `times` must have shape (K,) with K >= 1, got {times.shape}.")
    k = times.shape[0]
    width = PATHS[ch.path]
    if (
        values.ndim != 2
        or values.shape[0] != k
        or (ch.path != "weights" and values.shape[1] != width)
    ):
        want = f"({k}, M)" if ch.path == "weights" else f"({k}, {width})"
        raise ValueError(
            f"{where}: `values` of a {ch.path} channel must have shape {want}, got {values.shape}."
        )
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise ValueError(f"{where}: `times` must be finite and strictly increasing.")
    a = b = None
    if ch.interpolation == "CUBICSPLINE":
        if ch.in_tangents is None or ch.out_tangents is None:
            raise ValueError(
                f"{where}: a CUBICSPLINE channel needs `in_tangents` and `out_tangents`."
            )
        a = _real_array(ch.in_tangents, f"{where}: `in_tangents`")
        b = _real_array(ch.out_tangents, f"{where}: `out_tangents`")
        for name, tan in (("in_tangents", a), ("out_tangents", b)):
            if tan.shape != values.shape:
                raise ValueError(
                    f"{where}: `{name}` must have the shape of `values` "
                    f"{values.shape}, got {tan.shape}."
                )
    return times, values, a, b


def _real_array(x, what):
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{what} must be a real array, got dtype {arr.dtype}.")
    if arr.dtype not in (np.float32, np.float64):
        arr = arr.astype(np.float64)
    return arr


# --------------------------------------------------------------------------- reading


class _Document:
    """A parsed glTF file: the JSON dict, the GLB chunks, lazily loaded buffers."""

    def __init__(self, path: Path, allow_outside_paths: bool = False):
        self.path = path
        self.allow_outside_paths = bool(allow_outside_paths)
        data = path.read_bytes()
        self.is_glb = data[:4] == _GLB_MAGIC
        self.bin_chunk: bytes | None = None
        self.extra_chunks: list[tuple[int, bytes]] = []
        if self.is_glb:
            text = self._split_glb(data)
        elif path.suffix.lower() == ".glb":
            raise self.error("not a GLB file (the header does not start with 'glTF')")
        else:
            text = data
        try:
            doc = json.loads(text.decode("utf-8-sig"))
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError
            raise self.error(f"invalid JSON: {exc}") from None
        if not isinstance(doc, dict):
            raise self.error(f"the JSON must be an object, got {type(doc).__name__}")
        self.json = doc
        self._buffers: dict[int, memoryview] = {}

    @classmethod
    def new(cls, doc: dict, path: Path, bin_chunk: bytes | None) -> _Document:
        """An in-memory document (for writing a new file): a GLB iff `path` ends in .glb."""
        self = cls.__new__(cls)
        self.path = path
        self.allow_outside_paths = False
        self.is_glb = path.suffix.lower() == ".glb"
        self.bin_chunk = bin_chunk if self.is_glb else None
        self.extra_chunks = []
        self.json = doc
        self._buffers = {}
        return self

    def error(self, msg: str) -> ValueError:
        return ValueError(f"{self.path}: {msg}.")

    def _split_glb(self, data: bytes) -> bytes:
        if len(data) < 20:
            raise self.error(f"truncated GLB: {len(data)} bytes")
        _, version, length = struct.unpack_from("<4sII", data, 0)
        if version != 2:
            raise self.error(f"GLB version {version}, expected 2")
        if length != len(data):
            raise self.error(f"the GLB header says {length} bytes, the file has {len(data)}")
        pos, chunks = 12, []
        while pos < length:
            if pos + 8 > length:
                raise self.error(f"truncated GLB chunk header at byte {pos}")
            n, kind = struct.unpack_from("<II", data, pos)
            if pos + 8 + n > length:
                raise self.error(
                    f"GLB chunk at byte {pos} ({n} bytes) runs past the end of the file"
                )
            chunks.append((kind, data[pos + 8 : pos + 8 + n]))
            pos += 8 + n
        if not chunks or chunks[0][0] != _CHUNK_JSON:
            raise self.error("the first GLB chunk must be JSON")
        if len(chunks) > 1 and chunks[1][0] == _CHUNK_BIN:
            self.bin_chunk = chunks[1][1]
            rest = chunks[2:]
        else:
            rest = chunks[1:]
        self.extra_chunks = [(k, c) for k, c in rest]
        if any(k in (_CHUNK_JSON, _CHUNK_BIN) for k, _ in rest):
            raise self.error("a GLB has one JSON chunk, then at most one BIN chunk")
        return chunks[0][1]

    # -- strict typed access to the JSON

    def array(self, key: str) -> list:
        value = self.json.get(key, [])
        if not isinstance(value, list):
            raise self.error(f"`{key}` must be an array")
        return value

    def item(self, key: str, index: Any, where: str) -> dict:
        items = self.array(key)
        if not _is_int(index) or not 0 <= index < len(items):
            raise self.error(f"{where} refers to {key}[{index!r}], but the file has {len(items)}")
        obj = items[index]
        if not isinstance(obj, dict):
            raise self.error(f"{key}[{index}] must be an object")
        return obj

    def typed(self, obj: dict, key: str, kind: str, where: str, default: Any = None) -> Any:
        """``obj[key]`` checked to be of `kind` ("int>=0", "int>=1", "str", "bool", ...)."""
        if key not in obj:
            if default is _REQUIRED:
                raise self.error(f"{where} has no `{key}`")
            return default
        value = obj[key]
        ok = {
            "int>=0": _is_int(value) and value >= 0,
            "int>=1": _is_int(value) and value >= 1,
            "str": isinstance(value, str),
            "bool": isinstance(value, bool),
            "dict": isinstance(value, dict),
            "list": isinstance(value, list),
        }[kind]
        if not ok:
            raise self.error(f"{where}.{key} must be {_KIND_WORDS[kind]}, got {_short(value)}")
        return value

    # -- binary data

    def resolve_uri(self, uri: str, where: str) -> Path | None:
        """The file a relative URI names (None for a scheme or an absolute path).

        A URI that leads outside the folder of the file (``../x.bin``, or a
        link out of it) is refused unless the document allows outside paths: a
        batch tool run on other people's files must not read elsewhere.
        """
        parts = urllib.parse.urlsplit(uri)
        if parts.scheme or parts.netloc or uri.startswith("/"):
            return None
        file = self.path.parent / urllib.parse.unquote(parts.path)
        if not self.allow_outside_paths:
            folder = self.path.parent.resolve()
            if not file.resolve().is_relative_to(folder):
                raise self.error(
                    f"{where}: uri {_short(uri)} leads outside the file's folder; refused "
                    "(allow_outside_paths=True or --allow-outside-paths for trusted files)"
                )
        return file

    def buffer(self, index: int, where: str) -> memoryview:
        if index in self._buffers:
            return self._buffers[index]
        buf = self.item("buffers", index, where)
        here = f"buffers[{index}]"
        length = self.typed(buf, "byteLength", "int>=0", here, _REQUIRED)
        uri = self.typed(buf, "uri", "str", here)
        if uri is None:
            if not (self.is_glb and index == 0 and self.bin_chunk is not None):
                raise self.error(f"{here} has no `uri` and no GLB BIN chunk holds it")
            data = self.bin_chunk
        elif uri.startswith("data:"):
            head, sep, payload = uri.partition(",")
            if not sep or not head.endswith(";base64"):
                raise self.error(f"{here}: only base64 data URIs are supported")
            try:
                data = base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError) as exc:
                raise self.error(f"{here}: bad base64 data URI ({exc})") from None
        else:
            file = self.resolve_uri(uri, here)
            if file is None:
                raise self.error(
                    f"{here}: cannot read buffer URI {_short(uri)} (not a relative path)"
                )
            try:
                data = file.read_bytes()
            except OSError as exc:
                raise self.error(
                    f"{here}: cannot read buffer file {file} ({exc.strerror})"
                ) from None
        if len(data) < length:
            raise self.error(f"{here}: byteLength is {length} but its data has {len(data)} bytes")
        view = memoryview(data)[:length]
        self._buffers[index] = view
        return view

    def accessor(
        self, index: Any, where: str, kind: str, path: str = ""
    ) -> tuple[dict, np.ndarray]:
        """Decode accessor `index` to float32 of shape (count, width), checked for its role.

        `kind` is "input" (SCALAR float times) or "output" of channel `path`.
        """
        acc = self.item("accessors", index, where)
        here = f"accessors[{index}] ({where})"
        ctype = self.typed(acc, "componentType", "int>=0", here, _REQUIRED)
        atype = self.typed(acc, "type", "str", here, _REQUIRED)
        count = self.typed(acc, "count", "int>=1", here, _REQUIRED)
        normalized = self.typed(acc, "normalized", "bool", here, False)
        offset = self.typed(acc, "byteOffset", "int>=0", here, 0)
        want_type = "SCALAR" if kind == "input" else _OUTPUT_TYPE[path]
        allowed = (_FLOAT,) if kind == "input" else _OUTPUT_COMPONENTS[path]
        role = "a sampler input" if kind == "input" else f"a {path} output"
        if atype != want_type:
            raise self.error(f"{here} has type {_short(atype)}; {role} must be {want_type}")
        if ctype not in allowed:
            raise self.error(
                f"{here} has componentType {ctype}; {role} must be one of {list(allowed)}"
            )
        if (ctype == _FLOAT) == normalized:
            raise self.error(
                f"{here}: componentType {ctype} must "
                f"{'not ' if ctype == _FLOAT else ''}be normalized"
            )
        dtype = _COMPONENT_DTYPES[ctype]
        width = _TYPE_WIDTHS[atype]
        view_index = self.typed(acc, "bufferView", "int>=0", here)
        if view_index is None:
            if count * width * dtype.itemsize > _MAX_ZERO_FILL_BYTES:
                raise self.error(f"{here}: count {count} without a bufferView is implausibly large")
            raw = np.zeros((count, width), dtype)
        else:
            raw = self._strided(view_index, offset, count, width, dtype, here)
        sparse = self.typed(acc, "sparse", "dict", here)
        if sparse is not None:
            self._apply_sparse(raw, sparse, here)
        if ctype == _FLOAT:
            return acc, raw.astype(np.float32, copy=False)
        scale, signed = _NORMALIZED[ctype]
        return acc, decode_normalized(raw, scale, signed=signed)

    def _view(self, view_index: int, where: str) -> tuple[memoryview, int | None]:
        bv = self.item("bufferViews", view_index, where)
        here = f"bufferViews[{view_index}]"
        buf_index = self.typed(bv, "buffer", "int>=0", here, _REQUIRED)
        offset = self.typed(bv, "byteOffset", "int>=0", here, 0)
        length = self.typed(bv, "byteLength", "int>=1", here, _REQUIRED)
        stride = self.typed(bv, "byteStride", "int>=1", here)
        if stride is not None and not 4 <= stride <= 252:
            raise self.error(f"{here}.byteStride must be in [4, 252], got {stride}")
        buf = self.buffer(buf_index, here)
        if offset + length > len(buf):
            raise self.error(
                f"{here} (bytes {offset}..{offset + length}) runs past the end of "
                f"buffers[{buf_index}] ({len(buf)} bytes)"
            )
        return buf[offset : offset + length], stride

    def _strided(self, view_index, offset, count, width, dtype, where, packed=False):
        data, stride = self._view(view_index, where)
        elem = width * dtype.itemsize
        step = elem if (stride is None or packed) else stride
        if step < elem:
            raise self.error(
                f"{where}: byteStride {step} is smaller than an element ({elem} bytes)"
            )
        end = offset + step * (count - 1) + elem
        if end > len(data):
            raise self.error(
                f"{where}: {count} elements from byte {offset} need {end} bytes, "
                f"bufferViews[{view_index}] has {len(data)}"
            )
        arr = np.ndarray(
            (count, width), dtype, buffer=data, offset=offset, strides=(step, dtype.itemsize)
        )
        return arr.copy()

    def _apply_sparse(self, raw: np.ndarray, sparse: dict, where: str) -> None:
        here = f"{where}.sparse"
        n = self.typed(sparse, "count", "int>=1", here, _REQUIRED)
        if n > raw.shape[0]:
            raise self.error(f"{here}.count {n} exceeds the accessor count {raw.shape[0]}")
        idx = self.typed(sparse, "indices", "dict", here, _REQUIRED)
        val = self.typed(sparse, "values", "dict", here, _REQUIRED)
        ictype = self.typed(idx, "componentType", "int>=0", f"{here}.indices", _REQUIRED)
        if ictype not in (_UBYTE, _USHORT, _UINT):
            raise self.error(
                f"{here}.indices.componentType must be 5121, 5123 or 5125, got {ictype}"
            )
        indices = self._strided(
            self.typed(idx, "bufferView", "int>=0", f"{here}.indices", _REQUIRED),
            self.typed(idx, "byteOffset", "int>=0", f"{here}.indices", 0),
            n,
            1,
            _COMPONENT_DTYPES[ictype],
            f"{here}.indices",
            packed=True,
        )[:, 0].astype(np.int64)
        values = self._strided(
            self.typed(val, "bufferView", "int>=0", f"{here}.values", _REQUIRED),
            self.typed(val, "byteOffset", "int>=0", f"{here}.values", 0),
            n,
            raw.shape[1],
            raw.dtype,
            f"{here}.values",
            packed=True,
        )
        if indices.max() >= raw.shape[0] or np.any(np.diff(indices) <= 0):
            raise self.error(f"{here}.indices must be strictly increasing and below {raw.shape[0]}")
        raw[indices] = values


_REQUIRED = object()
_KIND_WORDS = {
    "int>=0": "an integer >= 0",
    "int>=1": "an integer >= 1",
    "str": "a string",
    "bool": "a boolean",
    "dict": "an object",
    "list": "an array",
}


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _read_channel(doc: _Document, anim: dict, a: int, c: int) -> Channel | None:
    where = f"animations[{a}].channels[{c}]"
    ch = doc.typed(anim, "channels", "list", f"animations[{a}]", _REQUIRED)[c]
    if not isinstance(ch, dict):
        raise doc.error(f"{where} must be an object")
    target = doc.typed(ch, "target", "dict", where, _REQUIRED)
    node = doc.typed(target, "node", "int>=0", f"{where}.target")
    path = doc.typed(target, "path", "str", f"{where}.target", _REQUIRED)
    if node is None:  # the spec: "When node isn't defined, channel SHOULD be ignored."
        return None
    if path not in PATHS:
        raise doc.error(f"{where}.target.path must be one of {sorted(PATHS)}, got {_short(path)}")
    node_obj = doc.item("nodes", node, f"{where}.target.node")
    samplers = doc.typed(anim, "samplers", "list", f"animations[{a}]", _REQUIRED)
    s = doc.typed(ch, "sampler", "int>=0", where, _REQUIRED)
    if s >= len(samplers) or not isinstance(samplers[s], dict):
        raise doc.error(
            f"{where}.sampler {s} is not an object in animations[{a}].samplers "
            f"({len(samplers)} samplers)"
        )
    sampler = samplers[s]
    swhere = f"animations[{a}].samplers[{s}]"
    interp = doc.typed(sampler, "interpolation", "str", swhere, "LINEAR")
    if interp not in INTERPOLATIONS:
        raise doc.error(
            f"{swhere}.interpolation must be one of {sorted(INTERPOLATIONS)}, got {_short(interp)}"
        )
    inp = doc.typed(sampler, "input", "int>=0", swhere, _REQUIRED)
    out = doc.typed(sampler, "output", "int>=0", swhere, _REQUIRED)
    # Check the counts from the JSON before decoding anything.
    in_acc = doc.item("accessors", inp, f"{swhere}.input")
    out_acc = doc.item("accessors", out, f"{swhere}.output")
    k = doc.typed(in_acc, "count", "int>=1", f"accessors[{inp}]", _REQUIRED)
    n_out = doc.typed(out_acc, "count", "int>=1", f"accessors[{out}]", _REQUIRED)
    per_key = 3 if interp == "CUBICSPLINE" else 1
    if path == "weights":
        m = _morph_target_count(doc, node_obj)
        if m is None:
            m = n_out // (k * per_key)
        if m < 1 or n_out != k * per_key * m:
            raise doc.error(
                f"{swhere}: count mismatch: input has {k} keys, the weights output "
                f"has {n_out} values, not {k} x {per_key} x {max(m, 1)} morph "
                "targets"
            )
    elif n_out != k * per_key:
        raise doc.error(
            f"{swhere}: count mismatch: input has {k} keys, the {interp} output has "
            f"{n_out} elements (expected {k * per_key})"
        )
    _, times = doc.accessor(inp, f"{swhere}.input", "input")
    _, vals = doc.accessor(out, f"{swhere}.output", "output", path)
    times = times[:, 0]
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise doc.error(f"{swhere}.input: key times must be finite and strictly increasing")
    if path == "weights":
        vals = vals.reshape(k, per_key, m) if per_key == 3 else vals.reshape(k, m)
    elif per_key == 3:
        vals = vals.reshape(k, 3, vals.shape[1])
    if path == "rotation":
        vals = from_xyzw(vals)
    a_tan = b_tan = None
    if per_key == 3:
        a_tan, vals, b_tan = (np.ascontiguousarray(vals[:, j]) for j in range(3))
    name = node_obj.get("name")
    return Channel(
        node, name if isinstance(name, str) else None, path, interp, times, vals, a_tan, b_tan
    )


def _morph_target_count(doc: _Document, node_obj: dict) -> int | None:
    """Number of morph targets of the node's mesh, when the file says."""
    mesh_index = node_obj.get("mesh")
    if not _is_int(mesh_index):
        return None
    meshes = doc.json.get("meshes")
    if not isinstance(meshes, list) or not 0 <= mesh_index < len(meshes):
        return None
    prims = meshes[mesh_index].get("primitives") if isinstance(meshes[mesh_index], dict) else None
    if isinstance(prims, list) and prims and isinstance(prims[0], dict):
        targets = prims[0].get("targets")
        if isinstance(targets, list) and targets:
            return len(targets)
    return None


def load_animations(
    path: str | os.PathLike, *, allow_outside_paths: bool = False
) -> list[Animation]:
    """Read every animation of a glTF 2.0 file.

    Parameters
    ----------
    path : str or path-like
        A ``.gltf`` (buffers in ``.bin`` files beside it or in base64 ``data:``
        URIs) or a ``.glb`` (recognized by its magic bytes).
    allow_outside_paths : bool, default False
        Read buffer URIs that lead outside the file's folder (``../x.bin``);
        by default they are a ValueError, so that a batch run on files from
        others never reads elsewhere on the machine.

    Returns
    -------
    list of Animation
        In file order. Channels without a target node are skipped, as the spec
        says. Rotation values and tangents are scalar-first ``(w, x, y, z)``,
        converted from glTF's ``(x, y, z, w)`` without normalizing; normalized
        integer data is decoded as the spec says (``int8``:
        ``max(c / 127, -1)``, ``uint8``: ``c / 255``, ...); arrays are float32.

    Raises
    ------
    ValueError
        For a malformed file (invalid JSON or GLB, missing or short buffers,
        indices or byte ranges out of range, an accessor of the wrong type for
        its path, input and output counts that disagree, times not strictly
        increasing); the message names the file and the problem.
    OSError
        When `path` itself cannot be read.

    Examples
    --------
    See :func:`save_animations`.
    """
    doc = _Document(Path(path), allow_outside_paths)
    result = []
    for a, anim in enumerate(doc.array("animations")):
        if not isinstance(anim, dict):
            raise doc.error(f"animations[{a}] must be an object")
        channels = doc.typed(anim, "channels", "list", f"animations[{a}]", _REQUIRED)
        read = (_read_channel(doc, anim, a, c) for c in range(len(channels)))
        name = doc.typed(anim, "name", "str", f"animations[{a}]")
        result.append(Animation(name, [ch for ch in read if ch is not None]))
    return result


# --------------------------------------------------------------------------- writing


def _pygltflib():
    try:
        import pygltflib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("Saving glTF needs pygltflib: pip install 'quatbatch[gltf]'.") from exc
    return pygltflib


def _as_dict(obj) -> dict:
    """A pygltflib object as a JSON dict without its empty/None properties."""
    return _pygltflib().delete_empty_keys(obj.to_dict())


class _Blob:
    """Accumulates new accessors' bytes (4-byte aligned) in one bufferView."""

    def __init__(self):
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, arr: np.ndarray) -> int:
        pad = -self.size % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        offset = self.size
        data = arr.tobytes()
        self.parts.append(data)
        self.size += len(data)
        return offset

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def _encode_channel(
    ch: Channel, where: str, quantize: str | None, blob: _Blob, view: int, first_accessor: int, pg
) -> tuple[list[dict], dict]:
    """Append the channel's input/output data; return (two accessor dicts, sampler dict)."""
    times, values, a, b = _checked_arrays(ch, where)
    if ch.interpolation == "CUBICSPLINE" and times.shape[0] < 2:
        raise ValueError(f"{where}: a CUBICSPLINE channel needs at least 2 keys.")
    k = times.shape[0]
    keys = [values] if a is None else [a, values, b]
    if ch.path == "rotation":
        keys = [to_xyzw(x) for x in keys]
    out = np.stack(keys, axis=1).reshape(k * len(keys), -1)  # (K*3, C): a_k, v_k, b_k per key
    t32 = times.astype("<f4")
    if not np.all(np.diff(t32) > 0):
        raise ValueError(f"{where}: `times` are not strictly increasing once rounded to float32.")
    normalized = False
    ctype = pg.FLOAT
    if quantize is not None and ch.path == "rotation":
        ctype = _QUANTIZED_TYPE[quantize]
        out = encode_normalized(out, quantize, f"{where}: rotation values")  # type: ignore[arg-type]
        normalized = True
    else:
        out = out.astype("<f4")
    if ch.path == "weights":
        out = out.reshape(-1, 1)
    in_acc = pg.Accessor(
        bufferView=view,
        byteOffset=blob.add(t32),
        componentType=pg.FLOAT,
        count=k,
        type=pg.SCALAR,
        min=[float(t32[0])],
        max=[float(t32[-1])],
    )
    out_acc = pg.Accessor(
        bufferView=view,
        byteOffset=blob.add(out),
        componentType=ctype,
        normalized=normalized,
        count=out.size // _TYPE_WIDTHS[_OUTPUT_TYPE[ch.path]],
        type=_OUTPUT_TYPE[ch.path],
    )
    sampler = pg.AnimationSampler(
        input=first_accessor, output=first_accessor + 1, interpolation=ch.interpolation
    )
    accessors = [_as_dict(in_acc), _as_dict(out_acc)]
    for acc in accessors:
        if not acc.get("normalized"):
            acc.pop("normalized", None)
    return accessors, _as_dict(sampler)


def save_animations(
    src: str | os.PathLike,
    dst: str | os.PathLike,
    animations: Sequence[Animation],
    *,
    quantize: Literal["int16", "int8"] | None = None,
    allow_outside_paths: bool = False,
) -> None:
    """Write `dst` as a copy of `src` whose animations are `animations`.

    Every property of `src` other than ``animations`` keeps its value; the new
    key data is appended. The container follows `dst`'s suffix:

    - ``.glb`` from a ``.glb``: one new bufferView at the end of its BIN chunk
      (``buffers[0].byteLength`` grows).
    - ``.gltf`` from a ``.gltf``: one new buffer stored as a base64 ``data:``
      URI, so that `dst` is a single file and `src`'s ``.bin`` files are never
      touched.
    - ``.glb`` from a ``.gltf``: every buffer (external ``.bin`` files and
      ``data:`` URIs) is merged into the one BIN chunk (bufferView offsets
      moved accordingly) and every image with a URI is embedded as a
      bufferView with its ``mimeType``.
    - ``.gltf`` from a ``.glb``: the BIN chunk, with the new keys appended, is
      written as ``<dst stem>.bin`` beside `dst`, and every image held in a
      bufferView as ``<dst stem>_image<i>.<ext>`` (its bytes stay in the
      ``.bin`` too, unreferenced). Both are replaced if they exist.

    The accessors of the old animations stay in the file, unreferenced. Input
    (time) accessors get the ``min``/``max`` the spec requires. If `dst` is in
    another folder than `src`, the buffer and image files that `src` names by
    relative URI are copied beside `dst` (an existing different file there is
    an error). Every file is written to a temporary name, then moved into
    place, `dst` last.

    Parameters
    ----------
    src, dst : str or path-like
        The file to copy and the file to write; `dst` must not be `src`.
    animations : sequence of Animation
        Each needs at least one channel; channel nodes must exist in `src`.
    quantize : {"int16", "int8"} or None
        Store rotations as normalized integers (``c = round(f * 32767)`` or
        ``round(f * 127)``; all components, tangents included, must lie in
        [-1, 1]). Other paths stay float. Core glTF 2.0 allows these types for
        rotation outputs of animation samplers, so no extension is declared.
    allow_outside_paths : bool, default False
        Read buffer and image URIs of `src` that lead outside its folder
        (``../shared/x.bin``); by default they are refused.

    Raises
    ------
    ValueError
        For a malformed `src`, an invalid channel, a bad `quantize`, a URI
        outside `src`'s folder, or `dst` equal to `src`.

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Animation, Channel, load_animations, save_animations
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> src = folder / "box.gltf"
    >>> _ = src.write_text(json.dumps({"asset": {"version": "2.0"}, "nodes": [{"name": "box"}]}))
    >>> q = qb.from_axis_angle([0.0, 0.0, 1.0], [0.0, np.pi / 2])   # (w, x, y, z)
    >>> spin = Channel(0, "box", "rotation", "LINEAR", np.array([0.0, 1.0]), q)
    >>> save_animations(src, folder / "spin.glb", [Animation("spin", [spin])])
    >>> [anim] = load_animations(folder / "spin.glb")
    >>> anim.name, anim.channels[0].node_name, anim.channels[0].values.dtype
    ('spin', 'box', dtype('float32'))
    >>> np.round(anim.channels[0].values, 4)
    array([[1.    , 0.    , 0.    , 0.    ],
           [0.7071, 0.    , 0.    , 0.7071]], dtype=float32)
    """
    pg = _pygltflib()
    check_quantize(quantize)
    src_path, dst_path = Path(src), Path(dst)
    doc = _Document(src_path, allow_outside_paths)
    if dst_path.resolve() == src_path.resolve():
        raise ValueError(f"`dst` must differ from `src` ({src_path}): src is never modified.")
    _write_document(doc, dst_path, animations, quantize, pg)


def _with_animations(
    doc: _Document, animations: Sequence[Animation], quantize: str | None, pg
) -> tuple[dict, bytes]:
    """`doc`'s JSON with `animations` in place of its own, and the new key bytes.

    The new accessors refer to one new bufferView, index ``len(bufferViews)``,
    which the container writer appends (where its bytes go depends on it).
    """
    new = dict(doc.json)
    accessors = list(doc.array("accessors"))
    nodes = doc.array("nodes")
    blob = _Blob()
    view = len(doc.array("bufferViews"))
    anims = []
    for a, anim in enumerate(animations):
        if not isinstance(anim, Animation):
            raise TypeError(f"`animations[{a}]` must be an Animation, got {type(anim).__name__}.")
        if not anim.channels:
            raise ValueError(f"`animations[{a}]` has no channels (glTF needs at least one).")
        channels, samplers = [], []
        for c, ch in enumerate(anim.channels):
            where = f"`animations[{a}].channels[{c}]`"
            if not _is_int(ch.node) or not 0 <= ch.node < len(nodes):
                raise ValueError(
                    f"{where}: node {ch.node!r} is not in {doc.path} ({len(nodes)} nodes)."
                )
            accs, sampler = _encode_channel(ch, where, quantize, blob, view, len(accessors), pg)
            accessors += accs
            samplers.append(sampler)
            target = pg.AnimationChannelTarget(node=ch.node, path=ch.path)
            channels.append(_as_dict(pg.AnimationChannel(sampler=c, target=target)))
        entry = {"channels": channels, "samplers": samplers}
        if anim.name is not None:
            entry = {"name": str(anim.name), **entry}
        anims.append(entry)
    if anims:
        new["animations"] = anims
    else:
        new.pop("animations", None)
    if blob.size:
        new["accessors"] = accessors
    return new, blob.bytes()


def _write_document(
    doc: _Document, dst_path: Path, animations: Sequence[Animation], quantize: str | None, pg
) -> None:
    """Write `doc` with its animations replaced by `animations` to `dst_path`, atomically.

    Resource files are written first and `dst_path` last, so a failure never
    leaves a `dst_path` that refers to missing files.
    """
    new, data = _with_animations(doc, animations, quantize, pg)
    to_glb = dst_path.suffix.lower() == ".glb"
    files: dict[Path, bytes] = {}
    if to_glb and doc.is_glb:
        payload = _glb_bytes(*_appended_to_bin(doc, new, data), doc.extra_chunks)
    elif to_glb:
        payload = _glb_bytes(*_embedded(doc, new, data), [])
    elif doc.is_glb:
        new = _externalized(doc, new, data, dst_path, files)
        payload = _json_bytes(new)
    else:
        payload = _json_bytes(_as_data_uri(new, data, pg))
    copies = _resource_copies(doc, dst_path)
    for target in files.keys() & copies.keys():
        raise ValueError(f"{target} would hold two different files; choose another `dst` name.")
    for target, content in {**copies, **files}.items():
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(target, content)
    atomic_write(dst_path, payload)


def _json_bytes(doc: dict) -> bytes:
    return json.dumps(doc, indent=2, ensure_ascii=False).encode("utf-8")


def _new_view(new: dict, buffer: int, offset: int, length: int) -> None:
    new["bufferViews"] = [
        *new.get("bufferViews", []),
        {"buffer": buffer, "byteOffset": offset, "byteLength": length},
    ]


def _as_data_uri(new: dict, data: bytes, pg) -> dict:
    """``.gltf`` to ``.gltf``: the new bytes in one more buffer, a base64 data URI."""
    if data:
        uri = pg.DATA_URI_HEADER + base64.b64encode(data).decode("ascii")
        new["buffers"] = [*new.get("buffers", []), {"byteLength": len(data), "uri": uri}]
        _new_view(new, len(new["buffers"]) - 1, 0, len(data))
    return new


def _bin_is_buffer0(doc: _Document) -> bool:
    buffers = doc.array("buffers")
    return (
        doc.bin_chunk is not None
        and bool(buffers)
        and isinstance(buffers[0], dict)
        and "uri" not in buffers[0]
    )


def _appended_to_bin(doc: _Document, new: dict, data: bytes) -> tuple[dict, bytes | None]:
    """``.glb`` to ``.glb``: the new bytes at the end of the BIN chunk (or a data URI)."""
    bin_chunk = doc.bin_chunk
    if not data:
        return new, bin_chunk
    if bin_chunk is None or not _bin_is_buffer0(doc):
        return _as_data_uri(new, data, _pygltflib()), bin_chunk
    start = len(bin_chunk) + (-len(bin_chunk) % 4)
    bin_chunk = bin_chunk + b"\0" * (start - len(bin_chunk)) + data
    buffers = list(new["buffers"])
    buffers[0] = {**buffers[0], "byteLength": len(bin_chunk)}
    new["buffers"] = buffers
    _new_view(new, 0, start, len(data))
    return new, bin_chunk


#: Image types by their first bytes (glTF core: PNG, JPEG; extensions: WebP, KTX2).
_IMAGE_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "image/png", ".png"),
    (b"\xff\xd8\xff", "image/jpeg", ".jpg"),
    (b"\xabKTX 20\xbb", "image/ktx2", ".ktx2"),
)


def _image_type(data: bytes) -> tuple[str, str] | None:
    """(mimeType, file suffix) of image bytes, or None when unknown."""
    for magic, mime, suffix in _IMAGE_MAGIC:
        if data.startswith(magic):
            return mime, suffix
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "image/webp", ".webp"
    return None


def _embedded(doc: _Document, new: dict, data: bytes) -> tuple[dict, bytes | None]:
    """``.gltf`` to ``.glb``: every buffer, image and the new bytes in one BIN chunk."""
    parts: list[bytes] = []
    size = 0

    def put(chunk: bytes) -> int:
        nonlocal size
        pad = -size % 8  # 8: aligned for every component type and for the GLB chunk
        parts.append(b"\0" * pad)
        start = size + pad
        parts.append(chunk)
        size = start + len(chunk)
        return start

    buffers = doc.array("buffers")
    base = [put(bytes(doc.buffer(i, f"buffers[{i}]"))) for i in range(len(buffers))]
    views = []
    for v, view in enumerate(doc.array("bufferViews")):
        where = f"bufferViews[{v}]"
        if not isinstance(view, dict):
            raise doc.error(f"{where} must be an object")
        b = doc.typed(view, "buffer", "int>=0", where, _REQUIRED)
        doc.item("buffers", b, where)
        offset = base[b] + doc.typed(view, "byteOffset", "int>=0", where, 0)
        views.append({**view, "buffer": 0, "byteOffset": offset})
    new["bufferViews"] = views
    if data:
        _new_view(new, 0, put(data), len(data))
    images = []
    for i, image in enumerate(doc.array("images")):
        uri = image.get("uri") if isinstance(image, dict) else None
        content = _image_bytes(doc, uri, f"images[{i}]") if isinstance(uri, str) else None
        kind = _image_type(content) if content is not None else None
        if content is None or kind is None:
            images.append(image)  # no readable image of a known type: its URI is kept
            continue
        _new_view(new, 0, put(content), len(content))
        rest = {k: v for k, v in image.items() if k != "uri"}
        images.append({**rest, "bufferView": len(new["bufferViews"]) - 1, "mimeType": kind[0]})
    if images:
        new["images"] = images
    if not size:
        new.pop("buffers", None)
        return new, None
    new["buffers"] = [{"byteLength": size}]
    return new, b"".join(parts)


def _image_bytes(doc: _Document, uri: str, where: str) -> bytes | None:
    """The bytes an image URI names (data URI or relative file), None if not readable."""
    if uri.startswith("data:"):
        head, sep, payload = uri.partition(",")
        if not sep or not head.endswith(";base64"):
            return None
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            return None
    file = doc.resolve_uri(uri, where)
    if file is None or not file.is_file():
        return None
    return file.read_bytes()


def _externalized(
    doc: _Document, new: dict, data: bytes, dst: Path, files: dict[Path, bytes]
) -> dict:
    """``.glb`` to ``.gltf``: embedded images as files, the BIN chunk (and new bytes) as a .bin.

    An image's bytes leave the ``.bin`` when nothing else refers to its
    bufferView; the later bufferViews of that buffer move down by a multiple of
    8 bytes, so every accessor keeps its alignment.
    """
    bin_chunk = doc.bin_chunk if _bin_is_buffer0(doc) else None
    images = list(doc.array("images"))
    cuts: list[tuple[int, int]] = []  # (start, length) cut from the BIN chunk
    dropped: set[int] = set()
    for i, image in enumerate(images):
        if not isinstance(image, dict) or "bufferView" not in image or "uri" in image:
            continue
        v = image["bufferView"]
        content = _view_bytes(doc, v, f"images[{i}]")
        kind = _image_type(content)
        name = f"{dst.stem}_image{i}{kind[1] if kind else '.bin'}"
        files[dst.with_name(name)] = content
        images[i] = {**{k: x for k, x in image.items() if k != "bufferView"}, "uri": name}
        if bin_chunk is not None and new["bufferViews"][v].get("buffer") == 0:
            dropped.add(v)
    if images:
        new["images"] = images
    if dropped:
        bin_chunk = _without_views(new, bin_chunk, dropped, cuts)
    if bin_chunk is not None or data:
        if bin_chunk is None:
            new["buffers"] = [*new.get("buffers", []), {"byteLength": 0}]
            target, content = len(new["buffers"]) - 1, b""
        else:
            target, content = 0, bin_chunk
        if data:
            start = len(content) + (-len(content) % 4)
            content = content + b"\0" * (start - len(content)) + data
            _new_view(new, target, start, len(data))
        bin_name = dst.with_suffix(".bin").name
        buffers = list(new["buffers"])
        buffers[target] = {**buffers[target], "uri": bin_name, "byteLength": len(content)}
        new["buffers"] = buffers
        files[dst.with_name(bin_name)] = content
    return new


def _view_refs(obj: Any, counts: dict[int, int]) -> None:
    """Count every ``bufferView`` reference in a JSON tree (extensions included)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k == "bufferView" and _is_int(v):
                counts[v] = counts.get(v, 0) + 1
            else:
                _view_refs(v, counts)
    elif isinstance(obj, list):
        for v in obj:
            _view_refs(v, counts)


def _without_views(new: dict, bin_chunk: bytes, views: set[int], cuts: list) -> bytes:
    """`bin_chunk` without `views` (bufferViews of buffer 0 that only an image used).

    A view is removed when nothing else refers to it (references are found
    anywhere in the JSON, extensions included, and renumbered there); its bytes
    are cut when no other bufferView overlaps them, in a whole multiple of 8
    bytes, and the later bufferViews move down by as much, so every accessor
    keeps its alignment.
    """
    counts: dict[int, int] = {}
    _view_refs(new, counts)
    table = new["bufferViews"]
    spans = [
        (v.get("byteOffset", 0), v.get("byteOffset", 0) + v.get("byteLength", 0))
        if v.get("buffer") == 0
        else None
        for v in table
    ]
    gone = {v for v in views if not counts.get(v)}
    for v in sorted(gone, key=lambda v: spans[v][0]):  # type: ignore[index]
        start, end = spans[v]  # type: ignore[misc]
        others = [s for u, s in enumerate(spans) if s is not None and u not in gone]
        length = -(-(end - start) // 8) * 8
        if any(s[0] < start + length and s[1] > start for s in others):
            length = (end - start) // 8 * 8
        if length and not any(s[0] < start + length and s[1] > start for s in others):
            cuts.append((start, length))
    out, pos = [], 0
    for start, length in sorted(cuts):
        out.append(bin_chunk[pos:start])
        pos = start + length
    out.append(bin_chunk[pos:])
    number, kept = {}, []
    for u, view in enumerate(table):
        if u in gone:
            continue
        number[u] = len(kept)
        if spans[u] is not None:
            shift = sum(n for start, n in cuts if start + n <= spans[u][0])  # type: ignore[index]
            view = {**view, "byteOffset": spans[u][0] - shift}  # type: ignore[index]
        kept.append(view)
    number[len(table)] = len(kept)  # the view of the new keys, appended next
    new.update(_renumbered({k: v for k, v in new.items() if k != "bufferViews"}, number))
    new["bufferViews"] = kept
    return b"".join(out)


def _renumbered(obj: Any, number: dict[int, int]) -> Any:
    """A copy of a JSON tree with every ``bufferView`` reference mapped through `number`."""
    if isinstance(obj, dict):
        return {
            k: number.get(v, v) if k == "bufferView" and _is_int(v) else _renumbered(v, number)
            for k, v in obj.items()
        }
    if isinstance(obj, list):
        return [_renumbered(v, number) for v in obj]
    return obj


def _view_bytes(doc: _Document, index: Any, where: str) -> bytes:
    """The bytes of bufferView `index`, checked against its buffer."""
    view = doc.item("bufferViews", index, where)
    here = f"bufferViews[{index}]"
    data = doc.buffer(doc.typed(view, "buffer", "int>=0", here, _REQUIRED), here)
    offset = doc.typed(view, "byteOffset", "int>=0", here, 0)
    length = doc.typed(view, "byteLength", "int>=1", here, _REQUIRED)
    if offset + length > len(data):
        raise doc.error(f"{here} runs past the end of its buffer ({len(data)} bytes)")
    return bytes(data[offset : offset + length])


def _glb_bytes(doc: dict, bin_chunk: bytes | None, extra: list[tuple[int, bytes]]) -> bytes:
    text = json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    chunks = [(_CHUNK_JSON, text + b" " * (-len(text) % 4))]
    if bin_chunk is not None:
        chunks.append((_CHUNK_BIN, bin_chunk + b"\0" * (-len(bin_chunk) % 4)))
    chunks += [(k, c + b"\0" * (-len(c) % 4)) for k, c in extra]
    body = b"".join(struct.pack("<II", len(c), k) + c for k, c in chunks)
    return struct.pack("<4sII", _GLB_MAGIC, 2, 12 + len(body)) + body


def _resource_copies(doc: _Document, dst: Path) -> dict[Path, bytes]:
    """The files `doc` names by relative URI, to copy beside `dst` when `dst` is elsewhere.

    A GLB written from a ``.gltf`` embeds them instead (nothing to copy).
    """
    src_dir, dst_dir = doc.path.parent.resolve(), dst.parent.resolve()
    if src_dir == dst_dir or (dst.suffix.lower() == ".glb" and not doc.is_glb):
        return {}
    out: dict[Path, bytes] = {}
    for key in ("buffers", "images"):
        for i, obj in enumerate(doc.array(key)):
            uri = obj.get("uri") if isinstance(obj, dict) else None
            if not isinstance(uri, str) or uri.startswith("data:"):
                continue
            source = doc.resolve_uri(uri, f"{key}[{i}]")
            if source is None or not source.is_file():
                continue  # absolute or missing in src too: the copy refers to it the same way
            target = (dst_dir / source.relative_to(doc.path.parent)).resolve()
            if target == source.resolve():
                continue  # the same relative URI reaches the same file from dst
            if not target.is_relative_to(dst_dir):
                raise ValueError(
                    f"{doc.path}: {key}[{i}] uri {_short(uri)} points outside its "
                    f"folder; save {dst.name} next to {doc.path.name} instead."
                )
            content = source.read_bytes()
            if not target.exists():
                out[target] = content
            elif target.read_bytes() != content:
                raise ValueError(
                    f"{target} exists and differs from {source} ({key}[{i}]); "
                    "refusing to overwrite it."
                )
    return out


# --------------------------------------------------------------------------- new files


@dataclass(eq=False)
class Node:
    """One node of a new scene, for :func:`save_scene`.

    Attributes
    ----------
    name : str or None
    parent : int
        Index of the parent node in the list given to :func:`save_scene`
        (smaller than the node's own index), ``-1`` for a root of the scene.
    translation : array_like, shape (3,), optional
        The node's rest translation in its parent's frame (a BVH ``OFFSET``).
    rotation : array_like, shape (4,), optional
        Rest rotation, ``(w, x, y, z)`` (stored as glTF's ``(x, y, z, w)``).
    scale : array_like, shape (3,), optional
    camera : dict, optional
        A glTF camera object, e.g. ``{"type": "perspective", "perspective":
        {"yfov": 0.8, "znear": 0.05}}``; the node then holds that camera (it
        looks down its local -z axis, +y up).
    extras : dict, optional
        Stored as the node's ``extras`` (application data, JSON).
    mesh : int, optional
        The index of the node's mesh in the file it was read from
        (:func:`load_nodes` fills it in; :func:`save_scene` ignores it and
        writes its own bone meshes).
    skin : list of int, optional
        For a skinned mesh node read by :func:`load_nodes`: the indices of the
        nodes that are its skin's joints (ignored by :func:`save_scene`).
    """

    name: str | None = None
    parent: int = -1
    translation: ArrayLike | None = None
    rotation: ArrayLike | None = None
    scale: ArrayLike | None = None
    camera: dict | None = None
    extras: dict | None = None
    mesh: int | None = None
    skin: list[int] | None = None


def _decompose(matrix: Any, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation, rotation (w, x, y, z) and scale of a column-major 4x4 glTF matrix."""
    m = np.array(matrix, dtype=np.float64).reshape(4, 4).T  # glTF stores columns
    t = m[:3, 3].copy()
    basis = m[:3, :3]
    s = np.linalg.norm(basis, axis=0)
    if np.any(s == 0) or not np.all(np.isfinite(m)):
        raise ValueError(f"{where}: the matrix has a zero or non-finite scale.")
    if np.linalg.det(basis) < 0:
        s[0] = -s[0]
    r = basis / s
    u, _, vt = np.linalg.svd(r)  # nearest rotation (a matrix with shear is not exactly TRS)
    return t, from_matrix(u @ vt), s


def load_nodes(path: str | os.PathLike, *, allow_outside_paths: bool = False) -> list[Node]:
    """Read the node hierarchy of a glTF 2.0 file: names, parents, rest transforms.

    Parameters
    ----------
    path : str or path-like
        A ``.gltf`` or ``.glb`` file.
    allow_outside_paths : bool, default False
        As for :func:`load_animations` (nodes need no buffers; the rule holds
        for the same file wherever it is read).

    Returns
    -------
    list of Node
        In file order (``nodes[i]`` is the file's node ``i``; a parent may come
        after its child, unlike in :func:`save_scene`). ``translation``,
        ``rotation`` ``(w, x, y, z)`` and ``scale`` are float64 arrays (the
        defaults 0, identity, 1 when absent; a ``matrix`` is decomposed, its
        rotation taken as the nearest one). ``camera`` is the node's camera
        object, ``mesh`` its mesh index, ``skin`` its skin's joint nodes,
        ``extras`` its extras.

    Raises
    ------
    ValueError
        A malformed file, a child index out of range, a node with two parents,
        a cycle.

    Examples
    --------
    See :func:`save_scene`: ``load_nodes`` reads back its nodes.
    """
    doc = _Document(Path(path), allow_outside_paths)
    items = doc.array("nodes")
    out: list[Node] = []
    for i in range(len(items)):
        obj = doc.item("nodes", i, f"nodes[{i}]")
        where = f"nodes[{i}]"
        if "matrix" in obj:
            mat = doc.typed(obj, "matrix", "list", where)
            if len(mat) != 16 or not all(isinstance(x, (int, float)) for x in mat):
                raise doc.error(f"{where}.matrix must be 16 numbers")
            t, r, s = _decompose(mat, f"{doc.path}: {where}")
        else:
            t = _json_vector(doc, obj, "translation", 3, [0.0, 0.0, 0.0], where)
            r = from_xyzw(_json_vector(doc, obj, "rotation", 4, [0.0, 0.0, 0.0, 1.0], where))
            s = _json_vector(doc, obj, "scale", 3, [1.0, 1.0, 1.0], where)
        cam = doc.typed(obj, "camera", "int>=0", where)
        camera = dict(doc.item("cameras", cam, f"{where}.camera")) if cam is not None else None
        extras = obj.get("extras")
        name = doc.typed(obj, "name", "str", where)
        skin = doc.typed(obj, "skin", "int>=0", where)
        joints = None
        if skin is not None:
            skin_obj = doc.item("skins", skin, f"{where}.skin")
            joints = doc.typed(skin_obj, "joints", "list", f"skins[{skin}]", _REQUIRED)
            if not all(_is_int(n) and 0 <= n < len(items) for n in joints):
                raise doc.error(f"skins[{skin}].joints must be node indices below {len(items)}")
            joints = list(joints)
        out.append(
            Node(
                name,
                -1,
                t,
                r,
                s,
                camera=camera,
                extras=extras if isinstance(extras, dict) else None,
                mesh=doc.typed(obj, "mesh", "int>=0", where),
                skin=joints,
            )
        )
    for i in range(len(items)):
        for c in doc.typed(items[i], "children", "list", f"nodes[{i}]", []):
            if not _is_int(c) or not 0 <= c < len(items) or c == i:
                raise doc.error(f"nodes[{i}].children has {_short(c)}, not another node's index")
            if out[c].parent != -1:
                raise doc.error(f"nodes[{c}] is a child of nodes[{out[c].parent}] and nodes[{i}]")
            out[c].parent = i
    for i in range(len(out)):  # a cycle never reaches a root
        seen, j = 0, i
        while j != -1:
            j = out[j].parent
            seen += 1
            if seen > len(out):
                raise doc.error(f"the parents of nodes[{i}] form a cycle")
    return out


def _json_vector(doc: _Document, obj: dict, key: str, n: int, default: list, where: str):
    value = obj.get(key, default)
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
    ):
        raise doc.error(f"{where}.{key} must be {n} numbers, got {_short(value)}")
    return np.array(value, dtype=np.float64)


_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _bone(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An octahedral bone from the origin to `b`: 6 vertices (float64), 8 triangles."""
    length = float(np.linalg.norm(b))
    d = b / length
    u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    w = 0.1 * length
    ring = [0.15 * b + w * r for r in (u, v, -u, -v)]
    verts = np.array([np.zeros(3), b, *ring])
    tris = []
    for k in range(4):
        r0, r1 = 2 + k, 2 + (k + 1) % 4
        tris += [(1, r0, r1), (0, r1, r0)]  # counter-clockwise seen from outside
    return verts, np.array(tris)


def _bone_meshes(
    nodes: list[Node], translations: list[np.ndarray | None]
) -> tuple[dict[int, int], list[dict], list[dict], list[dict], bytes]:
    """Stick-figure meshes, a bone from each node towards each child: JSON parts and bytes."""
    blob = _Blob()
    meshes: list[dict] = []
    accessors: list[dict] = []
    views: list[dict] = []
    node_mesh: dict[int, int] = {}
    for i, node in enumerate(nodes):
        if node.camera is not None:
            continue
        parts = []
        for c, child in enumerate(nodes):
            t = translations[c]
            if child.parent == i and child.camera is None and t is not None and np.any(t != 0):
                parts.append(_bone(t))
        if not parts:
            continue
        verts = np.concatenate([p[0] for p in parts]).astype("<f4")
        tris = np.concatenate([p[1] + 6 * k for k, p in enumerate(parts)]).reshape(-1)
        tris = tris.astype("<u2" if verts.shape[0] < 65536 else "<u4")
        for data, target in ((verts, _ARRAY_BUFFER), (tris, _ELEMENT_ARRAY_BUFFER)):
            views.append(
                {
                    "buffer": 0,
                    "byteOffset": blob.add(data),
                    "byteLength": data.nbytes,
                    "target": target,
                }
            )
        accessors.append(
            {
                "bufferView": len(views) - 2,
                "componentType": _FLOAT,
                "count": verts.shape[0],
                "type": "VEC3",
                "min": verts.min(axis=0).tolist(),
                "max": verts.max(axis=0).tolist(),
            }
        )
        accessors.append(
            {
                "bufferView": len(views) - 1,
                "componentType": _USHORT if tris.dtype == np.dtype("<u2") else _UINT,
                "count": tris.shape[0],
                "type": "SCALAR",
            }
        )
        prim = {
            "attributes": {"POSITION": len(accessors) - 2},
            "indices": len(accessors) - 1,
            "material": 0,
            "mode": 4,
        }
        mesh = {"primitives": [prim]}
        if node.name is not None:
            mesh = {"name": f"{node.name} bones", **mesh}
        node_mesh[i] = len(meshes)
        meshes.append(mesh)
    return node_mesh, meshes, accessors, views, blob.bytes()


def _vector(x: Any, n: int, where: str) -> np.ndarray | None:
    if x is None:
        return None
    arr = _real_array(x, where).astype(np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where} must be {n} finite numbers, got shape {arr.shape}.")
    return arr


def save_scene(
    path: str | os.PathLike,
    nodes: Sequence[Node],
    animations: Sequence[Animation] = (),
    *,
    bones: bool = True,
    quantize: Literal["int16", "int8"] | None = None,
) -> Path:
    """Write a new glTF 2.0 file: a node hierarchy and its animations.

    For a skeleton (a BVH motion, say) whose joints should be viewable in any
    glTF viewer: each node gets its rest transform, the scene's roots are the
    nodes with ``parent == -1``, and with ``bones=True`` every node with
    children carries a small mesh (one octahedral bone towards each child, in
    the node's own frame, so it moves with the animation: a stick figure).
    Channels refer to nodes by their index in `nodes`. A ``.glb`` path writes
    a binary file (one BIN chunk), any other a ``.gltf`` with its data in
    base64 ``data:`` URIs (a single file). The file is written to a temporary
    name and then moved into place.

    Parameters
    ----------
    path : str or path-like
    nodes : sequence of Node
        Parents precede their children (``nodes[j].parent < j``).
    animations : sequence of Animation
        As for :func:`save_animations` (each with at least one channel).
    bones : bool, default True
        Add the stick-figure meshes (a shared material, no normals: viewers
        shade them flat).
    quantize : {"int16", "int8"} or None
        As for :func:`save_animations`.

    Returns
    -------
    pathlib.Path
        `path`.

    Raises
    ------
    ValueError
        A parent out of range, a misshapen transform, an invalid channel.
    ImportError
        pygltflib (the ``[gltf]`` extra) is not installed.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Animation, Channel, Node, load_animations, load_nodes
    >>> from quatbatch.io.gltf import save_scene
    >>> arm = [Node("shoulder"), Node("elbow", 0, translation=[0.3, 0.0, 0.0]),
    ...        Node("hand", 1, translation=[0.25, 0.0, 0.0])]
    >>> bend = Channel(1, "elbow", "rotation", "LINEAR", np.array([0.0, 1.0]),
    ...                qb.from_axis_angle([0.0, 0.0, 1.0], [0.0, np.pi / 2]))
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "arm.glb"
    >>> out = save_scene(path, arm, [Animation("bend", [bend])])
    >>> [anim] = load_animations(out)
    >>> anim.channels[0].node_name, anim.channels[0].sample(0.5).round(4)
    ('elbow', array([0.9239, 0.    , 0.    , 0.3827], dtype=float32))
    >>> [(n.name, n.parent, n.mesh) for n in load_nodes(out)]   # bone meshes on the parents
    [('shoulder', -1, 0), ('elbow', 0, 1), ('hand', 1, None)]
    """
    pg = _pygltflib()
    check_quantize(quantize)
    if isinstance(nodes, (str, bytes)) or not hasattr(nodes, "__iter__"):
        raise TypeError("`nodes` must be a sequence of Node.")
    nodes = list(nodes)
    out_nodes: list[dict] = []
    cameras: list[dict] = []
    translations: list[np.ndarray | None] = []
    for j, node in enumerate(nodes):
        if not isinstance(node, Node):
            raise TypeError(f"`nodes[{j}]` must be a Node, got {type(node).__name__}.")
        if not _is_int(node.parent) or not -1 <= node.parent < j:
            raise ValueError(
                f"`nodes[{j}].parent` must be in [-1, {j - 1}] (parents first), "
                f"got {node.parent!r}."
            )
        obj: dict[str, Any] = {}
        if node.name is not None:
            obj["name"] = str(node.name)
        t = _vector(node.translation, 3, f"`nodes[{j}].translation`")
        r = _vector(node.rotation, 4, f"`nodes[{j}].rotation`")
        s = _vector(node.scale, 3, f"`nodes[{j}].scale`")
        translations.append(t)
        if r is not None:
            r = r / np.linalg.norm(r)
            obj["rotation"] = to_xyzw(r).tolist()
        if s is not None:
            obj["scale"] = s.tolist()
        if t is not None:
            obj["translation"] = t.tolist()
        if node.camera is not None:
            if not isinstance(node.camera, dict):
                raise TypeError(f"`nodes[{j}].camera` must be a dict (a glTF camera object).")
            obj["camera"] = len(cameras)
            cameras.append(dict(node.camera))
        if node.extras is not None:
            obj["extras"] = node.extras
        out_nodes.append(obj)
    for j, node in enumerate(nodes):
        if node.parent >= 0:
            out_nodes[node.parent].setdefault("children", []).append(j)
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "quatbatch"},
        "scene": 0,
        "scenes": [{"nodes": [j for j, n in enumerate(nodes) if n.parent < 0]}],
        "nodes": out_nodes,
    }
    if cameras:
        doc["cameras"] = cameras
    data = b""
    if bones:
        node_mesh, meshes, accessors, views, data = _bone_meshes(nodes, translations)
        if meshes:
            for j, m in node_mesh.items():
                out_nodes[j]["mesh"] = m
            doc["materials"] = [
                {
                    "name": "bone",
                    "doubleSided": True,
                    "pbrMetallicRoughness": {
                        "baseColorFactor": [0.85, 0.8, 0.7, 1.0],
                        "metallicFactor": 0.0,
                        "roughnessFactor": 0.7,
                    },
                }
            ]
            doc["meshes"], doc["accessors"], doc["bufferViews"] = meshes, accessors, views
    target = Path(path)
    is_glb = target.suffix.lower() == ".glb"
    has_keys = any(anim.channels for anim in animations if isinstance(anim, Animation))
    if data:
        buffer: dict[str, Any] = {"byteLength": len(data)}
        if not is_glb:
            buffer["uri"] = pg.DATA_URI_HEADER + base64.b64encode(data).decode("ascii")
        doc["buffers"] = [buffer]
    elif is_glb and has_keys:
        doc["buffers"] = [{"byteLength": 0}]  # becomes the BIN chunk the keys go to
    bin_chunk = data if (data or has_keys) else None
    _write_document(_Document.new(doc, target, bin_chunk), target, animations, quantize, pg)
    return target
