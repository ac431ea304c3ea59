"""``quatbatch reduce``: keyframe reduction of the rotation channels within a tolerance."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from quatbatch.cli import _options
from quatbatch.cli._batch import write_each
from quatbatch.cli._common import CliError, fmt_int, fmt_num, kind
from quatbatch.cli._files import suffix_reduce

HELP = "Keyframe reduction of rotation channels within an angle tolerance."
EPILOG = (
    "glTF: each LINEAR rotation channel keeps the fewest keys (greedy) such that\n"
    "slerp through them stays within the tolerance at every original key; other\n"
    "channels are copied. BVH stores every frame at a fixed rate, so a reduced BVH is\n"
    "written as glTF (.glb by default; -o x.bvh is an error). The report gives the keys\n"
    "before and after and the max error measured by resampling the kept keys at\n"
    "every original key time.\n\n"
    "examples:\n  quatbatch reduce walk.glb --tolerance 0.5 -o walk-reduced.glb\n"
    "  quatbatch reduce walk.bvh --tolerance 0.25 -o walk.glb\n"
    "  quatbatch reduce mocap/ --tolerance 0.5 -o reduced/ --dask"
)
OPTIONS = (_options.writes, _options.gltf_out, _options.meshopt, _options.scene, _options.cluster)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch reduce`` besides :data:`OPTIONS`."""
    parser.add_argument("inputs", nargs="+", metavar="FILE", help=_options.INPUTS_HELP)
    parser.add_argument(
        "--tolerance",
        "-t",
        type=_options.nonnegative("tolerance"),
        required=True,
        metavar="DEG",
        help="largest rotation error allowed, in degrees",
    )


def run(args: argparse.Namespace) -> int:
    """Reduce every input into ``-o``; the exit status."""
    return write_each(args, reduce_file, suffix_reduce, args.inputs, args.output)


def reduce_file(src: Path, dst: Path | None, opts: dict[str, Any]) -> list[str]:
    """Reduce the rotation keys of one file; the report lines."""
    assert dst is not None  # (write_each gives every file a destination)
    from quatbatch.io import animation, bvh, gltf, skeleton

    tol = opts["tolerance"]  # checked by the parser (and by the library functions below)
    quantize = opts.get("quantize")
    if kind(src) == "bvh":
        m = bvh.load(src)
        nodes, anim, st = skeleton.motion_to_scene(
            m, src.stem, scale=opts.get("scale") or 1.0, tolerance=tol, quantize=quantize
        )
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True), quantize=quantize,
                        compression=_options.compression(opts))  # fmt: skip
        return [
            f"{src} -> {dst}: BVH {m.n_joints} joints x {fmt_int(m.n_frames)} frames -> glTF; "
            f"rotation keys {fmt_int(st.keys_before)} -> {fmt_int(st.keys_after)} "
            f"({100.0 * st.keys_after / max(st.keys_before, 1):.1f}%) in "
            f"{st.rotation_channels} LINEAR channels at {fmt_num(tol)} deg; measured max "
            f"error {st.error:.4g} deg (the kept keys resampled at every frame); "
            f"{st.translation_channels} translation channel(s) keep every frame"
        ]
    outside = opts.get("allow_outside_paths", False)
    anims = gltf.load_animations(src, allow_outside_paths=outside)
    if not anims:
        raise CliError(f"{src}: the file has no animations")
    out, baked = animation.reduce_animations(anims, tol, quantize=quantize)
    gltf.save_animations(src, dst, out, quantize=quantize,
                         compression=_options.compression(opts),
                         allow_outside_paths=outside)  # fmt: skip
    before, after = baked.keys_before, baked.keys_after
    left = ", ".join(f"{v} {k}" for k, v in baked.kinds.items())
    return [
        f"{src} -> {dst}: rotation keys {fmt_int(before)} -> {fmt_int(after)}"
        + (f" ({100.0 * after / before:.1f}%)" if before else "")
        + f" in {baked.changed} LINEAR rotation channel(s) at {fmt_num(tol)} deg; measured max "
        f"error {baked.error:.4g} deg (the kept keys resampled at every original key time)"
        + (f"; unchanged: {left} channel(s)" if left else "")
    ]
