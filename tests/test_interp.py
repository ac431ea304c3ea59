"""Tests for quatbatch.interp (slerp, nlerp, power, angle_between) and quatbatch.sequences
(cumprod, unflip, mean): one file, as the shape, layout, twin and error tests cover both.

References: scipy's ``Rotation`` / ``Slerp`` (external oracle) and closed forms
evaluated in long double (x86 80-bit: ~1e-19), so the reference error is far
below the float64 tolerances. Tolerances are stated in units of eps of the
dtype under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import (
    EPS32,
    EPS64,
    assert_finite_where_ref_is,
    assert_same_rotation,
    edge_quaternions,
    random_quaternions,
)
from reference import hamilton
from scipy.spatial.transform import Rotation as R
from scipy.spatial.transform import Slerp

import quatbatch as qb
import quatbatch._jit as jit

LD = np.longdouble
TS = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0, -0.5, 1.5])


def eps_of(dtype):
    return EPS32 if np.dtype(dtype) == np.float32 else EPS64


def rot(q):
    return R.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def quat(r):
    return r.as_quat(scalar_first=True)


def unit_like_kernel(q):
    """``q / |q|`` with the kernel's operation order ((w² + x²) + y²) + z², in q's dtype."""
    w, x, y, z = (q[..., i] for i in range(4))
    return q / np.sqrt(w * w + x * x + y * y + z * z)[..., None]


def dot4(a, b):
    """Dot product in the kernel's order, in the operands' dtype."""
    return (
        a[..., 0] * b[..., 0]
        + a[..., 1] * b[..., 1]
        + a[..., 2] * b[..., 2]
        + a[..., 3] * b[..., 3]
    )


def prepared_ends(q0, q1, shortest):
    """The unit ends the kernels interpolate between (q1 flipped as the kernel flips it)."""
    a = unit_like_kernel(q0)
    b = unit_like_kernel(q1)
    flip = (dot4(a, b) < 0) if shortest else np.zeros(a.shape[:-1], bool)
    return a, np.where(flip[..., None], -b, b), flip


def slerp_ref(q0, q1, t, shortest):
    """The lecture's formula (sin((1-t)θ) a + sin(tθ) b) / sin θ, cos θ = a·b, in long double.

    θ is evaluated as 2 atan2(|a - b|, |a + b|) (the same angle as acos(a·b),
    without the loss of digits near 0 and π). Exact antipodes (a + b = 0, no
    unique arc) come back NaN: they are tested separately.
    """
    a, b, _ = prepared_ends(q0, q1, shortest)
    a, b = a.astype(LD), b.astype(LD)
    t = np.asarray(t, LD)[..., None]
    s = np.linalg.norm(a + b, axis=-1)[..., None]
    d = np.linalg.norm(a - b, axis=-1)[..., None]
    th = 2 * np.arctan2(d, s)
    st = np.sin(th)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (np.sin((1 - t) * th) * a + np.sin(t * th) * b) / st
    out = np.where(st == 0, a + 0 * t, out)
    return np.where(s == 0, np.nan, out), s[..., 0]


def nlerp_ref(q0, q1, t, shortest):
    a, b, _ = prepared_ends(q0, q1, shortest)
    a, b = a.astype(LD), b.astype(LD)
    t = np.asarray(t, LD)[..., None]
    blend = (1 - t) * a + t * b
    n = np.linalg.norm(blend, axis=-1)
    return blend / n[..., None], n


def edge_pairs():
    """Every ordered pair of the edge sampler: identical, antipodal, 180° apart, 1e-10 apart..."""
    e = edge_quaternions()
    i, j = np.meshgrid(np.arange(len(e)), np.arange(len(e)), indexing="ij")
    return e[i.ravel()], e[j.ravel()]


def near_pairs(n, gap, seed):
    q0 = random_quaternions(n, seed)
    q1 = q0 + gap * np.random.default_rng(seed + 1).normal(size=q0.shape)
    return q0, q1 / np.linalg.norm(q1, axis=1, keepdims=True)


def pair_sets():
    e0, e1 = edge_pairs()
    r0, r1 = random_quaternions(3000, 1), random_quaternions(3000, 2)
    n0, n1 = near_pairs(500, 1e-10, 3)
    return np.concatenate([e0, r0, n0, -n0]), np.concatenate([e1, r1, n1, n1])


def err_over(x, ref, tol_scale):
    """Max of |x - ref| / tol_scale (per row, or one number) over the finite reference rows.

    A row where ``x`` is NaN/inf but the reference is finite is a failure (with its
    index): only a NaN reference row (exact antipodes, NaN input) may be left out.
    """
    rows = np.shape(x)[:-1]
    assert np.broadcast_shapes(np.shape(tol_scale), rows) == rows
    ref = np.broadcast_to(np.asarray(ref, LD), np.shape(x))
    assert_finite_where_ref_is(np.asarray(x, np.float64), np.asarray(ref, np.float64))
    e = np.abs(np.asarray(x, LD) - ref).max(axis=-1) / tol_scale
    keep = np.isfinite(ref).all(axis=-1) & np.isfinite(tol_scale)
    return float(e[keep].max()) if keep.any() else 0.0


def test_comparison_helpers_fail_on_one_nan_row():
    """err_over and assert_same_rotation name a NaN/inf row of ours (reference finite)."""
    ref = random_quaternions(6, 40)
    assert err_over(ref, ref.astype(LD), EPS64) == 0
    assert_same_rotation(-ref, ref, 0)
    for row in (0, 4):
        for bad_value in (np.nan, np.inf):
            got = ref.copy()
            got[row, 2] = bad_value
            with pytest.raises(AssertionError, match=rf"1 row\(s\), first \[\({row},\)\]"):
                err_over(got, ref.astype(LD), EPS64)
            with pytest.raises(AssertionError, match=rf"first \[\({row},\)\]"):
                assert_same_rotation(got, ref, 1.0)
    # NaN is accepted where the reference is NaN (an antipode, NaN input), in both helpers
    both = ref.copy()
    both[1] = np.nan
    assert err_over(both, both.astype(LD), EPS64) == 0
    assert_same_rotation(both, both, 0)
    with pytest.raises(AssertionError, match=r"first \[\(1,\)\]"):  # but not a finite row
        assert_same_rotation(ref, both, 1.0)


# --------------------------------------------------------------------------- slerp


@pytest.mark.parametrize("shortest", [True, False])
def test_slerp_matches_closed_form(dtype, shortest):
    q0, q1 = (x.astype(dtype) for x in pair_sets())
    eps = eps_of(dtype)
    for t in TS:
        got = qb.slerp(q0, q1, t.astype(dtype), shortest=shortest)
        assert got.dtype == dtype
        ref, s = slerp_ref(q0, q1, t.astype(dtype), shortest)
        # The long arc between nearly opposite ends is ill conditioned: the plane of the
        # arc is that of a and a + b, so input rounding moves it by eps / |a + b|.
        with np.errstate(divide="ignore"):  # s = 0: exact antipodes, NaN reference rows
            worst = err_over(got, ref, eps * (1 + 1 / s.astype(LD)))
        assert worst <= 4, (t, worst)


def test_slerp_matches_scipy_slerp_objects(dtype):
    q0, q1 = random_quaternions(300, 4), random_quaternions(300, 5)
    e0, e1 = edge_pairs()
    pick = np.random.default_rng(0).choice(len(e0), 300, replace=False)
    q0 = np.concatenate([q0, e0[pick]]).astype(dtype)
    q1 = np.concatenate([q1, e1[pick]]).astype(dtype)
    ts = np.linspace(0, 1, 11)
    got = qb.slerp(q0, q1, ts[:, None].astype(dtype))  # (11, 600, 4)
    worst = 0.0
    for i in range(len(q0)):
        if abs(float(dot4(q0[i].astype(float), q1[i].astype(float)))) < 1e-6:
            continue  # a 180° relative turn: both directions are shortest, choices may differ
        ref = quat(Slerp([0, 1], rot(np.stack([q0[i], q1[i]])))(ts))
        assert_same_rotation(got[:, i], ref, 8 * eps_of(dtype))
        worst = max(worst, np.abs(sign_fix(got[:, i], ref) - ref).max() / eps_of(dtype))
    assert worst <= 8


def sign_fix(q, ref):
    return np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -q, q)


def test_slerp_matches_scipy_on_all_pairs(dtype):
    """Slerp's own definition r0 (r0⁻¹ r1)^t, vectorized over the edge pairs and random pairs."""
    q0, q1 = (x.astype(dtype) for x in pair_sets())
    keep = np.abs(dot4(q0.astype(float), q1.astype(float))) >= 1e-6
    q0, q1 = q0[keep], q1[keep]
    r0, r1 = rot(q0), rot(q1)
    rv = (r0.inv() * r1).as_rotvec()
    for t in TS[:7]:
        ref = quat(r0 * R.from_rotvec(t * rv))
        assert_same_rotation(qb.slerp(q0, q1, dtype(t)), ref, 8 * eps_of(dtype))


@pytest.mark.parametrize("shortest", [True, False])
def test_slerp_ends_are_exact(dtype, shortest):
    q0, q1 = (x.astype(dtype) for x in pair_sets())
    q0 = q0 * dtype(1.7)  # not unit: the ends are the normalized inputs
    a, b, flip = prepared_ends(q0, q1, shortest)
    np.testing.assert_array_equal(qb.slerp(q0, q1, 0.0, shortest=shortest), a)
    at1 = qb.slerp(q0, q1, 1.0, shortest=shortest)
    # At t = 1 the result is q1/|q1|, negated where shortest flipped it. Exact antipodes on
    # the long arc (b == -a) go round the fixed perpendicular and land within 1 eps of b.
    anti = np.all(a == -b, axis=-1)
    assert anti.any() == (not shortest)
    np.testing.assert_array_equal(at1[~anti], b[~anti])
    if anti.any():
        assert np.abs(at1[anti] - b[anti]).max() <= eps_of(dtype)
    assert flip.any() == shortest  # the flipped case is exercised


def test_slerp_shortest_and_long_arc():
    q0 = random_quaternions(2000, 6)
    q1 = random_quaternions(2000, 7)
    q1 = np.where(dot4(q0, q1)[:, None] < 0, -q1, q1)  # the closer representation
    phi = (rot(q0).inv() * rot(q1)).magnitude()  # short rotation angle in [0, π]
    for t in (0.1, 0.3, 0.5, 0.8, 1.0):
        short = qb.slerp(q0, -q1, t)  # flips -q1 back to q1
        np.testing.assert_array_equal(short, qb.slerp(q0, q1, t))
        np.testing.assert_allclose(
            (rot(q0).inv() * rot(short)).magnitude(), t * phi, rtol=0, atol=16 * EPS64
        )
        long = qb.slerp(q0, -q1, t, shortest=False)
        total = 2 * np.pi - phi  # the long way round
        want = t * total
        want = np.where(want > np.pi, 2 * np.pi - want, want)  # folded into [0, π]
        got = (rot(q0).inv() * rot(long)).magnitude()
        np.testing.assert_allclose(got, want, rtol=0, atol=128 * EPS64)  # mostly scipy's rounding
        # ... and in the opposite direction: the long path's rotation axis is minus the short one's.
        if t == 0.1:
            ax_s = (rot(q0).inv() * rot(short)).as_rotvec()
            ax_l = (rot(q0).inv() * rot(long)).as_rotvec()
            assert np.all(np.sum(ax_s * ax_l, axis=1)[phi > 0.1] < 0)


def test_slerp_antipodes_on_long_arc(dtype):
    q0 = random_quaternions(500, 8).astype(dtype)
    ts = np.linspace(0, 1, 9).astype(dtype)
    got = qb.slerp(q0, -q0, ts[:, None], shortest=False)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(
        np.linalg.norm(got.astype(float), axis=-1), 1, atol=4 * eps_of(dtype)
    )
    # 4D angle π t from q0, i.e. rotation angle 2π t folded into [0, π]; t = 1/2 is perpendicular.
    ang = np.stack([(rot(q0).inv() * rot(g)).magnitude() for g in got])
    want = 2 * np.pi * ts.astype(float)[:, None]
    want = np.where(want > np.pi, 2 * np.pi - want, want)
    np.testing.assert_allclose(
        ang, np.broadcast_to(want, ang.shape), rtol=0, atol=8 * eps_of(dtype)
    )
    assert np.abs(dot4(got[4].astype(float), q0.astype(float))).max() <= 4 * eps_of(dtype)
    # with shortest=True, -q0 is q0 itself: constant ((1 - t) a + t a, to rounding)
    same = qb.slerp(q0, -q0, ts[:, None])
    assert np.abs(same - unit_like_kernel(q0)).max() <= eps_of(dtype)


def test_slerp_near_coincident_has_no_nan(dtype):
    eps = eps_of(dtype)
    ts = np.linspace(-0.5, 1.5, 9).astype(dtype)
    for gap in (0.0, 1e-15, 1e-10, 1e-7):
        q0, q1 = near_pairs(500, gap, 9)
        q0, q1 = q0.astype(dtype), q1.astype(dtype)
        for shortest in (True, False):
            got = qb.slerp(q0, q1, ts[:, None], shortest=shortest)
            assert np.all(np.isfinite(got)), gap
            ref, _ = slerp_ref(q0, q1, ts[:, None], shortest)
            assert err_over(got, ref, eps) <= 4
    # identical rows, t anywhere: the normalized input
    q = random_quaternions(100, 10).astype(dtype) * dtype(3)
    got = qb.slerp(q, q, ts[:, None])
    assert np.abs(got - unit_like_kernel(q)).max() <= eps  # (1 - t) a + t a, to rounding


def test_slerp_lecture_example_equal_increments():
    # The lecture: fixed angles (0, 90, 0) to (90, 0, 90), i.e. quaternions
    # (0.7071, 0, 0.7071, 0) to (0.5, 0.5, 0.5, 0.5) (closed forms, scipy cross-check).
    a = np.array([np.sqrt(0.5), 0, np.sqrt(0.5), 0])
    b = np.array([0.5, 0.5, 0.5, 0.5])
    assert_same_rotation(quat(R.from_euler("xyz", [0, 90, 0], degrees=True)), a, 2 * EPS64)
    assert_same_rotation(quat(R.from_euler("xyz", [90, 0, 90], degrees=True)), b, 2 * EPS64)
    ts = np.linspace(0, 1, 11)
    q = qb.slerp(a, b, ts)
    steps = (rot(q[:-1]).inv() * rot(q[1:])).magnitude()  # scipy's angles
    np.testing.assert_allclose(steps, np.radians(9.0), rtol=0, atol=8 * EPS64)
    np.testing.assert_allclose(
        qb.angle_between(q[:-1], q[1:]), np.radians(9.0), rtol=0, atol=8 * EPS64
    )
    assert_same_rotation(q, quat(Slerp([0, 1], rot(np.stack([a, b])))(ts)), 4 * EPS64)
    # nlerp follows the same arc but not at a constant rate (the lecture's point)
    steps_n = qb.angle_between(*(lambda r: (r[:-1], r[1:]))(qb.nlerp(a, b, ts)))
    assert steps_n.max() / steps_n.min() > 1.02


def test_slerp_nan_t_gives_nan_row(dtype):
    q0, q1 = random_quaternions(3, 11).astype(dtype), random_quaternions(3, 12).astype(dtype)
    got = qb.slerp(q0, q1, np.array([0.5, np.nan, 0.5], dtype))
    assert np.all(np.isnan(got[1])) and np.all(np.isfinite(got[[0, 2]]))
    got = qb.slerp(q0[0], -q0[0], np.nan, shortest=False)  # antipode branch too
    assert np.all(np.isnan(got))


# --------------------------------------------------------------------------- nlerp


@pytest.mark.parametrize("shortest", [True, False])
def test_nlerp_matches_closed_form(dtype, shortest):
    q0, q1 = (x.astype(dtype) for x in pair_sets())
    eps = eps_of(dtype)
    for t in TS:
        t = t.astype(dtype)
        with np.errstate(invalid="ignore"):
            ref, n = nlerp_ref(q0, q1, t, shortest)
        ok = n > 0
        if not ok.all():  # only exact antipodes at t = 1/2 on the long arc; that is an error
            assert not shortest and t == 0.5
            with pytest.raises(ValueError, match="opposite quaternions"):
                qb.nlerp(q0, q1, t, shortest=shortest)
            got = qb.nlerp(q0[ok], q1[ok], t, shortest=shortest)
        else:
            got = qb.nlerp(q0, q1, t, shortest=shortest)
        worst = err_over(got, ref[ok], eps * (1 + 1 / n[ok]))  # 1/|blend| conditioning
        assert worst <= 4, (t, worst)


def test_nlerp_ends_are_exact(dtype):
    q0, q1 = (x.astype(dtype) for x in pair_sets())
    for shortest in (True, False):
        a, b, _ = prepared_ends(q0, q1, shortest)
        np.testing.assert_array_equal(qb.nlerp(q0, q1, 0, shortest=shortest), a)
        np.testing.assert_array_equal(qb.nlerp(q0, q1, 1, shortest=shortest), b)


def test_nlerp_zero_blend_message():
    q = np.array([[1.0, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]])
    with pytest.raises(
        ValueError,
        match=r"`q0` and `q1` are opposite .*`t`=0.5 at index \(1,\) "
        r"with shortest=False: the blend is zero",
    ):
        qb.nlerp(q, [[0, 1.0, 0, 0], [-0.5, -0.5, -0.5, -0.5]], 0.5, shortest=False)
    with pytest.raises(ValueError, match=r"blended at `t`=0.5 with shortest=False: the blend"):
        qb.nlerp([0, 0, 1.0, 0], [0, 0, -2.0, 0], 0.5, shortest=False)  # no index for one pair
    # with shortest=True it is simply q0
    np.testing.assert_array_equal(qb.nlerp(q, -q, 0.5), q)
    # NaN t is a NaN row, not a zero-blend error
    assert np.all(np.isnan(qb.nlerp(q[1], -q[1], np.nan, shortest=False)))


# --------------------------------------------------------------------------- power


def test_power_matches_scipy(dtype):
    q = np.concatenate([edge_quaternions(), random_quaternions(3000, 13)]).astype(dtype)
    eps = eps_of(dtype)
    for t in (-2.5, -1.0, -0.5, 0.0, 0.3, 0.5, 1.0, 2.0, 3.7):
        got = qb.power(q, dtype(t))
        assert got.dtype == dtype
        ref = quat(rot(q) ** t)
        assert_same_rotation(got, ref, 8 * eps * max(1.0, abs(t)))
        np.testing.assert_allclose(np.linalg.norm(got.astype(float), axis=1), 1, atol=4 * eps)


def test_power_square_root_squares_back(dtype):
    q = np.concatenate([edge_quaternions(), random_quaternions(2000, 14)]).astype(dtype)
    root = rot(qb.power(q, 0.5))
    assert_same_rotation(quat(root * root), quat(rot(q)), 8 * eps_of(dtype))
    np.testing.assert_array_equal(qb.power(q, 0), np.broadcast_to([1, 0, 0, 0], q.shape))


def test_power_broadcasts_t():
    q = random_quaternions(5, 15)
    t = np.array([0.5, 2.0, -1.0])
    got = qb.power(q, t[:, None])
    assert got.shape == (3, 5, 4)
    for i, ti in enumerate(t):
        np.testing.assert_array_equal(got[i], qb.power(q, ti))
    assert qb.power(q[0], t).shape == (3, 4)
    assert qb.power(q[0] * 4.0, 0.5).shape == (4,)
    np.testing.assert_allclose(qb.power(q * 4.0, 0.5), qb.power(q, 0.5), rtol=0, atol=2 * EPS64)


# --------------------------------------------------------------------------- angle_between


def test_angle_between_matches_scipy(dtype):
    e0, e1 = edge_pairs()
    p = np.concatenate([e0, random_quaternions(3000, 16)]).astype(dtype)
    q = np.concatenate([e1, random_quaternions(3000, 17)]).astype(dtype)
    got = qb.angle_between(p, q)
    assert got.dtype == dtype and got.shape == (len(p),)
    ref = (rot(p).inv() * rot(q)).magnitude()
    assert np.abs(got - ref).max() <= 8 * eps_of(dtype)
    assert got.min() >= 0 and got.max() <= np.float32(np.pi)
    # scale invariant and sign blind
    np.testing.assert_allclose(
        qb.angle_between(p * dtype(3), -q), got, rtol=0, atol=4 * eps_of(dtype)
    )


def test_angle_between_tiny_and_broadcast():
    h = 5e-11
    got = qb.angle_between(
        [1.0, 0, 0, 0], [[np.cos(h), np.sin(h), 0, 0], [np.sin(h), -np.cos(h), 0, 0]]
    )
    np.testing.assert_allclose(got, [2 * h, np.pi - 2 * h], rtol=2 * EPS64)
    p = random_quaternions(6, 18).reshape(6, 1, 4)
    q = random_quaternions(5, 19).reshape(1, 5, 4)
    got = qb.angle_between(p, q)
    assert got.shape == (6, 5)
    ref = (
        rot(np.broadcast_to(p, (6, 5, 4)).reshape(-1, 4)).inv()
        * rot(np.broadcast_to(q, (6, 5, 4)).reshape(-1, 4))
    ).magnitude()
    np.testing.assert_allclose(got.ravel(), ref, rtol=0, atol=8 * EPS64)
    assert qb.angle_between(p[0, 0], q[0, 0]).shape == ()


# --------------------------------------------------------------------------- cumprod


def scipy_cumprod(q):
    """Running product by scipy: r_k = r_{k-1} * R(q_k), each rescaled by the input norms."""
    out = np.empty(q.shape, dtype=np.float64)
    acc = rot(q[0])
    out[0] = quat(acc)
    for k in range(1, len(q)):
        acc = acc * rot(q[k])
        out[k] = quat(acc)
    # scipy normalizes; the kernel multiplies the values as given: scale by the norm products.
    norms = np.cumprod(np.linalg.norm(q.astype(np.float64), axis=-1))
    return out * norms[:, None]


def test_cumprod_matches_scipy_loop(dtype):
    steps = random_quaternions(400, 20)
    steps = np.concatenate([edge_quaternions()[:40], steps]).astype(dtype)
    got = qb.cumprod(steps)
    assert got.dtype == dtype and got.shape == steps.shape
    ref = scipy_cumprod(steps)
    err = np.abs(sign_fix(got.astype(float), ref) - ref).max()
    if dtype == np.float32:
        # accumulated in float64: only the final rounding to float32 remains
        assert err <= EPS32
    else:
        assert err <= 4 * np.sqrt(len(steps)) * EPS64
    # no renormalization: the norm drifts by rounding only
    np.testing.assert_allclose(
        np.linalg.norm(got.astype(float), axis=1), 1, atol=64 * eps_of(dtype)
    )


def test_cumprod_matches_long_double_loop(dtype):
    steps = np.concatenate([edge_quaternions(), random_quaternions(1000, 44)]).astype(dtype)
    acc = steps[0].astype(LD)
    ref = [acc]
    for k in range(1, len(steps)):
        acc = hamilton(acc, steps[k], dtype=LD)
        ref.append(acc)
    err = np.abs(qb.cumprod(steps) - np.array(ref)).max()
    if dtype == np.float32:
        assert err <= EPS32 / 2 * 1.01  # the float64 running product, rounded once to float32
    else:
        assert err <= np.sqrt(len(steps)) * EPS64


def test_cumprod_axis(dtype):
    q = random_quaternions(4 * 30 * 3, 21).reshape(4, 30, 3, 4).astype(dtype)
    got = qb.cumprod(q, axis=1)
    assert got.shape == q.shape and got.flags.c_contiguous
    for i in range(4):
        for j in range(3):
            ref = scipy_cumprod(q[i, :, j])
            assert_same_rotation(got[i, :, j], ref, 8 * np.sqrt(30) * eps_of(dtype))
    np.testing.assert_array_equal(qb.cumprod(q, axis=-2), got)
    np.testing.assert_array_equal(qb.cumprod(q, axis=0)[:, 5, 1], qb.cumprod(q[:, 5, 1]))
    np.testing.assert_array_equal(qb.cumprod(q, axis=2)[3, 7], qb.cumprod(q[3, 7]))


def test_cumprod_is_post_multiplication():
    # body-frame increments: a quarter turn about x, then (in the new frame) about y
    s = np.sqrt(0.5)
    got = qb.cumprod([[s, s, 0, 0], [s, 0, s, 0]])
    np.testing.assert_allclose(got[1], [0.5, 0.5, 0.5, 0.5], rtol=0, atol=2 * EPS64)  # q0 q1
    assert_same_rotation(got[1], quat(R.from_euler("XY", [90, 90], degrees=True)), 2 * EPS64)


# --------------------------------------------------------------------------- unflip


def unflip_loop(q):
    """NumPy loop along axis 0; NaN and zero rows are copied and skipped as predecessor."""
    q = np.asarray(q)
    out = q.copy()
    ref = None
    for k in range(len(q)):
        row = q[k]
        if ref is not None and dot4(row.astype(np.float64), ref.astype(np.float64)) < 0:
            row = -row
        out[k] = row
        n2 = float(np.sum(row.astype(np.float64) ** 2))
        if n2 != 0 and n2 == n2:
            ref = row
    return out


def test_unflip_matches_loop(dtype):
    # a smooth track with random sign jumps, and independent random rows
    track = qb.slerp(
        random_quaternions(1, 22)[0], random_quaternions(1, 23)[0], np.linspace(0, 1, 200)
    )
    signs = np.where(np.random.default_rng(24).random(200) < 0.4, -1.0, 1.0)
    jumpy = (track * signs[:, None]).astype(dtype)
    got = qb.unflip(jumpy)
    assert got.dtype == dtype
    np.testing.assert_array_equal(got, unflip_loop(jumpy))
    np.testing.assert_array_equal(got, track.astype(dtype) * signs[0])  # continuity restored
    rows = np.concatenate([random_quaternions(300, 25), edge_quaternions()]).astype(dtype)
    rows[[10, 11, 50]] = np.nan
    rows[[20, 70]] = 0.0
    got = qb.unflip(rows)
    np.testing.assert_array_equal(got, unflip_loop(rows))
    flipped = qb.unflip(np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0]], dtype))
    np.testing.assert_array_equal(flipped[1], [1, 0, 0, 0])
    assert not np.signbit(flipped).any()  # a flip never turns 0 into -0
    np.testing.assert_array_equal(np.abs(got), np.abs(rows))


def test_unflip_nan_and_zero_rows_closed_form():
    """Turns about z by a = 0.3, b = 0.5 with the signs written out by hand.

    Rule (README): each row takes the sign nearest the last row that had a finite,
    non-zero norm; NaN and zero rows are copied unchanged and never become that row.
    """
    ca, sa, cb, sb = np.cos(0.15), np.sin(0.15), np.cos(0.25), np.sin(0.25)
    q = np.array(
        [
            [1.0, 0, 0, 0],
            [-ca, 0, 0, -sa],  # dot with row 0 is -cos(0.15) < 0: flipped
            [np.nan, 0, 0, 0],  # copied, skipped as predecessor
            [0.0, 0, 0, 0],  # copied, skipped as predecessor
            [-cb, 0, 0, -sb],  # against row 1 (flipped): -cos(0.1) < 0: flipped
            [cb, 0, 0, sb],  # against row 4 (flipped): +1: kept
        ]
    )
    want = np.array(
        [[1.0, 0, 0, 0], [ca, 0, 0, sa], [np.nan, 0, 0, 0], [0, 0, 0, 0], [cb, 0, 0, sb],
         [cb, 0, 0, sb]]
    )  # fmt: skip
    for dtype in (np.float64, np.float32):
        got = qb.unflip(q.astype(dtype))
        np.testing.assert_array_equal(got, want.astype(dtype))
        assert not np.signbit(got[3]).any()  # the zero row stays +0
    # a NaN first row: the next finite row becomes the reference and is kept as given
    got = qb.unflip(np.array([[np.nan] * 4, [-1.0, 0, 0, 0], [1.0, 0, 0, 0]]))
    np.testing.assert_array_equal(got[1:], [[-1.0, 0, 0, 0], [-1.0, 0, 0, 0]])


def test_unflip_axis():
    q = random_quaternions(3 * 40 * 2, 26).reshape(3, 40, 2, 4)
    got = qb.unflip(q, axis=1)
    for i in range(3):
        for j in range(2):
            np.testing.assert_array_equal(got[i, :, j], unflip_loop(q[i, :, j]))
    np.testing.assert_array_equal(qb.unflip(q, axis=-3)[:, 5, 1], unflip_loop(q[:, 5, 1]))


# --------------------------------------------------------------------------- mean


def clustered(n, seed, spread=0.4):
    """Rotations scattered around a random centre (a well separated largest eigenvalue)."""
    rng = np.random.default_rng(seed)
    centre = rot(random_quaternions(1, seed)[0])
    q = quat(centre * R.from_rotvec(spread * rng.normal(size=(n, 3))))
    return q * np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]  # both signs


def test_mean_matches_scipy(dtype):
    q = clustered(3000, 27).astype(dtype)
    got = qb.mean(q)
    assert got.shape == (4,) and got.dtype == dtype and got[0] >= 0
    ref = quat(rot(q).mean())
    assert_same_rotation(got, ref, 16 * eps_of(dtype))
    w = np.random.default_rng(28).random(3000).astype(dtype)
    assert_same_rotation(qb.mean(q, w), quat(rot(q).mean(weights=w)), 16 * eps_of(dtype))
    # unnormalized input, scaled weights: the same mean
    assert_same_rotation(
        qb.mean(q * dtype(5), w * dtype(1e30)), quat(rot(q).mean(weights=w)), 16 * eps_of(dtype)
    )
    # uniform random rotations too (smaller eigengap, looser)
    u = random_quaternions(2000, 29).astype(dtype)
    assert_same_rotation(qb.mean(u), quat(rot(u).mean()), 256 * eps_of(dtype))


def test_mean_axis_and_weight_broadcast():
    q = clustered(6 * 50 * 5, 30).reshape(6, 50, 5, 4)
    r = R.from_quat(q, scalar_first=True)
    for axis in (0, 1, 2, -1):
        got = qb.mean(q, axis=axis)
        ref = quat(r.mean(axis=axis % 3))
        assert got.shape == ref.shape
        assert_same_rotation(got, ref, 16 * EPS64)
        assert np.all(got[..., 0] >= 0)
    w = np.random.default_rng(31).random((50, 1))
    assert_same_rotation(
        qb.mean(q, w, axis=1),
        quat(r.mean(weights=np.broadcast_to(w, (6, 50, 5)), axis=1)),
        16 * EPS64,
    )
    assert_same_rotation(
        qb.mean(q, w), quat(r.mean(weights=np.broadcast_to(w, (6, 50, 5)))), 16 * EPS64
    )
    # scalar weight = unweighted; a zero weight removes a rotation
    np.testing.assert_allclose(qb.mean(q, 2.0), qb.mean(q), rtol=0, atol=4 * EPS64)
    w0 = np.ones(10)
    w0[3] = 0
    assert_same_rotation(
        qb.mean(q[0, :10, 0], w0), qb.mean(np.delete(q[0, :10, 0], 3, axis=0)), 8 * EPS64
    )
    # one quaternion: itself, canonical, normalized
    np.testing.assert_allclose(qb.mean([0, -2.0, 0, 0]), [0, 1, 0, 0])
    # NaN in a set gives a NaN row for that set only
    qn = q[:, :, 0].copy()
    qn[2, 7] = np.nan
    got = qb.mean(qn, axis=1)
    assert np.all(np.isnan(got[2])) and np.all(np.isfinite(np.delete(got, 2, axis=0)))


# --------------------------------------------------------------------------- shapes and layouts


def test_shapes_and_broadcasting():
    a = random_quaternions(6, 32).reshape(6, 1, 4)
    b = random_quaternions(5, 33).reshape(1, 5, 4)
    t = np.linspace(0, 1, 5)
    for f in (qb.slerp, qb.nlerp):
        got = f(a, b, t)
        assert got.shape == (6, 5, 4)
        for i in range(6):
            for j in range(5):
                np.testing.assert_array_equal(got[i, j], f(a[i, 0], b[0, j], t[j]))
        assert f(a[0, 0], b[0, 0], 0.3).shape == (4,)
        assert f(a[:, 0], b[0, 0], 0.3).shape == (6, 4)
        assert f(a[0, 0], b[0, 0], t).shape == (5, 4)
    assert qb.power(a, t).shape == (6, 5, 4)
    assert qb.cumprod(a).shape == (6, 1, 4)
    assert qb.unflip(b[0]).shape == (5, 4)
    assert qb.mean(a).shape == (4,) and qb.mean(a, axis=0).shape == (1, 4)


def test_float32_stays_float32_and_ints_become_float64():
    q32 = random_quaternions(4, 34).astype(np.float32)
    assert qb.slerp(q32, q32[::-1], 0.5).dtype == np.float32  # float64 t takes q's dtype
    assert qb.nlerp(q32, q32, np.float64(0.5)).dtype == np.float32
    assert qb.power(q32, 2).dtype == np.float32
    assert qb.angle_between(q32, q32).dtype == np.float32
    assert qb.cumprod(q32).dtype == qb.unflip(q32).dtype == qb.mean(q32).dtype == np.float32
    assert qb.slerp(q32, q32.astype(np.float64), 0.5).dtype == np.float64
    ints = [[1, 0, 0, 0], [0, 1, 0, 0]]
    for f in (qb.cumprod, qb.unflip, qb.mean):
        assert f(ints).dtype == np.float64
    assert qb.slerp(ints, ints[::-1], 0).dtype == np.float64


def layouts(q):
    """The same values C-contiguous, Fortran-ordered, strided and read-only."""
    f = np.asfortranarray(q)
    big = np.zeros((q.shape[0] * 2, *q.shape[1:-1], 8))
    big[::2, ..., 1::2] = q
    s = big[::2, ..., 1::2]
    ro = q.copy()
    ro.flags.writeable = False
    return [f, s, ro]


def test_layouts_and_inputs_unchanged():
    q0 = random_quaternions(40, 35).reshape(8, 5, 4)
    q1 = random_quaternions(40, 36).reshape(8, 5, 4)
    t = np.linspace(-0.2, 1.2, 40).reshape(8, 5)
    copies = [q0.copy(), q1.copy(), t.copy()]
    funcs = [
        lambda a, b, s: qb.slerp(a, b, s),
        lambda a, b, s: qb.slerp(a, b, s, shortest=False),
        lambda a, b, s: qb.nlerp(a, b, s),
        lambda a, b, s: qb.power(a, s),
        lambda a, b, s: qb.angle_between(a, b),
        lambda a, b, s: qb.cumprod(a, axis=1),
        lambda a, b, s: qb.unflip(b, axis=0),
        lambda a, b, s: qb.mean(a, s * s, axis=1),
    ]
    for f in funcs:
        want = f(q0, q1, t)
        for a, b in zip(layouts(q0), layouts(q1), strict=True):
            np.testing.assert_array_equal(f(a, b, np.asfortranarray(t)), want)
            assert np.array_equal(a, copies[0]) and np.array_equal(b, copies[1])
    for x, c in zip((q0, q1, t), copies, strict=True):
        np.testing.assert_array_equal(x, c)


def test_empty_batches():
    e = np.empty((0, 4))
    assert qb.slerp(e, e, 0.5).shape == (0, 4)
    assert qb.nlerp(e, [1.0, 0, 0, 0], np.empty(0)).shape == (0, 4)
    assert qb.power(e, 2.0).shape == (0, 4)
    assert qb.angle_between(e, e).shape == (0,)
    assert qb.cumprod(e).shape == (0, 4)
    assert qb.unflip(np.empty((3, 0, 4)), axis=1).shape == (3, 0, 4)
    assert qb.cumprod(np.empty((0, 3, 4)), axis=1).shape == (0, 3, 4)
    assert qb.mean(np.empty((3, 0, 4)), axis=0).shape == (0, 4)


# --------------------------------------------------------------------------- parallel twins


def run_all(big):
    q0, q1, t = big
    return [
        qb.slerp(q0, q1, t),
        qb.slerp(q0, q1, t, shortest=False),
        qb.nlerp(q0, q1, t),
        qb.power(q0, t),
        qb.angle_between(q0, q1),
        qb.cumprod(q0.reshape(50, 40, 4)),
        qb.cumprod(q0.reshape(2000, 1, 4)),
        qb.unflip(q0.reshape(50, 40, 4)),
        qb.unflip(q1),
    ]


def test_parallel_twins_agree(parallel_path, monkeypatch):
    big = (random_quaternions(2000, 37), random_quaternions(2000, 38), np.linspace(-1, 2, 2000))
    par = run_all(big)
    m_par = qb.mean(clustered(5000, 39))
    m_axis_par = qb.mean(clustered(5000, 39).reshape(100, 50, 4), axis=1)
    monkeypatch.setattr(jit, "PARALLEL_THRESHOLD", 10**18)
    for a, b in zip(par, run_all(big), strict=True):
        np.testing.assert_array_equal(a, b)
    # the parallel mean also splits a single set into slices: same result to rounding
    assert_same_rotation(m_par, qb.mean(clustered(5000, 39)), 8 * EPS64)
    np.testing.assert_array_equal(
        m_axis_par, qb.mean(clustered(5000, 39).reshape(100, 50, 4), axis=1)
    )
    assert_same_rotation(m_par, quat(rot(clustered(5000, 39)).mean()), 16 * EPS64)


# --------------------------------------------------------------------------- errors


def test_zero_norm_errors():
    q = random_quaternions(3, 40)
    z = q.copy()
    z[1] = 0
    for f in (qb.slerp, qb.nlerp):
        with pytest.raises(ValueError, match=r"`q0` has a zero-norm quaternion at index \(1,\): "):
            f(z, q, 0.5)
        with pytest.raises(
            ValueError,
            match=r"`q1` has a zero-norm quaternion at index \(1,\): "
            f"{f.__name__} needs non-zero endpoints",
        ):
            f(q, z, 0.5)
        with pytest.raises(ValueError, match=r"`q1` has a zero-norm quaternion: "):
            f(q, [0, 0, 0, 0], 0.5)
    with pytest.raises(
        ValueError, match=r"`q` has a zero-norm quaternion at index \(1,\): a power"
    ):
        qb.power(z, 0.5)
    with pytest.raises(
        ValueError, match=r"`p` has a zero-norm quaternion at index \(1,\): an angle"
    ):
        qb.angle_between(z, q)
    with pytest.raises(
        ValueError, match=r"`q` has a zero-norm quaternion at index \(1,\): an angle"
    ):
        qb.angle_between(q, z)
    with pytest.raises(
        ValueError, match=r"`q` has a zero-norm quaternion at index \(1,\): the mean"
    ):
        qb.mean(z)


def test_shape_and_type_errors():
    q = random_quaternions(3, 41)
    with pytest.raises(
        ValueError, match=r"Expected `q0` to have shape \(\.\.\., 4\), got \(3, 3\)\."
    ):
        qb.slerp(q[:, :3], q, 0.5)
    with pytest.raises(
        ValueError, match=r"Expected `q1` to have shape \(\.\.\., 4\), got \(3,\)\."
    ):
        qb.nlerp(q, [1, 2, 3], 0.5)
    with pytest.raises(
        ValueError,
        match=r"Leading shapes do not broadcast: `q0` \(3, 4\), `q1` "
        r"\(3, 4\), `t` \(2,\)\.",
    ):
        qb.slerp(q, q, [0.1, 0.2])
    with pytest.raises(
        ValueError, match=r"Leading shapes do not broadcast: `q` \(3, 4\), `t` \(4,\)"
    ):
        qb.power(q, np.zeros(4))
    with pytest.raises(
        ValueError, match=r"Leading shapes do not broadcast: `p` \(3, 4\), `q` \(2, 4\)"
    ):
        qb.angle_between(q, q[:2])
    with pytest.raises(
        TypeError, match=r"Expected `t` to be an array of real numbers, got dtype bool"
    ):
        qb.slerp(q, q, True)
    with pytest.raises(TypeError, match=r"Expected `t` to be an array of real numbers"):
        qb.power(q, 0.5j)
    with pytest.raises(
        TypeError, match=r"Expected `p` to be an array of real numbers, got dtype complex"
    ):
        qb.angle_between(q.astype(complex), q)
    with pytest.raises(
        TypeError, match=r"Expected `q` to be an array of real numbers, got dtype <U1"
    ):
        qb.cumprod(["a", "b", "c", "d"])


def test_axis_errors():
    q = random_quaternions(6, 42).reshape(2, 3, 4)
    for f in (qb.cumprod, qb.unflip):
        with pytest.raises(
            ValueError,
            match=rf"Expected `q` to have at least one leading axis for "
            rf"{f.__name__}, shape \(N, \.\.\., 4\), got \(4,\)\.",
        ):
            f(q[0, 0])
        with pytest.raises(
            ValueError, match=r"`axis`=2 is out of range for an array with 2 leading axes"
        ):
            f(q, axis=2)
        with pytest.raises(ValueError, match=r"`axis`=-3 is out of range"):
            f(q, axis=-3)
        with pytest.raises(TypeError, match=r"Expected `axis` to be an integer, got float"):
            f(q, axis=1.0)
    with pytest.raises(
        ValueError, match=r"`axis`=2 is out of range for an array with 2 leading axes"
    ):
        qb.mean(q, axis=2)
    with pytest.raises(
        ValueError, match=r"`axis`=0 is out of range for an array with 0 leading axes"
    ):
        qb.mean(q[0, 0], axis=0)


def test_mean_errors():
    q = random_quaternions(6, 43).reshape(2, 3, 4)
    with pytest.raises(ValueError, match=r"Expected `weights` to be non-negative and finite\."):
        qb.mean(q, [1.0, -1.0, 1.0])
    for bad in (np.nan, np.inf):
        with pytest.raises(ValueError, match=r"Expected `weights` to be non-negative and finite\."):
            qb.mean(q, [1.0, bad, 1.0])
    with pytest.raises(
        ValueError,
        match=r"Expected `weights` to broadcast to the leading shape "
        r"\(2, 3\) of `q`, got \(2,\)\.",
    ):
        qb.mean(q, [1.0, 2.0])
    with pytest.raises(ValueError, match=r"Expected `weights` to broadcast .* got \(1, 2, 3\)\."):
        qb.mean(q, np.ones((1, 2, 3)))
    with pytest.raises(
        ValueError, match=r"`weights` are all zero: the mean needs a positive total"
    ):
        qb.mean(q, 0.0)
    with pytest.raises(ValueError, match=r"`weights` are all zero for the set at index \(1,\): "):
        qb.mean(q, [[1.0, 1, 1], [0, 0, 0]], axis=1)
    with pytest.raises(
        ValueError,
        match=r"`q` of shape \(0, 4\) has no quaternions to average: "
        r"the mean of an empty set is undefined\.",
    ):
        qb.mean(np.empty((0, 4)))
    with pytest.raises(
        ValueError,
        match=r"`q` of shape \(0, 3, 4\) has no quaternions to average "
        r"along `axis`=0",
    ):
        qb.mean(np.empty((0, 3, 4)), axis=0)
    with pytest.raises(TypeError, match=r"Expected `weights` to be an array of real numbers"):
        qb.mean(q, [True, False, True])
