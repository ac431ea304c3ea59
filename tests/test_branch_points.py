"""Accuracy on both sides of every branch point in the kernels, against 50-digit mpmath.

Where a kernel changes formula at a threshold, an error in the threshold is
invisible to tests that draw their inputs far from it, and absolute
tolerances do not see a relative error in a small component. So each branch
point below is tested on a dense grid on both sides of it: a geometric grid
from threshold/100 to threshold*100 (or the decades the branch spans) and the
float neighbours of the threshold itself (1 to 3 ulp either side), in float64
and float32, against the exact value of the same function of the same float
inputs. Errors are per component, in ulp of that component (``|got - exact| /
ulp(exact)`` in the output dtype): a formula used where it is less accurate
shows as many ulp on the rows between the right and the wrong threshold.

The branch points (kernel: branch, where):

- from_rotvec: the series of sin(t/2)/t below 1e-3 rad (scalar.from_rotvec);
- to_rotvec, to_axis_angle, power, angle_between: the zero vector part (an
  exact-zero select), and vector_norm's rescaling of |v|^2 <= 1e-290 or
  >= 1e290, float32 1e-30 and 1e30 (scalar.half_angle, vector_norm, power;
  convert.to_axis_angle), tested over every scale from subnormal |v|^2 to its
  overflow;
- from_axis_angle: a zero axis is no rotation (convert.from_axis_angle);
- slerp: coincident ends (sin th == 0) take the linear weights
  (scalar.slerp_eval);
- vmath.sincos: sin x = x below 1e-8 (float32 2**-12); the fast range 2**26
  (float32 2**17), beyond which the rows take the libm pass;
- vmath.atan2: the pi/4 offset above 0.66 (float32 tan(pi/8)), the swap at
  |y| = |x|;
- to_euler: the gimbal-lock band of 1e-7 rad (euler.to_angles);
- from_matrix: Shepperd's pivot, the largest of the trace and the diagonal
  (scalar.from_matrix).

Some have no accuracy signature and are pinned by what they do. The fast
sine and cosine stay within 1 ulp well beyond their cut-off (float64 0.74 ulp
measured up to 2**38, float32 0.9 ulp up to 2**21 at the floats nearest to
multiples of pi/2), so which rows take the libm pass is checked by watching
the rare kernels run, and the float32 values only show a cut-off moved past
2**21. from_matrix's pivot only has to be one of the large components (any
pivot of at least 1/2 is as accurate: ``tr > 0`` would do), so its test
crosses every tie between components and holds the documented 4 eps
absolute bound (the matrix's own rounding is absolute). atan2's halving
above 1 only guards against overflow (it is exact), and vector_norm's upper
threshold can move up freely (an overflowed |v|^2 is inf, which is rescaled).
Run with ``-s`` for the table of measured maxima.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from test_accuracy import (
    M,
    mp_angle,
    mp_from_euler,
    mp_from_rotvec,
    mp_matrix,
    mp_mul,
    mp_q,
    mp_rotvec,
    mp_slerp,
    mp_unit,
)

import quatbatch as qb
from quatbatch.kernels import convert as kc
from quatbatch.kernels import euler as ke
from quatbatch.kernels import interp as ki
from quatbatch.kernels import vmath as vm

mpmath = pytest.importorskip("mpmath")
mp = mpmath.mp

DTYPES = [np.float64, np.float32]
IDS = ["f64", "f32"]
FIGURES: dict[str, tuple[float, float]] = {}


@pytest.fixture(autouse=True)
def _fifty_digits():
    with mp.workdps(50):
        yield


def by_dtype(dtype, f64, f32):
    return f64 if dtype == np.float64 else f32


# --------------------------------------------------------------------------- helpers


def around(threshold, dtype, n=120, decades=2.0):
    """``threshold / 10**decades`` .. ``threshold * 10**decades`` (geometric, ``n`` points)
    and the float neighbours of ``threshold`` in ``dtype`` (1, 2, 3 ulp either side)."""
    t = dtype(threshold)
    near = [t]
    lo = hi = t
    for _ in range(3):
        lo = np.nextafter(lo, dtype(0))
        hi = np.nextafter(hi, dtype(np.inf))
        near += [lo, hi]
    grid = np.geomspace(threshold / 10**decades, threshold * 10**decades, n).astype(dtype)
    return np.unique(np.concatenate([grid, np.array(near, dtype)]))


def unit_vectors(n, seed):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def ulp_errors(got, exact, dtype):
    """``|got - exact|`` in ulp of ``exact`` (in ``dtype``), per component.

    ``exact`` is a list of rows of mpmath numbers. A component that is not
    finite, or non-zero where the exact value is 0, counts as inf.
    """
    fi = np.finfo(dtype)
    g = np.asarray(got, dtype=np.float64).reshape(len(exact), -1)
    out = np.empty(g.shape)
    for i, row in enumerate(exact):
        for j, e in enumerate(row):
            v = float(g[i, j])
            if not np.isfinite(v):
                out[i, j] = np.inf
            elif e == 0:
                out[i, j] = 0.0 if v == 0.0 else np.inf
            else:
                exp = max(int(mp.floor(mp.log(abs(e), 2))), fi.minexp)
                out[i, j] = float(abs(mp.mpf(v) - e) / mp.ldexp(1, exp - fi.nmant))
    return out


def check_ulps(name, got, exact, dtype, bound, inputs):
    """Every component within ``bound`` ulp; a failure names the row, its input and values."""
    err = ulp_errors(got, exact, dtype)
    worst = float(err.max()) if err.size else 0.0
    FIGURES[f"{name} {np.dtype(dtype).name}"] = (worst, bound)
    if not worst <= bound:
        i = int(np.unravel_index(np.argmax(err), err.shape)[0])
        raise AssertionError(
            f"{name} ({np.dtype(dtype).name}): {worst:.4g} ulp > {bound} ulp at row {i}, "
            f"input {np.asarray(inputs[i]).tolist()}, got {np.asarray(got[i]).tolist()}, "
            f"exact {[float(e) for e in exact[i]]}"
        )


def mp_sign(q):
    """The canonical sign of a quaternion (w > 0, or the first non-zero of x, y, z > 0)."""
    first = next((c for c in q if c != 0), mp.mpf(1))
    return 1 if first > 0 else -1


def mp_power(q, t):
    """``q^t`` of the rotation of ``q`` (canonical sign), exact for the float inputs."""
    w, x, y, z = mp_unit(mp_q(q))
    s = mp.sqrt(x * x + y * y + z * z)
    if s == 0:
        return [mp.mpf(1), mp.mpf(0), mp.mpf(0), mp.mpf(0)]
    h = M(t) * mp.atan2(s, abs(w))
    k = mp.sin(h) / s * mp_sign([w, x, y, z])
    return [mp.cos(h), k * x, k * y, k * z]


def mp_axis_angle(q):
    """Unit axis (canonical sign; (1, 0, 0) for no rotation) and angle in [0, pi]."""
    w, x, y, z = mp_q(q)
    s = mp.sqrt(x * x + y * y + z * z)
    if s == 0:
        return [mp.mpf(1), mp.mpf(0), mp.mpf(0)], mp.mpf(0)
    f = mp_sign([w, x, y, z]) / s
    return [f * x, f * y, f * z], mp_angle([w, x, y, z])


# --------------------------------------------------------------------------- from_rotvec


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_from_rotvec_on_both_sides_of_its_series_threshold(dtype):
    # sin(t/2)/t = 1/2 - t^2/48 + t^4/3840 below 1e-3 rad (the dropped term is 1e-22
    # relative there); the series moved up to 5e-2 is off by 5e-14 relative near 0.03
    theta = around(1e-3, dtype)
    r = theta[:, None] * unit_vectors(len(theta), seed=1)
    # and the threshold's neighbours themselves, on a coordinate axis (|r| is exact there)
    near = around(1e-3, dtype, n=0)
    axis = np.eye(3)[np.arange(len(near)) % 3]
    r = np.concatenate([r, near[:, None] * axis]).astype(dtype)
    got = qb.from_rotvec(r)
    assert got.dtype == dtype
    exact = [mp_from_rotvec([M(c) for c in row]) for row in r]
    check_ulps("from_rotvec series 1e-3", got, exact, dtype, 2.0, r)


# --------------------------------------------------------------------------- |v| near 0


def small_angle_quaternions(dtype, seed):
    """Unit rotations by 1e-300 .. 1 rad (float32: 1e-40 ..), random axes, rounded to ``dtype``;
    plus no rotation at all (both signs of w, and w = 2) and the smallest subnormal x."""
    tiny = np.finfo(dtype).smallest_subnormal
    lo = by_dtype(dtype, 1e-300, 1e-40)
    angle = np.geomspace(lo, 1.0, 160)
    axes = unit_vectors(len(angle), seed)
    rows = []
    for a, n in zip(angle, axes):
        h = M(a) / 2
        rows.append([float(mp.cos(h))] + [float(mp.sin(h) * M(c)) for c in n])
    rows += [[1, 0, 0, 0], [-1, 0, 0, 0], [2, 0, 0, 0], [1, tiny, 0, 0], [-1, 0, -tiny, 0]]
    return np.array(rows).astype(dtype)


def rescaled_quaternions(dtype, seed):
    """Rotations by 0.2 .. 1.2 rad scaled to every |v| from where |v|^2 is subnormal to where
    it overflows (|q|^2 stays above 0: its underflow is the zero-norm error), densest on
    both sides of vector_norm's rescaling thresholds (|v|^2 = 1e-290 and 1e290; float32
    1e-30 and 1e30); plus |v|^2 on the float neighbours of each threshold."""
    rng = np.random.default_rng(seed)
    lo, hi = by_dtype(dtype, (1e-290, 1e290), (1e-30, 1e30))
    small, big = by_dtype(dtype, (1e-160, 1e160), (1e-22, 1e19))
    fi = np.finfo(dtype)
    norms = np.concatenate([
        np.geomspace(small, big, 200),
        np.geomspace(np.sqrt(lo) / 100, np.sqrt(lo) * 100, 40),
        np.geomspace(np.sqrt(hi) / 100, np.sqrt(hi) * 100, 40),
        np.geomspace(small, 10 * np.sqrt(fi.tiny), 40),  # |v|^2 subnormal
        np.geomspace(np.sqrt(fi.max) / 10, big, 20),  # |v|^2 overflows
    ])  # fmt: skip
    angle = rng.uniform(0.2, 1.2, len(norms))
    axes = unit_vectors(len(norms), seed + 1)
    rows = []
    for s, a, n in zip(norms, angle, axes):
        h = M(a) / 2
        f = M(s) / mp.sin(h)  # |v| = s
        rows.append([float(f * mp.cos(h))] + [float(f * mp.sin(h) * M(c)) for c in n])
    q = np.array(rows).astype(dtype)
    # one component whose square is the threshold's neighbours (x^2 rounds to either side)
    for t in (lo, hi):
        x = dtype(np.sqrt(t))
        for k in range(-4, 5):
            xk = x
            for _ in range(abs(k)):
                xk = np.nextafter(xk, dtype(np.inf) if k > 0 else dtype(0))
            q = np.concatenate([q, np.array([[2 * xk, xk, 0, 0]], dtype)])
    return q


def rotation_families(dtype):
    return np.concatenate([small_angle_quaternions(dtype, 2), rescaled_quaternions(dtype, 3)])


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_to_rotvec_near_zero_and_across_the_rescaling(dtype):
    q = rotation_families(dtype)
    got = qb.to_rotvec(q)
    assert got.dtype == dtype
    exact = [mp_rotvec(mp_unit(mp_q(row))) for row in q]
    check_ulps("to_rotvec |v| near 0, rescale", got, exact, dtype, 3.0, q)


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_to_axis_angle_near_zero_and_across_the_rescaling(dtype):
    q = rotation_families(dtype)
    axis, angle = qb.to_axis_angle(q)
    refs = [mp_axis_angle(row) for row in q]
    check_ulps("to_axis_angle angle", angle, [[b] for _, b in refs], dtype, 2.0, q)
    # the axis where |v| is a normal number (a subnormal |v|: see the test below)
    normal = np.array([float(mp.sqrt(sum(M(c) ** 2 for c in row[1:]))) for row in q])
    normal = (normal == 0) | (normal >= np.finfo(dtype).tiny)
    refs = [a for (a, _), keep in zip(refs, normal) if keep]
    check_ulps("to_axis_angle axis", axis[normal], refs, dtype, 2.0, q[normal])


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_to_axis_angle_axis_of_a_subnormal_rotation(dtype):
    tiny = np.finfo(dtype).smallest_subnormal
    q = np.array([[1.0, 0.0, 0.0, 0.0]] * 2, dtype)
    q[0, 1:3] = 3001 * tiny, 4001 * tiny
    q[1, 1:4] = 2e4 * tiny, -1e4 * tiny, 3e4 * tiny
    axis, _ = qb.to_axis_angle(q)
    check_ulps("to_axis_angle axis, subnormal |v|", axis, [mp_axis_angle(r)[0] for r in q],
               dtype, 2.0, q)  # fmt: skip


@pytest.mark.parametrize("t", [0.5, 1.5, -0.75])
@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_power_near_zero_and_across_the_rescaling(dtype, t):
    # |t half| <= 0.9 on every row: cos stays away from 0, so each component is well
    # conditioned (the product t * half is rounded once)
    q = rotation_families(dtype)
    got = qb.power(q, dtype(t))
    assert got.dtype == dtype
    exact = [mp_power(row, dtype(t)) for row in q]
    check_ulps(f"power t={t}", got, exact, dtype, 4.0, q)


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_angle_between_near_zero_and_across_the_rescaling(dtype):
    # from the identity and from a basis half turn: p^-1 q is exact there, so the
    # angle of the float inputs is known to full relative accuracy
    q = rotation_families(dtype)
    for p in ([1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]):
        got = qb.angle_between(np.array(p, dtype), q)
        pc = [M(p[0]), -M(p[1]), -M(p[2]), -M(p[3])]
        exact = [[mp_angle(mp_mul(pc, mp_q(row)))] for row in q]
        check_ulps(f"angle_between from {p}", got, exact, dtype, 2.0, q)


# --------------------------------------------------------------------------- from_axis_angle


def mp_from_axis_angle(axis, angle):
    n = mp.sqrt(sum(M(c) ** 2 for c in axis))
    if n == 0:
        return [mp.mpf(1), mp.mpf(0), mp.mpf(0), mp.mpf(0)]
    h = M(angle) / 2
    return [mp.cos(h)] + [mp.sin(h) * M(c) / n for c in axis]


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_from_axis_angle_on_both_sides_of_the_zero_axis(dtype):
    # a zero axis is no rotation; any other axis is a direction, however short or long
    # (within the range where its squared norm is a normal number)
    rng = np.random.default_rng(4)
    top = by_dtype(dtype, 1e150, 1e18)
    norms = np.geomspace(1.0 / top, top, 150)
    axis = unit_vectors(len(norms), 5) * norms[:, None]
    axis = np.concatenate([axis, np.zeros((3, 3))]).astype(dtype)
    angle = rng.uniform(-3.0, 3.0, len(axis)).astype(dtype)
    got = qb.from_axis_angle(axis, angle)
    exact = [mp_from_axis_angle(a, b) for a, b in zip(axis, angle)]
    check_ulps("from_axis_angle |axis| near 0", got, exact, dtype, 3.0, axis)


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_from_axis_angle_of_axes_whose_squared_norm_leaves_the_range(dtype):
    scales = by_dtype(dtype, [1e-162, 1e160], [1e-21, 1e20])
    axis = np.array([[s, s, 0.0] for s in scales], dtype)
    got = qb.from_axis_angle(axis, dtype(1.0))
    exact = [mp_from_axis_angle(a, dtype(1.0)) for a in axis]
    check_ulps("from_axis_angle tiny and huge axes", got, exact, dtype, 2.0, axis)


# --------------------------------------------------------------------------- slerp


def near_pairs(dtype, seed):
    """Unit ``a`` (every |component| >= 0.2, so no component of the result cancels) and
    ``b`` = ``a`` turned by 1e-15 .. 0.1 rad (float32: 3e-7 ..); plus ``b == a`` exactly
    and ``b`` one ulp from ``a`` in one component."""
    rng = np.random.default_rng(seed)
    lo = by_dtype(dtype, 1e-15, 3e-7)
    sep = np.geomspace(lo, 0.1, 100)
    axes = unit_vectors(len(sep), seed + 1)
    a_rows, b_rows = [], []
    for d, n in zip(sep, axes):
        while True:
            a = rng.normal(size=4)
            a /= np.linalg.norm(a)
            if np.all(np.abs(a) >= 0.2):
                break
        a = a.astype(dtype)
        h = M(d) / 2
        b = mp_mul(mp_q(a), [mp.cos(h)] + [mp.sin(h) * M(c) for c in n])
        a_rows.append(a)
        b_rows.append([float(c) for c in b])
    a = np.array(a_rows, dtype)
    b = np.array(b_rows).astype(dtype)
    same = a[:3].copy()
    bumped = same.copy()
    bumped[:, 1] = np.nextafter(bumped[:, 1], dtype(np.inf))
    return np.concatenate([a, same, same]), np.concatenate([b, same, bumped])


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_slerp_on_both_sides_of_coincident_ends(dtype):
    # linear weights only where sin(th) is exactly 0; any larger cut-off is off by
    # th^2 t (1 - t) / 6 relative (1e-7 at th = 1e-3)
    a, b = near_pairs(dtype, 6)
    for t in (0.25, 0.5, 0.8):
        got = qb.slerp(a, b, dtype(t))
        assert got.dtype == dtype
        exact = [mp_slerp(mp_q(p), mp_q(q), M(dtype(t))) for p, q in zip(a, b)]
        check_ulps(f"slerp near-parallel t={t}", got, exact, dtype, 4.0, np.hstack([a, b]))


# --------------------------------------------------------------------------- vmath sincos


def near_multiples(lo, hi, dtype, bins=8, per_bin=25):
    """Floats in [lo, hi] nearest to multiples of pi/2: in float32 the ``per_bin`` nearest
    of every float next to some k pi/2, in each of ``bins`` geometric bins (found from
    every k); in float64 (too many k for that) the floats next to 300 values of k."""
    if dtype == np.float64:
        k = np.unique(np.geomspace(lo / (np.pi / 2), hi / (np.pi / 2), 300).astype(np.int64))
        x = np.array([float(mp.pi / 2 * int(j)) for j in k])
        return np.concatenate([x, np.nextafter(x, np.inf)])
    k = np.arange(int(lo / (np.pi / 2)), int(hi / (np.pi / 2)) + 1, dtype=np.int64)
    x = (k * (np.pi / 2)).astype(dtype)
    x = np.concatenate([np.nextafter(x, dtype(0)), x, np.nextafter(x, dtype(np.inf))])
    r = np.abs(x - np.tile(k, 3) * (np.pi / 2))  # float64: accurate to 1e-9 here
    edges = np.geomspace(lo, hi, bins + 1)
    out = []
    for a, b in itertools.pairwise(edges):
        inside = np.flatnonzero((x >= a) & (x < b))
        out.append(x[inside[np.argsort(r[inside])[:per_bin]]])
    return np.concatenate(out)


@pytest.mark.parametrize(
    ("where", "threshold"),
    [("sin x = x", (1e-8, 2.0**-12)), ("fast range", (2.0**26, 2.0**17))],  # as documented
    ids=["tiny", "fast-range"],
)
@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_sincos_on_both_sides_of_its_cut_offs(dtype, where, threshold):
    # from_euler of (2x, 0, 0) is (cos x, sin x, 0, 0): the half angle 2x * 0.5 is x
    # exactly and the products with the two identity factors are exact, so each
    # component is vmath's sine or cosine of x, or libm's beyond the fast range
    x = around(by_dtype(dtype, *threshold), dtype)
    if where == "fast range":  # and the floats nearest to k pi/2: the hardest reductions
        x = np.concatenate([x, near_multiples(x[0], x[-1], dtype)])
    angles = np.zeros((len(x), 3), dtype)
    angles[:, 0] = 2 * x
    got = qb.from_euler(angles, "xyz")
    exact = [mp_from_euler(row, "xyz") for row in angles]
    bound = by_dtype(dtype, 1.0, 2.0)  # vmath's stated bounds (libm's are smaller)
    check_ulps(f"sincos {where}", got, exact, dtype, bound, angles)


@pytest.fixture
def libm_calls(monkeypatch):
    """The names of the rare libm-pass kernels, in the order they run."""
    calls = []
    for twins, name in ((ke.from_euler_libm, "from_euler"), (kc.from_rotvec_libm, "from_rotvec"),
                        (ki.power_rows, "power"), (ki.slerp_rows, "slerp")):  # fmt: skip
        serial = twins.serial

        def call(*args, serial=serial, name=name):
            calls.append(name)
            return serial(*args)

        monkeypatch.setattr(twins, "serial", call)
        monkeypatch.setattr(twins, "entries", {})
    return calls


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_the_libm_pass_takes_exactly_the_rows_beyond_the_fast_range(dtype, libm_calls):
    # float64 sincos stays within 1 ulp far beyond 2**26, so the documented fast range
    # is pinned here: a half angle of exactly FAST_MAX stays on the fast path, the next
    # float goes to libm (float32: 2**17)
    fm = dtype(by_dtype(dtype, 2.0**26, 2.0**17))
    assert vm.FAST_MAX == 2.0**26 and vm.FAST_MAX32 == 2.0**17
    up = np.nextafter(fm, dtype(np.inf))
    q = np.array([[0.8, 0.6, 0.0, 0.0]], dtype)
    half = dtype(qb.to_axis_angle(q)[1][0] / 2)  # the kernels' own half angle (atan2)
    t_in = dtype(fm / half)
    while t_in * half > fm:  # the largest t with t * half (rounded) <= FAST_MAX
        t_in = np.nextafter(t_in, dtype(0))
    while np.nextafter(t_in, dtype(np.inf)) * half <= fm:
        t_in = np.nextafter(t_in, dtype(np.inf))
    t_out = np.nextafter(t_in, dtype(np.inf))
    # slerp: both phases t th and (1 - t) th, each alone half an arc beyond the range
    a, b = np.array([1.0, 0.0, 0.0, 0.0], dtype), np.array([0.8, 0.0, 0.6, 0.0], dtype)
    th = float(mp.acos(M(b[0]) / mp.sqrt(M(b[0]) ** 2 + M(b[2]) ** 2)))  # the arc from a to b
    below, above = (float(fm) - th / 2) / th, (float(fm) + th / 2) / th

    def slerp(t):
        return lambda: qb.slerp(a, b, np.array([t], dtype))

    inside = [
        ("from_rotvec", lambda: qb.from_rotvec(np.array([[0.0, 2 * fm, 0.0]], dtype))),
        ("from_euler", lambda: qb.from_euler(np.array([[0.0, 0.0, 2 * fm]], dtype), "xyz")),
        ("power", lambda: qb.power(q, np.array([t_in], dtype))),
        ("slerp", slerp(below)),
        ("slerp", slerp(1.0 - below)),
    ]
    outside = [
        ("from_rotvec", lambda: qb.from_rotvec(np.array([[0.0, 2 * up, 0.0]], dtype))),
        ("from_euler", lambda: qb.from_euler(np.array([[0.0, 0.0, 2 * up]], dtype), "xyz")),
        ("power", lambda: qb.power(q, np.array([t_out], dtype))),
        ("slerp", slerp(above)),  # t th beyond, (1 - t) th inside
        ("slerp", slerp(-below)),  # (1 - t) th beyond, t th inside
    ]
    for name, call in inside:
        assert np.isfinite(call()).all()
        assert libm_calls == [], f"{name}: the libm pass ran for a row inside the fast range"
    for k, (name, call) in enumerate(outside):
        assert np.isfinite(call()).all()
        assert libm_calls[k:] == [name], f"{name}: the libm pass did not run beyond the range"


# --------------------------------------------------------------------------- vmath atan2


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_atan2_on_both_sides_of_its_switches(dtype):
    # to_axis_angle's angle of (w, x, 0, 0) is 2 atan2(|x|, |w|) (|v| = |x| exactly):
    # ratios |x|/|w| around the switch to the pi/4 offset (0.66; float32 tan(pi/8)),
    # which also crosses the swap at 1 and the mirrored switch at 1/0.66; magnitudes on
    # both sides of 1 (the halving above 1)
    ratio = around(by_dtype(dtype, 0.66, 0.41421357), dtype)
    rows = []
    for scale in (0.3, 1.0, 3.0):
        for sign in (1, -1):
            w = np.full(len(ratio), scale * sign, dtype)
            rows.append(np.stack([w, w * ratio, 0 * w, 0 * w], axis=1))
    q = np.concatenate(rows).astype(dtype)
    _, angle = qb.to_axis_angle(q)
    exact = [[mp_angle(mp_q(row))] for row in q]
    check_ulps("atan2 switches (angle)", angle, exact, dtype, 2.0, q)


# --------------------------------------------------------------------------- to_euler


LOCK = 1e-7  # the middle angle's distance from its limits below which the third angle is 0


def mp_lock_distance(q, seq):
    """How far the middle Euler angle of ``q`` is from its limits (0/pi, or +-pi/2), exactly.

    From the rotation matrix: for the extrinsic ``i j k`` the middle angle ``b``
    has ``|R[k][i]| = |sin b|`` (Tait-Bryan) or ``|R[i][i]| = |cos b|``
    (symmetric); an intrinsic sequence is the extrinsic one of the transpose.
    """
    m = mp_matrix(mp_q(q))
    if seq.isupper():
        m = [[m[c][r] for c in range(3)] for r in range(3)]
    i, k = "xyz".index(seq[0].lower()), "xyz".index(seq[2].lower())
    return mp.acos(min(abs(m[k][i]), mp.mpf(1)))


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_to_euler_on_both_sides_of_the_gimbal_lock_band(dtype, seq):
    # third angle exactly 0 where the middle angle is within 1e-7 of a limit (scipy's
    # rule), and not elsewhere; the angles encode the input rotation to the bound
    # outside the band and to within the band's width inside it
    rng = np.random.default_rng(7)
    symmetric = seq[0].lower() == seq[2].lower()
    limits = ((0.0, 1), (np.pi, -1)) if symmetric else ((-np.pi / 2, 1), (np.pi / 2, -1))
    dist = around(LOCK, np.float64, n=60)
    rows = []
    for limit, inward in limits:
        for d in dist:
            a, c = rng.uniform(0.2, 3.0, 2) * rng.choice([-1, 1], 2)
            rows.append([float(x) for x in mp_from_euler((a, limit + inward * d, c), seq)])
    q = np.array(rows).astype(dtype)
    delta = np.array([float(mp_lock_distance(row, seq)) for row in q])
    ours = qb.to_euler(q, seq)
    locked = ours[:, 2] == 0.0
    decided = np.abs(delta / LOCK - 1.0) > 1e-4  # the test itself is rounded near 1e-7
    wrong = np.flatnonzero(decided & (locked != (delta <= LOCK)))
    assert wrong.size == 0, (
        f"{seq} {np.dtype(dtype).name}: third angle 0 is {locked[wrong[0]]} at distance "
        f"{delta[wrong[0]]:.6g} from the lock (band {LOCK}); {wrong.size} such rows"
    )
    assert 0 < locked.sum() < len(q)  # both sides are there
    eps = np.finfo(dtype).eps
    bound = 16 * eps  # test_accuracy's bound on the encoded rotation
    for row, angles, d, lock in zip(q, ours, delta, locked):
        ref = mp_unit(mp_q(row))
        enc = mp_from_euler(angles.astype(np.float64), seq)
        err = float(min(max(abs(a - b) for a, b in zip(enc, ref)),
                        max(abs(a + b) for a, b in zip(enc, ref))))  # fmt: skip
        allowed = bound + (d if lock else 0.0)
        assert err <= allowed, (
            f"{seq} {np.dtype(dtype).name}: rotation error {err:.3g} > {allowed:.3g} at "
            f"distance {d:.3g} from the lock (third angle 0: {bool(lock)})"
        )


# --------------------------------------------------------------------------- from_matrix


def pivot_quaternions(rng):
    """Unit quaternions around every pivot tie: two largest |components| equal to
    1e-12 .. 1e-1 relative (both orders), the others 0 .. 0.5 of them; and one dominant
    component with the rest from 1e-9 to nearly its size (180-degree turns included)."""
    rows = []
    ties = np.concatenate([-np.geomspace(1e-12, 1e-1, 12), [0.0], np.geomspace(1e-12, 1e-1, 12)])
    for i in range(4):
        for j in range(4):
            if i == j:
                continue
            for e in ties:
                q = rng.uniform(0.0, 0.5, 4) * rng.choice([-1, 1], 4)
                q[i], q[j] = rng.choice([-1, 1]), rng.choice([-1, 1]) * (1 + e)
                rows.append(q)
        for rest in np.geomspace(1e-9, 0.99, 20):
            q = rng.uniform(0.5, 1.0, 4) * rest * rng.choice([-1, 1], 4)
            q[i] = 1.0
            rows.append(q)
    return np.array(rows)


@pytest.mark.parametrize("dtype", DTYPES, ids=IDS)
def test_from_matrix_across_every_pivot_tie(dtype):
    q = pivot_quaternions(np.random.default_rng(8))
    exact = [mp_unit(mp_q(row)) for row in q]
    m = np.array([[[float(c) for c in r] for r in mp_matrix(e)] for e in exact]).astype(dtype)
    got = qb.from_matrix(m).astype(np.float64)
    eps = np.finfo(dtype).eps
    worst, at = 0.0, 0
    for k, (g, e) in enumerate(zip(got, exact)):
        err = float(min(max(abs(M(a) - b) for a, b in zip(g, e)),
                        max(abs(M(a) + b) for a, b in zip(g, e)))) / eps  # fmt: skip
        if not err <= worst:
            worst, at = err, k
    FIGURES[f"from_matrix pivot ties {np.dtype(dtype).name} (abs eps)"] = (worst, 4.0)
    assert worst <= 4.0, f"from_matrix: {worst:.3g} eps > 4 eps at quaternion {q[at].tolist()}"


def teardown_module(module):
    if FIGURES:
        print("\nbranch points: worst error (ulp of each component unless marked) and bound")
        for name, (worst, bound) in FIGURES.items():
            print(f"  {name:<48}{worst:10.3f}{bound:8.1f}")
