"""``quatbatch convert``: BVH to glTF/GLB, glTF to BVH, BVH to BVH in another order."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from quatbatch.cli import _options
from quatbatch.cli._batch import write_each
from quatbatch.cli._common import CliError, fmt_int, fmt_num, kind
from quatbatch.cli._files import suffix_convert

HELP = "Convert BVH to glTF/GLB, glTF to BVH, or BVH to BVH in another rotation order."
EPILOG = (
    "BVH -> glTF: one node per joint (translation = OFFSET), a LINEAR rotation\n"
    "channel per joint and a translation channel for the root, bone meshes so any\n"
    "viewer shows the skeleton. glTF -> BVH: the animated nodes (with the joints of\n"
    "their skins) and their ancestors up to a common root, whose own ancestors'\n"
    "transforms are baked into it, sampled at a uniform rate (--fps, or the key rate\n"
    "of the file), rotation order --order (default ZYX). BVH -> BVH needs --order.\n\n"
    "examples:\n  quatbatch convert walk.bvh walk.glb\n"
    "  quatbatch convert CesiumMan.glb cesium.bvh --order ZXY\n"
    "  quatbatch convert walk.bvh walk_zxy.bvh --order ZXY\n"
    "  quatbatch convert mocap/ -o gltf/ --to glb --jobs 2\n"
    "  quatbatch convert mocap/ -o gltf/ --scheduler tcp://10.0.0.5:8786"
)
OPTIONS = (_options.batch, _options.gltf_out, _options.meshopt, _options.scene, _options.cluster)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch convert`` besides :data:`OPTIONS` (``-o`` is optional here)."""
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="IN",
        help="input files (folders, globs); the last is OUT (file or folder, created when "
        "missing) unless -o is given",
    )
    parser.add_argument("-o", "--output", metavar="OUT",
                        help="output file or folder; missing folders are created")  # fmt: skip
    parser.add_argument("--force", "-f", action="store_true", help=_options.FORCE_HELP)
    parser.add_argument("--to", choices=["glb", "gltf", "bvh"], help="output format for a folder")
    parser.add_argument("--order", type=_options.rotation_order,
                        help="BVH rotation order to write, e.g. ZXY")  # fmt: skip
    parser.add_argument("--fps", type=_options.positive("fps"),
                        help="glTF -> BVH: frame rate (default: the keys')")  # fmt: skip
    parser.add_argument(
        "--animation",
        metavar="N|NAME",
        help="glTF -> BVH: which animation (index or name; default 0)",
    )


def run(args: argparse.Namespace) -> int:
    """Convert every input (the last one is the output without ``-o``); the exit status."""
    inputs, output = list(args.inputs), args.output
    if output is None:
        if len(inputs) < 2:
            raise CliError("convert needs an output: convert IN OUT (or -o OUT)")
        output = inputs.pop()
    return write_each(args, convert_file, suffix_convert(args.to, args.order), inputs, output)


def convert_file(src: Path, dst: Path | None, opts: dict[str, Any]) -> list[str]:
    """Convert one file; the report lines."""
    assert dst is not None  # (write_each gives every file a destination)
    from quatbatch.io import bvh, gltf, skeleton

    a, b = kind(src), kind(dst)
    order = opts.get("order")
    outside = bool(opts.get("allow_outside_paths"))
    if a == "bvh" and b == "gltf":
        m = bvh.load(src)
        nodes, anim, st = skeleton.motion_to_scene(m, src.stem, scale=opts.get("scale") or 1.0)
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True),
                        quantize=opts.get("quantize"),
                        compression=_options.compression(opts))  # fmt: skip
        return [
            f"{src} -> {dst}: {m.n_joints} joints (+{len(m.end_site_parents)} end sites), "
            f"{fmt_int(m.n_frames)} frames at {fmt_num(m.fps)} fps -> {st.rotation_channels} "
            f"rotation + {st.translation_channels} translation LINEAR channels"
        ]
    if a == "gltf" and b == "bvh":
        motion, info = skeleton.scene_to_motion(
            src, animation=opts.get("animation"), fps=opts.get("fps") or None, order=order,
            scale=opts.get("scale") or 1.0, allow_outside_paths=outside,
        )  # fmt: skip
        bvh.save(dst, motion)
        label = f' "{info.name}"' if info.name is not None else ""
        return [
            f"{src} -> {dst}: animation {info.animation}{label}, {motion.n_joints} joints "
            f"under {', '.join(info.roots)} (+{len(motion.end_site_parents)} end sites), "
            f"{fmt_int(motion.n_frames)} frames at {fmt_num(info.fps)} fps from "
            f"t = {info.start:.4g} s, rotation order {motion.orders[0]}"
        ] + [f"  note: {n}" for n in info.notes]
    if a == "bvh" and b == "bvh":
        import quatbatch as qb

        m = bvh.load(src)
        bvh.save(dst, m, order=order)
        back = bvh.load(dst)
        err = 0.0
        if m.n_frames and m.n_joints:
            err = float(np.degrees(np.max(qb.angle_between(back.rotations, m.rotations))))
        olds = ", ".join(sorted(set(m.orders)))
        change = f"rotation order {olds} -> {order}" if order else f"rotation orders {olds} kept"
        return [
            f"{src} -> {dst}: {change}, {m.n_joints} joints x "
            f"{fmt_int(m.n_frames)} frames; max rotation change {err:.2g} deg"
        ]
    anims = gltf.load_animations(src, allow_outside_paths=outside)
    gltf.save_animations(src, dst, anims, quantize=opts.get("quantize"),
                         compression=_options.compression(opts),
                         allow_outside_paths=outside)  # fmt: skip
    n_ch = sum(len(x.channels) for x in anims)
    return [
        f"{src} -> {dst}: {_container(src)} -> {_container(dst)}, {len(anims)} animation(s), "
        f"{n_ch} channels" + (f", rotations as {opts['quantize']}" if opts.get("quantize") else "")
    ]


def _container(path: Path) -> str:
    return "GLB" if path.suffix.lower() == ".glb" else "glTF (JSON)"
