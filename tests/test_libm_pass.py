"""Rows beyond vmath's fast sine/cosine range: redone with libm by kernels of their own.

``from_euler``, ``from_rotvec``, ``power`` and ``slerp`` evaluate sine and cosine
with vmath's vectorized polynomials, which hold only up to ``vmath.FAST_MAX``
(2**26 rad in float64, 2**17 in float32); their main kernels flag the rows
beyond it and the wrappers hand those rows to ``from_euler_libm``,
``from_rotvec_libm``, ``power_rows`` and ``slerp_rows`` (the main kernels alone
give NaN there). Checked on both paths (ready arrays, and lists or broadcasts),
both dtypes, mixed with ordinary rows:

* from_euler and from_rotvec against scipy (libm's sin/cos of the same half
  angles, which need no rounding: halving is exact), to the accuracy contract;
* power and slerp against 50-digit mpmath on the same float inputs, within the
  problem's own conditioning: a huge ``t`` multiplies the input's rounding
  (the angle is known to about an ulp) by ``t``, so the bound is
  ``C eps (1 + |t angle|)``;
* that the rare kernels run exactly when a row needs them.
"""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest
from conftest import EPS32, EPS64, random_quaternions, sign_align
from scipy.spatial.transform import Rotation

import quatbatch as qb
from quatbatch.kernels import convert as kc
from quatbatch.kernels import euler as ke
from quatbatch.kernels import interp as ki
from quatbatch.kernels import vmath as vm

DTYPES = [np.float64, np.float32]


def eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


def fast_max(dtype):
    return vm.FAST_MAX if dtype == np.float64 else vm.FAST_MAX32


def decades(dtype):
    """How far beyond the fast range the products go: far enough that the fast polynomials,
    which degrade slowly past it, fall apart (float64 from about 1e17 rad)."""
    return 4 if dtype == np.float32 else 12


def huge_and_ordinary(rng, shape, dtype, decades):
    """Values up to ``10**decades`` times the fast range, every other row ordinary (|x| < 3)."""
    x = rng.uniform(-1, 1, shape) * 10.0 ** rng.uniform(0, decades, (shape[0], 1))
    x = x * fast_max(dtype)
    x[::2] = rng.uniform(-3, 3, x[::2].shape)
    return x.astype(dtype)


def _within(got, refs, dtype, angles=None, c=16, unit_scales=False):
    """Each row within ``c`` eps of its reference (up to sign), times ``1 + angle`` if given,
    and unit within ``c`` eps whatever the angle (every exact answer is a rotation: where the
    conditioning bound says little, this still catches a row the fast polynomials wrecked).
    ``unit_scales``: the norm's bound grows with the angle too (slerp: see its test)."""
    angles = np.zeros(len(refs)) if angles is None else np.asarray(angles)
    for row, ref, angle in zip(got, np.asarray(refs, dtype=np.float64), angles):
        row64 = row.astype(np.float64)
        assert np.isfinite(row).all(), row
        unit = c * eps(dtype) * ((1.0 + angle) if unit_scales else 1.0)
        assert abs(np.sqrt(row64 @ row64) - 1.0) <= unit, row
        err = np.abs(sign_align(row64, ref) - ref).max()
        bound = c * eps(dtype) * (1.0 + angle)
        assert err <= bound, (row, ref, err, bound)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz"])
def test_from_euler_beyond_the_fast_range_matches_scipy(dtype, seq):
    # the half angles are exact (a * 0.5): libm's sine of the very same numbers on both sides
    angles = huge_and_ordinary(np.random.default_rng(11), (40, 3), dtype, 30 if
                               dtype == np.float32 else 200)  # fmt: skip
    ref = Rotation.from_euler(seq, angles.astype(np.float64)).as_quat(scalar_first=True)
    got = qb.from_euler(angles, seq)  # ready arrays: the small-call path
    assert got.dtype == dtype
    _within(got, ref, dtype)
    _within(qb.from_euler(angles[None], seq)[0], ref, dtype)  # (1, 40, 3): the general path
    _within(qb.from_euler(angles.tolist(), seq), ref, np.float64)  # a list: float64
    for row in (1, 3):  # one huge row alone, shape (3,)
        _within(qb.from_euler(angles[row], seq)[None], ref[row : row + 1], dtype)


def test_from_euler_degrees_beyond_the_fast_range_matches_scipy():
    # the radians are one product (angle * pi/180) on both sides: the same numbers again
    angles = huge_and_ordinary(np.random.default_rng(12), (30, 3), np.float64, 200)
    ref = Rotation.from_euler("XYZ", angles, degrees=True).as_quat(scalar_first=True)
    _within(qb.from_euler(angles, "XYZ", degrees=True), ref, np.float64)


@pytest.mark.parametrize("dtype", DTYPES)
def test_from_rotvec_beyond_the_fast_range_matches_scipy(dtype):
    # the angle |r| is a rounded norm (an ulp of it turns into |r| eps of phase): the
    # bound grows with the angle, and the decades stay where that bound still says much
    r = huge_and_ordinary(np.random.default_rng(13), (40, 3), dtype, decades(dtype))
    ref = Rotation.from_rotvec(r.astype(np.float64)).as_quat(scalar_first=True)
    angle = np.linalg.norm(r.astype(np.float64), axis=1)
    _within(qb.from_rotvec(r), ref, dtype, angle)
    _within(qb.from_rotvec(r.tolist()), ref, np.float64, angle)


def _mp_unit(q):
    q = [mp.mpf(float(c)) for c in q]
    n = mp.sqrt(sum(c * c for c in q))
    return [c / n for c in q]


def mp_power(q, t):
    """``q^t`` of the rotation ``q`` (canonical sign), 50 digits from the float inputs."""
    with mp.workdps(50):
        w, x, y, z = _mp_unit(q)
        if w < 0:
            w, x, y, z = -w, -x, -y, -z
        s = mp.sqrt(x * x + y * y + z * z)
        half = mp.atan2(s, w)
        a = mp.mpf(float(t)) * half
        k = mp.sin(a) / s if s else mp.mpf(0)
        return [float(mp.cos(a)), float(x * k), float(y * k), float(z * k)], float(abs(a))


def mp_slerp(q0, q1, t, shortest=True):
    """The point a fraction ``t`` along the great circle from ``q0`` to ``q1``, 50 digits."""
    with mp.workdps(50):
        a, b = _mp_unit(q0), _mp_unit(q1)
        d = sum(p * q for p, q in zip(a, b))
        if shortest and d < 0:
            b, d = [-c for c in b], -d
        th = mp.acos(d)
        u = [q - d * p for p, q in zip(a, b)]
        un = mp.sqrt(sum(c * c for c in u))
        phi = mp.mpf(float(t)) * th
        out = [mp.cos(phi) * p + mp.sin(phi) * c / un for p, c in zip(a, u)]
        return [float(c) for c in out], float(abs(phi))


def _within_conditioning(got, refs, dtype, unit_scales=False):
    _within(got, [r for r, _ in refs], dtype, [a for _, a in refs], unit_scales=unit_scales)


@pytest.mark.parametrize("dtype", DTYPES)
def test_power_beyond_the_fast_range_against_mpmath(dtype):
    rng = np.random.default_rng(14)
    q = random_quaternions(20, 15).astype(dtype)
    big = 10.0 ** rng.uniform(1, decades(dtype), 20)
    big[1] = 10.0 ** decades(dtype)  # the top decade always in (where the polynomials fail)
    t = (rng.uniform(-1, 1, 20) * big * fast_max(dtype)).astype(dtype)
    t[::3] = rng.uniform(-2, 2, t[::3].shape)  # ordinary rows beside the huge ones
    _within_conditioning(qb.power(q, t), [mp_power(a, s) for a, s in zip(q, t)], dtype)
    # one quaternion for every t (power_rows), and a list
    _within_conditioning(qb.power(q[0], t), [mp_power(q[0], s) for s in t], dtype)
    got = qb.power(q.tolist(), t.tolist())
    _within_conditioning(got, [mp_power(a, s) for a, s in zip(q, t)], np.float64)


@pytest.mark.parametrize("dtype", DTYPES)
def test_slerp_beyond_the_fast_range_against_mpmath(dtype):
    # slerp's two weights, sin((1 - t) th) / sin th and sin(t th) / sin th, carry two
    # separately rounded phases: far outside [0, 1] the result leaves the sphere by about
    # |t th| eps (as it did before the libm pass was a kernel of its own), so here the norm
    # is held to the conditioning bound too
    rng = np.random.default_rng(16)
    q0, q1 = random_quaternions(20, 17).astype(dtype), random_quaternions(20, 18).astype(dtype)
    big = 10.0 ** rng.uniform(1, decades(dtype), 20)
    big[1] = 10.0 ** decades(dtype)  # the top decade always in (where the polynomials fail)
    t = (rng.uniform(-1, 1, 20) * big * fast_max(dtype)).astype(dtype)
    t[::3] = rng.uniform(-1, 2, t[::3].shape)
    want = [mp_slerp(a, b, s) for a, b, s in zip(q0, q1, t)]
    _within_conditioning(qb.slerp(q0, q1, t), want, dtype, True)  # ready: the small-call path
    _within_conditioning(qb.slerp(q0.tolist(), q1, t), want, dtype, True)  # the general path
    # one pair for every t (slerp_rows), and one huge scalar t
    one_pair = [mp_slerp(q0[0], q1[0], s) for s in t]
    _within_conditioning(qb.slerp(q0[0], q1[0], t), one_pair, dtype, True)
    big = float(t[1])
    _within_conditioning(qb.slerp(q0, q1, big), [mp_slerp(a, b, big) for a, b in zip(q0, q1)],
                         dtype, True)  # fmt: skip
    long = [mp_slerp(a, b, s, shortest=False) for a, b, s in zip(q0, q1, t)]
    _within_conditioning(qb.slerp(q0, q1, t, shortest=False), long, dtype, True)


def test_the_rare_kernels_run_exactly_when_a_row_needs_them(monkeypatch):
    calls = []

    def spy(twins, name):
        serial = twins.serial

        def call(*args):
            calls.append(name)
            return serial(*args)

        monkeypatch.setattr(twins, "serial", call)
        monkeypatch.setattr(twins, "entries", {})

    for twins, name in ((ke.from_euler_libm, "from_euler_libm"),
                        (kc.from_rotvec_libm, "from_rotvec_libm"),
                        (ki.power_rows, "power_rows"), (ki.slerp_rows, "slerp_rows")):  # fmt: skip
        spy(twins, name)
    q = random_quaternions(8, 19)
    v = np.random.default_rng(20).normal(size=(8, 3))
    t = np.linspace(0.0, 1.0, 8)
    qb.from_euler(v, "xyz"), qb.from_rotvec(v), qb.power(q, t), qb.slerp(q, q[::-1], t)
    qb.slerp(q[0], q[1], 0.5), qb.power(q, 0.5)
    assert calls == []  # ordinary rows: the main kernels alone
    qb.from_euler(v * 1e9, "xyz"), qb.from_rotvec(v * 1e9)
    qb.power(q, t * 1e9), qb.slerp(q, q[::-1], t * 1e9)
    assert calls == ["from_euler_libm", "from_rotvec_libm", "power_rows", "slerp_rows"]
    calls.clear()
    qb.power(q[0], t)  # a reused operand: power takes it with run-time strides
    assert calls == ["power_rows"]
    calls.clear()
    qb.slerp(q[0], q[1], t)  # slerp repeats one-row endpoints into its main kernel's blocks
    assert calls == []
    qb.slerp(q[0], q[1], t * 1e9)  # and reaches its libm pass only for such rows
    assert calls == ["slerp_rows"]
