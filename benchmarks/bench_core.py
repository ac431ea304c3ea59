"""Core operations side by side under pytest-benchmark: the comparisons of the report.

One test per (operation, dtype, N, implementation), grouped by (operation,
dtype, N) so that ``--benchmark-group-by=group`` tables put quatbatch, its
peers and the floor next to each other. Each case is prepared once (inputs
made, every implementation run and checked against the reference, see
:mod:`benchmarks.cases`) before its first implementation is timed; an
implementation that disagrees is skipped with the difference as the reason,
and quatbatch disagreeing is a failure. Operations whose quatbatch function
still raises ``NotImplementedError`` are skipped.

Run::

    python -m pytest benchmarks/bench_core.py --benchmark-group-by=group
    python -m pytest benchmarks/bench_core.py --bench-full     # every size and dtype
    python -m pytest benchmarks/bench_core.py -k "multiply and 1000000"
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from benchmarks import cases, peers

QUICK_SIZES = {"float64": (1, 1_000, 1_000_000), "float32": (1_000_000,)}
FULL_SIZES = {"float64": (1, 1_000, 100_000, 1_000_000),
              "float32": (1, 1_000, 100_000, 1_000_000)}
IMPLS = (peers.QB, cases.KERNEL, cases.KERNEL_FRESH, cases.KERNEL_SERIAL, *peers.PEERS,
         cases.FLOOR)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "core_case" not in metafunc.fixturenames:
        return
    sizes = FULL_SIZES if metafunc.config.getoption("--bench-full") else QUICK_SIZES
    params, ids = [], []
    for name, op in peers.operations().items():
        extras = (cases.KERNEL, cases.KERNEL_FRESH, cases.KERNEL_SERIAL, cases.FLOOR)
        impls = [i for i in IMPLS if i in op.impls or i in extras]
        for dtype, ns in sizes.items():
            for n in ns:
                for impl in impls:
                    params.append((name, dtype, n, impl))
                    ids.append(f"{name}-{dtype}-N{n}-{impl.replace(' ', '_')}")
    metafunc.parametrize("core_case", params, ids=ids)


_last: dict[tuple[str, str, int], cases.Case] = {}


def _case(name: str, dtype: str, n: int) -> cases.Case:
    """The prepared case, kept until the next one (tests of one case run consecutively)."""
    key = (name, dtype, n)
    if key not in _last:
        _last.clear()
        _last[key] = cases.prepare(peers.operations()[name], n, np.dtype(dtype))
    return _last[key]


def test_core(benchmark, core_case) -> None:
    name, dtype, n, impl = core_case
    case = _case(name, dtype, n)
    if case.skipped:
        pytest.skip(case.skipped)
    status = case.status.get(impl, "")
    if impl == peers.QB and status != "ok":
        pytest.fail(f"quatbatch {status}")
    if impl not in case.calls:
        pytest.skip(f"{impl}: {status or 'not available for this operation'}")
    benchmark.group = f"{name} {dtype} N={n}"
    benchmark.extra_info.update(
        nbytes=case.nbytes, reference=case.reference, max_difference=case.error.get(impl),
        status=status,
    )
    fn = case.calls[impl]
    t0 = time.perf_counter()
    fn()  # warm (quatbatch's first call may have compiled) and gauge the cost
    if time.perf_counter() - t0 > 0.2:  # seconds per call: a few single rounds
        benchmark.pedantic(fn, rounds=3, iterations=1, warmup_rounds=0)
    else:
        benchmark(fn)


def test_harness_rejects_a_wrong_answer() -> None:
    """The agreement check: a fast wrong implementation is never timed."""
    op = peers.operations()["multiply"]
    wrong = peers.Operation("multiply", op.make, op.compare, {
        **op.impls, "numpy": lambda x: ((lambda: peers.np_multiply(x[1], x[0])), np.asarray),
    })
    case = cases.prepare(wrong, 100, np.float64, extras=False)
    assert case.status[peers.QB] == "ok"
    assert case.status[peers.NUMPY].startswith("disagrees")
    assert peers.NUMPY not in case.calls


def test_harness_compares_euler_angles_as_rotations() -> None:
    """An equivalent angle triple passes; a different rotation does not."""
    angles = peers.operations()["from_euler[ZYZ]"].make(200, np.dtype(np.float64),
                                                        np.random.default_rng(0))[0]
    ref = cases.as_compared(angles, "euler:ZYZ")
    same = angles.copy()
    same[:, 0] += 2 * np.pi  # the same rotation
    same[:10] = same[:10] * [1, -1, 1] + [np.pi, 0, np.pi]  # (a+π, -b, c+π) is too
    assert cases.difference(same, ref, "euler:ZYZ") < 1e-12
    other = angles.copy()
    other[5, 1] += 1e-6
    assert cases.difference(other, ref, "euler:ZYZ") > 1e-7
