"""The lecture's camera example: Euler angles -> quaternion -> the arguments of one glRotate call
==============================================================================================

The lecture's camera code calls ``glRotatef(angleX, 1, 0, 0)``, then Y, then Z:
OpenGL post-multiplies, so that is the intrinsic sequence "XYZ" (the lecture's
``Qx * Qy * Qz``). One quaternion replaces the three calls with a single
``glRotate(theta, ax, ay, az)``. Then: gimbal lock. With the middle angle at
90 degrees, turning the first and the third Euler angle turns the camera about
the same axis (one degree of freedom is gone); small rotations post-multiplied
onto a quaternion keep all three.

Run: ``python examples/camera_orientation.py``
"""

import numpy as np

import quatbatch as qb

angles = np.array([30.0, 45.0, 60.0])  # angleX, angleY, angleZ in degrees
q = qb.from_euler(angles, "XYZ", degrees=True)
axis, theta = qb.to_axis_angle(q)
print(f"Euler XYZ {angles} deg -> quaternion (w, x, y, z) = {np.round(q, 6)}")
print(f"glRotate({np.degrees(theta):.4f}, {axis[0]:.6f}, {axis[1]:.6f}, {axis[2]:.6f})")

# The three glRotatef calls and the one glRotate give the same matrix.
three_calls = np.eye(3)
for name, a in zip("XYZ", angles):
    three_calls = three_calls @ qb.to_matrix(qb.from_euler([a if c == name else 0 for c in "XYZ"],
                                                           "XYZ", degrees=True))
one_call = qb.to_matrix(qb.from_axis_angle(axis, theta))
print(f"max |three glRotatef - one glRotate| = {np.abs(three_calls - one_call).max():.1e}")

# Gimbal lock: at angleY = 90 deg a small change of angleX and of angleZ move the camera
# about the same axis.
locked = np.array([10.0, 90.0, 20.0])
base = qb.from_euler(locked, "XYZ", degrees=True)
print("\nGimbal lock at Euler XYZ", locked, "deg:")
for i, name in enumerate("XYZ"):
    bumped = locked.copy()
    bumped[i] += 1.0
    delta = qb.multiply(qb.from_euler(bumped, "XYZ", degrees=True), qb.inverse(base))
    ax, _ = qb.to_axis_angle(delta)
    print(f"  +1 deg on Euler angle {name}: the camera turns about world axis {np.round(ax, 4)}")

# Quaternions: post-multiply a small increment about each local camera axis (the lecture's
# "generate a temporary quaternion ... post-multiply"): three distinct axes, no lock.
print("Quaternion increments from the same orientation (post-multiplied):")
for local in np.eye(3):
    step = qb.from_axis_angle(local, np.radians(1.0))
    delta = qb.multiply(qb.multiply(base, step), qb.inverse(base))
    ax, _ = qb.to_axis_angle(delta)
    print(f"  +1 deg about local axis {local}: world axis {np.round(ax, 4)}")

# A long sequence of increments with cumprod: 3600 steps of 0.1 deg about the local y axis.
steps = np.broadcast_to(qb.from_axis_angle([0.0, 1.0, 0.0], np.radians(0.1)), (3600, 4))
path = qb.cumprod(np.concatenate([base[None], steps]))
print(f"\nafter 3600 post-multiplied steps of 0.1 deg: "
      f"{np.degrees(qb.angle_between(base, path[-1])):.6f} deg from the start (a full turn = 0)"
      f", |q| - 1 = {qb.norm(path[-1]) - 1:.1e}")
