"""A short demonstration on built-in data: what quatbatch does, and how fast, next to scipy.

Run with ``python -m quatbatch.demo [--frames N]``. It builds a procedural
camera path (yaw, pitch and roll curves sampled at 120 fps), then converts,
composes, rotates, interpolates and converts back, timing every step against
``scipy.spatial.transform.Rotation`` doing the same work (when scipy is
installed) and checking that both agree.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import quatbatch as qb


def _best(func: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        best = min(best, time.perf_counter() - t0)
    return best, out


def camera_path(frames: int, fps: float = 120.0) -> tuple[np.ndarray, np.ndarray]:
    """Procedural yaw/pitch/roll curves in degrees (a slow orbit with a wobble), and their times."""
    t = np.arange(frames) / fps
    yaw = 40.0 * t % 360.0 - 180.0
    pitch = 25.0 * np.sin(0.31 * t) + 5.0 * np.sin(2.3 * t)
    roll = 8.0 * np.sin(0.7 * t + 1.0)
    return t, np.stack([yaw, pitch, roll], axis=-1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m quatbatch.demo", description=__doc__)
    parser.add_argument("--frames", type=int, default=1_000_000, help="frames of the camera path")
    args = parser.parse_args(argv)
    try:
        from scipy.spatial.transform import Rotation, Slerp
    except ImportError:  # the demo still runs, without the side-by-side column
        Rotation = Slerp = None

    n = args.frames
    times, euler = camera_path(n)
    print(f"quatbatch {qb.__version__} demo: a {n:,}-frame camera path at 120 fps "
          f"({n / 120 / 60:.1f} minutes), float64\n")

    t0 = time.perf_counter()
    qb.from_euler(euler[:2], "ZYX", degrees=True)
    print(f"first call of from_euler (JIT compile, or load from the on-disk cache): "
          f"{1e3 * (time.perf_counter() - t0):.0f} ms\n")

    q = qb.from_euler(euler, "ZYX", degrees=True)
    rig = qb.from_axis_angle([0.0, 1.0, 0.0], np.radians(15.0))
    forward = np.array([0.0, 0.0, -1.0])
    half = times[:-1] + 0.5 / 120.0

    steps: list[tuple[str, Callable[[], Any], Callable[[], Any] | None, Callable[[Any], np.ndarray]]]
    steps = [
        ("Euler ZYX -> quaternion", lambda: qb.from_euler(euler, "ZYX", degrees=True),
         Rotation and (lambda: Rotation.from_euler("ZYX", euler, degrees=True)
                       .as_quat(scalar_first=True)), qb.canonicalize),
        ("quaternion -> matrix", lambda: qb.to_matrix(q),
         Rotation and (lambda: Rotation.from_quat(q, scalar_first=True).as_matrix()), np.asarray),
        ("compose with a rig offset", lambda: qb.multiply(q, rig),
         Rotation and (lambda: (Rotation.from_quat(q, scalar_first=True)
                                * Rotation.from_quat(rig, scalar_first=True))
                       .as_quat(scalar_first=True)), qb.canonicalize),
        ("rotate the view vector", lambda: qb.rotate(q, forward),
         Rotation and (lambda: Rotation.from_quat(q, scalar_first=True).apply(forward)), np.asarray),
        ("slerp to half frames", lambda: qb.slerp(q[:-1], q[1:], 0.5),
         Slerp and (lambda: Slerp(times, Rotation.from_quat(q, scalar_first=True))(half)
                    .as_quat(scalar_first=True)), qb.canonicalize),
        ("quaternion -> Euler ZYX", lambda: qb.to_euler(q, "ZYX", degrees=True),
         Rotation and (lambda: Rotation.from_quat(q, scalar_first=True).as_euler("ZYX", degrees=True)),
         np.asarray),
    ]
    print(f"{'step':<28}{'quatbatch':>12}{'rot/s':>10}{'scipy':>12}{'speed-up':>10}{'max diff':>11}")
    for name, ours, theirs, canon in steps:
        t_ours, out = _best(ours)
        line = f"{name:<28}{1e3 * t_ours:>10.1f}ms{n / t_ours / 1e6:>9.1f}M"
        if theirs:
            t_ref, ref = _best(theirs, repeat=1)
            diff = np.max(np.abs(canon(out) - canon(np.asarray(ref))))
            line += f"{1e3 * t_ref:>10.1f}ms{t_ref / t_ours:>9.1f}x{diff:>11.1e}"
        print(line)

    back = qb.to_euler(q, "ZYX", degrees=True)
    err = np.degrees(np.max(qb.angle_between(qb.from_euler(back, "ZYX", degrees=True), q)))
    print(f"\nround trip Euler -> quaternion -> Euler -> quaternion: max error {err:.1e} degrees")
    step = np.degrees(qb.angle_between(q[:-1], q[1:]))
    print(f"angular speed of the camera: mean {step.mean() * 120:.1f} deg/s, "
          f"max {step.max() * 120:.1f} deg/s")
    print("(times are the best of 3 runs on this machine; scipy timed once, end to end)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
