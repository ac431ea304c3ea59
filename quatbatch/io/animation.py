"""Whole animations resampled and reduced: lists of glTF animations, and BVH motions.

* :func:`resample_animations`: every glTF channel sampled at a frame rate
  (cubic splines exactly), LINEAR afterwards (STEP stays STEP).
* :func:`resample_motion`: a BVH motion at another frame rate (rotations by
  slerp, positions linearly).
* :func:`reduce_animations`: keyframe reduction of the LINEAR rotation
  channels, each by :func:`reduce_and_measure`: checked and measured on the
  keys as a reader decodes them from the file.

The command line's ``resample`` and ``reduce`` call these.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import angle_between, normalize, reduce_keys, sample
from .._validate import nonnegative_number, positive_number
from ..storage import as_stored
from ..tracks import frame_count, frame_times
from . import gltf
from .bvh import Motion

__all__ = [
    "BakeStats",
    "reduce_and_measure",
    "reduce_animations",
    "resample_animations",
    "resample_motion",
]


@dataclass
class BakeStats:
    """What :func:`resample_animations` or :func:`reduce_animations` did.

    Attributes
    ----------
    keys_before, keys_after : int
        Keys of the channels changed (all channels for a resample), before and after.
    changed : int
        Channels changed (reduced rotation channels; every channel for a resample).
    error : float
        The reduction's largest rotation error in degrees, on the stored keys.
    kinds : dict of str to int
        Resample: channels of each interpolation sampled and now LINEAR.
        Reduce: channels left unchanged, by kind (``"translation"``, ``"STEP
        rotation"``, ``"short rotation"``...).
    """

    keys_before: int = 0
    keys_after: int = 0
    changed: int = 0
    error: float = 0.0
    kinds: dict[str, int] = field(default_factory=dict)


def reduce_and_measure(
    times: np.ndarray, values: np.ndarray, tolerance: float, *, quantize: str | None = None
) -> tuple[np.ndarray, float]:
    """Kept key indices for a LINEAR rotation track, and the max error in degrees.

    The keys are checked as a reader decodes them from a glTF file: float32
    times, and float32 or normalized-integer values (``quantize``); the error
    is measured the same way, at every original key time.

    Parameters
    ----------
    times : ndarray, shape (K,)
        Key times, strictly increasing.
    values : ndarray, shape (K, 4)
        Rotation keys ``(w, x, y, z)``.
    tolerance : float
        Largest rotation error allowed, in degrees.
    quantize : {None, "int16", "int8"}, optional
        How the file stores the rotation keys (default float32).

    Returns
    -------
    indices : ndarray of int, shape (M,)
        The kept keys (the first and the last among them).
    error : float
        The largest angle, in degrees, between the stored kept keys sampled
        at every original key time and the original keys.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.animation import reduce_and_measure
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> q = qb.from_rotvec(np.outer(t, [0.0, 0.0, 1.0]))   # a steady turn: 2 keys suffice
    >>> idx, err = reduce_and_measure(t, q, 0.01)
    >>> idx.tolist(), err < 0.01
    ([0, 10], True)
    """
    storage = quantize or "float32"
    idx = reduce_keys(times, values, tolerance, degrees=True, storage=storage)
    stored_times = np.asarray(times, dtype=np.float32).astype(np.float64)
    back = sample(stored_times[idx], as_stored(np.asarray(values)[idx], storage), times)
    if back.size == 0:
        return idx, 0.0
    return idx, float(np.degrees(np.max(angle_between(back, normalize(values)))))


def resample_animations(
    animations: list[gltf.Animation], fps: float
) -> tuple[list[gltf.Animation], BakeStats]:
    """Every channel sampled at ``fps`` from its first key, its last key kept.

    Cubic splines are sampled exactly and become LINEAR; STEP channels stay
    STEP; a channel with one key is kept as it is.

    Parameters
    ----------
    animations : list of quatbatch.io.gltf.Animation
    fps : float
        Frames per second, positive.

    Returns
    -------
    animations : list of quatbatch.io.gltf.Animation
    stats : BakeStats
        The keys before and after, and (``kinds``) how many channels of each
        interpolation were sampled into LINEAR ones.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io import gltf
    >>> from quatbatch.io.animation import resample_animations
    >>> ch = gltf.Channel(0, "a", "translation", "LINEAR", [0.0, 1.0], [[0, 0, 0], [2, 0, 0]])
    >>> [anim], stats = resample_animations([gltf.Animation("move", [ch])], 4.0)
    >>> anim.channels[0].values[:, 0].tolist(), stats.keys_before, stats.keys_after
    ([0.0, 0.5, 1.0, 1.5, 2.0], 2, 5)
    """
    rate = positive_number(fps, "fps")
    stats = BakeStats()
    out = []
    for anim in animations:
        channels = []
        for ch in anim.channels:
            stats.keys_before += len(ch.times)
            stats.changed += 1
            t = np.asarray(ch.times, dtype=np.float64)
            if t.shape[0] < 2:
                channels.append(ch)
                stats.keys_after += 1
                continue
            new_t = frame_times(float(t[0]), float(t[-1]), rate)
            interp = "STEP" if ch.interpolation == "STEP" else "LINEAR"
            if ch.interpolation != interp:
                stats.kinds[ch.interpolation] = stats.kinds.get(ch.interpolation, 0) + 1
            channels.append(
                gltf.Channel(ch.node, ch.node_name, ch.path, interp, new_t, ch.sample(new_t))
            )
            stats.keys_after += len(new_t)
        out.append(gltf.Animation(anim.name, channels))
    return out, stats


def resample_motion(motion: Motion, fps: float) -> Motion:
    """The motion at ``fps``: rotations by slerp, positions linearly, to the last whole frame.

    Parameters
    ----------
    motion : quatbatch.io.bvh.Motion
        At least two frames.
    fps : float
        Frames per second, positive.

    Returns
    -------
    quatbatch.io.bvh.Motion
        The same skeleton and channels with frame time ``1 / fps``; the clip
        ends at the last whole frame at or before the last original frame.

    Raises
    ------
    ValueError
        A motion with fewer than two frames.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io.bvh import Motion
    >>> from quatbatch.io.animation import resample_motion
    >>> m = Motion(["Hips"], [-1], [[0, 0, 0]], [["Zrotation"]], 0.5,
    ...            [[[0.0, 0, 0]], [[20.0, 0, 0]], [[40.0, 0, 0]]], np.zeros((3, 1, 3)))
    >>> resample_motion(m, 4.0).euler[:, 0, 0].round(9).tolist()
    [0.0, 10.0, 20.0, 30.0, 40.0]
    """
    rate = positive_number(fps, "fps")
    if motion.n_frames < 2:
        raise ValueError(f"{motion.n_frames} frame(s): nothing to resample")
    old_t = np.arange(motion.n_frames) * motion.frame_time
    new_t = np.arange(frame_count(float(old_t[-1]), rate)) / rate  # the last ones clamp
    rot = sample(old_t, motion.rotations, new_t)  # slerp per segment
    u = np.clip(new_t / motion.frame_time, 0.0, motion.n_frames - 1)
    i = np.minimum(np.floor(u).astype(np.intp), motion.n_frames - 2)
    w = (u - i)[:, None, None]
    pos = (1.0 - w) * motion.positions[i] + w * motion.positions[i + 1]
    return Motion.from_rotations(
        motion.names, motion.parents, motion.offsets, motion.channels, 1.0 / rate, rot, pos,
        motion.end_site_parents, motion.end_site_offsets,
    )  # fmt: skip


def reduce_animations(
    animations: list[gltf.Animation], tolerance: float, *, quantize: str | None = None
) -> tuple[list[gltf.Animation], BakeStats]:
    """Keyframe reduction of every LINEAR rotation channel of three keys or more.

    Each such channel keeps the keys of :func:`reduce_and_measure`; the other
    channels are kept as they are.

    Parameters
    ----------
    animations : list of quatbatch.io.gltf.Animation
    tolerance : float
        Largest rotation error allowed, in degrees.
    quantize : {None, "int16", "int8"}, optional
        How the file will store the rotation keys.

    Returns
    -------
    animations : list of quatbatch.io.gltf.Animation
    stats : BakeStats
        Keys before and after in the reduced channels, their number, the
        largest error measured, and (``kinds``) the channels left unchanged.

    Examples
    --------
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io import gltf
    >>> from quatbatch.io.animation import reduce_animations
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> q = qb.from_rotvec(np.outer(t, [0.0, 0.0, 1.0]))
    >>> ch = gltf.Channel(0, "a", "rotation", "LINEAR", t, q)
    >>> [anim], stats = reduce_animations([gltf.Animation("turn", [ch])], 0.01)
    >>> len(anim.channels[0].times), stats.keys_before, stats.changed
    (2, 11, 1)
    """
    nonnegative_number(tolerance, "tolerance")  # also when no channel is reduced
    stats = BakeStats()
    out = []
    for anim in animations:
        channels = []
        for ch in anim.channels:
            if ch.path != "rotation" or ch.interpolation != "LINEAR" or len(ch.times) < 3:
                label = ch.path if ch.path != "rotation" else f"{ch.interpolation} rotation"
                if ch.path == "rotation" and ch.interpolation == "LINEAR":
                    label = "short rotation"
                stats.kinds[label] = stats.kinds.get(label, 0) + 1
                channels.append(ch)
                continue
            t = np.asarray(ch.times, dtype=np.float64)
            idx, err = reduce_and_measure(t, ch.values, tolerance, quantize=quantize)
            stats.error = max(stats.error, err)
            stats.keys_before += len(t)
            stats.keys_after += len(idx)
            stats.changed += 1
            channels.append(gltf.Channel(ch.node, ch.node_name, ch.path, "LINEAR",
                                         ch.times[idx], ch.values[idx]))  # fmt: skip
        out.append(gltf.Animation(anim.name, channels))
    return out, stats
