"""``quatbatch compress``: keyframe compression under an object-space error bound.

The work is :func:`quatbatch.compress.compress`'s; this module is its command:
the options (``--precision`` and ``--shell`` are read with the library's own
rule, :func:`quatbatch._validate.positive_number`), and
:func:`compress_file`, the per-file function, which calls the library with
the parsed options, writes ``--report``'s JSON and returns the lines to print.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from quatbatch.cli import _options
from quatbatch.cli._batch import write_each
from quatbatch.cli._files import suffix_reduce

HELP = "Compress every channel under an object-space error bound (ACL's shell metric)."
EPILOG = (
    "Keeps the fewest keys (rotation, translation, scale; morph weights within\n"
    "--weights-tolerance) such that virtual vertices at --shell distance from every\n"
    "bone move by at most --precision in object space, through the whole hierarchy;\n"
    "rotations as int16 (int8 where the bound holds), translations and scales as\n"
    "float32. The written file is read back and checked at every source frame; if\n"
    "the bound does not hold, no file is left and the exit status is 1. Lengths are\n"
    "in the file's units (BVH: after --scale). BVH input is written as glTF (.glb).\n\n"
    "examples:\n  quatbatch compress walk.bvh -o walk.glb --precision 0.01 --shell 3\n"
    "  quatbatch compress mocap/ -o small/ --precision 0.0018 --shell 0.54 --report"
)
OPTIONS = (_options.writes, _options.meshopt, _options.scene, _options.cluster)

#: The options :func:`compress_file` hands to ``compress`` only when they are set (else the
#: library's defaults hold); each ``dest`` name is the parameter's.
_PASSED = ("weights_tolerance", "scale", "bones", "allow_outside_paths")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch compress`` besides :data:`OPTIONS`."""
    parser.add_argument("inputs", nargs="+", metavar="FILE", help=_options.INPUTS_HELP)
    parser.add_argument(
        "--precision",
        type=_options.positive("precision"),
        required=True,
        metavar="P",
        help="largest shell-vertex displacement allowed, in the file's units",
    )
    parser.add_argument(
        "--shell",
        type=_options.positive("shell"),
        required=True,
        metavar="D",
        help="distance of the virtual vertices from each bone (ACL: 3 cm)",
    )
    parser.add_argument(
        "--weights-tolerance",
        type=_options.nonnegative("weights_tolerance"),
        default=1e-3,
        metavar="W",
        help="largest morph-weight error allowed (default 0.001)",
    )
    parser.add_argument("--report", action="store_true",
                        help="also write <output stem>.report.json per file")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Compress every input into ``-o`` (BVH inputs as ``.glb``); the exit status."""
    return write_each(args, compress_file, suffix_reduce, args.inputs, args.output)


def report_path(dst: Path) -> Path:
    """Where ``--report`` writes the JSON report of `dst`: ``<dst stem>.report.json`` beside it."""
    return dst.with_name(dst.stem + ".report.json")


def compress_file(src: Path, dst: Path | None, opts: dict[str, Any]) -> list[str]:
    """Compress `src` into `dst` under ``opts["precision"]`` at ``opts["shell"]``; lines to print.

    `opts` holds the parsed options by ``dest`` name: ``precision``,
    ``shell``, and optionally ``weights_tolerance``, ``scale``, ``bones``,
    ``meshopt`` (``"ext"`` or ``"khr"``), ``allow_outside_paths`` (the
    library's defaults where absent) and ``report`` (also write
    ``<dst stem>.report.json``). The values are checked by
    :func:`quatbatch.compress.compress`, which writes the file (atomically,
    after the bound was checked on it).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Animation, Channel, Node, save_scene
    >>> from quatbatch.cli.compress import compress_file
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> t = np.linspace(0.0, 1.0, 31)
    >>> spin = Channel(0, "box", "rotation", "LINEAR", t, qb.from_axis_angle([0, 0, 1.0], t))
    >>> src = save_scene(folder / "box.glb", [Node("box")], [Animation("spin", [spin])])
    >>> lines = compress_file(src, folder / "small.glb", {"precision": 1e-3, "shell": 0.1})
    >>> "rotation 31 -> 2" in lines[0]
    True
    >>> compress_file(src, folder / "x.glb", {"precision": 0.0, "shell": 0.1})
    Traceback (most recent call last):
    ...
    ValueError: Expected `precision` to be finite and > 0, got 0.0.
    """
    assert dst is not None  # (write_each gives every file a destination)
    from quatbatch.compress import compress  # imported when the command runs
    from quatbatch.io._atomic import atomic_write

    given = {k: opts[k] for k in _PASSED if opts.get(k) is not None}
    if opts.get("meshopt") is not None:
        given["compression"] = _options.compression(opts)
    precision: Any = opts.get("precision")  # (absent: None, which the library refuses)
    shell: Any = opts.get("shell")
    r = compress(src, dst, precision=precision, shell=shell, **given)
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
