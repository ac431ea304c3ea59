"""Property-based tests (hypothesis): identities that must hold for every input.

Quaternions are drawn as arbitrary non-degenerate 4-vectors (not only unit ones),
scaled over many orders of magnitude, in float64; each property is an algebraic
identity with an independent reference (the identity itself, or scipy).
"""

from __future__ import annotations

import numpy as np
from conftest import EPS64, EULER_SEQS, assert_same_rotation
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

import quatbatch as qb

settings.register_profile("quatbatch", max_examples=150, deadline=None)
settings.load_profile("quatbatch")

finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)


ROWS = st.integers(1, 8)


@st.composite
def quaternions(draw, n=ROWS, unit=False):
    """(n, 4) quaternions with norm in [1e-3, 1e3] (unit when ``unit``)."""
    rows = draw(n)
    q = draw(arrays(np.float64, (rows, 4), elements=finite))
    norms = np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(norms < 1e-3, [[1.0, 0.0, 0.0, 0.0]], q / np.maximum(norms, 1e-300))
    if unit:
        return q
    scale = draw(arrays(np.float64, (rows, 1), elements=st.floats(-3, 3)))
    return q * 10.0**scale


vectors = arrays(np.float64, (8, 3), elements=st.floats(-100, 100, allow_nan=False, width=64))


@given(quaternions())
def test_q_times_inverse_is_identity(q):
    np.testing.assert_allclose(qb.multiply(q, qb.inverse(q)), qb.identity(len(q)), atol=16 * EPS64)
    np.testing.assert_allclose(qb.multiply(qb.inverse(q), q), qb.identity(len(q)), atol=16 * EPS64)


@given(quaternions(), quaternions())
def test_norm_is_multiplicative(p, q):
    n = min(len(p), len(q))
    p, q = p[:n], q[:n]
    np.testing.assert_allclose(qb.norm(qb.multiply(p, q)), qb.norm(p) * qb.norm(q), rtol=16 * EPS64)


@given(quaternions())
def test_matrix_is_a_proper_rotation_and_round_trips(q):
    m = qb.to_matrix(q)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=32 * EPS64)
    np.testing.assert_allclose(
        m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=32 * EPS64
    )
    back = qb.from_matrix(m)
    assert np.all(back[:, 0] >= 0)
    # up to sign: at w ~ 0 (half turns) rounding may pick either representative
    assert_same_rotation(back, qb.normalize(q), 64 * EPS64)


@given(quaternions(n=st.just(8)), vectors)
def test_rotate_preserves_lengths_and_matches_the_matrix(q, v):
    r = qb.rotate(q, v)
    np.testing.assert_allclose(
        np.linalg.norm(r, axis=1), np.linalg.norm(v, axis=1), rtol=32 * EPS64, atol=1e-12
    )
    np.testing.assert_allclose(r, np.einsum("nij,nj->ni", qb.to_matrix(q), v), atol=1e-12)


@given(quaternions(), quaternions())
def test_composition_matches_matrix_product(p, q):
    n = min(len(p), len(q))
    p, q = p[:n], q[:n]
    np.testing.assert_allclose(
        qb.to_matrix(qb.multiply(p, q)), qb.to_matrix(p) @ qb.to_matrix(q), atol=64 * EPS64
    )


@given(quaternions(), st.sampled_from(EULER_SEQS))
def test_euler_round_trip(q, seq):
    back = qb.from_euler(qb.to_euler(q, seq), seq)
    u = qb.normalize(q)
    # same rotation up to sign; rows next to gimbal lock lose up to ~1e-7 (scipy's band)
    err = np.minimum(np.abs(back - u).max(axis=1), np.abs(back + u).max(axis=1))
    assert err.max() <= 2e-7


@given(quaternions())
def test_rotvec_and_axis_angle_round_trips(q):
    u = qb.normalize(q)
    r = qb.to_rotvec(q)
    assert np.all(np.linalg.norm(r, axis=1) <= np.pi + 4 * EPS64)
    assert_same_rotation(qb.from_rotvec(r), u, 32 * EPS64)
    axis, angle = qb.to_axis_angle(q)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, atol=4 * EPS64)
    assert np.all((angle >= 0) & (angle <= np.pi))
    assert_same_rotation(qb.from_axis_angle(axis, angle), u, 32 * EPS64)


@given(quaternions(unit=True), quaternions(unit=True), st.floats(0.0, 1.0))
def test_slerp_endpoints_and_constant_speed(p, q, t):
    n = min(len(p), len(q))
    p, q = p[:n], q[:n]
    np.testing.assert_array_equal(qb.slerp(p, q, 0.0), qb.normalize(p))
    end = qb.slerp(p, q, 1.0)
    np.testing.assert_allclose(np.abs(np.sum(end * qb.normalize(q), axis=1)), 1.0, atol=4 * EPS64)
    mid = qb.slerp(p, q, t)
    total = qb.angle_between(p, q)
    np.testing.assert_allclose(qb.angle_between(p, mid), t * total, atol=1e-7)
    np.testing.assert_allclose(qb.angle_between(mid, q), (1 - t) * total, atol=1e-7)


@given(quaternions(), st.floats(-3.0, 3.0))
def test_power_matches_scipy(q, t):
    ours = qb.power(q, t)
    theirs = (Rotation.from_quat(q, scalar_first=True) ** t).as_quat(scalar_first=True)
    err = np.minimum(np.abs(ours - theirs).max(axis=1), np.abs(ours + theirs).max(axis=1))
    assert err.max() <= 1e-12


@given(quaternions(n=st.integers(2, 12)))
def test_cumprod_last_is_the_full_product_and_unflip_is_continuous(q):
    full = q[0]
    for row in q[1:]:
        full = qb.multiply(full, row)
    np.testing.assert_allclose(qb.cumprod(q)[-1], full, rtol=1e-12, atol=1e-12 * np.abs(full).max())
    u = qb.unflip(q)
    np.testing.assert_array_equal(np.abs(u), np.abs(q))
    assert np.all(np.sum(u[1:] * u[:-1], axis=1) >= 0)
