"""The one place that decides how quatbatch compiles its kernels.

Every kernel module imports ``jit`` (per-row helpers and serial kernels) and
``row_twins`` (a serial kernel plus a parallel twin that runs it on blocks in
threads, :class:`RowBlocks`) from here, so the cache switch, the GIL release
and the absence of blanket fastmath are set once. No kernel is compiled with
``parallel=True``: each is compiled once, serially.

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
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from typing import Any, TypeVar, overload

import numba
from numba.core.dispatcher import Dispatcher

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

        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]  # (0.68 / older)
        for locator_class in impl._locator_classes:
            try:
                locator = locator_class.from_function(cache_folder, source)
            except OSError:
                continue
            if locator is not None:
                path: str = locator.get_cache_path()
                return path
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

#: Rows at which a batch goes to the parallel twin (:class:`RowBlocks`), times the
#: kernel's ``scale``. Handing a block to a pool thread costs 45-100 µs on the
#: 2-core development machine (a ``prange`` launch cost about 10), so a kernel
#: pays from about 200 µs of serial work: 4,096 rows for the trigonometric ones
#: (slerp, from_euler: 0.98-1.01x the old prange twin's time there), a ``scale``
#: of 2-4 for the conversions and scans (25-90 ns a row) and 16-32 for the
#: cheapest algebra (2-10 ns a row): the serial twin and the row blocks timed
#: interleaved, on a loaded machine, from 4,096 to 1e6 rows.
PARALLEL_THRESHOLD = 4_096


F = TypeVar("F", bound=Callable[..., Any])


@overload
def jit(func: F, **options: Any) -> Dispatcher[F]: ...
@overload
def jit(func: None = None, **options: Any) -> Callable[[F], Dispatcher[F]]: ...
def jit(
    func: F | None = None, **options: Any
) -> Dispatcher[F] | Callable[[F], Dispatcher[F]]:
    """``numba.njit`` with :data:`OPTIONS`; its cache looks in the shipped kernels first.

    ``@jit`` or ``@jit(option=value)``. The wheel's precompiled kernels
    (:mod:`quatbatch._shipped`) are used where they match this machine.
    """
    if func is None:
        return partial(jit, **options)
    dispatcher: Dispatcher[F] = _shipped.attach(numba.njit(func, **OPTIONS, **options))
    return dispatcher


#: For per-row helpers on the hot path: inlined into the caller's Numba IR, so
#: that a loop over rows is one function LLVM can vectorize (a helper left as a
#: call, which LLVM's inliner does not always undo for large bodies, stops it).
def inline(func: F) -> Dispatcher[F]:
    """``numba.njit`` with :data:`OPTIONS` and ``inline="always"``."""
    dispatcher: Dispatcher[F] = numba.njit(func, inline="always", **OPTIONS)
    return dispatcher


_local = threading.local()


@contextmanager
def serial_only() -> Iterator[None]:
    """Within this block, in this thread, every kernel runs its serial twin.

    For callers that are already parallel (Dask's threads and workers): the
    row-block threads on top of theirs would oversubscribe the cores.
    """
    before = getattr(_local, "serial", False)
    _local.serial = True
    try:
        yield
    finally:
        _local.serial = before


class Twins:
    """A serial kernel and its parallel twin (:class:`RowBlocks`, or the serial kernel itself).

    ``entries`` holds, per key, the serial twin's compiled entry point for one
    fixed set of argument types (see :meth:`__call__`). (A plain class with
    slots, not a NamedTuple: its attributes are read on every call.)
    """

    __slots__ = ("entries", "parallel", "scale", "serial")

    def __init__(self, serial: Callable[..., Any], parallel: Callable[..., Any], scale: int = 1):
        self.serial = serial
        self.parallel = parallel
        self.scale = scale
        self.entries: dict[Any, Callable[..., Any]] = {}

    def __call__(self, n: int, key: Any = None) -> Callable[..., Any]:
        """Return the twin suited to a batch of ``n`` rows.

        The parallel twin from ``scale * PARALLEL_THRESHOLD`` rows: a cheap
        kernel's rows must be more to pay for the threads' hand-off.

        With a ``key`` (the small-call paths pass the dtype) the serial twin
        is returned as the compiled entry point of the overload that the key's
        first call resolved: Numba's dispatcher types every argument on every
        call (a fifth of a one-rotation call), the entry point does not. The
        caller promises that every call with that key passes arguments of the
        same Numba types (same dtype and ndim, C-contiguous, aligned and
        writeable arrays: :func:`quatbatch._validate.ready_rows` checks them).
        """
        if (n < PARALLEL_THRESHOLD or n < PARALLEL_THRESHOLD * self.scale
                or getattr(_local, "serial", False)):  # fmt: skip
            # (the threshold first: small calls skip the rest)
            if key is None:
                return self.serial
            entry = self.entries.get(key)
            return entry if entry is not None else partial(_first_call, self, key)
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


def serial_kernel(func: Callable[..., Any]) -> Twins:
    """A kernel with no parallel twin (its threads would not pay), called like the others."""
    serial = jit(func)
    return Twins(serial, serial)


#: Blocks per thread in :class:`RowBlocks`: the threads take them in turn, so a
#: thread slowed by other work on its core does fewer (as ``prange``'s dynamic
#: schedule did; two fixed halves ran sample 1.3x slower on the busy 2-core machine).
SHARES = 4


class RowBlocks:
    """The parallel twin of every kernel: the serial kernel on row blocks, in threads.

    Nothing is compiled beyond the serial kernel: a ``parallel=True`` copy cost
    1 to 2.6 s of compilation each on a cold cache (30 % of the demo's compile
    time). And the serial loops that vectorize stay vectorized: Numba's
    ``prange`` outlining kept the trigonometric ones scalar, about 2x slower
    than the serial kernel alone, while the serial kernel on halves of the rows
    in two threads (kernels release the GIL) ran 2x faster than it (slerp,
    1e6 rows, 2 cores: 73 ns/row prange, 39 serial, 20 in two row blocks). The
    threads are quatbatch's own (:func:`_pool`), not Numba's threading layer,
    so concurrent calls from several threads need no guard under any layer.

    The rows are counted on the argument at position ``count`` (default: the
    last, the output). The arguments at positions ``split`` (default: every
    array) that have that many rows are cut into the blocks; the others (1-row
    broadcast operands, per-joint tables, scalars) pass whole. With ``tasks``
    the kernel's last two arguments are instead a range ``lo, hi`` of
    independent tasks (the columns of a scan along a later axis, which no cut
    of the first axis reaches without a strided copy): the blocks cut that range
    and every array passes whole. The counts the blocks return are added.
    """

    def __init__(
        self,
        serial: Callable[..., Any],
        split: tuple[int, ...] | None = None,
        count: int = -1,
        tasks: bool = False,
    ):
        self.serial = serial
        self.split = split
        self.count = count
        self.tasks = tasks

    def __call__(self, *args: Any) -> Any:
        parts = threads()
        blocks = parts * SHARES
        if self.tasks:
            start, stop = args[-2], args[-1]
            edges = [start + (stop - start) * b // blocks for b in range(blocks + 1)]
            jobs: list[Sequence[Any]] = [
                (*args[:-2], lo, hi) for lo, hi in itertools.pairwise(edges) if hi > lo
            ]
        else:
            rows = args[self.count].shape[0]
            edges = [rows * b // blocks for b in range(blocks + 1)]
            split = range(len(args)) if self.split is None else self.split
            cut = [i in split and getattr(a, "ndim", 0) > 0 and a.shape[0] == rows
                   for i, a in enumerate(args)]  # fmt: skip
            jobs = [
                [a[lo:hi] if c else a for a, c in zip(args, cut)]
                for lo, hi in itertools.pairwise(edges)
                if hi > lo
            ]
        if len(jobs) < 2:  # nothing to share out (an empty batch, one task)
            return self.serial(*(jobs[0] if jobs else args))
        results: list[Any] = [None] * len(jobs)
        claim = itertools.count()  # (its next() is atomic under the GIL)

        def run() -> None:  # take the next block until none is left
            while (i := next(claim)) < len(jobs):
                results[i] = self.serial(*jobs[i])

        # the calling thread takes blocks too: a helper that starts late (a busy core)
        # leaves its share to the others instead of holding the call up
        helpers = [_pool().submit(run) for _ in range(min(parts, len(jobs)) - 1)]
        run()
        for h in helpers:
            h.result()
        first = results[0]
        if first is None:
            return None
        if isinstance(first, tuple):
            return tuple(sum(r[i] for r in results) for i in range(len(first)))
        return sum(results)


def threads() -> int:
    """The threads :class:`RowBlocks` shares a batch among (``NUMBA_NUM_THREADS``)."""
    return max(1, numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # (set at run time)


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

                _executor = ThreadPoolExecutor(threads(), thread_name_prefix="quatbatch")
                _executor_pid = os.getpid()
    return _executor


def row_twins(
    func: Callable[..., Any] | None = None,
    *,
    split: tuple[int, ...] | None = None,
    count: int = -1,
    tasks: bool = False,
    scale: int = 1,
) -> Any:
    """A serial kernel and its :class:`RowBlocks` parallel twin (no ``parallel=True`` copy).

    ``@row_twins`` splits every array with the output's rows;
    ``@row_twins(split=..., count=...)`` names the split arguments and the one
    whose first axis counts the rows; ``@row_twins(tasks=True)`` splits the
    range of tasks given by the kernel's last two arguments (see :class:`RowBlocks`).
    ``scale`` sends batches to the threads from ``scale * PARALLEL_THRESHOLD`` rows.
    """
    if func is None:
        return partial(row_twins, split=split, count=count, tasks=tasks, scale=scale)
    serial = jit(func)
    return Twins(serial, RowBlocks(serial, split, count, tasks), scale)
