"""The demo's data, generated with NumPy: a 30-joint skeleton, its walk, a camera that follows it.

The skeleton (:func:`skeleton`): hips, a spine chain, neck, head, arms with
four fingers each, legs with toes. The walk (:func:`walk`): every joint
driven by Euler-angle curves (intrinsic ``"YXZ"``: yaw, pitch, roll, as BVH
``Yrotation Xrotation Zrotation``) built from sinusoids of the gait cycle,
along a winding path. The camera (:func:`camera_keys`): a look-at key every
two seconds, following the walker. :mod:`quatbatch.cli.demo` runs its steps
on them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import quatbatch as qb

SEQ = "YXZ"  # intrinsic yaw, pitch, roll: BVH's Yrotation Xrotation Zrotation
FPS = 120.0  # the walk's frame rate
GAIT_PERIOD = 1.1  # seconds per stride (two steps)
CAMERA_KEY_EVERY = 2.0  # seconds

_L, _R = "Left", "Right"


def skeleton() -> dict[str, Any]:
    """The 30-joint skeleton (meters, y up, facing +z): names, parents, offsets and end sites.

    Joints are in depth-first order (as BVH needs). Returns a dict with
    ``names`` (list of str), ``parents`` (J,), ``offsets`` (J, 3),
    ``end_site_parents`` (E,), ``end_site_offsets`` (E, 3).
    """
    joints: list[tuple[str, str | None, tuple[float, float, float]]] = [
        ("Hips", None, (0.0, 0.0, 0.0)),
        ("Spine", "Hips", (0.0, 0.10, 0.0)),
        ("Spine1", "Spine", (0.0, 0.12, 0.0)),
        ("Spine2", "Spine1", (0.0, 0.12, 0.0)),
        ("Neck", "Spine2", (0.0, 0.16, 0.0)),
        ("Head", "Neck", (0.0, 0.10, 0.0)),
    ]
    ends: list[tuple[str, tuple[float, float, float]]] = [("Head", (0.0, 0.20, 0.0))]
    for side, s in ((_L, 1.0), (_R, -1.0)):
        joints += [
            (f"{side}Shoulder", "Spine2", (s * 0.03, 0.13, 0.0)),
            (f"{side}Arm", f"{side}Shoulder", (s * 0.14, 0.0, 0.0)),
            (f"{side}ForeArm", f"{side}Arm", (s * 0.28, 0.0, 0.0)),
            (f"{side}Hand", f"{side}ForeArm", (s * 0.25, 0.0, 0.0)),
        ]
        for finger, off, tip in (
            ("Thumb", (0.03, -0.01, 0.03), (0.04, 0.0, 0.02)),
            ("Index", (0.09, 0.0, 0.025), (0.07, 0.0, 0.0)),
            ("Middle", (0.095, 0.0, 0.0), (0.08, 0.0, 0.0)),
            ("Pinky", (0.085, 0.0, -0.03), (0.05, 0.0, 0.0)),
        ):
            joints.append((f"{side}Hand{finger}", f"{side}Hand", (s * off[0], off[1], off[2])))
            ends.append((f"{side}Hand{finger}", (s * tip[0], tip[1], tip[2])))
    for side, s in ((_L, 1.0), (_R, -1.0)):
        joints += [
            (f"{side}UpLeg", "Hips", (s * 0.09, -0.05, 0.0)),
            (f"{side}Leg", f"{side}UpLeg", (0.0, -0.42, 0.0)),
            (f"{side}Foot", f"{side}Leg", (0.0, -0.41, 0.0)),
            (f"{side}ToeBase", f"{side}Foot", (0.0, -0.06, 0.13)),
        ]
        ends.append((f"{side}ToeBase", (0.0, 0.0, 0.06)))
    names = [j[0] for j in joints]
    index = {n: i for i, n in enumerate(names)}
    return {
        "names": names,
        "parents": np.array([-1 if p is None else index[p] for _, p, _ in joints]),
        "offsets": np.array([o for _, _, o in joints]),
        "end_site_parents": np.array([index[n] for n, _ in ends]),
        "end_site_offsets": np.array([o for _, o in ends]),
    }


def walk(minutes: float, fps: float = FPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The walk: times (F,), Euler angles (F, 30, 3) in degrees (``SEQ``), hips positions (F, 3).

    The heading turns a full circle a minute (plus a meander), so the hips' yaw
    runs past 360 degrees; the stride length, the arm swing and the head's
    look-around change slowly, so no two strides are the same.
    """
    frames = max(round(minutes * 60.0 * fps), 2)
    t = np.arange(frames) / fps
    phi = 2.0 * np.pi * t / GAIT_PERIOD
    amp = 1.0 + 0.15 * np.sin(2.0 * np.pi * t / 37.0)  # stride length varies
    heading = 6.0 * t + 20.0 * np.sin(2.0 * np.pi * t / 23.0)  # degrees: a turn a minute
    sk = skeleton()
    index = {n: i for i, n in enumerate(sk["names"])}
    e = np.zeros((frames, len(index), 3))  # (yaw about y, pitch about x, roll about z)

    def put(name: str, yaw: Any = 0.0, pitch: Any = 0.0, roll: Any = 0.0) -> None:
        e[:, index[name]] = np.stack(np.broadcast_arrays(yaw, pitch, roll, t)[:3], axis=-1)

    s1, s2 = np.sin(phi), np.sin(2.0 * phi)
    put("Hips", heading + 5.0 * s1, 2.0 + 3.0 * s2, 4.0 * s1)
    for k, name in enumerate(("Spine", "Spine1", "Spine2")):
        put(name, -(2.0 + k) * s1, 1.0 + 1.5 * s2, -1.5 * s1)
    put("Neck", 2.0 * s1, -2.0 - s2, 0.5 * s1)
    look = 25.0 * np.sin(2.0 * np.pi * t / 9.0) ** 3
    put("Head", 3.0 * s1 + look, -3.0 + 4.0 * np.sin(2.0 * np.pi * t / 13.0), 2.0 * np.sin(phi / 2))
    for side, s, ph in ((_L, 1.0, phi), (_R, -1.0, phi + np.pi)):
        sw = np.sin(ph)
        put(f"{side}Shoulder", 0.0, 2.0 * sw, s * (4.0 + 2.0 * s2))
        put(f"{side}Arm", s * 5.0, 22.0 * amp * sw, -s * 75.0)
        put(f"{side}ForeArm", -s * (20.0 + 12.0 * (1.0 + np.sin(ph - 0.4))), 0.0, 0.0)
        put(f"{side}Hand", 0.0, 5.0 * sw, -s * (10.0 + 5.0 * np.sin(ph + 1.0)))
        curl = 25.0 + 8.0 * np.sin(2.0 * ph + 0.3)
        put(f"{side}HandThumb", -s * 30.0, 10.0, -s * 0.5 * curl)
        for k, finger in enumerate(("Index", "Middle", "Pinky")):
            put(f"{side}Hand{finger}", 0.0, 0.0, -s * (curl + 6.0 * k))
        put(f"{side}UpLeg", s * 3.0 * sw, -5.0 - 25.0 * amp * sw, s * 2.0)
        put(f"{side}Leg", 0.0, 5.0 + 30.0 * amp * (1.0 + np.sin(ph - 1.2)), 0.0)
        put(f"{side}Foot", 0.0, 10.0 * np.sin(ph + 0.5), 0.0)
        put(f"{side}ToeBase", 0.0, 10.0 + 10.0 * np.sin(ph + 2.0), 0.0)
    speed = 1.3 * amp
    h = np.radians(heading)
    step = speed / fps
    x = np.cumsum(step * np.sin(h)) - step[0] * np.sin(h[0])
    z = np.cumsum(step * np.cos(h)) - step[0] * np.cos(h[0])
    y = 0.96 + 0.02 * np.cos(2.0 * phi)
    return t, e, np.stack([x, y, z], axis=-1)


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) turning a glTF camera (looking down -z, y up) from eye to target."""
    back = eye - target
    back /= np.linalg.norm(back, axis=-1, keepdims=True)
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right, axis=-1, keepdims=True)
    up = np.cross(back, right)
    return qb.from_matrix(np.stack([right, up, back], axis=-1))


def camera_keys(
    times: np.ndarray, hips: np.ndarray, euler: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A follow camera keyed every CAMERA_KEY_EVERY seconds: key times, positions, rotations."""
    every = round(CAMERA_KEY_EVERY * FPS)
    idx = np.arange(0, times.shape[0], every)
    if idx[-1] != times.shape[0] - 1:
        idx = np.append(idx, times.shape[0] - 1)
    h = np.radians(euler[idx, 0, 0])
    forward = np.stack([np.sin(h), 0.0 * h, np.cos(h)], axis=-1)
    side = np.stack([np.cos(h), 0.0 * h, -np.sin(h)], axis=-1)
    eye = hips[idx] - 3.5 * forward - 1.2 * side + [0.0, 0.7, 0.0]
    target = hips[idx] + 1.0 * forward + [0.0, 0.2, 0.0]
    return times[idx], eye, look_at(eye, target)
