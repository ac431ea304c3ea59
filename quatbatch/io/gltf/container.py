"""The glTF container: JSON and GLB chunks, buffers, and accessors decoded with NumPy.

:class:`Document` parses a ``.gltf`` or ``.glb`` file strictly (a malformed file
is a ``ValueError`` that names the file and the problem), loads buffers lazily
(GLB BIN chunk, ``data:`` URIs, relative files inside the file's folder), and
decodes accessors (float, normalized integer, sparse, strided) to float32.
:func:`glb_bytes` packs JSON and a BIN chunk back into a GLB.
"""

from __future__ import annotations

import base64
import binascii
import errno
import json
import os
import struct
import urllib.parse
from pathlib import Path
from typing import Any, Literal, TypeGuard, overload

import numpy as np

from ...storage import decode_normalized
from .._atomic import ShortFile, read_regular
from .compression import (
    codec_available,
    decode_view,
    is_fallback,
    meshopt_extension,
    unsupported_required,
)

BYTE, UBYTE, SHORT, USHORT, UINT, FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
_COMPONENT_DTYPES: dict[int, np.dtype[np.number]] = {
    BYTE: np.dtype("i1"),
    UBYTE: np.dtype("u1"),
    SHORT: np.dtype("<i2"),
    USHORT: np.dtype("<u2"),
    UINT: np.dtype("<u4"),
    FLOAT: np.dtype("<f4"),
}
#: Normalized integers: divisor and whether the spec clamps at -1 (signed types).
_NORMALIZED = {
    BYTE: (127.0, True),
    UBYTE: (255.0, False),
    SHORT: (32767.0, True),
    USHORT: (65535.0, False),
}
TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
OUTPUT_TYPE = {"rotation": "VEC4", "translation": "VEC3", "scale": "VEC3", "weights": "SCALAR"}
_OUTPUT_COMPONENTS = {
    "rotation": (FLOAT, BYTE, UBYTE, SHORT, USHORT),
    "weights": (FLOAT, BYTE, UBYTE, SHORT, USHORT),
    "translation": (FLOAT,),
    "scale": (FLOAT,),
}
GLB_MAGIC, CHUNK_JSON, CHUNK_BIN = b"glTF", 0x4E4F534A, 0x004E4942
#: A bufferView-less accessor is all zeros (plus sparse values): refuse absurd sizes.
_MAX_ZERO_FILL_BYTES = 1 << 30
#: A new buffer as a data URI starts with this (what pygltflib writes too).
DATA_URI_HEADER = "data:application/octet-stream;base64,"


class Document:
    """A parsed glTF file: the JSON dict, the GLB chunks, lazily loaded buffers."""

    def __init__(self, path: Path, allow_outside_paths: bool = False):
        self.path = path
        self.allow_outside_paths = bool(allow_outside_paths)
        try:
            data = path.read_bytes()
        except MemoryError:
            raise self.error(f"too large to load ({_size(path)})") from None
        self.is_glb = data[:4] == GLB_MAGIC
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
        self._decoded: dict[int, memoryview] = {}
        refused = unsupported_required(doc)
        if refused is not None:
            raise self.error(f"it requires the glTF extension {refused}, which quatbatch "
                             "cannot decode")  # fmt: skip

    @classmethod
    def new(cls, doc: dict[str, Any], path: Path, bin_chunk: bytes | None) -> Document:
        """An in-memory document (for writing a new file): a GLB iff `path` ends in .glb."""
        self = cls.__new__(cls)
        self.path = path
        self.allow_outside_paths = False
        self.is_glb = path.suffix.lower() == ".glb"
        self.bin_chunk = bin_chunk if self.is_glb else None
        self.extra_chunks = []
        self.json = doc
        self._buffers = {}
        self._decoded = {}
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
        if not chunks or chunks[0][0] != CHUNK_JSON:
            raise self.error("the first GLB chunk must be JSON")
        if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN:
            self.bin_chunk = chunks[1][1]
            rest = chunks[2:]
        else:
            rest = chunks[1:]
        self.extra_chunks = [(k, c) for k, c in rest]
        if any(k in (CHUNK_JSON, CHUNK_BIN) for k, _ in rest):
            raise self.error("a GLB has one JSON chunk, then at most one BIN chunk")
        return chunks[0][1]

    # -- strict typed access to the JSON

    def array(self, key: str) -> list[Any]:
        value = self.json.get(key, [])
        if not isinstance(value, list):
            raise self.error(f"`{key}` must be an array")
        return value

    def item(self, key: str, index: Any, where: str) -> dict[str, Any]:
        items = self.array(key)
        if not is_int(index) or not 0 <= index < len(items):
            raise self.error(f"{where} refers to {key}[{index!r}], but the file has {len(items)}")
        obj = items[index]
        if not isinstance(obj, dict):
            raise self.error(f"{key}[{index}] must be an object")
        return obj

    def typed(
        self, obj: dict[str, Any], key: str, kind: str, where: str, default: Any = None
    ) -> Any:
        """``obj[key]`` checked to be of `kind` ("int>=0", "int>=1", "str", "bool", ...)."""
        if key not in obj:
            if default is REQUIRED:
                raise self.error(f"{where} has no `{key}`")
            return default
        value = obj[key]
        ok = {
            "int>=0": is_int(value) and value >= 0,
            "int>=1": is_int(value) and value >= 1,
            "str": isinstance(value, str),
            "bool": isinstance(value, bool),
            "dict": isinstance(value, dict),
            "list": isinstance(value, list),
        }[kind]
        if not ok:
            raise self.error(f"{where}.{key} must be {_KIND_WORDS[kind]}, got {short(value)}")
        return value

    # -- binary data

    def resolve_uri(self, uri: str, where: str) -> Path | None:
        """The file a relative URI names (None for a scheme or an absolute path).

        A URI that leads outside the folder of the file (``../x.bin``, or a
        link out of it) is refused unless the document allows outside paths: a
        batch tool run on other people's files must not read elsewhere. So is
        one that no file can have: not percent-encoded UTF-8 (``%ff``), or
        with a NUL byte (``%00``).
        """
        parts = urllib.parse.urlsplit(uri)
        if parts.scheme or parts.netloc or uri.startswith("/"):
            return None
        try:
            name = urllib.parse.unquote(parts.path, errors="strict")
        except UnicodeDecodeError:
            raise self.error(
                f"{where}: uri {short(uri)} is not percent-encoded UTF-8 (glTF URIs are)"
            ) from None
        if "\0" in name:
            raise self.error(f"{where}: uri {short(uri)} holds a NUL byte (%00)")
        file = self.path.parent / name
        if not self.allow_outside_paths:
            folder = self.path.parent.resolve()
            try:
                inside = _resolved(file).is_relative_to(folder)
            except (OSError, RuntimeError) as exc:  # a symbolic link loop (RuntimeError < 3.13)
                raise self.error(f"{where}: cannot resolve uri {short(uri)} ({exc})") from None
            if not inside:
                raise self.error(
                    f"{where}: uri {short(uri)} leads outside the file's folder; refused "
                    "(allow_outside_paths=True or --allow-outside-paths for trusted files)"
                )
        return file

    @overload
    def file_bytes(
        self,
        file: Path,
        length: int | None,
        what: str,
        where: str,
        missing_ok: Literal[False] = False,
    ) -> bytes: ...
    @overload
    def file_bytes(
        self, file: Path, length: int | None, what: str, where: str, missing_ok: bool
    ) -> bytes | None: ...
    def file_bytes(
        self, file: Path, length: int | None, what: str, where: str, missing_ok: bool = False
    ) -> bytes | None:
        """The first `length` bytes (all when None) of the regular file `file` that `where` names.

        Only a regular file is read: a FIFO, a device or a folder is refused
        before it is opened and again by the opened descriptor's own type (the
        name may change in between), so no read can block. Exactly `length`
        bytes are read, however long the file; a shorter file is refused
        before anything is allocated. Any problem (a missing file too, unless
        `missing_ok`, which gives None) is a one-line ValueError naming
        `where` and the file.
        """
        try:
            try:
                return read_regular(file, length)
            except FileNotFoundError:
                if missing_ok:
                    return None
                raise
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
        except ShortFile as exc:
            why = f"byteLength is {length} but its data has {exc.size} bytes"
            raise self.error(f"{where}: {why} (file {_shown(file)})") from None
        except ValueError as exc:  # not a regular file
            why = str(exc)
        except MemoryError:
            why = f"too large to load: {_size(file) if length is None else f'{length:,} bytes'}"
        raise self.error(f"{where}: cannot read {what} file {_shown(file)} ({why})")

    def buffer(self, index: int, where: str) -> memoryview:
        if index in self._buffers:
            return self._buffers[index]
        buf = self.item("buffers", index, where)
        here = f"buffers[{index}]"
        length = self.typed(buf, "byteLength", "int>=0", here, REQUIRED)
        uri = self.typed(buf, "uri", "str", here)
        if uri is None:
            if is_fallback(buf):
                raise self.error(
                    f"{where} reads {here}, a meshopt fallback buffer that holds no data "
                    "(only a compressed bufferView may refer to it)"
                )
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
            except MemoryError:
                raise self.error(f"{here}: data URI too large to decode ({len(payload):,} "
                                 "characters)") from None  # fmt: skip
        else:
            file = self.resolve_uri(uri, here)
            if file is None:
                raise self.error(
                    f"{here}: cannot read buffer URI {short(uri)} (not a relative path)"
                )
            data = self.file_bytes(file, length, "buffer", here)
        if len(data) < length:
            raise self.error(f"{here}: byteLength is {length} but its data has {len(data)} bytes")
        view = memoryview(data)[:length]
        self._buffers[index] = view
        return view

    def accessor(
        self, index: Any, where: str, kind: str, path: str = ""
    ) -> tuple[dict[str, Any], np.ndarray]:
        """Decode accessor `index` to float32 of shape (count, width), checked for its role.

        `kind` is "input" (SCALAR float times) or "output" of channel `path`.
        """
        acc = self.item("accessors", index, where)
        here = f"accessors[{index}] ({where})"
        ctype = self.typed(acc, "componentType", "int>=0", here, REQUIRED)
        atype = self.typed(acc, "type", "str", here, REQUIRED)
        count = self.typed(acc, "count", "int>=1", here, REQUIRED)
        normalized = self.typed(acc, "normalized", "bool", here, False)
        offset = self.typed(acc, "byteOffset", "int>=0", here, 0)
        want_type = "SCALAR" if kind == "input" else OUTPUT_TYPE[path]
        allowed = (FLOAT,) if kind == "input" else _OUTPUT_COMPONENTS[path]
        role = "a sampler input" if kind == "input" else f"a {path} output"
        if atype != want_type:
            raise self.error(f"{here} has type {short(atype)}; {role} must be {want_type}")
        if ctype not in allowed:
            raise self.error(
                f"{here} has componentType {ctype}; {role} must be one of {list(allowed)}"
            )
        if (ctype == FLOAT) == normalized:
            raise self.error(
                f"{here}: componentType {ctype} must "
                f"{'not ' if ctype == FLOAT else ''}be normalized"
            )
        dtype = _COMPONENT_DTYPES[ctype]
        width = TYPE_WIDTHS[atype]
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
        if ctype == FLOAT:
            return acc, raw.astype(np.float32, copy=False)
        scale, signed = _NORMALIZED[ctype]
        return acc, decode_normalized(raw, scale, signed=signed)

    def _view(self, view_index: int, where: str) -> tuple[memoryview, int | None]:
        bv = self.item("bufferViews", view_index, where)
        here = f"bufferViews[{view_index}]"
        buf_index = self.typed(bv, "buffer", "int>=0", here, REQUIRED)
        offset = self.typed(bv, "byteOffset", "int>=0", here, 0)
        length = self.typed(bv, "byteLength", "int>=1", here, REQUIRED)
        stride = self.typed(bv, "byteStride", "int>=1", here)
        if stride is not None and not 4 <= stride <= 252:
            raise self.error(f"{here}.byteStride must be in [4, 252], got {stride}")
        compressed = meshopt_extension(bv)
        # (a fallback that holds real data may be read as it is where the codec is absent)
        if compressed is not None and (is_fallback(self.item("buffers", buf_index, here))
                                       or codec_available()):  # fmt: skip
            return self._decoded_view(view_index, length, *compressed), stride
        buf = self.buffer(buf_index, here)
        if offset + length > len(buf):
            raise self.error(
                f"{here} (bytes {offset}..{offset + length}) runs past the end of "
                f"buffers[{buf_index}] ({len(buf)} bytes)"
            )
        return buf[offset : offset + length], stride

    def _decoded_view(self, view_index: int, length: int, name: str, ext: Any) -> memoryview:
        """The bytes of a meshopt-compressed bufferView, decoded once."""
        if view_index not in self._decoded:
            here = f"bufferViews[{view_index}]"

            def stream(buffer: int, offset: int, size: int) -> memoryview:
                data = self.buffer(buffer, f"{here}.extensions.{name}")
                if offset + size > len(data):
                    raise self.error(
                        f"{here}.extensions.{name} (bytes {offset}..{offset + size}) runs past "
                        f"the end of buffers[{buffer}] ({len(data)} bytes)"
                    )
                return data[offset : offset + size]

            def error(msg: str) -> ValueError:
                return self.error(f"{here}.extensions.{msg}")

            self._decoded[view_index] = memoryview(decode_view(name, ext, length, stream, error))
        return self._decoded[view_index]

    def _strided(
        self,
        view_index: int,
        offset: int,
        count: int,
        width: int,
        dtype: np.dtype[np.number],
        where: str,
        packed: bool = False,
    ) -> np.ndarray:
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

    def _apply_sparse(self, raw: np.ndarray, sparse: dict[str, Any], where: str) -> None:
        here = f"{where}.sparse"
        n = self.typed(sparse, "count", "int>=1", here, REQUIRED)
        if n > raw.shape[0]:
            raise self.error(f"{here}.count {n} exceeds the accessor count {raw.shape[0]}")
        idx = self.typed(sparse, "indices", "dict", here, REQUIRED)
        val = self.typed(sparse, "values", "dict", here, REQUIRED)
        ictype = self.typed(idx, "componentType", "int>=0", f"{here}.indices", REQUIRED)
        if ictype not in (UBYTE, USHORT, UINT):
            raise self.error(
                f"{here}.indices.componentType must be 5121, 5123 or 5125, got {ictype}"
            )
        indices = self._strided(
            self.typed(idx, "bufferView", "int>=0", f"{here}.indices", REQUIRED),
            self.typed(idx, "byteOffset", "int>=0", f"{here}.indices", 0),
            n,
            1,
            _COMPONENT_DTYPES[ictype],
            f"{here}.indices",
            packed=True,
        )[:, 0].astype(np.int64)
        values = self._strided(
            self.typed(val, "bufferView", "int>=0", f"{here}.values", REQUIRED),
            self.typed(val, "byteOffset", "int>=0", f"{here}.values", 0),
            n,
            raw.shape[1],
            raw.dtype,
            f"{here}.values",
            packed=True,
        )
        if np.max(indices) >= raw.shape[0] or np.any(np.diff(indices) <= 0):
            raise self.error(f"{here}.indices must be strictly increasing and below {raw.shape[0]}")
        raw[indices] = values


REQUIRED = object()
_KIND_WORDS = {
    "int>=0": "an integer >= 0",
    "int>=1": "an integer >= 1",
    "str": "a string",
    "bool": "a boolean",
    "dict": "an object",
    "list": "an array",
}


def _resolved(file: Path) -> Path:
    """`file` with every symbolic link followed; a link loop raises (OSError or RuntimeError).

    Python 3.13's non-strict ``Path.resolve`` returns a looping path as it is
    instead of raising, so the strict form is tried first; on any other error
    (a missing file, a name too long) the non-strict form resolves as far as it
    goes, and the file's read refuses it, by name, later.
    """
    try:
        return file.resolve(strict=True)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise
        return file.resolve()


def _size(path: Path) -> str:
    try:
        return f"{os.stat(path).st_size:,} bytes"
    except (OSError, ValueError):
        return "size unknown"


def _shown(path: Path) -> str:
    """A path for a one-line message: a very long one shortened in the middle."""
    text = str(path)
    return text if len(text) <= 160 else f"{text[:100]}...{text[-50:]}"


def is_int(x: Any) -> TypeGuard[int]:
    return isinstance(x, int) and not isinstance(x, bool)


def short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def glb_bytes(
    doc: dict[str, Any], bin_chunk: bytes | None, extra: list[tuple[int, bytes]]
) -> bytes:
    text = json.dumps(doc, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    chunks = [(CHUNK_JSON, text + b" " * (-len(text) % 4))]
    if bin_chunk is not None:
        chunks.append((CHUNK_BIN, bin_chunk + b"\0" * (-len(bin_chunk) % 4)))
    chunks += [(k, c + b"\0" * (-len(c) % 4)) for k, c in extra]
    body = b"".join(struct.pack("<II", len(c), k) + c for k, c in chunks)
    return struct.pack("<4sII", GLB_MAGIC, 2, 12 + len(body)) + body
