"""``quatbatch convert``: BVH to glTF/GLB, glTF to BVH, BVH to BVH in another order."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quatbatch.cli._common import fmt_int, fmt_num, kind


def convert(src: Path, dst: Path, opts: dict) -> list[str]:
    """Convert one file; the report lines."""
    from quatbatch.io import bvh, gltf, skeleton

    a, b = kind(src), kind(dst)
    order = opts.get("order")
    outside = bool(opts.get("allow_outside_paths"))
    if a == "bvh" and b == "gltf":
        m = bvh.load(src)
        nodes, anim, st = skeleton.motion_to_scene(m, src.stem, scale=opts.get("scale") or 1.0)
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True),
                        quantize=opts.get("quantize"))  # fmt: skip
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
                         allow_outside_paths=outside)  # fmt: skip
    n_ch = sum(len(x.channels) for x in anims)
    return [
        f"{src} -> {dst}: {_container(src)} -> {_container(dst)}, {len(anims)} animation(s), "
        f"{n_ch} channels" + (f", rotations as {opts['quantize']}" if opts.get("quantize") else "")
    ]


def _container(path: Path) -> str:
    return "GLB" if path.suffix.lower() == ".glb" else "glTF (JSON)"
