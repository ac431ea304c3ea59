"""The Dask path: what NumPy calls pay for it, its overhead, and its scaling over threads.

Three figures (``python benchmarks/bench_dask.py [--n 1e7] [--chunk 1e6]``):

``check``
    The per-call cost of the ``dask_dispatch`` wrapper for NumPy input: a no-op
    function ``f(q, t, *, shortest)`` with and without the wrapper, called
    with an ndarray and a float; once in a fresh process that never imported
    Dask (the usual case: one dictionary look-up) and once here after
    ``import dask.array`` (then a type test per argument), next to the
    cost of a bare Python call on the same machine.
``overhead``
    In-memory batches of ``--n`` rows: the plain NumPy call (Numba's
    row blocks on every core) against the same function on a Dask array
    of ``--chunk`` rows per chunk, computed with the threaded scheduler on
    every core (serial twins inside the blocks), graph construction and the
    final concatenation included. Results are checked bit for bit first.
``threads``
    The Dask path on 1 and on 2 threads (``num_workers``): the kernels release
    the GIL, so two threads should approach twice the throughput on a
    compute-bound function (``from_euler``, ``slerp``).

Timings are the best of ``--repeat`` runs. On a shared machine the thread
figures are only as good as the idle cores: run it on a quiet one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a plain script from anywhere
    sys.path.insert(0, str(REPO))

import quatbatch as qb  # noqa: E402
from benchmarks import harness  # noqa: E402

_CHECK_CODE = """
import timeit, numpy as np
from quatbatch._dispatch import dask_dispatch
def f(q, t, *, shortest=True):
    return q
g = dask_dispatch(f)
q = np.array([1.0, 0.0, 0.0, 0.0])
bare, wrapped = [], []
for _ in range(60):  # interleaved, so that both see the same machine
    bare.append(timeit.timeit(lambda: f(q, 0.5), number=20000) / 20000)
    wrapped.append(timeit.timeit(lambda: g(q, 0.5), number=20000) / 20000)
result = (min(wrapped) - min(bare), min(bare))
"""


def check_cost() -> dict[str, float]:
    """Seconds the wrapper adds to a NumPy call of a no-op, without and with Dask imported."""
    env = harness.child_env({"PYTHONPATH": os.pathsep.join(sys.path)})
    code = _CHECK_CODE + "import sys; print(*result); assert 'dask' not in sys.modules"
    out = harness.run_python("-c", code, env=env)
    fresh, bare = (float(s) for s in out.stdout.split())
    import dask.array  # noqa: F401  (now the wrapper has a class to test against)

    ns: dict = {}
    exec(_CHECK_CODE, ns)
    loaded, bare_here = ns["result"]
    return {
        "check_without_dask_s": fresh,
        "check_with_dask_imported_s": loaded,
        "bare_python_call_s": min(bare, bare_here),
    }


def _best(fn, repeat: int) -> float:
    return min(harness.interleaved({"fn": harness.per_call(fn)}, repeat, warm=False)["fn"])


def _cases(n: int, chunk: int, seed: int = 0):
    """(name, NumPy call, Dask call) for a compute-bound and a memory-bound function."""
    import dask.array as da

    rng = np.random.default_rng(seed)
    angles = rng.uniform(-np.pi, np.pi, (n, 3))
    q0 = qb.from_euler(angles, "ZYX")
    q1 = qb.from_euler(angles[::-1], "xyz")
    t = rng.random(n)
    d_angles = da.from_array(angles, chunks=(chunk, 3))
    d0 = da.from_array(q0, chunks=(chunk, 4))
    d1 = da.from_array(q1, chunks=(chunk, 4))
    dt = da.from_array(t, chunks=chunk)
    return [
        (
            "from_euler",
            lambda: qb.from_euler(angles, "ZYX"),
            lambda: qb.from_euler(d_angles, "ZYX").compute(),
        ),
        ("slerp", lambda: qb.slerp(q0, q1, t), lambda: qb.slerp(d0, d1, dt).compute()),
        ("normalize", lambda: qb.normalize(q0), lambda: qb.normalize(d0).compute()),
    ]


def overhead(n: int, chunk: int, repeat: int) -> dict[str, dict[str, float]]:
    import dask

    out = {}
    with dask.config.set(scheduler="threads"):
        for name, np_call, da_call in _cases(n, chunk):
            assert np.array_equal(np_call(), da_call()), name  # bit for bit, then time
            t_np = _best(np_call, repeat)
            t_da = _best(da_call, repeat)
            out[name] = {"numpy_s": t_np, "dask_s": t_da, "dask_over_numpy": t_da / t_np}
    return out


def threads(n: int, chunk: int, repeat: int) -> dict[str, dict[str, float]]:
    """Dask on 1 and 2 threads; as a control, the NumPy path's serial kernel against its threads.

    The control tells how much of a second core the machine gives at the time:
    on a machine shared with other jobs neither ratio can reach 2.
    """
    import dask

    import quatbatch._jit as jit

    out = {}
    for name, np_call, da_call in _cases(n, chunk)[:2]:
        times = {}
        for k in (1, 2):
            with dask.config.set(scheduler="threads", num_workers=k):
                da_call()
                times[k] = _best(da_call, repeat)
        t_parallel = _best(np_call, repeat)
        saved, jit.PARALLEL_THRESHOLD = jit.PARALLEL_THRESHOLD, sys.maxsize
        try:
            t_serial = _best(np_call, repeat)
        finally:
            jit.PARALLEL_THRESHOLD = saved
        out[name] = {
            "1_thread_s": times[1],
            "2_threads_s": times[2],
            "speedup": times[1] / times[2],
            "control_numpy_serial_over_prange": t_serial / t_parallel,
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=float, default=1e7, help="rows (default 1e7)")
    parser.add_argument("--chunk", type=float, default=1e6, help="rows per chunk (default 1e6)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--only", nargs="*", choices=["check", "overhead", "threads"])
    args = parser.parse_args()
    n, chunk = int(args.n), int(args.chunk)
    _cases(1000, 100)[0][2]()  # compile (or load) the kernels outside the timings
    for _, np_call, da_call in _cases(1000, 100):
        np_call(), da_call()
    t0 = time.perf_counter()
    parts = {"check": check_cost, "overhead": overhead, "threads": threads}
    report: dict = {"n": n, "chunk": chunk, "cpus": os.cpu_count(), "load_average": os.getloadavg()}
    for part in args.only or list(parts):
        report[part] = parts[part]() if part == "check" else parts[part](n, chunk, args.repeat)
    report["wall_s"] = time.perf_counter() - t0
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
