"""quatbatch.compress: the shell-error evaluator against scipy and closed forms; compress.

The references are independent of the code under test: scipy's Rotation and
per-frame, per-joint 4x4 matrix products in plain NumPy for the evaluator;
closed forms (``2 D sin(theta / 2)``) for hand-built skeletons; for
``compress``, the written file is read back by the glTF reader and its error
re-measured here against the source with the scipy reference evaluator.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_DATA
from scipy.spatial.transform import Rotation

import quatbatch as qb
from quatbatch.compress import Skeleton, shell_error
from quatbatch.io import bvh
from quatbatch.io.gltf import Channel

BVH_DIR = SHARED_DATA / "bvh"
GLTF_DIR = SHARED_DATA / "gltf"
needs_data = pytest.mark.skipif(not BVH_DIR.is_dir(), reason=f"no shared data at {SHARED_DATA}")


def reference_vertices(parents, t, r, s, shell):
    """World positions of the 3 shell vertices of every joint, (F, J, 3, 3), by 4x4 products.

    ``r`` are scipy Rotations per joint (each over F frames); plain loops, one
    frame and one joint at a time.
    """
    nf, nj = t.shape[0], t.shape[1]
    out = np.empty((nf, nj, 3, 3))
    for f in range(nf):
        world = [None] * nj
        for j in range(nj):  # parents precede children in these skeletons
            m = np.eye(4)
            m[:3, :3] = r[j][f].as_matrix() @ np.diag(s[f, j])
            m[:3, 3] = t[f, j]
            world[j] = m if parents[j] < 0 else world[parents[j]] @ m
            for k in range(3):
                v = np.zeros(4)
                v[k], v[3] = shell, 1.0
                out[f, j, k] = (world[j] @ v)[:3]
    return out


# --------------------------------------------------------------------------- the evaluator


@needs_data
def test_evaluator_matches_scipy_on_cmu_skeleton():
    m = bvh.load(BVH_DIR / "cmu_01_01.bvh")
    frames = np.arange(0, m.n_frames, 97)[:24]
    nf, nj = frames.shape[0], m.n_joints
    rng = np.random.default_rng(3)
    euler = m.euler[frames]
    noisy = euler + rng.normal(0.0, 0.3, euler.shape)
    shift = rng.normal(0.0, 0.05, (nf, 3))
    scale = 1.0 + rng.normal(0.0, 0.02, (nf, nj, 3))  # scale too, so it is composed right
    t0 = np.broadcast_to(m.offsets, (nf, nj, 3)).copy()
    t0[:, 0] = m.positions[frames, 0]
    t1 = t0.copy()
    t1[:, 0] += shift
    ones = np.ones((nf, nj, 3))
    rot0 = [Rotation.from_euler(m.orders[j], euler[:, j], degrees=True) for j in range(nj)]
    rot1 = [Rotation.from_euler(m.orders[j], noisy[:, j], degrees=True) for j in range(nj)]
    shell = 0.7
    ref = np.linalg.norm(
        reference_vertices(m.parents, t0, rot0, ones, shell)
        - reference_vertices(m.parents, t1, rot1, scale, shell),
        axis=-1,
    ).max(axis=-1)
    times = frames * m.frame_time

    def channels(rots, t, s):
        out = []
        for j in range(nj):
            q = rots[j].as_quat(scalar_first=True)
            out.append(Channel(j, None, "rotation", "LINEAR", times, q))
            out.append(Channel(j, None, "translation", "LINEAR", times, t[:, j]))
            out.append(Channel(j, None, "scale", "LINEAR", times, s[:, j]))
        return out

    sk = Skeleton(m.parents, translation=m.offsets)
    err = shell_error(sk, channels(rot0, t0, ones), channels(rot1, t1, scale), times, shell=shell)
    np.testing.assert_allclose(err.errors, ref, rtol=1e-9, atol=1e-9)
    f, j = np.unravel_index(np.argmax(ref), ref.shape)
    assert (err.frame, err.joint) == (f, j)
    assert err.max == pytest.approx(ref.max(), rel=1e-9)
    assert err.p99 == pytest.approx(np.percentile(ref, 99.0), rel=1e-9)
    assert err.time == pytest.approx(times[f])


@pytest.mark.parametrize("theta", [1e-4, 0.3, 2.0, np.pi])
@pytest.mark.parametrize("shell", [0.03, 3.0])
def test_one_joint_rotated_moves_vertex_by_chord(theta, shell):
    # three joints; only the middle one turns, about its own z axis: its x and y
    # vertices move on a circle of radius D, by the chord 2 D sin(theta / 2)
    sk = Skeleton([-1, 0, 0], translation=[[0, 0, 0], [0, 5, 0], [0, -5, 0]])
    q = qb.from_axis_angle([0.0, 0.0, 1.0], [theta])
    turn = Channel(1, None, "rotation", "LINEAR", np.array([0.0]), q)
    err = shell_error(sk, [], [turn], [0.0], shell=shell)
    assert err.max == pytest.approx(2.0 * shell * np.sin(theta / 2.0), rel=1e-12)
    assert (err.frame, err.joint) == (0, 1)
    assert err.errors[0, 0] == 0.0 and err.errors[0, 2] == 0.0


def test_parent_error_moves_every_descendant():
    # a chain along x: joint k sits at x = k; a turn of the root by theta about z
    # moves joint k's farthest vertex (x = k + D) by 2 (k + D) sin(theta / 2)
    n, shell, theta = 6, 0.5, 0.01
    parents = [-1, 0, 1, 2, 3, 4, 0]  # joint 6: a second child of the root, at y = 2
    offsets = [[0, 0, 0]] + [[1, 0, 0]] * (n - 1) + [[0, 2, 0]]
    sk = Skeleton(parents, translation=offsets)
    q = qb.from_axis_angle([0.0, 0.0, 1.0], [theta])
    err = shell_error(sk, [], [Channel(0, None, "rotation", "LINEAR", np.array([0.0]), q)],
                      [0.0], shell=shell)  # fmt: skip
    chord = 2.0 * np.sin(theta / 2.0)
    np.testing.assert_allclose(err.errors[0, :n], chord * (np.arange(n) + shell), rtol=1e-10)
    assert err.errors[0, 6] == pytest.approx(chord * np.hypot(2.0 + shell, 0.0), rel=1e-10)
    # the same error at joint 3 moves joints 3, 4, 5 only
    err = shell_error(sk, [], [Channel(3, None, "rotation", "LINEAR", np.array([0.0]), q)],
                      [0.0], shell=shell)  # fmt: skip
    np.testing.assert_allclose(err.errors[0, :3], 0.0, atol=0.0)
    np.testing.assert_allclose(err.errors[0, 3:n], chord * (np.arange(3) + shell), rtol=1e-10)
    assert err.errors[0, 6] == 0.0


def test_translation_and_scale_errors():
    sk = Skeleton([-1, 0], translation=[[0, 0, 0], [1, 0, 0]])
    move = Channel(0, None, "translation", "LINEAR", np.array([0.0]), np.array([[0.0, 0.2, 0.0]]))
    err = shell_error(sk, [], [move], [0.0], shell=1.0)
    np.testing.assert_allclose(err.errors, [[0.2, 0.2]], rtol=1e-12)
    # the root scaled by 2: the child moves from x = 1 to 2, its x vertex from 2 to 4
    grow = Channel(0, None, "scale", "LINEAR", np.array([0.0]), np.array([[2.0, 2.0, 2.0]]))
    err = shell_error(sk, [], [grow], [0.0], shell=1.0)
    np.testing.assert_allclose(err.errors, [[1.0, 2.0]], rtol=1e-12)


def test_evaluator_bad_input():
    sk = Skeleton([-1])
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="`shell`"):
            shell_error(sk, [], [], [0.0], shell=bad)
    with pytest.raises(TypeError, match="`shell`"):
        shell_error(sk, [], [], [0.0], shell="3")
    with pytest.raises(ValueError, match="cycle"):
        Skeleton([1, 2, 0])
    far = Channel(4, None, "rotation", "LINEAR", np.array([0.0]), np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="not a joint"):
        shell_error(sk, [far], [], [0.0], shell=1.0)
