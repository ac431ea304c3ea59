"""The small-call paths: what they accept, what they refuse, and that their answers are right.

``quatbatch._validate.ready_rows`` lets ``multiply``, ``rotate``, ``to_matrix``,
``from_euler`` and ``slerp`` skip coercion and call the kernel's cached entry
point (``Twins(n, key)``) when the operands are plain, C-contiguous, aligned,
writeable float32/float64 arrays of shape ``(n, core)`` or ``(core,)``. Every
other input takes the general path. These tests hold the fast path to:

* the same answers as an independent reference (scipy, the closed-form
  Hamilton product) for ``(1, core)``, ``(core,)`` and ``(n, core)`` inputs, in
  both dtypes, called alternately so that one dtype's cached entry point can
  never serve the other;
* the same answers for inputs that look ready but are not (read-only,
  non-contiguous, unaligned, mixed dtypes, integer, subclasses, 0-d and 3-D);
* the same errors, word for word, as the general path (shape mismatches,
  zero quaternions, bad sequences), checked against the same input as a list.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from conftest import EPS32, EPS64, random_quaternions, sign_align
from reference import hamilton, rotate_by_product
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb


def eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


def scipy_rot(q):
    return Rotation.from_quat(np.asarray(q, float).reshape(-1, 4), scalar_first=True)


def shapes(n):
    """(label, leading shape) of the fast path's three input forms."""
    return [("single (core,)", ()), ("one row (1, core)", (1,)), (f"{n} rows", (n,))]


Q = random_quaternions(7, seed=41)
P = random_quaternions(7, seed=42)
V = np.random.default_rng(43).normal(size=(7, 3))
E = np.random.default_rng(44).uniform(-3, 3, size=(7, 3))


def _take(a, lead):
    return a[0] if lead == () else a[: lead[0]]


@pytest.mark.parametrize("lead", [s for _, s in shapes(7)], ids=[n for n, _ in shapes(7)])
def test_fast_path_answers_against_references_in_both_dtypes(lead):
    # float32 and float64 alternate, so the entry point cached for one dtype
    # would give garbage (not a small error) if it ever served the other.
    for dtype in (np.float64, np.float32, np.float64, np.float32):
        p, q = _take(P, lead).astype(dtype), _take(Q, lead).astype(dtype)
        v, e = _take(V, lead).astype(dtype), _take(E, lead).astype(dtype)
        tol = 8 * eps(dtype)
        m = qb.multiply(p, q)
        assert m.dtype == dtype and m.shape == p.shape
        np.testing.assert_allclose(m, hamilton(p.astype(float), q.astype(float)), atol=tol)
        r = qb.rotate(q, v)
        assert r.dtype == dtype and r.shape == v.shape
        ref = rotate_by_product(q.astype(float), v.astype(float))
        np.testing.assert_allclose(r, ref, atol=tol * 4)
        mat = qb.to_matrix(q)
        assert mat.dtype == dtype and mat.shape == (*lead, 3, 3)
        np.testing.assert_allclose(mat.reshape(-1, 3, 3), scipy_rot(q).as_matrix(), atol=tol)
        fe = qb.from_euler(e, "xyz")
        assert fe.dtype == dtype and fe.shape == (*lead, 4)
        ref = Rotation.from_euler("xyz", e.astype(float).reshape(-1, 3)).as_quat(scalar_first=True)
        np.testing.assert_allclose(sign_align(fe.reshape(-1, 4), ref), ref, atol=16 * eps(dtype))
        s = qb.slerp(p, q, 0.3)
        assert s.dtype == dtype and s.shape == p.shape
        for row, a, b in zip(s.reshape(-1, 4), p.reshape(-1, 4), q.reshape(-1, 4)):
            key = Rotation.from_quat(np.stack([a, b]).astype(float), scalar_first=True)
            ref = Slerp([0.0, 1.0], key)(0.3).as_quat(scalar_first=True)
            np.testing.assert_allclose(
                sign_align(row[None], ref[None])[0], ref, atol=16 * eps(dtype)
            )


def _look_ready_but_are_not(a):
    """Variants of a (n, core) float64 array that the fast path must pass to the general path."""
    readonly = a.copy()
    readonly.flags.writeable = False
    wide = np.zeros((a.shape[0], 2 * a.shape[1]))
    wide[:, ::2] = a
    raw = np.zeros(a.size * 8 + 1, np.uint8)
    unaligned = np.frombuffer(raw[1:].data, dtype=np.float64).reshape(a.shape)
    unaligned[...] = a
    assert not unaligned.flags.aligned
    return {
        "read-only": readonly,
        "non-contiguous": wide[:, ::2],
        "unaligned": unaligned,
        "Fortran order": np.asfortranarray(a),
        "big-endian": a.astype(">f8"),
        "list": a.tolist(),
    }


@pytest.mark.parametrize(
    "variant", ["read-only", "non-contiguous", "unaligned", "Fortran order", "big-endian", "list"]
)
def test_inputs_that_look_ready_give_the_same_answer(variant):
    p = _look_ready_but_are_not(P[:3])[variant]
    q = _look_ready_but_are_not(Q[:3])[variant]
    v = _look_ready_but_are_not(V[:3])[variant]
    e = _look_ready_but_are_not(E[:3])[variant]
    np.testing.assert_allclose(qb.multiply(p, q), hamilton(P[:3], Q[:3]), atol=4 * EPS64)
    np.testing.assert_allclose(qb.rotate(q, v), rotate_by_product(Q[:3], V[:3]), atol=16 * EPS64)
    np.testing.assert_allclose(qb.to_matrix(q), scipy_rot(Q[:3]).as_matrix(), atol=4 * EPS64)
    ref = Rotation.from_euler("xyz", E[:3]).as_quat(scalar_first=True)
    np.testing.assert_allclose(sign_align(qb.from_euler(e, "xyz"), ref), ref, atol=8 * EPS64)
    # slerp at t = 0 and 1 is the normalized end exactly (sign per shortest arc)
    np.testing.assert_array_equal(
        qb.slerp(p, q, 0.0), P[:3] / np.linalg.norm(P[:3], axis=1)[:, None]
    )


def test_mixed_and_integer_dtypes_follow_the_promotion_rules():
    p32, q64 = P[:2].astype(np.float32), Q[:2]
    assert qb.multiply(p32, q64).dtype == np.float64  # float32 only when every operand is
    np.testing.assert_allclose(
        qb.multiply(p32, q64), hamilton(p32.astype(float), q64), atol=4 * EPS64
    )
    ints = np.array([[1, 0, 0, 0], [0, 1, 0, 0]])
    assert qb.multiply(ints, ints).dtype == np.float64
    np.testing.assert_array_equal(qb.multiply(ints, ints), [[1, 0, 0, 0], [-1, 0, 0, 0]])
    assert qb.from_euler(np.zeros((1, 3), np.int32), "xyz").dtype == np.float64
    assert qb.slerp(p32[0], q64[0], 0.5).dtype == np.float64


def test_subclasses_and_other_ranks_take_the_general_path():
    m = np.ma.masked_array(Q[:2], mask=False)
    np.testing.assert_allclose(qb.to_matrix(m), scipy_rot(Q[:2]).as_matrix(), atol=4 * EPS64)
    assert type(qb.to_matrix(m)) is np.ndarray
    q3 = np.stack([Q[:2], P[:2]])  # (2, 2, 4): leading shape kept
    assert qb.multiply(q3, q3).shape == (2, 2, 4)
    np.testing.assert_allclose(qb.multiply(q3, q3)[1], hamilton(P[:2], P[:2]), atol=4 * EPS64)
    # (4,) with (1, 4): broadcast to (1, 4), as NumPy would
    assert qb.multiply(P[0], Q[:1]).shape == (1, 4)
    assert qb.rotate(Q[0], V[:3]).shape == (3, 3)  # one rotation, many vectors


def _message(call):
    with pytest.raises((ValueError, TypeError)) as info:
        call()
    return type(info.value), str(info.value)


@pytest.mark.parametrize(
    "call",
    [
        lambda a: qb.multiply(a(P[:2]), a(Q[:3])),
        lambda a: qb.multiply(a(P[:2, :3]), a(Q[:2, :3])),
        lambda a: qb.rotate(a(Q[:2]), a(V[:2, :2])),
        lambda a: qb.rotate(a(np.zeros((1, 4))), a(V[:1])),
        lambda a: qb.to_matrix(a(np.zeros((2, 4)))),
        lambda a: qb.to_matrix(a(Q[:2, :3])),
        lambda a: qb.from_euler(a(E[:2, :2]), "xyz"),
        lambda a: qb.from_euler(a(E[:2]), "xyx"[:2]),
        lambda a: qb.from_euler(a(E[:2]), "xYz"),
        lambda a: qb.from_euler(a(E[:2]), 3),
        lambda a: qb.slerp(a(np.zeros((1, 4))), a(Q[:1]), 0.5),
        lambda a: qb.slerp(a(Q[:1]), a(np.zeros((1, 4))), 0.5),
        lambda a: qb.slerp(a(Q[:2]), a(Q[:3]), 0.5),
    ],
    ids=["multiply rows", "multiply core", "rotate core", "rotate zero", "to_matrix zero",
         "to_matrix core", "from_euler core", "from_euler seq length", "from_euler seq case",
         "from_euler seq type", "slerp zero q0", "slerp zero q1", "slerp rows"],
)  # fmt: skip
def test_fast_path_refuses_with_the_general_paths_words(call):
    fast = _message(lambda: call(np.ascontiguousarray))
    general = _message(lambda: call(lambda a: a.tolist()))
    assert fast == general
    assert "`" in fast[1]  # the message names the argument


def test_a_valid_sequence_is_remembered_and_a_bad_one_is_not():
    from quatbatch import euler

    with pytest.raises(ValueError, match="3 axes"):
        qb.from_euler(E[:1], "xy")
    assert "xy" not in euler._DECODED
    qb.from_euler(E[:1], "ZXZ")
    assert euler._DECODED["ZXZ"] == (2, 0, 2, False)

    # a str subclass is decoded as the plain string it equals
    class Seq(str):
        pass

    np.testing.assert_array_equal(qb.from_euler(E[:1], Seq("ZXZ")), qb.from_euler(E[:1], "ZXZ"))


def test_dask_dispatch_keeps_the_signature_defaults_and_keywords():
    sig = inspect.signature(qb.slerp)
    assert list(sig.parameters) == ["q0", "q1", "t", "shortest"]
    assert sig.parameters["shortest"].default is True
    assert sig.parameters["shortest"].kind is inspect.Parameter.KEYWORD_ONLY
    assert (
        qb.unflip.__defaults__ == (0,)
        and inspect.signature(qb.unflip).parameters["axis"].default == 0
    )
    with pytest.raises(TypeError):
        qb.slerp(Q[0], Q[1], 0.5, False)  # shortest is keyword-only, as before
    out = np.empty((2, 4))
    assert qb.multiply(P[:2], Q[:2], out=out) is out
    np.testing.assert_allclose(out, hamilton(P[:2], Q[:2]), atol=4 * EPS64)
    long = qb.slerp(Q[0], -Q[0], 0.5, shortest=False)  # the keyword reaches the kernel
    assert abs(np.dot(long, Q[0])) < 1e-12  # halfway round the long arc: 90 degrees from q0


def test_large_ready_batches_still_use_the_parallel_twin(monkeypatch):
    from quatbatch.kernels import algebra as k

    seen = []
    parallel = k.multiply.parallel

    def spy(*args):
        seen.append(args[-1].shape[0])
        return parallel(*args)

    monkeypatch.setattr(k.multiply, "parallel", spy)
    from quatbatch._jit import PARALLEL_THRESHOLD

    n = PARALLEL_THRESHOLD * k.multiply.scale + 1  # above multiply's threshold
    p, q = random_quaternions(n, 1), random_quaternions(n, 2)
    np.testing.assert_allclose(qb.multiply(p, q), hamilton(p, q), atol=4 * EPS64)
    assert seen == [n]


def _scipy_slerp_rows(p, q, t):
    rows = []
    for a, b, tt in zip(*np.broadcast_arrays(p, q, np.asarray(t, float)[..., None])):
        key = Rotation.from_quat(np.stack([a, b]).astype(float), scalar_first=True)
        rows.append(Slerp([0.0, 1.0], key)(tt[0]).as_quat(scalar_first=True))
    return np.array(rows)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_slerp_array_t_fast_path_against_scipy(dtype):
    p, q = P[:5].astype(dtype), Q[:5].astype(dtype)
    tol = 16 * eps(dtype)
    for t in (
        np.array([0.1, 0.9, 0.5, 0.0, 1.0]),
        np.array([0.25]),
        np.linspace(0, 1, 5).astype(np.float32),
    ):
        got = qb.slerp(p, q, t.astype(dtype) if t.dtype != np.float32 else t)
        ref = _scipy_slerp_rows(p, q, np.broadcast_to(t, (5,)))
        assert got.shape == (5, 4) and got.dtype == dtype
        np.testing.assert_allclose(sign_align(got.astype(float), ref), ref, atol=tol)
    # a float32 t with float64 endpoints: the general path, t in float64 as before
    got = qb.slerp(P[:5], Q[:5], np.full(5, 0.3, np.float32))
    ref = _scipy_slerp_rows(P[:5], Q[:5], np.full(5, np.float64(np.float32(0.3))))
    np.testing.assert_allclose(sign_align(got, ref), ref, atol=16 * EPS64)
    # t of shape (T, 1): T values per pair, broadcast by the general path
    grid = qb.slerp(p, q, np.array([[0.0], [1.0]], dtype))
    assert grid.shape == (2, 5, 4)
    np.testing.assert_allclose(np.abs(np.sum(grid[1] * q, axis=-1)), 1.0, atol=tol)


def test_slerp_array_t_of_the_wrong_length_is_refused_like_the_general_path():
    fast = _message(lambda: qb.slerp(P[:3], Q[:3], np.array([0.1, 0.2])))
    general = _message(lambda: qb.slerp(P[:3].tolist(), Q[:3].tolist(), [0.1, 0.2]))
    assert fast == general and "`t`" in fast[1]


def test_small_call_functions_pay_no_wrapper_and_still_route_dask():
    # the five functions with a small-call path are themselves the public object
    # (no dask_dispatch frame); their general path carries the routing
    for f in (qb.multiply, qb.rotate, qb.to_matrix, qb.from_euler, qb.slerp):
        assert f.__code__.co_name == f.__name__
        assert inspect.signature(f) == inspect.signature(f.__wrapped__)
    from quatbatch._dispatch import dask_dispatch

    def public(a, *, out=None):
        return a

    with pytest.raises(TypeError, match="must have the parameters of `public`"):

        @dask_dispatch(public=public)
        def general(a, b):
            return a
