"""Writing the chosen keys as glTF through the io.gltf writer, and checking what was written.

Each plan becomes a :class:`~quatbatch.io.gltf.Channel` with its storage (int8
or int16 normalized rotations, float32 otherwise; a source channel kept
unchanged is float32) and goes to :func:`quatbatch.io.gltf.write.write_document`,
the writer of every command, with channels of the same key times sharing one
input accessor and, with `compression`, meshopt-compressed. The main file is
first written to a temporary file beside the target, read back with
:func:`quatbatch.io.gltf.load_animations` and checked by the caller; only then
is it moved into place (the commit of :func:`quatbatch.io._atomic.commit_files`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..io.gltf import Animation, Channel
from ..io.gltf import container as _container
from ..io.gltf.compression import meshopt_extension
from ..io.gltf.write import write_document
from .search import Plan

__all__ = ["animation_bytes", "write_verified"]

_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}


def animation_bytes(doc: dict[str, Any]) -> int:
    """Bytes of the accessors the animations of a glTF JSON refer to (each counted once).

    An accessor in a meshopt-compressed bufferView counts as its stream: the
    stream's bytes, once per bufferView.
    """
    accessors = doc.get("accessors") or []
    views = doc.get("bufferViews") or []
    used: set[int] = set()
    for anim in doc.get("animations") or []:
        for s in anim.get("samplers") or []:
            used.update(i for i in (s.get("input"), s.get("output")) if isinstance(i, int))
    total = 0
    streams: set[int] = set()
    for i in used:
        if 0 <= i < len(accessors):
            acc = accessors[i]
            v = acc.get("bufferView")
            found = meshopt_extension(views[v]) if isinstance(v, int) and 0 <= v < len(views) \
                else None  # fmt: skip
            if found is not None and isinstance(found[1], dict):
                if v not in streams:
                    streams.add(v)
                    total += int(found[1].get("byteLength", 0))
                continue
            width = _container.TYPE_WIDTHS.get(acc.get("type"), 1)
            total += (
                int(acc.get("count", 0)) * width * _COMPONENT_BYTES.get(acc.get("componentType"), 4)
            )
    return total


def _channels(
    animations: list[tuple[str | None, list[Plan], np.ndarray]],
) -> tuple[list[Animation], list[list[str]]]:
    """The planned animations as channels, each with its storage (dropped channels left out)."""
    out, storages = [], []
    for name, plans, frames in animations:
        channels, kinds = [], []
        for p in plans:
            if p.n_keys == 0:
                continue
            if p.source is not None:  # written unchanged: its interpolation, keys and tangents
                channels.append(p.source)
                kinds.append("float32")
                continue
            channels.append(Channel(int(p.node), None, p.path, p.interpolation,
                                    frames[p.keep], p.values[p.keep]))  # fmt: skip
            if p.level is not None:  # a meshopt level (compress.bitrate)
                kinds.append(p.level.name)
            else:
                kinds.append(p.storage if p.path == "rotation" else "float32")
        if channels:
            out.append(Animation(name, channels))
            storages.append(kinds)
    return out, storages


def write_verified(
    base: Path,
    dst: Path,
    animations: list[tuple[str | None, list[Plan], np.ndarray]],
    check: Callable[[Path], Any],
    *,
    compression: str | None = None,
    allow_outside_paths: bool = False,
) -> tuple[Any, dict[str, Any]]:
    """Write `base` with `animations` as `dst` once ``check(written_path)`` has passed.

    The files are laid out and committed by the writer of
    :func:`quatbatch.io.gltf.save_animations`
    (:func:`~quatbatch.io.gltf.write.write_document`): the resource files
    first, under names no old file uses, then `dst` written to a temporary
    file beside it, which `check` reads back (raising if the bound fails),
    and only then renamed into place. On any failure the files this call
    made are removed and an old `dst` is untouched; after a kill at any
    moment `dst` is the old set of files or the new one, each complete. A
    missing folder of `dst` is created. `compression` (None, ``"meshopt"``,
    ``"meshopt-khr"``) is the writer's; `check` reads the file back through
    the decoder. Returns `check`'s result and the written JSON.
    """
    doc = _container.Document(base, allow_outside_paths)
    if dst.resolve() == base.resolve():
        raise ValueError(f"`dst` must differ from the source ({base}).")
    anims, storages = _channels(animations)
    dst.parent.mkdir(parents=True, exist_ok=True)
    written: dict[str, Any] = {}

    def check_and_keep(path: Path) -> Any:
        written["json"] = _written_json(path)
        return check(path)

    result = write_document(doc, dst, anims, storages, share_times=True,
                            compression=compression, check=check_and_keep)  # fmt: skip
    return result, written["json"]


def _written_json(path: Path) -> dict[str, Any]:
    return _container.Document(path, allow_outside_paths=True).json
