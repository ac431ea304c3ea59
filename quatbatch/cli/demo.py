"""``quatbatch demo``: the main job, on built-in data: a walk converted, resampled, reduced.

Run ``quatbatch demo`` (``make demo`` sets up a virtual environment and runs
it); no arguments are needed. The data is generated here with NumPy: a
skeleton of 30 joints (hips, a spine chain, neck, head, arms with four fingers
each, legs with toes) walking along a winding path for a few minutes at
120 fps, every joint driven by Euler-angle curves (intrinsic ``"YXZ"``: yaw, pitch, roll, as BVH
``Yrotation Xrotation Zrotation``) built from sinusoids of the gait cycle, and
a keyframed camera that follows the walker (a look-at key every two seconds).

The steps: Euler curves to quaternions; the camera keys sampled at 120 fps
(slerp, and squad); the walk resampled to 30 fps (slerp per joint); keyframe
reduction at 0.5 degrees; forward kinematics; quaternions back to Euler angles
for the BVH; a ``.glb`` (viewable in any glTF viewer: a stick figure and the
camera) and a ``.bvh`` written to the output folder (``./demo-out`` by
default; the demo replaces its own two files there) and read back. Each step
prints its size, its first-call time (which includes the JIT compilation, or
the load from Numba's on-disk cache), its best time and throughput, next to
scipy doing the same step (``Rotation.from_euler`` per joint, ``Slerp`` per
track, a per-joint forward-kinematics loop) and the largest difference between
the two results; without scipy that column is skipped, with a note.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import quatbatch as qb
from quatbatch.tracks import frame_count

SEQ = "YXZ"
FPS = 120.0
OUT_FPS = 30.0
TOLERANCE_DEG = 0.5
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


def camera_keys(times: np.ndarray, hips: np.ndarray, euler: np.ndarray):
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


# --------------------------------------------------------------------------- timing and printing


def _timed(func: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    """(first-call time, best time of the next ``repeat`` calls, result)."""
    t0 = time.perf_counter()
    out = func()
    first = time.perf_counter() - t0
    best = first
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        best = min(best, time.perf_counter() - t0)
    return first, best, out


def _canon(q: np.ndarray) -> np.ndarray:
    return qb.canonicalize(np.asarray(q, dtype=np.float64))


def _ms(t: float) -> str:
    return f"{1e3 * t:.1f} ms" if t < 10 else f"{t:.1f} s"


def _size(n: int) -> str:
    units = [(1 << 20, "MB"), (1 << 10, "KB")]
    for scale, unit in units:
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


class _Report:
    """The step table: size, first call, best time, throughput, scipy, speed-up, difference."""

    def __init__(self, scipy: bool) -> None:
        self.scipy = scipy
        head = f"{'step':<34}{'size':>17}{'1st call':>10}{'best':>10}{'items/s':>9}"
        if scipy:
            head += f"{'scipy':>10}{'speed-up':>9}{'max diff':>10}"
        print(head)
        print("-" * len(head))

    def row(
        self,
        name: str,
        size: str,
        n: int,
        first: float,
        best: float,
        ref_time: float | None = None,
        diff: float | None = None,
    ) -> None:
        rate = n / best if best > 0 else float("inf")
        line = f"{name:<34}{size:>17}{_ms(first):>10}{_ms(best):>10}{rate / 1e6:>8.1f}M"
        if self.scipy:
            if ref_time is None:
                line += f"{'-':>10}{'':>9}{'':>10}"
            else:
                line += f"{_ms(ref_time):>10}{ref_time / best:>8.1f}x{diff:>10.1e}"
        print(line, flush=True)


# --------------------------------------------------------------------------- the job


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch demo``."""
    parser.add_argument(
        "--out",
        default="demo-out",
        metavar="DIR",
        help="output folder for walk.glb and walk.bvh (default ./demo-out)",
    )
    parser.add_argument(
        "--minutes",
        type=float,
        default=3.0,
        metavar="M",
        help="length of the walk in minutes (default 3: 21,600 frames)",
    )
    parser.add_argument("--no-scipy", action="store_true",
                        help="skip the scipy column even when scipy is installed")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Run the demo with parsed options (``out``, ``minutes``, ``no_scipy``); the exit status."""
    from quatbatch.io import bvh, gltf
    from quatbatch.io.skeleton import scene_nodes

    start = time.perf_counter()
    if not (np.isfinite(args.minutes) and args.minutes >= 0.01):
        print(
            f"quatbatch demo: error: --minutes must be at least 0.01 (0.6 s), got {args.minutes}",
            file=sys.stderr,
        )
        return 2
    Rotation = Slerp = None
    if not args.no_scipy:
        try:
            from scipy.spatial.transform import Rotation, Slerp
        except ImportError:
            pass
    have_scipy = Rotation is not None
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)

    t_build0 = time.perf_counter()
    sk = skeleton()
    times, euler, hips = walk(args.minutes)
    t_build = time.perf_counter() - t_build0
    f, j = euler.shape[:2]
    parents, offsets = sk["parents"], sk["offsets"]
    print(
        f"quatbatch {qb.__version__} demo: a procedural walk, {j} joints, "
        f"{args.minutes:g} minutes at {FPS:g} fps ({f:,} frames, {f * j:,} joint rotations), "
        f"float64; Euler sequence {SEQ!r} (intrinsic yaw, pitch, roll)"
    )
    if not have_scipy:
        print("(scipy is not installed" if not args.no_scipy else "(--no-scipy",
              end=": the side-by-side scipy column is skipped)\n")  # fmt: skip
    print()
    rep = _Report(have_scipy)
    rep.row("build the walk (NumPy curves)", f"{f * j:,} angles", f * j, t_build, t_build)

    # 1. Euler -> quaternions.
    first, best, rot = _timed(lambda: qb.from_euler(euler, SEQ, degrees=True), 2)
    ref_t = diff = None
    if have_scipy:
        t0 = time.perf_counter()
        ref = np.stack([Rotation.from_euler(SEQ, euler[:, k], degrees=True)
                        .as_quat(scalar_first=True) for k in range(j)], axis=1)  # fmt: skip
        ref_t = time.perf_counter() - t0
        diff = float(np.max(np.abs(_canon(rot) - _canon(ref))))
    rep.row(f"Euler {SEQ} -> quaternion", f"{f * j:,} rot", f * j, first, best, ref_t, diff)

    # 2. The keyframed camera, sampled at every frame.
    key_t, key_pos, key_rot = camera_keys(times, hips, euler)
    first, best, cam = _timed(lambda: qb.sample(key_t, key_rot, times), 2)
    ref_t = diff = None
    if have_scipy:
        t0 = time.perf_counter()
        ref = Slerp(key_t, Rotation.from_quat(key_rot, scalar_first=True))(times)
        ref_t = time.perf_counter() - t0
        diff = float(np.max(np.abs(_canon(cam) - _canon(ref.as_quat(scalar_first=True)))))
    rep.row(f"camera: {len(key_t)} keys, slerp at 120 fps", f"{f:,} rot", f, first, best,
            ref_t, diff)  # fmt: skip
    first, best, cam_squad = _timed(
        lambda: qb.sample(key_t, key_rot, times, interpolation="squad"), 2
    )
    rep.row("camera: squad at 120 fps", f"{f:,} rot", f, first, best)

    # 3. Resample the walk to 30 fps (uniform frames, for the BVH).
    n30 = frame_count(float(times[-1]), OUT_FPS)
    t30 = np.arange(n30) / OUT_FPS
    first, best, (_, rot30) = _timed(lambda: qb.resample(times, rot, t=t30), 2)
    ref_t = diff = None
    if have_scipy:
        t0 = time.perf_counter()
        ref = np.stack([Slerp(times, Rotation.from_quat(rot[:, k], scalar_first=True))(t30)
                        .as_quat(scalar_first=True) for k in range(j)], axis=1)  # fmt: skip
        ref_t = time.perf_counter() - t0
        diff = float(np.max(np.abs(_canon(rot30) - _canon(ref))))
    rep.row(f"resample to {OUT_FPS:g} fps (slerp)", f"{n30 * j:,} rot", n30 * j, first, best,
            ref_t, diff)  # fmt: skip
    hips30 = np.stack([np.interp(t30, times, hips[:, c]) for c in range(3)], axis=-1)

    # 4. Keyframe reduction, per joint.
    def reduce() -> list[np.ndarray]:
        return [qb.reduce_keys(t30, rot30[:, k], TOLERANCE_DEG, degrees=True, storage="float32")
                for k in range(j)]  # fmt: skip  (checked on the float32 keys the .glb holds)

    first, best, kept = _timed(reduce, 1)
    n_kept = sum(len(k) for k in kept)
    err = max(
        float(np.max(qb.angle_between(qb.sample(t30[k], rot30[k, i], t30), rot30[:, i])))
        for i, k in enumerate(kept)
    )
    rep.row(f"reduce keys at {TOLERANCE_DEG:g} deg", f"{n30 * j:,} keys", n30 * j, first, best)

    # 5. Forward kinematics on the 120 fps walk.
    first, best, (glob_rot, glob_pos) = _timed(
        lambda: qb.forward_kinematics(rot, parents, offsets=offsets, root_positions=hips), 2
    )
    ref_t = diff = None
    if have_scipy:
        t0 = time.perf_counter()
        world: list[Any] = [None] * j
        ref_pos = np.empty((f, j, 3))
        for k in range(j):
            local = Rotation.from_quat(rot[:, k], scalar_first=True)
            p = int(parents[k])
            if p < 0:
                world[k], ref_pos[:, k] = local, hips + offsets[k]
            else:
                world[k] = world[p] * local
                ref_pos[:, k] = ref_pos[:, p] + world[p].apply(offsets[k])
        ref_t = time.perf_counter() - t0
        diff = float(np.max(np.abs(glob_pos - ref_pos)))
        ref_rot = np.stack([w.as_quat(scalar_first=True) for w in world], axis=1)
        diff = max(diff, float(np.max(np.abs(_canon(glob_rot) - _canon(ref_rot)))))
    rep.row("forward kinematics (120 fps)", f"{f * j:,} joints", f * j, first, best, ref_t, diff)

    # 6. Back to Euler angles for the BVH.
    first, best, euler30 = _timed(lambda: qb.to_euler(rot30, SEQ, degrees=True), 2)
    ref_t = diff = None
    if have_scipy:
        t0 = time.perf_counter()
        ref = np.stack([Rotation.from_quat(rot30[:, k], scalar_first=True)
                        .as_euler(SEQ, degrees=True) for k in range(j)], axis=1)  # fmt: skip
        ref_t = time.perf_counter() - t0
        back = qb.from_euler(ref, SEQ, degrees=True)
        diff = float(np.max(np.abs(_canon(qb.from_euler(euler30, SEQ, degrees=True))
                                   - _canon(back))))  # fmt: skip
    rep.row(f"quaternion -> Euler {SEQ} (30 fps)", f"{n30 * j:,} rot", n30 * j, first, best,
            ref_t, diff)  # fmt: skip

    # 7. Write the files.
    channels = [["Xposition", "Yposition", "Zposition"] if p < 0 else [] for p in parents]
    channels = [c + [f"{a}rotation" for a in SEQ] for c in channels]
    pos30 = np.broadcast_to(offsets, (n30, j, 3)).copy()
    pos30[:, 0] = hips30
    motion = bvh.Motion.from_rotations(
        sk["names"], parents, offsets, channels, 1.0 / OUT_FPS, rot30, pos30,
        sk["end_site_parents"], sk["end_site_offsets"],
    )  # fmt: skip
    bvh_path = out_dir / "walk.bvh"
    t0 = time.perf_counter()
    bvh.save(bvh_path, motion)
    t_bvh = time.perf_counter() - t0
    rep.row(f"write {bvh_path.name}", _size(bvh_path.stat().st_size), n30 * j, t_bvh, t_bvh)

    glb_path = out_dir / "walk.glb"
    glb_note = None
    try:
        t0 = time.perf_counter()
        nodes = scene_nodes(motion)  # the joints, then the end sites
        cam_node = len(nodes)
        nodes.append(gltf.Node("FollowCamera", -1, translation=key_pos[0], rotation=key_rot[0],
                               camera={"type": "perspective",
                                       "perspective": {"yfov": 0.8, "znear": 0.05}}))  # fmt: skip
        chans = [gltf.Channel(i, sk["names"][i], "rotation", "LINEAR", t30[k], rot30[k, i])
                 for i, k in enumerate(kept)]  # fmt: skip
        chans.append(gltf.Channel(0, "Hips", "translation", "LINEAR", t30, hips30))
        chans.append(gltf.Channel(cam_node, "FollowCamera", "rotation", "LINEAR", key_t, key_rot))
        chans.append(gltf.Channel(cam_node, "FollowCamera", "translation", "LINEAR", key_t,
                                  key_pos))  # fmt: skip
        gltf.save_scene(glb_path, nodes, [gltf.Animation("walk", chans)])
        t_glb = time.perf_counter() - t0
        rep.row(f"write {glb_path.name} (reduced keys)", _size(glb_path.stat().st_size),
                n_kept, t_glb, t_glb)  # fmt: skip
    except ImportError as exc:
        glb_note = f"{glb_path.name} skipped: {exc}"

    # What the steps found, and the files read back.
    print()
    print(f"keys after reduction at {TOLERANCE_DEG:g} deg: {n_kept:,} of {n30 * j:,} "
          f"({100.0 * n_kept / (n30 * j):.1f}%); measured max error "
          f"{np.degrees(err):.4f} deg (the kept keys resampled at every 30 fps frame)")  # fmt: skip
    lin = np.degrees(qb.angle_between(cam[1:], cam[:-1])) * FPS
    smooth = np.degrees(qb.angle_between(cam_squad[1:], cam_squad[:-1])) * FPS
    print(
        f"camera angular speed: slerp {lin.min():.1f}..{lin.max():.1f} deg/s, constant within "
        f"each key interval and jumping by up to {np.abs(np.diff(lin)).max():.2f} deg/s at a key; "
        f"squad {smooth.min():.1f}..{smooth.max():.1f} deg/s, changing by at most "
        f"{np.abs(np.diff(smooth)).max():.2f} deg/s from one frame to the next"
    )
    feet = [sk["names"].index(n) for n in ("LeftToeBase", "RightToeBase")]
    travelled = float(np.sum(np.linalg.norm(np.diff(hips[:, [0, 2]], axis=0), axis=1)))
    print(f"forward kinematics: the walker covers {travelled:.0f} m; toes between "
          f"{glob_pos[:, feet, 1].min():.3f} and {glob_pos[:, feet, 1].max():.3f} m above "
          f"the ground; hips yaw reaches {euler[:, 0, 0].max():.0f} deg")  # fmt: skip
    again = bvh.load(bvh_path)
    bvh_err = float(np.degrees(np.max(qb.angle_between(again.rotations, rot30))))
    print(f"{bvh_path}: {again.n_joints} joints, {again.n_frames:,} frames at "
          f"{again.fps:g} fps; max rotation error read back {bvh_err:.1e} deg")  # fmt: skip
    if glb_note is None:
        [anim] = gltf.load_animations(glb_path)
        back = np.stack([anim.channels[i].sample(t30).astype(np.float64) for i in range(j)],
                        axis=1)  # fmt: skip
        glb_err = float(np.degrees(np.max(qb.angle_between(back, rot30))))
        print(f"{glb_path}: {len(anim.channels)} channels ({j} joints, the hips' path, the "
              f"camera); max rotation error read back {glb_err:.4f} deg at 30 fps "
              f"(reduction + float32)")  # fmt: skip
    else:
        print(glb_note)
    print(f"\nfirst call = JIT compile (or load from Numba's cache) + one run; best of 2-3 runs; "
          f"scipy timed once. Total {time.perf_counter() - start:.1f} s.")  # fmt: skip
    return 0

