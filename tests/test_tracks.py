"""Keyframe tracks: glTF sampling (step, linear, cubic), squad, resampling, key reduction.

External oracles: scipy's ``Slerp``, the glTF 2.0 specification's formulas written
here in NumPy, the expected values of a third-party glTF implementation
(nanogl-gltf) on the Khronos InterpolationTest and AnimatedTriangle files,
numpy-quaternion's ``squad`` and scipy's ``Rotation.from_euler`` on real CMU
motion capture. Tolerances are in units of the dtype's eps.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import (
    EPS32,
    EPS64,
    SHARED_DATA,
    assert_finite_where_ref_is,
    assert_same_rotation,
    edge_quaternions,
    random_quaternions,
)
from reference import conj, hamilton
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb

MODES = ["step", "linear", "cubic", "squad"]
GLTF = SHARED_DATA / "gltf"
BVH = SHARED_DATA / "bvh" / "cmu_01_01.bvh"
NANOGL = SHARED_DATA / "reference" / "nanogl_gltf_expected_values.json"
needs_data = pytest.mark.skipif(
    not (GLTF.is_dir() and NANOGL.is_file()),
    reason=f"the team's shared data folder {SHARED_DATA} is absent (real glTF files)",
)


def eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


# --------------------------------------------------------------------------- NumPy references


def unit(q):
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def geodesic(p, q):
    """Rotation angle between p and q (any norms, either sign): 4 atan2(|p - q|, |p + q|).

    (For unit p, q at 4-D angle phi, |p - q| = 2 sin(phi/2) and |p + q| = 2 cos(phi/2);
    the rotation angle is 2 phi.)
    """
    p = unit(p)
    q = unit(q)
    q = np.where(np.sum(p * q, axis=-1, keepdims=True) < 0, -q, q)
    return 4.0 * np.arctan2(np.linalg.norm(p - q, axis=-1), np.linalg.norm(p + q, axis=-1))


def test_geodesic_helper_is_scipys_rotation_angle():
    p, q = random_quaternions(500, seed=90), random_quaternions(500, seed=91)
    q[:100] = p[:100] * 1.5  # same rotation, other norm
    q[100:200] = -p[100:200]  # same rotation, other sign
    rel = Rotation.from_quat(p, scalar_first=True).inv() * Rotation.from_quat(q, scalar_first=True)
    np.testing.assert_allclose(geodesic(p, q), rel.magnitude(), rtol=0, atol=1e-7)


def spec_slerp(a, b, u, sign=None):
    """glTF Appendix C slerp on normalized keys: a = acos|d|, s = sign(d) (+1 at d = 0).

    ``sign`` forces s (to check the two arcs of keys exactly 180° apart).
    """
    a = unit(a)
    b = unit(b)
    d = np.sum(a * b, axis=-1, keepdims=True)
    s = np.where(d < 0, -1.0, 1.0) if sign is None else sign
    ang = np.arccos(np.clip(np.abs(d), 0.0, 1.0))
    u = np.asarray(u, dtype=np.float64)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        c0 = np.where(ang > 0, np.sin(ang * (1 - u)) / np.sin(ang), 1 - u)
        c1 = np.where(ang > 0, np.sin(ang * u) / np.sin(ang), u)
    return c0 * a + s * c1 * b


def segments(times, t):
    """(k, u) with times[k] <= t < times[k + 1], clamped ends as (0, 0) and (K - 1, 0)."""
    times = np.asarray(times, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    nxt = np.minimum(k + 1, len(times) - 1)
    span = np.where(nxt > k, times[nxt] - times[k], 1.0)
    u = np.where((t <= times[0]) | (t >= times[-1]), 0.0, (t - times[k]) / span)
    return k, nxt, u


def ref_linear(times, values, t):
    k, nxt, u = segments(times, t)
    return unit(spec_slerp(values[k], values[nxt], u))


def ref_step(times, values, t):
    k, _, _ = segments(times, t)
    return unit(values[k])


def ref_cubic(times, values, a, b, t):
    """glTF CUBICSPLINE from the spec's formula, then normalized."""
    times = np.asarray(times, dtype=np.float64)
    k, nxt, u = segments(times, t)
    extra = (1,) * (np.ndim(values) - 1)  # broadcast over the track axes and the 4
    d = (times[nxt] - times[k]).reshape(*u.shape, *extra)
    u = u.reshape(*u.shape, *extra)
    v = (
        (2 * u**3 - 3 * u**2 + 1) * values[k]
        + d * (u**3 - 2 * u**2 + u) * b[k]
        + (-2 * u**3 + 3 * u**2) * values[nxt]
        + d * (u**3 - u**2) * a[nxt]
    )
    return unit(v)


def qlog(q):
    """Quaternion log of unit q as a 3-vector (half the rotation vector when w >= 0)."""
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = np.arctan2(s, q[..., :1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(s > 0, v * ang / s, 0.0 * v)


def qexp(v):
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(th > 0, np.sin(th) / th, 1.0)
    return np.concatenate([np.cos(th), f * v], axis=-1)


def geo_slerp(p, q, u):
    """p (p^-1 q)^u, not shortest (the squad building block)."""
    return hamilton(p, qexp(np.asarray(u)[..., None] * qlog(hamilton(conj(p), q))))


def ref_squad(times, values, t):
    """Time-weighted Shoemake squad after sign continuity, in NumPy (one track, (K, 4))."""
    times = np.asarray(times, dtype=np.float64)
    q = unit(values).copy()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    a = q.copy()
    b = q.copy()
    for i in range(1, len(q) - 1):
        lp = qlog(hamilton(conj(q[i - 1]), q[i]))
        ln = qlog(hamilton(conj(q[i]), q[i + 1]))
        dp = times[i] - times[i - 1]
        dn = times[i + 1] - times[i]
        a[i] = hamilton(q[i], qexp((lp * dn / dp - ln) / 4))
        b[i] = hamilton(q[i], qexp((lp - ln * dp / dn) / 4))
    k, nxt, u = segments(times, t)
    p = geo_slerp(q[k], q[nxt], u)
    s = geo_slerp(a[k], b[nxt], u)
    return geo_slerp(p, s, 2 * u * (1 - u))


# --------------------------------------------------------------------------- test data


def random_track(k, seed, step=0.8, tracks=()):
    """Sign-scrambled, slightly non-unit keys of a wandering rotation; uneven key times."""
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.2, 1.5, k)) - 1.0
    shape = (k, *tracks)
    rv = np.cumsum(rng.normal(scale=step / np.sqrt(3), size=(*shape, 3)), axis=0)
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat(scalar_first=True).reshape(*shape, 4)
    q *= rng.choice([-1.0, 1.0], size=(*shape, 1)) * rng.uniform(0.999, 1.001, (*shape, 1))
    return times, q


def smooth_track(k, seed, tracks=(), duration=10.0):
    """Sign-scrambled keys of a smooth motion (sums of sines in rotation-vector space)."""
    rng = np.random.default_rng(seed)
    times = np.linspace(0.0, duration, k)
    shape = (*tracks, 3)
    amp = rng.uniform(0.2, 1.5, shape)
    freq = rng.uniform(0.1, 0.8, shape)
    phase = rng.uniform(0.0, 2 * np.pi, shape)
    tt = times.reshape((k,) + (1,) * len(shape))
    rv = amp * np.sin(2 * np.pi * freq * tt + phase)
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat(scalar_first=True).reshape(k, *tracks, 4)
    return times, q * rng.choice([-1.0, 1.0], size=(k, *tracks, 1))


def queries(times, n, seed):
    """Queries inside, before, after and exactly at the keys."""
    rng = np.random.default_rng(seed)
    lo, hi = times[0], times[-1]
    return np.concatenate(
        [rng.uniform(lo, hi, n), [lo - 1.0, lo - 1e-9, hi + 1e-9, hi + 5.0], times]
    )


def cubic_tangents(k, seed, tracks=()):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(k, *tracks, 4)), rng.normal(size=(k, *tracks, 4))


def call(mode, times, values, t, tangents=None, **kw):
    if mode == "cubic":
        a, b = tangents
        return qb.sample(times, values, t, interpolation=mode, in_tangents=a, out_tangents=b, **kw)
    return qb.sample(times, values, t, interpolation=mode, **kw)


# --------------------------------------------------------------------------- linear


def test_linear_matches_scipy_slerp(dtype):
    times, q = random_track(60, seed=1)
    q = q.astype(dtype)
    t = queries(times, 3000, seed=2)
    got = qb.sample(times, q, t)
    assert got.dtype == dtype
    # scipy's Slerp takes the shortest path in SO(3) per segment (the rotation vector
    # of q_k^-1 q_(k+1), angle in [0, pi]): the glTF sign rule as rotations, though it
    # may return the opposite quaternion. It raises outside the range: clip there.
    ref = Slerp(times, Rotation.from_quat(q.astype(np.float64), scalar_first=True))
    want = ref(np.clip(t, times[0], times[-1])).as_quat(scalar_first=True)
    assert_same_rotation(got, want, atol=16 * eps(dtype))


def test_linear_is_the_spec_formula_on_edge_pairs(dtype):
    """Every pair of edge quaternions (identity, 180° turns, 1e-10 rad, antipodes, ...).

    Componentwise against the spec, sign included: v_t = sin(a(1-t))/sin(a) v_k +
    s sin(at)/sin(a) v_(k+1).
    """
    e = edge_quaternions()
    a = np.repeat(e, len(e), axis=0)
    b = np.tile(e, (len(e), 1))
    values = np.stack([a, b]).astype(dtype)  # (2, P, 4): P tracks sharing times [0, 2]
    u = np.linspace(0.0, 1.0, 9)[:-1]
    got = qb.sample([0.0, 2.0], values, 2.0 * u)
    a64, b64 = values.astype(np.float64)
    # At the key time itself the stored key comes back as-is (normalized), not s v_(k+1).
    np.testing.assert_allclose(qb.sample([0.0, 2.0], values, 2.0), unit(b64), rtol=0,
                               atol=2 * eps(dtype))  # fmt: skip
    want = spec_slerp(a64, b64, u[:, None])
    # Keys 180° apart as rotations (dot ~ 1e-17): the sign of rounding noise picks
    # the arc, and either arc is the spec's answer.
    free = np.abs(np.sum(unit(a64) * unit(b64), axis=-1)) < 1e-12
    tol = 8 * eps(dtype)
    np.testing.assert_allclose(got[:, ~free], want[:, ~free], rtol=0, atol=tol)
    err = [np.abs(got[:, free] - spec_slerp(a64, b64, u[:, None], s)[:, free]).max(axis=(0, 2))
           for s in (1.0, -1.0)]  # fmt: skip
    assert free.sum() > 10 and np.minimum(*err).max() <= tol
    assert np.allclose(np.linalg.norm(got, axis=-1), 1.0, rtol=0, atol=4 * eps(dtype))


def test_linear_agrees_with_scipy_on_edge_pairs_off_180():
    e = edge_quaternions()
    a = np.repeat(e, len(e), axis=0)
    b = np.tile(e, (len(e), 1))
    ok = np.abs(np.sum(a * b, axis=1)) > 1e-9  # exact 180° apart: the arc is a free choice
    a, b = a[ok], b[ok]
    u = np.array([0.1, 0.5, 0.9])
    got = qb.sample([0.0, 1.0], np.stack([a, b]), u)
    ra = Rotation.from_quat(a, scalar_first=True)
    rb = Rotation.from_quat(b, scalar_first=True)
    for i, ui in enumerate(u):
        # scipy Slerp's own formula (one Slerp object per pair would be slow): a * (a^-1 b)^u
        want = (ra * Rotation.from_rotvec(ui * (ra.inv() * rb).as_rotvec())).as_quat(
            scalar_first=True
        )
        assert_same_rotation(got[i], want, atol=16 * EPS64)


def test_linear_has_constant_angular_speed_on_each_segment():
    times, q = random_track(8, seed=3)
    t = np.linspace(times[2], times[3], 201)
    got = qb.sample(times, q, t)
    steps = geodesic(got[1:], got[:-1])
    np.testing.assert_allclose(steps, steps.mean(), rtol=1e-9)
    np.testing.assert_allclose(steps.sum(), geodesic(q[2], q[3]), rtol=1e-9)


# --------------------------------------------------------------------------- step, keys, clamping


def test_step_holds_the_previous_key(dtype):
    times, q = random_track(20, seed=4)
    q = q.astype(dtype)
    t = queries(times, 500, seed=5)
    got = qb.sample(times, q, t, interpolation="step")
    np.testing.assert_allclose(got, ref_step(times, q, t), rtol=0, atol=2 * eps(dtype))
    just_before = np.nextafter(times[1:], -np.inf)
    np.testing.assert_allclose(
        qb.sample(times, q, just_before, interpolation="step"),
        unit(q[:-1]),
        rtol=0,
        atol=2 * eps(dtype),
    )


@pytest.mark.parametrize("mode", MODES)
def test_query_at_a_key_returns_that_key_normalized(mode, dtype):
    times, q = random_track(12, seed=6)
    q = (q * np.random.default_rng(7).uniform(0.5, 2.0, (12, 1))).astype(dtype)  # far from unit
    tan = cubic_tangents(12, seed=8)
    got = call(mode, times, q, times, tan)
    want = unit(q)
    if mode == "squad":  # the sign-continuous curve: the key's rotation, maybe negated
        assert_same_rotation(got, want, atol=4 * eps(dtype))
    else:
        np.testing.assert_allclose(got, want, rtol=0, atol=2 * eps(dtype))


@pytest.mark.parametrize("mode", MODES)
def test_clamped_outside_the_key_range(mode):
    times, q = random_track(6, seed=9)
    tan = cubic_tangents(6, seed=10)
    t = [times[0] - 100.0, times[0] - 1e-12, -np.inf, times[-1] + 1e-12, times[-1] + 7.0, np.inf]
    got = call(mode, times, q, t, tan)
    want = unit(q[[0, 0, 0, -1, -1, -1]])
    assert_same_rotation(got, want, atol=2 * EPS64)
    if mode != "squad":
        np.testing.assert_allclose(got, want, rtol=0, atol=2 * EPS64)


@pytest.mark.parametrize("mode", MODES)
def test_one_key_is_a_constant_track(mode, dtype):
    q = np.array([[0.2, -0.4, 0.1, 0.9]], dtype=dtype)
    tan = (np.ones((1, 4)), np.ones((1, 4)))
    got = call(mode, [3.0], q, [-1.0, 3.0, 3.5, 100.0], tan)
    np.testing.assert_allclose(got, np.repeat(unit(q), 4, axis=0), rtol=0, atol=2 * eps(dtype))


@pytest.mark.parametrize("mode", MODES)
def test_nan_query_gives_nan_row(mode):
    times, q = random_track(5, seed=11, tracks=(3,))
    tan = cubic_tangents(5, seed=12, tracks=(3,))
    got = call(mode, times, q, [times[1] + 0.1, np.nan, times[2]], tan)
    assert np.isnan(got[1]).all()
    assert np.isfinite(got[[0, 2]]).all()


@pytest.mark.parametrize("mode", MODES)
def test_sorted_and_shuffled_queries_agree(mode):
    """Sorted queries take the merged-scan path (previous segment as the hint): same numbers."""
    times, q = random_track(40, seed=38, tracks=(2,))
    tan = cubic_tangents(40, seed=39, tracks=(2,))
    t = np.sort(np.concatenate([np.linspace(times[0] - 1, times[-1] + 1, 5000), times]))
    perm = np.random.default_rng(40).permutation(len(t))
    got = call(mode, times, q, t, tan)
    np.testing.assert_array_equal(call(mode, times, q, t[perm], tan), got[perm])
    np.testing.assert_array_equal(call(mode, times, q, t[::-1], tan), got[::-1])
    sparse = t[::700]  # jumps of many segments between consecutive queries
    np.testing.assert_array_equal(call(mode, times, q, sparse, tan), got[::700])


# --------------------------------------------------------------------------- cubic


def test_cubic_matches_numpy_hermite(dtype):
    times, q = random_track(15, seed=13, tracks=(4,))
    a, b = cubic_tangents(15, seed=14, tracks=(4,))
    q, a, b = q.astype(dtype), a.astype(dtype), b.astype(dtype)
    t = queries(times, 800, seed=15)
    got = qb.sample(times, q, t, interpolation="cubic", in_tangents=a, out_tangents=b)
    assert got.dtype == dtype and got.shape == (len(t), 4, 4)
    want = ref_cubic(times, q, a, b, t)
    np.testing.assert_allclose(got, want, rtol=0, atol=32 * eps(dtype))


def test_cubic_tangents_are_scaled_by_the_interval():
    """Doubling all times with halved tangents gives the same curve (d * tangent)."""
    times, q = random_track(6, seed=16)
    a, b = cubic_tangents(6, seed=17)
    t = queries(times, 100, seed=18)
    one = qb.sample(times, q, t, interpolation="cubic", in_tangents=a, out_tangents=b)
    two = qb.sample(2 * times, q, 2 * t, interpolation="CUBICSPLINE", in_tangents=a / 2,
                    out_tangents=b / 2)  # fmt: skip
    np.testing.assert_allclose(one, two, rtol=0, atol=16 * EPS64)


# --------------------------------------------------------------------------- squad


def test_squad_passes_through_every_key(dtype):
    times, q = random_track(25, seed=19, tracks=(2,))
    q = q.astype(dtype)
    got = qb.sample(times, q, times, interpolation="squad")
    assert_same_rotation(got, unit(q), atol=4 * eps(dtype))


def one_sided_derivatives(f, t0, h):
    """Second-order one-sided finite differences from the left and the right of t0."""
    plus = (-3 * f(t0) + 4 * f(t0 + h) - f(t0 + 2 * h)) / (2 * h)
    minus = (3 * f(t0) - 4 * f(t0 - h) + f(t0 - 2 * h)) / (2 * h)
    return minus, plus


def test_squad_has_continuous_first_derivative_at_keys():
    times, q = random_track(12, seed=20, step=0.6)  # uneven spacing: intervals 0.2 .. 1.5
    inner = times[1:-1]
    h = 1e-4 * np.min(np.diff(times))

    def curve(mode):
        return lambda t: qb.sample(times, q, t, interpolation=mode)

    minus, plus = one_sided_derivatives(curve("squad"), inner, h)
    size = np.linalg.norm(plus, axis=-1)
    assert size.min() > 0.05  # the curve is moving at the keys
    jump = np.linalg.norm(plus - minus, axis=-1)
    assert jump.max() <= 1e-6 * size.max(), jump.max()
    # The same check sees the kinks of piecewise slerp (so it can fail).
    minus, plus = one_sided_derivatives(curve("linear"), inner, h)
    assert np.linalg.norm(plus - minus, axis=-1).min() > 1e-2


def test_squad_matches_numpy_reference():
    times, q = random_track(10, seed=21)
    t = queries(times, 500, seed=22)
    got = qb.sample(times, q, t, interpolation="squad")
    assert_same_rotation(got, ref_squad(times, q, t), atol=64 * EPS64)


def test_squad_matches_numpy_quaternion():
    import quaternion  # numpy-quaternion is in [test]: a missing package is a failure, no skip

    times, q = random_track(10, seed=23)
    t = np.random.default_rng(24).uniform(times[0], times[-1], 400)
    got = qb.sample(times, q, t, interpolation="squad")
    r = quaternion.as_quat_array(unit(q))
    want = quaternion.as_float_array(quaternion.squad(r, times, t, unflip_input_rotors=True))
    assert_same_rotation(got, want, atol=1e-12)


@pytest.mark.parametrize("mode", ["linear", "squad"])
def test_edge_quaternions_as_one_track(mode, dtype):
    """Identity, 180° turns, 1e-10 rad steps, antipodes in a row: finite, unit, through keys."""
    e = edge_quaternions().astype(dtype)
    times = np.arange(len(e), dtype=float)
    t = np.linspace(-1, len(e), 20 * len(e))
    got = qb.sample(times, e, t, interpolation=mode)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1, rtol=0, atol=4 * eps(dtype))
    assert_same_rotation(qb.sample(times, e, times, interpolation=mode), e, 4 * eps(dtype))


def test_squad_on_two_keys_is_slerp():
    times, q = random_track(2, seed=25)
    t = np.linspace(times[0], times[1], 50)
    assert_same_rotation(
        qb.sample(times, q, t, interpolation="squad"), qb.sample(times, q, t), atol=8 * EPS64
    )


# --------------------------------------------------------------------------- shapes and layouts


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("tshape", [(), (7,), (3, 5)])
@pytest.mark.parametrize("trail", [(), (4,), (2, 3)])
def test_shapes(mode, tshape, trail):
    times, q = random_track(6, seed=26, tracks=trail)
    tan = cubic_tangents(6, seed=27, tracks=trail)
    t = np.random.default_rng(28).uniform(times[0] - 1, times[-1] + 1, tshape)
    got = call(mode, times, q, t, tan)
    assert got.shape == (*tshape, *trail, 4)
    flat = call(mode, times, q, np.ravel(t), tan)
    np.testing.assert_array_equal(got.reshape(-1, *trail, 4), flat)
    if trail:  # each track alone gives the same numbers
        col = (slice(None),) + (0,) * len(trail)
        one_tan = tuple(x[col] for x in tan)
        np.testing.assert_array_equal(flat[col], call(mode, times, q[col], np.ravel(t), one_tan))


@pytest.mark.parametrize("mode", MODES)
def test_empty_batches(mode):
    times, q = random_track(4, seed=29, tracks=(3,))
    tan = cubic_tangents(4, seed=30, tracks=(3,))
    assert call(mode, times, q, [], tan).shape == (0, 3, 4)
    assert call(mode, times, q, np.zeros((2, 0)), tan).shape == (2, 0, 3, 4)
    empty_tan = tuple(x[:, :0] for x in tan)
    assert call(mode, times, q[:, :0], [0.5, 1.0], empty_tan).shape == (2, 0, 4)
    assert qb.sample_tracks([], [0.0, 1.0], interpolation=mode).shape == (2, 0, 4)


def test_dtypes():
    times, q = random_track(5, seed=31)
    assert qb.sample(times, q.astype(np.float32), [0.5]).dtype == np.float32
    assert qb.sample(times.astype(np.float32), q, np.float32(0.5)).dtype == np.float64
    ints = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]])
    got = qb.sample([0, 1, 2], ints, np.array([0, 1, 2]))
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, ints)
    # float32 key times and float64 queries: a query equal to a stored time hits the key.
    t32 = np.array([0.0, 0.41666666, 0.875], dtype=np.float32)
    got = qb.sample(t32, ints, [float(t32[1])], interpolation="step")
    np.testing.assert_array_equal(got, ints[1:2])


@pytest.mark.parametrize("mode", MODES)
def test_layouts_and_inputs_unchanged(mode):
    times, q = random_track(6, seed=32, tracks=(3,))
    a, b = cubic_tangents(6, seed=33, tracks=(3,))
    t = np.random.default_rng(34).uniform(times[0], times[-1], (4, 5))
    want = call(mode, times, q, t, (a, b))
    big = np.zeros((12, 3, 8))
    big[::2, :, ::2] = q  # strided
    fq = np.asfortranarray(q)
    ro_t = t.T.copy().T  # Fortran-ordered queries
    ro_times = times.copy()
    strided_times = np.repeat(times, 2)[::2]
    for arr in (fq, ro_t, ro_times, a, b):
        arr.flags.writeable = False
    inputs = (big, fq, ro_t, ro_times, strided_times, a, b)
    saved = [x.copy() for x in inputs]
    np.testing.assert_array_equal(call(mode, ro_times, big[::2, :, ::2], ro_t, (a, b)), want)
    np.testing.assert_array_equal(call(mode, strided_times, fq, t, (a, b)), want)
    for x, y in zip(inputs, saved, strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("mode", MODES)
def test_parallel_twin_gives_identical_results(mode, parallel_path):
    times, q = random_track(30, seed=35, tracks=(3,))
    tan = cubic_tangents(30, seed=36, tracks=(3,))
    t = queries(times, 200, seed=37)
    got = call(mode, times, q, t, tan)
    import quatbatch._jit as jit

    jit.PARALLEL_THRESHOLD = 10**18  # back to the serial twin (the fixture restores it)
    np.testing.assert_array_equal(got, call(mode, times, q, t, tan))


# --------------------------------------------------------------------------- sample_tracks


def ragged_tracks(seed, counts=(1, 2, 7, 30, 4)):
    out = []
    for i, k in enumerate(counts):
        times, q = random_track(k, seed=seed + i)
        out.append((times + i * 0.3, q))
    return out


@pytest.mark.parametrize("mode", MODES)
def test_sample_tracks_equals_per_track_sample(mode, dtype):
    tracks = [(ti, qi.astype(dtype)) for ti, qi in ragged_tracks(40)]
    t = np.random.default_rng(41).uniform(-3, 40, (6, 25))
    if mode == "cubic":
        tracks = [(ti, qi, *cubic_tangents(len(ti), seed=i)) for i, (ti, qi) in enumerate(tracks)]
    got = qb.sample_tracks(tracks, t, interpolation=mode)
    assert got.shape == (6, 25, len(tracks), 4) and got.dtype == dtype
    for i, tr in enumerate(tracks):
        tan = tr[2:] if mode == "cubic" else None
        np.testing.assert_array_equal(got[..., i, :], call(mode, tr[0], tr[1], t, tan))


def test_sample_tracks_parallel_and_mixed_dtypes(parallel_path):
    tracks = ragged_tracks(50)
    tracks[1] = (tracks[1][0], tracks[1][1].astype(np.float32))
    t = np.linspace(-1, 30, 300)
    got = qb.sample_tracks(tracks, t)
    assert got.dtype == np.float64  # float32 only when every track is float32
    for i, (ti, qi) in enumerate(tracks):
        np.testing.assert_array_equal(got[:, i], qb.sample(ti, qi.astype(np.float64), t))


# --------------------------------------------------------------------------- resample


def test_resample_fps_endpoints_and_spacing(dtype):
    times, q = random_track(9, seed=60)
    q = q.astype(dtype)
    new_t, new_q = qb.resample(times, q, fps=30)
    assert new_t[0] == times[0] and new_t[-1] == times[-1]
    gaps = np.diff(new_t)
    np.testing.assert_allclose(gaps[:-1], 1 / 30, rtol=1e-9)
    assert 0 < gaps[-1] <= 1 / 30 * (1 + 1e-9)
    assert new_q.dtype == dtype and new_q.shape == (len(new_t), 4)
    np.testing.assert_allclose(new_q[[0, -1]], unit(q[[0, -1]]), rtol=0, atol=2 * eps(dtype))
    np.testing.assert_array_equal(new_q, qb.sample(times, q, new_t))


def test_resample_whole_number_of_frames_and_given_times():
    q = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0]])
    new_t, new_q = qb.resample([0.0, 0.5, 1.0], q, fps=60)
    assert len(new_t) == 61 and new_t[-1] == 1.0 and new_t[30] == 0.5
    np.testing.assert_array_equal(new_q[[0, 30, 60]], q)
    new_t, _ = qb.resample([0.0, 0.1, 0.3], q, fps=10)  # 0.3 * 10 = 2.9999999999999996
    np.testing.assert_allclose(new_t, [0.0, 0.1, 0.2, 0.3], rtol=0, atol=1e-15)
    assert new_t[-1] == 0.3
    new_t, new_q = qb.resample([0.0, 0.5, 1.0], q, t=[0.25, 0.75], interpolation="step")
    np.testing.assert_array_equal(new_t, [0.25, 0.75])
    np.testing.assert_array_equal(new_q, q[:2])
    new_t, new_q = qb.resample([2.0], q[:1], fps=24)  # a single key stays a single frame
    np.testing.assert_array_equal(new_t, [2.0])


def _uniform_frames(t0, t1, fps):
    """times[0] + i / fps up to the last key, which is always a frame (README's rule)."""
    n = int(np.floor((t1 - t0) * fps + 1e-6))
    frames = t0 + np.arange(n + 1) / fps
    return frames if abs(frames[-1] - t1) <= 1e-6 / fps else np.append(frames, t1)


def test_resample_cubic_with_tangents_matches_the_spec_formula(dtype):
    """CUBICSPLINE with in/out tangents, baked at 7 fps: the glTF Hermite in closed form."""
    times, q = random_track(8, seed=160, tracks=(3,))
    a, b = cubic_tangents(8, seed=161, tracks=(3,))
    q, a, b = (x.astype(dtype) for x in (q, a, b))
    new_t, new_q = qb.resample(times, q, fps=7, interpolation="cubic", in_tangents=a,
                               out_tangents=b)  # fmt: skip
    np.testing.assert_allclose(new_t, _uniform_frames(times[0], times[-1], 7), rtol=0, atol=1e-12)
    assert new_q.dtype == dtype and new_q.shape == (len(new_t), 3, 4)
    want = ref_cubic(times, *(x.astype(np.float64) for x in (q, a, b)), new_t)
    np.testing.assert_allclose(new_q, want, rtol=0, atol=32 * eps(dtype))
    # the tangents matter: without them (zero tangents) the curve is another one
    _, flat = qb.resample(times, q, fps=7, interpolation="cubic", in_tangents=0 * a,
                          out_tangents=0 * b)  # fmt: skip
    assert np.abs(flat - new_q).max() > 1e-2
    _, given = qb.resample(times, q, t=new_t[3:9], interpolation="CUBICSPLINE", in_tangents=a,
                           out_tangents=b)  # fmt: skip
    np.testing.assert_allclose(given, want[3:9], rtol=0, atol=32 * eps(dtype))


def test_resample_squad_matches_numpy_quaternion():
    import quaternion  # numpy-quaternion, in [test]: no skip

    times, q = random_track(9, seed=162)
    new_t, new_q = qb.resample(times, q, fps=11, interpolation="squad")
    np.testing.assert_allclose(new_t, _uniform_frames(times[0], times[-1], 11), rtol=0, atol=1e-12)
    r = quaternion.as_quat_array(unit(q))
    want = quaternion.as_float_array(quaternion.squad(r, times, new_t, unflip_input_rotors=True))
    assert_same_rotation(new_q, want, atol=1e-12)


# --------------------------------------------------------------------------- reduce_keys


def reduction_error(times, values, idx):
    """Worst geodesic angle, over every key time and track, of slerp through the kept keys."""
    back = qb.sample(times[idx], values[idx], times)
    assert_finite_where_ref_is(back, values)  # a NaN row fails by its index, not as "nan > tol"
    return float(geodesic(back, values).max())


def uniform_errors(times, values, max_step):
    """[(keys kept, worst error)] of 'every m-th key plus the last', m = 1 .. max_step."""
    n = len(times)
    table = []
    for m in range(1, min(max_step, n - 1) + 1):
        idx = np.unique(np.append(np.arange(0, n, m), n - 1))
        table.append((len(idx), reduction_error(times, values, idx)))
    return table


def uniform_decimation(times, values, tol, max_step=400, table=None):
    """Fewest keys of a uniform decimation (best m up to max_step) meeting tol."""
    table = uniform_errors(times, values, max_step) if table is None else table
    return min(count for count, err in table if err <= tol)


@pytest.mark.parametrize("tol_deg", [0.1, 1.0, 5.0])
def test_reduce_keys_keeps_the_bound(tol_deg, dtype):
    times, q = smooth_track(600, seed=61, tracks=(3,))
    q = q.astype(dtype)
    idx = qb.reduce_keys(times, q, tol_deg, degrees=True)
    assert idx.dtype.kind == "i" and idx[0] == 0 and idx[-1] == 599
    assert np.all(np.diff(idx) > 0)
    assert reduction_error(times, q, idx) <= np.radians(tol_deg)
    assert len(idx) < uniform_decimation(times, q, np.radians(tol_deg))
    radians = qb.reduce_keys(times, q, np.radians(tol_deg))
    np.testing.assert_array_equal(radians, idx)


def test_reduce_keys_special_tracks():
    times = np.arange(50.0)
    half = np.radians(np.r_[np.zeros(10), np.arange(30) * 3.0, np.full(10, 87.0)]) / 2
    q = np.stack([np.cos(half), 0 * half, np.sin(half), 0 * half], axis=-1)
    q[::3] *= -1  # sign flips between keys are the same rotations
    idx = qb.reduce_keys(times, q, 1e-9)
    np.testing.assert_array_equal(idx, [0, 10, 39, 49])  # the three pieces' ends
    assert reduction_error(times, q, idx) <= 1e-9
    two = np.repeat(q[:, None], 2, axis=1)
    np.testing.assert_array_equal(qb.reduce_keys(times, two, 4.0), [0, 49])  # 4 rad > 180°
    np.testing.assert_array_equal(qb.reduce_keys([1.0], q[:1], 0.1), [0])
    np.testing.assert_array_equal(qb.reduce_keys([1.0, 2.0], q[:2], 0.0), [0, 1])
    noisy = random_track(40, seed=62, step=1.0)[1]
    np.testing.assert_array_equal(qb.reduce_keys(times[:40], noisy, 0.0), np.arange(40))
    nan = q.copy()
    nan[20] = np.nan
    assert {19, 20, 21} <= set(qb.reduce_keys(times, nan, 0.1))  # NaN never fits a segment


def test_reduce_keys_at_tolerance_zero_drops_exactly_reproduced_keys():
    # At tolerance 0 a key may go only where the slerp of its neighbours gives it back
    # exactly (error 0 <= 0): constant tracks whose interpolant is exact in binary (the
    # identity, components of 0.5, either sign of each key; float64 or float32 keys)
    # keep just their two end keys, stored in any precision.
    times = np.arange(10.0)
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (10, 1))
    halves = np.tile([0.5, -0.5, 0.5, 0.5], (10, 1))
    halves[::3] *= -1  # the same rotation
    for values, storages in (
        (ident, [None, "float64", "float32", "int16", "int8"]),
        (halves, [None, "float32", "int16", "int8"]),
        (np.stack([ident, halves], axis=1), [None, "int16"]),  # two tracks, one key set
        (halves.astype(np.float32), [None, "float32", "int8"]),
    ):
        for storage in storages:
            idx = qb.reduce_keys(times, values, 0.0, storage=storage)
            np.testing.assert_array_equal(idx, [0, 9], err_msg=f"storage {storage}")
            assert reduction_error(times, values, idx) == 0.0
    # one key turned by 1e-6 rad: it and its neighbours stay, the exact runs go
    bump = ident.copy()
    bump[5] = qb.from_axis_angle([0.0, 0.0, 1.0], 1e-6)
    idx = qb.reduce_keys(times, bump, 0.0)
    np.testing.assert_array_equal(idx, [0, 4, 5, 6, 9])
    assert reduction_error(times, bump, idx) == 0.0


def test_reduce_keys_track_set_is_shared():
    times, q = smooth_track(300, seed=63, tracks=(2, 2))
    tol = np.radians(0.5)
    idx = qb.reduce_keys(times, q, tol)
    assert reduction_error(times, q, idx) <= tol
    for j in range(2):  # one track's own keys are not enough for all of them
        alone = qb.reduce_keys(times, q[:, j, 0], tol)
        assert reduction_error(times, q[:, j, 0], alone) <= tol
        assert reduction_error(times, q, alone) > tol


def test_reduce_keys_on_1e5_keys_stays_within_tolerance():
    # Its speed is measured in benchmarks/bench_tracks.py (reduce-keys), not asserted here.
    times, q = smooth_track(100_000, seed=64, duration=1000.0)  # 100 fps for 17 minutes
    idx = qb.reduce_keys(times, q, 0.5, degrees=True)
    assert idx[0] == 0 and idx[-1] == len(times) - 1 and len(idx) < len(times)
    assert reduction_error(times, q, idx) <= np.radians(0.5)


def read_bvh(path):
    """Joint rotations of a BVH file as quaternions (frames, joints, 4), with frame times.

    Each joint's rotation channels, in file order, form an intrinsic sequence
    (Zrotation Yrotation Xrotation -> "ZYX"), in degrees.
    """
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == "MOTION")
    channels = [line.split()[2:] for line in lines[:start] if line.strip().startswith("CHANNELS")]
    frame_time = float(lines[start + 2].split(":")[1])
    rows = np.array([line.split() for line in lines[start + 3 :] if line.strip()], dtype=float)
    quats = []
    col = 0
    for names in channels:
        rot = [i for i, name in enumerate(names) if name.endswith("rotation")]
        seq = "".join(names[i][0].upper() for i in rot)
        angles = rows[:, [col + i for i in rot]]
        quats.append(Rotation.from_euler(seq, angles, degrees=True).as_quat(scalar_first=True))
        col += len(names)
    assert col == rows.shape[1]
    return np.arange(len(rows)) * frame_time, np.stack(quats, axis=1)


@pytest.fixture(scope="module")
def cmu():
    """CMU 01_01 joint rotations and the uniform-decimation table (read once)."""
    if not BVH.is_file():
        pytest.skip(f"the shared motion-capture file {BVH} is absent")
    times, q = read_bvh(BVH)
    return times, q, uniform_errors(times, q, max_step=60)  # steps up to 0.5 s at 120 fps


@pytest.mark.parametrize("tol_deg", [0.1, 0.5, 1.0])
def test_reduce_keys_on_cmu_motion_capture(tol_deg, cmu):
    times, q, table = cmu
    assert q.shape == (2752, 31, 4)
    tol = np.radians(tol_deg)
    idx = qb.reduce_keys(times, q, tol_deg, degrees=True)
    assert idx[0] == 0 and idx[-1] == len(times) - 1
    assert reduction_error(times, q, idx) <= tol
    uniform = uniform_decimation(times, q, tol, table=table)
    print(f"\ncmu_01_01 at {tol_deg}°: {len(idx)} keys kept of {len(times)}; "
          f"uniform decimation needs {uniform}")  # fmt: skip
    # At 0.1° nothing can go: at every inner key some joint's jitter puts the key more
    # than 0.1° from the slerp of its two neighbours. No uniform step meets any of the
    # bounds (one joint has single-frame glitches of up to 68°), while the greedy
    # segments drop a quarter of the keys at 0.5° and half at 1°.
    assert len(idx) <= {0.1: 1.0, 0.5: 0.8, 1.0: 0.6}[tol_deg] * uniform


# --------------------------------------------------------------------------- real glTF files


def read_gltf(name):
    """{animation name: (interpolation, path, times, output)}; glTF xyzw rotations -> wxyz."""
    path = next((GLTF / name).glob("*.gltf"))
    doc = json.loads(path.read_text())
    buffers = [(path.parent / b["uri"]).read_bytes() for b in doc["buffers"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}

    def accessor(i):
        acc = doc["accessors"][i]
        view = doc["bufferViews"][acc["bufferView"]]
        assert acc["componentType"] == 5126 and "byteStride" not in view  # tightly packed floats
        n = width[acc["type"]]
        offset = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        data = np.frombuffer(buffers[view["buffer"]], "<f4", acc["count"] * n, offset)
        return data.reshape(acc["count"], n)

    out = {}
    for number, anim in enumerate(doc["animations"]):
        sampler = anim["samplers"][anim["channels"][0]["sampler"]]
        target = anim["channels"][0]["target"]["path"]
        output = accessor(sampler["output"])
        if target == "rotation":
            output = output[:, [3, 0, 1, 2]]
        times = accessor(sampler["input"])[:, 0]
        out[anim.get("name", str(number))] = (sampler["interpolation"], target, times, output)
    return out


def scale_as_quaternion(s):
    """(1, s) per key: step and cubic sampling act on it linearly up to one common factor.

    The w component is 1 at every key with zero tangents, so its Hermite blend is
    h00 + h01 = 1; normalization divides all four by one number, so x/w, y/w,
    z/w are exactly the glTF scale sampler's output.
    """
    return np.concatenate([np.ones((len(s), 1), s.dtype), s], axis=1)


@needs_data
def test_gltf_cubic_scale_matches_nanogl():
    expected = json.loads(NANOGL.read_text())["InterpolationTest"]["cubic_scale"]
    interp, _, times, out = read_gltf("InterpolationTest")[expected["animation_name"]]
    assert interp == "CUBICSPLINE"
    a, v, b = out[0::3], out[1::3], out[2::3]  # in-tangent, value, out-tangent per key
    zero = np.zeros((len(times), 1), np.float32)
    t, want = np.array(expected["t_value"]).T
    got = qb.sample(times, scale_as_quaternion(v), t, interpolation="cubic",
                    in_tangents=np.concatenate([zero, a], 1),
                    out_tangents=np.concatenate([zero, b], 1))  # fmt: skip
    assert got.dtype == np.float32
    scale = got[:, 1:] / got[:, :1]
    # t = 0.033 is before the first key (0.0417): clamped to the first value.
    np.testing.assert_allclose(scale[:, expected["component"]], want, rtol=0, atol=4 * EPS32)


@needs_data
def test_gltf_step_scale_matches_nanogl():
    expected = json.loads(NANOGL.read_text())["InterpolationTest"]["step_scale"]
    interp, _, times, out = read_gltf("InterpolationTest")[expected["animation_name"]]
    assert interp == "STEP"
    for label, t, want in expected["cases"]:
        got = qb.sample(times, scale_as_quaternion(out), t, interpolation="step")
        np.testing.assert_allclose(got[1:] / got[0], want, rtol=0, atol=4 * EPS32, err_msg=label)


@needs_data
@pytest.mark.parametrize("name", ["Step Rotation", "Linear Rotation", "CubicSpline Rotation"])
def test_gltf_interpolation_test_rotations(name):
    interp, path, times, out = read_gltf("InterpolationTest")[name]
    assert path == "rotation"
    t = np.concatenate([np.linspace(-0.5, 2.0, 401), times])
    if interp == "CUBICSPLINE":
        a, v, b = out[0::3], out[1::3], out[2::3]
        got = qb.sample(times, v, t, interpolation="cubic", in_tangents=a, out_tangents=b)
        want = ref_cubic(times, v, a, b, t)
    elif interp == "LINEAR":
        got = qb.sample(times, out, t)
        want = ref_linear(times, out, t)
    else:
        got = qb.sample(times, out, t, interpolation="step")
        want = ref_step(times, out, t)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, want, rtol=0, atol=8 * EPS32)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, rtol=0, atol=4 * EPS32)


@needs_data
def test_gltf_animated_triangle_non_unit_keys_match_nanogl():
    expected = json.loads(NANOGL.read_text())["AnimatedTriangle"]
    (_, _, times, out), = read_gltf("AnimatedTriangle").values()  # fmt: skip
    norms = np.linalg.norm(out, axis=1)
    assert np.abs(norms - 1).max() > 1e-4  # the trap: stored keys of norm 0.99985
    for label, t, want_xyzw in expected["cases"]:
        got = qb.sample(times, out, t)
        want = np.asarray(want_xyzw, np.float64)[[3, 0, 1, 2]]
        np.testing.assert_allclose(got, unit(want), rtol=0, atol=4 * EPS32, err_msg=label)
    t = np.linspace(-1, 2, 301)
    got = qb.sample(times, out, t)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, rtol=0, atol=4 * EPS32)
    np.testing.assert_allclose(got, ref_linear(times, out, t), rtol=0, atol=8 * EPS32)


@needs_data
def test_gltf_animated_cube_keys_180_degrees_apart():
    """Keys 0°, 180°, 360° about y: the dot products are -4.4e-8, the sign rule decides."""
    (_, _, times, out), = read_gltf("AnimatedCube").values()  # fmt: skip
    dots = np.sum(out[1:].astype(np.float64) * out[:-1], axis=1)
    assert np.all(dots < 0) and np.all(np.abs(dots) < 1e-7)
    t = np.linspace(-0.5, 2.5, 601)
    got = qb.sample(times, out, t)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref_linear(times, out, t), rtol=0, atol=8 * EPS32)
    # Each segment is a half turn at constant speed about the y axis, never a flip
    # through some other axis: 90° at the segment midpoints.
    mid = qb.sample(times, out, [0.5, 1.5]).astype(np.float64)
    np.testing.assert_allclose(geodesic(mid, [1, 0, 0, 0]), np.pi / 2, atol=1e-6)
    np.testing.assert_allclose(np.abs(mid[:, 2]), np.sqrt(0.5), atol=1e-6)
    inside = (t > 0.01) & (t < 0.99)
    steps = geodesic(got[inside][1:], got[inside][:-1])
    np.testing.assert_allclose(steps, np.pi * (t[1] - t[0]), rtol=1e-4)
    # scipy's shortest path picks the same arcs here.
    ref = Slerp(times, Rotation.from_quat(out.astype(np.float64), scalar_first=True))
    want = ref(np.clip(t, times[0], times[-1])).as_quat(scalar_first=True)
    assert_same_rotation(got, want, atol=8 * EPS32)


# --------------------------------------------------------------------------- errors


KEYS = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0]])


@pytest.mark.parametrize(
    ("times", "match"),
    [
        ([], "`times` to hold at least one key time"),
        ([[0.0, 1.0, 2.0]], r"`times` to have shape \(K,\), got \(1, 3\)"),
        (0.0, r"`times` to have shape \(K,\), got \(\)"),
        ([0.0, 2.0, 1.0], r"`times` to be strictly increasing, got times\[1\] = 2.0"),
        ([0.0, 1.0, 1.0], r"strictly increasing, got times\[1\] = 1.0 followed by times\[2\]"),
        ([0.0, np.nan, 1.0], "`times` to be finite, got nan at index 1"),
        ([0.0, 1.0, np.inf], "`times` to be finite, got inf at index 2"),
    ],
)
def test_bad_times(times, match):
    values = KEYS[: max(1, len(np.ravel(times)))]
    in_tracks = match.replace("`times`", r"`tracks\[0\]\[0\]`").replace(
        "times\\[", r"tracks\[0\]\[0\]\["
    )
    with pytest.raises(ValueError, match=match):
        qb.sample(times, values, 0.5)
    with pytest.raises(ValueError, match=match):
        qb.reduce_keys(times, values, 0.1)
    with pytest.raises(ValueError, match=match):
        qb.resample(times, values, fps=10)
    with pytest.raises(ValueError, match=in_tracks):
        qb.sample_tracks([(times, values)], 0.5)


def test_bad_values_and_queries():
    with pytest.raises(ValueError, match=r"`values` to have shape \(K, \.\.\., 4\) with K = 3"):
        qb.sample([0, 1, 2], KEYS[:2], 0.5)
    with pytest.raises(ValueError, match=r"`values` to have shape \(K, \.\.\., 4\) with K = 1"):
        qb.sample([0], KEYS[0], 0.5)
    with pytest.raises(ValueError, match=r"`values` to have shape \(\.\.\., 4\), got \(3, 3\)"):
        qb.sample([0, 1, 2], KEYS[:, :3], 0.5)
    two = np.stack([KEYS, KEYS], axis=1)
    two[1, 0] = 0.0
    with pytest.raises(ValueError, match=r"`values` has a zero-norm quaternion at index \(1, 0\)"):
        qb.sample([0, 1, 2], two, 0.5)
    with pytest.raises(TypeError, match="`values` to be an array of real numbers"):
        qb.sample([0, 1, 2], KEYS.astype(bool), 0.5)
    with pytest.raises(TypeError, match="`t` to be an array of real numbers, got dtype bool"):
        qb.sample([0, 1, 2], KEYS, True)
    with pytest.raises(TypeError, match="`t` to be an array of real numbers, got dtype complex"):
        qb.sample([0, 1, 2], KEYS, [0.5 + 1j])
    with pytest.raises(ValueError, match="`t` to be a rectangular array"):
        qb.sample([0, 1, 2], KEYS, [[0.5], [0.5, 1.0]])


def test_bad_interpolation_and_tangents():
    for bad in ("cubic_spline", "LINEARR", "", None, 1):
        with pytest.raises(ValueError, match="`interpolation` to be one of 'step', 'linear'"):
            qb.sample([0, 1, 2], KEYS, 0.5, interpolation=bad)
    with pytest.raises(ValueError, match="interpolation='cubic' needs `in_tangents`"):
        qb.sample([0, 1, 2], KEYS, 0.5, interpolation="cubic")
    with pytest.raises(ValueError, match="interpolation='cubic' needs `out_tangents`"):
        qb.sample([0, 1, 2], KEYS, 0.5, interpolation="cubic", in_tangents=KEYS)
    with pytest.raises(ValueError, match=r"`out_tangents` to have the shape of the values \(3"):
        qb.sample([0, 1, 2], KEYS, 0.5, interpolation="cubic", in_tangents=KEYS,
                  out_tangents=KEYS[:2])  # fmt: skip
    with pytest.raises(ValueError, match="`in_tangents` is only used with interpolation='cubic'"):
        qb.sample([0, 1, 2], KEYS, 0.5, interpolation="squad", in_tangents=KEYS)
    with pytest.raises(ValueError, match="`out_tangents` is only used with"):
        qb.sample([0, 1, 2], KEYS, 0.5, out_tangents=KEYS)
    zero = np.zeros((2, 4))
    with pytest.raises(ValueError, match="the zero quaternion at 2 query time"):
        qb.sample([0, 1], [[1.0, 0, 0, 0], [-1.0, 0, 0, 0]], [0.5, 0.5, 0.25, 1.0],
                  interpolation="cubic", in_tangents=zero, out_tangents=zero)  # fmt: skip


def test_bad_sample_tracks_arguments():
    good = ([0.0, 1.0], KEYS[:2])
    with pytest.raises(TypeError, match="`tracks` to be a sequence of \\(times, values\\) pairs"):
        qb.sample_tracks(5, 0.5)
    with pytest.raises(ValueError, match=r"`tracks\[1\]` to be a \(times, values\) pair"):
        qb.sample_tracks([good, (good[0],)], 0.5)
    with pytest.raises(ValueError, match=r"`tracks\[0\]` to be a \(times, values, in_tangents"):
        qb.sample_tracks([good], 0.5, interpolation="cubic")
    with pytest.raises(ValueError, match=r"`tracks\[1\]\[1\]` to have shape \(K, 4\) with K = 2"):
        qb.sample_tracks([good, (good[0], KEYS[:2, None])], 0.5)
    with pytest.raises(ValueError, match=r"`tracks\[0\]\[3\]` to have the shape of the values"):
        qb.sample_tracks([(*good, KEYS[:2], KEYS)], 0.5, interpolation="cubic")
    with pytest.raises(ValueError, match=r"`tracks\[0\]\[1\]` has a zero-norm quaternion"):
        qb.sample_tracks([(good[0], KEYS[:2] * [[1], [0]])], 0.5)


def test_bad_resample_and_reduce_arguments():
    with pytest.raises(ValueError, match="exactly one of `fps` and `t`"):
        qb.resample([0, 1, 2], KEYS)
    with pytest.raises(ValueError, match="exactly one of `fps` and `t`"):
        qb.resample([0, 1, 2], KEYS, fps=10, t=[0.5])
    for bad in (0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="`fps` to be finite and > 0"):
            qb.resample([0, 1, 2], KEYS, fps=bad)
    with pytest.raises(TypeError, match="`fps` to be a real number, got str"):
        qb.resample([0, 1, 2], KEYS, fps="60")
    with pytest.raises(ValueError, match=r"`t` to be strictly increasing, got t\[0\] = 1.0"):
        qb.resample([0, 1, 2], KEYS, t=[1.0, 0.5])
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match="`tolerance` to be finite and >= 0"):
            qb.reduce_keys([0, 1, 2], KEYS, bad)
    with pytest.raises(TypeError, match="`tolerance` to be a real number, got str"):
        qb.reduce_keys([0, 1, 2], KEYS, "1")
    with pytest.raises(ValueError, match=r"`values` to have shape \(K, \.\.\., 4\) with K = 3"):
        qb.reduce_keys([0, 1, 2], KEYS[:1], 0.1)


def test_bucket_search_agrees_with_binary_search_on_uneven_keys():
    """The bucket index (used when queries outnumber keys / 8) finds the same segments as the
    plain binary search, also for clustered key times where a bucket holds many keys."""
    from quatbatch.kernels import tracks as kt

    rng = np.random.default_rng(5)
    times = np.sort(np.concatenate([rng.uniform(0, 1, 300), rng.uniform(0, 1e-3, 300), [5.0]]))
    times = np.unique(times)
    offsets = np.array([0, len(times)])
    buckets = np.empty(len(times), np.int64)
    kt.bucket_index.serial(times, offsets, buckets)
    t = np.concatenate([rng.uniform(-1, 6, 5000), times, np.nextafter(times, np.inf)])
    for tv in t:
        with_b = kt.locate(times, 0, len(times), tv, -1, buckets)
        without = kt.locate(times, 0, len(times), tv, -1, np.empty(0, np.int64))
        assert with_b == without
        k, u = without
        # independent check: numpy's searchsorted and the glTF clamp
        ref = min(max(np.searchsorted(times, tv, side="right") - 1, 0), len(times) - 1)
        assert k == ref and 0.0 <= u < 1.0


def _adversarial_times(kind):
    rng = np.random.default_rng(11)
    if kind == "even":
        return np.arange(500) / 30.0
    if kind == "random":
        return np.unique(rng.uniform(0, 100, 2000))
    if kind == "clustered":  # most keys in one bucket of the span
        return np.unique(np.concatenate([rng.uniform(0, 1e-3, 400), rng.uniform(1, 50, 100)]))
    if kind == "geometric":  # bucket occupancy from thousands down to zero
        return np.geomspace(1e-6, 1e6, 700)
    if kind == "offset":  # spacing near the resolution of the times
        return 1e9 + np.arange(300) * 1e-3
    if kind == "tiny":  # subnormal spacing
        return np.arange(200) * 1e-310
    return np.array([-1.0, 2.5])  # two keys: one bucket


@pytest.mark.parametrize(
    "kind", ["even", "random", "clustered", "geometric", "offset", "tiny", "two"]
)
def test_bucket_search_is_searchsorted_and_never_misses(kind):
    """The branch-free bucket search (random queries through the bucket index) finds every
    query's segment from its own bucket, against numpy's searchsorted and the glTF clamp."""
    from quatbatch.kernels import tracks as kt

    times = _adversarial_times(kind)
    n = len(times)
    buckets = np.empty(n, np.int64)
    kt.bucket_index.serial(times, np.array([0, n]), buckets)
    scale = kt.bucket_scale(times, 0, n - 1)
    rng = np.random.default_rng(12)
    t = np.concatenate([
        rng.uniform(times[0], times[-1], 3000), times, np.nextafter(times, np.inf),
        np.nextafter(times, -np.inf), [times[0] - 1.0, times[-1] + 1.0, np.inf, -np.inf, np.nan],
    ])  # fmt: skip
    for tv in t:
        k, u = kt.bucket_find(times, 0, n - 1, buckets, buckets[n - 1], scale, tv)
        if np.isnan(tv):
            assert k == -1
            continue
        ref = min(max(np.searchsorted(times, tv, side="right") - 1, 0), n - 1)
        assert k == ref, (tv, k, ref)  # (-2 would be a miss, redone by the binary search)
        inner = times[0] < tv < times[-1]
        want = (tv - times[ref]) / (times[ref + 1] - times[ref]) if inner else 0.0
        assert u == want and 0.0 <= u < 1.0


@pytest.mark.parametrize("tracks", [7, 300])  # a block holds 36 rows of 7 tracks; 1 row of 300
@pytest.mark.parametrize("parallel", [False, True])
def test_linear_on_many_tracks_in_any_query_order_matches_scipy(tracks, parallel, request):
    """Track blocks (more tracks than a block's pairs too), sorted runs, reversed and
    shuffled queries, exact key times, NaN and infinite times, with the bucket index."""
    if parallel:
        request.getfixturevalue("parallel_path")
    times, q = random_track(40, seed=50, tracks=(tracks,))
    rng = np.random.default_rng(51)
    base = queries(times, 300, seed=52)
    t = np.concatenate([np.sort(base), np.sort(base)[::-1], rng.permutation(base),
                        [np.nan, np.inf, -np.inf, np.nan]])  # fmt: skip
    got = qb.sample(times, q, t)
    assert got.shape == (len(t), tracks, 4)
    nan = np.isnan(t)
    assert np.isnan(got[nan]).all() and np.isfinite(got[~nan]).all()
    tc = np.clip(t[~nan], times[0], times[-1])
    for j in range(tracks):
        ref = Slerp(times, Rotation.from_quat(q[:, j], scalar_first=True))
        assert_same_rotation(got[~nan, j], ref(tc).as_quat(scalar_first=True), atol=16 * EPS64)


def test_sample_tracks_across_task_boundaries_matches_scipy(parallel_path):
    """Tasks of 2048 (query, track) rows that start and end inside a track's queries."""
    tracks = ragged_tracks(60, counts=(2, 30, 9, 17, 5, 40, 3))
    t = np.random.default_rng(61).uniform(-2, 45, 1000)
    t[::97] = np.nan
    got = qb.sample_tracks(tracks, t)
    nan = np.isnan(t)
    assert np.isnan(got[nan]).all()
    for i, (ti, qi) in enumerate(tracks):
        ref = Slerp(ti, Rotation.from_quat(qi, scalar_first=True))
        want = ref(np.clip(t[~nan], ti[0], ti[-1])).as_quat(scalar_first=True)
        assert_same_rotation(got[~nan, i], want, atol=16 * EPS64)
