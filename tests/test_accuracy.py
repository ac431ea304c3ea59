"""Accuracy against a 50-digit mpmath reference, and against scipy's error on the same inputs.

For each operation the float64 result is compared with the exact result of the
same mathematical function evaluated in mpmath on the same float64 inputs. The
figure is the maximum absolute component error in units of eps = 2**-52; the
bounds come from the core issue: 4 eps for multiply, rotate, to_matrix,
from_matrix and normalize; 16 eps for rotation vectors, Euler angles (measured
on the rotation they encode, rows within 1e-4 rad of gimbal lock excluded),
slerp, angle_between and the axis-angle angle. Ours must also never be worse
than twice scipy's maximum error on the same inputs (with a floor of 1 eps,
since twice zero is no bound). Run with ``-s`` to see the table.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EPS64, EULER_SEQS, edge_quaternions, random_quaternions
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb

mpmath = pytest.importorskip("mpmath")
mp = mpmath.mp
mp.dps = 50

N = 400
FIGURES: dict[str, tuple[float, float | None, float]] = {}


def _q_inputs():
    return np.concatenate([random_quaternions(N, seed=11), edge_quaternions()])


def M(x):
    return mp.mpf(float(x))


def mp_q(row):
    return [M(c) for c in row]


def mp_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def mp_unit(q):
    n = mp.sqrt(sum(c * c for c in q))
    return [c / n for c in q]


def mp_matrix(q):
    w, x, y, z = mp_unit(q)
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def mp_rotvec(q):
    w, x, y, z = q
    s = mp.sqrt(x * x + y * y + z * z)
    if s == 0:
        return [mp.mpf(0)] * 3
    angle = 2 * mp.atan2(s, abs(w))
    # a half turn (w = 0) has two rotation vectors; scipy's (and ours) has the first
    # non-zero component positive
    first = next(c for c in (x, y, z) if c != 0)
    f = angle / s * (1 if (w > 0 or (w == 0 and first > 0)) else -1)
    return [f * x, f * y, f * z]


def mp_from_rotvec(r):
    th = mp.sqrt(sum(c * c for c in r))
    if th == 0:
        return [mp.mpf(1), mp.mpf(0), mp.mpf(0), mp.mpf(0)]
    f = mp.sin(th / 2) / th
    return [mp.cos(th / 2)] + [f * c for c in r]


def mp_elementary(axis, angle):
    q = [mp.cos(angle / 2), mp.mpf(0), mp.mpf(0), mp.mpf(0)]
    q[1 + "xyz".index(axis)] = mp.sin(angle / 2)
    return q


def mp_from_euler(angles, seq):
    qs = [mp_elementary(a.lower(), M(t)) for a, t in zip(seq, angles)]
    out = [mp.mpf(1), mp.mpf(0), mp.mpf(0), mp.mpf(0)]
    for e in qs:  # intrinsic: right-multiply each new axis; extrinsic: left-multiply
        out = mp_mul(out, e) if seq.isupper() else mp_mul(e, out)
    return out


def err_q(ours, ref):
    """Max component error of ``ours`` against mp quaternion ``ref``, up to sign, in eps.

    NaN (or inf) if any component of ``ours`` is not finite: Python's ``max`` would
    otherwise drop a NaN component unless it came first.
    """
    if not np.all(np.isfinite(np.asarray(ours, dtype=np.float64))):
        return float("nan")
    ours = [M(c) for c in ours]
    d1 = max(abs(a - b) for a, b in zip(ours, ref))
    d2 = max(abs(a + b) for a, b in zip(ours, ref))
    return float(min(d1, d2)) / EPS64


def err_v(ours, ref):
    if not np.all(np.isfinite(np.asarray(ours, dtype=np.float64))):
        return float("nan")
    return float(max(abs(M(a) - b) for a, b in zip(np.ravel(ours), ref))) / EPS64


def worst(errors, what="output") -> float:
    """The largest per-row error; a NaN or inf row (the mp reference is finite) fails, by row."""
    e = np.array(list(errors), dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(e))
    assert bad.size == 0, f"{what}: not finite at {bad.size} row(s), first {bad[:10].tolist()}"
    return float(e.max()) if e.size else 0.0


def record(name, ours_err, scipy_err, bound):
    FIGURES[name] = (ours_err, scipy_err, bound)
    assert ours_err <= bound, f"{name}: {ours_err:.2f} eps > bound {bound} eps"
    if scipy_err is not None:
        assert ours_err <= max(2 * scipy_err, 1.0), (
            f"{name}: {ours_err:.2f} eps is worse than twice scipy's {scipy_err:.2f} eps"
        )


def test_multiply():
    p = _q_inputs()
    q = np.roll(p, 3, axis=0)
    ours = qb.multiply(p, q)
    theirs = (
        Rotation.from_quat(p, scalar_first=True) * Rotation.from_quat(q, scalar_first=True)
    ).as_quat(scalar_first=True)
    refs = [mp_mul(mp_q(a), mp_q(b)) for a, b in zip(p, q)]
    # scipy normalizes its inputs, so its reference is the product of the unit inputs
    refs_unit = [mp_mul(mp_unit(mp_q(a)), mp_unit(mp_q(b))) for a, b in zip(p, q)]
    record(
        "multiply",
        worst(err_q(o, r) for o, r in zip(ours, refs)),
        worst(err_q(o, r) for o, r in zip(theirs, refs_unit)),
        4,
    )


def test_rotate():
    q = _q_inputs()
    v = np.random.default_rng(5).uniform(-1, 1, size=(len(q), 3))
    ours = qb.rotate(q, v)
    theirs = Rotation.from_quat(q, scalar_first=True).apply(v)
    refs = []
    for a, b in zip(q, v):
        R = mp_matrix(mp_q(a))
        refs.append([sum(R[i][j] * M(b[j]) for j in range(3)) for i in range(3)])
    record(
        "rotate",
        worst(err_v(o, r) for o, r in zip(ours, refs)),
        worst(err_v(o, r) for o, r in zip(theirs, refs)),
        4,
    )


def test_to_matrix():
    q = _q_inputs()
    ours = qb.to_matrix(q)
    theirs = Rotation.from_quat(q, scalar_first=True).as_matrix()
    refs = [[c for row in mp_matrix(mp_q(a)) for c in row] for a in q]
    record(
        "to_matrix",
        worst(err_v(o, r) for o, r in zip(ours, refs)),
        worst(err_v(o, r) for o, r in zip(theirs, refs)),
        4,
    )


def test_from_matrix():
    q = _q_inputs()
    exact = [mp_unit(mp_q(a)) for a in q]
    m = np.array([[[float(c) for c in row] for row in mp_matrix(e)] for e in exact])
    ours = qb.from_matrix(m)
    theirs = Rotation.from_matrix(m).as_quat(scalar_first=True)
    record(
        "from_matrix",
        worst(err_q(o, r) for o, r in zip(ours, exact)),
        worst(err_q(o, r) for o, r in zip(theirs, exact)),
        4,
    )


def test_normalize():
    q = _q_inputs() * np.random.default_rng(2).uniform(0.01, 100, size=(1, 1))
    q = q * np.random.default_rng(3).uniform(0.5, 2.0, size=(len(q), 1))
    ours = qb.normalize(q)
    theirs = Rotation.from_quat(q, scalar_first=True).as_quat(scalar_first=True)
    refs = [mp_unit(mp_q(a)) for a in q]
    record(
        "normalize",
        worst(err_q(o, r) for o, r in zip(ours, refs)),
        worst(err_q(o, r) for o, r in zip(theirs, refs)),
        4,
    )


def test_rotvec_both_ways():
    q = _q_inputs()
    ours = qb.to_rotvec(q)
    theirs = Rotation.from_quat(q, scalar_first=True).as_rotvec()
    refs = [mp_rotvec(mp_unit(mp_q(a))) for a in q]
    record(
        "to_rotvec",
        worst(err_v(o, r) for o, r in zip(ours, refs)),
        worst(err_v(o, r) for o, r in zip(theirs, refs)),
        16,
    )
    rng = np.random.default_rng(9)
    r = rng.normal(size=(N, 3))
    r *= (rng.uniform(0, np.pi, size=N) / np.linalg.norm(r, axis=1))[:, None]
    r = np.concatenate([r, [[1e-10, 0, 0], [0, 1e-4, -2e-4], [0, 0, np.pi], [1e-3, 1e-3, 0]]])
    ours = qb.from_rotvec(r)
    theirs = Rotation.from_rotvec(r).as_quat(scalar_first=True)
    refs = [mp_from_rotvec([M(c) for c in a]) for a in r]
    record(
        "from_rotvec",
        worst(err_q(o, rr) for o, rr in zip(ours, refs)),
        worst(err_q(o, rr) for o, rr in zip(theirs, refs)),
        16,
    )


def _gimbal_distance(angles, seq):
    mid = angles[:, 1]
    if seq[0].lower() == seq[2].lower():
        return np.minimum(np.abs(mid), np.abs(np.pi - mid))
    return np.abs(np.pi / 2 - np.abs(mid))


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")  # scipy's, on the edge sampler
@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_both_ways(seq):
    rng = np.random.default_rng(abs(hash(seq)) % 2**32)
    q = np.concatenate([random_quaternions(120, seed=21), edge_quaternions()])
    ours = qb.to_euler(q, seq)
    theirs = Rotation.from_quat(q, scalar_first=True).as_euler(seq)
    # written as "not near lock" so that a NaN row of ours is kept (and fails), not dropped
    keep = ~(_gimbal_distance(ours, seq) <= 1e-4) & ~(_gimbal_distance(theirs, seq) <= 1e-4)
    exact = [mp_unit(mp_q(a)) for a in q]
    # rows near gimbal lock count as 0 (not dropped), so a failure names the input row
    e_ours = worst(
        err_q(mp_from_euler_f(a, seq), r) if k else 0.0 for a, r, k in zip(ours, exact, keep)
    )
    e_theirs = worst(
        err_q(mp_from_euler_f(a, seq), r) if k else 0.0 for a, r, k in zip(theirs, exact, keep)
    )
    record(f"to_euler {seq}", e_ours, e_theirs, 16)

    lo, hi = (0.0, np.pi) if seq[0].lower() == seq[2].lower() else (-np.pi / 2, np.pi / 2)
    angles = np.stack(
        [
            rng.uniform(-np.pi, np.pi, 120),
            rng.uniform(lo, hi, 120),
            rng.uniform(-np.pi, np.pi, 120),
        ],
        axis=1,
    )
    ours = qb.from_euler(angles, seq)
    theirs = Rotation.from_euler(seq, angles).as_quat(scalar_first=True)
    refs = [mp_from_euler(a, seq) for a in angles]
    record(
        f"from_euler {seq}",
        worst(err_q(o, r) for o, r in zip(ours, refs)),
        worst(err_q(o, r) for o, r in zip(theirs, refs)),
        16,
    )


def mp_from_euler_f(angles, seq):
    """The rotation encoded by float64 angles, as floats (for err_q)."""
    return [float(c) for c in mp_from_euler(angles, seq)]


def mp_slerp(a, b, t):
    a = mp_unit(a)
    b = mp_unit(b)
    d = sum(x * y for x, y in zip(a, b))
    if d < 0:
        b = [-c for c in b]
        d = -d
    th = mp.acos(min(d, mp.mpf(1)))
    if th == 0:
        return a
    s0 = mp.sin((1 - t) * th) / mp.sin(th)
    s1 = mp.sin(t * th) / mp.sin(th)
    return [s0 * x + s1 * y for x, y in zip(a, b)]


def test_slerp():
    q0 = _q_inputs()
    q1 = np.concatenate([random_quaternions(N, seed=12), -edge_quaternions()[::-1]])
    # also pairs that nearly coincide
    near = q0[:50] + 1e-9 * np.random.default_rng(4).normal(size=(50, 4))
    q0 = np.concatenate([q0, q0[:50]])
    q1 = np.concatenate([q1, near])
    t = np.random.default_rng(6).uniform(0, 1, size=len(q0))
    ours = qb.slerp(q0, q1, t)
    theirs = np.array(
        [
            Slerp([0, 1], Rotation.from_quat(np.stack([a, b]), scalar_first=True))(tt).as_quat(
                scalar_first=True
            )
            for a, b, tt in zip(q0, q1, t)
        ]
    )
    refs = [mp_slerp(mp_q(a), mp_q(b), M(tt)) for a, b, tt in zip(q0, q1, t)]
    record(
        "slerp",
        worst(err_q(o, r) for o, r in zip(ours, refs)),
        worst(err_q(o, r) for o, r in zip(theirs, refs)),
        16,
    )


def mp_angle(q):
    w, x, y, z = q
    return 2 * mp.atan2(mp.sqrt(x * x + y * y + z * z), abs(w))


def test_angle_between_and_axis_angle():
    p = _q_inputs()
    q = np.roll(p, 5, axis=0)
    q[:20] = p[:20] + 1e-12  # tiny separations, where acos loses everything
    ours = qb.angle_between(p, q)
    theirs = (
        Rotation.from_quat(p, scalar_first=True).inv() * Rotation.from_quat(q, scalar_first=True)
    ).magnitude()
    refs = [
        mp_angle(mp_mul([a[0], -a[1], -a[2], -a[3]], b))
        for a, b in ((mp_q(x), mp_q(y)) for x, y in zip(p, q))
    ]
    record(
        "angle_between",
        worst(err_v([o], [r]) for o, r in zip(ours, refs)),
        worst(err_v([o], [r]) for o, r in zip(theirs, refs)),
        16,
    )
    _, angle = qb.to_axis_angle(p)
    theirs = Rotation.from_quat(p, scalar_first=True).magnitude()
    refs = [mp_angle(mp_q(a)) for a in p]
    record(
        "axis-angle angle",
        worst(err_v([o], [r]) for o, r in zip(angle, refs)),
        worst(err_v([o], [r]) for o, r in zip(theirs, refs)),
        16,
    )


def test_textbook_formulas_are_ruled_out():
    """Why the kernels use atan2 and 2/|q|^2: the textbook versions miss the bounds."""
    q = _q_inputs()
    refs = [mp_angle(mp_q(a)) for a in q]
    acos_angle = 2 * np.arccos(np.clip(np.abs(q[:, 0]), -1, 1))
    acos_err = worst(err_v([o], [r]) for o, r in zip(acos_angle, refs))
    assert acos_err > 16  # 2 acos(w) loses half the digits at small angles
    FIGURES["(textbook 2 acos(w) angle)"] = (acos_err, None, 16)
    # m00 = 1 - 2(y^2 + z^2) assumes |q| = 1 exactly; on input that is unit only to rounding
    # (float32 data promoted to float64, say) its error is the input's norm error, not eps.
    q32 = q.astype(np.float32).astype(np.float64)
    y, z = q32[:, 2], q32[:, 3]
    naive = 1 - 2 * (y * y + z * z)
    naive_err = worst(err_v([o], [mp_matrix(mp_q(a))[0][0]]) for o, a in zip(naive, q32))
    ours_err = worst(
        err_v([o], [mp_matrix(mp_q(a))[0][0]]) for o, a in zip(qb.to_matrix(q32)[:, 0, 0], q32)
    )
    assert naive_err > 4 >= ours_err
    FIGURES["(textbook 1-2(y2+z2))"] = (naive_err, None, 4)


def test_helpers_fail_on_one_nan_row():
    """A NaN row in our output must fail (and be named), wherever it sits among the rows."""
    refs = [mp_unit(mp_q(a)) for a in random_quaternions(5, seed=3)]
    good = [[float(c) for c in r] for r in refs]
    assert worst(err_q(o, r) for o, r in zip(good, refs)) <= 1
    for row in (0, 3):
        for comp in (0, 2):  # a NaN that Python's max would keep (first) or drop (later)
            bad = [list(g) for g in good]
            bad[row][comp] = float("nan")
            with pytest.raises(AssertionError, match=rf"not finite at 1 row\(s\), first \[{row}\]"):
                worst(err_q(o, r) for o, r in zip(bad, refs))
            with pytest.raises(AssertionError, match=rf"first \[{row}\]"):
                worst(err_v(o, r[:3]) for o, r in zip(bad, refs))
    inf = [list(g) for g in good]
    inf[4][1] = float("inf")
    with pytest.raises(AssertionError, match=r"first \[4\]"):
        worst(err_q(o, r) for o, r in zip(inf, refs))


def teardown_module(module):
    if FIGURES:
        print("\naccuracy vs 50-digit mpmath (max component error, eps = 2**-52)")
        print(f"{'operation':<22}{'quatbatch':>10}{'scipy':>10}{'bound':>8}")
        for name, (ours, theirs, bound) in FIGURES.items():
            s = f"{theirs:10.2f}" if theirs is not None else f"{'-':>10}"
            print(f"{name:<22}{ours:10.2f}{s}{bound:>8}")
