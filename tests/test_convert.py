"""quatbatch.convert against scipy's Rotation and plain-NumPy closed forms."""

from __future__ import annotations

import itertools
import sys

import numpy as np
import pytest
from conftest import (
    EPS32,
    EPS64,
    assert_same_rotation,
    edge_quaternions,
    random_quaternions,
    sign_align,
)
from scipy.spatial.transform import Rotation

import quatbatch as qb
import quatbatch._jit as jit


def eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


def rot(q):
    """scipy Rotation of scalar-first quaternions (the external oracle)."""
    return Rotation.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def closed_form_matrix(q):
    """``(w² - v·v) I + 2 v vᵀ + 2 w [v]×`` for unit q, in plain NumPy."""
    q = np.asarray(q, dtype=np.float64)
    w, v = q[..., 0], q[..., 1:]
    eye = np.eye(3) * (w * w - np.sum(v * v, axis=-1))[..., None, None]
    outer = 2.0 * v[..., :, None] * v[..., None, :]
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    cross = np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )
    return eye + outer + 2.0 * w[..., None, None] * cross


def angle_apart(a, b):
    """Rotation angle between quaternion arrays a and b (up to sign), accurate when small."""
    a = np.asarray(a, np.float64)
    b = sign_align(np.asarray(b, np.float64), a)
    return 2.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


@pytest.fixture(scope="module")
def quats():
    """Thousands of random rotations plus the edge-case sampler (float64)."""
    return np.concatenate([random_quaternions(4000, seed=7), edge_quaternions()])


def rounded(x, dtype):
    """``x`` in ``dtype``, and the same values back in float64 for the oracle."""
    xd = np.asarray(x).astype(dtype)
    return xd, xd.astype(np.float64)


def signed_permutation_rotations():
    """The 24 rotations that map axes to axes: exact matrices of 0 and ±1."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return np.array(out)


# --- to_matrix --------------------------------------------------------------------------------


def test_to_matrix_matches_scipy(quats, dtype):
    q, q64 = rounded(quats, dtype)
    m = qb.to_matrix(q)
    assert m.dtype == dtype and m.shape == (len(q), 3, 3)
    np.testing.assert_allclose(m, rot(q64).as_matrix(), rtol=0, atol=6 * eps(dtype))


def test_to_matrix_matches_closed_form_on_edges():
    q = edge_quaternions()
    np.testing.assert_allclose(qb.to_matrix(q), closed_form_matrix(q), rtol=0, atol=4 * EPS64)


def test_to_matrix_is_orthogonal_with_det_one(quats, dtype):
    m = qb.to_matrix(quats.astype(dtype)).astype(np.float64)
    gram = m @ np.swapaxes(m, -1, -2)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=8 * eps(dtype))
    np.testing.assert_allclose(np.linalg.det(m), 1.0, rtol=0, atol=8 * eps(dtype))


def test_to_matrix_of_product_is_product_of_matrices(quats):
    p, q = quats, np.roll(quats, 11, axis=0)
    lhs = qb.to_matrix(qb.multiply(p, q))
    rhs = qb.to_matrix(p) @ qb.to_matrix(q)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=16 * EPS64)


def test_to_matrix_times_vector_is_rotate(quats, rng):
    v = rng.normal(size=(len(quats), 3))
    lhs = np.einsum("nij,nj->ni", qb.to_matrix(quats), v)
    ref = rot(quats).apply(v)
    np.testing.assert_allclose(lhs, ref, rtol=0, atol=32 * EPS64 * np.abs(v).max())
    np.testing.assert_allclose(lhs, qb.rotate(quats, v), rtol=0, atol=32 * EPS64 * np.abs(v).max())


def test_to_matrix_columns_are_rotated_axes():
    quarter_z = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    m = qb.to_matrix(quarter_z)
    np.testing.assert_allclose(m[:, 0], [0.0, 1.0, 0.0], atol=2 * EPS64)  # x -> y
    np.testing.assert_allclose(m[:, 1], [-1.0, 0.0, 0.0], atol=2 * EPS64)  # y -> -x


def test_to_matrix_of_non_unit_is_rotation_of_direction(quats, rng, dtype):
    scale = np.exp(rng.uniform(np.log(1e-3), np.log(1e3), size=(len(quats), 1)))
    q, q64 = rounded(quats * scale, dtype)
    unit = q64 / np.linalg.norm(q64, axis=-1, keepdims=True)
    np.testing.assert_allclose(qb.to_matrix(q), rot(unit).as_matrix(), rtol=0, atol=8 * eps(dtype))


# --- from_matrix ------------------------------------------------------------------------------


def test_from_matrix_matches_scipy(quats, dtype):
    m, m64 = rounded(rot(quats).as_matrix(), dtype)
    q = qb.from_matrix(m)
    assert q.dtype == dtype and q.shape == (len(m), 4)
    assert np.all(q[:, 0] >= 0)
    assert_same_rotation(q, Rotation.from_matrix(m64).as_quat(scalar_first=True), 4 * eps(dtype))
    np.testing.assert_allclose(qb.norm(q), 1.0, rtol=0, atol=2 * eps(dtype))


def test_from_matrix_of_closed_form_edge_matrices():
    q = edge_quaternions()
    out = qb.from_matrix(closed_form_matrix(q))
    assert np.all(out[:, 0] >= 0)
    assert_same_rotation(out, q, 4 * EPS64)


def test_from_matrix_exact_half_turns():
    # 180 degrees about x, y, z and the face diagonals: 2 n nᵀ - I has integer entries.
    cases = {
        (1, 0, 0): np.diag([1.0, -1.0, -1.0]),
        (0, 1, 0): np.diag([-1.0, 1.0, -1.0]),
        (0, 0, 1): np.diag([-1.0, -1.0, 1.0]),
        (1, 1, 0): [[0, 1, 0], [1, 0, 0], [0, 0, -1]],
        (1, -1, 0): [[0, -1, 0], [-1, 0, 0], [0, 0, -1]],
        (0, 1, 1): [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],
        (1, 0, -1): [[0, 0, -1], [0, -1, 0], [-1, 0, 0]],
    }
    for axis, m in cases.items():
        n = np.asarray(axis, float) / np.linalg.norm(axis)
        np.testing.assert_allclose(2 * np.outer(n, n) - np.eye(3), m, atol=4 * EPS64)
        q = qb.from_matrix(m)
        assert q[0] == 0.0
        assert_same_rotation(q, np.concatenate([[0.0], n]), 2 * EPS64)


def test_from_matrix_half_turns_about_any_axis(rng):
    n = rng.normal(size=(2000, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    m = 2 * n[:, :, None] * n[:, None, :] - np.eye(3)
    q = qb.from_matrix(m)
    assert_same_rotation(q, np.concatenate([np.zeros((2000, 1)), n], axis=1), 4 * EPS64)


def test_from_matrix_of_the_24_axis_rotations():
    m = signed_permutation_rotations()
    assert len(m) == 24
    q = qb.from_matrix(m)
    assert np.all(q[:, 0] >= 0)
    assert_same_rotation(q, Rotation.from_matrix(m).as_quat(scalar_first=True), 2 * EPS64)
    np.testing.assert_allclose(qb.to_matrix(q), m, rtol=0, atol=4 * EPS64)


@pytest.mark.parametrize("s", [1e-90, 1e-3, 0.5, 2.0, 1e3, 1e90])
def test_from_matrix_of_scaled_rotation(quats, s):
    m = rot(quats).as_matrix()
    assert_same_rotation(qb.from_matrix(s * m), qb.from_matrix(m), 6 * EPS64)


@pytest.mark.parametrize("delta", [1e-8, 1e-5, 1e-3])
def test_from_matrix_of_perturbed_matrix_is_close_to_scipys_projection(quats, rng, delta):
    # The docstring's claim: Markley's answer and scipy's SVD projection differ by <~ 2.5 delta.
    m = rot(quats).as_matrix() + delta * rng.normal(size=(len(quats), 3, 3))
    apart = angle_apart(qb.from_matrix(m), Rotation.from_matrix(m).as_quat(scalar_first=True))
    assert apart.max() < 3.0 * delta
    assert 0.2 * delta < apart.mean() < 0.8 * delta


@pytest.mark.parametrize(
    "m, det",
    [
        (np.diag([1.0, 1.0, -1.0]), "-1.0"),
        (-np.eye(3), "-1.0"),
        (np.zeros((3, 3)), "0.0"),
        ([[1, 0, 0], [0, 1, 0], [1, 1, 0]], "0.0"),  # rank 2
    ],
)
def test_from_matrix_rejects_reflections_and_singular(m, det, dtype):
    with pytest.raises(ValueError, match=rf"`m` has a matrix with determinant <= 0 \(got {det}\)"):
        qb.from_matrix(np.asarray(m, dtype=dtype))


def test_from_matrix_names_index_of_first_reflection():
    m = np.broadcast_to(np.eye(3), (2, 3, 3, 3)).copy()
    m[0, 0] = np.nan  # NaN is not an error, it propagates
    m[1, 2] = np.diag([-1.0, 1.0, 1.0])
    m[1, 1] = -np.eye(3)
    with pytest.raises(ValueError, match=r"determinant <= 0 \(got -1.0\) at index \(1, 1\): a rot"):
        qb.from_matrix(m)


def test_from_matrix_nan_propagates():
    m = np.stack([np.eye(3), np.full((3, 3), np.nan), np.eye(3)])
    m[2, 0, 1] = np.nan
    q = qb.from_matrix(m)
    np.testing.assert_array_equal(q[0], [1.0, 0.0, 0.0, 0.0])
    assert np.all(np.isnan(q[1:]))


# --- axis-angle -------------------------------------------------------------------------------


def test_to_axis_angle_matches_scipy_rotvec(quats, dtype):
    q, q64 = rounded(quats, dtype)
    axis, angle = qb.to_axis_angle(q)
    assert axis.dtype == dtype and angle.dtype == dtype
    assert axis.shape == (len(q), 3) and angle.shape == (len(q),)
    ref = rot(q64).as_rotvec()
    ref_angle = np.linalg.norm(ref, axis=-1)
    np.testing.assert_allclose(angle, ref_angle, rtol=0, atol=8 * eps(dtype))
    moving = ref_angle > 0
    np.testing.assert_allclose(
        axis[moving], ref[moving] / ref_angle[moving, None], rtol=0, atol=4 * eps(dtype)
    )
    assert np.all((angle >= 0) & (angle <= dtype(np.pi)))
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0, rtol=0, atol=2 * eps(dtype))


def test_to_axis_angle_identity_gives_x_axis_and_zero():
    axis, angle = qb.to_axis_angle([[1.0, 0, 0, 0], [-3.0, 0, 0, 0], [1e-300, 0, 0, 0]])
    np.testing.assert_array_equal(axis, np.tile([1.0, 0.0, 0.0], (3, 1)))
    np.testing.assert_array_equal(angle, 0.0)


def test_to_axis_angle_is_accurate_for_tiny_angles_unlike_acos():
    theta = np.array([1e-10, 1e-7, 3e-5, 1e-150])
    n = np.array([2.0, -1.0, 2.0]) / 3.0
    q = np.concatenate([np.cos(theta / 2)[:, None], np.sin(theta / 2)[:, None] * n], axis=1)
    axis, angle = qb.to_axis_angle(q)
    np.testing.assert_allclose(angle, theta, rtol=4 * EPS64, atol=0)
    np.testing.assert_allclose(axis, np.broadcast_to(n, axis.shape), rtol=0, atol=2 * EPS64)
    # The lecture's 2 acos(w) gives 0 at 1e-10: w rounds to 1.
    assert 2 * np.arccos(q[0, 0]) == 0.0


def test_to_axis_angle_is_accurate_just_short_of_half_turn():
    gap = np.array([1e-7, 1e-12, 1e-15])
    theta = np.pi - gap
    q = np.stack([np.sin(gap / 2), np.cos(gap / 2), 0 * gap, 0 * gap], axis=1)  # cos, sin of th/2
    _, angle = qb.to_axis_angle(q)
    np.testing.assert_allclose(angle, theta, rtol=0, atol=2 * EPS64)
    # doubles near pi are 4e-16 apart, so only the larger gaps are resolved
    np.testing.assert_allclose(np.pi - angle[:2], gap[:2], rtol=1e-3)


def test_to_axis_angle_half_turn_axis_is_canonical():
    axis, angle = qb.to_axis_angle([[0.0, -1, 0, 0], [0.0, 0, -3, 4], [-0.0, 0, 0, -2]])
    np.testing.assert_allclose(axis, [[1.0, 0, 0], [0, 0.6, -0.8], [0, 0, 1]], rtol=0, atol=EPS64)
    np.testing.assert_array_equal(angle, np.pi)


def test_to_axis_angle_is_scale_invariant(quats, rng):
    scale = np.exp(rng.uniform(np.log(1e-6), np.log(1e6), size=(len(quats), 1)))
    a1, t1 = qb.to_axis_angle(quats)
    a2, t2 = qb.to_axis_angle(quats * scale)
    np.testing.assert_allclose(t2, t1, rtol=0, atol=8 * EPS64)
    np.testing.assert_allclose(a2, a1, rtol=0, atol=4 * EPS64)


def test_from_axis_angle_matches_scipy(rng, dtype):
    n = 4000
    axis = rng.normal(size=(n, 3)) * np.exp(rng.uniform(-5, 5, size=(n, 1)))
    angle = rng.uniform(-4 * np.pi, 4 * np.pi, size=n)
    a, a64 = rounded(axis, dtype)
    t, t64 = rounded(angle, dtype)
    q = qb.from_axis_angle(a, t)
    assert q.dtype == dtype and q.shape == (n, 4)
    unit = a64 / np.linalg.norm(a64, axis=-1, keepdims=True)
    ref = Rotation.from_rotvec(unit * t64[:, None]).as_quat(scalar_first=True)
    assert_same_rotation(q, ref, 16 * eps(dtype))
    np.testing.assert_allclose(qb.norm(q), 1.0, rtol=0, atol=2 * eps(dtype))


def test_from_axis_angle_closed_form_and_negative_angles():
    q = qb.from_axis_angle([0.0, 3.0, 0.0], [0.5, -0.5, 2 * np.pi])
    ref = [
        [np.cos(0.25), 0, np.sin(0.25), 0],
        [np.cos(0.25), 0, -np.sin(0.25), 0],
        [-1.0, 0, 0, 0],  # a full turn is -identity: w < 0 beyond pi
    ]
    np.testing.assert_allclose(q, ref, rtol=0, atol=2 * EPS64)


def test_from_axis_angle_on_edge_sampler_round_trips():
    q = edge_quaternions()
    axis, angle = qb.to_axis_angle(q)
    assert_same_rotation(qb.from_axis_angle(axis, angle), q, 4 * EPS64)


def test_from_axis_angle_zero_axis_is_identity(dtype):
    q = qb.from_axis_angle(np.zeros((3, 3), dtype=dtype), np.array([0.0, 1.0, -7.0]))
    assert q.dtype == dtype
    np.testing.assert_array_equal(q, np.tile([1.0, 0, 0, 0], (3, 1)))


@pytest.mark.parametrize(
    "axis_shape, angle_shape, out_shape",
    [
        ((3,), (), (4,)),
        ((5, 3), (), (5, 4)),
        ((3,), (5,), (5, 4)),
        ((5, 3), (5,), (5, 4)),
        ((5, 1, 3), (2,), (5, 2, 4)),
        ((2, 5, 3), (1, 5), (2, 5, 4)),
        ((0, 3), (), (0, 4)),
    ],
)
def test_from_axis_angle_broadcasts(rng, axis_shape, angle_shape, out_shape):
    axis = rng.normal(size=axis_shape)
    angle = rng.uniform(-3, 3, size=angle_shape)
    q = qb.from_axis_angle(axis, angle)
    assert q.shape == out_shape
    a, t = np.broadcast_arrays(axis, angle[..., None])
    unit = a / np.linalg.norm(a, axis=-1, keepdims=True)
    ref = Rotation.from_rotvec((unit * t[..., :1]).reshape(-1, 3)).as_quat(scalar_first=True)
    assert_same_rotation(q.reshape(-1, 4), ref, 8 * EPS64)


def test_from_axis_angle_angle_takes_axis_dtype():
    assert qb.from_axis_angle(np.ones(3, np.float32), np.float64(1.0)).dtype == np.float32
    assert qb.from_axis_angle(np.ones(3), np.ones(2, np.float32)).dtype == np.float64
    assert qb.from_axis_angle([1, 0, 0], 1).dtype == np.float64


# --- rotation vectors -------------------------------------------------------------------------


def test_to_rotvec_matches_scipy(quats, dtype):
    q, q64 = rounded(quats, dtype)
    r = qb.to_rotvec(q)
    assert r.dtype == dtype and r.shape == (len(q), 3)
    np.testing.assert_allclose(r, rot(q64).as_rotvec(), rtol=0, atol=8 * eps(dtype))
    np.testing.assert_allclose(
        qb.to_rotvec(q, degrees=True), rot(q64).as_rotvec(degrees=True), rtol=0,
        atol=8 * 180 / np.pi * eps(dtype),
    )  # fmt: skip


def test_to_rotvec_of_non_unit_and_identity():
    np.testing.assert_array_equal(qb.to_rotvec([[-2.0, 0, 0, 0], [5.0, 0, 0, 0]]), 0.0)
    r = qb.to_rotvec([0.0, 0.0, 7.0, 0.0])
    np.testing.assert_allclose(r, [0.0, np.pi, 0.0], rtol=0, atol=2 * EPS64)


def test_from_rotvec_matches_scipy(rng, dtype):
    n = 4000
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    special = [0, 1e-12, 1e-8, 1e-3, 1e-3 * (1 + 1e-9), np.pi, 2 * np.pi, 7]
    theta = np.concatenate([rng.uniform(0, 3 * np.pi, n - len(special)), special])
    r, r64 = rounded(axis * theta[:, None], dtype)
    q = qb.from_rotvec(r)
    assert q.dtype == dtype and q.shape == (n, 4)
    assert_same_rotation(q, Rotation.from_rotvec(r64).as_quat(scalar_first=True), 4 * eps(dtype))
    np.testing.assert_allclose(qb.norm(q), 1.0, rtol=0, atol=2 * eps(dtype))
    deg = qb.from_rotvec(np.degrees(r64).astype(dtype), degrees=True)
    ref = Rotation.from_rotvec(np.degrees(r64), degrees=True).as_quat(scalar_first=True)
    assert_same_rotation(deg, ref, 8 * eps(dtype))


def test_from_rotvec_series_branch_is_exact_for_tiny_vectors():
    r = np.array([[0.0, 0, 0], [1e-10, 0, 0], [0, -3e-4, 4e-4]])
    q = qb.from_rotvec(r)
    theta = np.linalg.norm(r, axis=-1)
    # closed form with sin(t/2)/t evaluated where it is safe (t > 0)
    f = np.where(theta > 0, np.sin(theta / 2) / np.where(theta > 0, theta, 1), 0.5)
    ref = np.concatenate([np.cos(theta / 2)[:, None], f[:, None] * r], axis=1)
    np.testing.assert_allclose(q, ref, rtol=2 * EPS64, atol=0)


def test_rotvec_round_trips(quats, dtype):
    q = quats.astype(dtype)
    r = qb.to_rotvec(q)
    assert_same_rotation(qb.from_rotvec(r), q, 8 * eps(dtype))
    assert_same_rotation(qb.from_rotvec(qb.to_rotvec(q, degrees=True), degrees=True), q,
                         16 * eps(dtype))  # fmt: skip


# --- round trips ------------------------------------------------------------------------------


def test_matrix_round_trip(quats, dtype):
    q = quats.astype(dtype)
    back = qb.from_matrix(qb.to_matrix(q))
    assert_same_rotation(back, q, 4 * eps(dtype))
    assert np.all(back[:, 0] >= 0)
    m = rot(quats).as_matrix().astype(dtype)
    np.testing.assert_allclose(qb.to_matrix(qb.from_matrix(m)), m, rtol=0, atol=8 * eps(dtype))


def test_axis_angle_round_trip(quats, dtype):
    q = quats.astype(dtype)
    assert_same_rotation(qb.from_axis_angle(*qb.to_axis_angle(q)), q, 8 * eps(dtype))


def test_non_unit_round_trips_give_the_direction(quats, rng):
    q = quats * np.exp(rng.uniform(-3, 3, size=(len(quats), 1)))
    unit = quats
    assert_same_rotation(qb.from_matrix(qb.to_matrix(q)), unit, 8 * EPS64)
    assert_same_rotation(qb.from_rotvec(qb.to_rotvec(q)), unit, 8 * EPS64)
    assert_same_rotation(qb.from_axis_angle(*qb.to_axis_angle(q)), unit, 8 * EPS64)


# --- scalar-last order and scipy --------------------------------------------------------------


def test_xyzw_matches_scipy_scalar_last(quats, dtype):
    q = quats.astype(dtype)
    xyzw = qb.to_xyzw(q)
    assert xyzw.dtype == dtype and xyzw.flags.c_contiguous
    np.testing.assert_array_equal(xyzw, q[:, [1, 2, 3, 0]])
    # scipy reads it (scalar last, its default) as the same rotations
    np.testing.assert_allclose(
        Rotation.from_quat(xyzw).as_matrix(), rot(q).as_matrix(), rtol=0, atol=4 * eps(dtype)
    )
    np.testing.assert_array_equal(qb.from_xyzw(xyzw), q)
    np.testing.assert_array_equal(qb.to_xyzw([1, 2, 3, 4]), [2.0, 3.0, 4.0, 1.0])
    np.testing.assert_array_equal(qb.from_xyzw([1, 2, 3, 4]), [4.0, 1.0, 2.0, 3.0])


def test_xyzw_returns_new_arrays_without_normalizing():
    q = np.array([[2.0, 0.0, 0.0, 0.0], [0.0, 1.0, 1.0, 1.0]])
    for f in (qb.to_xyzw, qb.from_xyzw):
        out = f(q)
        assert not np.shares_memory(out, q)
        np.testing.assert_array_equal(np.sort(out, axis=-1), np.sort(q, axis=-1))


def test_to_scipy_matches_from_quat(quats):
    r = qb.to_scipy(quats)
    assert isinstance(r, Rotation) and len(r) == len(quats)
    np.testing.assert_allclose(r.as_matrix(), qb.to_matrix(quats), rtol=0, atol=6 * EPS64)
    ref = Rotation.from_quat(quats, scalar_first=True).as_quat(scalar_first=True)
    np.testing.assert_array_equal(qb.from_scipy(r), ref)


def test_scipy_shapes_single_stacked_empty():
    one = qb.to_scipy([1.0, 0, 0, 0])
    assert one.single
    assert qb.from_scipy(one).shape == (4,)
    stack = qb.to_scipy(np.tile([0.0, 1, 0, 0], (1, 1)))
    assert not stack.single and len(stack) == 1
    assert qb.from_scipy(stack).shape == (1, 4)
    assert qb.from_scipy(Rotation.identity(3)).shape == (3, 4)
    out = qb.from_scipy(Rotation.from_quat(np.zeros((0, 4))))
    assert out.shape == (0, 4) and out.flags.c_contiguous


@pytest.mark.skipif(not hasattr(Rotation, "shape"), reason="N-d Rotation needs scipy >= 1.16")
def test_scipy_keeps_multidimensional_shape(quats):
    q = quats[:24].reshape(2, 3, 4, 4)
    r = qb.to_scipy(q)
    assert r.shape == (2, 3, 4)
    back = qb.from_scipy(r)
    assert back.shape == (2, 3, 4, 4)
    assert_same_rotation(back, q, 2 * EPS64)


def test_scipy_round_trip_non_unit_and_float32(quats):
    q = (3.0 * quats).astype(np.float32)
    back = qb.from_scipy(qb.to_scipy(q))
    assert_same_rotation(back, quats, 4 * EPS32)


def test_from_scipy_rejects_other_objects():
    msg = r"Expected `rotation` to be a scipy.spatial.transform.Rotation, got ndarray"
    with pytest.raises(TypeError, match=msg):
        qb.from_scipy(np.array([1.0, 0, 0, 0]))


def test_to_scipy_zero_quaternion():
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(2,\)"):
        qb.to_scipy(np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]]))


@pytest.mark.parametrize("func, arg", [(qb.to_scipy, [1.0, 0, 0, 0]), (qb.from_scipy, None)])
def test_scipy_missing_is_a_clear_import_error(monkeypatch, func, arg):
    monkeypatch.setitem(sys.modules, "scipy.spatial.transform", None)
    msg = r"needs scipy, which is not installed: pip install quatbatch\[scipy\]"
    with pytest.raises(ImportError, match=msg):
        func(arg)


# --- dtypes, shapes, layouts, empty, parallel ----------------------------------------------------

def make_input(func, lead, rng):
    q = random_quaternions(int(np.prod(lead)), seed=3).reshape(*lead, 4)
    if func is qb.from_matrix:
        return rot(q.reshape(-1, 4)).as_matrix().reshape(*lead, 3, 3)
    if func is qb.from_rotvec:
        return rot(q.reshape(-1, 4)).as_rotvec().reshape(*lead, 3)
    return q


ALL_UNARY = [
    (qb.to_matrix, ((3, 3),)),
    (qb.from_matrix, ((4,),)),
    (qb.to_axis_angle, ((3,), ())),
    (qb.to_rotvec, ((3,),)),
    (qb.from_rotvec, ((4,),)),
    (qb.to_xyzw, ((4,),)),
    (qb.from_xyzw, ((4,),)),
]
UNARY_IDS = [f.__name__ for f, _ in ALL_UNARY]


def as_tuple(out):
    return out if isinstance(out, tuple) else (out,)


@pytest.mark.parametrize("func, cores", ALL_UNARY, ids=UNARY_IDS)
@pytest.mark.parametrize("lead", [(), (5,), (4, 3), (0,), (2, 0, 3)])
def test_shapes_and_dtypes(func, cores, lead, dtype, rng):
    x = make_input(func, lead, rng).astype(dtype)
    outs = as_tuple(func(x))
    assert len(outs) == len(cores)
    for out, core in zip(outs, cores, strict=True):
        assert isinstance(out, np.ndarray)
        assert out.shape == lead + core and out.dtype == dtype and out.flags.c_contiguous
    if lead and np.prod(lead) > 0:  # each row is the row computed alone
        flat = x.reshape(-1, *x.shape[len(lead) :])
        for out, row in zip(outs, as_tuple(func(flat[-1])), strict=True):
            np.testing.assert_array_equal(out.reshape(-1, *out.shape[len(lead) :])[-1], row)


@pytest.mark.parametrize("func, cores", ALL_UNARY, ids=UNARY_IDS)
def test_integer_and_list_input_become_float64(func, cores):
    x = {qb.from_matrix: np.eye(3, dtype=int), qb.from_rotvec: [0, 0, 0]}.get(func, [1, 0, 0, 0])
    for out in as_tuple(func(x)):
        assert out.dtype == np.float64


@pytest.mark.parametrize("func, cores", ALL_UNARY, ids=UNARY_IDS)
def test_strided_fortran_readonly_inputs_unchanged(func, cores, rng):
    base = make_input(func, (6, 5), rng)
    ref = as_tuple(func(base.copy()))
    strided = np.repeat(base, 2, axis=1)[:, ::2]  # non-contiguous view
    fortran = np.asfortranarray(base)
    readonly = base.copy()
    readonly.flags.writeable = False
    for x in (strided, fortran, readonly):
        before = x.copy()
        for out, r in zip(as_tuple(func(x)), ref, strict=True):
            np.testing.assert_array_equal(out, r)
        np.testing.assert_array_equal(x, before)


def test_from_axis_angle_strided_readonly_unchanged(rng):
    axis = np.asfortranarray(rng.normal(size=(4, 3)))
    angle = np.repeat(rng.normal(size=4), 3)[::3]
    angle.flags.writeable = False
    a0, t0 = axis.copy(), angle.copy()
    q = qb.from_axis_angle(axis, angle)
    np.testing.assert_array_equal(q, qb.from_axis_angle(a0.copy(order="C"), t0.copy()))
    np.testing.assert_array_equal(axis, a0)
    np.testing.assert_array_equal(angle, t0)


def test_inputs_unchanged_scipy(quats):
    q = quats.copy()
    qb.from_scipy(qb.to_scipy(q))
    np.testing.assert_array_equal(q, quats)


def test_empty_from_axis_angle_and_rotations():
    assert qb.from_axis_angle(np.zeros((0, 3)), np.zeros(0)).shape == (0, 4)
    axis, angle = qb.to_axis_angle(np.zeros((0, 4), np.float32))
    assert axis.shape == (0, 3) and angle.shape == (0,) and angle.dtype == np.float32


def test_parallel_path_agrees_with_serial(quats, rng, parallel_path, monkeypatch):
    m = rot(quats).as_matrix()
    r = rot(quats).as_rotvec()
    axis = rng.normal(size=(len(quats), 3))
    angle = rng.normal(size=len(quats))

    def run():
        return [
            qb.to_matrix(quats), qb.from_matrix(m), *qb.to_axis_angle(quats),
            qb.from_axis_angle(axis, angle), qb.from_axis_angle(axis[0], angle),
            qb.to_rotvec(quats), qb.to_rotvec(quats, degrees=True), qb.from_rotvec(r),
        ]  # fmt: skip

    parallel = run()
    monkeypatch.setattr(jit, "PARALLEL_THRESHOLD", 10**12)
    serial = run()
    for p, s in zip(parallel, serial, strict=True):
        np.testing.assert_array_equal(p, s)


def test_parallel_path_reports_errors(parallel_path):
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(1,\)"):
        qb.to_matrix([[1.0, 0, 0, 0], [0, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"determinant <= 0 \(got -1.0\) at index \(0,\)"):
        qb.from_matrix([-np.eye(3), np.eye(3)])


# --- NaN --------------------------------------------------------------------------------------


def test_nan_propagates():
    q = np.array([[np.nan, 0, 0, 0], [1.0, 0, 0, 0]])
    assert np.all(np.isnan(qb.to_matrix(q)[0])) and not np.any(np.isnan(qb.to_matrix(q)[1]))
    axis, angle = qb.to_axis_angle(q)
    assert np.isnan(angle[0]) and np.all(np.isnan(axis[0]))
    np.testing.assert_array_equal(axis[1], [1.0, 0, 0])
    assert angle[1] == 0.0
    assert np.all(np.isnan(qb.to_axis_angle([1.0, np.nan, 0, 0])[0]))
    assert np.all(np.isnan(qb.to_rotvec(q)[0]))
    assert np.all(np.isnan(qb.from_rotvec([np.nan, 0, 0])))
    assert np.all(np.isnan(qb.from_axis_angle([1.0, 0, 0], np.nan)))
    assert np.all(np.isnan(qb.from_axis_angle([np.nan, 0, 0], 1.0)))


# --- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "func, arg, name, core",
    [
        (qb.to_matrix, np.zeros((5, 3)), "q", r"\(\.\.\., 4\), got \(5, 3\)"),
        (qb.to_axis_angle, np.zeros(3), "q", r"\(\.\.\., 4\), got \(3,\)"),
        (qb.to_rotvec, np.zeros((2, 5)), "q", r"\(\.\.\., 4\), got \(2, 5\)"),
        (qb.to_xyzw, np.zeros(()), "q", r"\(\.\.\., 4\), got \(\)"),
        (qb.from_xyzw, np.zeros((4, 3)), "a", r"\(\.\.\., 4\), got \(4, 3\)"),
        (qb.to_scipy, np.zeros((2, 3)), "q", r"\(\.\.\., 4\), got \(2, 3\)"),
        (qb.from_matrix, np.eye(4), "m", r"\(\.\.\., 3, 3\), got \(4, 4\)"),
        (qb.from_matrix, np.zeros((2, 9)), "m", r"\(\.\.\., 3, 3\), got \(2, 9\)"),
        (qb.from_matrix, np.zeros(3), "m", r"\(\.\.\., 3, 3\), got \(3,\)"),
        (qb.from_rotvec, np.zeros((2, 4)), "r", r"\(\.\.\., 3\), got \(2, 4\)"),
    ],
)
def test_wrong_trailing_shape(func, arg, name, core):
    with pytest.raises(ValueError, match=rf"Expected `{name}` to have shape {core}\."):
        func(arg)


def test_from_axis_angle_shape_errors():
    msg = r"Expected `axis` to have shape \(\.\.\., 3\), got \(2, 4\)\."
    with pytest.raises(ValueError, match=msg):
        qb.from_axis_angle(np.zeros((2, 4)), 1.0)
    with pytest.raises(
        ValueError, match=r"Leading shapes do not broadcast: `axis` \(5, 3\), `angle` \(4,\)\."
    ):
        qb.from_axis_angle(np.ones((5, 3)), np.ones(4))


@pytest.mark.parametrize(
    "func, why",
    [
        (qb.to_matrix, "a rotation matrix needs a non-zero quaternion"),
        (qb.to_axis_angle, "the identity is the only rotation without an axis"),
        (qb.to_rotvec, "a rotation vector needs a non-zero quaternion"),
    ],
)
def test_zero_quaternion_names_index(func, why):
    q = np.ones((2, 3, 4))
    q[1, 2] = 0.0
    msg = rf"`q` has a zero-norm quaternion at index \(1, 2\): {why}\."
    with pytest.raises(ValueError, match=msg):
        func(q)
    with pytest.raises(ValueError, match=rf"`q` has a zero-norm quaternion: {why}\."):
        func(np.zeros(4))


@pytest.mark.parametrize(
    "func, arg, name",
    [
        (qb.to_matrix, np.ones(4, dtype=bool), "q"),
        (qb.to_axis_angle, np.ones(4, dtype=complex), "q"),
        (qb.to_rotvec, ["a", "b", "c", "d"], "q"),
        (qb.from_matrix, np.eye(3, dtype=bool), "m"),
        (qb.from_rotvec, np.ones(3, dtype=complex), "r"),
        (qb.to_xyzw, np.ones(4, dtype=object), "q"),
        (qb.from_xyzw, np.ones(4, dtype=bool), "a"),
    ],
)
def test_non_real_input_is_type_error(func, arg, name):
    msg = rf"Expected `{name}` to be an array of real numbers, got dtype"
    with pytest.raises(TypeError, match=msg):
        func(arg)


def test_from_axis_angle_type_errors():
    with pytest.raises(TypeError, match=r"Expected `axis` to be an array of real numbers"):
        qb.from_axis_angle(np.ones(3, dtype=bool), 1.0)
    with pytest.raises(TypeError, match=r"Expected `angle` to be an array of real numbers"):
        qb.from_axis_angle(np.ones(3), 1j)


def test_ragged_input_is_value_error():
    with pytest.raises(ValueError, match=r"Expected `r` to be a rectangular array of numbers"):
        qb.from_rotvec([[1, 2, 3], [1, 2]])


def test_axis_of_a_subnormal_rotation_is_unit():
    """|v| = 3.9e-311 (subnormal): 1 / |v| overflows, x / |v| does not (found by hypothesis)."""
    tiny = 2.22507386e-311
    axis, angle = qb.to_axis_angle(np.array([[1.0, tiny, tiny, tiny]]))
    np.testing.assert_allclose(axis, [[1 / np.sqrt(3)] * 3], rtol=1e-12)
    np.testing.assert_allclose(angle, [2.0 * np.sqrt(3.0) * tiny], rtol=1e-6)
