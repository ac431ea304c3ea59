"""EXT_meshopt_compression and KHR_meshopt_compression: bufferViews decoded and encoded.

The codec is meshoptimizer's, through the ``meshopt`` package from PyPI (the
``[meshopt]`` extra), imported on first use. A compressed bufferView holds the
extension's ``buffer``/``byteOffset``/``byteLength`` (the encoded stream),
``byteStride``, ``count``, ``mode`` (ATTRIBUTES, TRIANGLES, INDICES) and an
optional ``filter``; the bufferView's own ``buffer`` is usually a *fallback*
buffer with no data (``"extensions": {NAME: {"fallback": true}}``, no ``uri``).
The two extensions differ in the codec versions they allow: EXT's vertex codec
is version 0, KHR's also version 1 (smaller), and KHR adds the COLOR filter.

A malformed stream or extension object is a one-line ``ValueError`` naming the
bufferView (raised by :class:`~.container.Document`, whose ``error`` the
functions here receive), never a crash of the codec.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

EXT, KHR = "EXT_meshopt_compression", "KHR_meshopt_compression"
MESHOPT_EXTENSIONS = (EXT, KHR)
#: ``compression=`` of the writers: the extension each writes and its vertex codec version.
COMPRESSIONS = {"meshopt": (EXT, 0), "meshopt-khr": (KHR, 1)}
_MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
_FILTERS = {EXT: ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL"),
            KHR: ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR")}  # fmt: skip
#: Extensions a file may require: the two decoded here, and those confined to meshes,
#: materials and textures, which quatbatch neither decodes nor rewrites (a copy keeps
#: their objects and bytes as they are), so requiring them changes nothing it reads.
SUPPORTED_REQUIRED = frozenset(
    {
        *MESHOPT_EXTENSIONS,
        "KHR_mesh_quantization",  # mesh attributes' component types only
        "KHR_texture_transform",
        "KHR_texture_basisu",
        "EXT_texture_webp",
        "KHR_materials_unlit",
        "KHR_materials_emissive_strength",
        "KHR_materials_transmission",
        "KHR_materials_volume",
        "KHR_materials_ior",
        "KHR_materials_specular",
        "KHR_materials_clearcoat",
        "KHR_materials_sheen",
        "KHR_draco_mesh_compression",  # mesh primitives only
    }
)
#: A decoded bufferView larger than this is refused rather than allocated.
_MAX_DECODED_BYTES = 1 << 30


def load_meshopt() -> ModuleType:
    """The ``meshopt`` module, or a one-line ImportError naming the extra."""
    try:
        import meshopt
    except ImportError:
        raise ImportError(
            "EXT_meshopt_compression / KHR_meshopt_compression need the meshopt package: "
            "pip install 'quatbatch[meshopt]'."
        ) from None
    module: ModuleType = meshopt
    return module


def codec_available() -> bool:
    """Whether the ``meshopt`` package can be imported."""
    try:
        return importlib.util.find_spec("meshopt") is not None
    except ValueError:  # a module entry of None: imports of it are blocked
        return False


def unsupported_required(doc: dict[str, Any]) -> str | None:
    """The first extension of ``extensionsRequired`` that quatbatch cannot honour, or None.

    Examples
    --------
    >>> unsupported_required({"extensionsRequired": ["EXT_meshopt_compression", "X_new"]})
    'X_new'
    >>> unsupported_required({"extensionsRequired": ["KHR_mesh_quantization"]}) is None
    True
    """
    required = doc.get("extensionsRequired", [])
    if not isinstance(required, list):
        return "extensionsRequired (not an array)"
    for name in required:
        if name not in SUPPORTED_REQUIRED:
            return name if isinstance(name, str) else repr(name)
    return None


def meshopt_extension(view: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """(extension name, its object) of a compressed bufferView, None for a plain one."""
    extensions = view.get("extensions")
    if not isinstance(extensions, dict):
        return None
    for name in MESHOPT_EXTENSIONS:
        if name in extensions:
            return name, extensions[name]
    return None


def is_fallback(buffer: Any) -> bool:
    """Whether a buffer object is a meshopt fallback buffer (its data lives compressed)."""
    if not isinstance(buffer, dict):
        return False
    extensions = buffer.get("extensions")
    return isinstance(extensions, dict) and any(
        isinstance(extensions.get(n), dict) and extensions[n].get("fallback") is True
        for n in MESHOPT_EXTENSIONS
    )


def decode_view(
    name: str,
    ext: Any,
    view_length: int,
    stream: Callable[[int, int, int], memoryview],
    error: Callable[[str], ValueError],
) -> bytes:
    """The decoded bytes of a compressed bufferView of `view_length` bytes.

    `stream(buffer, offset, length)` gives the encoded bytes (checked against
    their buffer by the caller); `error(message)` makes the caller's
    ValueError, whose message names the bufferView.
    """
    if not isinstance(ext, dict):
        raise error(f"{name} must be an object")
    fields = {}
    for key, low in (("buffer", 0), ("byteOffset", 0), ("byteLength", 1), ("byteStride", 1),
                     ("count", 1)):  # fmt: skip
        value = ext.get(key, 0 if key == "byteOffset" else None)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
            raise error(f"{name}.{key} must be an integer >= {low}, got {value!r}")
        fields[key] = value
    mode = ext.get("mode")
    filt = ext.get("filter", "NONE")
    if mode not in _MODES:
        raise error(f"{name}.mode must be one of {list(_MODES)}, got {mode!r}")
    if filt not in _FILTERS[name]:
        raise error(f"{name}.filter must be one of {list(_FILTERS[name])}, got {filt!r}")
    count, stride = fields["count"], fields["byteStride"]
    if count * stride != view_length:
        raise error(
            f"{name}: count {count} x byteStride {stride} is {count * stride} bytes, "
            f"the bufferView's byteLength is {view_length}"
        )
    if view_length > _MAX_DECODED_BYTES:
        raise error(f"{name}: {view_length:,} decoded bytes is implausibly large")
    if mode == "ATTRIBUTES" and stride % 4:
        raise error(f"{name}: ATTRIBUTES need a byteStride in fours, got {stride}")
    if mode != "ATTRIBUTES" and (stride not in (2, 4) or filt != "NONE"):
        raise error(f"{name}: {mode} needs byteStride 2 or 4 and no filter")
    data = stream(fields["buffer"], fields["byteOffset"], fields["byteLength"])
    if name == EXT and mode == "ATTRIBUTES" and len(data) and data[0] != 0xA0:
        raise error(f"{name}: the stream is not vertex codec version 0 (EXT allows no other)")
    codec = load_meshopt()
    try:
        out = codec.decode_gltf_buffer(
            bytes(data), count, stride, mode, None if filt == "NONE" else filt
        )
    except ValueError as exc:  # the codec's own checks and its "Malformed buffer data"
        raise error(f"{name}: cannot decode the {mode} stream ({exc})") from None
    return np.ascontiguousarray(out).tobytes()


def encode_rows(rows: np.ndarray, version: int) -> bytes:
    """`rows` (count, stride bytes, a multiple of 4) as an ATTRIBUTES stream of codec `version`."""
    codec = load_meshopt()
    stream: bytes = codec.encode_vertex_buffer_level(np.ascontiguousarray(rows), 2, version)
    return stream


#: The meshopt filters a channel's storage may name, ``"<kind><bits>"`` (``"quaternion12"``,
#: ``"exponential20"``): the bufferView filter and the bits each allows. QUATERNION stores
#: unit quaternions in three K-bit components (and the index of the fourth), as normalized
#: int16; EXPONENTIAL stores floats as a K-bit mantissa with one exponent per component
#: across the accessor (meshoptimizer's "SharedComponent" mode).
FILTERS = {"quaternion": ("QUATERNION", 4, 16), "exponential": ("EXPONENTIAL", 1, 24)}


def filtered_storage(storage: Any) -> tuple[str, int] | None:
    """(filter kind, bits) of a filtered storage name, None for any other value.

    Examples
    --------
    >>> filtered_storage("quaternion12"), filtered_storage("exponential20")
    (('quaternion', 12), ('exponential', 20))
    >>> filtered_storage("int16"), filtered_storage("quaternion17")
    (None, None)
    """
    if not isinstance(storage, str):
        return None
    for kind, (_, low, high) in FILTERS.items():
        digits = storage[len(kind):]
        if storage.startswith(kind) and digits.isdigit() and low <= int(digits) <= high:
            return kind, int(digits)
    return None


def encode_filter(kind: str, bits: int, rows: np.ndarray) -> np.ndarray:
    """Float32 rows in file order through the encoder of filter `kind` at `bits`: the
    bufferView's rows before the byte codec, (count, stride) bytes."""
    codec = load_meshopt()
    values = np.ascontiguousarray(rows, dtype=np.float32)
    if kind == "quaternion":
        quaternions: np.ndarray = codec.encode_filter_quat(values, 8, bits)
        return quaternions
    exponentials: np.ndarray = codec.encode_filter_exp(values, bits, "SharedComponent")
    return exponentials


def check_compression(compression: Any) -> None:
    """A ValueError for a `compression` argument that is not None or a known name."""
    if compression is not None and compression not in COMPRESSIONS:
        raise ValueError(
            f"`compression` must be None, 'meshopt' or 'meshopt-khr', got {compression!r}."
        )
