"""``quatbatch resample`` and ``quatbatch reduce``: baking and keyframe reduction."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quatbatch.cli._common import CliError, check_fps, fmt_int, fmt_num, fmt_seconds, kind
from quatbatch.tracks import frame_count, frame_times


def resample(src: Path, dst: Path, opts: dict) -> list[str]:
    """Resample one file; the report lines."""
    fps = check_fps(opts.get("fps"))
    if kind(src) == "bvh":
        return _resample_bvh(src, dst, fps)
    from quatbatch.io import gltf

    anims = gltf.load_animations(src, allow_outside_paths=opts.get("allow_outside_paths", False))
    if not anims:
        raise CliError(f"{src}: the file has no animations to resample")
    before = after = 0
    changed: dict[str, int] = {}
    out = []
    for anim in anims:
        channels = []
        for ch in anim.channels:
            before += len(ch.times)
            t = np.asarray(ch.times, dtype=np.float64)
            if t.shape[0] < 2:
                channels.append(ch)
                after += 1
                continue
            new_t = frame_times(float(t[0]), float(t[-1]), fps)
            interp = "STEP" if ch.interpolation == "STEP" else "LINEAR"
            if ch.interpolation != interp:
                changed[ch.interpolation] = changed.get(ch.interpolation, 0) + 1
            channels.append(
                gltf.Channel(ch.node, ch.node_name, ch.path, interp, new_t, ch.sample(new_t))
            )
            after += len(new_t)
        out.append(gltf.Animation(anim.name, channels))
    gltf.save_animations(
        src, dst, out, quantize=opts.get("quantize"),
        allow_outside_paths=opts.get("allow_outside_paths", False),
    )  # fmt: skip
    n_ch = sum(len(a.channels) for a in out)
    note = "".join(f", {v} {k} sampled and now LINEAR" for k, v in changed.items())
    return [
        f"{src} -> {dst}: resampled to {fmt_num(fps)} fps: {len(out)} animation(s), {n_ch} "
        f"channels, keys {fmt_int(before)} -> {fmt_int(after)}{note}"
    ]


def _resample_bvh(src: Path, dst: Path, fps: float) -> list[str]:
    import quatbatch as qb
    from quatbatch.io import bvh

    m = bvh.load(src)
    if m.n_frames < 2:
        raise CliError(f"{src}: {m.n_frames} frame(s): nothing to resample")
    old_t = np.arange(m.n_frames) * m.frame_time
    duration = float(old_t[-1])
    new_t = np.arange(frame_count(duration, fps)) / fps  # the last ones clamp to the last key
    rot = qb.sample(old_t, m.rotations, new_t)  # slerp per segment
    u = np.clip(new_t / m.frame_time, 0.0, m.n_frames - 1)
    i = np.minimum(np.floor(u).astype(np.intp), m.n_frames - 2)
    w = (u - i)[:, None, None]
    pos = (1.0 - w) * m.positions[i] + w * m.positions[i + 1]
    out = bvh.Motion.from_rotations(
        m.names, m.parents, m.offsets, m.channels, 1.0 / fps, rot, pos,
        m.end_site_parents, m.end_site_offsets,
    )  # fmt: skip
    bvh.save(dst, out)
    return [
        f"{src} -> {dst}: {fmt_int(m.n_frames)} frames at {fmt_num(m.fps)} fps -> "
        f"{fmt_int(out.n_frames)} frames at {fmt_num(fps)} fps (rotations by slerp, positions "
        f"linearly), {fmt_seconds(float(new_t[-1]))} of {fmt_seconds(duration)}"
    ]


def reduce(src: Path, dst: Path, opts: dict) -> list[str]:
    """Reduce the rotation keys of one file; the report lines."""
    from quatbatch.io import bvh, gltf, skeleton

    tol = opts["tolerance"]
    if not (np.isfinite(tol) and tol >= 0):
        raise CliError(f"--tolerance must be a number of degrees >= 0, got {tol}")
    if kind(src) == "bvh":
        m = bvh.load(src)
        nodes, anim, st = skeleton.motion_to_scene(
            m, src.stem, scale=opts.get("scale") or 1.0, tolerance=tol,
            quantize=opts.get("quantize"),
        )  # fmt: skip
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True),
                        quantize=opts.get("quantize"))  # fmt: skip
        return [
            f"{src} -> {dst}: BVH {m.n_joints} joints x {fmt_int(m.n_frames)} frames -> glTF; "
            f"rotation keys {fmt_int(st.keys_before)} -> {fmt_int(st.keys_after)} "
            f"({100.0 * st.keys_after / max(st.keys_before, 1):.1f}%) in "
            f"{st.rotation_channels} LINEAR channels at {fmt_num(tol)} deg; measured max "
            f"error {st.error:.4g} deg (the kept keys resampled at every frame); "
            f"{st.translation_channels} translation channel(s) keep every frame"
        ]
    anims = gltf.load_animations(src, allow_outside_paths=opts.get("allow_outside_paths", False))
    if not anims:
        raise CliError(f"{src}: the file has no animations")
    before = after = reduced = 0
    error = 0.0
    kept: dict[str, int] = {}
    out = []
    for anim in anims:
        channels = []
        for ch in anim.channels:
            if ch.path != "rotation" or ch.interpolation != "LINEAR" or len(ch.times) < 3:
                label = ch.path if ch.path != "rotation" else f"{ch.interpolation} rotation"
                if ch.path == "rotation" and ch.interpolation == "LINEAR":
                    label = "short rotation"
                kept[label] = kept.get(label, 0) + 1
                channels.append(ch)
                continue
            t = np.asarray(ch.times, dtype=np.float64)
            idx, err = skeleton.reduce_and_measure(t, ch.values, tol, quantize=opts.get("quantize"))
            error = max(error, err)
            before += len(t)
            after += len(idx)
            reduced += 1
            channels.append(gltf.Channel(ch.node, ch.node_name, ch.path, "LINEAR",
                                         ch.times[idx], ch.values[idx]))  # fmt: skip
        out.append(gltf.Animation(anim.name, channels))
    gltf.save_animations(
        src, dst, out, quantize=opts.get("quantize"),
        allow_outside_paths=opts.get("allow_outside_paths", False),
    )  # fmt: skip
    left = ", ".join(f"{v} {k}" for k, v in kept.items())
    return [
        f"{src} -> {dst}: rotation keys {fmt_int(before)} -> {fmt_int(after)}"
        + (f" ({100.0 * after / before:.1f}%)" if before else "")
        + f" in {reduced} LINEAR rotation channel(s) at {fmt_num(tol)} deg; measured max error "
        f"{error:.4g} deg (the kept keys resampled at every original key time)"
        + (f"; unchanged: {left} channel(s)" if left else "")
    ]
