"""``quatbatch resample``: every channel baked to a uniform frame rate."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from quatbatch.cli import _options
from quatbatch.cli._batch import write_each
from quatbatch.cli._common import CliError, fmt_int, fmt_num, fmt_seconds, kind
from quatbatch.cli._files import suffix_same

HELP = "Bake every channel to a uniform frame rate."
EPILOG = (
    "glTF: every channel is sampled at FPS (from its first key, with its last key kept),\n"
    "cubic splines sampled exactly, and becomes LINEAR (STEP channels stay STEP).\n"
    "BVH: rotations resampled by slerp, positions linearly, written with the new\n"
    "frame time (the clip ends at the last whole frame).\n\n"
    "examples:\n  quatbatch resample walk.bvh --fps 30 -o walk30.bvh\n"
    "  quatbatch resample scenes/ --fps 60 -o baked/ --jobs 2\n"
    "  quatbatch resample mocap/ --fps 30 -o baked/ --dask --jobs 4\n"
    "  quatbatch resample mocap/ --fps 30 -o baked/ --scheduler tcp://10.0.0.5:8786"
)
OPTIONS = (_options.writes, _options.gltf_out, _options.meshopt, _options.cluster)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch resample`` besides :data:`OPTIONS`."""
    parser.add_argument("inputs", nargs="+", metavar="FILE", help=_options.INPUTS_HELP)
    parser.add_argument("--fps", type=_options.positive("fps"), required=True,
                        help="frames per second")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Resample every input into ``-o``; the exit status."""
    return write_each(args, resample_file, suffix_same, args.inputs, args.output)


def resample_file(src: Path, dst: Path | None, opts: dict[str, Any]) -> list[str]:
    """Resample one file; the report lines."""
    assert dst is not None  # (write_each gives every file a destination)
    from quatbatch.io import animation, bvh, gltf

    fps = opts["fps"]  # checked by the parser (and by the library functions below)
    if kind(src) == "bvh":
        m = bvh.load(src)
        out = animation.resample_motion(m, fps)
        bvh.save(dst, out)
        return [
            f"{src} -> {dst}: {fmt_int(m.n_frames)} frames at {fmt_num(m.fps)} fps -> "
            f"{fmt_int(out.n_frames)} frames at {fmt_num(fps)} fps (rotations by slerp, positions "
            f"linearly), {fmt_seconds((out.n_frames - 1) / fps)} of "
            f"{fmt_seconds((m.n_frames - 1) * m.frame_time)}"
        ]
    outside = opts.get("allow_outside_paths", False)
    anims = gltf.load_animations(src, allow_outside_paths=outside)
    if not anims:
        raise CliError(f"{src}: the file has no animations to resample")
    baked, st = animation.resample_animations(anims, fps)
    gltf.save_animations(src, dst, baked, quantize=opts.get("quantize"),
                         compression=_options.compression(opts),
                         allow_outside_paths=outside)  # fmt: skip
    note = "".join(f", {v} {k} sampled and now LINEAR" for k, v in st.kinds.items())
    return [
        f"{src} -> {dst}: resampled to {fmt_num(fps)} fps: {len(baked)} animation(s), "
        f"{st.changed} channels, keys {fmt_int(st.keys_before)} -> {fmt_int(st.keys_after)}{note}"
    ]
