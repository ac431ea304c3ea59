"""A third-person follow camera: slerp toward the target's orientation every frame
===============================================================================

Each frame the camera turns a fraction ``alpha`` of the way from its own
orientation to the target's: ``cam = slerp(cam, target, alpha)``. With a fixed
``alpha`` (say 0.1 per frame) the camera is twice as quick at 60 fps as at 30:
the feel of the game depends on its frame rate. With ``alpha = 1 - exp(-k dt)``
the smoothing is frame-rate independent: toward a still target the remaining
angle is ``exp(-k t)`` of the start after t seconds, however the time is cut
into frames (slerp moves along the shortest arc, so each frame multiplies the
angle by exactly ``1 - alpha = exp(-k dt)``); toward a moving target the
frame rates agree closely, and a target turning at ``w`` degrees per second is
followed with a lag of about ``w / k`` degrees.

The target turns 180 degrees about the vertical (90 degrees per second from
t = 0.5 s to 2.5 s), then stands still and at t = 3 s looks 30 degrees up at
once. The camera is run at 30, 60 and 144 fps and at an uneven frame rate
(4 to 30 ms per frame), with both smoothing rules; the lag angles between
camera and target are printed.

Run: ``python examples/third_person_camera.py`` (a second or two).
"""

import numpy as np

import quatbatch as qb

K = 5.0  # 1/s: the camera's stiffness
FIXED_ALPHA = 0.1  # the frame-rate dependent rule, for comparison
TURN_RATE = 90.0  # deg/s
DURATION = 4.0
CHECKS = np.array([1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0])


def target(t):
    """The target's orientation at times t: yaw (about y) then a pitch step at 3 s, 'YXZ'."""
    t = np.asarray(t, dtype=np.float64)
    yaw = TURN_RATE * np.clip(t - 0.5, 0.0, 2.0)
    pitch = np.where(t >= 3.0, -30.0, 0.0)  # look up: about -x for a y-up, -z-forward camera
    return qb.from_euler(np.stack([yaw, pitch, 0.0 * t], axis=-1), "YXZ", degrees=True)


def frame_times(fps=None, seed=0):
    """Frame times over [0, DURATION] at a fixed fps, or uneven (4-30 ms), with the checks kept."""
    if fps is not None:
        return np.arange(round(DURATION * fps) + 1) / fps
    dt = np.random.default_rng(seed).uniform(0.004, 0.030, size=int(DURATION / 0.004))
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return np.union1d(t[t < DURATION], CHECKS)


def follow(times, rule):
    """Run the camera over the frames; return the lag angle (deg) at every frame."""
    goal = target(times)
    cam = goal[0].copy()
    lags = np.empty(times.shape[0])
    lags[0] = 0.0
    for i in range(1, times.shape[0]):
        dt = times[i] - times[i - 1]
        alpha = 1.0 - np.exp(-K * dt) if rule == "exp" else FIXED_ALPHA
        cam = qb.slerp(cam, goal[i], alpha)
        lags[i] = np.degrees(qb.angle_between(cam, goal[i]))
    return lags


runs = {}
for rule in ("exp", "fixed"):
    for label, fps in (("30 fps", 30), ("60 fps", 60), ("144 fps", 144), ("uneven", None)):
        times = frame_times(fps)
        lags = follow(times, rule)
        at = np.searchsorted(times, CHECKS)
        runs[rule, label] = lags[at]

print(f"Follow camera: cam = slerp(cam, target, alpha) every frame, k = {K:g}/s")
print(f"lag angle between camera and target (degrees) at t = {CHECKS} s\n")
head = "".join(f"{c:>8.1f}" for c in CHECKS)
print(f"{'rule':<34}{head}")
for (rule, label), lags in runs.items():
    name = f"1 - exp(-k dt), {label}" if rule == "exp" else f"fixed alpha {FIXED_ALPHA}, {label}"
    print(f"{name:<34}" + "".join(f"{x:8.3f}" for x in lags))

# Closed forms. A target turning at w per second, seen at frames dt apart, is followed with the
# steady lag w dt (1 - alpha) / alpha (the lag L satisfies L = (1 - alpha) (L + w dt)).
print(f"\nsteady lag while the target turns at {TURN_RATE:g} deg/s (t = 2.5 s), measured and "
      "closed form:")  # fmt: skip
i25 = CHECKS.tolist().index(2.5)
for fps in (30, 60, 144):
    dt = 1.0 / fps
    a_exp = 1.0 - np.exp(-K * dt)
    form_exp = TURN_RATE * dt * (1.0 - a_exp) / a_exp
    form_fixed = TURN_RATE * dt * (1.0 - FIXED_ALPHA) / FIXED_ALPHA
    print(f"  {fps:>3} fps: 1 - exp(-k dt) {runs['exp', f'{fps} fps'][i25]:7.3f} deg "
          f"(closed form {form_exp:7.3f}); fixed alpha {runs['fixed', f'{fps} fps'][i25]:7.3f} "
          f"deg (closed form {form_fixed:7.3f})")  # fmt: skip
print(f"  1 - exp(-k dt) tends to w / k = {TURN_RATE / K:.3f} deg as dt -> 0 (w / k - w dt / 2: "
      "the lower rate sees the target half a frame later); a fixed alpha makes the lag "
      "proportional to dt.")  # fmt: skip
i3, i35 = CHECKS.tolist().index(3.0), CHECKS.tolist().index(3.5)
labels = ("30 fps", "60 fps", "144 fps", "uneven")
ratios = [runs["exp", lab][i35] / runs["exp", lab][i3] for lab in labels]
print(f"\nafter the look-up at 3 s the target stands still: lag(3.5 s) / lag(3 s) = "
      f"{', '.join(f'{r:.6f}' for r in ratios)} ({', '.join(labels)}); "
      f"exp(-k * 0.5 s) = {np.exp(-K * 0.5):.6f} for every frame rate")  # fmt: skip
