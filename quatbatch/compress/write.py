"""Writing the chosen keys as glTF, sharing time accessors, and checking what was written.

The animations are laid out here (each channel with its own storage: int8 or
int16 normalized rotations, float32 otherwise; channels with the same key
times share one input accessor) and handed to the container layers of
:mod:`quatbatch.io.gltf` (:mod:`~quatbatch.io.gltf.pack`), which place the
bytes for a ``.glb`` or ``.gltf`` as every other writer does. The main file is
first written to a temporary file beside the target, read back with
:func:`quatbatch.io.gltf.load_animations` and checked by the caller; only then
is it moved into place (the commit of :func:`quatbatch.io._atomic.commit_files`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..convert import to_xyzw
from ..io.gltf import container as _container
from ..io.gltf.write import commit_document
from ..storage import encode_normalized
from .search import Plan

__all__ = ["animation_bytes", "write_verified"]

_FLOAT, _SHORT, _BYTE = 5126, 5122, 5120
_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_OUTPUT_TYPE = {"rotation": "VEC4", "translation": "VEC3", "scale": "VEC3", "weights": "SCALAR"}


def animation_bytes(doc: dict) -> int:
    """Bytes of the accessors the animations of a glTF JSON refer to (each counted once)."""
    accessors = doc.get("accessors") or []
    used: set[int] = set()
    for anim in doc.get("animations") or []:
        for s in anim.get("samplers") or []:
            used.update(i for i in (s.get("input"), s.get("output")) if isinstance(i, int))
    total = 0
    for i in used:
        if 0 <= i < len(accessors):
            acc = accessors[i]
            width = _container.TYPE_WIDTHS.get(acc.get("type"), 1)
            total += (
                int(acc.get("count", 0)) * width * _COMPONENT_BYTES.get(acc.get("componentType"), 4)
            )
    return total


class _Blob:
    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, data: bytes) -> int:
        pad = -self.size % 4
        self.parts.append(b"\0" * pad)
        self.size += pad
        offset = self.size
        self.parts.append(data)
        self.size += len(data)
        return offset


def _layout(doc: _container.Document, animations: list[tuple[str | None, list[Plan], np.ndarray]]):
    """`doc`'s JSON with the planned animations in place of its own, and their bytes."""
    new = dict(doc.json)
    accessors = list(doc.array("accessors"))
    view = len(doc.array("bufferViews"))
    blob = _Blob()
    inputs: dict[bytes, int] = {}
    out_anims = []
    for name, plans, frames in animations:
        channels, samplers = [], []
        for p in plans:
            if p.n_keys == 0:
                continue
            if p.source is not None:
                _source_channel(p, accessors, view, blob, inputs, samplers, channels)
                continue
            time_acc = _time_accessor(frames[p.keep].astype("<f4"), accessors, view, blob, inputs)
            vals = p.values[p.keep]
            acc: dict[str, Any] = {"bufferView": view, "count": int(vals.shape[0])}
            if p.path == "rotation":
                vals = to_xyzw(vals)
            if p.path == "rotation" and p.storage in ("int16", "int8"):
                data = encode_normalized(vals, p.storage)  # type: ignore[arg-type]
                acc["componentType"] = _SHORT if p.storage == "int16" else _BYTE
                acc["normalized"] = True
            else:
                data = vals.astype("<f4")
                acc["componentType"] = _FLOAT
            if p.path == "weights":
                data = data.reshape(-1, 1)
                acc["count"] = int(data.shape[0])
            acc["byteOffset"] = blob.add(data.tobytes())
            acc["type"] = _OUTPUT_TYPE[p.path]
            accessors.append(acc)
            samplers.append(
                {
                    "input": time_acc,
                    "output": len(accessors) - 1,
                    "interpolation": p.interpolation,
                }
            )
            channels.append({"sampler": len(samplers) - 1,
                             "target": {"node": int(p.node), "path": p.path}})  # fmt: skip
        if channels:
            entry: dict[str, Any] = {"channels": channels, "samplers": samplers}
            if name is not None:
                entry = {"name": str(name), **entry}
            out_anims.append(entry)
    if out_anims:
        new["animations"] = out_anims
    else:
        new.pop("animations", None)
    new["accessors"] = accessors
    return new, b"".join(blob.parts)


def _time_accessor(t32, accessors, view, blob, inputs) -> int:
    key = t32.tobytes()
    if key not in inputs:
        inputs[key] = len(accessors)
        accessors.append(
            {
                "bufferView": view,
                "byteOffset": blob.add(key),
                "componentType": _FLOAT,
                "count": int(t32.shape[0]),
                "type": "SCALAR",
                "min": [float(t32[0])],
                "max": [float(t32[-1])],
            }
        )
    return inputs[key]


def _source_channel(p: Plan, accessors, view, blob, inputs, samplers, channels) -> None:
    """A source channel written unchanged: its interpolation, times, values and tangents."""
    ch = p.source
    t32 = np.asarray(ch.times).astype("<f4")
    keys = [ch.values] if ch.interpolation != "CUBICSPLINE" else [ch.in_tangents, ch.values,
                                                                   ch.out_tangents]  # fmt: skip
    if p.path == "rotation":
        keys = [to_xyzw(np.asarray(k)) for k in keys]
    k = t32.shape[0]
    data = np.stack([np.asarray(x) for x in keys], axis=1).reshape(k * len(keys), -1)
    data = data.astype("<f4")
    if p.path == "weights":
        data = data.reshape(-1, 1)
    tid = _time_accessor(t32, accessors, view, blob, inputs)
    accessors.append({"bufferView": view, "byteOffset": blob.add(data.tobytes()),
                      "componentType": _FLOAT, "count": int(data.shape[0]),
                      "type": _OUTPUT_TYPE[p.path]})  # fmt: skip
    samplers.append({"input": tid, "output": len(accessors) - 1,
                     "interpolation": ch.interpolation})  # fmt: skip
    channels.append({"sampler": len(samplers) - 1,
                     "target": {"node": int(p.node), "path": p.path}})  # fmt: skip


def write_verified(
    base: Path,
    dst: Path,
    animations: list[tuple[str | None, list[Plan], np.ndarray]],
    check: Callable[[Path], Any],
    *,
    allow_outside_paths: bool = False,
) -> tuple[Any, dict]:
    """Write `base` with `animations` as `dst` once ``check(written_path)`` has passed.

    The files are laid out and committed as :func:`quatbatch.io.gltf.save_animations`
    does (:func:`~quatbatch.io.gltf.write.commit_document`): the resource files
    first, under names no old file uses, then `dst` written to a temporary
    file beside it, which `check` reads back (raising if the bound fails),
    and only then renamed into place. On any failure the files this call
    made are removed and an old `dst` is untouched; after a kill at any
    moment `dst` is the old set of files or the new one, each complete. A
    missing folder of `dst` is created. Returns `check`'s result and the
    written JSON.
    """
    doc = _container.Document(base, allow_outside_paths)
    if dst.resolve() == base.resolve():
        raise ValueError(f"`dst` must differ from the source ({base}).")
    new, data = _layout(doc, animations)
    dst.parent.mkdir(parents=True, exist_ok=True)
    result = commit_document(doc, dst, new, data, check)
    return result, new
