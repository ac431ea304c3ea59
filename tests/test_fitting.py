"""Rotations fitted to data: against scipy per set, a 50-digit reference, published definitions.

The references are independent of the kernels: scipy's ``align_vectors`` and
``Rotation.from_matrix``, NumPy's SVD (Kabsch/Umeyama written out here), the
q-method in mpmath at 50 digits, and the 6D formulas as Zhou et al. and
pytorch3d publish them, in NumPy.
"""

from __future__ import annotations

import warnings

import mpmath
import numpy as np
import pytest
from conftest import EPS32, EPS64, assert_same_rotation, random_quaternions
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import quatbatch as qb


def sets(rng, n, m, noise=1e-2, dtype=np.float64):
    """``n`` noisy, well-conditioned sets of ``m`` points, their true rotations and weights."""
    src = rng.normal(size=(n, m, 3))
    q = random_quaternions(n, int(rng.integers(1 << 30)))
    dst = qb.rotate(q[:, None], src) + noise * rng.normal(size=(n, m, 3))
    w = rng.uniform(0.2, 2.0, (n, m))
    return src.astype(dtype), dst.astype(dtype), w.astype(dtype), q


def q_method_50_digits(src, dst, w):
    """The q-method at 50 digits on the float inputs as given: Davenport's 4x4 eigenvector."""
    with mpmath.workdps(50):
        b = [[mpmath.mpf(0)] * 3 for _ in range(3)]
        for k in range(len(w)):
            for i in range(3):
                for j in range(3):
                    b[i][j] += mpmath.mpf(float(w[k])) * mpmath.mpf(float(dst[k][i])) * (
                        mpmath.mpf(float(src[k][j]))
                    )
        n = mpmath.matrix([
            [b[0][0] + b[1][1] + b[2][2], b[2][1] - b[1][2], b[0][2] - b[2][0], b[1][0] - b[0][1]],
            [b[2][1] - b[1][2], b[0][0] - b[1][1] - b[2][2], b[1][0] + b[0][1], b[0][2] + b[2][0]],
            [b[0][2] - b[2][0], b[1][0] + b[0][1], b[1][1] - b[0][0] - b[2][2], b[2][1] + b[1][2]],
            [b[1][0] - b[0][1], b[0][2] + b[2][0], b[2][1] + b[1][2], b[2][2] - b[0][0] - b[1][1]],
        ])  # fmt: skip
        e, v = mpmath.eigsy(n)
        top = max(range(4), key=lambda j: e[j])
        return np.array([float(v[r, top]) for r in range(4)])


def rotation_error(q, ref):
    """Per row, the largest component error of ``q`` against ``ref`` up to sign."""
    q, ref = np.asarray(q, np.float64), np.asarray(ref, np.float64)
    return np.minimum(np.abs(q - ref).max(-1), np.abs(q + ref).max(-1))


def kabsch(src, dst, w):
    """The batched NumPy formula: einsum for B, SVD, the det fix (as the benchmark's)."""
    b = np.einsum("...k,...ki,...kj->...ij", w, dst, src)
    u, _, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, 2] *= d[..., None]
    return u @ vt


# ------------------------------------------------------------------ fit_rotation: references


def test_fit_rotation_matches_scipy_align_vectors_per_set(rng):
    src, dst, w, _ = sets(rng, 300, 16)
    q, rssd, gap = qb.fit_rotation(src, dst, w, full=True)
    for i in range(len(q)):
        r, scipy_rssd = Rotation.align_vectors(dst[i], src[i], w[i])  # b onto a: (dst, src)
        ref = qb.from_scipy(r)
        # a few ulps: against the 50-digit q-method on these 300 sets scipy's answer was up
        # to 10 eps off (median 0.5), ours up to 1.5
        assert rotation_error(q[i], ref) <= 16 * EPS64 / gap[i], i
        # scipy's rssd is sqrt(Σw(|a|²+|b|²) - 2 tr): cancellation; ours is from the residuals
        assert abs(rssd[i] - scipy_rssd) <= 1e-7 * scipy_rssd, i
    direct = np.sqrt(np.sum(w * np.sum((dst - qb.rotate(q[:, None], src)) ** 2, -1), -1))
    np.testing.assert_allclose(rssd, direct, rtol=8 * EPS64)


def test_fit_rotation_agrees_with_the_50_digit_q_method_on_noisy_sets(rng):
    src, dst, w, _ = sets(rng, 60, 16)
    q, _, gap = qb.fit_rotation(src, dst, w, full=True)
    assert gap.min() > 0.02  # well conditioned (16 normal points: gaps 0.05 to 0.9)
    ref = np.array([q_method_50_digits(src[i], dst[i], w[i]) for i in range(len(q))])
    err = rotation_error(q, ref)
    assert err.max() <= 16 * EPS64, err.max() / EPS64


def test_noise_free_sets_recover_the_rotation_to_8_eps(rng):
    src, _, _, q = sets(rng, 2000, 8)
    got = qb.fit_rotation(src, qb.rotate(q[:, None], src))
    assert rotation_error(got, q).max() <= 8 * EPS64


def graded_sets(rng, gap, n=30, m=16):
    """Points nearly on a line (spread sqrt(gap) across it): relative eigen-gap about ``gap``."""
    src = np.zeros((n, m, 3))
    src[..., 0] = rng.normal(size=(n, m))
    src[..., 1:] = np.sqrt(gap) * rng.normal(size=(n, m, 2))
    q = random_quaternions(n, int(rng.integers(1 << 30)))
    dst = qb.rotate(q[:, None], src) + 1e-3 * np.sqrt(gap) * rng.normal(size=(n, m, 3))
    return src, dst, rng.uniform(0.5, 2.0, (n, m))


@pytest.mark.parametrize("gap", [1e-2, 1e-4, 1e-6, 1e-8])
def test_nearly_degenerate_sets_no_worse_than_scipy(rng, gap):
    src, dst, w = graded_sets(rng, gap)
    q, _, got_gap = qb.fit_rotation(src, dst, w, full=True)
    assert np.all((got_gap > gap / 100) & (got_gap < gap * 100))  # the gap it reports
    ref = np.array([q_method_50_digits(src[i], dst[i], w[i]) for i in range(len(q))])
    ours = rotation_error(q, ref)
    theirs = rotation_error(
        [qb.from_scipy(Rotation.align_vectors(dst[i], src[i], w[i])[0]) for i in range(len(q))],
        ref,
    )
    assert np.all(ours <= EPS64 / got_gap)  # the conditioning bound
    # measured on 40 such sets per gap: ours 2.0/13/83/1506 eps at worst, scipy 7.6/27/83/1909
    assert np.median(ours) <= 1.5 * np.median(theirs) + 4 * EPS64
    assert ours.max() <= 2.0 * theirs.max() + 4 * EPS64


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 40))
def test_property_fit_recovers_the_rotation(seed, m):
    r = np.random.default_rng(seed)
    q = random_quaternions(1, seed)[0]
    src = r.normal(size=(m, 3)) * r.uniform(1e-3, 1e3)
    got, _, gap = qb.fit_rotation(src, qb.rotate(q, src), full=True)
    assert gap > 0  # (random points: never all on one line)
    assert_same_rotation(got, q, 16 * EPS64 / gap)  # the conditioning bound, eps / gap


def test_float32_in_float32_out_within_16_eps(rng):
    src, dst, w, _ = sets(rng, 400, 16, noise=1e-3)
    ref = qb.fit_rotation(src, dst, w)
    got = qb.fit_rotation(src.astype(np.float32), dst.astype(np.float32), w.astype(np.float32))
    assert got.dtype == np.float32
    assert rotation_error(got, ref).max() <= 16 * EPS32
    q, t, s, rssd, gap = qb.fit_rigid(*(a.astype(np.float32) for a in (src, dst, w)), scale=True,
                                      full=True)  # fmt: skip
    assert {a.dtype for a in (q, t, s, rssd, gap)} == {np.dtype(np.float32)}


# ------------------------------------------------------------------ degenerate and bad input


def test_one_pair_is_the_minimal_rotation_like_scipy_and_from_two_vectors(rng):
    u, v = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    q, _, gap = qb.fit_rotation(u[:, None], v[:, None] * 3.0, full=True)
    assert np.all(gap == 0.0)
    assert_same_rotation(q, qb.from_two_vectors(u, v), 8 * EPS64)
    for i in range(5):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy warns that one pair leaves it undefined
            r = Rotation.align_vectors(v[i][None], u[i][None])[0]
        assert_same_rotation(q[i], qb.from_scipy(r), 8 * EPS64)
    # pairs along one line: the same minimal rotation; opposite: from_two_vectors' half turn
    line = qb.fit_rotation([[1.0, 0, 0], [-2, 0, 0]], [[0.0, 1, 0], [0, -3, 0]])
    assert_same_rotation(line, qb.from_two_vectors([1.0, 0, 0], [0.0, 1, 0]), 4 * EPS64)
    np.testing.assert_array_equal(qb.fit_rotation([[1.0, 0, 0]], [[-1.0, 0, 0]]), [0, 0, 0, 1])


def test_unconstrained_sets_give_the_identity_with_gap_zero_and_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q, rssd, gap = qb.fit_rotation(np.eye(3), np.eye(3)[::-1], [0.0, 0, 0], full=True)
        np.testing.assert_array_equal(q, [1, 0, 0, 0])
        assert gap == 0 and rssd == 0
        q, _, gap = qb.fit_rotation(np.zeros((1000, 4, 3)), np.ones((4, 3)), full=True)
        assert np.all(q == [1, 0, 0, 0]) and np.all(gap == 0)
        # coincident points: no direction to fit, whatever the rounding of the centroid
        q, t, s, rssd, gap = qb.fit_rigid(np.full((5, 3), 0.1), np.eye(3)[[0, 1, 2, 0, 1]],
                                          scale=True, full=True)  # fmt: skip
        np.testing.assert_array_equal(q, [1, 0, 0, 0])
        assert s == 1 and gap == 0
        np.testing.assert_allclose(t, np.eye(3)[[0, 1, 2, 0, 1]].mean(0) - 0.1, atol=4 * EPS64)


def test_a_nan_set_gives_a_nan_row_only(rng):
    src, dst, w, _ = sets(rng, 6, 5)
    clean = qb.fit_rigid(src, dst, w, scale=True, full=True)
    for arr, where in ((src, (1, 2, 0)), (dst, (3, 0, 2)), (w, (4, 1))):
        bad = arr.copy()
        bad[where] = np.nan
        args = [bad if a is arr else a for a in (src, dst, w)]
        for got, ref in zip(qb.fit_rigid(*args, scale=True, full=True), clean):
            row = where[0]
            assert np.all(np.isnan(got[row]))
            keep = np.arange(6) != row
            np.testing.assert_array_equal(got[keep], ref[keep])
        q, rssd, gap = qb.fit_rotation(*args, full=True)
        assert np.isnan(q[where[0]]).all() and np.isnan(rssd[where[0]]) and np.isnan(gap[where[0]])
        assert np.isfinite(np.delete(q, where[0], 0)).all()
    assert np.isnan(qb.fit_rotation(np.full((2, 3), np.inf), np.ones((2, 3)))).all()


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: qb.fit_rotation(np.ones((2, 4, 3)), np.ones((2, 4, 3)), [[1, 1, 1, 1],
                                                                         [1, 1, -2, 1]]),
         r"`weights` has a negative or infinite weight \(got -2\.0\) at point 2 of the set at "
         r"index \(1,\)"),
        (lambda: qb.fit_rigid(np.ones((4, 3)), np.ones((4, 3)), [1, np.inf, 1, 1]),
         r"`weights` has a negative or infinite weight \(got inf\) at point 1: "),
        (lambda: qb.fit_rotation(np.ones((2, 4, 3)), np.ones((2, 5, 3))),
         r"Expected `src` and `dst` to hold the same number of points per set, got `src` "
         r"\(2, 4, 3\) and `dst` \(2, 5, 3\)"),
        (lambda: qb.fit_rotation(np.ones((2, 4, 3)), np.ones((3, 4, 3))),
         r"Leading shapes do not broadcast: `src` \(2, 4, 3\), `dst` \(3, 4, 3\)"),
        (lambda: qb.fit_rigid(np.ones((2, 0, 3)), np.ones((2, 0, 3))),
         r"Expected at least one point per set \(M >= 1\), got `src` \(2, 0, 3\)"),
        (lambda: qb.fit_rotation(np.ones((4, 3)), np.ones((4, 3)), np.ones(3)),
         r"Expected `weights` to have shape \(\.\.\., M\) with M = 4"),
        (lambda: qb.fit_rotation(np.ones(3), np.ones(3)),
         r"Expected `src` to have shape \(\.\.\., M, 3\), got \(3,\)"),
        (lambda: qb.fit_rotation(np.ones((4, 2)), np.ones((4, 3))),
         r"Expected `src` to have shape \(\.\.\., 3\)"),
        (lambda: qb.from_two_vectors([[1.0, 0, 0], [0, 0, 0]], [0.0, 1, 0]),
         r"`u` has a zero vector at index \(1,\)"),
        (lambda: qb.from_two_vectors([1.0, 0, 0], [0.0, 0, 0]), r"`v` has a zero vector"),
        (lambda: qb.from_6d([[1.0, 0, 0, 0, 1, 0], [1, 0, 0, 2, 0, 0]]),
         r"`x` has a 6D vector with no rotation at index \(1,\)"),
        (lambda: qb.from_6d([0.0, 0, 0, 0, 1, 0]), r"`x` has a 6D vector with no rotation"),
        (lambda: qb.to_6d([[1.0, 0, 0, 0], [0, 0, 0, 0]]),
         r"`q` has a zero-norm quaternion at index \(1,\)"),
        (lambda: qb.to_6d([1.0, 0, 0, 0], layout="cols"),
         r"Expected `layout` to be 'columns' or 'rows', got 'cols'"),
        (lambda: qb.from_6d(np.ones((2, 5))), r"Expected `x` to have shape \(\.\.\., 6\)"),
        (lambda: qb.nearest_rotation(np.ones((2, 3))),
         r"Expected `m` to have shape \(\.\.\., 3, 3\)"),
    ],
)  # fmt: skip
def test_bad_input_is_a_value_error_naming_argument_and_index(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_sets_of_different_sizes_batched_by_zero_weight_padding(rng):
    sizes = [3, 7, 16, 1, 10]
    m = max(sizes)
    src, dst, w = np.zeros((5, m, 3)), np.zeros((5, m, 3)), np.zeros((5, m))
    alone = []
    for i, k in enumerate(sizes):
        s, d, wi, _ = sets(rng, 1, k)
        src[i, :k], dst[i, :k], w[i, :k] = s[0], d[0], wi[0]
        src[i, k:] = rng.normal(size=(m - k, 3)) * 1e3  # padding points: any values at weight 0
        alone.append(qb.fit_rigid(s[0], d[0], wi[0], scale=True, full=True))
    padded = qb.fit_rigid(src, dst, w, scale=True, full=True)
    for i in range(5):  # zero-weight terms add exact zeros: the same bits
        for got, ref in zip(padded, alone[i]):
            np.testing.assert_array_equal(got[i], ref)
        k = sizes[i]
        for got, ref in zip(qb.fit_rotation(src[i], dst[i], w[i], full=True),
                            qb.fit_rotation(src[i, :k], dst[i, :k], w[i, :k], full=True)):
            np.testing.assert_array_equal(got, ref)


def test_broadcasting_over_leading_axes(rng):
    src = rng.normal(size=(6, 3))  # one set of source points for every target
    q = random_quaternions(20, 3).reshape(4, 5, 4)
    dst = qb.rotate(q[..., None, :], src)
    got = qb.fit_rotation(src, dst, rng.uniform(0.5, 1, 6))
    assert got.shape == (4, 5, 4)
    assert_same_rotation(got, q, 8 * EPS64)
    assert qb.fit_rigid(src, dst[:1])[1].shape == (1, 5, 3)
    assert qb.from_two_vectors(src[:, None], src[0]).shape == (6, 1, 4)


def test_the_parallel_path_gives_the_serial_answer(rng, parallel_path):
    src, dst, w, _ = sets(rng, 64, 5)
    import quatbatch._jit as jit

    got = [qb.fit_rotation(src, dst, w, full=True),
           qb.fit_rigid(src, dst, w, scale=True, full=True)]  # fmt: skip
    jit_threshold, jit.PARALLEL_THRESHOLD = jit.PARALLEL_THRESHOLD, 1 << 40
    try:
        ref = [qb.fit_rotation(src, dst, w, full=True), qb.fit_rigid(src, dst, w, scale=True,
                                                                    full=True)]  # fmt: skip
    finally:
        jit.PARALLEL_THRESHOLD = jit_threshold
    for g, r in zip(got, ref):
        for a, b in zip(g, r):
            np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------ fit_rigid


def umeyama(src, dst, w):
    """Umeyama (1991) in NumPy for one set: R, t, s."""
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    xs, xd = src - cs, dst - cd
    b = (w[:, None] * xd).T @ xs
    u, sv, vt = np.linalg.svd(b)
    d = np.ones(3)
    d[2] = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag(d) @ vt
    s = (sv * d).sum() / (w @ np.sum(xs**2, 1))
    return r, cd - s * r @ cs, s


def test_fit_rigid_matches_umeyama_and_recovers_a_similarity(rng):
    src, dst, w, q = sets(rng, 200, 12, noise=0.05)
    t_true = rng.normal(size=(200, 3)) * 10
    s_true = rng.uniform(0.1, 10, 200)
    dst = s_true[:, None, None] * dst + t_true[:, None]
    q_got, t, s, rssd, gap = qb.fit_rigid(src, dst, w, scale=True, full=True)
    for i in range(200):
        r, ti, si = umeyama(src[i], dst[i], w[i])
        np.testing.assert_allclose(qb.to_matrix(q_got[i]), r, atol=64 * EPS64 / gap[i])
        np.testing.assert_allclose(t[i], ti, atol=1e-12 * (1 + np.abs(ti).max()) / gap[i])
        np.testing.assert_allclose(s[i], si, rtol=1e-13 / gap[i])
    fit = s[:, None, None] * qb.rotate(q_got[:, None], src) + t[:, None]
    np.testing.assert_allclose(rssd, np.sqrt(np.sum(w * np.sum((dst - fit) ** 2, -1), -1)),
                               rtol=1e-12)  # fmt: skip
    # noise free: exact recovery; without scale, s is 1
    clean = s_true[:, None, None] * qb.rotate(q[:, None], src) + t_true[:, None]
    q2, t2, s2 = qb.fit_rigid(src, clean, scale=True)
    assert rotation_error(q2, q).max() <= 16 * EPS64
    np.testing.assert_allclose(s2, s_true, rtol=32 * EPS64)
    np.testing.assert_allclose(t2, t_true, atol=256 * EPS64 * 10)
    q3, _, s3 = qb.fit_rigid(src, qb.rotate(q[:, None], src) + t_true[:, None])
    assert np.all(s3 == 1.0) and rotation_error(q3, q).max() <= 16 * EPS64
    for got, ref in zip(qb.fit_rigid(src, dst, w, scale=1, full=1), (q_got, t, s, rssd, gap)):
        np.testing.assert_array_equal(got, ref)  # truthy flags are the flags


# ------------------------------------------------------------------ nearest_rotation


def test_nearest_rotation_is_the_special_orthogonal_procrustes_solution(rng):
    m = rng.normal(size=(2000, 3, 3))  # half of them with det < 0
    assert (np.linalg.det(m) < 0).sum() > 800
    got = qb.to_matrix(qb.nearest_rotation(m))
    u, sv, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    ref = u @ np.diag([1.0, 1.0, 0.0]) @ vt + d[:, None, None] * (u[:, :, 2:] @ vt[:, 2:, :])
    gap = (sv[:, 1] + d * sv[:, 2]) / (sv[:, 0] + sv[:, 1])
    err = np.abs(got - ref).max(axis=(1, 2))
    assert np.all(err <= 16 * EPS64 / gap)
    np.testing.assert_allclose(np.linalg.det(got), 1.0, atol=8 * EPS64)  # never a reflection
    # a noisy rotation: scipy's from_matrix projects it the same way
    q = random_quaternions(500, 4)
    noisy = qb.to_matrix(q) + 1e-3 * rng.normal(size=(500, 3, 3))
    assert_same_rotation(qb.nearest_rotation(noisy), qb.from_scipy(Rotation.from_matrix(noisy)),
                         64 * EPS64)  # fmt: skip
    np.testing.assert_array_equal(qb.nearest_rotation(np.zeros((3, 3))), [1, 0, 0, 0])
    assert np.isnan(qb.nearest_rotation(np.full((3, 3), np.nan))).all()
    f32 = qb.nearest_rotation(noisy.astype(np.float32))
    assert f32.dtype == np.float32
    assert rotation_error(f32, qb.nearest_rotation(noisy)).max() <= 16 * EPS32


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_property_nearest_rotation_of_a_rotation_matrix_is_itself(seed):
    q = random_quaternions(4, seed)
    for scale in (1.0, 1e-150, 1e150):
        assert_same_rotation(qb.nearest_rotation(scale * qb.to_matrix(q)), q, 4 * EPS64)


# ------------------------------------------------------------------ from_two_vectors


def unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-200, 200))
def test_property_from_two_vectors_takes_u_hat_to_v_hat(seed, exponent):
    r = np.random.default_rng(seed)
    u, v = r.normal(size=(16, 3)) * 10.0 ** (exponent / 2), r.normal(size=(16, 3))
    q = qb.from_two_vectors(u, v)
    np.testing.assert_allclose(qb.rotate(q, unit(u)), unit(v), atol=8 * EPS64)
    # the smallest rotation: its axis is normal to both, its angle the angle between them
    np.testing.assert_allclose(np.sum(q[:, 1:] * u, -1), 0, atol=8 * EPS64 * np.abs(u).max())
    angle = np.arccos(np.clip(np.sum(unit(u) * unit(v), -1), -1, 1))
    np.testing.assert_allclose(2 * np.arctan2(np.linalg.norm(q[:, 1:], axis=-1), q[:, 0]), angle,
                               atol=1e-7)  # fmt: skip


def test_from_two_vectors_parallel_and_antiparallel_pairs(rng):
    u = rng.normal(size=(100, 3))
    np.testing.assert_allclose(qb.from_two_vectors(u, 3 * u), np.tile([1.0, 0, 0, 0], (100, 1)),
                               atol=2 * EPS64)  # fmt: skip
    half = qb.from_two_vectors(u, -u)
    np.testing.assert_allclose(qb.rotate(half, u), -u, atol=16 * EPS64 * np.abs(u).max())
    # the documented axis: u × e for the axis e of u's smallest |component|
    e = np.eye(3)[np.argmin(np.abs(u), axis=1)]
    axis = unit(np.cross(u, e))
    assert_same_rotation(half, np.c_[np.zeros(100), axis], 4 * EPS64)
    np.testing.assert_array_equal(qb.from_two_vectors([1.0, 0, 0], [-2.0, 0, 0]), [0, 0, 0, 1])
    np.testing.assert_array_equal(qb.from_two_vectors([0.0, 0, 1], [0.0, 0, -1]), [0, 0, 1, 0])
    # nearly antiparallel: still a rotation taking û to v̂, to its conditioning
    v = -u + 1e-9 * rng.normal(size=(100, 3))
    np.testing.assert_allclose(qb.rotate(qb.from_two_vectors(u, v), unit(u)), unit(v), atol=1e-6)
    assert np.isnan(qb.from_two_vectors([np.nan, 0, 0], [1.0, 0, 0])).all()
    f32 = qb.from_two_vectors(u.astype(np.float32), (u + 1).astype(np.float32))
    assert f32.dtype == np.float32
    assert rotation_error(f32, qb.from_two_vectors(u, u + 1)).max() <= 8 * EPS32


# ------------------------------------------------------------------ the 6D representation


def zhou_columns_to_matrix(x):
    """Zhou et al.'s published ``compute_rotation_matrix_from_ortho6d``, in NumPy."""
    x_raw, y_raw = x[..., 0:3], x[..., 3:6]
    a = unit(x_raw)
    z = unit(np.cross(a, y_raw))
    y = np.cross(z, a)
    return np.stack([a, y, z], axis=-1)  # columns


def pytorch3d_rows_to_matrix(d6):
    """pytorch3d's published ``rotation_6d_to_matrix``, in NumPy."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = unit(a1)
    b2 = unit(a2 - np.sum(b1 * a2, -1, keepdims=True) * b1)
    b3 = np.cross(b1, b2)
    return np.stack((b1, b2, b3), axis=-2)  # rows


def test_6d_layouts_follow_their_published_definitions(rng, dtype):
    q = random_quaternions(500, 5).astype(dtype)
    m = qb.to_matrix(q)
    cols, rows = qb.to_6d(q), qb.to_6d(q, layout="rows")
    assert cols.dtype == rows.dtype == dtype
    eps = EPS32 if dtype == np.float32 else EPS64
    np.testing.assert_allclose(cols, np.concatenate([m[..., :, 0], m[..., :, 1]], -1), atol=2 * eps)
    np.testing.assert_allclose(rows, m[..., :2, :].reshape(-1, 6), atol=2 * eps)  # pytorch3d
    x = rng.normal(size=(500, 6))  # a network's raw output: not orthonormal
    layouts = (("columns", zhou_columns_to_matrix), ("rows", pytorch3d_rows_to_matrix))
    for layout, reference in layouts:
        got = qb.from_6d(x.astype(dtype), layout=layout)
        assert got.dtype == dtype
        assert_same_rotation(got, qb.from_matrix(reference(x)), 8 * eps)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["columns", "rows"]))
def test_property_from_6d_inverts_to_6d(seed, layout):
    q = random_quaternions(8, seed) * np.random.default_rng(seed).uniform(0.1, 10, (8, 1))
    assert_same_rotation(qb.from_6d(qb.to_6d(q, layout=layout), layout=layout), unit(q), 4 * EPS64)
