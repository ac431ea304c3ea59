"""Small calls and start-up: the rows of the small-call issue, measured side by side.

* One rotation, ``(1, 4)`` arrays: quatbatch's call against the Numba call
  floor (a trivial jitted Hamilton product through its dispatcher plus one
  ``np.empty`` of the result), scipy end to end and numpy-quaternion's ufunc on
  prebuilt arrays; ``(4,)`` input against ``(1, 4)``; Python lists against
  arrays. In-process, best of interleaved repeats.
* From :mod:`benchmarks.startup` (fresh processes): cold first call (a new
  process, empty ``NUMBA_CACHE_DIR``: import plus one tiny call) against a new
  process that imports numba and compiles one trivial ``@njit`` function; warm
  first call (cache filled) against a new process that loads one trivial cached
  function; ``quatbatch demo`` with an empty cache against a warm one. Median
  of several fresh processes.
* Per kernel (also :mod:`benchmarks.startup`): compile seconds in a new process
  with an empty cache (the numba ``numba:compile`` events, inclusive of the
  helpers a kernel compiles), and each public call's first-call seconds cold
  and loaded from the cache.

``python -m benchmarks.small_calls [--runs N] [--no-demo] [--write]`` prints JSON;
``--write`` also saves it in ``benchmarks/results/`` and renders the report.
"""

from __future__ import annotations

import argparse
import json
import sys
import timeit
from typing import Any

from . import harness, startup

REPO = harness.REPO

SETUP = """
import numpy as np, quatbatch as qb
q = np.array([[0.5, 0.5, 0.5, 0.5]]); p = np.array([[0.9, 0.1, -0.3, 0.2]]) / 0.9747
v = np.array([[1.0, 2.0, 3.0]]); e = np.array([[0.1, 0.2, 0.3]])
p1, q1, v1, e1 = p[0].copy(), q[0].copy(), v[0].copy(), e[0].copy()  # (4,) and (3,) arrays
"""

#: quatbatch's calls: (1, 4) arrays, (4,) arrays, Python lists. The (4,) arrays are built
#: in the set-up, like the (1, 4) ones: indexing ``p[0]`` in the statement would time
#: NumPy making two views (0.1 µs each) along with the call.
CALLS = {
    "multiply": ("qb.multiply(p, q)", "qb.multiply(p1, q1)",
                 "qb.multiply([0.5, 0.5, 0.5, 0.5], [1.0, 0.0, 0.0, 0.0])"),
    "rotate": ("qb.rotate(q, v)", "qb.rotate(q1, v1)", "qb.rotate([0.5, 0.5, 0.5, 0.5], "
               "[1.0, 2.0, 3.0])"),
    "to_matrix": ("qb.to_matrix(q)", "qb.to_matrix(q1)", "qb.to_matrix([0.5, 0.5, 0.5, 0.5])"),
    "from_euler": ("qb.from_euler(e, 'xyz')", "qb.from_euler(e1, 'xyz')",
                   "qb.from_euler([0.1, 0.2, 0.3], 'xyz')"),
    "slerp": ("qb.slerp(p, q, 0.3)", "qb.slerp(p1, q1, 0.3)",
              "qb.slerp([0.5, 0.5, 0.5, 0.5], [1.0, 0.0, 0.0, 0.0], 0.3)"),
}  # fmt: skip

SCIPY = {
    "multiply": "R.from_quat(p, scalar_first=True) * R.from_quat(q, scalar_first=True)",
    "rotate": "R.from_quat(q, scalar_first=True).apply(v)",
    "to_matrix": "R.from_quat(q, scalar_first=True).as_matrix()",
    "from_euler": "R.from_euler('xyz', e).as_quat(scalar_first=True)",
    "slerp": "Slerp([0.0, 1.0], R.from_quat(np.concatenate([p, q]), scalar_first=True))(0.3)",
}
NQ = {
    "multiply": "pq * qq",
    "rotate": "quaternion.rotate_vectors(qq, v)",
    "to_matrix": "quaternion.as_rotation_matrix(qq)",
    "from_euler": "quaternion.from_euler_angles(e)",
    "slerp": "quaternion.slerp_evaluate(pq, qq, 0.3)",
}
FLOOR = """
import numba
@numba.njit
def ham(a, b, out):
    for i in range(a.shape[0]):
        out[i, 0] = a[i, 0] * b[i, 0] - a[i, 1] * b[i, 1] - a[i, 2] * b[i, 2] - a[i, 3] * b[i, 3]
        out[i, 1] = a[i, 0] * b[i, 1] + a[i, 1] * b[i, 0] + a[i, 2] * b[i, 3] - a[i, 3] * b[i, 2]
        out[i, 2] = a[i, 0] * b[i, 2] - a[i, 1] * b[i, 3] + a[i, 2] * b[i, 0] + a[i, 3] * b[i, 1]
        out[i, 3] = a[i, 0] * b[i, 3] + a[i, 1] * b[i, 2] - a[i, 2] * b[i, 1] + a[i, 3] * b[i, 0]
def floor():
    out = np.empty(p.shape)
    ham(p, q, out)
    return out
floor()
"""


def _timed(stmts: dict[str, tuple[str, int]], setup: str, rounds: int) -> dict[str, float]:
    """Seconds per call of each ``name: (statement, calls per sample)``: best of ``rounds``
    interleaved rounds (:func:`benchmarks.harness.interleaved`), each sample a :mod:`timeit`
    loop (no Python call of ours around the statement)."""
    namespace: dict[str, Any] = {}
    exec(setup, namespace)
    timers = {k: (timeit.Timer(s, globals=namespace), n) for k, (s, n) in stmts.items()}
    samplers = {k: (lambda t=t, n=n: t.timeit(n) / n) for k, (t, n) in timers.items()}
    return {k: min(v) for k, v in harness.interleaved(samplers, rounds).items()}


def small_calls(rounds: int = 40) -> dict[str, Any]:
    """µs per call, side by side in this process (interleaved rounds, see :func:`_timed`)."""
    setup = SETUP + FLOOR
    try:
        import quaternion  # noqa: F401

        setup += "import quaternion\npq = quaternion.from_float_array(p)\n"
        setup += "qq = quaternion.from_float_array(q)\n"
        has_nq = True
    except ImportError:
        has_nq = False
    try:
        import scipy  # noqa: F401

        setup += "from scipy.spatial.transform import Rotation as R, Slerp\n"
        has_scipy = True
    except ImportError:
        has_scipy = False
    stmts = {"floor": ("floor()", 2_000)}
    for name, (arr, single, lists) in CALLS.items():
        stmts[f"{name} array"] = (arr, 2_000)
        stmts[f"{name} single"] = (single, 2_000)
        stmts[f"{name} list"] = (lists, 2_000)
        if has_scipy:
            stmts[f"{name} scipy"] = (SCIPY[name], 100)
        if has_nq:
            stmts[f"{name} nq"] = (NQ[name], 2_000)
    best = _timed(stmts, setup, rounds)
    out: dict[str, Any] = {"floor_us": 1e6 * best["floor"], "ops": {}}
    for name in CALLS:
        out["ops"][name] = {
            "array_us": 1e6 * best[f"{name} array"],
            "single_us": 1e6 * best[f"{name} single"],
            "list_us": 1e6 * best[f"{name} list"],
            "scipy_us": 1e6 * best[f"{name} scipy"] if has_scipy else None,
            "nq_us": 1e6 * best[f"{name} nq"] if has_nq else None,
        }
    return out


LABELS = {"multiply": "multiply", "rotate": "rotate", "to_matrix": "to_matrix",
          "from_euler": 'from_euler `"xyz"`', "slerp": "slerp (scalar `t`)"}
SECTION = "## Small calls and start-up"


def _met(value: float, limit: float, above: bool = False) -> str:
    ok = value >= limit if above else value <= limit
    return "met" if ok else "**missed**"


def markdown(res: dict[str, Any]) -> str:
    """The report's small-call and start-up section, from :func:`main`'s results."""
    sc = res["small_calls"]
    floor = sc["floor_us"]
    lines = [
        SECTION, "",
        f"From `{res['command']}` (`benchmarks/results/small_calls.json` holds the raw "
        "figures). The Numba call "
        "floor is a trivial jitted Hamilton product through its dispatcher plus one `np.empty` of "
        f"the result: {floor:.2f} µs in this run. One rotation, `(1, 4)` arrays (and `(4,)` "
        "arrays, built beforehand like them); every statement timed in interleaved rounds, best "
        "of 40 rounds each (`benchmarks.harness.interleaved`).",
        "",
        "| operation | µs per call | × the Numba floor (target ≤ 2) | scipy end to end / ours "
        "(target ≥ 25) | numpy-quaternion, µs | `(4,)` / `(1, 4)` (target ≤ 1.25) | Python lists / "
        "arrays (target ≤ 2.5) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, row in sc["ops"].items():
        a = row["array_us"]
        nq = row["nq_us"]
        nq_note = " (ufunc on prebuilt arrays)" if name in ("multiply", "slerp") else ""
        scipy = row["scipy_us"] / a if row["scipy_us"] else float("nan")
        lines.append(
            f"| {LABELS[name]} | {a:.2f} | {a / floor:.2f} ({_met(a / floor, 2)}) | {scipy:.0f} "
            f"({_met(scipy, 25, above=True)}) | {nq:.2f}{nq_note} | {row['single_us'] / a:.2f} "
            f"({_met(row['single_us'] / a, 1.25)}) | {row['list_us'] / a:.2f} "
            f"({_met(row['list_us'] / a, 2.5)}) |"
        )
    fc = res["first_calls"]
    tc, tw = fc["trivial_cold_s"], fc["trivial_warm_s"]
    lines += [
        "",
        "First call in a new process, import included, median of the fresh processes (every cold "
        "one first, then the warm ones; each ratio the median over rounds of a process against "
        "the trivial one of its round). These run the source tree, which has no shipped "
        "kernels (an installed wheel's cold first call loads them: README, \"Start-up\"): "
        "cold (empty "
        f"`NUMBA_CACHE_DIR`) against a new process that compiles one trivial `@njit` function "
        f"({tc:.2f} s), warm (cache filled) against a new process that loads one trivial cached "
        f"function ({tw:.2f} s):",
        "",
        "| first call | cold, s | cold / trivial compile (target ≤ 2) | warm, s | warm / trivial "
        "load (target ≤ 1.2) |",
        "|---|---|---|---|---|",
    ]
    for name, cold in fc["cold"].items():
        warm = fc["warm"][name]
        rc, rw = fc["cold_ratio"][name], fc["warm_ratio"][name]
        lines.append(f"| {name} | {cold:.2f} | {rc:.2f} ({_met(rc, 2)}) | {warm:.2f} "
                     f"| {rw:.2f} ({_met(rw, 1.2)}) |")  # fmt: skip
    if "demo" in res:
        d = res["demo"]
        ratio = d["cold_s"] / d["warm_s"]
        lines += ["", f"`quatbatch demo` (default size, the source tree: no shipped kernels): "
                  f"{d['cold_s']:.1f} s with an empty cache, "
                  f"{d['warm_s']:.1f} s with a warm one ({ratio:.1f}×; target ≤ 2×: "
                  f"{_met(ratio, 2)})."]  # fmt: skip
    ct = res["compile_table"]
    spent = sorted(ct["cold"]["compile_s"].items(), key=lambda kv: -kv[1])
    firsts = ct["cold"]["first_call_s"].items()
    loads = ct["warm"]["first_call_s"]
    lines += [
        "",
        "Per kernel, compile seconds in one new process with an empty cache (numba's "
        "`numba:compile` events, inclusive of the helpers each compiles; "
        "`benchmarks.startup.compile_table`), the five first calls above made one after "
        "another: " + ", ".join(f"{k} {v:.2f}" for k, v in spent if v >= 0.05) + ". First-call "
        "seconds, cold then loaded from that cache in a new process: "
        + ", ".join(f"{k} {v:.2f} / {loads[k]:.3f}" for k, v in firsts)
        + ".",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="fresh processes per figure")
    parser.add_argument("--no-demo", action="store_true", help="skip the demo cold/warm pair")
    parser.add_argument("--write", action="store_true",
                        help="keep them in benchmarks/results/, render the report")  # fmt: skip
    args = parser.parse_args()
    out = {"small_calls": small_calls(), "first_calls": startup.paired_first_calls(args.runs),
           "compile_table": startup.compile_table()}
    if not args.no_demo:
        out["demo"] = startup.demo_times()
    if args.write:
        out["command"] = " ".join(["python -m benchmarks.small_calls", *sys.argv[1:]])
        harness.save_results("small_calls", out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
