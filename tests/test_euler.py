"""quatbatch.euler against scipy's Rotation, mpmath, the lecture's worked examples and closed forms.

Tolerances are in units of eps of the dtype under test, or in ulps of the
largest possible angle (pi rad, 180 deg), written ``ulp(limit)``. ``B`` is
vmath's stated atan2 bound (2 ulp, float64 and float32; kernels/vmath.py,
asserted by test_vmath.py); scipy's libm atan2 is taken as 0.5 ulp.

* from_euler does scipy's products in scipy's order, with vmath's sine and
  cosine (float64: measured 1.5 eps from scipy), so float64 quaternions agree to
  2 eps. float32 computes in float32: each of the three sines and cosines is
  within 1 eps32 (2 ulp below 1), the degree factor is split in two float32
  parts (0.25 eps32 on a half angle), and the two Hamilton products add their
  rounding, which is about the issue's float32 contract: 16 eps32 against scipy's
  float64 result on the same values (measured 2.2).
* to_euler: the first and third angles are ``fl(h1 +- h2)`` of two atan2 results
  in [-pi, pi], as in scipy, then wrapped by an exact subtraction of one turn.
  Per atan2 ours and scipy's differ by ``B + 0.5`` ulp of a result at most pi;
  the sum is rounded on a grid of up to 2 ulp(pi), 1 ulp(pi) each way; degrees
  add one rounding (1 ulp(180) for the two). So float64 first/third angles agree
  to ``(2B + 3)`` ulp(limit), plus 1 in degrees (measured 2.0: an atan2 one ulp
  off scipy's moves a sum near 2 pi by a whole grid step). The middle angle is one
  atan2 of ``(2 |ab| |cd|, |ab|^2 - |cd|^2)`` (a quarter turn of it for
  Tait-Bryan sequences): within B ulp(pi), plus 1.2 for the rounded squared
  norms, of the exact value for the same a, b, c, d; scipy's
  ``2 atan2(hypot, hypot) - pi/2`` is within 1.4 (half-ulp atan2 and hypots,
  doubled, and the rounded pi/2): ``(B + 3)`` ulp(limit),
  plus 1 in degrees (measured 1.12). float32 computes in float32 against scipy's
  float64 (exact at this scale): a, b, c, d rounded once move an atan2 by 0.25
  ulp(pi), the sum and the wrap's tail round once each: ``(2B + 2)`` ulp(limit)
  for the first and third angles (measured 2.2), ``(B + 2.5)`` for the middle one
  (B + 1.2 as above and 0.5 for a, b, c, d; measured 1.13). Against mpmath (the same
  formula in 40 digits on the same float64 input) the float64 angles are within
  ``2(B + 0.25) + 1 + 0.55`` ulp(pi) (the last: scipy's wrap by float64 2 pi,
  which we keep; measured 2.62, scipy's too) and the middle within ``B + 2``
  (measured 0.81, scipy's 1.12), and never worse than twice
  scipy's error on the same rows.
* Round trips ``from_euler(to_euler(q))`` are within 8 eps (measured 2.9 float64,
  2.2 float32), except within 1e-7 of gimbal lock, where scipy's rule sets the
  third angle to 0: the dropped part changes each component by at most the
  distance to the lock (the commutator of the two turns; measured 0.99998 of it).
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager

import numpy as np
import pytest
from conftest import (
    EPS32,
    EPS64,
    EULER_SEQS,
    assert_same_rotation,
    edge_quaternions,
    gimbal_angles,
    random_quaternions,
    sign_align,
)
from reference import hamilton
from scipy.spatial.transform import Rotation

import quatbatch as qb
from quatbatch.kernels import euler as kern

LOCK = 1e-7  # scipy's gimbal-lock threshold on the middle angle
B = 2.0  # vmath's stated atan2 bound in ulp (float64 and float32)


def eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


def ulp_limit(dtype, degrees=False):
    """One ulp of the largest angle magnitude (pi or 180) in ``dtype``."""
    return float(np.spacing(dtype(180.0 if degrees else np.pi)))


def angle_tol(dtype, degrees=False, middle=False):
    """How far to_euler's angles may be from scipy's on the same input (module docstring)."""
    if dtype == np.float64:
        units = (B + 3 if middle else 2 * B + 3) + (1 if degrees else 0)
    else:
        units = B + 2.5 if middle else 2 * B + 2
    return units * ulp_limit(dtype, degrees)


def symmetric(seq):
    return seq[0].lower() == seq[2].lower()


def lock_distance(angles, seq, degrees=False):
    """Distance (radians) of the middle angle from its gimbal-lock limits."""
    mid = np.asarray(angles, float)[..., 1]
    if degrees:
        mid = np.deg2rad(mid)
    if symmetric(seq):
        return np.minimum(np.abs(mid), np.abs(np.pi - mid))
    return np.abs(np.pi / 2 - np.abs(mid))


def angle_diff(a, b, degrees=False):
    """|a - b| for angles, with a difference of a full turn counted as none (pi == -pi)."""
    turn = 360.0 if degrees else 2 * np.pi
    d = np.abs(np.asarray(a, float) - np.asarray(b, float))
    return np.minimum(d, turn - d)


def scipy_as_euler(q, seq, degrees=False):
    """scipy's angles on exactly our input (no renormalization), its lock warning silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rot = Rotation(np.asarray(q, float), normalize=False, scalar_first=True)
        return rot.as_euler(seq, degrees=degrees)


def scipy_from_euler(angles, seq, degrees=False):
    rot = Rotation.from_euler(seq, np.asarray(angles, float), degrees=degrees)
    return rot.as_quat(scalar_first=True)


def unit(q):
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@contextmanager
def no_warnings():
    """Turn any warning (scipy would warn at gimbal lock) into a failure."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


@pytest.fixture(scope="module")
def quats():
    """Thousands of random rotations plus the edge-case sampler."""
    return np.concatenate([random_quaternions(4000, seed=11), edge_quaternions()])


def special_angles(degrees=False):
    """Every triple of 0, +-1e-10, +-pi/2, +-pi, pi - 1e-7, 2 pi, 3 and -7 (radians)."""
    vals = np.array([0.0, 1e-10, -1e-10, np.pi / 2, -np.pi / 2, np.pi, -np.pi, np.pi - 1e-7,
                     2 * np.pi, 3.0, -7.0])  # fmt: skip
    grid = np.stack(np.meshgrid(vals, vals, vals, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.rad2deg(grid) if degrees else grid


def angle_sample(seq, degrees=False, n=3000, seed=5):
    """Random angles over two turns, the special grid, scipy's angles of the edge sampler
    and the gimbal-lock triples."""
    rng = np.random.default_rng(seed)
    edge = scipy_as_euler(edge_quaternions(), seq)
    rad = np.concatenate([rng.uniform(-2 * np.pi, 2 * np.pi, (n, 3)), edge, gimbal_angles(seq)])
    rad = np.rad2deg(rad) if degrees else rad
    return np.concatenate([rad, special_angles(degrees)])


# --- from_euler against scipy -----------------------------------------------------------------


@pytest.mark.parametrize("degrees", [False, True], ids=["rad", "deg"])
@pytest.mark.parametrize("seq", EULER_SEQS)
def test_from_euler_matches_scipy(seq, degrees, dtype):
    angles = angle_sample(seq, degrees).astype(dtype)
    ours = qb.from_euler(angles, seq, degrees=degrees)
    assert ours.dtype == dtype and ours.shape == (angles.shape[0], 4)
    ref = scipy_from_euler(angles, seq, degrees)
    # Same products in the same order: the same sign too, so no sign alignment needed.
    tol = 2 * EPS64 if dtype == np.float64 else 16 * EPS32
    err = np.abs(ours.astype(float) - ref).max()
    assert err <= tol, f"{err / eps(dtype):.2f} eps"
    assert np.abs(np.linalg.norm(ours.astype(float), axis=1) - 1).max() <= 2 * eps(dtype)


# --- to_euler against scipy -------------------------------------------------------------------


@pytest.mark.parametrize("degrees", [False, True], ids=["rad", "deg"])
@pytest.mark.parametrize("seq", EULER_SEQS)
def test_to_euler_matches_scipy(seq, degrees, dtype, quats):
    q = quats.astype(dtype)
    with no_warnings():
        ours = qb.to_euler(q, seq, degrees=degrees)
    assert ours.dtype == dtype and ours.shape == (q.shape[0], 3)
    ref = scipy_as_euler(q, seq, degrees)
    # Angles directly, away from the lock threshold (where a 1-ulp middle angle
    # could go either way): first/third as angles, the middle one plainly.
    away = lock_distance(ref, seq, degrees) > 10 * LOCK
    assert away.mean() > 0.9
    tol = angle_tol(dtype, degrees)
    d13 = angle_diff(ours[away][:, [0, 2]], ref[away][:, [0, 2]], degrees)
    assert d13.max() <= tol, f"{d13.max() / ulp_limit(dtype, degrees):.2f} ulp(limit)"
    d2 = np.abs(ours[away, 1].astype(float) - ref[away, 1])
    tol = angle_tol(dtype, degrees, middle=True)
    assert d2.max() <= tol, f"{d2.max() / ulp_limit(dtype, degrees):.2f} ulp(limit)"
    # Rotations everywhere: our angles give back q through scipy's own from_euler.
    dist = lock_distance(ours, seq, degrees)
    back = scipy_from_euler(ours, seq, degrees)
    err = np.abs(sign_align(back, unit(q)) - unit(q)).max(axis=1)
    allowed = 8 * eps(dtype) + np.where(dist <= LOCK, dist, 0.0)
    assert np.all(err <= allowed), float((err / allowed).max())


def mp_angles(q, seq):
    """Exact Euler angles (scipy's formula and conventions, mpmath) of float64 rows."""
    mp = pytest.importorskip("mpmath").mp
    extrinsic = seq.islower()
    i, j, k = ("xyz".index(c) for c in seq.lower())
    if not extrinsic:
        i, k = k, i
    sym = i == k
    k = 3 - i - j if sym else k
    sign = (i - j) * (j - k) * (k - i) // 2

    def wrap(t):
        return t + 2 * mp.pi if t < -mp.pi else (t - 2 * mp.pi if t > mp.pi else t)

    out = []
    for row in q:
        w, *v = (mp.mpf(float(c)) for c in row)
        if sym:
            a, b, c, d = w, v[i], v[j], v[k] * sign
        else:
            a, b, c, d = w - v[j], v[i] + v[k] * sign, v[j] + w, v[k] * sign - v[i]
        mid = 2 * mp.atan2(mp.sqrt(c * c + d * d), mp.sqrt(a * a + b * b))
        hs, hd = mp.atan2(b, a), mp.atan2(d, c)
        first, last = (hs - hd, hs + hd) if extrinsic else (hs + hd, hs - hd)
        if not sym:
            mid -= mp.pi / 2
            if extrinsic:
                last *= sign
            else:
                first *= sign
        out.append([wrap(first), mid, wrap(last)])
    return out


def mp_angle_errors(got, exact):
    """Per row: first/third (a turn counts as none) and middle errors, in ulp(pi)."""
    mp = pytest.importorskip("mpmath").mp
    turn = 2 * mp.pi
    u = float(np.spacing(np.pi))
    e13, e2 = [], []
    for g, r in zip(got.tolist(), exact):
        d = [abs(mp.mpf(g[t]) - r[t]) for t in (0, 2)]
        e13.append(float(max(min(x, turn - x) for x in d)) / u)
        e2.append(float(abs(mp.mpf(g[1]) - r[1])) / u)
    return np.array(e13), np.array(e2)


def test_to_euler_angles_against_mpmath():
    """The float64 angles themselves against the exact angles of the same input."""
    q = np.concatenate([random_quaternions(300, seed=17), edge_quaternions()])
    bound13 = 2 * (B + 0.25) + 1 + 0.55
    bound2 = B + 2
    mp = pytest.importorskip("mpmath").mp
    for seq in EULER_SEQS:
        with mp.workdps(40):  # local: other test modules set their own precision
            exact = mp_angles(q, seq)
            o13, o2 = mp_angle_errors(qb.to_euler(q, seq), exact)
            s13, s2 = mp_angle_errors(scipy_as_euler(q, seq), exact)
        # away from the lock, where the exact and the computed middle angle could
        # fall on different sides of scipy's 1e-7
        keep = lock_distance(np.array([[float(t) for t in r] for r in exact]), seq) > 1e-6
        assert keep.mean() > 0.8  # the edge sampler has many rows at the lock
        o13, o2 = o13[keep].max(), o2[keep].max()
        s13, s2 = s13[keep].max(), s2[keep].max()
        assert o13 <= bound13 and o2 <= bound2, (seq, o13, o2)
        assert o13 <= max(2 * s13, 1.0) and o2 <= max(2 * s2, 1.0), (seq, o13, s13, o2, s2)


@pytest.mark.parametrize("seq", ["zyz", "XYX", "ZYX", "yzx"])
def test_float32_lock_decision_like_scipy(seq):
    """Near the 1e-7 band, float32 rows lock exactly where scipy locks them (float64)."""
    rng = np.random.default_rng(4)
    n = 4000
    delta = rng.uniform(0, 3 * LOCK, n)
    limits = (0.0, np.pi) if symmetric(seq) else (np.pi / 2, -np.pi / 2)
    mid = np.where(rng.random(n) < 0.5, limits[0], limits[1])
    mid = mid + np.where(mid > 0, -delta, delta)
    angles = np.column_stack([rng.uniform(-3, 3, n), mid, rng.uniform(-3, 3, n)])
    q = scipy_from_euler(angles, seq).astype(np.float32)
    ref = scipy_as_euler(q, seq)
    dist = lock_distance(ref, seq)
    clear = np.abs(dist - LOCK) > 1e-12  # not within rounding of the threshold itself
    locked = dist <= LOCK
    assert 0.2 < locked.mean() < 0.5
    ours = qb.to_euler(q, seq)
    np.testing.assert_array_equal((ours[:, 2] == 0)[clear], locked[clear])


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_to_euler_ranges(seq, quats):
    a = qb.to_euler(quats, seq)
    assert np.all(np.abs(a[:, [0, 2]]) <= np.pi)
    if symmetric(seq):
        assert np.all((a[:, 1] >= 0) & (a[:, 1] <= np.pi))
    else:
        assert np.all(np.abs(a[:, 1]) <= np.pi / 2)


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_round_trip_both_ways(seq, quats, dtype):
    q = quats.astype(dtype)
    back = qb.from_euler(qb.to_euler(q, seq), seq)
    dist = lock_distance(qb.to_euler(quats, seq), seq)
    err = np.abs(sign_align(back.astype(float), q.astype(float)) - q.astype(float)).max(axis=1)
    allowed = 8 * eps(dtype) + np.where(dist <= LOCK, dist, 0.0)
    assert np.all(err <= allowed)


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_near_lock_round_trip_is_within_the_distance(seq):
    rng = np.random.default_rng(3)
    delta = rng.uniform(1e-10, 0.99 * LOCK, 2000)
    limits = (0.0, np.pi) if symmetric(seq) else (np.pi / 2, -np.pi / 2)
    mid = np.where(rng.random(2000) < 0.5, limits[0], limits[1])
    mid = mid + np.where(mid > 0, -delta, delta)
    angles = np.column_stack([rng.uniform(-3, 3, 2000), mid, rng.uniform(-3, 3, 2000)])
    q = scipy_from_euler(angles, seq)
    ours = qb.to_euler(q, seq)
    assert np.all(ours[:, 2] == 0)  # every row is locked
    err = np.abs(sign_align(qb.from_euler(ours, seq), q) - q).max(axis=1)
    assert np.all(err <= delta + 8 * EPS64)


# --- gimbal lock ------------------------------------------------------------------------------


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_gimbal_lock_like_scipy_without_warning(seq, dtype):
    q = scipy_from_euler(gimbal_angles(seq), seq).astype(dtype)
    with no_warnings():
        ours = qb.to_euler(q, seq)
        back = qb.from_euler(ours, seq)
    ref = scipy_as_euler(q, seq)
    if dtype == np.float64:  # float32 rounding can move a row off the exact lock
        assert np.all(lock_distance(ref, seq) <= LOCK)
    locked = lock_distance(ref, seq) <= LOCK
    assert np.all(ours[locked, 2] == 0) and np.all(ref[locked, 2] == 0)
    tol = ulp_limit(dtype)
    assert angle_diff(ours[:, [0, 2]], ref[:, [0, 2]]).max() <= tol
    assert np.abs(ours[:, 1] - ref[:, 1]).max() <= tol
    assert_same_rotation(back, q, 4 * eps(dtype))


def test_gimbal_middle_pi_stays_pi_and_edge_rows_do_not_warn(quats):
    # scipy's Rotation keeps a middle angle of exactly pi (its array-API backend
    # would wrap it to -pi); the range [0, pi] says the same.
    half_turn_y = [0.0, 0.0, 1.0, 0.0]
    for seq in ("zyz", "ZYZ", "xyx", "XYX"):
        assert qb.to_euler(half_turn_y, seq)[1] == np.pi == scipy_as_euler(half_turn_y, seq)[1]
    with no_warnings():
        for seq in EULER_SEQS:
            qb.to_euler(quats, seq)


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_basis_quaternions_exactly_like_scipy(seq):
    # Angles of exactly 0, +-pi/2 and +-pi: the wrap must pick scipy's end of
    # [-pi, pi] (a turn's difference is otherwise invisible to the tests above).
    basis = np.concatenate([np.eye(4), -np.eye(4)])
    np.testing.assert_array_equal(qb.to_euler(basis, seq), scipy_as_euler(basis, seq))


# --- the lecture ------------------------------------------------------------------------------


@pytest.mark.parametrize("seq", ["XYZ", "xyz"])
def test_lecture_zero_ninety_zero(seq):
    h = np.sqrt(0.5)  # cos(45 deg) = sin(45 deg), closed form
    for angles, degrees in (([0, 90, 0], True), ([0, np.pi / 2, 0], False)):
        q = qb.from_euler(angles, seq, degrees=degrees)
        np.testing.assert_allclose(q, [h, 0, h, 0], rtol=0, atol=EPS64)
        np.testing.assert_allclose(q, [0.7071, 0, 0.7071, 0], rtol=0, atol=1e-4)


def test_lecture_ninety_zero_ninety_is_XYZ_in_the_formula_and_xyz_in_the_table():
    intrinsic = qb.from_euler([90, 0, 90], "XYZ", degrees=True)
    extrinsic = qb.from_euler([90, 0, 90], "xyz", degrees=True)
    np.testing.assert_allclose(intrinsic, [0.5, 0.5, -0.5, 0.5], rtol=0, atol=2 * EPS64)
    np.testing.assert_allclose(extrinsic, [0.5, 0.5, 0.5, 0.5], rtol=0, atol=2 * EPS64)


def test_lecture_formula_qx_qy_qz_by_hand(rng):
    a, b, c = rng.uniform(-2 * np.pi, 2 * np.pi, (3, 2000))
    zero = np.zeros_like(a)
    qx = np.stack([np.cos(a / 2), np.sin(a / 2), zero, zero], axis=-1)
    qy = np.stack([np.cos(b / 2), zero, np.sin(b / 2), zero], axis=-1)
    qz = np.stack([np.cos(c / 2), zero, zero, np.sin(c / 2)], axis=-1)
    angles = np.stack([a, b, c], axis=-1)
    np.testing.assert_allclose(
        qb.from_euler(angles, "XYZ"), hamilton(hamilton(qx, qy), qz), rtol=0, atol=4 * EPS64
    )
    np.testing.assert_allclose(
        qb.from_euler(angles, "xyz"), hamilton(hamilton(qz, qy), qx), rtol=0, atol=4 * EPS64
    )


# --- shapes, dtypes, layouts ------------------------------------------------------------------


@pytest.mark.parametrize("lead", [(), (7,), (3, 5)])
def test_shapes(lead, dtype, rng):
    angles = rng.uniform(-np.pi, np.pi, (*lead, 3)).astype(dtype)
    q = qb.from_euler(angles, "ZYX")
    assert q.shape == (*lead, 4) and q.dtype == dtype
    np.testing.assert_array_equal(q.reshape(-1, 4), qb.from_euler(angles.reshape(-1, 3), "ZYX"))
    back = qb.to_euler(q, "ZYX")
    assert back.shape == (*lead, 3) and back.dtype == dtype
    np.testing.assert_array_equal(back.reshape(-1, 3), qb.to_euler(q.reshape(-1, 4), "ZYX"))


def test_other_real_input_becomes_float64():
    assert qb.from_euler([0, 1, 2], "xyz").dtype == np.float64
    assert (
        qb.from_euler(np.array([0, 90, 0], dtype=np.int32), "xyz", degrees=True).dtype == np.float64
    )
    assert qb.from_euler(np.zeros(3, np.float16), "xyz").dtype == np.float64
    np.testing.assert_array_equal(qb.to_euler([1, 0, 0, 0], "zyz"), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(qb.to_euler([2, 0, 0, 0], np.str_("zyz")), 0.0)


def test_strided_fortran_read_only_inputs_unchanged(rng):
    base = rng.uniform(-np.pi, np.pi, (40, 6))
    strided = base[::2, ::2]  # (20, 3), non-contiguous
    fortran = np.asfortranarray(base[:20, :3])
    ro = base[:20, 3:].copy()
    ro.flags.writeable = False
    for angles in (strided, fortran, ro):
        before = angles.copy()
        q = qb.from_euler(angles, "zxz")
        np.testing.assert_array_equal(q, qb.from_euler(np.ascontiguousarray(angles), "zxz"))
        np.testing.assert_array_equal(angles, before)
        for qin in (np.asfortranarray(q), np.repeat(q, 2, axis=0)[::2], q.copy()):
            qin.flags.writeable = False
            qbefore = qin.copy()
            np.testing.assert_array_equal(
                qb.to_euler(qin, "zxz"), qb.to_euler(np.ascontiguousarray(qin), "zxz")
            )
            np.testing.assert_array_equal(qin, qbefore)


@pytest.mark.parametrize("lead", [(0,), (2, 0)])
def test_empty(lead, dtype):
    q = qb.from_euler(np.empty((*lead, 3), dtype), "xyz")
    assert q.shape == (*lead, 4) and q.dtype == dtype
    a = qb.to_euler(np.empty((*lead, 4), dtype), "XYX", degrees=True)
    assert a.shape == (*lead, 3) and a.dtype == dtype


# --- non-unit input, NaN ----------------------------------------------------------------------


def test_to_euler_is_scale_invariant(quats):
    for seq in ("zyx", "XZX"):
        ref = qb.to_euler(quats, seq)
        # Power-of-two scales are exact, so the angles are bit for bit the same, from
        # 2**-500 (|q|^2 does not underflow) to 2**1023.
        for s in (2.0**-500, 2.0**-3, 8.0, 2.0**1000, 2.0**1023):
            np.testing.assert_array_equal(qb.to_euler(s * quats, seq), ref)
        # Norm 2**1024 (the random rows have every component below 1, so they are
        # finite): sums like w - y overflow without the kernel's exact rescale.
        rand = quats[:4000]
        assert np.abs(rand).max() < 1
        huge = (rand * 2.0**512) * 2.0**512
        np.testing.assert_array_equal(qb.to_euler(huge, seq), ref[:4000])
        # Any other scale: rounding moves q by half an ulp, which moves the angles
        # by at most ~2/distance-to-lock eps (measured < 100 eps at distance > 1e-3).
        for s in (-1.0, 3.7, 1e-150, 1e150, -0.01):
            got = qb.to_euler(s * quats, seq)
            assert_same_rotation(scipy_from_euler(got, seq), unit(quats), 8 * EPS64 + LOCK)
            away = lock_distance(ref, seq) > 1e-3
            assert angle_diff(got[away], ref[away]).max() <= 2000 * EPS64


def test_non_unit_input_against_scipy(quats, dtype):
    rng = np.random.default_rng(8)
    q = (quats * rng.uniform(0.01, 100.0, (len(quats), 1))).astype(dtype)
    ours = qb.to_euler(q, "YXZ")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's gimbal-lock warning
        ref = Rotation.from_quat(q.astype(float), scalar_first=True).as_euler("YXZ")
    assert_same_rotation(scipy_from_euler(ours, "YXZ"), scipy_from_euler(ref, "YXZ"),
                         8 * eps(dtype) + LOCK)  # fmt: skip


def test_nan_propagates():
    angles = np.array([[0.1, 0.2, 0.3], [np.nan, 0.2, 0.3], [0.1, 0.2, np.nan]])
    q = qb.from_euler(angles, "xyz")
    assert np.all(np.isfinite(q[0])) and np.all(np.isnan(q[1:]))
    base = scipy_from_euler([0.1, 0.2, 0.3], "xyz")
    rows = np.tile(base, (5, 1))
    for m in range(4):
        rows[m + 1, m] = np.nan
    for seq in EULER_SEQS:
        a = qb.to_euler(rows, seq)
        assert np.all(np.isfinite(a[0])) and np.all(np.isnan(a[1:])), seq


# --- parallel twins ---------------------------------------------------------------------------


@pytest.mark.parametrize("seq", ["xyz", "ZXZ", "yzx", "XZY"])
def test_parallel_path_agrees(parallel_path, seq, quats):
    angles = qb.to_euler(quats, seq, degrees=True)
    serial = np.empty_like(angles)
    i, j, k = ("xyz".index(c) for c in seq.lower()[:: -1 if seq.isupper() else 1])
    k = 3 - i - j if i == k else k
    kern.to_euler.serial(quats, i, j, k, (i - j) * (j - k) * (k - i) // 2, symmetric(seq),
                         seq.islower(), 180 / np.pi, serial)  # fmt: skip
    np.testing.assert_array_equal(angles, serial)
    away = lock_distance(angles, seq, True) > 10 * LOCK
    ref = scipy_as_euler(quats, seq, True)
    assert angle_diff(angles[away], ref[away], True).max() <= angle_tol(np.float64, True)
    q = qb.from_euler(angles, seq, degrees=True)
    np.testing.assert_allclose(q, scipy_from_euler(angles, seq, True), rtol=0, atol=2 * EPS64)
    bad = quats.copy()
    bad[123] = 0.0
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(123,\)"):
        qb.to_euler(bad, seq)


# --- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize("func, arg", [(qb.from_euler, [0.0, 0.0, 0.0]),
                                       (qb.to_euler, [1.0, 0.0, 0.0, 0.0])])  # fmt: skip
def test_sequence_errors(func, arg):
    with pytest.raises(ValueError, match=r"Expected `seq` to have 3 axes .* got 'xy' with 2"):
        func(arg, "xy")
    with pytest.raises(ValueError, match=r"`seq` to have 3 axes .* got 'xyzx' with 4"):
        func(arg, "xyzx")
    with pytest.raises(ValueError, match=r"`seq` to have 3 axes .* got '' with 0"):
        func(arg, "")
    with pytest.raises(ValueError, match=r"`seq` to use only the axes x, y, z .* got 'xyq'"):
        func(arg, "xyq")
    with pytest.raises(ValueError, match=r"`seq` to use only the axes .* got 'x y'"):
        func(arg, "x y")
    with pytest.raises(ValueError, match=r"`seq` to be all lower case .* or all upper .* 'xXy'"):
        func(arg, "xXy")
    with pytest.raises(ValueError, match=r"consecutive axes of `seq` to differ, got 'xxy'"):
        func(arg, "xxy")
    with pytest.raises(ValueError, match=r"consecutive axes of `seq` to differ, got 'ZYY'"):
        func(arg, "ZYY")
    for bad, name in ((None, "NoneType"), (3, "int"), (["x", "y", "z"], "list"), (b"xyz", "bytes")):
        with pytest.raises(TypeError, match=rf"Expected `seq` to be a str .*, got {name}\.$"):
            func(arg, bad)


def test_swapped_arguments_hint():
    with pytest.raises(TypeError, match=r"got list \(the arguments are `angles, seq`"):
        qb.from_euler("xyz", [0.1, 0.2, 0.3])


def test_shape_and_dtype_errors():
    with pytest.raises(
        ValueError, match=r"Expected `angles` to have shape \(\.\.\., 3\), got \(2,\)"
    ):
        qb.from_euler([1.0, 2.0], "xyz")
    with pytest.raises(
        ValueError, match=r"Expected `angles` to have shape \(\.\.\., 3\), got \(4, 4\)"
    ):
        qb.from_euler(np.zeros((4, 4)), "xyz")
    with pytest.raises(ValueError, match=r"Expected `q` to have shape \(\.\.\., 4\), got \(5, 3\)"):
        qb.to_euler(np.ones((5, 3)), "xyz")
    with pytest.raises(
        TypeError, match=r"Expected `angles` to be an array of real numbers, got dtype complex128"
    ):
        qb.from_euler(np.zeros(3, complex), "xyz")
    with pytest.raises(
        TypeError, match=r"Expected `q` to be an array of real numbers, got dtype bool"
    ):
        qb.to_euler(np.ones(4, bool), "xyz")


def test_zero_quaternion_errors():
    with pytest.raises(ValueError, match=r"^`q` has a zero-norm quaternion: Euler angles need a"):
        qb.to_euler([0.0, 0.0, 0.0, 0.0], "zyz")
    q = np.tile(np.array([1.0, 0, 0, 0], np.float32), (2, 3, 1))
    q[1, 2] = 0.0
    q[1, 1] = -0.0
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(1, 1\)"):
        qb.to_euler(q, "XYZ")
    # The library's zero test is |q|^2 == 0 in the input dtype, underflow included;
    # above it the angles are exact (power-of-two scales, the method is scale invariant).
    for dt, tiny, fine in ((np.float64, 2.0**-540, 2.0**-500), (np.float32, 2.0**-76, 2.0**-60)):
        q = np.array([[0.6, 0.0, 0.8, 0.0], [0.6, 0.0, 0.8, 0.0]], dt)
        q[1] *= dt(tiny)
        with pytest.raises(ValueError, match=r"zero-norm quaternion at index \(1,\)"):
            qb.to_euler(q, "XYZ")
        q = np.array([0.6, 0.0, 0.8, 0.0], dt)
        np.testing.assert_array_equal(qb.to_euler(q * dt(fine), "XYZ"), qb.to_euler(q, "XYZ"))
