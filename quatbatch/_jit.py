"""The one place that decides how quatbatch compiles its kernels.

Every kernel module imports ``jit`` (per-row helpers and serial kernels) and
``twins`` (a serial kernel plus a ``parallel=True`` copy) from here, so the
cache switch, the GIL release and the absence of blanket fastmath are set once.

Nothing is compiled here or at import time: Numba compiles lazily on the first
call for each dtype and then reuses the on-disk cache (``cache=True``) in later
processes. ``QUATBATCH_DISABLE_CACHE=1`` turns the cache off (useful when
profiling the compiler). Where no cache folder is writable (a read-only install
run without a writable home or ``NUMBA_CACHE_DIR``), the cache is off too, with
one warning per process: the kernels still run.
"""

from __future__ import annotations

import itertools
import os
import threading
import types
import warnings
from collections.abc import Callable
from contextlib import contextmanager
from functools import partial
from typing import Any

import numba

from . import _shipped


def cache_folder() -> str | None:
    """The folder Numba caches the kernels in, or None where no candidate is writable.

    Numba tries ``NUMBA_CACHE_DIR``, the ``__pycache__`` beside the kernels'
    source, then a user cache folder, and raises on the first kernel when none
    is writable (a read-only install run by a user without a writable home).
    This asks its locators the same question once, for the kernels' folder.
    """
    source = os.path.join(os.path.dirname(__file__), "kernels", "scalar.py")
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # (0.68 / older)
        for locator_class in impl._locator_classes:
            try:
                locator = locator_class.from_function(cache_folder, source)
            except OSError:
                continue
            if locator is not None:
                return locator.get_cache_path()
    except (ImportError, AttributeError, TypeError):  # another Numba: let it decide
        return os.path.join(os.path.dirname(source), "__pycache__")
    return None


def _cache_enabled() -> bool:
    if os.environ.get("QUATBATCH_DISABLE_CACHE", "").lower() not in ("", "0", "false", "no"):
        return False
    if cache_folder() is None:
        warnings.warn(
            "quatbatch: no writable folder for Numba's cache (NUMBA_CACHE_DIR unset, the "
            "package's __pycache__ and the user cache folder read-only): every new process "
            "compiles the kernels it calls. Set NUMBA_CACHE_DIR to a writable folder to keep them.",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    return True


CACHE = _cache_enabled()

#: Options shared by every compiled function. ``error_model="numpy"`` makes a
#: division by zero give inf/NaN like NumPy instead of raising inside a kernel.
OPTIONS: dict[str, Any] = {"cache": CACHE, "nogil": True, "error_model": "numpy"}

#: Rows at which a batch goes to the ``prange`` twin. Measured with
#: ``python -m benchmarks.threshold`` on the 2-core development machine (2
#: threads, float64): the prange twin wins from about 1,250 rows for the
#: cheapest kernel (multiply; 0.62x the serial time at 5,600 rows, 0.51x at
#: 30,000) and from under 100 rows for the trigonometric ones (slerp,
#: from_euler). 4,096 keeps the cheapest kernel clearly ahead and makes a late
#: thread wake-up on a busy machine a small part of the call.
PARALLEL_THRESHOLD = 4_096



def jit(func: Callable[..., Any] | None = None, **options: Any) -> Any:
    """``numba.njit`` with :data:`OPTIONS`; its cache looks in the shipped kernels first.

    ``@jit`` or ``@jit(parallel=True)``. The wheel's precompiled kernels
    (:mod:`quatbatch._shipped`) are used where they match this machine.
    """
    if func is None:
        return partial(jit, **options)
    return _shipped.attach(numba.njit(func, **OPTIONS, **options))

#: For per-row helpers on the hot path: inlined into the caller's Numba IR, so
#: that a loop over rows is one function LLVM can vectorize (a helper left as a
#: call, which LLVM's inliner does not always undo for large bodies, stops it).
inline = partial(numba.njit, inline="always", **OPTIONS)


_local = threading.local()


@contextmanager
def serial_only():
    """Within this block, in this thread, every kernel runs its serial twin.

    For callers that are already parallel (Dask's threads and workers): Numba's
    threads on top of theirs would oversubscribe the cores.
    """
    before = getattr(_local, "serial", False)
    _local.serial = True
    try:
        yield
    finally:
        _local.serial = before


class Twins:
    """A kernel compiled twice: a serial loop and a parallel one.

    ``entries`` holds, per key, the serial twin's compiled entry point for one
    fixed set of argument types (see :meth:`__call__`). ``shared_layer`` says
    that the parallel twin launches on Numba's threading layer (a ``prange``
    copy, not :class:`RowBlocks`), which may not take concurrent launches.
    (A plain class with slots, not a NamedTuple: its attributes are read on
    every call.)
    """

    __slots__ = ("entries", "parallel", "serial", "shared_layer")

    def __init__(
        self,
        serial: Callable[..., Any],
        parallel: Callable[..., Any],
        shared_layer: bool = False,
    ):
        self.serial = serial
        self.parallel = parallel
        self.shared_layer = shared_layer
        self.entries: dict[Any, Callable[..., Any]] = {}

    def __call__(self, n: int, key: Any = None) -> Callable[..., Any]:
        """Return the twin suited to a batch of ``n`` rows.

        With a ``key`` (the small-call paths pass the dtype) the serial twin
        is returned as the compiled entry point of the overload that the key's
        first call resolved: Numba's dispatcher types every argument on every
        call (a fifth of a one-rotation call), the entry point does not. The
        caller promises that every call with that key passes arguments of the
        same Numba types (same dtype and ndim, C-contiguous, aligned and
        writeable arrays: :func:`quatbatch._validate.ready_rows` checks them).
        """
        if n < PARALLEL_THRESHOLD or getattr(_local, "serial", False):
            # (the threshold first: small calls skip the thread-local)
            if key is None:
                return self.serial
            entry = self.entries.get(key)
            return entry if entry is not None else partial(_first_call, self, key)
        if self.shared_layer and not _layer_is_threadsafe():
            return partial(_one_launch_at_a_time, self)
        return self.parallel


def _first_call(kernel: Twins, key: Any, *args: Any) -> Any:
    """Call the serial twin through its dispatcher, then keep its entry point under ``key``."""
    result = kernel.serial(*args)
    try:
        signature = tuple(numba.typeof(a) for a in args)
        entry = kernel.serial.overloads[signature].entry_point  # type: ignore[attr-defined]
    except (AttributeError, KeyError, TypeError, ValueError):  # not a plain dispatcher
        entry = kernel.serial
    kernel.entries[key] = entry
    return result


_layer_threadsafe: bool | None = None
_launch_lock = threading.Lock()


def _layer_is_threadsafe() -> bool:
    """Whether Numba's threading layer takes parallel launches from several threads at once.

    TBB and OpenMP do; ``workqueue``, which Numba falls back to when neither
    loads (a slim container), aborts the process on a concurrent launch
    ("Concurrent access has been detected"). The layer is only known once
    Numba has started its threads, so this starts them (once per process).
    """
    global _layer_threadsafe
    if _layer_threadsafe is None:
        try:
            from numba.np.ufunc import parallel

            parallel._launch_threads()
            _layer_threadsafe = numba.threading_layer() != "workqueue"
        except Exception:  # an unknown layer or an internal change: assume the worst
            _layer_threadsafe = False
    return _layer_threadsafe


def _one_launch_at_a_time(kernel: Twins, *args: Any) -> Any:
    """Call the parallel twin if no other thread is launching one, else the serial twin.

    Under a layer that is not thread-safe, a second concurrent caller runs in
    its own thread instead of waiting: the first launch already has the cores.
    """
    if not _launch_lock.acquire(blocking=False):
        return kernel.serial(*args)
    try:
        return kernel.parallel(*args)
    finally:
        _launch_lock.release()


def twins(func: Callable[..., Any]) -> Twins:
    """Compile ``func`` (written with ``numba.prange``) serially and in parallel.

    ``prange`` is a plain ``range`` without ``parallel=True``, so one source
    serves both. The parallel copy gets its own ``__qualname__`` so that the two
    never share an entry in Numba's on-disk cache.
    """
    clone = types.FunctionType(
        func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__
    )
    clone.__qualname__ = func.__qualname__ + "_parallel"
    clone.__module__ = func.__module__
    clone.__doc__ = func.__doc__
    return Twins(jit(func), jit(parallel=True)(clone), shared_layer=True)


class RowBlocks:
    """A parallel twin that runs the serial kernel on row blocks, one per thread.

    For row kernels whose serial loop vectorizes (the branch-free trigonometric
    ones): Numba's ``prange`` outlining kept their loops scalar, about 2x slower
    than the serial kernel alone, while the serial kernel on halves of the rows
    in two threads (kernels release the GIL) ran 2x faster than it (slerp,
    1e6 rows, 2 cores: 73 ns/row prange, 39 serial, 20 in two row blocks). And
    nothing is compiled beyond the serial kernel: a ``parallel=True`` copy
    costs seconds of compilation on a cold cache (tracks.sample: 7.6 s of the
    demo's 43).

    The rows are counted on the argument at position ``count`` (default: the
    last, the output). The arguments at positions ``split`` (default: every
    array) that have that many rows are cut into the blocks; the others (1-row
    broadcast operands, per-joint tables, scalars) pass whole. The counts the
    blocks return are added.
    """

    def __init__(
        self,
        serial: Callable[..., Any],
        split: tuple[int, ...] | None = None,
        count: int = -1,
    ):
        self.serial = serial
        self.split = split
        self.count = count

    def __call__(self, *args: Any) -> Any:
        rows = args[self.count].shape[0]
        blocks = _threads()
        edges = [rows * b // blocks for b in range(blocks + 1)]
        split = range(len(args)) if self.split is None else self.split
        cut = [i in split and getattr(a, "ndim", 0) > 0 and a.shape[0] == rows
               for i, a in enumerate(args)]  # fmt: skip
        jobs = [
            [a[lo:hi] if c else a for a, c in zip(args, cut)]
            for lo, hi in itertools.pairwise(edges)
            if hi > lo
        ]
        results = list(_pool().map(lambda block: self.serial(*block), jobs))
        first = results[0]
        if first is None:
            return None
        if isinstance(first, tuple):
            return tuple(sum(r[i] for r in results) for i in range(len(first)))
        return sum(results)


def _threads() -> int:
    return max(1, numba.config.NUMBA_NUM_THREADS)


_executor: Any = None
_executor_pid = 0
_executor_lock = threading.Lock()


def _pool() -> Any:
    """The threads of :class:`RowBlocks`, made on first use in each process.

    A forked child (``--jobs``) inherits the parent's executor without its
    threads: it makes its own.
    """
    global _executor, _executor_pid
    if _executor is None or _executor_pid != os.getpid():
        with _executor_lock:
            if _executor is None or _executor_pid != os.getpid():
                from concurrent.futures import ThreadPoolExecutor

                _executor = ThreadPoolExecutor(_threads(), thread_name_prefix="quatbatch")
                _executor_pid = os.getpid()
    return _executor


def row_twins(
    func: Callable[..., Any] | None = None,
    *,
    split: tuple[int, ...] | None = None,
    count: int = -1,
) -> Any:
    """A serial kernel and its :class:`RowBlocks` parallel twin (no ``parallel=True`` copy).

    ``@row_twins`` splits every array with the output's rows;
    ``@row_twins(split=..., count=...)`` names the split arguments and the one
    whose first axis counts the rows (see :class:`RowBlocks`).
    """
    if func is None:
        return partial(row_twins, split=split, count=count)
    serial = jit(func)
    return Twins(serial, RowBlocks(serial, split, count))
