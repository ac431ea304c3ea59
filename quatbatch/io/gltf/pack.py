"""Byte layout of a written file for its container.

``.glb`` from ``.glb``: new bytes appended to the BIN chunk. ``.gltf`` from
``.gltf``: one more buffer as a data URI. ``.glb`` from ``.gltf``: every
buffer and image embedded in one BIN chunk. ``.gltf`` from ``.glb``: the BIN
chunk and embedded images written as files beside the ``.gltf``, named by
their content (:func:`sidecar_name`), so that a new pair never overwrites a
file of the old one (:func:`quatbatch.io._atomic.commit_files`).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import re
import urllib.parse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._atomic import read_regular
from .compression import is_fallback, meshopt_extension
from .container import DATA_URI_HEADER, REQUIRED, Document, is_int, short

#: Hex digits of the content hash in a sidecar's name (64 bits).
_DIGEST = 16


def sidecar_name(dst: Path, role: str, content: bytes, suffix: str) -> str:
    """The name of a file written beside the ``.gltf`` `dst`: ``<stem><role>.<hash>.<suffix>``.

    `role` is ``""`` for the buffer, ``_image<i>`` for image `i`; the hash is
    the first 16 hex digits of the SHA-256 of `content`. Rewriting the same
    bytes gives the same name; other bytes give another name.
    """
    digest = hashlib.sha256(content).hexdigest()[:_DIGEST]
    return f"{dst.stem}{role}.{digest}{suffix}"


def old_sidecars(dst: Path) -> list[Path]:
    """The files that the ``.gltf`` now at `dst` names and that this writer made beside it.

    Only URIs that are plain file names in `dst`'s folder, of the pattern of
    :func:`sidecar_name` for `dst`'s stem: never a file of the user's naming.
    None when `dst` is not a ``.gltf`` or holds no readable JSON.
    """
    if dst.suffix.lower() != ".gltf":
        return []
    try:
        doc = json.loads(read_regular(dst).decode("utf-8-sig"))
    except (OSError, ValueError, RecursionError, MemoryError):  # absent, not ours, unreadable
        return []
    tail = rf"(?:_image\d+)?\.[0-9a-f]{{{_DIGEST}}}\.[A-Za-z0-9]+"
    pattern = re.compile(re.escape(dst.stem) + tail)
    found = []
    for key in ("buffers", "images"):
        items = doc.get(key) if isinstance(doc, dict) else None
        for obj in items if isinstance(items, list) else []:
            uri = obj.get("uri") if isinstance(obj, dict) else None
            if isinstance(uri, str) and pattern.fullmatch(urllib.parse.unquote(uri)):
                found.append(dst.with_name(urllib.parse.unquote(uri)))
    return found


def json_bytes(doc: dict[str, Any]) -> bytes:
    return json.dumps(doc, indent=2, ensure_ascii=False).encode("utf-8")


def _new_view(new: dict[str, Any], buffer: int, offset: int, length: int) -> None:
    new["bufferViews"] = [
        *new.get("bufferViews", []),
        {"buffer": buffer, "byteOffset": offset, "byteLength": length},
    ]


def as_data_uri(new: dict[str, Any], data: bytes) -> dict[str, Any]:
    """``.gltf`` to ``.gltf``: the new bytes in one more buffer, a base64 data URI."""
    if data:
        uri = DATA_URI_HEADER + base64.b64encode(data).decode("ascii")
        new["buffers"] = [*new.get("buffers", []), {"byteLength": len(data), "uri": uri}]
        _new_view(new, len(new["buffers"]) - 1, 0, len(data))
    return new


def _bin_is_buffer0(doc: Document) -> bool:
    buffers = doc.array("buffers")
    return (
        doc.bin_chunk is not None
        and bool(buffers)
        and isinstance(buffers[0], dict)
        and "uri" not in buffers[0]
    )


def appended_to_bin(
    doc: Document, new: dict[str, Any], data: bytes
) -> tuple[dict[str, Any], bytes | None]:
    """``.glb`` to ``.glb``: the new bytes at the end of the BIN chunk (or a data URI)."""
    bin_chunk = doc.bin_chunk
    if not data:
        return new, bin_chunk
    if bin_chunk is None or not _bin_is_buffer0(doc):
        return as_data_uri(new, data), bin_chunk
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


def embedded(
    doc: Document, new: dict[str, Any], data: bytes
) -> tuple[dict[str, Any], bytes | None]:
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
    # A meshopt fallback buffer without data stays a buffer of its own, after the BIN one.
    kept = [i for i, b in enumerate(buffers) if _is_empty_fallback(b)]
    place = {i: 1 + k for k, i in enumerate(kept)}
    base = {i: put(bytes(doc.buffer(i, f"buffers[{i}]")))
            for i in range(len(buffers)) if i not in place}  # fmt: skip
    views = []
    for v, view in enumerate(doc.array("bufferViews")):
        where = f"bufferViews[{v}]"
        if not isinstance(view, dict):
            raise doc.error(f"{where} must be an object")
        b = doc.typed(view, "buffer", "int>=0", where, REQUIRED)
        doc.item("buffers", b, where)
        offset = doc.typed(view, "byteOffset", "int>=0", where, 0)
        if b in place:
            moved = {"buffer": place[b]}
        else:
            moved = {"buffer": 0, "byteOffset": base[b] + offset}
        views.append(_stream_moved({**view, **moved}, lambda eb: (0, base.get(eb, 0))))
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
    fallbacks = [buffers[i] for i in kept]
    if not size and not fallbacks:
        new.pop("buffers", None)
        return new, None
    new["buffers"] = [{"byteLength": size}, *fallbacks]
    return new, b"".join(parts)


def _is_empty_fallback(buffer: Any) -> bool:
    return is_fallback(buffer) and "uri" not in buffer


def _stream_moved(
    view: dict[str, Any], where_now: Callable[[int], tuple[int, int]]
) -> dict[str, Any]:
    """`view` with its meshopt stream's buffer and offset moved: ``where_now(buffer)``."""
    found = meshopt_extension(view)
    if found is None or not isinstance(found[1], dict) or not is_int(found[1].get("buffer")):
        return view  # (a malformed extension is the reader's to report)
    name, ext = found
    buffer, shift = where_now(ext["buffer"])
    ext = {**ext, "buffer": buffer, "byteOffset": ext.get("byteOffset", 0) + shift}
    return {**view, "extensions": {**view["extensions"], name: ext}}


def _image_bytes(doc: Document, uri: str, where: str) -> bytes | None:
    """The bytes an image URI names (data URI or relative file), None if there are none.

    A missing file, a remote URI or a malformed data URI gives None (the URI
    is kept); a file that exists but cannot be read (not a regular file, no
    permission) is an error.
    """
    if uri.startswith("data:"):
        head, sep, payload = uri.partition(",")
        if not sep or not head.endswith(";base64"):
            return None
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            return None
    file = doc.resolve_uri(uri, where)
    if file is None:
        return None
    return doc.file_bytes(file, None, "image", where, missing_ok=True)


def externalized(
    doc: Document, new: dict[str, Any], data: bytes, dst: Path, files: dict[Path, bytes]
) -> dict[str, Any]:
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
        name = sidecar_name(dst, f"_image{i}", content, kind[1] if kind else ".bin")
        files[dst.with_name(name)] = content
        uri = urllib.parse.quote(name)  # a URI: "my walk.gltf" names "my%20walk..."
        images[i] = {**{k: x for k, x in image.items() if k != "bufferView"}, "uri": uri}
        if bin_chunk is not None and new["bufferViews"][v].get("buffer") == 0:
            dropped.add(v)
    if images:
        new["images"] = images
    if dropped and bin_chunk is not None:  # (a view is dropped only from a BIN chunk)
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
        bin_name = sidecar_name(dst, "", content, ".bin")
        buffers = list(new["buffers"])
        uri = urllib.parse.quote(bin_name)
        buffers[target] = {**buffers[target], "uri": uri, "byteLength": len(content)}
        new["buffers"] = buffers
        files[dst.with_name(bin_name)] = content
    return new


def _view_refs(obj: Any, counts: dict[int, int]) -> None:
    """Count every ``bufferView`` reference in a JSON tree (extensions included)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k == "bufferView" and is_int(v):
                counts[v] = counts.get(v, 0) + 1
            else:
                _view_refs(v, counts)
    elif isinstance(obj, list):
        for v in obj:
            _view_refs(v, counts)


def _without_views(
    new: dict[str, Any], bin_chunk: bytes, views: set[int], cuts: list[tuple[int, int]]
) -> bytes:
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
    spans = [_span(v) if v.get("buffer") == 0 else None for v in table]
    streams = [_stream_span(v) for v in table]  # meshopt streams held in buffer 0
    gone = {v for v in views if not counts.get(v)}
    for v in sorted(gone, key=lambda v: spans[v][0]):  # type: ignore[index]
        start, end = spans[v]  # type: ignore[misc]
        others = [s for u, s in enumerate(spans) if s is not None and u not in gone]
        others += [s for s in streams if s is not None]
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
    number: dict[int, int] = {}
    kept: list[dict[str, Any]] = []
    for u, view in enumerate(table):
        if u in gone:
            continue
        number[u] = len(kept)
        span, stream = spans[u], streams[u]
        if span is not None:
            shift = sum(n for start, n in cuts if start + n <= span[0])
            view = {**view, "byteOffset": span[0] - shift}
        if stream is not None:
            lost = sum(n for start, n in cuts if start + n <= stream[0])

            def moved_back(b: int, lost: int = lost) -> tuple[int, int]:
                return b, -lost

            view = _stream_moved(view, moved_back)
        kept.append(view)
    number[len(table)] = len(kept)  # the view of the new keys, appended next
    new.update(_renumbered({k: v for k, v in new.items() if k != "bufferViews"}, number))
    new["bufferViews"] = kept
    return b"".join(out)


def _span(view: dict[str, Any]) -> tuple[int, int]:
    start = view.get("byteOffset", 0)
    return start, start + view.get("byteLength", 0)


def _stream_span(view: dict[str, Any]) -> tuple[int, int] | None:
    """The bytes of buffer 0 that a bufferView's meshopt stream holds, None if none."""
    found = meshopt_extension(view)
    ext = found[1] if found is not None else None
    if not isinstance(ext, dict) or ext.get("buffer") != 0:
        return None
    return _span(ext)


def _renumbered(obj: Any, number: dict[int, int]) -> Any:
    """A copy of a JSON tree with every ``bufferView`` reference mapped through `number`."""
    if isinstance(obj, dict):
        return {
            k: number.get(v, v) if k == "bufferView" and is_int(v) else _renumbered(v, number)
            for k, v in obj.items()
        }
    if isinstance(obj, list):
        return [_renumbered(v, number) for v in obj]
    return obj


def _view_bytes(doc: Document, index: Any, where: str) -> bytes:
    """The bytes of bufferView `index`, checked against its buffer."""
    view = doc.item("bufferViews", index, where)
    here = f"bufferViews[{index}]"
    data = doc.buffer(doc.typed(view, "buffer", "int>=0", here, REQUIRED), here)
    offset = doc.typed(view, "byteOffset", "int>=0", here, 0)
    length = doc.typed(view, "byteLength", "int>=1", here, REQUIRED)
    if offset + length > len(data):
        raise doc.error(f"{here} runs past the end of its buffer ({len(data)} bytes)")
    return bytes(data[offset : offset + length])


def resource_copies(doc: Document, dst: Path) -> dict[Path, bytes]:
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
            where = f"{key}[{i}]"
            source = doc.resolve_uri(uri, where)
            content = None if source is None else doc.file_bytes(source, None, key[:-1], where,
                                                                 missing_ok=True)  # fmt: skip
            if source is None or content is None:
                continue  # absolute or missing in src too: the copy refers to it the same way
            target = (dst_dir / source.relative_to(doc.path.parent)).resolve()
            if target == source.resolve():
                continue  # the same relative URI reaches the same file from dst
            if not target.is_relative_to(dst_dir):
                raise ValueError(
                    f"{doc.path}: {key}[{i}] uri {short(uri)} points outside its "
                    f"folder; save {dst.name} next to {doc.path.name} instead."
                )
            if not target.exists():
                out[target] = content
            elif _file_or_none(target) != content:
                raise ValueError(
                    f"{target} exists and differs from {source} ({key}[{i}]); "
                    "refusing to overwrite it."
                )
    return out


def _file_or_none(path: Path) -> bytes | None:
    """The bytes of a regular file, None for anything else (a folder, a FIFO, unreadable)."""
    try:
        return read_regular(path)
    except (OSError, ValueError):
        return None
