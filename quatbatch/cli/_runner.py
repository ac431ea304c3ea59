"""Running the per-file tasks: in-process, the ``--jobs`` pool, Dask workers; progress, errors."""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import multiprocessing
import os
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from quatbatch.cli._common import PROG, CliError

#: Worker processes of the ``--dask`` cluster when ``--jobs`` is not given.
_DASK_WORKERS = 2
#: Seconds to wait for the ``--scheduler`` to answer.
_CONNECT_TIMEOUT = 10

#: A command's per-file function: ``(src, dst, options) -> report lines``.
PerFile = Callable[[Path, Path | None, dict[str, Any]], list[str]]


@dataclass
class Task:
    """One file of a command: ``work(src, dst, options)`` gives its report lines.

    ``work`` is the command's per-file function (``dst`` is None for ``info``,
    which writes nothing); a module-level function, so that the task pickles
    for the ``--jobs`` processes and the Dask workers.
    """

    command: str
    src: str
    dst: str | None
    options: dict[str, Any]
    work: PerFile


@dataclass
class Result:
    src: str
    lines: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    trace: str | None = None


def process_count(jobs: int | None, default: int) -> int:
    """The processes ``--jobs`` asks for: `default` without it, one per CPU for 0 (or less).

    Examples
    --------
    >>> process_count(None, 2), process_count(3, 2), process_count(0, 1) >= 1
    (2, 3, True)
    """
    n = default if jobs is None else jobs
    return n if n > 0 else (os.cpu_count() or 1)


def one_line(exc: BaseException, src: str) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        name = exc.filename if exc.filename is not None else src
        msg = f"{name}: {exc.strerror}" if name else exc.strerror
    elif isinstance(exc, ImportError):
        msg = str(exc)
    elif isinstance(exc, MemoryError):  # a file (or what it declares) larger than memory
        detail = " ".join(str(exc).split())
        msg = f"{src}: too large to load (out of memory{': ' + detail if detail else ''})"
    else:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        if not isinstance(exc, (CliError, ValueError, TypeError)):
            msg = f"{type(exc).__name__}: {msg}"
    if src not in msg:
        msg = f"{src}: {msg}"
    return msg


def _execute(task: Task) -> Result:
    """Run one task; never raises (for the process pool): failures go into the result."""
    res = Result(task.src)
    src = Path(task.src)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            dst = None if task.dst is None else Path(task.dst)
            t0 = time.perf_counter()
            res.lines = task.work(src, dst, task.options)
            if res.lines and dst is not None:  # the time a written file took
                res.lines[0] += f" ({time.perf_counter() - t0:.2f} s)"
        res.warnings = [" ".join(str(w.message).split()) for w in caught]
    except Exception as exc:
        res.error = one_line(exc, task.src)
        res.trace = traceback.format_exc()
    return res


def _execute_on_worker(task: Task) -> Result:
    """:func:`_execute` in a Dask worker: serial kernel twins (the workers are the parallelism).

    A worker may run several tasks at once in threads, and the kernels' own
    row-block threads on top of them would oversubscribe the cores. The twins
    compute each row alike.
    """
    from quatbatch import _jit

    with _jit.serial_only():
        return _execute(task)


def _distributed(option: str) -> Any:
    """The ``distributed`` module, or a one-line CliError saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise CliError(
            f"{option} needs Dask's distributed scheduler, which is not installed: "
            'install quatbatch[dask] (or pip install "dask[distributed]")'
        ) from None
    return distributed


def _check_address(address: str) -> None:
    """A CliError for an address no scheduler can have (a Client built on one hangs at exit)."""
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address

    try:
        scheme, loc = parse_address(address)
        backend = registry.get_backend(scheme)
        with contextlib.suppress(NotImplementedError):  # inproc:// has no host and port
            backend.get_address_host_port(loc)
    except ValueError as exc:
        raise CliError(
            f"--scheduler {address}: not a scheduler address ({' '.join(str(exc).split())}; "
            "expected e.g. tcp://HOST:8786)"
        ) from None


@contextlib.contextmanager
def dask_client(args: argparse.Namespace) -> Iterator[Callable[[int], Any] | None]:
    """For ``--scheduler`` / ``--dask``: ``client(n_files)`` gives a ``distributed.Client``.

    None without these options. ``--scheduler`` connects at once (a bad address
    fails before any output folder is made). ``--dask`` starts its LocalCluster
    on the first call, with ``--jobs`` (default 2) single-threaded worker
    processes but no more than the files; the cluster is closed when the block
    ends, on success, error or interrupt alike.
    """
    scheduler = getattr(args, "scheduler", None)
    if scheduler is None and not getattr(args, "dask", False):
        yield None
        return
    distributed = _distributed("--scheduler" if scheduler is not None else "--dask")
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            _check_address(scheduler)
            try:
                client = distributed.Client(
                    scheduler, timeout=_CONNECT_TIMEOUT, set_as_default=False
                )
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                why = " ".join(str(exc).split()) or type(exc).__name__
                raise CliError(f"--scheduler {scheduler}: cannot connect ({why})") from None
            stack.enter_context(client)
            if not client.scheduler_info().get("workers"):
                print(
                    f"{PROG}: note: the scheduler at {scheduler} has no workers yet: "
                    "the files wait for some",
                    file=sys.stderr,
                )
            yield lambda n_files: client
            return
        started: list[Any] = []

        def local(n_files: int) -> Any:
            if not started:
                n = min(process_count(args.jobs, _DASK_WORKERS), max(n_files, 1))
                cluster = stack.enter_context(
                    distributed.LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0"
                    )
                )
                started.append(
                    stack.enter_context(distributed.Client(cluster, set_as_default=False))
                )
            return started[0]

        yield local


def _absolute(task: Task, cwd: str) -> tuple[Task, list[tuple[str, str]]]:
    """The task with absolute paths (a worker's working folder may differ), and the way back."""
    back = []
    paths = []
    for p in (task.src, task.dst):
        if p is None or os.path.isabs(p):
            paths.append(p)
            continue
        full = str(Path(cwd, p))
        back.append((full, p))
        paths.append(full)
    back.sort(key=lambda pair: -len(pair[0]))  # a path that contains another goes first
    src, dst = paths
    assert src is not None  # (task.src is a path)
    return Task(task.command, src, dst, task.options, task.work), back


def _relabel(res: Result, src: str, back: list[tuple[str, str]]) -> Result:
    """The result with the paths as the user gave them (as :func:`_execute` here prints them)."""

    def text(s: str) -> str:
        for full, given in back:
            s = s.replace(full, given)
        return s

    return Result(
        src,
        lines=[text(x) for x in res.lines],
        warnings=[text(x) for x in res.warnings],
        error=None if res.error is None else text(res.error),
        trace=None if res.trace is None else text(res.trace),
    )


def _run_dask(
    client: Any,
    tasks: list[tuple[int, Task]],
    items: list[Task | Result],
    results: dict[int, Result],
    flush: Callable[[], None],
) -> None:
    """One Dask task per file; each result goes through ``flush`` as it completes."""
    import distributed

    cwd = os.getcwd()
    token = os.urandom(4).hex()
    futures = {}
    for i, t in tasks:
        job, back = _absolute(t, cwd)
        fut = client.submit(
            _execute_on_worker, job, key=f"quatbatch-{t.command}-{i}-{token}", pure=False
        )
        futures[fut] = (i, back)
    try:
        for fut in distributed.as_completed(list(futures), loop=client.loop):
            i, back = futures[fut]
            try:
                res = fut.result()
            except distributed.KilledWorker:
                error = f"{items[i].src}: the Dask worker running it died (see the workers' logs)"
                res = Result(items[i].src, error=error, trace=traceback.format_exc())
            except Exception as exc:  # the task could not run (a worker without quatbatch...)
                res = Result(items[i].src, error=one_line(exc, items[i].src))
            results[i] = _relabel(res, items[i].src, back)
            flush()
    except BaseException:  # an interrupt: nothing left queued on a shared cluster
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        raise


class Progress:
    """A one-line progress bar on a stream (stderr), shown after half a second or when forced."""

    def __init__(self, total: int, force: bool = False, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total = total
        self.force = force
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = (force or self.tty) and total > 0
        self.start = time.monotonic()
        self.shown = False
        self.done = 0

    def update(self, done: int, label: str = "") -> None:
        self.done = done
        if not self.enabled:
            return
        if not self.force and time.monotonic() - self.start < 0.5:
            return
        width = 24
        filled = int(width * done / self.total)
        bar = "#" * filled + "-" * (width - filled)
        text = f"\r{PROG} [{bar}] {done}/{self.total} {label[-40:]}"
        self.stream.write(text + ("\x1b[K" if self.tty else ""))
        self.stream.flush()
        self.shown = True

    def clear(self) -> None:
        if self.shown and self.tty:
            self.stream.write("\r\x1b[K")
            self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\r\x1b[K" if self.tty else "\n")
            self.stream.flush()
            self.shown = False


def run(
    items: list[Task | Result],
    args: argparse.Namespace,
    dask: Callable[[int], Any] | None = None,
) -> int:
    """Run the tasks (in processes with --jobs; on Dask workers with ``dask``, see dask_client).

    The results are printed in input order; returns the exit status.
    """
    jobs = process_count(args.jobs, 1)
    tasks = [(i, it) for i, it in enumerate(items) if isinstance(it, Task)]
    results: dict[int, Result] = {i: it for i, it in enumerate(items) if isinstance(it, Result)}
    progress = Progress(len(items), force=args.progress)
    printed = 0
    failed = 0

    def flush() -> None:
        nonlocal printed, failed
        while printed in results:
            res = results[printed]
            progress.clear()
            for line in res.lines:
                print(line, flush=True)
            for w in res.warnings:
                print(f"{PROG}: warning: {w}", file=sys.stderr)
            if res.error is not None:
                failed += 1
                if args.debug and res.trace:
                    sys.stderr.write(res.trace)
                print(f"{PROG}: error: {res.error}", file=sys.stderr, flush=True)
            printed += 1
        progress.update(len(results), items[printed - 1].src if printed else "")

    flush()
    if dask is not None and tasks:
        _run_dask(dask(len(tasks)), tasks, items, results, flush)
    elif jobs > 1 and len(tasks) > 1:
        ctx = multiprocessing.get_context("spawn")  # fork is unsafe after threads/JIT
        with concurrent.futures.ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=ctx) as pool:
            futures = {pool.submit(_execute, t): i for i, t in tasks}
            for fut in concurrent.futures.as_completed(futures):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except Exception as exc:  # a worker died
                    results[i] = Result(items[i].src, error=one_line(exc, items[i].src))
                flush()
    else:
        for i, t in tasks:
            progress.update(len(results), t.src)
            results[i] = _execute(t)
            flush()
    progress.close()
    if len(items) > 1:
        ok = len(items) - failed
        print(f"{PROG}: {len(items)} files: {ok} done, {failed} failed", file=sys.stderr)
    return 1 if failed else 0
