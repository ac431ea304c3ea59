"""The lecture's use case: play back a keyframed camera orientation at 60 fps
==========================================================================

A few camera keys are authored as fixed (extrinsic "xyz") angles, as in the
lecture's slide "linearly interpolating fixed angles from (0,90,0) to
(90,0,90)", and stored as quaternions. Playback samples the track at 60 fps
with ``quatbatch.sample``: slerp per segment (glTF LINEAR) and the smooth squad
spline. Next to it, the naive way: interpolate the three Euler angles linearly
and convert every frame. The rotation angle from one frame to the next shows
the difference: slerp turns the camera by the same angle every frame of a
segment; the Euler interpolation speeds up and slows down (and takes a longer
path), most of all near gimbal lock (the middle angle at 90°).

The keys travel the way a game's would (the lecture: "export all of the
keyframed camera/object quaternion rotations"): written to a glTF 2.0 file
with ``quatbatch.io.gltf.save_scene`` as a camera node's LINEAR rotation
channel, then read back with ``load_animations`` and played from the file.

Run: ``python examples/camera_playback.py [FILE.gltf]`` (a second or two; needs the
``[gltf]`` extra for writing; no plotting).
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import quatbatch as qb
from quatbatch.io.gltf import Animation, Channel, Node, load_animations, save_scene

FPS = 60
SEQ = "xyz"  # fixed angles: the lecture's (90, 0, 90) is the quaternion (0.5, 0.5, 0.5, 0.5)
key_times = np.array([0.0, 1.0, 2.0, 3.5])
key_angles = np.array(  # degrees about the fixed x, y, z axes
    [
        [0.0, 0.0, 0.0],
        [0.0, 90.0, 0.0],
        [90.0, 0.0, 90.0],
        [30.0, -20.0, 150.0],
    ]
)
authored = qb.from_euler(key_angles, SEQ, degrees=True)

# Export: a camera node with the keys as its LINEAR rotation channel, in a glTF file.
scratch = tempfile.TemporaryDirectory()  # removed at exit; pass a path to keep the file
path = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(scratch.name) / "camera.gltf"
camera = Node("camera", camera={"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}})
track = Channel(0, "camera", "rotation", "LINEAR", key_times, authored)
save_scene(path, [camera], [Animation("camera path", [track])], bones=False)

# Playback reads the file: the channel's keys are float32 as stored, scalar first.
[animation] = load_animations(path)
[channel] = animation.channels
key_times, keys = channel.times.astype(np.float64), channel.values.astype(np.float64)
print(f"wrote and read {path.name}: '{animation.name}', {channel.path} of node "
      f"'{channel.node_name}', {channel.interpolation}, {len(keys)} keys; "
      f"max |stored - authored| = {np.abs(keys - authored).max():.1e} (float32)")


def rotation_angle(p, q):
    """Degrees between rotations p and q: 4 atan2(|p - q|, |p + q|) after sign alignment."""
    q = np.where(np.sum(p * q, axis=-1, keepdims=True) < 0, -q, q)
    return np.degrees(
        4 * np.arctan2(np.linalg.norm(p - q, axis=-1), np.linalg.norm(p + q, axis=-1))
    )


# 60 fps playback: frames at i / 60 s through the last key; glTF LINEAR = slerp on the short arc.
frames, slerp = qb.resample(key_times, keys, fps=FPS)
squad = qb.sample(key_times, keys, frames, interpolation="squad")  # C1 through the keys

# Naive Euler interpolation: lerp the angle triples between keys, convert each frame.
euler_angles = np.stack([np.interp(frames, key_times, key_angles[:, i]) for i in range(3)], -1)
euler = qb.from_euler(euler_angles, SEQ, degrees=True)

print(f"Camera track: {len(keys)} keys, played at {FPS} fps ({len(frames)} frames)")
for t, a, q in zip(key_times, key_angles, keys, strict=True):
    print(f"  t = {t:3.1f} s  fixed angles {a} deg  ->  q = {np.round(q, 4)}")

print("\nRotation per frame (degrees), per segment:")
print(f"{'segment':>26} | {'slerp min..max':>15} | {'squad min..max':>15} | "
      f"{'Euler lerp min..max':>19} {'max/min':>7} | {'path: slerp':>11} {'Euler':>7}")  # fmt: skip
for s in range(len(keys) - 1):
    inside = (frames >= key_times[s]) & (frames <= key_times[s + 1])
    steps = {
        name: rotation_angle(curve[inside][1:], curve[inside][:-1])
        for name, curve in (("slerp", slerp), ("squad", squad), ("euler", euler))
    }
    label = f"{key_angles[s].astype(int)}->{key_angles[s + 1].astype(int)}"
    e = steps["euler"]
    print(
        f"{label:>26} | {steps['slerp'].min():6.3f}..{steps['slerp'].max():6.3f} | "
        f"{steps['squad'].min():6.3f}..{steps['squad'].max():6.3f} | "
        f"{e.min():8.3f}..{e.max():8.3f} {e.max() / e.min():7.2f} | "
        f"{steps['slerp'].sum():10.2f}° {e.sum():6.2f}°"
    )

# Frame by frame through the lecture's segment (every 6th frame: 0.1 s apart).
s = 1
inside = np.flatnonzero((frames >= key_times[s]) & (frames <= key_times[s + 1]))
print(f"\nThe lecture's segment {key_angles[s]} -> {key_angles[s + 1]}, every 6th frame:")
print(f"{'t (s)':>6} {'slerp step':>11} {'Euler step':>11}   {'Euler-lerp angles (deg)':>26}")
for i in inside[1::6]:
    print(
        f"{frames[i]:6.3f} {rotation_angle(slerp[i], slerp[i - 1]):10.3f}° "
        f"{rotation_angle(euler[i], euler[i - 1]):10.3f}°   {np.round(euler_angles[i], 1)}"
    )
print(
    "\nSlerp: equal steps within each segment (the shortest arc at constant speed), with a"
    "\nspeed change at the keys; squad: smooth through the keys. Euler lerp: unequal steps."
)
