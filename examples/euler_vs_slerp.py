"""The lecture's figure: interpolating fixed angles against slerp between the two quaternions
==========================================================================================

The lecture's slide "Quaternion Interpolation" interpolates *fixed angles*
linearly from (0, 90, 0) to (90, 0, 90) degrees, and next to it the
quaternions from (0.7, 0.0, 0.7, 0.0) to (0.5, 0.5, 0.5, 0.5) (w, x, y, z)
with spherical linear interpolation. Fixed angles are rotations about the
fixed world axes x, then y, then z: the *extrinsic* sequence ``"xyz"`` (scipy's
lower case), and with it the table's values come out exactly:
(0, 90, 0) is (cos 45°, 0, sin 45°, 0) ≈ (0.7, 0, 0.7, 0) and (90, 0, 90) is
(0.5, 0.5, 0.5, 0.5).

Ten equal steps of the three angles give unequal rotation steps (and a longer
path); ten equal steps of slerp turn by the same angle every step along the
shortest arc; normalized linear interpolation of the quaternions (nlerp, the
lecture's "straight-line path ... projected onto a circle") follows the same
arc with unequal steps. The table is printed; the plot is written as a PNG
when matplotlib is installed (``pip install matplotlib``, or the ``[plot]``
extra), and skipped with a note otherwise.

Run: ``python examples/euler_vs_slerp.py [--out euler_vs_slerp.png] [--steps 10]``
"""

import argparse

import numpy as np

import quatbatch as qb

SEQ = "xyz"  # fixed (extrinsic) angles, as in the lecture's table
START = np.array([0.0, 90.0, 0.0])
END = np.array([90.0, 0.0, 90.0])

parser = argparse.ArgumentParser(description="Euler-angle interpolation against slerp.")
parser.add_argument("--out", default="euler_vs_slerp.png", help="the PNG to write")
parser.add_argument("--steps", type=int, default=10, help="number of interpolation steps")
args = parser.parse_args()

t = np.linspace(0.0, 1.0, args.steps + 1)
q0 = qb.from_euler(START, SEQ, degrees=True)
q1 = qb.from_euler(END, SEQ, degrees=True)
angles = (1.0 - t)[:, None] * START + t[:, None] * END
curves = {
    "Euler lerp": qb.from_euler(angles, SEQ, degrees=True),
    "slerp": qb.slerp(q0, q1, t),
    "nlerp": qb.nlerp(q0, q1, t),
}
print(f"Fixed angles ({SEQ!r}, extrinsic) {START} -> {END} degrees")
print(f"  as quaternions (w, x, y, z): {np.round(q0, 4)} -> {np.round(q1, 4)}")
total = np.degrees(qb.angle_between(q0, q1))
print(f"  the rotation between them: {total:.4f} degrees (the shortest arc)\n")

steps = {k: np.degrees(qb.angle_between(q[1:], q[:-1])) for k, q in curves.items()}
# Distance from the great circle through q0 and q1 (the slerp path), in rotation angle:
# project q onto the plane of q0 and e (q1 orthogonal to q0); the angle: 2 atan2(|q - p|, |p|).
e = q1 - np.dot(q0, q1) * q0
e /= np.linalg.norm(e)
off_arc = {}
for k, q in curves.items():
    p = np.outer(q @ q0, q0) + np.outer(q @ e, e)
    gap = np.linalg.norm(q - p, axis=-1)
    off_arc[k] = np.degrees(2.0 * np.arctan2(gap, np.linalg.norm(p, axis=-1)))
print(f"{'':>11}{'Euler-lerp angles':>24} | {'rotation in the step (deg)':^28}")
print(f"{'step':>4} {'t':>5}  {'(deg)':>24} | {'Euler lerp':>10} {'slerp':>8} {'nlerp':>8}")
for i in range(1, len(t)):
    print(f"{i:>4} {t[i]:5.2f}  {np.array2string(angles[i], precision=1):>24} | "
          f"{steps['Euler lerp'][i - 1]:10.3f} {steps['slerp'][i - 1]:8.3f} "
          f"{steps['nlerp'][i - 1]:8.3f}")  # fmt: skip
print()
for k, s in steps.items():
    print(f"{k:>10}: steps {s.min():6.3f} .. {s.max():6.3f} deg (max/min {s.max() / s.min():.3f}),"
          f" path {s.sum():7.3f} deg, at most {off_arc[k].max():6.3f} deg off the arc")  # fmt: skip
print(f"slerp: {len(t) - 1} equal steps of {total / (len(t) - 1):.3f} deg; Euler lerp: unequal "
      "steps and a longer path, through rotations off the shortest arc.")  # fmt: skip

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib is not installed: the plot was skipped (pip install matplotlib)")
else:
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, style in zip(curves, ("o-", "s-", "^--"), strict=True):
        left.plot(t, off_arc[name], style, label=name)
        right.plot(np.arange(1, len(t)), steps[name], style, label=name)
    left.set(xlabel="t", ylabel="angle to the nearest rotation on it (deg)",
             title="distance from the slerp path (the shortest arc)")  # fmt: skip
    right.set(xlabel="step", ylabel="rotation in the step (deg)", ylim=(0, None),
              title="rotation per step: equal only for slerp")  # fmt: skip
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(f"(0, 90, 0) -> (90, 0, 90) degrees, fixed angles {SEQ!r}, {len(t) - 1} steps")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"plot written to {args.out}")
