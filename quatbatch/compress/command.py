"""The per-file function of ``quatbatch compress FILE... -o OUT --precision P --shell D``.

:func:`compress_file` has the shape of the other commands' per-file
functions (``_reduce`` in :mod:`quatbatch.cli.bake`): it gets the source, the
destination the runner chose and the parsed options as a dict, writes the
file (atomically, after the bound was checked on it) and returns the lines
to print. A problem with the input is a ValueError whose message is the one
line the runner prints.

Options read from `opts` (argparse ``dest`` names):

``precision`` (float, required), ``shell`` (float, required): lengths in the
file's units (after ``scale`` for a BVH); ``report`` (bool): also write
``<dst stem>.report.json``; ``weights_tolerance`` (float, default 1e-3);
``scale`` (float, BVH only, default 1); ``bones`` (bool, BVH only, default
True); ``allow_outside_paths`` (bool).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..io._atomic import atomic_write
from .api import compress

__all__ = ["compress_file", "report_path"]


def _number(opts: dict, key: str, flag: str, default: float | None = None) -> float:
    value = opts.get(key, default)
    if value is None:
        raise ValueError(f"{flag} is required")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{flag} must be a number, got {value!r}")
    return float(value)


def report_path(dst: Path) -> Path:
    """Where ``--report`` writes the JSON report of `dst`: ``<dst stem>.report.json`` beside it."""
    return dst.with_name(dst.stem + ".report.json")


def compress_file(src: Path, dst: Path, opts: dict) -> list[str]:
    """Compress `src` into `dst` under ``opts["precision"]`` at ``opts["shell"]``; lines to print.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Animation, Channel, Node, save_scene
    >>> from quatbatch.compress.command import compress_file
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> t = np.linspace(0.0, 1.0, 31)
    >>> spin = Channel(0, "box", "rotation", "LINEAR", t, qb.from_axis_angle([0, 0, 1.0], t))
    >>> src = save_scene(folder / "box.glb", [Node("box")], [Animation("spin", [spin])])
    >>> lines = compress_file(src, folder / "small.glb", {"precision": 1e-3, "shell": 0.1})
    >>> "rotation 31 -> 2" in lines[0]
    True
    >>> compress_file(src, folder / "x.glb", {"precision": 0, "shell": 0.1})
    Traceback (most recent call last):
    ...
    ValueError: --precision must be a positive length, got 0
    """
    precision = _number(opts, "precision", "--precision")
    shell = _number(opts, "shell", "--shell")
    for flag, v in (("--precision", precision), ("--shell", shell)):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"{flag} must be a positive length, got {v:g}")
    wtol = _number(opts, "weights_tolerance", "--weights-tolerance", 1e-3)
    if not (math.isfinite(wtol) and wtol >= 0.0):
        raise ValueError(f"--weights-tolerance must be a number >= 0, got {wtol:g}")
    scale = _number(opts, "scale", "--scale", 1.0) or 1.0
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"--scale must be a positive number, got {scale:g}")
    r = compress(
        src,
        dst,
        precision=precision,
        shell=shell,
        weights_tolerance=wtol,
        scale=scale,
        bones=bool(opts.get("bones", True)),
        allow_outside_paths=bool(opts.get("allow_outside_paths", False)),
    )
    lines = [_summary(src, dst, r)]
    if opts.get("report"):
        path = report_path(dst)
        atomic_write(path, (json.dumps(_jsonable(r), indent=2) + "\n").encode("utf-8"))
        lines.append(f"  report: {path}")
    return lines


def _summary(src: Path, dst: Path, r: dict[str, Any]) -> str:
    before, after = r["keys_before"], r["keys_after"]
    keys = ", ".join(f"{k} {before.get(k, 0):,} -> {after.get(k, 0):,}" for k in sorted(before))
    storage = ", ".join(f"{n} {s}" for s, n in sorted(r["rotation_storage"].items()))
    return (
        f"{src} -> {dst}: keys {keys}; animation data {r['bytes_before']:,} -> "
        f"{r['bytes_after']:,} bytes ({r['ratio_vs_input']:.2f}:1 vs the input, "
        f"{r['ratio_vs_raw']:.2f}:1 vs raw float32 samples); shell error max "
        f"{r['max_error']:.4g}, p99 {r['p99_error']:.4g} <= {r['precision']:g} at shell "
        f"{r['shell']:g}, measured on the written file"
        + (f"; rotations as {storage}" if storage else "")
    )


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "item"):  # NumPy scalars
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
