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
import tempfile
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import tracks as _tracks
from ..convert import from_xyzw, to_xyzw

__all__ = ["Animation", "Channel", "load_animations", "save_animations"]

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
_QUANTIZE = {"int16": (_SHORT, 32767.0), "int8": (_BYTE, 127.0)}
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

    def __init__(self, path: Path):
        self.path = path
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
            file = _resolve_uri(uri, self.path)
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
        out = raw.astype(np.float64) / scale
        if signed:
            np.maximum(out, -1.0, out=out)
        return acc, out.astype(np.float32)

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


def _resolve_uri(uri: str, gltf_path: Path) -> Path | None:
    """The file a relative URI names, or None for a URI with a scheme or an absolute path."""
    parts = urllib.parse.urlsplit(uri)
    if parts.scheme or parts.netloc or uri.startswith("/"):
        return None
    return gltf_path.parent / urllib.parse.unquote(parts.path)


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


def load_animations(path: str | os.PathLike) -> list[Animation]:
    """Read every animation of a glTF 2.0 file.

    Parameters
    ----------
    path : str or path-like
        A ``.gltf`` (buffers in ``.bin`` files beside it or in base64 ``data:``
        URIs) or a ``.glb`` (recognized by its magic bytes).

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
    doc = _Document(Path(path))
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


def _quantize(x: np.ndarray, scale: float, dtype: str, where: str) -> np.ndarray:
    if not np.all(np.abs(x) <= 1.0):
        raise ValueError(
            f"{where}: rotation values must lie in [-1, 1] to be quantized "
            "(cubic-spline tangents often do not); save them as float."
        )
    return np.round(x.astype(np.float64) * scale).astype(dtype)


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
        ctype, scale = _QUANTIZE[quantize]
        out = _quantize(out, scale, "<i2" if ctype == _SHORT else "i1", where)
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
) -> None:
    """Write `dst` as a copy of `src` whose animations are `animations`.

    Every property of `src` other than ``animations`` keeps its value; the new
    key data is appended: for a ``.glb``, as one new bufferView at the end of
    its BIN chunk (``buffers[0].byteLength`` grows); for a ``.gltf`` (or a
    ``.glb`` without a BIN chunk), as one new buffer stored as a base64
    ``data:`` URI, so that `dst` is a single file written in one step and
    `src`'s ``.bin`` files are never touched. The accessors of the old
    animations stay in the file, unreferenced. Input (time) accessors get the
    ``min``/``max`` the spec requires. If `dst` is in another folder than
    `src`, the buffer and image files that `src` names by relative URI are
    copied beside `dst` (an existing different file there is an error).
    `dst` is written to a temporary name, then moved into place.

    Parameters
    ----------
    src, dst : str or path-like
        The file to copy and the file to write (same container: ``.glb`` iff
        `src` is a GLB); `dst` must not be `src`.
    animations : sequence of Animation
        Each needs at least one channel; channel nodes must exist in `src`.
    quantize : {"int16", "int8"} or None
        Store rotations as normalized integers (``c = round(f * 32767)`` or
        ``round(f * 127)``; all components, tangents included, must lie in
        [-1, 1]). Other paths stay float. The core glTF 2.0 spec allows these
        types for rotation outputs, so no extension is declared
        (``KHR_mesh_quantization`` concerns mesh attributes only).

    Raises
    ------
    ValueError
        For a malformed `src`, an invalid channel, a bad `quantize`, or `dst`
        equal to `src`.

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
    >>> save_animations(src, folder / "spin.gltf", [Animation("spin", [spin])])
    >>> [anim] = load_animations(folder / "spin.gltf")
    >>> anim.name, anim.channels[0].node_name, anim.channels[0].values.dtype
    ('spin', 'box', dtype('float32'))
    >>> np.round(anim.channels[0].values, 4)
    array([[1.    , 0.    , 0.    , 0.    ],
           [0.7071, 0.    , 0.    , 0.7071]], dtype=float32)
    """
    pg = _pygltflib()
    if quantize is not None and quantize not in _QUANTIZE:
        raise ValueError(f"`quantize` must be None, 'int16' or 'int8', got {quantize!r}.")
    src_path, dst_path = Path(src), Path(dst)
    doc = _Document(src_path)
    if dst_path.resolve() == src_path.resolve():
        raise ValueError(f"`dst` must differ from `src` ({src_path}): src is never modified.")
    if (dst_path.suffix.lower() == ".glb") != doc.is_glb:
        kind = "a GLB" if doc.is_glb else "a .gltf (JSON)"
        raise ValueError(f"`dst` ({dst_path}) must be {kind} file like `src` ({src_path}).")
    new = dict(doc.json)
    accessors = list(doc.array("accessors"))
    views = list(doc.array("bufferViews"))
    buffers = list(doc.array("buffers"))
    nodes = doc.array("nodes")
    blob = _Blob()
    view = len(views)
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
                    f"{where}: node {ch.node!r} is not in {src_path} ({len(nodes)} nodes)."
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
    bin_chunk = doc.bin_chunk
    if blob.size:
        data = blob.bytes()
        glb_bin = (
            doc.is_glb
            and bin_chunk is not None
            and buffers
            and isinstance(buffers[0], dict)
            and "uri" not in buffers[0]
        )
        if glb_bin:
            start = len(bin_chunk) + (-len(bin_chunk) % 4)
            bin_chunk = bin_chunk + b"\0" * (start - len(bin_chunk)) + data
            buffers[0] = {**buffers[0], "byteLength": len(bin_chunk)}
            target_buffer = 0
        else:
            start = 0
            uri = pg.DATA_URI_HEADER + base64.b64encode(data).decode("ascii")
            buffers.append(_as_dict(pg.Buffer(byteLength=len(data), uri=uri)))
            target_buffer = len(buffers) - 1
        views.append(
            _as_dict(pg.BufferView(buffer=target_buffer, byteOffset=start, byteLength=len(data)))
        )
        new["accessors"], new["bufferViews"], new["buffers"] = accessors, views, buffers
    _copy_resources(doc, dst_path)
    if doc.is_glb:
        payload = _glb_bytes(new, bin_chunk, doc.extra_chunks)
    else:
        payload = json.dumps(new, indent=2, ensure_ascii=False).encode("utf-8")
    _atomic_write(dst_path, payload)


def _glb_bytes(doc: dict, bin_chunk: bytes | None, extra: list[tuple[int, bytes]]) -> bytes:
    text = json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    chunks = [(_CHUNK_JSON, text + b" " * (-len(text) % 4))]
    if bin_chunk is not None:
        chunks.append((_CHUNK_BIN, bin_chunk + b"\0" * (-len(bin_chunk) % 4)))
    chunks += [(k, c + b"\0" * (-len(c) % 4)) for k, c in extra]
    body = b"".join(struct.pack("<II", len(c), k) + c for k, c in chunks)
    return struct.pack("<4sII", _GLB_MAGIC, 2, 12 + len(body)) + body


def _copy_resources(doc: _Document, dst: Path) -> None:
    """Copy the files `doc` names by relative URI next to `dst`, when `dst` is elsewhere."""
    src_dir, dst_dir = doc.path.parent.resolve(), dst.parent.resolve()
    if src_dir == dst_dir:
        return
    for key in ("buffers", "images"):
        for i, obj in enumerate(doc.array(key)):
            uri = obj.get("uri") if isinstance(obj, dict) else None
            if not isinstance(uri, str) or uri.startswith("data:"):
                continue
            source = _resolve_uri(uri, doc.path)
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
            if target.exists():
                if target.read_bytes() != content:
                    raise ValueError(
                        f"{target} exists and differs from {source} ({key}[{i}]); "
                        "refusing to overwrite it."
                    )
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            _atomic_write(target, content)


def _atomic_write(path: Path, payload: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
