"""``compress``: a BVH, glTF or GLB file to a compact glTF whose shell error is bounded."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._jit import serial_only
from .._validate import nonnegative_number, positive_number
from ..io import bvh
from ..io import gltf as _gltf
from ..io.gltf import container as _container
from ..io.gltf.compression import check_compression
from ..io.skeleton import motion_to_scene
from ..reduction import sign_aligned_angle
from ..skeleton import Skeleton, local_pose
from .bitrate import choose_storage
from .error import ShellEvaluator
from .search import (
    SEGMENT_LIMIT,
    Plan,
    candidate_pose,
    densify,
    keep_cheaper_sources,
    plan_channels,
    repair,
)
from .write import animation_bytes, write_verified

__all__ = ["compress"]

#: Bytes of one joint at one frame as raw float32 samples (ACL's baseline): 16 + 12 + 12.
RAW_BYTES_PER_JOINT_FRAME = 40


@dataclass
class _Clip:
    name: str | None
    channels: list[_gltf.Channel]
    frames: np.ndarray  # the times the bound is checked at
    source_frames: int  # frames at the source rate, for the raw baseline
    joints: int  # animated joints, for the raw baseline


@dataclass
class _Source:
    skeleton: Skeleton
    base: Path  # the glTF the output copies (the source, or a new scene for a BVH)
    clips: list[_Clip]
    input_bytes: int  # the input file's animation data
    keys_before: dict[str, int] = field(default_factory=dict)


def _bvh_source(src: Path, tmp: Path, dst: Path, scale: float, bones: bool) -> _Source:
    """The BVH as the scene and animation ``convert`` writes (the io bridge's), unreduced."""
    m = bvh.load(src)
    nodes, animation, stats = motion_to_scene(m, src.stem, scale=scale)
    base = tmp / f"scene{dst.suffix.lower()}"
    _gltf.save_scene(base, nodes, [], bones=bones)
    text = src.read_bytes()
    at = text.find(b"MOTION")
    motion_bytes = len(text) - at if at >= 0 else len(text)
    times = np.arange(m.n_frames) * m.frame_time
    clip = _Clip(animation.name, list(animation.channels), times, m.n_frames, m.n_joints)
    keys = {
        "rotation": stats.keys_before,
        "translation": stats.translation_channels * m.n_frames,
    }
    return _Source(Skeleton.from_nodes(nodes), base, [clip], motion_bytes, keys)


def _frames(channels: list[_gltf.Channel]) -> tuple[np.ndarray, int]:
    """The union of key times (and 3 points inside every CUBICSPLINE segment), and its key count."""
    keys = np.unique(np.concatenate([np.asarray(ch.times, dtype=np.float64) for ch in channels]))
    extra = [keys]
    for ch in channels:
        if ch.interpolation == "CUBICSPLINE" and len(ch.times) > 1:
            t = np.asarray(ch.times, dtype=np.float64)
            u = np.array([0.25, 0.5, 0.75])
            extra.append((t[:-1, None] + u * np.diff(t)[:, None]).reshape(-1))
    frames = np.unique(np.concatenate(extra))
    # the reader samples at float32 times: frames must stay distinct once rounded
    frames = frames[np.concatenate([[True], np.diff(frames.astype(np.float32)) > 0])]
    return frames, keys.shape[0]


def _gltf_source(src: Path, allow_outside_paths: bool) -> _Source:
    nodes = _gltf.load_nodes(src, allow_outside_paths=allow_outside_paths)
    anims = _gltf.load_animations(src, allow_outside_paths=allow_outside_paths)
    clips = []
    keys: dict[str, int] = {}
    for a in anims:
        if not a.channels:
            continue
        frames, count = _frames(a.channels)
        joints = len({ch.node for ch in a.channels if ch.path != "weights"})
        clips.append(_Clip(a.name, list(a.channels), frames, count, max(joints, 1)))
        for ch in a.channels:
            keys[ch.path] = keys.get(ch.path, 0) + len(ch.times)
    if not clips:
        raise ValueError(f"{src}: the file has no animations to compress")
    doc = _container.Document(src, allow_outside_paths)
    return _Source(Skeleton.from_nodes(nodes), src, clips, animation_bytes(doc.json), keys)


def _check_suffix(path: Path, name: str, allowed: tuple[str, ...]) -> None:
    if path.suffix.lower() not in allowed:
        raise ValueError(f"`{name}` must end in {', '.join(allowed)}, got {path.name!r}.")


def compress(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    *,
    precision: float,
    shell: float,
    weights_tolerance: float = 1e-3,
    scale: float = 1.0,
    bones: bool = True,
    compression: str | None = None,
    allow_outside_paths: bool = False,
) -> dict[str, Any]:
    """Write `dst`, a compact glTF of `src`'s animations whose shell error stays under `precision`.

    The error is ACL's: three virtual vertices at distance `shell` along each
    joint's axes, in object space, through the hierarchy
    (:func:`~quatbatch.compress.shell_error`), at every source frame (every
    BVH frame; every key time of a glTF animation's channels, and 3 points
    inside each cubic segment). Every channel is reduced (rotations,
    translations, scales; morph weights to ``weights_tolerance``) with the
    budget shared down the hierarchy (:mod:`quatbatch.compress.search`);
    constant channels keep one key, or none where the node's rest value fits;
    no new rotation segment reaches 120 degrees. Rotations are stored as
    normalized int8 or int16 where the bound holds (else float32),
    translations and scales as float32, all LINEAR (STEP stays STEP; cubic
    channels are sampled); channels with the same key times share one input
    accessor. The written file is read back with
    :func:`quatbatch.io.gltf.load_animations` and measured against the source;
    if the bound fails there, nothing is written.

    Parameters
    ----------
    src : str or path-like
        A ``.bvh``, ``.gltf`` or ``.glb`` file.
    dst : str or path-like
        A ``.glb`` or ``.gltf`` path (a ``.gltf`` from a ``.glb`` writes a
        ``.bin`` beside it, as :func:`quatbatch.io.gltf.save_animations`).
    precision, shell : float
        Largest vertex displacement allowed and the shell distance, > 0, in
        the file's length units (after `scale` for a BVH).
    weights_tolerance : float, default 1e-3
        Largest absolute change of a morph weight.
    scale : float, default 1.0
        For a BVH: a factor on its lengths (as ``convert --scale``).
    bones : bool, default True
        For a BVH: stick-figure bone meshes, as ``convert`` writes them.
    compression : {"meshopt", "meshopt-khr"} or None
        Write EXT_meshopt_compression (``"meshopt"``, codec version 0) or
        KHR_meshopt_compression (``"meshopt-khr"``, version 1). Each channel
        then gets its own bit rate (:mod:`quatbatch.compress.bitrate`): a
        meshopt filter and its bits, or a plain storage, chosen for the fewest
        encoded bytes with the shell error measured at every frame, and key
        sets merged where one shared time accessor saves bytes. The bound is
        measured on the written file, decoded, as always.
    allow_outside_paths : bool, default False
        As for :func:`quatbatch.io.gltf.load_animations`.

    Returns
    -------
    dict
        ``bytes_before`` (the input's animation data: accessor bytes of a
        glTF, the MOTION section of a BVH), ``bytes_after`` (the accessor
        bytes the new animations use; a meshopt-compressed accessor counts
        as its stream), ``raw_bytes`` (40 bytes per animated
        joint per source frame) and the ratios ``ratio_vs_raw``,
        ``ratio_vs_input``; ``keys_before`` / ``keys_after`` by path;
        ``rotation_storage`` (channels per storage); ``max_error``,
        ``p99_error`` (of the written file, every clip), ``worst`` (clip,
        frame, time, joint name of the max); ``precision``, ``shell``,
        ``file_bytes``.

    Raises
    ------
    ValueError
        `precision`, `shell`, `weights_tolerance` or `scale` not finite and
        > 0 (weights: >= 0), an unknown suffix, an unreadable or malformed
        file, a skeleton with a cycle, or a written file whose error exceeds
        the bound (then no file is left).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Animation, Channel, Node, save_scene
    >>> from quatbatch.compress import compress
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> t = np.linspace(0.0, 2.0, 121)
    >>> bend = Channel(1, "elbow", "rotation", "LINEAR", t,
    ...                qb.from_axis_angle([0.0, 0.0, 1.0], 0.5 * t))   # a steady turn
    >>> arm = [Node("shoulder"), Node("elbow", 0, translation=[0.3, 0.0, 0.0]),
    ...        Node("hand", 1, translation=[0.25, 0.0, 0.0])]
    >>> src = save_scene(folder / "arm.glb", arm, [Animation("bend", [bend])])
    >>> report = compress(src, folder / "small.glb", precision=1e-4, shell=0.03)
    >>> report["keys_before"]["rotation"], report["keys_after"]["rotation"] < 10
    (121, True)
    >>> report["max_error"] <= 1e-4
    True
    """
    src_path, dst_path = Path(src), Path(dst)
    prec = positive_number(precision, "precision")
    d = positive_number(shell, "shell")
    positive_number(scale, "scale")
    wtol = nonnegative_number(weights_tolerance, "weights_tolerance")
    _check_suffix(src_path, "src", (".bvh", ".gltf", ".glb"))
    _check_suffix(dst_path, "dst", (".gltf", ".glb"))
    check_compression(compression)
    # serial kernels: the clips are small and a batch of files is parallel already
    with tempfile.TemporaryDirectory(prefix="quatbatch-compress-") as tmp, serial_only():
        if src_path.suffix.lower() == ".bvh":
            source = _bvh_source(src_path, Path(tmp), dst_path, float(scale), bones)
        else:
            source = _gltf_source(src_path, allow_outside_paths)
        return _compress(source, src_path, dst_path, prec, d, wtol, compression,
                         allow_outside_paths)  # fmt: skip


def _compress(
    source: _Source,
    src: Path,
    dst: Path,
    prec: float,
    d: float,
    wtol: float,
    compression: str | None,
    outside: bool,
) -> dict[str, Any]:
    sk = source.skeleton
    planned: list[tuple[str | None, list[Plan], np.ndarray]] = []
    evaluators: list[ShellEvaluator] = []
    for clip in source.clips:
        pose = local_pose(sk, clip.channels, clip.frames)
        ev = ShellEvaluator(sk, pose, d, clip.frames)
        plans = plan_channels(sk, clip.channels, clip.frames, pose, ev, prec, wtol)
        repair(sk, plans, clip.frames, ev, prec)
        if densify(plans, clip.frames.shape[0]):
            repair(sk, plans, clip.frames, ev, prec)
        if plans and not any(p.keep.size for p in plans):  # glTF needs a channel: one key
            plans[0].keep = np.zeros(1, dtype=np.intp)
        swapped = keep_cheaper_sources(plans, clip.channels)
        if swapped and not np.max(ev.errors(candidate_pose(sk, plans, clip.frames))) <= prec:
            for p in swapped:  # (a source equals itself: this is a safeguard)
                p.source = None
        if compression is not None:  # a meshopt level per channel, then shared key times
            choose_storage(sk, plans, clip.frames, ev, prec, compression)
        planned.append((clip.name, plans, clip.frames))
        evaluators.append(ev)

    def check(path: Path) -> dict[str, Any]:
        return _measure(path, source, planned, evaluators, prec, wtol, outside)

    measured, new = write_verified(source.base, dst, planned, check, compression=compression,
                                   allow_outside_paths=outside)  # fmt: skip
    raw = sum(RAW_BYTES_PER_JOINT_FRAME * c.joints * c.source_frames for c in source.clips)
    after = animation_bytes(new)
    storage: dict[str, int] = {}
    keys_after: dict[str, int] = {}
    for _, plans, _ in planned:
        for p in plans:
            keys_after[p.path] = keys_after.get(p.path, 0) + p.n_keys
            if p.path == "rotation" and p.n_keys:
                kind = ("float32 (source kept)" if p.source is not None
                        else p.level.name if p.level is not None else p.storage)  # fmt: skip
                storage[kind] = storage.get(kind, 0) + 1
    return {
        "src": str(src),
        "dst": str(dst),
        "precision": prec,
        "shell": d,
        "bytes_before": int(source.input_bytes),
        "bytes_after": int(after),
        "raw_bytes": int(raw),
        "ratio_vs_raw": raw / after if after else float("inf"),
        "ratio_vs_input": source.input_bytes / after if after else float("inf"),
        "keys_before": source.keys_before,
        "keys_after": keys_after,
        "rotation_storage": storage,
        "file_bytes": dst.stat().st_size,
        **measured,
    }


def _measure(
    path: Path,
    source: _Source,
    planned: list[tuple[str | None, list[Plan], np.ndarray]],
    evaluators: list[ShellEvaluator],
    prec: float,
    wtol: float,
    outside: bool,
) -> dict[str, Any]:
    """Read the written file back and measure it against the source; ValueError if over."""
    anims = _gltf.load_animations(path, allow_outside_paths=outside)
    if len(anims) != len(source.clips):
        raise ValueError(f"{path}: {len(anims)} animations written, {len(source.clips)} expected")
    sk = source.skeleton
    worst: tuple[float, dict[str, Any] | None] = (0.0, None)
    errors = []
    for c, (clip, anim, ev) in enumerate(zip(source.clips, anims, evaluators, strict=True)):
        err = ev.summary(ev.errors(local_pose(sk, anim.channels, clip.frames)))
        errors.append(err.errors.reshape(-1))
        if err.max > worst[0] or worst[1] is None:
            name = sk.names[err.joint] or f"node {err.joint}"
            worst = (err.max, {"clip": c, "frame": err.frame, "time": err.time, "joint": name})
        _check_weights(clip, anim, wtol)
        _check_segments(clip, anim)
    every = np.concatenate(errors) if errors else np.zeros(0)
    top = float(np.max(every)) if every.size else 0.0
    if not top <= prec:
        raise ValueError(
            f"the written file's shell error {top:.6g} exceeds the precision {prec:.6g} "
            f"at {worst[1]}: nothing written"
        )
    p99 = float(np.percentile(every, 99.0)) if every.size else 0.0
    return {"max_error": top, "p99_error": p99, "worst": worst[1]}


def _check_weights(clip: _Clip, anim: _gltf.Animation, wtol: float) -> None:
    src = {(ch.node, ch.path): ch for ch in clip.channels if ch.path == "weights"}
    out = {(ch.node, ch.path): ch for ch in anim.channels if ch.path == "weights"}
    for key, ch in src.items():
        a = ch.sample(clip.frames).astype(np.float64)
        b = out[key].sample(clip.frames).astype(np.float64) if key in out else np.zeros_like(a)
        if not np.max(np.abs(a - b)) <= wtol * (1.0 + 1e-6):
            raise ValueError(f"morph weights of node {key[0]} exceed `weights_tolerance`")


def _check_segments(clip: _Clip, anim: _gltf.Animation) -> None:
    """No written rotation segment that skips source frames spans 120 degrees or more."""
    index = {float(np.float32(t)): i for i, t in enumerate(clip.frames)}
    for ch in anim.channels:
        if ch.path != "rotation" or ch.interpolation != "LINEAR" or len(ch.times) < 2:
            continue
        at = np.array([index.get(float(t), -1) for t in ch.times])
        v = ch.values.astype(np.float64)
        angle = sign_aligned_angle(v[:-1], v[1:])
        skips = np.diff(at) > 1
        if np.any(skips & ~(angle < SEGMENT_LIMIT)):
            raise ValueError(f"a new rotation segment of 120 degrees or more on node {ch.node}")
