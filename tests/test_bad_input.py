"""Adversarial input to the core API: overlapping ``out=``, bad operands, degenerate keys and times.

* ``out=`` that overlaps an input other than as that input itself (a shifted
  view, one of its rows broadcast, a ``(..., 4)`` buffer under a ``(..., 3)``
  or ``(..., 3, 3)`` result) gives NumPy's answer: the input is read as it was
  before the call. Checked against references computed on copies, for 6 rows
  and for 10,000 (the parallel twin), in both dtypes.
* Every array argument of every public function refuses ``None``, strings,
  dicts, booleans, complex numbers, object arrays, ragged lists, 0-d and empty
  arrays (where a core shape is needed), datetime64, masked values and
  integers beyond 64 bits with a one-line ``TypeError``/``ValueError`` that
  names the argument; the small-call paths word it exactly as the general path.
* One zero-norm rule (``|q|^2 == 0`` in the dtype of ``q``, underflow
  included) for slerp and for the keys of ``sample``/``resample``/
  ``sample_tracks``/``reduce_keys``; NaN keys give NaN rows, never an error.
* Key times whose span overflows are refused by name; far (finite or infinite)
  query times clamp to the end keys; no NumPy warning escapes.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from conftest import EPS32, EPS64, random_quaternions, sign_align
from reference import conj, hamilton
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb
from quatbatch.tracks import sample_components


def eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


def scipy_rot(q):
    return Rotation.from_quat(np.asarray(q, float).reshape(-1, 4), scalar_first=True)


# --------------------------------------------------------------------------- out= overlapping


def _unary_refs():
    """Each out= function of one quaternion, and its reference computed in float64."""
    return {
        "normalize": (qb.normalize, lambda q: q / np.linalg.norm(q, axis=-1, keepdims=True), 4),
        "conjugate": (qb.conjugate, conj, 4),
        "inverse": (qb.inverse, lambda q: conj(q) / np.sum(q * q, axis=-1, keepdims=True), 4),
        "canonicalize": (qb.canonicalize, lambda q: np.where(q[:, :1] < 0, -q, q), 4),
        "to_matrix": (qb.to_matrix, lambda q: scipy_rot(q).as_matrix(), 9),
    }


def _unary_layouts(n, width):
    """(label, input view, out view) pairs on one buffer: out = (n, width) floats."""
    shape = (n, 3, 3) if width == 9 else (n, 4)

    def make(dtype):
        raw = np.zeros(width * n + 8, dtype)
        q4 = lambda lo: raw[lo : lo + 4 * n].reshape(n, 4)  # noqa: E731
        out = lambda lo: raw[lo : lo + width * n].reshape(shape)  # noqa: E731
        layouts = {
            "out one row ahead of q": (q4(0), out(4)),
            "out one row behind q": (q4(4), out(0)),
            "out shifted by one element": (q4(1), out(0)),
        }
        if width == 4:
            layouts["out is q (in place)"] = (q4(0), out(0))
        else:
            layouts["out starts at q"] = (q4(0), out(0))
            layouts["q at the end of out"] = (q4(width * n - 4 * n), out(0))
        return layouts

    return make


UNARY_CASES = [
    (name, layout)
    for name, (_, _, width) in _unary_refs().items()
    for layout in _unary_layouts(2, width)(np.float64)
]


@pytest.mark.parametrize("n", [6, 10_000], ids=["6 rows", "10000 rows (parallel twin)"])
@pytest.mark.parametrize(("name", "layout"), UNARY_CASES)
def test_out_overlapping_the_input_reads_the_input_as_it_was(name, layout, n, dtype):
    func, ref_of, width = _unary_refs()[name]
    q, out = _unary_layouts(n, width)(dtype)[layout]
    q[...] = random_quaternions(n, seed=7) * np.where(np.arange(n) % 2, 2.0, 0.5)[:, None]
    before = q.astype(np.float64)  # the input as the caller passed it
    got = func(q, out=out)
    assert got is out
    ref = ref_of(before)
    np.testing.assert_allclose(out, ref.reshape(out.shape), rtol=0, atol=16 * eps(dtype))


def _binary_layouts(n, dtype, core):
    """(label -> (a, b, out)) for multiply (core 4) and rotate (core 3, a = q, b = v)."""
    fresh_q = random_quaternions(n, seed=11).astype(dtype)
    fresh_v = np.random.default_rng(12).normal(size=(n, 3)).astype(dtype)
    buf = np.zeros((n + 1, core), dtype)
    buf[...] = (
        random_quaternions(n + 1, seed=13)
        if core == 4
        else np.random.default_rng(14).normal(size=(n + 1, 3))
    )
    other = fresh_q if core == 4 else fresh_v  # an operand of the result's shape, apart
    layouts = {
        "first operand a view one row behind out": (buf[:-1], other, buf[1:]),
        "second operand a view one row ahead of out": (fresh_q, buf[1:], buf[:-1]),
        "a row of out for every row": (buf[2], other, buf[:-1]),
        "a (1, core) row of out for every row": (buf[2:3], other, buf[:-1]),
        "a stride-0 broadcast of a row of out": (
            np.broadcast_to(buf[3], (n, core)),
            other,
            buf[:-1],
        ),
        "both operands are out (in place)": (buf[:-1], buf[:-1], buf[:-1]),
    }
    if core == 3:  # q (n, 4) and out (n, 3) in one buffer
        raw = np.zeros(4 * n + 3, dtype)
        q = raw[: 4 * n].reshape(n, 4)
        q[...] = fresh_q
        layouts = {
            "v a view one row ahead of out": (fresh_q, buf[1:], buf[:-1]),
            "v a row of out for every row": (fresh_q, buf[2], buf[:-1]),
            "v is out (in place)": (fresh_q, buf[:-1], buf[:-1]),
            "out inside the buffer of q": (q, fresh_v, raw[3 : 3 * n + 3].reshape(n, 3)),
            "q a stride-0 broadcast of a row inside out": (
                np.broadcast_to(raw[4:8], (n, 4)),
                fresh_v,
                raw[: 3 * n].reshape(n, 3),
            ),
        }
    return layouts


MULTIPLY_LAYOUTS = list(_binary_layouts(6, np.float64, 4))
ROTATE_LAYOUTS = list(_binary_layouts(6, np.float64, 3))


@pytest.mark.parametrize("n", [6, 10_000], ids=["6 rows", "10000 rows (parallel twin)"])
@pytest.mark.parametrize("layout", MULTIPLY_LAYOUTS)
def test_multiply_out_overlapping_an_operand_reads_it_as_it_was(layout, n, dtype):
    p, q, out = _binary_layouts(n, dtype, 4)[layout]
    ref = hamilton(p.astype(np.float64), q.astype(np.float64))  # before the call
    assert qb.multiply(p, q, out=out) is out
    np.testing.assert_allclose(out, ref, rtol=0, atol=8 * eps(dtype))


@pytest.mark.parametrize("n", [6, 10_000], ids=["6 rows", "10000 rows (parallel twin)"])
@pytest.mark.parametrize("layout", ROTATE_LAYOUTS)
def test_rotate_out_overlapping_an_operand_reads_it_as_it_was(layout, n, dtype):
    q, v, out = _binary_layouts(n, dtype, 3)[layout]
    q64, v64 = q.astype(np.float64), v.astype(np.float64)  # before the call
    ref = scipy_rot(q64).apply(np.tile(v64, (n, 1)) if v64.ndim == 1 else v64)
    assert qb.rotate(q, v, out=out) is out
    np.testing.assert_allclose(out, ref, rtol=0, atol=32 * eps(dtype))


def test_out_with_overlapping_rows_by_stride_tricks_is_refused():
    raw = np.zeros(16)
    rows = np.lib.stride_tricks.as_strided(raw, shape=(6, 4), strides=(8, 8))  # rows overlap
    q = random_quaternions(6, seed=3)
    for call in (
        lambda: qb.normalize(q, out=rows),
        lambda: qb.multiply(q, q, out=rows),
        lambda: qb.rotate(q, q[:, 1:], out=rows[:, :3]),
    ):
        with pytest.raises(ValueError, match=r"Expected `out` to be a writeable C-contiguous"):
            call()


# --------------------------------------------------------------------------- bad operands


Q = random_quaternions(3, seed=1)
P = random_quaternions(3, seed=2)
V = np.random.default_rng(3).normal(size=(3, 3))
M = scipy_rot(Q).as_matrix()
T = np.array([0.1, 0.5, 0.9])
TIMES = np.array([0.0, 1.0, 2.0])

#: (label, call, valid arguments, {argument: (kind, its name in messages)}). Kinds:
#: "core" (needs a trailing shape), "times" (key times), "param" (any shape: 0-d and
#: empty are valid), "ints" (parent indices), "optional" (a core array, None allowed).
CASES = [
    ("angle_between", qb.angle_between, {"p": P, "q": Q}, {"p": "core", "q": "core"}),
    ("angular_velocity", qb.angular_velocity, {"times": TIMES, "q": Q},
     {"times": "times", "q": "core"}),
    ("canonicalize", qb.canonicalize, {"q": Q}, {"q": "core"}),
    ("conjugate", qb.conjugate, {"q": Q}, {"q": "core"}),
    ("cumprod", qb.cumprod, {"q": Q}, {"q": "core"}),
    ("forward_kinematics", qb.forward_kinematics,
     {"local_rotations": np.stack([Q, P]), "parents": np.array([-1, 0, 1]), "offsets": V,
      "root_positions": V[:2]},
     {"local_rotations": "core", "parents": "ints", "offsets": "core",
      "root_positions": "optional"}),
    ("from_axis_angle", qb.from_axis_angle, {"axis": V, "angle": T},
     {"axis": "core", "angle": "param"}),
    ("from_euler", lambda angles: qb.from_euler(angles, "xyz"), {"angles": V},
     {"angles": "core"}),
    ("from_matrix", qb.from_matrix, {"m": M}, {"m": "core"}),
    ("from_rotvec", qb.from_rotvec, {"r": V}, {"r": "core"}),
    ("from_xyzw", qb.from_xyzw, {"a": Q}, {"a": "core"}),
    ("integrate_angular_velocity", qb.integrate_angular_velocity,
     {"q0": Q[0], "omega": V, "dt": T}, {"q0": "core", "omega": "core", "dt": "param"}),
    ("inverse", qb.inverse, {"q": Q}, {"q": "core"}),
    ("mean", qb.mean, {"q": Q, "weights": T}, {"q": "core", "weights": "optional param"}),
    ("multiply", qb.multiply, {"p": P, "q": Q}, {"p": "core", "q": "core"}),
    ("nlerp", qb.nlerp, {"q0": P, "q1": Q, "t": T}, {"q0": "core", "q1": "core", "t": "param"}),
    ("norm", qb.norm, {"q": Q}, {"q": "core"}),
    ("normalize", qb.normalize, {"q": Q}, {"q": "core"}),
    ("power", qb.power, {"q": Q, "t": T}, {"q": "core", "t": "param"}),
    ("reduce_keys", lambda times, values: qb.reduce_keys(times, values, 0.01),
     {"times": TIMES, "values": Q}, {"times": "times", "values": "core"}),
    ("resample", lambda times, values, t: qb.resample(times, values, t=t),
     {"times": TIMES, "values": Q, "t": T}, {"times": "times", "values": "core", "t": "times"}),
    ("rotate", qb.rotate, {"q": Q, "v": V}, {"q": "core", "v": "core"}),
    ("sample", qb.sample, {"times": TIMES, "values": Q, "t": T},
     {"times": "times", "values": "core", "t": "param"}),
    ("sample cubic",
     lambda in_tangents, out_tangents: qb.sample(
         TIMES, Q, T, interpolation="cubic", in_tangents=in_tangents, out_tangents=out_tangents),
     {"in_tangents": P, "out_tangents": P}, {"in_tangents": "core", "out_tangents": "core"}),
    ("sample_tracks", lambda times, values, t: qb.sample_tracks([(times, values)], t),
     {"times": TIMES, "values": Q, "t": T}, {"times": "times", "values": "core", "t": "param"}),
    ("sample_components", sample_components, {"times": TIMES, "values": V, "t": T},
     {"times": "times", "values": "core", "t": "param"}),
    ("slerp", qb.slerp, {"q0": P, "q1": Q, "t": T}, {"q0": "core", "q1": "core", "t": "param"}),
    ("to_axis_angle", qb.to_axis_angle, {"q": Q}, {"q": "core"}),
    ("to_euler", lambda q: qb.to_euler(q, "xyz"), {"q": Q}, {"q": "core"}),
    ("to_matrix", qb.to_matrix, {"q": Q}, {"q": "core"}),
    ("to_rotvec", qb.to_rotvec, {"q": Q}, {"q": "core"}),
    ("to_scipy", qb.to_scipy, {"q": Q}, {"q": "core"}),
    ("to_xyzw", qb.to_xyzw, {"q": Q}, {"q": "core"}),
    ("unflip", qb.unflip, {"q": Q}, {"q": "core"}),
    ("unwrap_euler", lambda angles: qb.unwrap_euler(angles, "xyz"), {"angles": V},
     {"angles": "core"}),
]  # fmt: skip

#: The name each argument has in the messages (where it is not the parameter's own).
MESSAGE_NAME = {
    ("sample_tracks", "times"): "tracks[0][0]",
    ("sample_tracks", "values"): "tracks[0][1]",
}


def _masked(a):
    mask = np.zeros(np.shape(a), bool)
    mask.flat[0] = True
    return np.ma.masked_array(a, mask=mask)


#: (bad value maker, expected error, message pattern with {name}).
REAL = r"Expected `{name}` to be an array of real numbers, got "
BAD = {
    "None": (lambda a: None, TypeError, REAL + "None"),
    "a string": (lambda a: "abc", TypeError, REAL + r"dtype <U3"),
    "a dict": (lambda a: {}, TypeError, REAL + "dict"),
    "a bool": (lambda a: True, TypeError, REAL + "dtype bool"),
    "a bool array": (lambda a: np.ones(np.shape(a), bool), TypeError, REAL + "dtype bool"),
    "a complex": (lambda a: 1j, TypeError, REAL + "dtype complex128"),
    "an object array": (lambda a: np.asarray(a, dtype=object), TypeError, REAL + "dtype object"),
    "a ragged list": (
        lambda a: [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0]],
        ValueError,
        r"Expected `{name}` to be a rectangular array of numbers",
    ),
    "a 0-d array": (lambda a: np.asarray(a).ravel()[:1].reshape(()), ValueError, r"`{name}`"),
    "an empty array": (lambda a: np.asarray(a).ravel()[:0], ValueError, r"`{name}`"),
    "a datetime64 array": (
        lambda a: np.zeros(np.shape(a), "datetime64[s]"),
        TypeError,
        REAL + r"dtype datetime64\[s\]",
    ),
    "a masked array with a masked value": (
        _masked,
        ValueError,
        r"Expected `{name}` to have no masked values, got 1 of \d+ masked",
    ),
    "a huge int": (
        lambda a: 10**30,
        TypeError,
        REAL + "(an integer beyond the 64-bit range|dtype object)",
    ),
    "a list of huge ints": (
        lambda a: np.full(np.shape(a), 10**30, dtype=object).tolist(),
        TypeError,
        REAL + "(an integer beyond the 64-bit range|dtype object)",
    ),
}

#: Kinds for which a bad value is valid input (skipped): 0-d and empty parameters
#: broadcast; None is "not given" for an optional argument.
VALID = {
    "param": {"a 0-d array", "an empty array"},
    "optional param": {"a 0-d array", "an empty array", "None"},
    "optional": {"None"},
}
#: Parent indices are integers: their type errors say so (in kinematics' words).
INTS = r"Expected `{name}` to be an array of integers, got "


def _cases():
    for label, call, args, kinds in CASES:
        for arg, kind in kinds.items():
            for bad in BAD:
                if bad not in VALID.get(kind, ()):
                    yield pytest.param(label, call, args, arg, bad, id=f"{label}-{arg}-{bad}")


@pytest.mark.parametrize(("label", "call", "args", "arg", "bad"), list(_cases()))
def test_every_argument_refuses_bad_values_in_one_line_naming_it(label, call, args, arg, bad):
    make, error, pattern = BAD[bad]
    name = MESSAGE_NAME.get((label, arg), arg)
    if arg == "parents" and error is TypeError:
        pattern = INTS
    if bad == "None" and (label, arg) in {
        ("forward_kinematics", "offsets"),
        ("sample cubic", "in_tangents"),
        ("sample cubic", "out_tangents"),
        ("resample", "t"),
    }:  # None is "not given" there, and that is refused by name
        error, pattern = ValueError, r"`{name}`"
    kwargs = dict(args, **{arg: make(args[arg])})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no NumPy warning on the way
        with pytest.raises(error) as info:
            call(**kwargs)
    message = str(info.value)
    assert "\n" not in message
    assert type(info.value) is error  # not a subclass (Numba's TypingError is a TypeError)
    assert re.search(pattern.format(name=re.escape(name)), message), message


def test_a_masked_array_without_masked_values_is_its_data():
    m = np.ma.masked_array(Q, mask=np.zeros(Q.shape, bool))
    np.testing.assert_allclose(qb.multiply(m, P), hamilton(Q, P), atol=4 * EPS64)
    np.testing.assert_allclose(qb.rotate(m, V), scipy_rot(Q).apply(V), atol=8 * EPS64)


def test_identity_takes_sizes_and_refuses_anything_else_by_name():
    assert qb.identity([2]).shape == (2, 4) and qb.identity(np.int64(3)).shape == (3, 4)
    np.testing.assert_array_equal(qb.identity((2, 1)), np.tile([1.0, 0.0, 0.0, 0.0], (2, 1, 1)))
    for bad in (None, "ab", 1j, np.nan, True, (2.0,), {}):
        with pytest.raises(TypeError, match=r"Expected `shape` to be an int or a tuple of ints"):
            qb.identity(bad)
    for bad in (-1, (2, -1)):
        with pytest.raises(ValueError, match=r"Expected `shape` to have no negative size"):
            qb.identity(bad)


SMALL_CALLS = {
    "multiply": (qb.multiply, {"p": P, "q": Q}),
    "rotate": (qb.rotate, {"q": Q, "v": V}),
    "to_matrix": (qb.to_matrix, {"q": Q}),
    "from_euler": (lambda angles: qb.from_euler(angles, "xyz"), {"angles": V}),
    "slerp": (lambda q0, q1, t=0.3: qb.slerp(q0, q1, t), {"q0": P, "q1": Q, "t": 0.3}),
}
GENERAL = {
    "multiply": qb.multiply.__wrapped__,
    "rotate": qb.rotate.__wrapped__,
    "to_matrix": qb.to_matrix.__wrapped__,
    "from_euler": lambda angles: qb.from_euler.__wrapped__(angles, "xyz"),
    "slerp": lambda q0, q1, t=0.3: qb.slerp.__wrapped__(q0, q1, t),
}


def _message(call):
    with pytest.raises((ValueError, TypeError)) as info:
        call()
    return type(info.value), str(info.value)


@pytest.mark.parametrize("rows", ["(n, core)", "(core,)"])
@pytest.mark.parametrize("bad", list(BAD))
@pytest.mark.parametrize("name", list(SMALL_CALLS))
def test_small_call_paths_refuse_bad_operands_with_the_general_paths_words(name, bad, rows):
    fast, args = SMALL_CALLS[name]
    make = BAD[bad][0]
    for arg in args:
        kwargs = {a: (v[0] if rows == "(core,)" and a != "t" else v) for a, v in args.items()}
        kwargs[arg] = make(kwargs[arg])
        if arg == "t" and bad in VALID["param"]:
            continue
        got = _message(lambda kw=kwargs: fast(**kw))
        want = _message(lambda kw=kwargs: GENERAL[name](**kw))
        assert got == want
        assert f"`{arg}`" in got[1]


# --------------------------------------------------------------------------- zero norms, times


@pytest.mark.parametrize(("dtype", "tiny"), [(np.float64, 1e-200), (np.float32, 1e-23)])
@pytest.mark.parametrize("interpolation", ["linear", "step", "squad"])
def test_keys_whose_squared_norm_underflows_are_zero_for_sample_as_for_slerp(
    dtype, tiny, interpolation
):
    keys = random_quaternions(5, seed=21).astype(dtype)
    keys[2] *= dtype(tiny)  # |q|^2 underflows to 0 in the dtype: no direction
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    with pytest.raises(ValueError, match=r"`q1` has a zero-norm quaternion"):
        qb.slerp(keys[1], keys[2], 0.5)
    zero = r"`values` has a zero-norm quaternion at index \(2,\): a key must be a rotation"
    with pytest.raises(ValueError, match=zero):
        qb.sample(times, keys, [0.5], interpolation=interpolation)
    with pytest.raises(ValueError, match=zero):
        qb.resample(times, keys, fps=2.0, interpolation=interpolation)
    with pytest.raises(ValueError, match=zero):
        qb.reduce_keys(times, keys, 0.1)
    with pytest.raises(ValueError, match=r"`tracks\[0\]\[1\]` has a zero-norm quaternion"):
        qb.sample_tracks([(times, keys)], [0.5], interpolation=interpolation)
    with pytest.raises(ValueError, match=zero.replace(r"\(2,\)", r"\(2, 1\)")):
        # two tracks sharing the key times: the index names the key and the track
        qb.sample(times, np.stack([keys * 0 + 1, keys], axis=1), [0.5], interpolation=interpolation)


@pytest.mark.parametrize(("dtype", "small"), [(np.float64, 1e-150), (np.float32, 1e-18)])
def test_small_keys_with_a_representable_squared_norm_are_rotations(dtype, small):
    keys = random_quaternions(3, seed=22)
    scaled = (keys * small).astype(dtype)
    t = [0.25, 0.5, 1.5]
    got = qb.sample([0.0, 1.0, 2.0], scaled, t)
    ref = Slerp([0.0, 1.0, 2.0], scipy_rot(keys))(t).as_quat(scalar_first=True)
    np.testing.assert_allclose(sign_align(got.astype(float), ref), ref, atol=16 * eps(dtype))
    mid = qb.slerp(scaled[0], scaled[1], 0.5)
    np.testing.assert_allclose(sign_align(mid[None].astype(float), ref[1:2])[0], ref[1],
                               atol=16 * eps(dtype))  # fmt: skip


def test_nan_keys_give_nan_rows_and_never_raise():
    keys = random_quaternions(4, seed=23)
    keys[1, 2] = np.nan
    t = [0.5, 1.5, 2.5]  # segments touching key 1, then the last one
    for interpolation in ("linear", "step"):
        got = qb.sample([0.0, 1.0, 2.0, 3.0], keys, t, interpolation=interpolation)
        assert np.isnan(got[1]).all()
        ref = Slerp([2.0, 3.0], scipy_rot(keys[2:]))(2.5).as_quat(scalar_first=True)
        if interpolation == "linear":
            np.testing.assert_allclose(sign_align(got[2:], ref[None])[0], ref, atol=8 * EPS64)
    assert np.isnan(qb.slerp(keys[1], keys[2], 0.5)).all()


@pytest.mark.filterwarnings("error")
def test_a_zero_norm_error_among_huge_quaternions_raises_no_overflow_warning():
    q = np.array([[1e200, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"zero-norm quaternion at index \(1,\)"):
        qb.normalize(q)
    with pytest.raises(ValueError, match=r"`values` has a zero-norm quaternion at index \(1,\)"):
        qb.sample([0.0, 1.0], q, [0.5])


@pytest.mark.filterwarnings("error")
def test_key_times_whose_span_overflows_are_refused_by_name():
    keys = random_quaternions(3, seed=24)
    times = [-1.7e308, 0.0, 1.7e308]  # finite, increasing; times[-1] - times[0] is inf
    span = r"Expected `{}` to span a finite interval, got .* \(the difference overflows\)"
    for call, name in (
        (lambda: qb.sample(times, keys, [0.0]), "times"),
        (lambda: qb.resample(times, keys, fps=30.0), "times"),
        (lambda: qb.resample([0.0, 1.0, 2.0], keys, t=times), "t"),
        (lambda: qb.sample_tracks([(times, keys)], [0.0]), r"tracks\[0\]\[0\]"),
        (lambda: sample_components(times, np.eye(3), [0.0]), "times"),
        (lambda: qb.reduce_keys(times, keys, 0.1), "times"),
    ):
        with pytest.raises(ValueError, match=span.format(name)):
            call()


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("interpolation", ["linear", "step", "squad", "cubic"])
def test_far_query_times_clamp_to_the_end_keys_without_overflow(interpolation):
    keys = random_quaternions(3, seed=25)
    times = [-8e307, 0.0, 8e307]  # the largest span that is finite: 1.6e308
    far = [-1.7e308, -np.inf, 1.7e308, np.inf, np.nan]
    tangents = {}
    if interpolation == "cubic":
        tangents = {"in_tangents": np.zeros_like(keys), "out_tangents": np.zeros_like(keys)}
    got = qb.sample(times, keys, far, interpolation=interpolation, **tangents)
    unit = keys / np.linalg.norm(keys, axis=1, keepdims=True)
    np.testing.assert_allclose(got[[0, 1]], unit[[0, 0]], rtol=0, atol=2 * EPS64)
    np.testing.assert_allclose(got[[2, 3]], unit[[2, 2]], rtol=0, atol=2 * EPS64)
    assert np.isnan(got[4]).all()
    # inside the keys, offsets are at most the span: the middle of the second segment
    mid = qb.sample(times, keys, [4e307], interpolation="linear")
    ref = Slerp([0.0, 1.0], scipy_rot(keys[1:]))(0.5).as_quat(scalar_first=True)
    np.testing.assert_allclose(sign_align(mid, ref[None])[0], ref, atol=8 * EPS64)
    comp = sample_components(times, np.eye(3), [-1.7e308, 4e307, 1.7e308])
    np.testing.assert_array_equal(comp, [[1.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])


@pytest.mark.filterwarnings("error")
def test_resample_to_more_frames_than_an_array_holds_is_refused_by_name():
    keys = random_quaternions(2, seed=26)
    for times, fps in (([0.0, 1e308], 30.0), ([0.0, 1e20], 30.0), ([0.0, 1.0], 1e300)):
        with pytest.raises(ValueError, match=r"`fps`=.* frames\."):
            qb.resample(times, keys, fps=fps)


@pytest.mark.filterwarnings("error")
def test_cubic_over_a_huge_interval_is_the_normalized_spline():
    # the tangent terms are the interval (1e300) times the tangents: their squared norm
    # overflows unless the blend is scaled first; the normalized spline is finite
    keys = random_quaternions(2, seed=27)
    into, out_of = random_quaternions(2, seed=28), random_quaternions(2, seed=29)
    t = np.array([1e299, 5e299])
    got = qb.sample([0.0, 1e300], keys, t, interpolation="cubic",
                    in_tangents=into, out_tangents=out_of)  # fmt: skip
    u = (t / 1e300)[:, None]
    d = 1e300  # glTF's Hermite form divided by d (the same direction): no overflow
    blend = (
        (2 * u**3 - 3 * u**2 + 1) / d * keys[0]
        + (u**3 - 2 * u**2 + u) * out_of[0]
        + (3 * u**2 - 2 * u**3) / d * keys[1]
        + (u**3 - u**2) * into[1]
    )
    ref = blend / np.linalg.norm(blend, axis=1, keepdims=True)
    np.testing.assert_allclose(got, ref, rtol=0, atol=8 * EPS64)
