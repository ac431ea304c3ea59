"""Dask arrays through every public array function: lazy, chunked, and the NumPy path's answer.

The reference is quatbatch's own NumPy path on the same values (its accuracy
is tested against scipy and closed forms in the other test files); what is
tested here is that the Dask path reproduces it: bit for bit for element-wise
functions and ``unflip``, to a few eps for ``cumprod`` (the float64 product is
regrouped at chunk boundaries) and ``mean`` (the 4x4 sums are regrouped). One
``dask.distributed.LocalCluster`` (two worker processes) serves the module.
"""

from __future__ import annotations

import concurrent.futures
import importlib
import inspect
import multiprocessing
import pickle
import subprocess
import sys

import numpy as np
import pytest
from conftest import (
    EPS32,
    EPS64,
    EULER_SEQS,
    assert_finite_where_ref_is,
    edge_quaternions,
    random_quaternions,
)

dask = pytest.importorskip("dask")
da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")

import quatbatch as qb  # noqa: E402

#: Uneven chunks along both leading axes of the (100, 10) batches.
CHUNKS = ((30, 1, 29, 40), (3, 7))


def eps_of(dtype):
    return EPS32 if np.dtype(dtype) == np.float32 else EPS64


@pytest.fixture(scope="module")
def client():
    """A real cluster: two worker processes with one thread each."""
    cluster = distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    )
    client = distributed.Client(cluster, set_as_default=False)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def pool():
    """The pool for dask's "processes" scheduler (one for the module, not one per compute)."""
    spawn = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=spawn) as p:
        yield p


def inputs(dtype, seed=0):
    """NumPy inputs of leading shape (100, 10): edge and random quaternions, vectors, angles."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([edge_quaternions(), random_quaternions(1000 - 148, seed)])
    q = (q * rng.uniform(0.5, 2.0, (1000, 1))).reshape(100, 10, 4)  # not unit
    p = random_quaternions(1000, seed + 1).reshape(100, 10, 4)
    return {
        "q": q.astype(dtype),
        "p": p.astype(dtype),
        "v": rng.normal(size=(100, 10, 3)).astype(dtype),
        "m": qb.to_matrix(q).astype(dtype),
        "angles": rng.uniform(-4, 4, (100, 10, 3)).astype(dtype),
        "angle": rng.uniform(-7, 7, (100, 10)).astype(dtype),
        "t": rng.uniform(-0.5, 1.5, (100, 10)).astype(dtype),
        "src": rng.normal(size=(100, 10, 5, 3)).astype(dtype),  # point sets: 5 points each
        "dst": rng.normal(size=(100, 10, 5, 3)).astype(dtype),
        "w": rng.uniform(0.0, 2.0, (100, 10, 5)).astype(dtype),
        "six": rng.normal(size=(100, 10, 6)).astype(dtype),
    }


#: Every element-wise function of the core API, as (function, array parameters, other arguments).
ROWS = {
    "norm": (qb.norm, ["q"], {}),
    "normalize": (qb.normalize, ["q"], {}),
    "conjugate": (qb.conjugate, ["q"], {}),
    "inverse": (qb.inverse, ["q"], {}),
    "canonicalize": (qb.canonicalize, ["q"], {}),
    "multiply": (qb.multiply, ["p", "q"], {}),
    "rotate": (qb.rotate, ["q", "v"], {}),
    "to_matrix": (qb.to_matrix, ["q"], {}),
    "from_matrix": (qb.from_matrix, ["m"], {}),
    "to_axis_angle": (qb.to_axis_angle, ["q"], {}),
    "from_axis_angle": (qb.from_axis_angle, ["v", "angle"], {}),
    "to_rotvec": (qb.to_rotvec, ["q"], {"degrees": True}),
    "from_rotvec": (qb.from_rotvec, ["v"], {}),
    "to_xyzw": (qb.to_xyzw, ["q"], {}),
    "from_xyzw": (qb.from_xyzw, ["q"], {}),
    "from_euler": (qb.from_euler, ["angles"], {"seq": "ZXZ"}),
    "to_euler": (qb.to_euler, ["q"], {"seq": "xzy", "degrees": True}),
    "slerp": (qb.slerp, ["p", "q", "t"], {}),
    "slerp_long": (qb.slerp, ["p", "q", "t"], {"shortest": False}),
    "nlerp": (qb.nlerp, ["p", "q", "t"], {}),
    "power": (qb.power, ["q", "t"], {}),
    "angle_between": (qb.angle_between, ["p", "q"], {}),
    "fit_rotation": (qb.fit_rotation, ["src", "dst"], {}),
    "fit_rotation_full": (qb.fit_rotation, ["src", "dst", "w"], {"full": True}),
    "fit_rigid": (qb.fit_rigid, ["src", "dst", "w"], {"scale": True, "full": True}),
    "nearest_rotation": (qb.nearest_rotation, ["m"], {}),
    "from_two_vectors": (qb.from_two_vectors, ["v", "angles"], {}),
    "to_6d": (qb.to_6d, ["q"], {"layout": "rows"}),
    "from_6d": (qb.from_6d, ["six"], {}),
}


def lazy_all(x, split_core=False):
    """Every core function on Dask versions of ``x``: (name, lazy result, NumPy result, kind)."""
    chunked = {}
    for name, a in x.items():
        core = a.shape[2:]  # split into chunks of 2 components, or one chunk
        chunked[name] = da.from_array(a, chunks=CHUNKS + ((2,) * len(core) if split_core else core))
    cases = []
    for name, (func, names, other) in ROWS.items():
        lazy = func(*[chunked[n] for n in names], **other)
        ref = func(*[x[n] for n in names], **other)
        cases.append((name, lazy, ref, "exact"))
    q, dq = x["q"], chunked["q"]
    for axis in (0, 1):
        ref = qb.cumprod(q, axis=axis)
        cases.append((f"cumprod{axis}", qb.cumprod(dq, axis=axis), ref, "scan"))
        cases.append((f"unflip{axis}", qb.unflip(dq, axis=axis), qb.unflip(q, axis=axis), "exact"))
    clustered = qb.multiply(x["p"][:1, :1], qb.power(x["q"], 0.01)).astype(q.dtype)
    dc = da.from_array(clustered, chunks=(*CHUNKS, (4,)))
    w = x["t"] ** 2
    for axis in (None, 0, 1):
        for weights, dw in ((None, None), (w, da.from_array(w, chunks=(40, 5)))):
            cases.append((
                f"mean{axis}{'w' if weights is not None else ''}",
                qb.mean(dc, dw, axis=axis),
                qb.mean(clustered, weights, axis=axis),
                "mean",
            ))  # fmt: skip
    return cases


def compare(name, got, ref, kind, dtype):
    if isinstance(ref, tuple):
        assert isinstance(got, tuple) and len(got) == len(ref), name
        for g, r in zip(got, ref):
            compare(name, g, r, kind, dtype)
        return
    assert got.dtype == ref.dtype and got.shape == ref.shape, (name, got.dtype, got.shape)
    if kind == "exact":
        np.testing.assert_array_equal(got, ref, err_msg=name)
    elif kind == "scan":
        # The first two chunks along the axis continue the same float64 product; later chunks
        # start from the regrouped product of earlier chunks: a few eps per sqrt(length).
        axis = int(name[-1])
        head = (slice(None),) * axis + (slice(0, sum(CHUNKS[axis][:2])),)
        np.testing.assert_array_equal(got[head], ref[head], err_msg=name)
        assert_finite_where_ref_is(got, ref, what=name)  # a NaN row fails, by its index
        tol = 4 * eps_of(dtype) * np.sqrt(ref.shape[axis])  # relative to |q| (not unit here)
        scale = np.linalg.norm(ref.astype(np.float64), axis=-1, keepdims=True)
        err = np.abs(got - ref.astype(np.float64)) / scale
        assert err.max() <= tol, (name, err.max() / eps_of(dtype))
    else:  # mean: the same sums regrouped, of well-clustered rotations (a well-posed eigenvector)
        np.testing.assert_allclose(got, ref, rtol=0, atol=8 * eps_of(dtype), err_msg=name)


@pytest.mark.parametrize("scheduler", ["threads", "processes", "distributed"])
def test_every_function_matches_numpy(scheduler, dtype, client, pool):
    x = inputs(dtype)
    cases = lazy_all(x)
    for name, lazy, _, _ in cases:
        parts = lazy if isinstance(lazy, tuple) else (lazy,)
        assert all(isinstance(p, da.Array) for p in parts), name
    lazies = [c[1] for c in cases]
    if scheduler == "distributed":
        got = dask.compute(*lazies, scheduler=client)
    elif scheduler == "processes":
        got = dask.compute(*lazies, scheduler="processes", pool=pool)
    else:
        got = dask.compute(*lazies, scheduler="threads")
    for (name, _, ref, kind), g in zip(cases, got):
        compare(name, g, ref, kind, dtype)


def test_component_axis_split_is_rechunked(dtype):
    x = inputs(dtype, seed=3)
    cases = lazy_all(x, split_core=True)
    got = dask.compute(*[c[1] for c in cases], scheduler="threads")
    for (name, lazy, ref, kind), g in zip(cases, got):
        compare(name, g, ref, kind, dtype)
        if name.startswith("mean"):
            continue
        for part in lazy if isinstance(lazy, tuple) else (lazy,):  # leading chunks kept, core whole
            assert part.chunks[:2] == CHUNKS, name
            assert all(len(c) == 1 for c in part.chunks[2:]), name


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_every_sequence(seq):
    x = inputs(np.float64, seed=4)
    a = da.from_array(x["angles"], chunks=(*CHUNKS, (3,)))
    q = da.from_array(x["q"], chunks=(*CHUNKS, (4,)))
    got_q, got_a = dask.compute(qb.from_euler(a, seq), qb.to_euler(q, seq), scheduler="threads")
    np.testing.assert_array_equal(got_q, qb.from_euler(x["angles"], seq))
    np.testing.assert_array_equal(got_a, qb.to_euler(x["q"], seq))


def test_mixed_dask_numpy_scalars_broadcast(dtype):
    x = inputs(dtype, seed=5)
    q, p, v, t = x["q"][:, 0], x["p"][0], x["v"][:, 0], x["t"][:, 0]
    dq = da.from_array(q[:, None], chunks=(17, 1, 4))  # (100, 1, 4) against (10, 4)
    dv = da.from_array(v, chunks=23)
    dt = da.from_array(t, chunks=31)
    checks = [
        (qb.multiply(dq, p), qb.multiply(q[:, None], p)),
        (qb.multiply(p, dq), qb.multiply(p, q[:, None])),
        (qb.rotate(q[0], dv), qb.rotate(q[0], v)),
        (qb.rotate(dq[:, 0], v), qb.rotate(q, v)),
        (qb.from_axis_angle(v[0], dt), qb.from_axis_angle(v[0], t)),
        (qb.from_axis_angle(dv, 0.5), qb.from_axis_angle(v, 0.5)),
        (qb.slerp(dq[:, 0], p[0], 0.25), qb.slerp(q, p[0], 0.25)),
        (qb.slerp(q[0], p[0], dt), qb.slerp(q[0], p[0], t)),
        (qb.slerp(dq, p, dt[:, None]), qb.slerp(q[:, None], p, t[:, None])),
        (qb.power(dq, [0.5, 2, -1] * 3 + [0]), qb.power(q[:, None], [0.5, 2, -1] * 3 + [0])),
        (qb.angle_between(dq, dq[:1]), qb.angle_between(q[:, None], q[:1, None])),
        (qb.from_euler(da.from_array(np.arange(30).reshape(10, 3), chunks=4), "xyz"),
         qb.from_euler(np.arange(30).reshape(10, 3), "xyz")),
    ]  # fmt: skip
    src, dst, pw = x["src"][0, 0], x["dst"][:, 0], x["w"][0, 0]  # one set against many
    dd = da.from_array(dst, chunks=(33, 5, 3))
    checks[:0] = [  # (first: the last two are the integer angles and the mean)
        (qb.fit_rotation(src, dd, pw), qb.fit_rotation(src, dst, pw)),
        (qb.fit_rigid(da.from_array(src, chunks=2), dst, scale=True)[2],
         qb.fit_rigid(src, dst, scale=True)[2]),
        (qb.from_two_vectors(dv, v[0]), qb.from_two_vectors(v, v[0])),
    ]  # fmt: skip
    w = x["t"][:, 0] ** 2
    clustered = qb.multiply(p[0], qb.power(q, 0.01)).astype(dtype)
    checks.append((qb.mean(clustered, da.from_array(w, chunks=30)), qb.mean(clustered, w)))
    got = dask.compute(*[c[0] for c in checks], scheduler="threads")
    for i, (g, (lazy, ref)) in enumerate(zip(got, checks)):
        assert isinstance(lazy, da.Array), i
        assert g.dtype == ref.dtype and g.shape == ref.shape, i
        if i == len(checks) - 1:  # the mean: the 4x4 sums regrouped
            np.testing.assert_allclose(g, ref, rtol=0, atol=8 * eps_of(dtype))
        else:
            np.testing.assert_array_equal(g, ref, err_msg=str(i))
    assert got[-2].dtype == np.float64  # integer angles become float64, as on the NumPy path


def test_compare_fails_on_one_nan_row():
    ref = random_quaternions(100 * 10, 7).reshape(100, 10, 4)
    compare("cumprod0", ref.copy(), ref, "scan", np.float64)
    for kind, name in (("exact", "x"), ("scan", "cumprod0"), ("scan", "cumprod1"), ("mean", "m")):
        got = ref.copy()
        got[80, 9, 1] = np.nan  # past the exact head of both scan axes
        with pytest.raises(AssertionError, match=r"80, 9|nan|NaN"):
            compare(name, got, ref, kind, np.float64)


def counting_source(a, chunks):
    """A Dask array of ``a`` and the list its blocks append to when their data is computed."""
    loads = []

    def load(block):
        if block.size:  # (not dask's zero-size calls that infer metadata)
            loads.append(block.shape)
        return block

    meta = np.empty((0,) * a.ndim, a.dtype)
    return da.from_array(a, chunks=chunks).map_blocks(load, dtype=a.dtype, meta=meta), loads


def test_nothing_is_computed_until_asked():
    x = inputs(np.float32, seed=6)
    q, loads = counting_source(x["q"], (*CHUNKS, (4,)))
    w, wloads = counting_source(x["t"] ** 2, (50, 5))
    lazy = [
        qb.normalize(q),
        qb.to_axis_angle(q)[1],
        qb.slerp(q, x["p"], 0.5),
        qb.cumprod(q, axis=0),
        qb.unflip(q, axis=1),
        qb.mean(q, w, axis=0),
        qb.mean(q),
        qb.to_euler(q, "ZYX"),
    ]
    assert not loads and not wloads
    assert all(isinstance(r, da.Array) and r.dtype == np.float32 for r in lazy)
    got = dask.compute(*lazy, scheduler="threads")
    assert loads and wloads
    assert all(g.dtype == np.float32 for g in got)


SHAPE = r"Expected `{}` to have shape \(\.\.\., {}\), got \(100, 10, {}\)\."
EAGER_ERRORS = [
    (lambda q: qb.norm(q[..., :3]), ValueError, SHAPE.format("q", 4, 3)),
    (
        lambda q: qb.fit_rotation(q[..., :3], q[:, :5, :3]),
        ValueError,
        # (checked on one set's probes: the shapes named are a set's)
        r"Expected `src` and `dst` to hold the same number of points per set, got `src` "
        r"\(10, 3\) and `dst` \(5, 3\)\.",
    ),
    (
        lambda q: qb.fit_rigid(q[0, 0, :3], q[0, :, :3]),
        ValueError,
        r"Expected `src` to have shape \(\.\.\., M, 3\), got \(3,\)\.",
    ),
    (
        lambda q: qb.fit_rotation(q[:, :, :3], q[:, :, :3], q[0, :4, 0]),
        ValueError,
        r"Expected `weights` to have shape \(\.\.\., M\) with M = 10",
    ),
    (lambda q: qb.to_6d(q, layout="x"), ValueError, r"Expected `layout` to be 'columns' or 'rows'"),
    (lambda q: qb.from_matrix(q), ValueError, SHAPE.format("m", "3, 3", 4)),
    (lambda q: qb.rotate(q, q), ValueError, SHAPE.format("v", 3, 4)),
    (
        lambda q: qb.normalize(q > 0),
        TypeError,
        r"`q` to be an array of real numbers, got dtype bool",
    ),
    (
        lambda q: qb.multiply(q, np.ones((3, 4))),
        ValueError,
        r"Leading shapes do not broadcast: `p` \(100, 10, 4\), `q` \(3, 4\)\.",
    ),
    (lambda q: qb.slerp(q, q, np.ones(4)), ValueError, r"do not broadcast: `q0` .*`t` \(4,\)\."),
    (
        lambda q: qb.from_euler(q[..., :3], "xyy"),
        ValueError,
        r"Expected consecutive axes of `seq` to differ, got 'xyy'\.",
    ),
    (lambda q: qb.to_euler(q, 3), TypeError, r"Expected `seq` to be a str"),
    (lambda q: qb.cumprod(q[0, 0]), ValueError, r"to have at least one leading axis for cumprod"),
    (lambda q: qb.unflip(q, axis=2), ValueError, r"`axis`=2 is out of range for an array with 2 "),
    (lambda q: qb.cumprod(q, axis="0"), TypeError, r"Expected `axis` to be an integer, got str\."),
    (lambda q: qb.mean(q, axis=-3), ValueError, r"`axis`=-3 is out of range"),
    (
        lambda q: qb.mean(q, q[..., 0, 0]),
        ValueError,
        r"`weights` to broadcast to the leading shape \(100, 10\) of `q`, got \(100,\)\.",
    ),
    (lambda q: qb.mean(q, q[..., 0] > 0), TypeError, r"`weights` to be an array of real numbers"),
    (
        lambda q: qb.mean(q[:0], axis=0),
        ValueError,
        r"`q` of shape \(0, 10, 4\) has no quaternions to average along `axis`=0",
    ),
]


@pytest.mark.parametrize(("call", "error", "match"), EAGER_ERRORS)
def test_shape_and_argument_errors_raise_eagerly(call, error, match):
    q, loads = counting_source(inputs(np.float64)["q"], (*CHUNKS, (4,)))
    with pytest.raises(error, match=match):
        call(q)
    assert not loads


def test_value_errors_at_compute_name_the_whole_array_index():
    x = inputs(np.float64, seed=7)
    q = x["q"].copy()
    q[77, 7] = 0.0
    dq = da.from_array(q, chunks=(*CHUNKS, (4,)))
    for func, why in [
        (qb.normalize, "normalizing"),
        (qb.to_matrix, "a rotation matrix"),
        (lambda a: qb.rotate(a, x["v"]), "rotating"),
        (lambda a: qb.mean(a, axis=1), "the mean"),
    ]:
        match = rf"`q` has a zero-norm quaternion at index \(77, 7\): {why}"
        with pytest.raises(ValueError, match=match):
            func(dq).compute(scheduler="threads")
    m = x["m"].copy()
    m[55, 5] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match=r"determinant <= 0 \(got -1\.0\) at index \(55, 5\): "):
        qb.from_matrix(da.from_array(m, chunks=(20, 3, 3, 3))).compute(scheduler="threads")
    w = np.ones((100, 10))
    w[:, 6] = 0.0
    with pytest.raises(ValueError, match=r"`weights` are all zero for the set at index \(6,\): "):
        qb.mean(da.from_array(x["p"], chunks=(*CHUNKS, (4,))), w, axis=0).compute()
    w[3, 3] = -1.0
    with pytest.raises(ValueError, match=r"Expected `weights` to be non-negative and finite\."):
        qb.mean(da.from_array(x["p"], chunks=(*CHUNKS, (4,))), w).compute()
    pw = x["w"].copy()
    pw[61, 8, 2] = -3.0
    match = r"weight \(got -3\.0\) at point 2 of the set at index \(61, 8\): "
    with pytest.raises(ValueError, match=match):
        dask.compute(*qb.fit_rigid(x["src"], x["dst"], da.from_array(pw, chunks=(*CHUNKS, 5))))
    six = x["six"].copy()
    six[42, 4, :3] = 0.0
    with pytest.raises(ValueError, match=r"6D vector with no rotation at index \(42, 4\): "):
        qb.from_6d(da.from_array(six, chunks=(*CHUNKS, 6))).compute(scheduler="threads")


def test_scans_across_many_uneven_chunks(dtype):
    rng = np.random.default_rng(8)
    e = edge_quaternions()
    signs = np.where(rng.random((600, 1)) < 0.5, -1.0, 1.0)
    seq = np.concatenate([e, random_quaternions(600, 9) * signs, e[::-1]])
    seq[[10, 300, 301]] = np.nan
    seq[[11, 500]] = 0.0
    seq[200:260] = 0.0  # a whole chunk (below) with nothing to carry a reference
    seq = seq.astype(dtype).reshape(-1, 2, 4)
    k = seq.shape[0]
    for chunks in [(5, 1, 94, 30, 1, 1, k - 132), 7, 37]:
        dq = da.from_array(seq, chunks=(chunks, 1, 4))
        got = qb.unflip(dq).compute(scheduler="threads")
        np.testing.assert_array_equal(got, qb.unflip(seq))
        got = qb.cumprod(dq).compute(scheduler="threads")
        ref = qb.cumprod(seq)
        np.testing.assert_allclose(got, ref, rtol=0, atol=4 * eps_of(dtype) * np.sqrt(k))
    # an empty chunk between two others
    q = random_quaternions(12, 10).astype(dtype)
    dq = da.from_array(q, chunks=((5, 0, 7), (4,)))
    assert 0 in dq.chunks[0]
    np.testing.assert_array_equal(qb.unflip(dq).compute(), qb.unflip(q))
    got = qb.cumprod(dq).compute()
    np.testing.assert_allclose(got, qb.cumprod(q), rtol=0, atol=4 * eps_of(dtype))


def test_empty_and_single_chunk_inputs():
    empty = da.zeros((0, 4), chunks=1)
    assert qb.normalize(empty).compute().shape == (0, 4)
    assert qb.to_matrix(empty).compute().shape == (0, 3, 3)
    assert qb.cumprod(empty).compute().shape == (0, 4)
    one = da.from_array(np.array([0.0, 0.0, 3.0, 4.0]))
    np.testing.assert_array_equal(qb.normalize(one).compute(), [0.0, 0.0, 0.6, 0.8])
    np.testing.assert_array_equal(qb.mean(one).compute(), qb.mean([0.0, 0.0, 3.0, 4.0]))


def test_wrappers_keep_the_numpy_path_and_the_function_identity():
    sig = inspect.signature(qb.slerp)
    assert list(sig.parameters) == ["q0", "q1", "t", "shortest"]
    assert sig.parameters["shortest"].kind is inspect.Parameter.KEYWORD_ONLY
    assert qb.slerp.__name__ == "slerp" and qb.slerp.__module__ == "quatbatch.interp"
    assert qb.nlerp.__wrapped__.__name__ == "nlerp"  # a wrapper around the NumPy function
    # slerp has a small-call path of its own: the wing's NumPy function is its general path
    assert qb.slerp.__wrapped__.__module__ == "quatbatch.interp"
    a, b = np.array([1.0, 0, 0, 0]), np.array([0.0, 0, 0, 1])
    half = [np.sqrt(0.5), 0, 0, np.sqrt(0.5)]
    np.testing.assert_allclose(qb.slerp.__wrapped__(a, b, 0.5), half, rtol=0, atol=1e-15)
    assert pickle.loads(pickle.dumps(qb.from_euler)) is qb.from_euler
    assert type(qb.normalize([1.0, 0, 0, 0])) is np.ndarray
    np.testing.assert_array_equal(qb.from_euler(angles=[0, 0, 0], seq="xyz"), [1.0, 0, 0, 0])
    with pytest.raises(TypeError, match="missing 1 required positional argument: 'q'"):
        qb.norm()


def test_import_does_not_import_dask():
    code = "import sys, quatbatch; print(any(m.split('.')[0] == 'dask' for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_broadcast_operand_errors_say_the_index_is_within_the_block():
    x = inputs(np.float64, seed=11)
    q = x["q"][:, :1].copy()
    q[42, 0] = 0.0
    dq = da.from_array(q, chunks=(30, 1, 4))  # broadcast against v's 10 columns
    match = r"zero-norm quaternion at index \(12, 0\) within its Dask block: rotating"
    with pytest.raises(ValueError, match=match):
        qb.rotate(dq, x["v"]).compute(scheduler="threads")


def test_unknown_chunk_sizes():
    q = inputs(np.float64, seed=12)["q"][:, 0]
    keep = q[:, 0] > 0
    dq = da.from_array(q, chunks=30)[da.from_array(keep, chunks=30)]
    assert np.isnan(dq.shape[0])
    np.testing.assert_array_equal(qb.normalize(dq).compute(), qb.normalize(q[keep]))
    np.testing.assert_array_equal(qb.multiply(dq, q[0]).compute(), qb.multiply(q[keep], q[0]))
    for func in (qb.cumprod, qb.unflip, qb.mean):
        with pytest.raises(
            ValueError, match=r"`q` to have known chunk sizes, got shape \(nan, 4\)"
        ):
            func(dq)
    np.testing.assert_array_equal(qb.unflip(dq.compute_chunk_sizes()).compute(), qb.unflip(q[keep]))


def test_out_is_refused_with_dask_input():
    q = da.from_array(np.tile([1.0, 0.0, 0.0, 0.0], (4, 1)), chunks=2)
    with pytest.raises(TypeError, match=r"`out=` takes a NumPy array"):
        qb.normalize(q, out=np.empty((4, 4)))


def test_every_dispatching_function_is_tested_here():
    """Every public function that takes Dask arrays (``dask_dispatch``) is in the cases above."""
    dispatching = {n for n in qb.__all__ if getattr(getattr(qb, n), "__wrapped__", None)}
    tested = {f.__name__ for f, _, _ in ROWS.values()} | {"cumprod", "unflip", "mean"}
    assert dispatching == tested


def test_the_wing_implements_every_declared_dask_function_and_no_other():
    # the declaration: the public names of quatbatch/__init__.pyi (each module loaded, so every
    # dask_dispatch decorator has run); the wing's tables (rows.CORES, scans.PHASES, mean)
    # must register an implementation for each decorated one, and for nothing else
    from quatbatch import _dispatch

    declared = {getattr(qb, name) for name in qb.__all__}
    importlib.import_module(_dispatch.WING)
    routed, implemented = _dispatch.routed(), _dispatch.implemented()
    assert sorted(f.__name__ for f in routed - declared) == []
    assert sorted(f.__name__ for f in routed ^ implemented) == []


def test_numpy_calls_leave_the_dask_wing_unimported():
    code = (
        "import sys, dask.array, numpy as np, quatbatch as qb\n"
        "qb.slerp(np.array([1.0, 0, 0, 0]), [0.0, 1, 0, 0], 0.5, shortest=False)\n"
        "print('quatbatch.dask' in sys.modules, qb.slerp.__wrapped__.__module__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "quatbatch.interp"]
