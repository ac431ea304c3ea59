"""The one skeleton model, quatbatch.skeleton: Skeleton, Pose, local_pose.

The shell error and compression tests (tests/test_compress.py) use it through
``quatbatch.compress``; these check the model itself against plain loops, and
that the names stay importable from where they were.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_DATA

import quatbatch as qb
from quatbatch.io import gltf
from quatbatch.skeleton import Pose, Skeleton, local_pose

CESIUM_MAN = SHARED_DATA / "gltf" / "CesiumMan" / "CesiumMan.glb"


def test_the_compress_names_are_the_one_model():
    import quatbatch.compress as compress

    assert compress.Skeleton is Skeleton
    assert compress.Pose is Pose
    assert compress.local_pose is local_pose


def test_children_and_order_of_a_forest_in_any_order():
    # joints listed children first: 4 is the root of {4, 2, 0}, 3 the root of {3, 1}
    parents = [2, 3, 4, -1, -1, 2]
    sk = Skeleton(parents)
    assert sk.children() == [[], [], [0, 5], [1], [2], []]
    order = sk.order.tolist()
    assert sorted(order) == list(range(6))
    seen: set[int] = set()
    for j in order:  # every parent before its children
        assert parents[j] == -1 or parents[j] in seen
        seen.add(j)
    assert sk.ancestors(0) == [0, 2, 4]


@pytest.mark.skipif(not CESIUM_MAN.exists(), reason=f"no shared data at {SHARED_DATA}")
def test_from_nodes_takes_every_node_as_read():
    nodes = gltf.load_nodes(CESIUM_MAN)
    sk = Skeleton.from_nodes(nodes)
    assert sk.n_joints == len(nodes)
    assert sk.names == [nd.name for nd in nodes]
    assert sk.parents.tolist() == [nd.parent for nd in nodes]
    for j, nd in enumerate(nodes):
        assert sk.children()[j] == [i for i, other in enumerate(nodes) if other.parent == j]
        np.testing.assert_array_equal(sk.translation[j], nd.translation)
        np.testing.assert_array_equal(sk.scale[j], nd.scale)
        r = np.asarray(nd.rotation, dtype=np.float64)
        np.testing.assert_allclose(sk.rotation[j], r / np.linalg.norm(r), rtol=0, atol=1e-15)


def test_local_pose_samples_channels_and_keeps_rest_values():
    sk = Skeleton([-1, 0], translation=[[0, 0, 0], [1, 0, 0]], scale=[[1, 1, 1], [2, 2, 2]])
    t = np.array([0.0, 1.0])
    q = qb.from_axis_angle([0.0, 0.0, 1.0], [0.0, np.pi / 2])
    turn = gltf.Channel(1, None, "rotation", "LINEAR", t, q)
    pose = local_pose(sk, [turn], [0.0, 0.5, 1.0])
    assert pose.r.shape == (3, 2, 4) and pose.t.shape == (3, 2, 3) and pose.s.shape == (3, 2, 3)
    half = qb.from_axis_angle([0.0, 0.0, 1.0], np.pi / 4)  # LINEAR rotation keys: slerp
    np.testing.assert_allclose(pose.r[1, 1], half, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(pose.r[:, 0], np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)))
    np.testing.assert_array_equal(pose.t[:, 1], np.tile([1.0, 0.0, 0.0], (3, 1)))
    np.testing.assert_array_equal(pose.s[:, 1], np.tile([2.0, 2.0, 2.0], (3, 1)))
