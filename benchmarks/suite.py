"""What a report run measures and how: the run configurations, the results, the run itself.

Split from :mod:`benchmarks.report` (which formats the results as Markdown and a
plot) so that :mod:`benchmarks.targets` reads :class:`Results` without
importing the report.

Timing: for each (operation, N, dtype) every implementation is first checked
against the reference (see :mod:`benchmarks.cases`), then timed as the best
of several repeats with :func:`time.perf_counter`, each repeat looping enough
calls to last a few milliseconds. The implementations of one case are timed
one after another in the same run, so their ratios are side by side.
"""

from __future__ import annotations

import datetime
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import cases, harness, peers, trig

SIZES = (1, 1_000, 100_000, 1_000_000)
#: The largest batch of the quick run: where the throughput targets are read.
BIG = 1_000_000
#: The compute-bound operations with a float32 target (and timed in float32).
F32_COMPUTE = ("slerp", *(f"from_euler[{s}]" for s in peers.EULER_SEQS),
               *(f"to_euler[{s}]" for s in peers.EULER_SEQS))  # fmt: skip


def _everything(op: peers.Operation, dtype: str, n: int) -> tuple[str, ...] | None:
    return None


def _quick_plan(op: peers.Operation, dtype: str, n: int) -> tuple[str, ...] | None:
    """The quick subset: every peer up to N = 1e3; scipy (seconds per call at N = 1e6 in
    scipy 1.17) at 1e5 for the compute-bound operations only; the other peers at 1e6;
    float32 for quatbatch alone."""
    if dtype == "float32":
        return (peers.QB, peers.QB_OUT)
    if n <= 1_000:
        return None
    if n < BIG:
        return (peers.QB, peers.SCIPY)
    return (peers.QB, peers.QB_OUT, peers.NQ, peers.QN, peers.NUMPY)


def _quick_include(op: peers.Operation, dtype: str, n: int) -> bool:
    """Quick run: 1e5 only for the compute-bound operations (scipy's figure there),
    float32 only for the memory-bound ones and F32_COMPUTE (the float32 targets)."""
    if n == 100_000:
        return op.kind == "compute"
    return dtype == "float64" or op.kind == "memory" or op.name in F32_COMPUTE


@dataclass
class Config:
    name: str
    sizes: dict[str, tuple[int, ...]]
    #: Implementations timed for (operation, dtype, n); None: all of them.
    plan: Callable[[peers.Operation, str, int], tuple[str, ...] | None]
    repeats: int
    min_time: float
    #: Seconds of repeats allowed per implementation and case beyond its first call.
    budget: float
    compile_all: bool
    threshold: bool
    ops: tuple[str, ...] | None = None
    #: Whether to run (operation, dtype, n) at all.
    include: Callable[[peers.Operation, str, int], bool] = lambda op, dtype, n: True


QUICK = Config(
    "quick", sizes={"float64": (1, 1_000, 100_000, BIG), "float32": (BIG,)}, plan=_quick_plan,
    repeats=3, min_time=0.004, budget=0.15, compile_all=False, threshold=False,
    include=_quick_include,
)
FULL = Config(
    "full", sizes={"float64": SIZES, "float32": SIZES}, plan=_everything,
    repeats=7, min_time=0.02, budget=3.0, compile_all=True, threshold=True,
)


@dataclass
class Results:
    config: Config
    #: (op, dtype, n) -> {"times": {impl: s}, "status": {...}, "error": {...}, ...}
    cases: dict[tuple[str, str, int], dict[str, Any]] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    notes: dict[str, list[str]] = field(default_factory=dict)
    startup: dict[str, Any] | None = None
    memory: list[dict[str, Any]] | None = None
    threshold: dict[str, Any] | None = None
    machine: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    #: Per trigonometric kernel: packed instructions, serial ns/row (benchmarks/trig.py).
    vector: list[dict[str, Any]] | None = None
    #: ``sample`` (linear) vs scipy ``Slerp``, seconds per call.
    tracks: dict[str, float] | None = None

    def t(self, op: str, impl: str, n: int = BIG, dtype: str = "float64") -> float | None:
        c = self.cases.get((op, dtype, n))
        return None if c is None else c["times"].get(impl)


def machine_info() -> dict[str, Any]:
    import numba
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {"python": platform.python_version(), "numpy": np.__version__,
                "numba": numba.__version__, "scipy": scipy.__version__}
    for mod, key in (("quaternion", "numpy-quaternion"), ("quaternionic", "quaternionic")):
        try:
            versions[key] = __import__(mod).__version__
        except ImportError:
            versions[key] = "not installed"
    try:
        import quatbatch

        versions["quatbatch"] = quatbatch.__version__
        from quatbatch._jit import PARALLEL_THRESHOLD
    except Exception:  # pragma: no cover
        PARALLEL_THRESHOLD = None
    return {"cpu": cpu, "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
            "parallel_threshold": PARALLEL_THRESHOLD, "platform": platform.platform(),
            "versions": versions, "loadavg_start": harness.loadavg(),
            "date": datetime.datetime.now().isoformat(timespec="seconds")}


def run(config: Config, progress: Callable[[str], None] = lambda s: None,
        startup: bool = True, memory: bool = True) -> Results:
    t_start = time.perf_counter()
    outer = progress

    def progress(s: str) -> None:
        outer(f"[{time.perf_counter() - t_start:5.0f} s] {s}")

    res = Results(config, machine=machine_info())
    ops = peers.operations()
    names = [k for k in ops if config.ops is None or k in config.ops]
    refs: dict[tuple[str, int], np.ndarray] = {}
    for name in names:
        op = ops[name]
        res.notes[name] = list(op.notes)
        for dtype, sizes in config.sizes.items():
            for n in sizes:
                if not config.include(op, dtype, n):
                    continue
                case = cases.prepare(op, n, dtype, impls=config.plan(op, dtype, n),
                                       reference=refs.get((name, n)))
                if dtype == "float64" and case.ref is not None:
                    refs[(name, n)] = case.ref
                if case.skipped:
                    res.skipped[name] = case.skipped
                    progress(f"{name}: skipped ({case.skipped})")
                    break
                times = cases.time_case(case, config.repeats, config.min_time, config.budget)
                res.cases[(name, dtype, n)] = {"times": times, "status": case.status,
                                               "error": case.error, "reference": case.reference,
                                               "nbytes": case.nbytes}
                res.notes[name] += [x for x in case.notes if x not in res.notes[name]]
                qb_t, fl = times.get(peers.QB), times.get(cases.FLOOR)
                progress(f"{name:18s} {dtype} N={n:>9,}: quatbatch {fmt_time(qb_t)}"
                         f"{'' if not fl else f', quatbatch/floor {qb_t / fl:.2f}'}")
            if name in res.skipped:
                break
    if config.ops is None or any(o in trig.TRIG_OPS for o in config.ops):
        progress("trigonometric kernels: vectorization and serial time per row")
        res.vector = trig.vectorization_rows(ops)
        progress("sample (linear) vs scipy Slerp, 1e4 keys, 1e6 queries")
        res.tracks = trig.sample_vs_scipy()
    if startup:
        from . import startup as st

        quick = config.name == "quick"
        progress("startup: imports")
        imports = st.import_times(3 if quick else 7)
        progress("startup: first calls (warm and cold caches)")
        first = st.first_calls(2 if quick else 3, populate=not quick,
                               cold=("multiply",) if quick else None,
                               names=("multiply", "slerp", "from_euler") if quick else None)
        progress("startup: numba's own first call")
        floor = st.numba_floor()
        progress("startup: read-only install")
        ro = st.read_only()
        res.startup = {"imports": imports, "first_calls": first, "numba_floor": floor,
                       "read_only": ro}
        if config.compile_all:
            progress("startup: compiling every kernel (cold cache)")
            res.startup["compile_all"] = st.compile_all()
    if memory:
        from . import memory as mem

        progress("memory: tracemalloc at N = 1e7")
        res.memory = mem.measure()
    if config.threshold:
        from . import threshold as th

        progress("threshold scan")
        res.threshold = th.measure(progress=progress)
    res.machine["loadavg_end"] = harness.loadavg()
    res.seconds = time.perf_counter() - t_start
    return res


def fmt_time(t: float | None) -> str:
    """Seconds as ns, µs or ms, whichever reads best."""
    if t is None:
        return "-"
    if t < 1e-6:
        return f"{t * 1e9:.0f} ns"
    if t < 1e-3:
        return f"{t * 1e6:.1f} µs"
    return f"{t * 1e3:.2f} ms"
