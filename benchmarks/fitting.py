"""Rotations fitted to data: every target of the fitting functions, side by side in one run.

``python -m benchmarks.fitting [--quick] [--write]`` times quatbatch's
``fit_rotation``, ``fit_rigid``, ``nearest_rotation``, ``from_two_vectors``,
``to_6d`` and ``from_6d`` against a Python loop over scipy's
``Rotation.align_vectors``, the batched NumPy formulas (``einsum`` for ``B``,
``np.linalg.svd`` on ``(N, 3, 3)`` and the det fix; Umeyama's; the cross
product and half-way vector; Gram-Schmidt) and NumPy's streaming floor, in
float64 and float32, all interleaved (:func:`benchmarks.harness.interleaved`:
a busy spell of the machine touches every one alike), and measures the
accuracy targets (a 50-digit mpmath q-method, noise-free recovery, nearly
degenerate sets against scipy). roma (torch) is an optional peer: skipped,
with the reason, where it does not import. ``--write`` keeps the rows in
``benchmarks/results/fitting.json``, rendered into ``BENCHMARKS.md`` ("Fitting rotations
to data"). Every implementation's answer is checked against quatbatch's before it is timed.

scipy's loop is timed on the first :data:`SCIPY_SETS` sets and scaled to the
whole batch (a Python loop of independent calls: its time is linear).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import harness
from .cases import floor_call

#: Sets and points of the point-set cases; rows of the per-row cases.
SETS, POINTS, ROWS = 100_000, 16, 1_000_000

#: The sets scipy's one-set-per-call loop is timed on (scaled to :data:`SETS`).
SCIPY_SETS = 2_000

EPS64 = float(np.finfo(np.float64).eps)
EPS32 = float(np.finfo(np.float32).eps)


# --------------------------------------------------------------------------- the peers


def numpy_fit_rotation(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The batched NumPy formula: ``einsum`` for ``B``, ``np.linalg.svd``, the det fix."""
    b = np.einsum("nki,nkj->nij", dst, src)
    u, _, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def numpy_umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, ...]:
    """Umeyama (1991), batched in NumPy: rotation matrices, translations, scales."""
    cs, cd = src.mean(axis=1), dst.mean(axis=1)
    xs, xd = src - cs[:, None], dst - cd[:, None]
    b = np.einsum("nki,nkj->nij", xd, xs) / src.shape[1]
    u, sv, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    sv[:, 2] *= d
    r = u @ vt
    s = sv.sum(axis=1) / np.mean(np.sum(xs * xs, axis=2), axis=1)
    t = cd - s[:, None] * np.einsum("nij,nj->ni", r, cs)
    return r, t, s


def numpy_nearest(m: np.ndarray) -> np.ndarray:
    """``np.linalg.svd`` on ``(N, 3, 3)`` and the det fix."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def numpy_two_vectors(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The NumPy formula: unit vectors, the half-way vector, the antiparallel branch."""
    a = u / np.linalg.norm(u, axis=1, keepdims=True)
    b = v / np.linalg.norm(v, axis=1, keepdims=True)
    h = a + b
    hn = np.linalg.norm(h, axis=1, keepdims=True)
    opposite = hn[:, 0] < 1e-12
    e = np.eye(3)[np.argmin(np.abs(a), axis=1)]
    normal = np.cross(a, e)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(opposite[:, None], normal, h / hn)
    w = np.where(opposite, 0.0, np.sum(a * h, axis=1))
    return np.concatenate([w[:, None], np.cross(a, h)], axis=1)


def numpy_gram_schmidt(x: np.ndarray) -> np.ndarray:
    """Zhou et al.'s Gram-Schmidt in NumPy: rotation matrices (columns b1, b2, b3)."""
    a1, a2 = x[:, :3], x[:, 3:]
    b1 = a1 / np.linalg.norm(a1, axis=1, keepdims=True)
    b2 = a2 - np.sum(b1 * a2, axis=1, keepdims=True) * b1
    b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
    return np.stack([b1, b2, np.cross(b1, b2)], axis=-1)


def scipy_loop(src: np.ndarray, dst: np.ndarray) -> list[Any]:
    """One ``align_vectors`` call per set (it rotates its second argument onto its first)."""
    from scipy.spatial.transform import Rotation

    return [Rotation.align_vectors(dst[i], src[i])[0] for i in range(len(src))]


def roma_peer() -> tuple[Callable[[np.ndarray, np.ndarray], Any] | None, str]:
    """roma's ``rigid_vectors_registration`` on CPU tensors, or None and why not."""
    try:
        import roma
        import torch
    except ImportError as exc:
        return None, (
            f"roma skipped: {exc.name} does not import here (PyPI's torch for Linux is the "
            "CUDA build, several GB of nvidia-* wheels; the CPU-only wheels are on PyTorch's own "
            "index, which this machine cannot reach)"
        )

    def run(src: np.ndarray, dst: np.ndarray) -> Any:
        return roma.rigid_vectors_registration(torch.from_numpy(src), torch.from_numpy(dst))

    return run, f"roma {roma.__version__}, torch {torch.__version__} (CPU)"


# --------------------------------------------------------------------------- the timings


@dataclass
class Row:
    """One target: what it compares, the target, the measured figure, whether it is met."""

    case: str
    target: str
    measured: str
    met: bool


def best(samplers: dict[str, Callable[[], Any]], rounds: int) -> dict[str, float]:
    """Best seconds per call of each, sampled interleaved."""
    found = harness.interleaved({k: harness.per_call(f) for k, f in samplers.items()}, rounds)
    return {k: min(v) for k, v in found.items()}


def _rotation_error(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    q, ref = np.asarray(q, np.float64), np.asarray(ref, np.float64)
    return np.minimum(np.abs(q - ref).max(-1), np.abs(q + ref).max(-1))


def _check(name: str, got: np.ndarray, ref: np.ndarray, tol: float) -> None:
    err = float(np.abs(np.asarray(got, np.float64) - ref).max())
    if not err <= tol:
        raise AssertionError(f"{name} disagrees with quatbatch: {err:.3g} > {tol:.3g}")


def time_point_sets(n: int, rounds: int, notes: list[str]) -> list[Row]:
    import quatbatch as qb

    rng = np.random.default_rng(0)
    src = rng.normal(size=(n, POINTS, 3))
    q = qb.random(n, rng=rng)
    dst = qb.rotate(q[:, None], src) + 0.01 * rng.normal(size=(n, POINTS, 3))
    similar = 1.7 * dst + rng.normal(size=(n, 1, 3))
    s32, d32, m32 = (a.astype(np.float32) for a in (src, dst, similar))
    got = qb.fit_rotation(src, dst)
    _check("NumPy formula", numpy_fit_rotation(src, dst), qb.to_matrix(got), 1e-9)
    r, t, s = numpy_umeyama(src, similar)
    gq, gt, gs = qb.fit_rigid(src, similar, scale=True)
    _check("NumPy Umeyama", np.concatenate([r.reshape(n, 9), t, s[:, None]], 1),
           np.concatenate([qb.to_matrix(gq).reshape(n, 9), gt, gs[:, None]], 1), 1e-8)  # fmt: skip
    few = min(SCIPY_SETS, n)
    _check("scipy", [qb.from_scipy(x) * np.sign(qb.from_scipy(x) @ got[i])
                     for i, x in enumerate(scipy_loop(src[:20], dst[:20]))], got[:20],
           1e-12)  # fmt: skip
    samplers: dict[str, Callable[[], Any]] = {
        "qb f64": lambda: qb.fit_rotation(src, dst),
        "qb f32": lambda: qb.fit_rotation(s32, d32),
        "numpy": lambda: numpy_fit_rotation(src, dst),
        "rigid f64": lambda: qb.fit_rigid(src, similar, scale=True),
        "rigid f32": lambda: qb.fit_rigid(s32, m32, scale=True),
        "umeyama": lambda: numpy_umeyama(src, similar),
        "scipy": lambda: scipy_loop(src[:few], dst[:few]),
    }
    roma_run, roma_note = roma_peer()
    notes.append(roma_note)
    if roma_run is not None:
        samplers["roma"] = lambda: roma_run(src, dst)
    t_ = best(samplers, rounds)
    scipy_all = t_["scipy"] * n / few
    err32 = _rotation_error(qb.fit_rotation(s32, d32), got).max() / EPS32
    rows = [
        Row(f"`fit_rotation`, {n:.0e} sets × {POINTS}, float64, vs scipy `align_vectors` loop",
            "≥ 200×", f"{scipy_all / t_['qb f64']:.0f}× ({scipy_all * 1e3:.0f} ms against "
            f"{t_['qb f64'] * 1e3:.1f} ms)", scipy_all / t_["qb f64"] >= 200),
        Row("`fit_rotation` vs the batched NumPy formula (einsum, svd, det fix)", "≥ 3×",
            f"{t_['numpy'] / t_['qb f64']:.1f}× ({t_['numpy'] * 1e3:.0f} ms)",
            t_["numpy"] / t_["qb f64"] >= 3),
        Row("`fit_rigid(scale=True)` vs the batched NumPy Umeyama formula", "≥ 3×",
            f"{t_['umeyama'] / t_['rigid f64']:.1f}× ({t_['rigid f64'] * 1e3:.1f} ms against "
            f"{t_['umeyama'] * 1e3:.0f} ms)", t_["umeyama"] / t_["rigid f64"] >= 3),
        Row("float32 `fit_rotation` speed / float64", "≥ 1.5×",
            f"{t_['qb f64'] / t_['qb f32']:.2f}×", t_["qb f64"] / t_["qb f32"] >= 1.5),
        Row("float32 `fit_rigid` speed / float64", "≥ 1.5×",
            f"{t_['rigid f64'] / t_['rigid f32']:.2f}×", t_["rigid f64"] / t_["rigid f32"] >= 1.5),
        Row("float32 `fit_rotation` error on these (well-conditioned) sets", "≤ 16 float32 eps",
            f"{err32:.1f} eps", err32 <= 16),
    ]  # fmt: skip
    if "roma" in t_:
        rows.append(Row("`fit_rotation` vs roma `rigid_vectors_registration` (CPU)", "reference",
                        f"{t_['roma'] / t_['qb f64']:.1f}×", True))  # fmt: skip
    return rows


def time_rows(n: int, rounds: int) -> list[Row]:
    import quatbatch as qb

    rng = np.random.default_rng(1)
    q = qb.random(n, rng=rng)
    m = qb.to_matrix(q) + 0.05 * rng.normal(size=(n, 3, 3))
    u, v = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    x = rng.normal(size=(n, 6))
    m32, u32, v32, q32, x32 = (a.astype(np.float32) for a in (m, u, v, q, x))
    _check("NumPy svd", numpy_nearest(m), qb.to_matrix(qb.nearest_rotation(m)), 1e-9)
    _check("NumPy two vectors", np.abs(numpy_two_vectors(u, v)),
           np.abs(qb.from_two_vectors(u, v)), 1e-12)  # fmt: skip
    _check("NumPy Gram-Schmidt", numpy_gram_schmidt(x), qb.to_matrix(qb.from_6d(x)), 1e-12)
    six = qb.to_6d(q)
    floor = floor_call(q.nbytes + six.nbytes, np.float64)
    floor32 = floor_call(q32.nbytes + six.astype(np.float32).nbytes, np.float32)
    t = best({
        "nearest f64": lambda: qb.nearest_rotation(m),
        "nearest f32": lambda: qb.nearest_rotation(m32),
        "svd": lambda: numpy_nearest(m),
        "two f64": lambda: qb.from_two_vectors(u, v),
        "two f32": lambda: qb.from_two_vectors(u32, v32),
        "two numpy": lambda: numpy_two_vectors(u, v),
        "to_6d f64": lambda: qb.to_6d(q), "to_6d f32": lambda: qb.to_6d(q32),
        "floor": floor, "floor32": floor32,
        "from_6d f64": lambda: qb.from_6d(x), "from_6d f32": lambda: qb.from_6d(x32),
        "gram-schmidt": lambda: numpy_gram_schmidt(x),
    }, rounds)  # fmt: skip
    return [
        Row(f"`nearest_rotation`, {n:.0e} matrices, vs batched `np.linalg.svd` + det fix", "≥ 3×",
            f"{t['svd'] / t['nearest f64']:.1f}× ({t['nearest f64'] * 1e3:.0f} ms against "
            f"{t['svd'] * 1e3:.0f} ms)", t["svd"] / t["nearest f64"] >= 3),
        Row(f"`from_two_vectors`, {n:.0e} pairs, vs the NumPy formula", "≥ 2×",
            f"{t['two numpy'] / t['two f64']:.1f}× ({t['two f64'] * 1e3:.1f} ms against "
            f"{t['two numpy'] * 1e3:.0f} ms)", t["two numpy"] / t["two f64"] >= 2),
        Row(f"`to_6d`, {n:.0e}, time / NumPy streaming floor (float64; float32)", "≤ 1.2",
            f"{t['to_6d f64'] / t['floor']:.2f}; {t['to_6d f32'] / t['floor32']:.2f}",
            t["to_6d f64"] / t["floor"] <= 1.2),
        Row(f"`from_6d`, {n:.0e}, vs the NumPy Gram-Schmidt (matrices only)", "≥ 2×",
            f"{t['gram-schmidt'] / t['from_6d f64']:.1f}× ({t['from_6d f64'] * 1e3:.1f} ms "
            f"against {t['gram-schmidt'] * 1e3:.0f} ms)",
            t["gram-schmidt"] / t["from_6d f64"] >= 2),
        Row("float32 speed / float64: nearest_rotation, from_two_vectors, to_6d, from_6d",
            "≥ 1.5×", ", ".join(f"{t[k + ' f64'] / t[k + ' f32']:.2f}×"
                                for k in ("nearest", "two", "to_6d", "from_6d")),
            min(t[k + " f64"] / t[k + " f32"] for k in ("nearest", "two", "to_6d", "from_6d"))
            >= 1.5),
    ]  # fmt: skip


# --------------------------------------------------------------------------- accuracy


def q_method_50_digits(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Davenport's q-method at 50 digits (mpmath) on the float inputs as given."""
    import mpmath

    with mpmath.workdps(50):
        b = mpmath.matrix(3, 3)
        for k in range(len(src)):
            for i in range(3):
                for j in range(3):
                    b[i, j] += mpmath.mpf(float(dst[k, i])) * mpmath.mpf(float(src[k, j]))
        n = mpmath.matrix([
            [b[0, 0] + b[1, 1] + b[2, 2], b[2, 1] - b[1, 2], b[0, 2] - b[2, 0], b[1, 0] - b[0, 1]],
            [b[2, 1] - b[1, 2], b[0, 0] - b[1, 1] - b[2, 2], b[1, 0] + b[0, 1], b[0, 2] + b[2, 0]],
            [b[0, 2] - b[2, 0], b[1, 0] + b[0, 1], b[1, 1] - b[0, 0] - b[2, 2], b[2, 1] + b[1, 2]],
            [b[1, 0] - b[0, 1], b[0, 2] + b[2, 0], b[2, 1] + b[1, 2], b[2, 2] - b[0, 0] - b[1, 1]],
        ])  # fmt: skip
        e, v = mpmath.eigsy(n)
        top = max(range(4), key=lambda j: e[j])
        return np.array([float(v[r, top]) for r in range(4)])


def accuracy(sets: int) -> list[Row]:
    from scipy.spatial.transform import Rotation

    import quatbatch as qb

    rng = np.random.default_rng(2)
    src = rng.normal(size=(2000, 8, 3))
    q = qb.random(2000, rng=rng)
    clean = _rotation_error(qb.fit_rotation(src, qb.rotate(q[:, None], src)), q).max() / EPS64
    noisy = qb.rotate(q[:sets, None], src[:sets]) + 0.01 * rng.normal(size=(sets, 8, 3))
    ref = np.array([q_method_50_digits(src[i], noisy[i]) for i in range(sets)])
    digits = _rotation_error(qb.fit_rotation(src[:sets], noisy), ref).max() / EPS64
    rows = [
        Row("noise-free sets (2,000 × 8 points): error of the recovered rotation", "≤ 8 eps",
            f"{clean:.1f} eps", clean <= 8),
        Row(f"noisy well-conditioned sets ({sets}): against the 50-digit q-method", "≤ 16 eps",
            f"{digits:.1f} eps", digits <= 16),
    ]  # fmt: skip
    figures, worse = [], False
    for gap in (1e-2, 1e-4, 1e-6, 1e-8):
        s = np.zeros((sets, 16, 3))
        s[..., 0] = rng.normal(size=(sets, 16))
        s[..., 1:] = np.sqrt(gap) * rng.normal(size=(sets, 16, 2))
        qq = qb.random(sets, rng=rng)
        d = qb.rotate(qq[:, None], s) + 1e-3 * np.sqrt(gap) * rng.normal(size=(sets, 16, 3))
        r = np.array([q_method_50_digits(s[i], d[i]) for i in range(sets)])
        ours = _rotation_error(qb.fit_rotation(s, d), r) / EPS64
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            theirs = _rotation_error([qb.from_scipy(Rotation.align_vectors(d[i], s[i])[0])
                                      for i in range(sets)], r) / EPS64  # fmt: skip
        figures.append(f"{gap:.0e}: {ours.max():.0f} / {theirs.max():.0f}")
        worse |= bool(ours.max() > 2 * theirs.max() + 4)
    rows.append(Row(f"nearly degenerate sets ({sets} per gap), worst eps, ours / scipy",
                    "no worse than scipy", "; ".join(figures), not worse))  # fmt: skip
    return rows


# --------------------------------------------------------------------------- the report


def markdown(raw: dict[str, Any]) -> str:
    """The report's fitting section, from ``--write``'s results."""
    lines = [
        "## Fitting rotations to data",
        "",
        f"`{raw['command']}` on {raw['machine']} ({raw['cores']} cores; load averages before the "
        f"run {tuple(raw['loadavg'])}); quatbatch's time against each peer's, the peers timed in "
        "the same rounds (best of the rounds). " + " ".join(raw["notes"]),
        "",
        "| case | target | measured | met |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r['case']} | {r['target']} | {r['measured']} | {'yes' if r['met'] else 'no'} |"
              for r in raw["rows"]]  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fitting",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--quick", action="store_true", help="a tenth of the sizes, 3 rounds")
    parser.add_argument("--rounds", type=int, default=7, help="timing rounds (default 7)")
    parser.add_argument("--write", action="store_true", help="write BENCHMARKS.md's section")
    args = parser.parse_args(argv)
    scale = 10 if args.quick else 1
    rounds = 3 if args.quick else args.rounds
    loadavg = harness.loadavg()
    notes = ["OPENBLAS_CORETYPE is " + (os.environ.get("OPENBLAS_CORETYPE") or "unset") + "."]
    rows = time_point_sets(SETS // scale, rounds, notes)
    rows += time_rows(ROWS // scale, rounds)
    rows += accuracy(60 // scale * 2 if args.quick else 60)
    raw = {"command": "python -m benchmarks.fitting" + " ".join([""] + (argv or sys.argv[1:])),
           "machine": platform.machine(), "cores": os.cpu_count(), "loadavg": loadavg,
           "notes": notes, "rows": [r.__dict__ for r in rows]}  # fmt: skip
    print(markdown(raw))
    if args.write:
        harness.save_results("fitting", raw)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
