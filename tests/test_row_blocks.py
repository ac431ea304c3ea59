"""The parallel twins: the serial kernel on blocks of rows, or on ranges of tasks, in threads.

No kernel is compiled with ``parallel=True`` (tests/test_jit.py checks that); a
large batch runs the serial kernel on parts of it in quatbatch's own threads
(``quatbatch._jit.RowBlocks``). The references are scipy's rotation products
and plain NumPy loops.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EPS64, random_quaternions
from scipy.spatial.transform import Rotation

import quatbatch as qb
import quatbatch._jit as jit
from quatbatch.kernels import kinematics as kk
from quatbatch.kernels import sequences as ks


def _scipy_running_products(q):
    """Running product of each column of ``q`` (K, B, 4), by scipy, one column at a time."""
    out = np.empty_like(q)
    for b in range(q.shape[1]):
        acc = Rotation.identity()
        for k in range(q.shape[0]):
            acc = acc * Rotation.from_quat(q[k, b], scalar_first=True)
            out[k, b] = acc.as_quat(scalar_first=True)
    return out


def test_a_task_range_computes_exactly_its_columns():
    # cumprod's parallel twin over columns 3 .. 8 of 11 (two threads: 3 .. 5 and 5 .. 8)
    q = random_quaternions(40 * 11, 5).reshape(1, 40, 11, 4)
    out = np.full_like(q, np.nan)
    ks.cumprod.parallel(q, out, 3, 8)
    assert np.isnan(out[0, :, :3]).all() and np.isnan(out[0, :, 8:]).all()
    ref = _scipy_running_products(q[0, :, 3:8])
    got = out[0, :, 3:8]
    sign = np.where(np.sum(got * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(got * sign, ref, atol=64 * EPS64)


def test_more_threads_than_tasks_and_one_task(monkeypatch):
    # 1 and 3 columns of an integration on 4 threads: empty ranges are skipped, a single
    # task runs in the caller's thread; both as the serial kernel computes them
    monkeypatch.setattr(jit.numba.config, "NUMBA_NUM_THREADS", 4)
    rng = np.random.default_rng(9)
    for m in (1, 3):
        q0 = random_quaternions(m, 10)
        omega = rng.normal(size=(200, m, 3))
        got = np.empty((201, m, 4))
        serial = np.empty((201, m, 4))
        assert kk.integrate_angular_velocity.parallel(q0, omega, np.array([0.01]), False,
                                                      got, 0, m) == 0  # fmt: skip
        kk.integrate_angular_velocity.serial(q0, omega, np.array([0.01]), False, serial, 0, m)
        np.testing.assert_array_equal(got, serial)
        for j in range(m):  # world frame: exp(omega dt) applied on the left
            acc = Rotation.from_quat(q0[j], scalar_first=True)
            for k in range(200):
                acc = Rotation.from_rotvec(omega[k, j] * 0.01) * acc
            ref = acc.as_quat(scalar_first=True)
            assert min(np.abs(got[-1, j] - ref).max(), np.abs(got[-1, j] + ref).max()) < 1e-12


def test_zero_counts_of_the_ranges_are_added(monkeypatch):
    # zero-norm quaternions in both threads' ranges: the wrapper hears of them and names the first
    monkeypatch.setattr(jit, "PARALLEL_THRESHOLD", 0)
    q = random_quaternions(6 * 8, 11).reshape(6, 8, 4)
    q[2, 1] = 0.0
    q[4, 6] = 0.0
    times = np.linspace(0.0, 1.0, 6)
    view = q.reshape(6, 8, 4)
    out = np.empty((6, 8, 3))
    # each zero spoils the samples k - 1 and k + 1 of its column: tasks 9 and 25 (column 1),
    # 30 and 46 (column 6), split 1 + 3 between the ranges 0 .. 24 and 24 .. 48
    assert kk.angular_velocity.parallel(times, view, False, out, 0, 48) == 4
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(2, 1\)"):
        qb.angular_velocity(times, q)


def test_a_kernel_goes_to_the_threads_from_its_scaled_threshold():
    # multiply (2-10 ns a row) needs 16 times the rows of slerp to pay for the threads
    from quatbatch.kernels import algebra as ka
    from quatbatch.kernels import interp as ki

    start = jit.PARALLEL_THRESHOLD * ka.multiply.scale
    assert ka.multiply.scale == 16 and ki.slerp.scale == 1
    assert ka.multiply(start - 1) is ka.multiply.serial
    assert ka.multiply(start) is ka.multiply.parallel
    assert ki.slerp(jit.PARALLEL_THRESHOLD) is ki.slerp.parallel
    with jit.serial_only():
        assert ka.multiply(10 * start) is ka.multiply.serial
