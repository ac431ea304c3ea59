"""``quatbatch demo``: the main job, on built-in data: a walk converted, resampled, reduced.

Run ``quatbatch demo`` (``make demo`` sets up a virtual environment and runs
it); no arguments are needed. The data is generated with NumPy
(:mod:`quatbatch.cli.demo_data`): a skeleton of 30 joints (hips, a spine
chain, neck, head, arms with four fingers each, legs with toes) walking along
a winding path for a few minutes at 120 fps, every joint driven by Euler-angle
curves (intrinsic ``"YXZ"``: yaw, pitch, roll, as BVH
``Yrotation Xrotation Zrotation``) built from sinusoids of the gait cycle, and
a keyframed camera that follows the walker (a look-at key every two seconds).

The steps (:data:`STEPS`, in order): Euler curves to quaternions; the camera
keys sampled at 120 fps (slerp, and squad); the walk resampled to 30 fps
(slerp per joint); keyframe reduction at 0.5 degrees; forward kinematics;
quaternions back to Euler angles for the BVH; a ``.bvh`` and a ``.glb``
(viewable in any glTF viewer: a stick figure and the camera) written to the
output folder (``./demo-out`` by default; the demo replaces its own two files
there) and read back. Each step is a short function of the shared
:class:`Demo` that returns its row of the table (:class:`Row`): its size, its
first-call time (which includes the JIT compilation, or the load from Numba's
on-disk cache), its best time and throughput, next to scipy doing the same step
(``Rotation.from_euler`` per joint, ``Slerp`` per track, a per-joint
forward-kinematics loop) and the largest difference between the two results;
without scipy that column is skipped, with a note. What the steps found
(:data:`FINDINGS`) is printed below the table.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import quatbatch as qb
from quatbatch.cli import _options
from quatbatch.cli.demo_data import FPS, SEQ, camera_keys, skeleton, walk
from quatbatch.storage import as_stored
from quatbatch.tracks import frame_count

OUT_FPS = 30.0
TOLERANCE_DEG = 0.5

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


def _once(func: Callable[[], Any]) -> tuple[float, Any]:
    """(time, result) of one call: how scipy's side of a step is timed."""
    t0 = time.perf_counter()
    out = func()
    return time.perf_counter() - t0, out


def _canon(q: np.ndarray) -> np.ndarray:
    return qb.canonicalize(np.asarray(q, dtype=np.float64))


def _max_diff(ours: np.ndarray, ref: np.ndarray) -> float:
    """The largest component difference of two quaternion arrays, as rotations (``w >= 0``)."""
    return float(np.max(np.abs(_canon(ours) - _canon(ref))))


def _ms(t: float) -> str:
    return f"{1e3 * t:.1f} ms" if t < 10 else f"{t:.1f} s"


def _size(n: int) -> str:
    units = [(1 << 20, "MB"), (1 << 10, "KB")]
    for scale, unit in units:
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


@dataclass
class Row:
    """One step's figures: its label, size, item count and times, and scipy's when it has some.

    ``first`` is the first call (with the JIT compilation or the cache load),
    ``best`` the best of the calls after it; the throughput is ``items / best``.
    ``ref_time`` is scipy doing the same step once and ``diff`` the largest
    difference between the two results (both None: no scipy column for the step).
    """

    name: str
    size: str
    items: int
    first: float
    best: float
    ref_time: float | None = None
    diff: float | None = None


class _Report:
    """The step table: size, first call, best time, throughput, scipy, speed-up, difference."""

    def __init__(self, scipy: bool) -> None:
        self.scipy = scipy
        head = f"{'step':<34}{'size':>17}{'1st call':>10}{'best':>10}{'items/s':>9}"
        if scipy:
            head += f"{'scipy':>10}{'speed-up':>9}{'max diff':>10}"
        print(head)
        print("-" * len(head))

    def row(self, r: Row) -> None:
        rate = r.items / r.best if r.best > 0 else float("inf")
        line = f"{r.name:<34}{r.size:>17}{_ms(r.first):>10}{_ms(r.best):>10}{rate / 1e6:>8.1f}M"
        if self.scipy:
            if r.ref_time is None:
                line += f"{'-':>10}{'':>9}{'':>10}"
            else:
                line += f"{_ms(r.ref_time):>10}{r.ref_time / r.best:>8.1f}x{r.diff:>10.1e}"
        print(line, flush=True)


# --------------------------------------------------------------------------- the shared state


@dataclass
class Demo:
    """What the steps share: the options, scipy, the walk and every step's results.

    ``scipy`` is :mod:`scipy.spatial.transform` (``Rotation``, ``Slerp``) for
    the reference column, or None. Each result is None until the step named
    in its comment has run.
    """

    out_dir: Path
    minutes: float
    scipy: Any
    sk: dict[str, Any] = field(default_factory=dict)  # build: the skeleton
    times: Any = None  # build: (F,) seconds at FPS
    euler: Any = None  # build: (F, J, 3) degrees, SEQ
    hips: Any = None  # build: (F, 3) the root's path
    rot: Any = None  # to_quaternions: (F, J, 4)
    key_t: Any = None  # camera_slerp: the camera's keys (times, positions, rotations)
    key_pos: Any = None
    key_rot: Any = None
    cam: Any = None  # camera_slerp: (F, 4)
    cam_squad: Any = None  # camera_squad: (F, 4)
    t30: Any = None  # resample: (n30,) seconds at OUT_FPS
    rot30: Any = None  # resample: (n30, J, 4)
    hips30: Any = None  # resample: (n30, 3)
    kept: Any = None  # reduce: per joint, the indices of the kept keys into t30
    reduce_err: float = 0.0  # reduce: the largest angle (radians) of the kept keys resampled
    glob_pos: Any = None  # kinematics: (F, J, 3) world positions
    motion: Any = None  # write_bvh: the BVH Motion at OUT_FPS
    glb_note: str | None = None  # write_glb: why walk.glb was not written

    @property
    def frames(self) -> int:
        return int(self.euler.shape[0])

    @property
    def joints(self) -> int:
        return int(self.euler.shape[1])

    @property
    def frames30(self) -> int:
        return int(self.t30.shape[0])

    @property
    def bvh_path(self) -> Path:
        return self.out_dir / "walk.bvh"

    @property
    def glb_path(self) -> Path:
        return self.out_dir / "walk.glb"


@dataclass(frozen=True)
class Step:
    """One step of the demo: a name to pick it by, its function, and what its row counts."""

    name: str
    func: Callable[[Demo], Row | None]
    measures: str


# --------------------------------------------------------------------------- the steps


def build_walk(d: Demo) -> Row:
    """The skeleton and the walk (:mod:`quatbatch.cli.demo_data`), timed once."""
    t0 = time.perf_counter()
    d.sk = skeleton()
    d.times, d.euler, d.hips = walk(d.minutes)
    t = time.perf_counter() - t0
    n = d.frames * d.joints
    return Row("build the walk (NumPy curves)", f"{n:,} angles", n, t, t)


def to_quaternions(d: Demo) -> Row:
    """Euler curves to quaternions; scipy: ``Rotation.from_euler`` per joint."""
    first, best, d.rot = _timed(lambda: qb.from_euler(d.euler, SEQ, degrees=True), 2)
    n = d.frames * d.joints
    row = Row(f"Euler {SEQ} -> quaternion", f"{n:,} rot", n, first, best)
    if d.scipy is not None:
        R = d.scipy.Rotation
        row.ref_time, ref = _once(lambda: np.stack(
            [R.from_euler(SEQ, d.euler[:, k], degrees=True).as_quat(scalar_first=True)
             for k in range(d.joints)], axis=1))  # fmt: skip
        row.diff = _max_diff(d.rot, ref)
    return row


def camera_slerp(d: Demo) -> Row:
    """The camera's keys sampled at every frame by slerp; scipy: ``Slerp``."""
    d.key_t, d.key_pos, d.key_rot = camera_keys(d.times, d.hips, d.euler)
    first, best, d.cam = _timed(lambda: qb.sample(d.key_t, d.key_rot, d.times), 2)
    row = Row(f"camera: {len(d.key_t)} keys, slerp at 120 fps", f"{d.frames:,} rot", d.frames,
              first, best)  # fmt: skip
    if d.scipy is not None:
        st = d.scipy
        row.ref_time, ref = _once(
            lambda: st.Slerp(d.key_t, st.Rotation.from_quat(d.key_rot, scalar_first=True))(d.times)
        )
        row.diff = _max_diff(d.cam, ref.as_quat(scalar_first=True))
    return row


def camera_squad(d: Demo) -> Row:
    """The camera's keys sampled at every frame by squad (scipy has none)."""
    first, best, d.cam_squad = _timed(
        lambda: qb.sample(d.key_t, d.key_rot, d.times, interpolation="squad"), 2
    )
    return Row("camera: squad at 120 fps", f"{d.frames:,} rot", d.frames, first, best)


def resample(d: Demo) -> Row:
    """The walk resampled to OUT_FPS by slerp (uniform frames, for the BVH); scipy: ``Slerp``."""
    d.t30 = np.arange(frame_count(float(d.times[-1]), OUT_FPS)) / OUT_FPS
    first, best, (_, d.rot30) = _timed(lambda: qb.resample(d.times, d.rot, t=d.t30), 2)
    n = d.frames30 * d.joints
    row = Row(f"resample to {OUT_FPS:g} fps (slerp)", f"{n:,} rot", n, first, best)
    if d.scipy is not None:
        st = d.scipy
        row.ref_time, ref = _once(lambda: np.stack(
            [st.Slerp(d.times, st.Rotation.from_quat(d.rot[:, k], scalar_first=True))(d.t30)
             .as_quat(scalar_first=True) for k in range(d.joints)], axis=1))  # fmt: skip
        row.diff = _max_diff(d.rot30, ref)
    d.hips30 = np.stack([np.interp(d.t30, d.times, d.hips[:, c]) for c in range(3)], axis=-1)
    return row


def reduce(d: Demo) -> Row:
    """Keyframe reduction per joint at TOLERANCE_DEG, and the error of the kept keys measured."""

    def per_joint() -> list[np.ndarray]:  # checked on the float32 keys the .glb holds
        return [qb.reduce_keys(d.t30, d.rot30[:, k], TOLERANCE_DEG, degrees=True,
                               storage="float32") for k in range(d.joints)]  # fmt: skip

    first, best, d.kept = _timed(per_joint, 1)
    # what reduce_keys guarantees: the kept keys as the .glb stores them (float32 times and
    # values), sampled at every frame, against the float64 frames
    stored_t, stored = as_stored(d.t30, "float32"), as_stored(d.rot30, "float32")
    d.reduce_err = max(
        float(np.max(qb.angle_between(qb.sample(stored_t[k], stored[k, i], d.t30),
                                      d.rot30[:, i])))
        for i, k in enumerate(d.kept)
    )  # fmt: skip
    n = d.frames30 * d.joints
    return Row(f"reduce keys at {TOLERANCE_DEG:g} deg", f"{n:,} keys", n, first, best)


def kinematics(d: Demo) -> Row:
    """Forward kinematics on the 120 fps walk; scipy: a per-joint loop of ``Rotation``."""
    parents, offsets = d.sk["parents"], d.sk["offsets"]
    first, best, (glob_rot, d.glob_pos) = _timed(
        lambda: qb.forward_kinematics(d.rot, parents, offsets=offsets, root_positions=d.hips), 2
    )
    n = d.frames * d.joints
    row = Row("forward kinematics (120 fps)", f"{n:,} joints", n, first, best)
    if d.scipy is not None:
        row.ref_time, (world, ref_pos) = _once(lambda: _scipy_kinematics(d))
        ref_rot = np.stack([w.as_quat(scalar_first=True) for w in world], axis=1)
        row.diff = max(float(np.max(np.abs(d.glob_pos - ref_pos))), _max_diff(glob_rot, ref_rot))
    return row


def _scipy_kinematics(d: Demo) -> tuple[list[Any], np.ndarray]:
    """scipy's forward kinematics, joint by joint: world Rotations and positions (F, J, 3)."""
    parents, offsets = d.sk["parents"], d.sk["offsets"]
    world: list[Any] = [None] * d.joints
    pos = np.empty((d.frames, d.joints, 3))
    for k in range(d.joints):
        local = d.scipy.Rotation.from_quat(d.rot[:, k], scalar_first=True)
        p = int(parents[k])
        if p < 0:
            world[k], pos[:, k] = local, d.hips + offsets[k]
        else:
            world[k] = world[p] * local
            pos[:, k] = pos[:, p] + world[p].apply(offsets[k])
    return world, pos


def to_euler(d: Demo) -> Row:
    """The 30 fps walk back to Euler angles (for the BVH); scipy: ``as_euler`` per joint.

    Angles are compared as the rotations they make: two triples of one rotation may differ.
    """
    first, best, euler30 = _timed(lambda: qb.to_euler(d.rot30, SEQ, degrees=True), 2)
    n = d.frames30 * d.joints
    row = Row(f"quaternion -> Euler {SEQ} (30 fps)", f"{n:,} rot", n, first, best)
    if d.scipy is not None:
        R = d.scipy.Rotation
        row.ref_time, ref = _once(lambda: np.stack(
            [R.from_quat(d.rot30[:, k], scalar_first=True).as_euler(SEQ, degrees=True)
             for k in range(d.joints)], axis=1))  # fmt: skip
        row.diff = _max_diff(qb.from_euler(euler30, SEQ, degrees=True),
                             qb.from_euler(ref, SEQ, degrees=True))  # fmt: skip
    return row


def write_bvh(d: Demo) -> Row:
    """walk.bvh at 30 fps (every frame), its write timed."""
    from quatbatch.io import bvh

    sk = d.sk
    parents, offsets, n30 = sk["parents"], sk["offsets"], d.frames30
    channels = [["Xposition", "Yposition", "Zposition"] if p < 0 else [] for p in parents]
    channels = [c + [f"{a}rotation" for a in SEQ] for c in channels]
    pos30 = np.broadcast_to(offsets, (n30, d.joints, 3)).copy()
    pos30[:, 0] = d.hips30
    d.motion = bvh.Motion.from_rotations(
        sk["names"], parents, offsets, channels, 1.0 / OUT_FPS, d.rot30, pos30,
        sk["end_site_parents"], sk["end_site_offsets"],
    )  # fmt: skip
    t0 = time.perf_counter()
    bvh.save(d.bvh_path, d.motion)
    t = time.perf_counter() - t0
    return Row(f"write {d.bvh_path.name}", _size(d.bvh_path.stat().st_size), n30 * d.joints, t, t)


def write_glb(d: Demo) -> Row | None:
    """walk.glb: the stick figure with the reduced keys, the hips' path and the camera.

    None (and ``d.glb_note`` says why) when the glTF extra is not installed.
    """
    from quatbatch.io import gltf
    from quatbatch.io.skeleton import scene_nodes

    try:
        t0 = time.perf_counter()
        nodes = scene_nodes(d.motion)  # the joints, then the end sites
        cam_node = len(nodes)
        nodes.append(gltf.Node("FollowCamera", -1, translation=d.key_pos[0],
                               rotation=d.key_rot[0],
                               camera={"type": "perspective",
                                       "perspective": {"yfov": 0.8, "znear": 0.05}}))  # fmt: skip
        names = d.sk["names"]
        chans = [gltf.Channel(i, names[i], "rotation", "LINEAR", d.t30[k], d.rot30[k, i])
                 for i, k in enumerate(d.kept)]  # fmt: skip
        chans.append(gltf.Channel(0, "Hips", "translation", "LINEAR", d.t30, d.hips30))
        chans.append(gltf.Channel(cam_node, "FollowCamera", "rotation", "LINEAR", d.key_t,
                                  d.key_rot))  # fmt: skip
        chans.append(gltf.Channel(cam_node, "FollowCamera", "translation", "LINEAR", d.key_t,
                                  d.key_pos))  # fmt: skip
        gltf.save_scene(d.glb_path, nodes, [gltf.Animation("walk", chans)])
        t = time.perf_counter() - t0
    except ImportError as exc:
        d.glb_note = f"{d.glb_path.name} skipped: {exc}"
        return None
    n_kept = sum(len(k) for k in d.kept)
    return Row(f"write {d.glb_path.name} (reduced keys)", _size(d.glb_path.stat().st_size),
               n_kept, t, t)  # fmt: skip


BUILD = Step("build", build_walk, "joint angles generated (frames x joints)")
STEPS = [
    Step("euler", to_quaternions, "joint rotations converted (frames x joints)"),
    Step("camera", camera_slerp, "camera rotations sampled (frames)"),
    Step("squad", camera_squad, "camera rotations sampled (frames)"),
    Step("resample", resample, "joint rotations at 30 fps (frames30 x joints)"),
    Step("reduce", reduce, "keys examined (frames30 x joints)"),
    Step("kinematics", kinematics, "joints posed (frames x joints)"),
    Step("to_euler", to_euler, "joint rotations converted (frames30 x joints)"),
    Step("bvh", write_bvh, "joint rotations written (frames30 x joints)"),
    Step("glb", write_glb, "keys written (the reduced keys)"),
]


# --------------------------------------------------------------------------- what the steps found


def reduction_found(d: Demo) -> str:
    n_kept, n = sum(len(k) for k in d.kept), d.frames30 * d.joints
    return (f"keys after reduction at {TOLERANCE_DEG:g} deg: {n_kept:,} of {n:,} "
            f"({100.0 * n_kept / n:.1f}%); measured max error {np.degrees(d.reduce_err):.4f} "
            f"deg (the kept keys as stored in float32, sampled at every 30 fps frame)")  # fmt: skip


def camera_found(d: Demo) -> str:
    lin = np.degrees(qb.angle_between(d.cam[1:], d.cam[:-1])) * FPS
    smooth = np.degrees(qb.angle_between(d.cam_squad[1:], d.cam_squad[:-1])) * FPS
    return (
        f"camera angular speed: slerp {np.min(lin):.1f}..{np.max(lin):.1f} deg/s, constant within "
        f"each key interval and jumping by up to {np.abs(np.diff(lin)).max():.2f} deg/s at a key; "
        f"squad {np.min(smooth):.1f}..{np.max(smooth):.1f} deg/s, changing by at most "
        f"{np.abs(np.diff(smooth)).max():.2f} deg/s from one frame to the next"
    )


def walker_found(d: Demo) -> str:
    feet = [d.sk["names"].index(n) for n in ("LeftToeBase", "RightToeBase")]
    toes = d.glob_pos[:, feet, 1]
    travelled = float(np.sum(np.linalg.norm(np.diff(d.hips[:, [0, 2]], axis=0), axis=1)))
    return (f"forward kinematics: the walker covers {travelled:.0f} m; toes between "
            f"{toes.min():.3f} and {toes.max():.3f} m above "
            f"the ground; hips yaw reaches {d.euler[:, 0, 0].max():.0f} deg")  # fmt: skip


def bvh_read_back(d: Demo) -> str:
    from quatbatch.io import bvh

    again = bvh.load(d.bvh_path)
    err = float(np.degrees(np.max(qb.angle_between(again.rotations, d.rot30))))
    return (f"{d.bvh_path}: {again.n_joints} joints, {again.n_frames:,} frames at "
            f"{again.fps:g} fps; max rotation error read back {err:.1e} deg")  # fmt: skip


def glb_read_back(d: Demo) -> str:
    if d.glb_note is not None:
        return d.glb_note
    from quatbatch.io import gltf

    [anim] = gltf.load_animations(d.glb_path)
    back = np.stack([anim.channels[i].sample(d.t30).astype(np.float64)
                     for i in range(d.joints)], axis=1)  # fmt: skip
    err = float(np.degrees(np.max(qb.angle_between(back, d.rot30))))
    return (f"{d.glb_path}: {len(anim.channels)} channels ({d.joints} joints, the hips' path, the "
            f"camera); max rotation error read back {err:.5f} deg at 30 fps "
            f"(reduction + float32)")  # fmt: skip


FINDINGS = [reduction_found, camera_found, walker_found, bvh_read_back, glb_read_back]


# --------------------------------------------------------------------------- the job


HELP = "The main job: a procedural walk, converted, resampled, reduced, written."
EPILOG = "examples:\n  quatbatch demo\n  quatbatch demo --out /tmp/demo --minutes 0.5"
OPTIONS = (_options.common,)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch demo`` besides :data:`OPTIONS`."""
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


def _scipy(wanted: bool) -> Any:
    """:mod:`scipy.spatial.transform` for the reference column, or None (not wanted, not there)."""
    if not wanted:
        return None
    try:
        from scipy.spatial import transform
    except ImportError:
        return None
    return transform


def _print_heading(d: Demo, no_scipy: bool) -> None:
    """The line that says what is walked, and why the scipy column is missing if it is."""
    f, j = d.frames, d.joints
    print(
        f"quatbatch {qb.__version__} demo: a procedural walk, {j} joints, "
        f"{d.minutes:g} minutes at {FPS:g} fps ({f:,} frames, {f * j:,} joint rotations), "
        f"float64; Euler sequence {SEQ!r} (intrinsic yaw, pitch, roll)"
    )
    if d.scipy is None:
        print("(scipy is not installed" if not no_scipy else "(--no-scipy",
              end=": the side-by-side scipy column is skipped)\n")  # fmt: skip
    print()


def run(args: argparse.Namespace) -> int:
    """Run the demo with parsed options (``out``, ``minutes``, ``no_scipy``); the exit status."""
    start = time.perf_counter()
    if not (np.isfinite(args.minutes) and args.minutes >= 0.01):
        print(
            f"quatbatch demo: error: --minutes must be at least 0.01 (0.6 s), got {args.minutes}",
            file=sys.stderr,
        )
        return 2
    d = Demo(Path(args.out), args.minutes, _scipy(not args.no_scipy))
    d.out_dir.mkdir(parents=True, exist_ok=True)
    built = BUILD.func(d)
    assert built is not None  # (the build step always reports its row)
    _print_heading(d, args.no_scipy)
    report = _Report(d.scipy is not None)
    report.row(built)
    for step in STEPS:
        row = step.func(d)
        if row is not None:
            report.row(row)
    print()
    for finding in FINDINGS:
        print(finding(d))
    print(f"\nfirst call = JIT compile (or load from Numba's cache) + one run; best of 2-3 runs; "
          f"scipy timed once. Total {time.perf_counter() - start:.1f} s.")  # fmt: skip
    return 0
