"""quatbatch.algebra against scipy's Rotation and plain-NumPy closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EPS32, EPS64, assert_same_rotation, edge_quaternions, random_quaternions
from reference import conj, hamilton, rotate_by_product
from scipy.spatial.transform import Rotation

import quatbatch as qb


def tol(dtype, k):
    return k * (EPS32 if dtype == np.float32 else EPS64)


@pytest.fixture(scope="module")
def quats():
    """Thousands of random rotations plus the edge-case sampler."""
    return np.concatenate([random_quaternions(3000, seed=1), edge_quaternions()])


# --- multiply ---------------------------------------------------------------------------------


def test_multiply_matches_scipy_composition(quats, dtype):
    p = quats
    q = np.roll(quats, 7, axis=0)
    ours = qb.multiply(p.astype(dtype), q.astype(dtype))
    assert ours.dtype == dtype
    ref = (
        Rotation.from_quat(p, scalar_first=True) * Rotation.from_quat(q, scalar_first=True)
    ).as_quat(scalar_first=True)
    assert_same_rotation(ours, ref, tol(dtype, 8))


def test_multiply_is_the_lectures_formula_on_non_unit_input(rng):
    p = rng.normal(size=(500, 4)) * 3
    q = rng.normal(size=(500, 4))
    np.testing.assert_allclose(qb.multiply(p, q), hamilton(p, q), rtol=0, atol=64 * EPS64)


def test_multiply_basis_table():
    one, i, j, k = np.eye(4)
    # Hamilton's rules: i^2 = j^2 = k^2 = ijk = -1, ij = k, jk = i, ki = j
    for a, b, c in ((i, j, k), (j, k, i), (k, i, j)):
        np.testing.assert_array_equal(qb.multiply(a, b), c)
        np.testing.assert_array_equal(qb.multiply(b, a), -c)
    for a in (i, j, k):
        np.testing.assert_array_equal(qb.multiply(a, a), -one)
    np.testing.assert_array_equal(qb.multiply(qb.multiply(i, j), k), -one)


def test_multiply_is_not_commutative_and_applies_right_first():
    qx = Rotation.from_euler("x", 90, degrees=True).as_quat(scalar_first=True)
    qz = Rotation.from_euler("z", 90, degrees=True).as_quat(scalar_first=True)
    v = np.array([0.0, 1.0, 0.0])
    # rotate(p q, v) == rotate(p, rotate(q, v)): q first, then p.
    np.testing.assert_allclose(
        qb.rotate(qb.multiply(qx, qz), v), qb.rotate(qx, qb.rotate(qz, v)), atol=4 * EPS64
    )
    assert not np.allclose(qb.multiply(qx, qz), qb.multiply(qz, qx))


@pytest.mark.parametrize(
    ("pshape", "qshape", "out"),
    [
        ((4,), (4,), (4,)),
        ((4,), (6, 4), (6, 4)),
        ((6, 4), (4,), (6, 4)),
        ((6, 1, 4), (1, 5, 4), (6, 5, 4)),
        ((2, 3, 4), (3, 4), (2, 3, 4)),
        ((1, 4), (7, 4), (7, 4)),
        ((0, 4), (4,), (0, 4)),
        ((0, 4), (1, 4), (0, 4)),
    ],
)
def test_multiply_broadcasts_like_numpy(rng, pshape, qshape, out):
    p = rng.normal(size=pshape)
    q = rng.normal(size=qshape)
    got = qb.multiply(p, q)
    assert got.shape == out
    np.testing.assert_allclose(got, hamilton(p, q), atol=32 * EPS64)


def test_multiply_shapes_that_do_not_broadcast():
    with pytest.raises(ValueError, match=r"do not broadcast: `p` \(3, 4\), `q` \(2, 4\)"):
        qb.multiply(np.ones((3, 4)), np.ones((2, 4)))


def test_multiply_mixed_dtypes_promote_to_float64():
    p = np.ones((2, 4), np.float32)
    assert qb.multiply(p, p).dtype == np.float32
    assert qb.multiply(p, p.astype(np.float64)).dtype == np.float64
    assert qb.multiply(p, np.ones((2, 4), np.int32)).dtype == np.float64


# --- rotate -----------------------------------------------------------------------------------


def test_rotate_matches_scipy_apply(quats, dtype, rng):
    v = rng.normal(size=(len(quats), 3))
    ours = qb.rotate(quats.astype(dtype), v.astype(dtype))
    assert ours.dtype == dtype
    ref = Rotation.from_quat(quats, scalar_first=True).apply(v)
    scale = np.linalg.norm(v, axis=-1, keepdims=True)
    assert np.max(np.abs(ours - ref) / scale) <= tol(dtype, 8)


def test_rotate_one_rotation_many_vectors_and_many_rotations_one_vector(quats, rng):
    v = rng.normal(size=(50, 3))
    q = quats[3]
    ref = Rotation.from_quat(q, scalar_first=True).apply(v)
    np.testing.assert_allclose(qb.rotate(q, v), ref, atol=16 * EPS64)
    ref = Rotation.from_quat(quats, scalar_first=True).apply(v[0])
    np.testing.assert_allclose(qb.rotate(quats, v[0]), ref, atol=16 * EPS64)
    # (N, 1, 4) with (1, M, 3): every rotation with every vector
    grid = qb.rotate(quats[:20, None], v[None])
    assert grid.shape == (20, 50, 3)
    np.testing.assert_allclose(grid, rotate_by_product(quats[:20, None], v[None]), atol=32 * EPS64)


def test_rotate_non_unit_quaternion_is_the_same_rotation(quats, rng):
    v = rng.normal(size=(len(quats), 3))
    scaled = quats * rng.uniform(0.1, 10.0, size=(len(quats), 1))
    np.testing.assert_allclose(qb.rotate(scaled, v), rotate_by_product(scaled, v), atol=64 * EPS64)
    np.testing.assert_allclose(qb.rotate(scaled, v), qb.rotate(quats, v), atol=64 * EPS64)


def test_rotate_preserves_length_and_the_lecture_axis_columns(quats):
    v = np.eye(3)
    cols = qb.rotate(quats[:, None], v[None])  # (N, 3 axes, 3)
    ref = Rotation.from_quat(quats, scalar_first=True).as_matrix()
    np.testing.assert_allclose(np.swapaxes(cols, 1, 2), ref, atol=8 * EPS64)
    np.testing.assert_allclose(np.linalg.norm(cols, axis=-1), 1.0, atol=8 * EPS64)


def test_rotate_errors():
    with pytest.raises(ValueError, match=r"Expected `v` to have shape \(\.\.\., 3\), got \(2, 4\)"):
        qb.rotate([1, 0, 0, 0], np.ones((2, 4)))
    with pytest.raises(ValueError, match=r"Expected `q` to have shape \(\.\.\., 4\), got \(3,\)"):
        qb.rotate([1, 0, 0], [1, 0, 0])
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(1,\)"):
        qb.rotate([[1, 0, 0, 0], [0, 0, 0, 0]], [1, 0, 0])
    with pytest.raises(ValueError, match=r"do not broadcast: `q` \(2, 4\), `v` \(3, 3\)"):
        qb.rotate(np.ones((2, 4)), np.ones((3, 3)))


# --- norm, normalize, conjugate, inverse, canonicalize -----------------------------------------


def test_norm_and_normalize(rng, dtype):
    q = (rng.normal(size=(300, 4)) * rng.uniform(1e-3, 1e3, size=(300, 1))).astype(dtype)
    n = qb.norm(q)
    assert n.dtype == dtype and n.shape == (300,)
    np.testing.assert_allclose(n, np.linalg.norm(q.astype(float), axis=-1), rtol=tol(dtype, 4))
    u = qb.normalize(q)
    assert u.dtype == dtype
    np.testing.assert_allclose(
        u, q / np.linalg.norm(q.astype(float), axis=-1, keepdims=True), rtol=0, atol=tol(dtype, 4)
    )
    np.testing.assert_allclose(np.linalg.norm(u.astype(float), axis=-1), 1.0, atol=tol(dtype, 4))


def test_normalize_zero_norm_names_the_index():
    q = np.ones((2, 3, 4))
    q[1, 2] = 0.0
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(1, 2\)"):
        qb.normalize(q)
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion: normalizing"):
        qb.normalize([0.0, 0.0, 0.0, 0.0])


def test_nan_propagates_and_does_not_raise():
    q = np.array([[np.nan, 0, 0, 0], [1, 0, 0, 0]])
    out = qb.normalize(q)
    assert np.isnan(out[0]).all() and np.array_equal(out[1], [1, 0, 0, 0])
    assert np.isnan(qb.multiply(q, q)[0]).all()
    assert np.isnan(qb.rotate(q, [1.0, 0.0, 0.0])[0]).all()
    assert np.isnan(qb.inverse(q)[0, 0])


def test_conjugate_and_inverse_against_scipy(quats, dtype, rng):
    q = quats.astype(dtype)
    np.testing.assert_array_equal(qb.conjugate(q), conj(q).astype(dtype))
    ref = Rotation.from_quat(quats, scalar_first=True).inv().as_quat(scalar_first=True)
    assert_same_rotation(qb.inverse(q), ref, tol(dtype, 4))
    s = rng.normal(size=(200, 4)) * 5
    prod = qb.multiply(s, qb.inverse(s))
    np.testing.assert_allclose(prod, np.tile([1.0, 0, 0, 0], (200, 1)), atol=16 * EPS64)
    with pytest.raises(
        ValueError, match=r"`q` has a zero-norm quaternion at index \(0,\): the inverse"
    ):
        qb.inverse([[0, 0, 0, 0]])


def test_canonicalize_matches_scipy_canonical(quats, dtype):
    q = quats.astype(dtype)
    ours = qb.canonicalize(q)
    ref = Rotation.from_quat(quats, scalar_first=True).as_quat(canonical=True, scalar_first=True)
    np.testing.assert_allclose(ours, ref, atol=tol(dtype, 2))
    # ties on w = 0 resolved by the first non-zero of x, y, z
    ties = np.array(
        [[0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, -1], [0, 0, -0.6, 0.8], [-0.0, 0, 0, 1]]
    )
    expect = np.array(
        [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0.6, -0.8], [-0.0, 0, 0, 1]]
    )
    np.testing.assert_array_equal(qb.canonicalize(ties), expect)
    flipped = qb.canonicalize(ties)[:4]
    assert not (np.signbit(flipped) & (flipped == 0)).any()  # no -0.0 made by the flip


# --- identity, random ---------------------------------------------------------------------------


def test_identity_shapes_and_dtype():
    assert qb.identity().shape == (4,)
    assert qb.identity(3).shape == (3, 4)
    e = qb.identity((2, 5), dtype=np.float32)
    assert e.shape == (2, 5, 4) and e.dtype == np.float32
    np.testing.assert_array_equal(e[..., 0], 1.0)
    np.testing.assert_array_equal(e[..., 1:], 0.0)
    with pytest.raises(TypeError, match=r"Expected `dtype` to be float32 or float64, got int64"):
        qb.identity(2, dtype=np.int64)


def test_random_is_uniform_on_so3():
    q = qb.random(200_000, rng=7)
    assert q.shape == (200_000, 4) and q.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=4 * EPS64)
    # Haar measure: E[q_i^2] = 1/4 and E[q_i] = 0 (sd of a sample mean ~ 0.5/sqrt(n) ~ 1.1e-3)
    np.testing.assert_allclose(np.mean(q * q, axis=0), 0.25, atol=5e-3)
    np.testing.assert_allclose(np.mean(q, axis=0), 0.0, atol=6e-3)
    # rotation angle density (1 - cos t) / pi on [0, pi]: mean pi/2 + 2/pi
    angle = 2 * np.arctan2(np.linalg.norm(q[:, 1:], axis=1), np.abs(q[:, 0]))
    assert abs(angle.mean() - (np.pi / 2 + 2 / np.pi)) < 5e-3
    # fraction of angles below pi/2: (pi/2 - 1) / pi
    assert abs(np.mean(angle < np.pi / 2) - (np.pi / 2 - 1) / np.pi) < 5e-3


def test_random_seeds_generators_and_dtype():
    np.testing.assert_array_equal(qb.random(5, rng=3), qb.random(5, rng=np.random.default_rng(3)))
    assert qb.random(4, rng=1, dtype=np.float32).dtype == np.float32
    assert qb.random(0).shape == (0, 4)
    with pytest.raises(ValueError, match=r"Expected `n` to be a non-negative integer, got -1"):
        qb.random(-1)
    with pytest.raises(ValueError, match=r"Expected `n` to be a non-negative integer, got 2.5"):
        qb.random(2.5)


# --- coercion, layouts, bad input ---------------------------------------------------------------


@pytest.mark.parametrize("func", [qb.normalize, qb.conjugate, qb.inverse, qb.canonicalize, qb.norm])
def test_unary_shapes_dtypes_layouts(func, quats):
    q = quats[:24]
    ref = func(q)
    for shaped in (q[0], q.reshape(4, 6, 4), q.reshape(2, 3, 4, 4)):
        got = func(shaped)
        assert got.shape == (shaped.shape if func is not qb.norm else shaped.shape[:-1])
    np.testing.assert_array_equal(func(q.reshape(4, 6, 4)).reshape(ref.shape), ref)
    # strided, Fortran-ordered, read-only: same values, input untouched
    big = np.zeros((48, 8))
    big[::2, ::2] = q
    strided = big[::2, ::2]
    fortran = np.asfortranarray(q)
    readonly = q.copy()
    readonly.setflags(write=False)
    for arr in (strided, fortran, readonly):
        before = arr.copy()
        np.testing.assert_array_equal(func(arr), ref)
        np.testing.assert_array_equal(arr, before)
    # empty batches
    assert func(np.empty((0, 4))).shape == ((0, 4) if func is not qb.norm else (0,))
    assert func(np.empty((3, 0, 4))).shape[:2] == (3, 0)
    # integers and lists become float64
    assert func([[1, 0, 0, 0]]).dtype == np.float64
    assert func(np.array([[1, 0, 0, 0]], np.int16)).dtype == np.float64


@pytest.mark.parametrize(
    ("bad", "exc", "match"),
    [
        (np.ones((5, 3)), ValueError, r"Expected `q` to have shape \(\.\.\., 4\), got \(5, 3\)"),
        (np.float64(1.0), ValueError, r"Expected `q` to have shape \(\.\.\., 4\), got \(\)"),
        (
            np.ones((2, 4), bool),
            TypeError,
            r"Expected `q` to be an array of real numbers, got dtype bool",
        ),
        (np.ones(4, complex), TypeError, r"real numbers, got dtype complex128"),
        (["a", "b", "c", "d"], TypeError, r"real numbers, got dtype <U1"),
        (np.array([1, 0, 0, None]), TypeError, r"real numbers, got dtype object"),
        ([[1, 0, 0, 0], [1, 0]], ValueError, r"Expected `q` to be a rectangular array of numbers"),
    ],
)
def test_bad_input_gives_clear_errors(bad, exc, match):
    for func in (qb.normalize, qb.norm, qb.conjugate, qb.inverse, qb.canonicalize):
        with pytest.raises(exc, match=match):
            func(bad)
    with pytest.raises(exc, match=match.replace("`q`", "`p`")):
        qb.multiply(bad, [1, 0, 0, 0])
    with pytest.raises(exc, match=match):
        qb.multiply([1, 0, 0, 0], bad)


def test_parallel_twins_agree_with_serial(quats, rng, parallel_path):
    v = rng.normal(size=(len(quats), 3))
    ref_mul = hamilton(quats, quats[::-1])
    np.testing.assert_allclose(qb.multiply(quats, quats[::-1]), ref_mul, atol=8 * EPS64)
    np.testing.assert_allclose(qb.rotate(quats, v), rotate_by_product(quats, v), atol=32 * EPS64)
    np.testing.assert_allclose(qb.normalize(quats * 3), quats, atol=4 * EPS64)
    np.testing.assert_allclose(qb.inverse(quats), conj(quats), atol=4 * EPS64)
    np.testing.assert_array_equal(qb.conjugate(quats), conj(quats))
    np.testing.assert_allclose(qb.norm(quats), 1.0, atol=4 * EPS64)
    with pytest.raises(ValueError, match=r"zero-norm quaternion at index \(5,\)"):
        bad = quats.copy()
        bad[5] = 0
        qb.normalize(bad)


@pytest.mark.parametrize("threshold", [0, 10**12], ids=["prange", "serial"])
def test_batches_spanning_row_blocks(rng, dtype, threshold, monkeypatch):
    """The kernels loop over row blocks (kernels/algebra.py): a batch of several blocks and a
    partial last one, broadcast operands, in-place output and a zero norm in a late block."""
    import quatbatch._jit as jit
    from quatbatch.kernels.algebra import BLOCK

    monkeypatch.setattr(jit, "PARALLEL_THRESHOLD", threshold)
    n = 2 * BLOCK + 5
    p = (rng.normal(size=(n, 4)) * rng.uniform(0.5, 2, (n, 1))).astype(dtype)
    q = rng.normal(size=(n, 4)).astype(dtype)
    v = rng.normal(size=(n, 3)).astype(dtype)
    p64, q64 = p.astype(float), q.astype(float)
    e = tol(dtype, 8)
    np.testing.assert_allclose(qb.multiply(p, q), hamilton(p64, q64), atol=4 * e)
    np.testing.assert_allclose(qb.multiply(p[:1], q), hamilton(p64[:1], q64), atol=4 * e)
    np.testing.assert_allclose(qb.multiply(p, q[-1]), hamilton(p64, q64[-1]), atol=4 * e)
    for qq, vv in ((p, v), (p[7], v), (p, v[-1])):
        ref = Rotation.from_quat(qq.astype(float), scalar_first=True).apply(vv.astype(float))
        length = np.linalg.norm(vv.astype(float), axis=-1, keepdims=True)
        assert np.max(np.abs(qb.rotate(qq, vv) - ref) / length) <= e
    unit = p64 / np.linalg.norm(p64, axis=1, keepdims=True)
    np.testing.assert_allclose(qb.normalize(p), unit, atol=e)
    np.testing.assert_allclose(qb.norm(p), np.linalg.norm(p64, axis=1), rtol=e)
    np.testing.assert_allclose(qb.inverse(p), conj(p64) / np.sum(p64 * p64, 1)[:, None], rtol=e)
    np.testing.assert_array_equal(qb.conjugate(p), conj(p64))
    canon = Rotation.from_quat(p64, scalar_first=True).as_quat(canonical=True, scalar_first=True)
    np.testing.assert_allclose(qb.normalize(qb.canonicalize(p)), canon, atol=e)
    ref = Rotation.from_quat(p64, scalar_first=True).as_matrix()
    np.testing.assert_allclose(qb.to_matrix(p), ref, atol=e)
    inplace = p.copy()
    qb.normalize(inplace, out=inplace)
    np.testing.assert_allclose(inplace, unit, atol=e)
    bad = p.copy()
    bad[n - 2] = 0
    for func in (qb.normalize, qb.inverse, qb.to_matrix):
        with pytest.raises(ValueError, match=rf"zero-norm quaternion at index \({n - 2},\)"):
            func(bad)
    with pytest.raises(ValueError, match=rf"zero-norm quaternion at index \({n - 2},\)"):
        qb.rotate(bad, v)


# --- out= -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("func", "args", "out_shape"),
    [
        (qb.normalize, ("q",), (6, 4)),
        (qb.conjugate, ("q",), (6, 4)),
        (qb.inverse, ("q",), (6, 4)),
        (qb.canonicalize, ("q",), (6, 4)),
        (qb.multiply, ("q", "q"), (6, 4)),
        (qb.rotate, ("q", "v"), (6, 3)),
        (qb.to_matrix, ("q",), (6, 3, 3)),
    ],
)
def test_out_argument(func, args, out_shape, quats, rng, dtype):
    q = (quats[:6] * 2).astype(dtype)
    v = rng.normal(size=(6, 3)).astype(dtype)
    inputs = [{"q": q, "v": v}[a] for a in args]
    ref = func(*inputs)
    out = np.full(out_shape, np.nan, dtype)
    got = func(*inputs, out=out)
    assert got is out
    np.testing.assert_array_equal(out, ref)
    # in place: the input itself as the output
    if out_shape == inputs[-1].shape:
        inplace = inputs[-1].copy()
        func(*inputs[:-1], inplace, out=inplace)
        np.testing.assert_array_equal(inplace, ref)
    with pytest.raises(ValueError, match=r"Expected `out` to have shape .* and dtype"):
        func(*inputs, out=np.empty((5, *out_shape[1:]), dtype))
    other = np.float64 if dtype == np.float32 else np.float32
    with pytest.raises(ValueError, match=r"Expected `out` to have shape .* and dtype"):
        func(*inputs, out=np.empty(out_shape, other))
    with pytest.raises(ValueError, match=r"writeable C-contiguous"):
        func(*inputs, out=np.empty(out_shape[::-1], dtype).T)
    with pytest.raises(TypeError, match=r"Expected `out` to be a numpy.ndarray, got list"):
        func(*inputs, out=[0.0] * 4)


def test_big_endian_and_float16_input(quats):
    q = quats[:10]
    for dt, expect in ((">f8", np.float64), (">f4", np.float32), ("<f2", np.float64)):
        got = qb.normalize(q.astype(dt))
        assert got.dtype == expect and got.dtype.isnative
        np.testing.assert_allclose(got, qb.normalize(q.astype(dt).astype(expect)), rtol=0, atol=0)
