"""Writing: a copy of a glTF file with new animations, in either container.

The new glTF objects are built with `pygltflib <https://pypi.org/project/pygltflib/>`_
(the ``[gltf]`` extra) and spliced into the file's own JSON, so that everything
else (meshes, skins, materials, images, extensions, unknown properties) keeps
its exact values; pygltflib's reader and serializer are not used (the reader
silently coerces wrong types, the serializer adds default properties and drops
empty ones). :mod:`.pack` lays the bytes out for the container of the output.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np

from ...convert import to_xyzw
from ...storage import check_quantize, encode_normalized
from .._atomic import commit_files
from .container import BYTE, OUTPUT_TYPE, SHORT, TYPE_WIDTHS, Document, glb_bytes, is_int
from .model import Animation, Channel, checked_channel
from .pack import (
    appended_to_bin,
    as_data_uri,
    embedded,
    externalized,
    json_bytes,
    old_sidecars,
    resource_copies,
)
from .read import node_parents

T = TypeVar("T")

#: glTF componentType of each normalized-integer storage (``quatbatch.storage``).
_QUANTIZED_TYPE = {"int16": SHORT, "int8": BYTE}


def load_pygltflib():
    try:
        import pygltflib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("Saving glTF needs pygltflib: pip install 'quatbatch[gltf]'.") from exc
    return pygltflib


def as_dict(obj) -> dict:
    """A pygltflib object as a JSON dict without its empty/None properties.

    (pygltflib's ``to_dict`` and ``delete_empty_keys`` give the same dict for
    the accessors, samplers and channels written here, at fifty times the cost:
    most of a 10,000-joint ``convert``.)
    """
    out = {}
    for name, value in vars(obj).items():  # (a pygltflib object's attributes are its fields)
        if isinstance(value, (list, dict, str)):
            if not value:
                continue
        elif value is None:
            continue
        elif hasattr(value, "__dataclass_fields__"):
            value = as_dict(value)
        out[name] = value
    return out


class Blob:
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
    ch: Channel, where: str, quantize: str | None, blob: Blob, view: int, first_accessor: int, pg
) -> tuple[list[dict], dict]:
    """Append the channel's input/output data; return (two accessor dicts, sampler dict)."""
    times, values, a, b = checked_channel(ch, where)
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
        keys_as_stored = out if a is None else out[1::3]  # (tangents may be zero)
        zero = ~np.any(keys_as_stored != 0, axis=1)
        if zero.any():
            raise ValueError(
                f"{where}: rotation key {int(np.flatnonzero(zero)[0])} rounds to the zero "
                f"quaternion as {quantize}: a key must be a rotation (normalize the keys first)."
            )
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
        count=out.size // TYPE_WIDTHS[OUTPUT_TYPE[ch.path]],
        type=OUTPUT_TYPE[ch.path],
    )
    sampler = pg.AnimationSampler(
        input=first_accessor, output=first_accessor + 1, interpolation=ch.interpolation
    )
    accessors = [as_dict(in_acc), as_dict(out_acc)]
    for acc in accessors:
        if not acc.get("normalized"):
            acc.pop("normalized", None)
    return accessors, as_dict(sampler)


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
      written beside `dst` as ``<dst stem>.<hash>.bin``, and every image held
      in a bufferView as ``<dst stem>_image<i>.<hash>.<ext>`` (an image's
      bytes leave the ``.bin`` when nothing else uses them). ``<hash>`` is 16
      hex digits of the SHA-256 of the file's bytes: the same bytes get the
      same name, so the URIs in `dst` change with the content, and a new
      file never overwrites one that an old `dst` refers to.

    The accessors of the old animations stay in the file, unreferenced. Input
    (time) accessors get the ``min``/``max`` the spec requires. If `dst` is in
    another folder than `src`, the buffer and image files that `src` names by
    relative URI are copied beside `dst` (an existing different file there is
    an error; an identical one is kept).

    Every file is written to a temporary name, then moved into place, `dst`
    last: after a kill at any moment `dst` is the old file with its old files
    or the new one with its new files, each complete. When `dst` replaces a
    ``.gltf``, the files of that old ``.gltf`` that this writer made (by
    plain-name URI in `dst`'s folder, of the ``<dst stem>[_image<i>].<hash>.<ext>``
    pattern, and not used by the new one) are removed afterwards; no other
    file is ever removed. A replaced `dst` keeps its permission bits, and the
    new files beside it get them too.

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
        For a malformed `src` (its nodes included: children that are not
        another node's index, a node with two parents, a cycle), an invalid
        channel, a bad `quantize`, a URI outside `src`'s folder, or `dst`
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
    >>> save_animations(src, folder / "spin.glb", [Animation("spin", [spin])])
    >>> [anim] = load_animations(folder / "spin.glb")
    >>> anim.name, anim.channels[0].node_name, anim.channels[0].values.dtype
    ('spin', 'box', dtype('float32'))
    >>> np.round(anim.channels[0].values, 4)
    array([[1.    , 0.    , 0.    , 0.    ],
           [0.7071, 0.    , 0.    , 0.7071]], dtype=float32)
    """
    pg = load_pygltflib()
    check_quantize(quantize)
    src_path, dst_path = Path(src), Path(dst)
    doc = Document(src_path, allow_outside_paths)
    if dst_path.resolve() == src_path.resolve():
        raise ValueError(f"`dst` must differ from `src` ({src_path}): src is never modified.")
    node_parents(doc)  # a copy holds a node forest that load_nodes reads
    write_document(doc, dst_path, animations, quantize, pg)


def _with_animations(
    doc: Document, animations: Sequence[Animation], quantize: str | None, pg
) -> tuple[dict, bytes]:
    """`doc`'s JSON with `animations` in place of its own, and the new key bytes.

    The new accessors refer to one new bufferView, index ``len(bufferViews)``,
    which the container writer appends (where its bytes go depends on it).
    """
    new = dict(doc.json)
    accessors = list(doc.array("accessors"))
    nodes = doc.array("nodes")
    blob = Blob()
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
            if not is_int(ch.node) or not 0 <= ch.node < len(nodes):
                raise ValueError(
                    f"{where}: node {ch.node!r} is not in {doc.path} ({len(nodes)} nodes)."
                )
            accs, sampler = _encode_channel(ch, where, quantize, blob, view, len(accessors), pg)
            accessors += accs
            samplers.append(sampler)
            target = pg.AnimationChannelTarget(node=ch.node, path=ch.path)
            channels.append(as_dict(pg.AnimationChannel(sampler=c, target=target)))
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


def write_document(
    doc: Document, dst_path: Path, animations: Sequence[Animation], quantize: str | None, pg
) -> None:
    """Write `doc` with its animations replaced by `animations` to `dst_path`, atomically."""
    new, data = _with_animations(doc, animations, quantize, pg)
    commit_document(doc, dst_path, new, data)


def commit_document(
    doc: Document, dst: Path, new: dict, data: bytes, check: Callable[[Path], T] | None = None
) -> T | None:
    """Write the JSON `new` (with the new bytes `data`) of `doc`'s copy as `dst`, with its files.

    The bytes are laid out for `dst`'s container (:mod:`.pack`) and written
    by :func:`~quatbatch.io._atomic.commit_files`: the resource files first
    (under names no old file of `dst` uses for other bytes), `dst` last, then
    the old ``.gltf``'s own files removed; after a kill at any moment `dst`
    and its files are the old set or the new one. ``check(temporary dst)``
    runs before the commit (see ``commit_files``); its result is returned.
    """
    to_glb = dst.suffix.lower() == ".glb"
    files: dict[Path, bytes] = {}
    if to_glb and doc.is_glb:
        payload = glb_bytes(*appended_to_bin(doc, new, data), doc.extra_chunks)
    elif to_glb:
        payload = glb_bytes(*embedded(doc, new, data), [])
    elif doc.is_glb:
        new = externalized(doc, new, data, dst, files)
        payload = json_bytes(new)
    else:
        payload = json_bytes(as_data_uri(new, data))
    copies = resource_copies(doc, dst)
    for target in (files.keys() & copies.keys()) | ({dst} & copies.keys()):
        raise ValueError(f"{target} would hold two different files; choose another `dst` name.")
    return commit_files(dst, payload, {**copies, **files}, remove=old_sidecars(dst),
                        check=check)  # fmt: skip
