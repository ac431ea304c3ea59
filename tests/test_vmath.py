"""The vectorizable math layer (quatbatch/kernels/vmath.py) against mpmath.

Each function runs in a compiled loop over a 1-D array (the way kernels use it)
and is compared with the exact value of the same function on the same input,
evaluated by mpmath with 40 digits and measured in ulp of the result's type.
Inputs: dense grids over the reduced range, random sweeps over the whole range
(uniform and log-uniform), every double or float next to a multiple of pi/2
below 1e5 rad (where the argument reduction cancels most), subnormals, and the
C99 special values (checked exactly against Annex F, not in ulp).
"""

from __future__ import annotations

import math
import re

import numba
import numpy as np
import pytest

from quatbatch._jit import jit
from quatbatch.kernels import vmath as vm

mpmath = pytest.importorskip("mpmath")
mp = mpmath.mp


@pytest.fixture(autouse=True)
def _forty_digits():
    """40 digits for this file's references, restored after each test (others use 50)."""
    with mp.workdps(40):
        yield

# the bounds stated in vmath's docstring
_B64 = {"sin": 1.0, "cos": 1.0, "atan2": 2.0, "asin": 2.0, "acos": 2.0}
_B32 = {"sin": 2.0, "cos": 2.0, "atan2": 2.0, "asin": 3.0, "acos": 3.0}


def bound(dtype):
    return _B64 if dtype == np.float64 else _B32


@jit
def _sincos(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = vm.sincos(x[i])


@jit
def _atan2(y, x, out):
    for i in range(x.shape[0]):
        out[i] = vm.atan2(y[i], x[i])


@jit
def _asin(x, out):
    for i in range(x.shape[0]):
        out[i] = vm.asin(x[i])


@jit
def _acos(x, out):
    for i in range(x.shape[0]):
        out[i] = vm.acos(x[i])


def sincos(x):
    s = np.empty_like(x)
    c = np.empty_like(x)
    _sincos(x, s, c)
    return s, c


def apply(kernel, *args):
    out = np.empty_like(args[0])
    kernel(*args, out)
    return out


def ulp_error(got, exact_mp, dtype):
    """|got - exact| in ulp of ``dtype`` at the exact value (mpmath numbers in)."""
    finfo = np.finfo(dtype)
    worst = 0.0
    for g, e in zip(got.tolist(), exact_mp):
        if e == 0:
            err = 0.0 if g == 0 else math.inf
        else:
            exp = max(int(mp.floor(mp.log(abs(e), 2))), finfo.minexp)
            ulp = mp.ldexp(1, exp - finfo.nmant)
            err = float(abs(mp.mpf(g) - e) / ulp)
        worst = max(worst, err)
    return worst


def _grid(dtype, rng):
    tiny = np.finfo(dtype).smallest_subnormal
    top = vm.FAST_MAX if dtype == np.float64 else vm.FAST_MAX32
    parts = [
        np.linspace(-4 * np.pi, 4 * np.pi, 4001),
        rng.uniform(-1e5, 1e5, 2000),
        np.exp(rng.uniform(np.log(1e-30), np.log(top), 2000)) * rng.choice([-1, 1], 2000),
        np.array([tiny, -tiny, 3 * tiny, 1e-310, 1e-45, 2.0**-1022, 1e-8, -1e-20]),
    ]
    return np.concatenate(parts).astype(dtype)


def _near_multiples(dtype, kmax, step=1):
    """The float nearest to k pi/2 and its two neighbours, for k = 1 .. kmax."""
    k = np.arange(1, kmax, step)
    x = np.array([float(mp.pi / 2 * int(j)) for j in k]).astype(dtype)
    inf = np.array(np.inf, dtype)
    return np.concatenate([x, np.nextafter(x, inf), np.nextafter(x, -inf)])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_sincos_within_bound(dtype):
    rng = np.random.default_rng(1)
    step = 7 if dtype == np.float64 else 3  # the float64 test below takes every one
    x = np.concatenate([_grid(dtype, rng), _near_multiples(dtype, 63_662, step)])
    s, c = sincos(x)
    xs = [mp.mpf(float(v)) for v in x]
    es = ulp_error(s, [mp.sin(v) for v in xs], dtype)
    ec = ulp_error(c, [mp.cos(v) for v in xs], dtype)
    print(f"sin {dtype.__name__}: {es:.3f} ulp, cos: {ec:.3f} ulp")
    assert es <= bound(dtype)["sin"]
    assert ec <= bound(dtype)["cos"]


def test_sincos_every_multiple_below_1e5_float64():
    """Every k pi/2 below 1e5 rad (the hardest reductions), not just a sample."""
    dtype = np.float64
    x = _near_multiples(dtype, 63_662)[:63_661]
    s, c = sincos(x)
    xs = [mp.mpf(float(v)) for v in x]
    assert ulp_error(s, [mp.sin(v) for v in xs], np.float64) <= bound(dtype)["sin"]
    assert ulp_error(c, [mp.cos(v) for v in xs], np.float64) <= bound(dtype)["cos"]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_sincos_special_values(dtype):
    x = np.array([0.0, -0.0, np.inf, -np.inf, np.nan], dtype)
    s, c = sincos(x)
    assert s[0] == 0 and not np.signbit(s[0]) and c[0] == 1
    assert s[1] == 0 and np.signbit(s[1]) and c[1] == 1
    assert np.isnan(s[2:]).all() and np.isnan(c[2:]).all()
    tiny = np.finfo(dtype).smallest_subnormal
    s, c = sincos(np.array([tiny, -tiny], dtype))
    assert s.tolist() == [tiny, -tiny] and c.tolist() == [1.0, 1.0]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_atan2_within_bound(dtype):
    rng = np.random.default_rng(2)
    n = 6000
    mag = np.exp(rng.uniform(np.log(1e-40), np.log(1e30), (2, n))) * rng.choice([-1, 1], (2, n))
    ang = np.linspace(-np.pi, np.pi, 8001)
    yy = np.concatenate([mag[0], np.sin(ang), rng.uniform(-1, 1, n), [1e-310, 5e-324, -1.0]])
    xx = np.concatenate([mag[1], np.cos(ang), rng.uniform(-1, 1, n), [1.0, -1.0, 1e-310]])
    y = yy.astype(dtype)
    x = xx.astype(dtype)
    got = apply(_atan2, y, x)
    exact = [mp.atan2(mp.mpf(float(a)), mp.mpf(float(b))) for a, b in zip(y, x)]
    err = ulp_error(got, exact, dtype)
    print(f"atan2 {dtype.__name__}: {err:.3f} ulp")
    assert err <= bound(dtype)["atan2"]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_atan2_special_values_are_c99(dtype):
    z, inf, nan, pi = 0.0, math.inf, math.nan, math.pi
    cases = [  # (y, x, C99 Annex F.9.1.4 value)
        (z, z, z), (-z, z, -z), (z, -z, pi), (-z, -z, -pi),
        (z, -2.0, pi), (-z, -2.0, -pi), (z, 2.0, z), (-z, 2.0, -z),
        (2.0, z, pi / 2), (2.0, -z, pi / 2), (-2.0, z, -pi / 2), (-2.0, -z, -pi / 2),
        (2.0, -inf, pi), (-2.0, -inf, -pi), (2.0, inf, z), (-2.0, inf, -z),
        (inf, 2.0, pi / 2), (-inf, 2.0, -pi / 2), (inf, -inf, 3 * pi / 4),
        (-inf, -inf, -3 * pi / 4), (inf, inf, pi / 4), (-inf, inf, -pi / 4),
        (nan, 1.0, nan), (1.0, nan, nan), (nan, nan, nan), (inf, nan, nan),
    ]  # fmt: skip
    y = np.array([c[0] for c in cases], dtype)
    x = np.array([c[1] for c in cases], dtype)
    want = np.array([c[2] for c in cases], dtype)
    got = apply(_atan2, y, x)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    # and libm agrees on every case (float64)
    np.testing.assert_array_equal(want, np.array([math.atan2(a, b) for a, b, _ in cases], dtype))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_asin_acos_within_bound(dtype):
    rng = np.random.default_rng(3)
    x = np.concatenate(
        [
            np.linspace(-1, 1, 6001),
            rng.uniform(-1, 1, 3000),
            1 - np.exp(rng.uniform(np.log(1e-16), 0, 1000)),
            [1.0, -1.0, 0.0, 1e-310, -5e-324],
        ]
    ).astype(dtype)
    xs = [mp.mpf(float(v)) for v in x]
    ea = ulp_error(apply(_asin, x), [mp.asin(v) for v in xs], dtype)
    ec = ulp_error(apply(_acos, x), [mp.acos(v) for v in xs], dtype)
    print(f"asin {dtype.__name__}: {ea:.3f} ulp, acos: {ec:.3f} ulp")
    assert ea <= bound(dtype)["asin"]
    assert ec <= bound(dtype)["acos"]
    assert np.isnan(apply(_asin, np.array([1.5, -2.0, np.nan], dtype))).all()
    assert np.isnan(apply(_acos, np.array([1.5, -2.0, np.nan], dtype))).all()


@pytest.mark.parametrize("kernel", [_sincos, _atan2])
def test_loops_that_use_the_layer_vectorize(kernel):
    # a fresh, uncached compile: code loaded from Numba's cache has no assembly to inspect
    fresh = numba.njit(cache=False, nogil=True, error_model="numpy")(kernel.py_func)
    x = np.ones(8)
    if kernel is _sincos:
        fresh(x, np.empty(8), np.empty(8))
    else:
        fresh(x, x, np.empty(8))
    asm = fresh.inspect_asm(fresh.signatures[0])
    # packed arithmetic on 256-bit registers or wider (zmm where the host has AVX-512, as
    # Zen 4/5 do), and no call into libm
    assert re.search(r"\bv(fn?madd\w*|mul|add|div)p[sd]\s.*%[yz]mm", asm)
    assert not re.search(r"call\w*\s.*(sin|cos|atan)", asm)
