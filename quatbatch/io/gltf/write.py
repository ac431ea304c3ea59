"""Writing: a copy of a glTF file with new animations, in either container.

The new animations' JSON and bytes come from :mod:`.layout` (each channel in
its storage, plain or meshopt-compressed) and are spliced into the file's own
JSON, so that everything else (meshes, skins, materials, images, extensions,
unknown properties) keeps its exact values; :mod:`.pack` lays the bytes out for
the container of the output, and :func:`~quatbatch.io._atomic.commit_files`
writes the files atomically. pygltflib (the ``[gltf]`` extra) is required to
write, as it has been; its reader and serializer are not used (the reader
silently coerces wrong types, the serializer adds default properties and drops
empty ones).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any, Literal, TypeVar

from ...storage import check_quantize
from .._atomic import commit_files
from .compression import check_compression
from .container import Document, glb_bytes
from .layout import channel_storages, place_streams, with_animations
from .model import Animation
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


def load_pygltflib() -> ModuleType:
    try:
        import pygltflib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("Saving glTF needs pygltflib: pip install 'quatbatch[gltf]'.") from exc
    module: ModuleType = pygltflib
    return module


def save_animations(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    animations: Sequence[Animation],
    *,
    quantize: Literal["int16", "int8"] | None = None,
    compression: Literal["meshopt", "meshopt-khr"] | None = None,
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
    compression : {"meshopt", "meshopt-khr"} or None
        Compress the new key data losslessly (the stored values are those
        above) with meshoptimizer's codec: ``"meshopt"`` as
        EXT_meshopt_compression (vertex codec version 0, which every
        meshopt decoder reads), ``"meshopt-khr"`` as KHR_meshopt_compression
        (codec version 1, smaller). Each new accessor gets a bufferView of its
        own in a fallback buffer that holds no data (``fallback: true``, no
        ``uri``); the encoded streams go where the new bytes go (above), and
        the extension is added to ``extensionsUsed`` and
        ``extensionsRequired``. Needs the ``meshopt`` package (the
        ``[meshopt]`` extra).
    allow_outside_paths : bool, default False
        Read buffer and image URIs of `src` that lead outside its folder
        (``../shared/x.bin``); by default they are refused.

    Raises
    ------
    ValueError
        For a malformed `src` (its nodes included: children that are not
        another node's index, a node with two parents, a cycle; an extension
        in ``extensionsRequired`` that quatbatch cannot decode), an invalid
        channel, a bad `quantize` or `compression`, a URI outside `src`'s
        folder, or `dst` equal to `src`.
    ImportError
        pygltflib (the ``[gltf]`` extra) is not installed, or `compression`
        is given without the ``meshopt`` package (the ``[meshopt]`` extra).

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
    load_pygltflib()
    check_quantize(quantize)
    check_compression(compression)
    src_path, dst_path = Path(src), Path(dst)
    doc = Document(src_path, allow_outside_paths)
    if dst_path.resolve() == src_path.resolve():
        raise ValueError(f"`dst` must differ from `src` ({src_path}): src is never modified.")
    node_parents(doc)  # a copy holds a node forest that load_nodes reads
    storages = channel_storages(animations, quantize)
    write_document(doc, dst_path, animations, storages, compression=compression)


def write_document(
    doc: Document,
    dst_path: Path,
    animations: Sequence[Animation],
    storages: Sequence[Sequence[str]],
    *,
    share_times: bool = False,
    compression: str | None = None,
    check: Callable[[Path], T] | None = None,
) -> T | None:
    """Write `doc` with its animations replaced by `animations` to `dst_path`, atomically.

    ``storages[a][c]`` is the storage of channel `c` of animation `a`
    (:data:`.layout.STORAGES`); `share_times` lets channels with the same
    float32 key times share one input accessor; `compression` is None,
    ``"meshopt"`` or ``"meshopt-khr"`` (:mod:`.layout`). ``check(temporary
    dst)`` runs before the commit (see :func:`commit_document`); its result
    is returned.
    """
    check_compression(compression)
    new, data, layout = with_animations(doc, animations, storages, share_times=share_times,
                                        compression=compression)  # fmt: skip
    return commit_document(doc, dst_path, new, data, check,
                           place=lambda laid: place_streams(laid, layout, compression))  # fmt: skip


def commit_document(
    doc: Document,
    dst: Path,
    new: dict[str, Any],
    data: bytes,
    check: Callable[[Path], T] | None = None,
    place: Callable[[dict[str, Any]], dict[str, Any]] = lambda laid: laid,
) -> T | None:
    """Write the JSON `new` (with the new bytes `data`) of `doc`'s copy as `dst`, with its files.

    The bytes are laid out for `dst`'s container (:mod:`.pack`) and written
    by :func:`~quatbatch.io._atomic.commit_files`: the resource files first
    (under names no old file of `dst` uses for other bytes), `dst` last, then
    the old ``.gltf``'s own files removed; after a kill at any moment `dst`
    and its files are the old set or the new one. ``check(temporary dst)``
    runs before the commit (see ``commit_files``); its result is returned.
    ``place(json)`` finishes the JSON once the container has placed `data`
    (:func:`.layout.place_streams`).
    """
    to_glb = dst.suffix.lower() == ".glb"
    files: dict[Path, bytes] = {}
    if to_glb and doc.is_glb:
        laid, bin_chunk = appended_to_bin(doc, new, data)
        payload = glb_bytes(place(laid), bin_chunk, doc.extra_chunks)
    elif to_glb:
        laid, bin_chunk = embedded(doc, new, data)
        payload = glb_bytes(place(laid), bin_chunk, [])
    elif doc.is_glb:
        payload = json_bytes(place(externalized(doc, new, data, dst, files)))
    else:
        payload = json_bytes(place(as_data_uri(new, data)))
    copies = resource_copies(doc, dst)
    for target in (files.keys() & copies.keys()) | ({dst} & copies.keys()):
        raise ValueError(f"{target} would hold two different files; choose another `dst` name.")
    return commit_files(dst, payload, {**copies, **files}, remove=old_sidecars(dst),
                        check=check)  # fmt: skip
