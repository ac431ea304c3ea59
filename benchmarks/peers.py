"""The benchmarked operations and one adapter per implementation.

Every operation has an input generator (fixed seed, the benchmark's dtype), a
way to compare results (up to sign for quaternions; Euler angles and rotation
vectors are compared as the rotations they stand for) and adapters. An adapter
takes the inputs and returns ``(call, extract)``: ``call()`` is what is timed,
``extract(result)`` turns its result into a float array for the agreement
check (outside the timing).

Implementations:

``quatbatch``
    The public function, validation included.
``scipy``
    :class:`scipy.spatial.transform.Rotation` end to end: arrays in, arrays out
    (``scalar_first=True``).
``scipy (Rotation)``
    The operation alone on prebuilt ``Rotation`` objects (for ``from_*``
    conversions: building the ``Rotation``, without reading the quaternions
    back out).
``numpy-quaternion``, ``quaternionic``
    Where they have the operation. Both only do ZYZ Euler angles; both rotate
    N vectors by N quaternions as ``q v q̄`` (their ``rotate`` methods form an
    outer product); ``from_rotation_matrix`` with ``nonorthogonal=False``. Both
    compute in float64 only: float32 input is converted (and the conversion is
    timed). Their arrays are views of float arrays, so end to end costs them
    nothing extra in float64.
``numpy``
    Straightforward vectorized NumPy formulas (:mod:`benchmarks.numpy_formulas`).

Peer libraries are imported lazily, when their adapter is first prepared, so
that importing this module costs no more than importing NumPy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

from .numpy_formulas import (
    np_angle_between,
    np_canonicalize,
    np_conjugate,
    np_from_euler,
    np_from_matrix,
    np_from_rotvec,
    np_inverse,
    np_mean,
    np_multiply,
    np_nlerp,
    np_normalize,
    np_power,
    np_rotate,
    np_slerp,
    np_to_euler,
    np_to_matrix,
    np_to_rotvec,
)

Inputs = tuple[np.ndarray, ...]
Prepared = tuple[Callable[[], Any], Callable[[Any], np.ndarray]]
Adapter = Callable[[Inputs], Prepared]

QB = "quatbatch"
#: quatbatch writing into a preallocated ``out=`` (the memory-bound operations).
QB_OUT = "quatbatch (out=)"
SCIPY = "scipy"
SCIPY_ROT = "scipy (Rotation)"
NQ = "numpy-quaternion"
QN = "quaternionic"
NUMPY = "numpy"
#: Peers in the order they appear in tables and plots.
PEERS = (SCIPY, SCIPY_ROT, NQ, QN, NUMPY)

EULER_SEQS = ("xyz", "XYZ", "ZYX", "ZYZ")

#: Operations whose cost is streaming their operands (targets: at the floor).
MEMORY_BOUND = ("multiply", "rotate", "to_matrix", "normalize", "conjugate", "inverse",
                "canonicalize")
#: Operations dominated by arithmetic and transcendental functions.
COMPUTE_BOUND = ("slerp", "nlerp", *(f"from_euler[{s}]" for s in EULER_SEQS),
                 *(f"to_euler[{s}]" for s in EULER_SEQS), "to_rotvec", "from_rotvec",
                 "from_matrix", "power", "angle_between")


@dataclass
class Operation:
    """One benchmarked operation: inputs, comparison and implementations."""

    name: str
    make: Callable[[int, np.dtype, np.random.Generator], Inputs]
    #: "quat" (up to sign), "exact", "euler:SEQ", "rotvec" or "value".
    compare: str
    impls: dict[str, Adapter]
    #: Tolerance multiplier over the dtype's base tolerance (may grow with n).
    tol: Callable[[int], float] = lambda n: 1.0
    notes: list[str] = field(default_factory=list)

    @property
    def kind(self) -> str:
        if self.name in MEMORY_BOUND:
            return "memory"
        if self.name in COMPUTE_BOUND:
            return "compute"
        return "other"


# --------------------------------------------------------------------------- inputs


def _unit(n: int, rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _cast(dtype: np.dtype, *arrays: np.ndarray) -> Inputs:
    return tuple(np.ascontiguousarray(a, dtype=dtype) for a in arrays)


def _one_quat(n, dtype, rng):
    return _cast(dtype, _unit(n, rng))


def _two_quats(n, dtype, rng):
    return _cast(dtype, _unit(n, rng), _unit(n, rng))


def _quat_vec(n, dtype, rng):
    return _cast(dtype, _unit(n, rng), rng.normal(size=(n, 3)))


def _interp(n, dtype, rng):
    return _cast(dtype, _unit(n, rng), _unit(n, rng), rng.random(n))


def _power(n, dtype, rng):
    q = _unit(n, rng)
    q[q[:, 0] < 0] *= -1.0  # w >= 0: q^t is then one rotation for every library
    return _cast(dtype, q, rng.uniform(-2.0, 2.0, n))


def _clustered(n, dtype, rng):
    """Rotations within ~0.01 rad of one, all with w > 0 (so chordal means agree)."""
    centre = np.array([0.8, 0.2, -0.4, 0.4])
    centre /= np.linalg.norm(centre)
    q = centre + 0.005 * rng.normal(size=(n, 4))
    return _cast(dtype, q / np.linalg.norm(q, axis=1, keepdims=True))


def _matrices(n, dtype, rng):
    return _cast(dtype, np_to_matrix(_unit(n, rng)))


def _rotvecs(n, dtype, rng):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return _cast(dtype, axis * rng.uniform(0.0, np.pi - 1e-3, (n, 1)))


def _angles(seq):
    def make(n, dtype, rng):
        a = rng.uniform(-np.pi, np.pi, (n, 3))
        if seq[0].lower() == seq[2].lower():
            a[:, 1] = rng.uniform(0.05, np.pi - 0.05, n)  # away from gimbal lock
        else:
            a[:, 1] = rng.uniform(-np.pi / 2 + 0.05, np.pi / 2 - 0.05, n)
        return _cast(dtype, a)

    return make


# --------------------------------------------------------------------------- adapters


def _plain(fn: Callable[..., Any]) -> Adapter:
    """An adapter calling ``fn(*inputs)``; the result is already an array."""
    return lambda x: ((lambda: fn(*x)), np.asarray)


def _qb_out(name: str) -> Adapter:
    """quatbatch's ``name(*inputs, out=out)`` into an output allocated once (like the floor's)."""

    def adapter(x):
        fn = getattr(_qb(), name)
        out = np.empty_like(fn(*x))
        return (lambda: fn(*x, out=out)), np.asarray

    return adapter


@cache
def _qb():
    import quatbatch

    return quatbatch


@cache
def _scipy_rotation():
    from scipy.spatial.transform import Rotation

    return Rotation


@cache
def _nq():
    import quaternion

    return quaternion


@cache
def _qn():
    import quaternionic

    return quaternionic


def _f64(a: np.ndarray) -> np.ndarray:
    return a if a.dtype == np.float64 else a.astype(np.float64)


def _wrap(x: Inputs, kinds: tuple[str, ...], quat: Callable[[np.ndarray], Any],
          other: Callable[[np.ndarray], Any] = lambda a: a) -> list[Any]:
    """Inputs of kind "q" (quaternions) through ``quat``, the others through ``other``."""
    return [quat(a) if k == "q" else other(a) for a, k in zip(x, kinds, strict=True)]


def _scipy_e2e(body: Callable[..., Any], *kinds: str) -> Adapter:
    """scipy end to end: quaternion inputs ("q") become Rotations inside the call."""

    def adapter(x):
        R = _scipy_rotation()

        def call():
            return body(R, *_wrap(x, kinds, lambda a: R.from_quat(a, scalar_first=True)))

        return call, _scipy_out

    return adapter


def _scipy_rot(body: Callable[..., Any], *kinds: str) -> Adapter:
    """scipy on prebuilt Rotation objects (built outside the timing)."""

    def adapter(x):
        R = _scipy_rotation()
        args = _wrap(x, kinds, lambda a: R.from_quat(a, scalar_first=True))
        return (lambda: body(R, *args)), _scipy_out

    return adapter


def _scipy_out(r: Any) -> np.ndarray:
    R = _scipy_rotation()
    return r.as_quat(scalar_first=True) if isinstance(r, R) else np.asarray(r)


def _nq_adapter(body: Callable[..., Any], *kinds: str) -> Adapter:
    """numpy-quaternion from float arrays ("q" inputs viewed as quaternion arrays)."""

    def adapter(x):
        nq = _nq()

        def call():
            return body(nq, *_wrap(x, kinds, lambda a: nq.as_quat_array(_f64(a)), _f64))

        return call, _nq_out

    return adapter


def _nq_out(r: Any) -> np.ndarray:
    r = np.asarray(r)
    return _nq().as_float_array(r) if r.dtype == np.dtype(_nq().quaternion) else r


def _qn_adapter(body: Callable[..., Any], *kinds: str) -> Adapter:
    """quaternionic from float arrays ("q" inputs viewed as quaternionic arrays)."""

    def adapter(x):
        qn = _qn()

        def call():
            return body(qn, *_wrap(x, kinds, lambda a: qn.array(_f64(a)), _f64))

        return call, lambda r: np.asarray(r.ndarray if hasattr(r, "ndarray") else r)

    return adapter


def _nq_rotate(nq, Q, v):
    return nq.as_vector_part(Q * nq.from_vector_part(v) * Q.conj())


def _qn_rotate(qn, Q, v):
    return (Q * qn.array.from_vector_part(v) * Q.conj()).vector


def _short_arc_qn(qn, P, Q, t):
    """quaternionic slerp, after flipping q where p·q < 0 (see NOTES)."""
    dot = np.sum(P.ndarray * Q.ndarray, axis=-1)
    Q = qn.array(np.where(dot[:, None] < 0, -Q.ndarray, Q.ndarray))
    return qn.slerp(P, Q, t)


def _scipy_slerp(R, p, q, t):
    return p * R.from_rotvec(t[:, None] * (p.inv() * q).as_rotvec())


def _scipy_power(R, q, t):
    return R.from_rotvec(t[:, None] * q.as_rotvec())


def _cumprod_tol(n: int) -> float:
    return 50.0 * math.sqrt(max(n, 1))


#: Notes shown under an operation's table.
NOTES = {
    "slerp": "Short arc checked each run: numpy-quaternion's `np.slerp_vectorized` is timed as "
    "is (it must agree with scipy to be timed); quaternionic's `slerp` is timed after flipping "
    "q where p·q < 0, flip included.",
    "nlerp": "No peer library has nlerp; scipy has none either.",
    "cumprod": "scipy and quaternionic have no cumulative product (quaternionic's ufuncs refuse "
    "`accumulate`); a running product has no straightforward vectorized NumPy formula.",
    "mean": "Inputs are clustered rotations (spread ~0.01 rad) so that numpy-quaternion's "
    "chordal rotor mean (normalized sum) agrees with the eigenvector mean to ~1e-5.",
    "power": "Inputs have w >= 0 so q^t is one rotation for every library; scipy's is "
    "from_rotvec(t * as_rotvec()).",
    "angle_between": "scipy: (p.inv() * q).magnitude(); NumPy: 2 arccos|p·q|.",
    "canonicalize": "scipy: as_quat(canonical=True); quaternionic: `.canonicalized`.",
}


def _euler_ops() -> dict[str, Operation]:
    ops = {}
    for seq in EULER_SEQS:
        fe = {
            QB: _plain(lambda a, s=seq: _qb().from_euler(a, s)),
            SCIPY: _scipy_e2e(lambda R, a, s=seq: R.from_euler(s, a), "a"),
            SCIPY_ROT: _scipy_rot(lambda R, a, s=seq: R.from_euler(s, a), "a"),
            NUMPY: _plain(lambda a, s=seq: np_from_euler(a, s)),
        }
        te = {
            QB: _plain(lambda q, s=seq: _qb().to_euler(q, s)),
            SCIPY: _scipy_e2e(lambda R, q, s=seq: q.as_euler(s), "q"),
            SCIPY_ROT: _scipy_rot(lambda R, q, s=seq: q.as_euler(s), "q"),
            NUMPY: _plain(lambda q, s=seq: np_to_euler(q, s)),
        }
        if seq == "ZYZ":  # the only sequence the quaternion libraries have (intrinsic ZYZ)
            fe[NQ] = _nq_adapter(lambda nq, a: nq.from_euler_angles(a), "a")
            fe[QN] = _qn_adapter(lambda qn, a: qn.array.from_euler_angles(a), "a")
            te[NQ] = _nq_adapter(lambda nq, Q: nq.as_euler_angles(Q), "q")
            te[QN] = _qn_adapter(lambda qn, Q: Q.to_euler_angles, "q")
        ops[f"from_euler[{seq}]"] = Operation(f"from_euler[{seq}]", _angles(seq), "quat", fe)
        ops[f"to_euler[{seq}]"] = Operation(f"to_euler[{seq}]", _one_quat, f"euler:{seq}", te)
    return ops


@cache
def operations() -> dict[str, Operation]:
    """Every benchmarked operation, by name, in report order."""
    ops: dict[str, Operation] = {}

    def add(name, make, compare, impls, **kw):
        ops[name] = Operation(name, make, compare, impls, notes=[NOTES[name]] if name in NOTES
                              else [], **kw)

    add("multiply", _two_quats, "quat", {
        QB: _plain(lambda p, q: _qb().multiply(p, q)),
        QB_OUT: _qb_out("multiply"),
        SCIPY: _scipy_e2e(lambda R, p, q: p * q, "q", "q"),
        SCIPY_ROT: _scipy_rot(lambda R, p, q: p * q, "q", "q"),
        NQ: _nq_adapter(lambda nq, P, Q: P * Q, "q", "q"),
        QN: _qn_adapter(lambda qn, P, Q: P * Q, "q", "q"),
        NUMPY: _plain(np_multiply),
    })
    add("rotate", _quat_vec, "value", {
        QB: _plain(lambda q, v: _qb().rotate(q, v)),
        QB_OUT: _qb_out("rotate"),
        SCIPY: _scipy_e2e(lambda R, q, v: q.apply(v), "q", "v"),
        SCIPY_ROT: _scipy_rot(lambda R, q, v: q.apply(v), "q", "v"),
        NQ: _nq_adapter(_nq_rotate, "q", "v"),
        QN: _qn_adapter(_qn_rotate, "q", "v"),
        NUMPY: _plain(np_rotate),
    })
    add("to_matrix", _one_quat, "value", {
        QB: _plain(lambda q: _qb().to_matrix(q)),
        QB_OUT: _qb_out("to_matrix"),
        SCIPY: _scipy_e2e(lambda R, q: q.as_matrix(), "q"),
        SCIPY_ROT: _scipy_rot(lambda R, q: q.as_matrix(), "q"),
        NQ: _nq_adapter(lambda nq, Q: nq.as_rotation_matrix(Q), "q"),
        QN: _qn_adapter(lambda qn, Q: Q.to_rotation_matrix, "q"),
        NUMPY: _plain(np_to_matrix),
    })
    add("from_matrix", _matrices, "quat", {
        QB: _plain(lambda m: _qb().from_matrix(m)),
        SCIPY: _scipy_e2e(lambda R, m: R.from_matrix(m), "m"),
        SCIPY_ROT: _scipy_rot(lambda R, m: R.from_matrix(m), "m"),
        NQ: _nq_adapter(lambda nq, m: nq.from_rotation_matrix(m, nonorthogonal=False), "m"),
        QN: _qn_adapter(lambda qn, m: qn.array.from_rotation_matrix(m, nonorthogonal=False),
                        "m"),
        NUMPY: _plain(np_from_matrix),
    })
    euler = _euler_ops()
    for seq in EULER_SEQS:
        ops[f"from_euler[{seq}]"] = euler[f"from_euler[{seq}]"]
    for seq in EULER_SEQS:
        ops[f"to_euler[{seq}]"] = euler[f"to_euler[{seq}]"]
    add("to_rotvec", _one_quat, "rotvec", {
        QB: _plain(lambda q: _qb().to_rotvec(q)),
        SCIPY: _scipy_e2e(lambda R, q: q.as_rotvec(), "q"),
        SCIPY_ROT: _scipy_rot(lambda R, q: q.as_rotvec(), "q"),
        NQ: _nq_adapter(lambda nq, Q: nq.as_rotation_vector(Q), "q"),
        QN: _qn_adapter(lambda qn, Q: Q.to_rotation_vector, "q"),
        NUMPY: _plain(np_to_rotvec),
    })
    add("from_rotvec", _rotvecs, "quat", {
        QB: _plain(lambda r: _qb().from_rotvec(r)),
        SCIPY: _scipy_e2e(lambda R, r: R.from_rotvec(r), "r"),
        SCIPY_ROT: _scipy_rot(lambda R, r: R.from_rotvec(r), "r"),
        NQ: _nq_adapter(lambda nq, r: nq.from_rotation_vector(r), "r"),
        QN: _qn_adapter(lambda qn, r: qn.array.from_rotation_vector(r), "r"),
        NUMPY: _plain(np_from_rotvec),
    })
    add("slerp", _interp, "quat", {
        QB: _plain(lambda p, q, t: _qb().slerp(p, q, t)),
        SCIPY: _scipy_e2e(_scipy_slerp, "q", "q", "t"),
        SCIPY_ROT: _scipy_rot(_scipy_slerp, "q", "q", "t"),
        NQ: _nq_adapter(lambda nq, P, Q, t: np.slerp_vectorized(P, Q, t), "q", "q", "t"),
        QN: _qn_adapter(_short_arc_qn, "q", "q", "t"),
        NUMPY: _plain(np_slerp),
    })
    add("nlerp", _interp, "quat", {
        QB: _plain(lambda p, q, t: _qb().nlerp(p, q, t)),
        NUMPY: _plain(np_nlerp),
    })
    add("normalize", _one_quat, "quat", {
        QB: _plain(lambda q: _qb().normalize(q)),
        QB_OUT: _qb_out("normalize"),
        SCIPY: _scipy_e2e(lambda R, q: q, "q"),  # from_quat normalizes
        NQ: _nq_adapter(lambda nq, Q: np.normalized(Q), "q"),
        QN: _qn_adapter(lambda qn, Q: Q.normalized, "q"),
        NUMPY: _plain(np_normalize),
    })
    add("conjugate", _one_quat, "quat", {
        QB: _plain(lambda q: _qb().conjugate(q)),
        QB_OUT: _qb_out("conjugate"),
        SCIPY: _scipy_e2e(lambda R, q: q.inv(), "q"),
        SCIPY_ROT: _scipy_rot(lambda R, q: q.inv(), "q"),
        NQ: _nq_adapter(lambda nq, Q: Q.conj(), "q"),
        QN: _qn_adapter(lambda qn, Q: Q.conj(), "q"),
        NUMPY: _plain(np_conjugate),
    })
    add("inverse", _one_quat, "quat", {
        QB: _plain(lambda q: _qb().inverse(q)),
        QB_OUT: _qb_out("inverse"),
        SCIPY: _scipy_e2e(lambda R, q: q.inv(), "q"),
        SCIPY_ROT: _scipy_rot(lambda R, q: q.inv(), "q"),
        NQ: _nq_adapter(lambda nq, Q: np.reciprocal(Q), "q"),
        QN: _qn_adapter(lambda qn, Q: Q.inverse, "q"),
        NUMPY: _plain(np_inverse),
    })
    add("cumprod", _one_quat, "quat", {
        QB: _plain(lambda q: _qb().cumprod(q)),
        NQ: _nq_adapter(lambda nq, Q: np.multiply.accumulate(Q), "q"),
    }, tol=_cumprod_tol)
    add("mean", _clustered, "quat", {
        QB: _plain(lambda q: _qb().mean(q)),
        SCIPY: _scipy_e2e(lambda R, q: q.mean(), "q"),
        SCIPY_ROT: _scipy_rot(lambda R, q: q.mean(), "q"),
        NQ: _nq_adapter(lambda nq, Q: nq.mean_rotor_in_chordal_metric(Q), "q"),
        NUMPY: _plain(np_mean),
    }, tol=lambda n: 1e4)
    add("canonicalize", _one_quat, "exact", {
        QB: _plain(lambda q: _qb().canonicalize(q)),
        QB_OUT: _qb_out("canonicalize"),
        SCIPY: _scipy_e2e(lambda R, q: q.as_quat(canonical=True, scalar_first=True), "q"),
        SCIPY_ROT: _scipy_rot(lambda R, q: q.as_quat(canonical=True, scalar_first=True), "q"),
        QN: _qn_adapter(lambda qn, Q: Q.canonicalized, "q"),
        NUMPY: _plain(np_canonicalize),
    })
    add("power", _power, "quat", {
        QB: _plain(lambda q, t: _qb().power(q, t)),
        SCIPY: _scipy_e2e(_scipy_power, "q", "t"),
        SCIPY_ROT: _scipy_rot(_scipy_power, "q", "t"),
        NQ: _nq_adapter(lambda nq, Q, t: np.power(Q, t), "q", "t"),
        QN: _qn_adapter(lambda qn, Q, t: np.float_power(Q, t), "q", "t"),
        NUMPY: _plain(np_power),
    })
    add("angle_between", _two_quats, "value", {
        QB: _plain(lambda p, q: _qb().angle_between(p, q)),
        SCIPY: _scipy_e2e(lambda R, p, q: (p.inv() * q).magnitude(), "q", "q"),
        SCIPY_ROT: _scipy_rot(lambda R, p, q: (p.inv() * q).magnitude(), "q", "q"),
        NQ: _nq_adapter(lambda nq, P, Q: nq.rotation_intrinsic_distance(P, Q), "q", "q"),
        QN: _qn_adapter(lambda qn, P, Q: qn.distance.rotation.intrinsic(P, Q), "q", "q"),
        NUMPY: _plain(np_angle_between),
    })
    return ops


def raw_peer_slerps() -> dict[str, Adapter]:
    """Peer slerps as they come (no flip), to check and report whether they take the short arc."""
    return {QN: _qn_adapter(lambda qn, P, Q, t: qn.slerp(P, Q, t), "q", "q", "t")}
