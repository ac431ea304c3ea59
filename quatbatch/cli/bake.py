"""``quatbatch resample`` and ``quatbatch reduce``: baking and keyframe reduction."""

from __future__ import annotations

from pathlib import Path

from quatbatch.cli._common import CliError, check_fps, fmt_int, fmt_num, fmt_seconds, kind


def resample(src: Path, dst: Path, opts: dict) -> list[str]:
    """Resample one file; the report lines."""
    from quatbatch.io import animation, bvh, gltf

    fps = check_fps(opts.get("fps"))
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
                         allow_outside_paths=outside)  # fmt: skip
    note = "".join(f", {v} {k} sampled and now LINEAR" for k, v in st.kinds.items())
    return [
        f"{src} -> {dst}: resampled to {fmt_num(fps)} fps: {len(baked)} animation(s), "
        f"{st.changed} channels, keys {fmt_int(st.keys_before)} -> {fmt_int(st.keys_after)}{note}"
    ]


def reduce(src: Path, dst: Path, opts: dict) -> list[str]:
    """Reduce the rotation keys of one file; the report lines."""
    from quatbatch.io import animation, bvh, gltf, skeleton

    tol = opts["tolerance"]
    quantize = opts.get("quantize")
    if not (tol >= 0 and tol < float("inf")):
        raise CliError(f"--tolerance must be a number of degrees >= 0, got {tol}")
    if kind(src) == "bvh":
        m = bvh.load(src)
        nodes, anim, st = skeleton.motion_to_scene(
            m, src.stem, scale=opts.get("scale") or 1.0, tolerance=tol, quantize=quantize
        )
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True), quantize=quantize)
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
    out, st = animation.reduce_animations(anims, tol, quantize=quantize)
    gltf.save_animations(src, dst, out, quantize=quantize, allow_outside_paths=outside)
    before, after = st.keys_before, st.keys_after
    left = ", ".join(f"{v} {k}" for k, v in st.kinds.items())
    return [
        f"{src} -> {dst}: rotation keys {fmt_int(before)} -> {fmt_int(after)}"
        + (f" ({100.0 * after / before:.1f}%)" if before else "")
        + f" in {st.changed} LINEAR rotation channel(s) at {fmt_num(tol)} deg; measured max error "
        f"{st.error:.4g} deg (the kept keys resampled at every original key time)"
        + (f"; unchanged: {left} channel(s)" if left else "")
    ]
