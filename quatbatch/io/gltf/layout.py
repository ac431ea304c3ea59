"""The new animations' JSON and bytes: each channel in its storage, plain or meshopt-compressed.

Every glTF writer of quatbatch (:func:`~.write.save_animations`,
:func:`~.scene.save_scene`, ``compress``) lays its animations out here. A
channel comes with its *storage* (:data:`STORAGES`: ``"float32"``, or
``"int16"`` / ``"int8"`` normalized integers for rotations); channels with the
same float32 key times may share one input accessor (``share_times``).

Without compression every new accessor lies in one new bufferView, which the
container layer (:mod:`.pack`) appends where the container wants it. With
``compression="meshopt"`` (EXT_meshopt_compression, vertex codec version 0) or
``"meshopt-khr"`` (KHR_meshopt_compression, version 1) each accessor gets a
bufferView of its own, exactly its size, in a *fallback* buffer that holds no
data; the new bytes are the encoded streams, and :func:`place_streams` points
each bufferView's extension at its stream once the container has placed them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ...algebra import normalize
from ...convert import to_xyzw
from ...storage import encode_normalized
from .compression import COMPRESSIONS, FILTERS, encode_filter, encode_rows, filtered_storage
from .container import BYTE, FLOAT, OUTPUT_TYPE, SHORT, TYPE_WIDTHS, Document, is_int
from .model import Animation, Channel, checked_channel

#: Each plain storage a channel may be written in: its glTF componentType and whether
#: normalized (only rotations take integers). With meshopt compression a channel may also
#: name a filter and its bits (:func:`.compression.filtered_storage`): ``"quaternionK"``
#: (rotations; normalized int16 rows) or ``"exponentialK"`` (float rows, any TRS path).
STORAGES = {"float32": (FLOAT, False), "int16": (SHORT, True), "int8": (BYTE, True)}
_FILTERED_COMPONENTS = {"quaternion": (SHORT, True), "exponential": (FLOAT, False)}


def _component(storage: str) -> tuple[int, bool]:
    """The accessor's componentType and normalized flag of a storage."""
    filtered = filtered_storage(storage)
    return _FILTERED_COMPONENTS[filtered[0]] if filtered else STORAGES[storage]


class Blob:
    """Accumulates new accessors' bytes (4-byte aligned) in one bufferView."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, arr: np.ndarray | bytes) -> int:
        pad = -self.size % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        offset = self.size
        data = arr if isinstance(arr, bytes) else arr.tobytes()
        self.parts.append(data)
        self.size += len(data)
        return offset

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def channel_storages(animations: Sequence[Any], quantize: str | None) -> list[list[str]]:
    """The storage of every channel when `quantize` applies to all rotations (the default)."""
    def storage(ch: Any) -> str:
        rotation = getattr(ch, "path", None) == "rotation"
        return quantize if quantize is not None and rotation else "float32"

    return [[storage(ch) for ch in getattr(anim, "channels", ())] for anim in animations]


class Layout:
    """New accessors appended to a document's, their bytes, and (meshopt) their streams.

    Accessors refer to bufferView `view` (the one the container appends) until
    :func:`place_streams` gives each compressed one its own.
    """

    def __init__(self, doc: Document, share_times: bool, compression: str | None):
        self.accessors = list(doc.array("accessors"))
        self.first = len(self.accessors)
        self.view = len(doc.array("bufferViews"))
        self.blob = Blob()
        self.share_times = share_times
        self.version = COMPRESSIONS[compression][1] if compression is not None else None
        #: (offset, length, count, stride, filter) of each compressed accessor's stream
        self.streams: list[tuple[int, int, int, int, str]] = []
        self._inputs: dict[bytes, int] = {}

    def _add(self, rows: np.ndarray, acc: dict[str, Any], filt: str = "NONE") -> int:
        """Append accessor `acc` holding `rows` (count, ...); return its index.

        `acc` holds a ``byteOffset`` of None where the key goes (the key orders
        are those compress has always written): the offset in the new bytes,
        or for a compressed accessor none, its bufferView being its own.
        """
        if self.version is None:
            acc["byteOffset"] = self.blob.add(rows)
        else:
            raw = np.ascontiguousarray(rows).view(np.uint8).reshape(rows.shape[0], -1)
            stream = encode_rows(raw, self.version)
            self.streams.append((self.blob.add(stream), len(stream), *raw.shape, filt))
            del acc["byteOffset"]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def times(self, t32: np.ndarray) -> int:
        """The input accessor of float32 key times `t32` (shared when `share_times`)."""
        key = t32.tobytes()
        if self.share_times and key in self._inputs:
            return self._inputs[key]
        index = self._add(t32, {"bufferView": self.view, "byteOffset": None,
                                "componentType": FLOAT, "count": int(t32.shape[0]),
                                "type": "SCALAR", "min": [float(t32[0])],
                                "max": [float(t32[-1])]})  # fmt: skip
        self._inputs[key] = index
        return index

    def output(self, out: np.ndarray, path: str, storage: str) -> int:
        """The output accessor of `out` (a filtered storage's rows: one per key)."""
        ctype, normalized = _component(storage)
        filtered = filtered_storage(storage)
        count = out.shape[0] if filtered else out.size // TYPE_WIDTHS[OUTPUT_TYPE[path]]
        acc: dict[str, Any] = {"bufferView": self.view, "count": int(count),
                               "componentType": ctype}  # fmt: skip
        if normalized:
            acc["normalized"] = True
        acc["byteOffset"] = None
        acc["type"] = OUTPUT_TYPE[path]
        return self._add(out, acc, FILTERS[filtered[0]][0] if filtered else "NONE")


def _check_storage(ch: Channel, where: str, storage: str, compressed: bool) -> None:
    """A ValueError for a storage the channel cannot take (or a filter without meshopt)."""
    filtered = filtered_storage(storage)
    if filtered is None:
        if storage not in STORAGES or (storage != "float32" and ch.path != "rotation"):
            raise ValueError(
                f"{where}: storage {storage!r} is not one of a {ch.path} channel's: "
                f"{sorted(STORAGES) if ch.path == 'rotation' else ['float32']}."
            )
        return
    kind = filtered[0]
    if not compressed:
        raise ValueError(f"{where}: storage {storage!r} is a meshopt filter: it needs "
                         "compression='meshopt' or 'meshopt-khr'.")  # fmt: skip
    if ch.interpolation == "CUBICSPLINE" or ch.path == "weights" or (
        kind == "quaternion" and ch.path != "rotation"
    ):
        raise ValueError(
            f"{where}: storage {storage!r} is not for a {ch.interpolation} {ch.path} channel "
            "(filters store LINEAR and STEP keys of rotations, translations and scales; "
            "quaternion only rotations)."
        )


def _stored_keys(
    ch: Channel, where: str, storage: str, compressed: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """A channel's float32 key times and its output rows as `storage` stores them (a
    filtered storage's rows as bytes, one row per key; its rotations normalized first)."""
    times, values, a, b = checked_channel(ch, where)
    if ch.interpolation == "CUBICSPLINE" and times.shape[0] < 2:
        raise ValueError(f"{where}: a CUBICSPLINE channel needs at least 2 keys.")
    _check_storage(ch, where, storage, compressed)
    filtered = filtered_storage(storage)
    if filtered is not None:
        rows = to_xyzw(normalize(values)) if ch.path == "rotation" else values
        t32 = times.astype("<f4")
        if not np.all(np.diff(t32) > 0):
            raise ValueError(
                f"{where}: `times` are not strictly increasing once rounded to float32."
            )
        return t32, encode_filter(*filtered, rows)
    k = times.shape[0]
    keys = [values] if a is None or b is None else [a, values, b]  # (tangents: both or none)
    if ch.path == "rotation":
        keys = [to_xyzw(x) for x in keys]
    out = np.stack(keys, axis=1).reshape(k * len(keys), -1)  # (K*3, C): a_k, v_k, b_k per key
    t32 = times.astype("<f4")
    if not np.all(np.diff(t32) > 0):
        raise ValueError(f"{where}: `times` are not strictly increasing once rounded to float32.")
    if storage == "float32":
        out = out.astype("<f4")
    else:
        out = encode_normalized(out, storage, f"{where}: rotation values")  # type: ignore[arg-type]
        keys_as_stored = out if a is None else out[1::3]  # (tangents may be zero)
        zero = ~np.any(keys_as_stored != 0, axis=1)
        if zero.any():
            raise ValueError(
                f"{where}: rotation key {int(np.flatnonzero(zero)[0])} rounds to the zero "
                f"quaternion as {storage}: a key must be a rotation (normalize the keys first)."
            )
    if ch.path == "weights":
        out = out.reshape(-1, 1)
    return t32, out


def with_animations(
    doc: Document,
    animations: Sequence[Animation],
    storages: Sequence[Sequence[str]],
    *,
    share_times: bool = False,
    compression: str | None = None,
) -> tuple[dict[str, Any], bytes, Layout]:
    """`doc`'s JSON with `animations` in place of its own, the new bytes, and the layout.

    ``storages[a][c]`` is the storage of ``animations[a].channels[c]``. The
    new accessors refer to one new bufferView, index ``len(bufferViews)``,
    which the container writer appends (where its bytes go depends on it).
    """
    new = dict(doc.json)
    nodes = doc.array("nodes")
    layout = Layout(doc, share_times, compression)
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
            t32, out = _stored_keys(ch, where, storages[a][c], compression is not None)
            inp = layout.times(t32)
            samplers.append({"input": inp, "output": layout.output(out, ch.path, storages[a][c]),
                             "interpolation": ch.interpolation})  # fmt: skip
            channels.append({"sampler": c, "target": {"node": int(ch.node), "path": ch.path}})
        entry: dict[str, Any] = {"channels": channels, "samplers": samplers}
        if anim.name is not None:
            entry = {"name": str(anim.name), **entry}
        anims.append(entry)
    if anims:
        new["animations"] = anims
    else:
        new.pop("animations", None)
    if layout.blob.size:
        new["accessors"] = layout.accessors
    return new, layout.blob.bytes(), layout


def place_streams(new: dict[str, Any], layout: Layout, compression: str | None) -> dict[str, Any]:
    """`new` (laid out by the container) with each compressed accessor in its own bufferView.

    The container placed the streams as the bufferView the first new accessor
    refers to (buffer B from byte S): that view becomes the first accessor's,
    the others are appended; each lies in one new fallback buffer, its
    extension pointing at its stream in B. The extension is declared used and
    required. Without compression (or streams) `new` is returned as it is.
    """
    if compression is None or not layout.streams:
        return new
    name = COMPRESSIONS[compression][0]
    accessors = list(new["accessors"])
    views = list(new["bufferViews"])
    first_view = accessors[layout.first]["bufferView"]
    placed = views[first_view]
    fallback = len(new.get("buffers", []))
    at = 0
    for i, (offset, length, count, stride, filt) in enumerate(layout.streams):
        ext = {"buffer": placed["buffer"], "byteOffset": placed.get("byteOffset", 0) + offset,
               "byteLength": length, "byteStride": stride, "mode": "ATTRIBUTES",
               "count": count}  # fmt: skip
        if filt != "NONE":
            ext["filter"] = filt
        view = {"buffer": fallback, "byteOffset": at, "byteLength": count * stride,
                "extensions": {name: ext}}  # fmt: skip
        at += count * stride  # (strides are multiples of 4: every view stays aligned)
        if i == 0:
            views[first_view] = view
        else:
            views.append(view)
        index = first_view if i == 0 else len(views) - 1
        accessors[layout.first + i] = {**accessors[layout.first + i], "bufferView": index}
    buffer = {"byteLength": at, "extensions": {name: {"fallback": True}}}
    new = {**new, "accessors": accessors, "bufferViews": views,
           "buffers": [*new.get("buffers", []), buffer]}  # fmt: skip
    for key in ("extensionsUsed", "extensionsRequired"):
        names = list(new.get(key, []))
        new[key] = names if name in names else [*names, name]
    return new
