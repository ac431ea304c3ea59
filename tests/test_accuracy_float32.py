"""float32 accuracy: float32 input, computed in float32, against float64 on the same input.

The kernels compute float32 rows in float32 (kernels/vmath.py's float32
variants, float32 constants). This file bounds what that costs: for each
operation, the float32 result on float32 inputs is compared with an independent
float64 computation (scipy's ``Rotation``/``Slerp`` or the closed-form NumPy
formula) on the same inputs widened to float64. Errors are the maximum absolute
component error in units of eps32 = 2**-23; Euler angles are measured on the
rotation they encode (rows within 1e-3 rad of gimbal lock excluded, where the
angles themselves are ill-conditioned). Bounds from issue 11: 4 eps32 for
multiply, rotate, to_matrix and normalize; 16 eps32 for Euler angles both ways,
rotation vectors both ways, slerp and angle_between. Run with ``-s`` for the
table. (The float64 bounds against the 50-digit reference are in
test_accuracy.py.)
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EPS32, EULER_SEQS, edge_quaternions, random_quaternions
from reference import hamilton
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb

N = 2000
F32 = np.float32


def _q32(seed=11):
    q = np.concatenate([random_quaternions(N, seed=seed), edge_quaternions()]).astype(F32)
    return q


def _unit64(q):
    q = q.astype(np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _err_q(ours, ref):
    """Max component error up to the sign of each row, in eps32."""
    ours = ours.astype(np.float64)
    d = np.minimum(np.abs(ours - ref).max(axis=-1), np.abs(ours + ref).max(axis=-1))
    return float(d.max()) / EPS32


def _err(ours, ref):
    return float(np.abs(ours.astype(np.float64) - ref).max()) / EPS32


def _report(name, err, bound):
    print(f"{name:<20} {err:7.2f} eps32 (bound {bound})")
    assert err <= bound, f"{name}: {err:.2f} eps32 > {bound}"


def test_multiply_rotate_to_matrix_normalize():
    p = _q32(1)
    q = _q32(2)
    assert qb.multiply(p, q).dtype == F32
    _report("multiply", _err(qb.multiply(p, q), hamilton(p.astype(float), q.astype(float))), 4)
    v = np.random.default_rng(3).normal(size=(len(q), 3)).astype(F32)
    rot = Rotation.from_quat(q.astype(float), scalar_first=True)
    # relative to |v| (a rotation keeps lengths)
    scale = np.linalg.norm(v.astype(float), axis=1, keepdims=True)
    got = qb.rotate(q, v).astype(float)
    _report("rotate", float(np.abs((got - rot.apply(v.astype(float))) / scale).max()) / EPS32, 4)
    _report("to_matrix", _err(qb.to_matrix(q), rot.as_matrix()), 4)
    s = (np.exp(np.random.default_rng(4).uniform(-20, 20, len(q))))[:, None].astype(F32)
    _report("normalize", _err(qb.normalize(q * s), _unit64(q * s)), 4)


def _gimbal_distance(angles, seq):
    mid = angles[:, 1].astype(float)
    if seq[0].lower() == seq[2].lower():
        return np.minimum(np.abs(mid), np.abs(np.pi - mid))
    return np.abs(np.pi / 2 - np.abs(mid))


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")
@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_both_ways(seq):
    q = _q32(21)
    ours = qb.to_euler(q, seq)
    assert ours.dtype == F32
    keep = _gimbal_distance(ours, seq) > 1e-3
    encoded = Rotation.from_euler(seq, ours[keep].astype(float)).as_quat(scalar_first=True)
    _report(f"to_euler {seq}", _err_q(encoded, _unit64(q[keep])), 16)

    rng = np.random.default_rng(abs(hash(seq)) % 2**32)
    lo, hi = (0.0, np.pi) if seq[0].lower() == seq[2].lower() else (-np.pi / 2, np.pi / 2)
    angles = np.stack(
        [rng.uniform(-np.pi, np.pi, N), rng.uniform(lo, hi, N), rng.uniform(-np.pi, np.pi, N)],
        axis=1,
    ).astype(F32)
    ref = Rotation.from_euler(seq, angles.astype(float)).as_quat(scalar_first=True)
    got = qb.from_euler(angles, seq)
    assert got.dtype == F32
    _report(f"from_euler {seq}", _err_q(got, ref), 16)
    # and in degrees (the float32 conversion factor)
    deg = (angles.astype(float) * (180 / np.pi)).astype(F32)
    ref = Rotation.from_euler(seq, deg.astype(float), degrees=True).as_quat(scalar_first=True)
    _report(f"from_euler {seq} deg", _err_q(qb.from_euler(deg, seq, degrees=True), ref), 16)


def test_rotvec_both_ways():
    q = _q32(5)
    ours = qb.to_rotvec(q)
    assert ours.dtype == F32
    ref = Rotation.from_quat(q.astype(float), scalar_first=True).as_rotvec()
    _report("to_rotvec", _err(ours, ref), 16)
    rng = np.random.default_rng(9)
    r = rng.normal(size=(N, 3))
    r *= (rng.uniform(0, np.pi, size=N) / np.linalg.norm(r, axis=1))[:, None]
    r = np.concatenate([r, [[1e-10, 0, 0], [0, 1e-4, -2e-4], [0, 0, np.pi], [1e-3, 1e-3, 0]]])
    r = r.astype(F32)
    ref = Rotation.from_rotvec(r.astype(float)).as_quat(scalar_first=True)
    got = qb.from_rotvec(r)
    assert got.dtype == F32
    _report("from_rotvec", _err_q(got, ref), 16)


def test_slerp():
    q0 = _q32(12)
    q1 = np.concatenate([random_quaternions(N, seed=13), -edge_quaternions()[::-1]]).astype(F32)
    t = np.random.default_rng(6).uniform(0, 1, size=len(q0)).astype(F32)
    got = qb.slerp(q0, q1, t)
    assert got.dtype == F32
    ref = np.array(
        [
            Slerp([0, 1], Rotation.from_quat(np.stack([a, b]).astype(float), scalar_first=True))(
                float(tt)
            ).as_quat(scalar_first=True)
            for a, b, tt in zip(q0[:500], q1[:500], t[:500])
        ]
    )
    _report("slerp", _err_q(got[:500], ref), 16)


def test_angle_between():
    p = _q32(14)
    q = np.roll(p, 5, axis=0)
    q[:20] = p[:20] + F32(1e-6)
    got = qb.angle_between(p, q)
    assert got.dtype == F32
    d = hamilton(_unit64(p) * [1, -1, -1, -1], _unit64(q))
    ref = 2 * np.arctan2(np.linalg.norm(d[:, 1:], axis=1), np.abs(d[:, 0]))
    _report("angle_between", _err(got, ref), 16)
