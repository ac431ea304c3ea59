"""Compile every kernel into Numba's on-disk cache ahead of time.

A new process with an empty cache compiles each kernel on its first call
(seconds for the track sampler). A wheel built for an x86-64-v3 machine ships
them compiled (:mod:`quatbatch._shipped`); elsewhere (another CPU, an editable
install, another Numba) containers and cluster workers that start empty pay
that on every start. :func:`compile_all` (``quatbatch compile`` or
``python -m quatbatch.compile``) pays it once, in an image build step or on a
shared ``NUMBA_CACHE_DIR``: it calls every public array function for float32
and float64, on one row (the serial kernel) and on
:data:`quatbatch._jit.PARALLEL_THRESHOLD` rows (the paths only large batches take:
the sampler's bucket index, row blocks on threads), with every
interpolation mode and Euler sequence, and runs every command (``demo``,
``info``, ``resample``, ``reduce``, ``convert``, ``compress``) on BVH and glTF
files, so that each kernel a later call can reach is compiled and written to
the cache. It reports, per step, what it compiled and how long it took, and
fails if the plan called no warm-up of a public function that ``quatbatch``
declares (:func:`to_warm`: ``quatbatch/__init__.pyi``), so that a new function
cannot be left cold.

The cache is Numba's: ``__pycache__`` beside the installed package, or
``NUMBA_CACHE_DIR`` when set (Numba falls back to a user cache directory for a
read-only install). Compiled code is specific to the machine's CPU and the
Numba version.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["CompileReport", "cache_dirs", "compile_all", "main", "to_warm", "unwarmed", "warm_ups"]

#: The 24 Euler sequences: extrinsic (lower case) and intrinsic (upper case).
SEQUENCES = [
    a + b + c
    for a in "xyz"
    for b in "xyz"
    for c in "xyz"
    if a != b and b != c
]
SEQUENCES += [s.upper() for s in SEQUENCES]

#: The public functions the plan leaves out: the scipy bridges run scipy's code, no kernel
#: (and scipy is an optional dependency).
NO_KERNEL = ("from_scipy", "to_scipy")


def to_warm() -> list[str]:
    """The public functions the plan must call: every one ``quatbatch`` declares, but NO_KERNEL."""
    import quatbatch

    return [name for name in quatbatch.__all__ if name not in NO_KERNEL]


def unwarmed(called: Iterable[str]) -> list[str]:
    """The functions of :func:`to_warm` that are not among the names ``called``."""
    return sorted(set(to_warm()) - set(called))


class _Recording:
    """``quatbatch`` as the groups call it: each public function called is noted by its name."""

    def __init__(self) -> None:
        self.called: set[str] = set()

    def __getattr__(self, name: str) -> Callable[..., Any]:
        import quatbatch

        function = getattr(quatbatch, name)

        def call(*args: Any, **kwargs: Any) -> Any:
            self.called.add(name)
            return function(*args, **kwargs)

        return call


#: The name the groups call quatbatch by (its functions, each call noted for :func:`unwarmed`).
qb = _Recording()


def _unit(rows: int, dtype: np.dtype, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(rows, 4))
    unit: np.ndarray = (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(dtype)
    return unit


def _algebra(rows: int, dtype: np.dtype) -> None:
    p, q = _unit(rows, dtype), _unit(rows, dtype, 1)
    v = np.ones((rows, 3), dtype)
    for f in (qb.norm, qb.normalize, qb.conjugate, qb.inverse, qb.canonicalize, qb.to_matrix,
              qb.to_rotvec, qb.to_axis_angle):  # fmt: skip
        f(q)
    qb.multiply(p, q)
    qb.rotate(q, v)
    qb.from_matrix(qb.to_matrix(q))
    qb.from_xyzw(qb.to_xyzw(q))  # (NumPy only today: nothing to compile)
    qb.from_rotvec(v)
    qb.from_rotvec(np.full((rows, 3), 1e9, dtype))  # the libm pass's kernel
    qb.from_axis_angle(v, v[:, 0])
    qb.random(rows, dtype=dtype)
    qb.identity((rows,), dtype=dtype)


def _euler(rows: int, dtype: np.dtype) -> None:
    q = _unit(rows, dtype)
    for seq in SEQUENCES:
        qb.from_euler(qb.to_euler(q, seq), seq)
        qb.from_euler(qb.to_euler(q, seq, degrees=True), seq, degrees=True)
    qb.from_euler(np.full((rows, 3), 1e9, dtype), "xyz")  # the libm pass's kernel


def _interp(rows: int, dtype: np.dtype) -> None:
    p, q = _unit(rows, dtype), _unit(rows, dtype, 1)
    t = np.linspace(0.0, 1.0, rows).astype(dtype)
    for shortest in (True, False):
        qb.slerp(p, q, t, shortest=shortest)
        qb.slerp(p, q, 0.5, shortest=shortest)
        qb.slerp(p[:1], q, t, shortest=shortest)  # one endpoint: repeated into the main kernel
        qb.slerp(p[:1], q, t * 1e9, shortest=shortest)  # rows beyond the fast range: slerp_rows
        qb.nlerp(p, q, t, shortest=shortest)
    qb.power(q, t)
    qb.power(q[:1], t)  # one quaternion for every row: power_rows
    qb.angle_between(p, q)
    qb.cumprod(q)
    qb.unflip(q)
    qb.mean(q)
    qb.mean(q, weights=np.ones(rows, dtype))


def _tracks(rows: int, dtype: np.dtype) -> None:
    from quatbatch.tracks import sample_components

    keys = max(rows // 8, 4)
    times = np.linspace(0.0, 1.0, keys)
    values = _unit(keys, dtype)
    t = np.linspace(-0.1, 1.1, rows)
    tangents = {"in_tangents": values, "out_tangents": values}
    for mode in ("step", "linear", "squad"):
        qb.sample(times, values, t, interpolation=mode)
        qb.sample_tracks([(times, values)], t, interpolation=mode)
        sample_components(times, values[:, :3], t, interpolation=mode if mode != "squad" else
                          "linear")  # fmt: skip
    qb.sample(times, values, t, interpolation="cubic", **tangents)
    qb.sample_tracks([(times, values, values, values)], t, interpolation="cubic")
    sample_components(times, values[:, :3], t, interpolation="cubic",
                      in_tangents=values[:, :3], out_tangents=values[:, :3])  # fmt: skip
    qb.sample(times, values, t[:2])  # few queries: no bucket index
    qb.resample(times, values, fps=30.0)
    for storage in (None, "float32", "int16"):
        qb.reduce_keys(times, values, 0.01, storage=storage)


def _kinematics(rows: int, dtype: np.dtype) -> None:
    frames = max(rows, 2)  # the per-frame kernels take their large-batch path at `rows` frames
    local = _unit(frames * 4, dtype).reshape(frames, 4, 4)
    parents = np.array([-1, 0, 1, 1])
    offsets = np.ones((4, 3), dtype)
    qb.forward_kinematics(local, parents)
    roots = np.zeros((frames, 3), dtype)
    qb.forward_kinematics(local, parents, offsets=offsets, root_positions=roots)
    times = np.arange(frames, dtype=np.float64)
    for frame in ("world", "body"):
        omega = qb.angular_velocity(times, local[:, 0], frame=frame)
        qb.integrate_angular_velocity(local[0, 0], omega, 1.0, frame=frame)
    angles = np.zeros((frames, 3), dtype)
    for seq in ("xyz", "ZYX"):
        qb.unwrap_euler(angles, seq)


def _fitting(rows: int, dtype: np.dtype) -> None:
    q = _unit(rows, dtype)
    src = np.random.default_rng(2).normal(size=(rows, 4, 3)).astype(dtype)
    dst = qb.rotate(q[:, None], src)
    w = np.ones((rows, 4), dtype)
    for full in (False, True):
        qb.fit_rotation(src, dst, full=full)
        qb.fit_rotation(src, dst, w, full=full)
        for scale in (False, True):
            qb.fit_rigid(src, dst, w, scale=scale, full=full)
    qb.nearest_rotation(qb.to_matrix(q))
    qb.from_two_vectors(src[:, 0], src[:, 1])
    for layout in ("columns", "rows"):
        qb.from_6d(qb.to_6d(q, layout=layout), layout=layout)


def _commands(rows: int, dtype: np.dtype) -> None:
    """Every command on the files the demo writes: the loaders' arrays, ``compress``'s kernels.

    Without pygltflib (the ``[gltf]`` extra) nothing can write glTF: the runs that would
    (and those that read the demo's ``.glb``) are left out.
    """
    import contextlib
    import importlib.util
    import io
    import tempfile

    from .cli import main

    gltf = importlib.util.find_spec("pygltflib") is not None

    with tempfile.TemporaryDirectory(prefix="quatbatch-compile-") as folder:
        d = Path(folder)
        runs = [["demo", "--out", str(d), "--minutes", "0.02", "--no-scipy"]]
        for src in ("walk.bvh", "walk.glb"):
            s, stem = str(d / src), src.replace(".", "_")
            runs += [
                ["info", s],
                ["resample", s, "--fps", "30", "-o", str(d / f"{stem}_30{Path(src).suffix}")],
                ["reduce", s, "--tolerance", "0.5", "-o", str(d / f"{stem}_r.glb")],
                ["compress", s, "--precision", "0.01", "--shell", "1", "--scale", "1",
                 "-o", str(d / f"{stem}_c.glb")],
            ]  # fmt: skip
        runs += [["convert", str(d / "walk.bvh"), str(d / "c.glb")],
                 ["convert", str(d / "walk.glb"), str(d / "c.bvh")],
                 ["convert", str(d / "walk.bvh"), str(d / "c.gltf")]]  # fmt: skip
        if not gltf:
            runs = [a for a in runs if not any(x.endswith((".glb", ".gltf")) for x in a)]
        sink = io.StringIO()
        for argv in runs:
            with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                status = main(argv)
            if status != 0:
                raise RuntimeError(f"quatbatch {' '.join(argv)} failed: {sink.getvalue()[-2000:]}")


#: Every group of kernels, by the public functions and commands that reach them.
GROUPS: dict[str, Callable[[int, np.dtype], None]] = {
    "algebra and conversions": _algebra,
    "Euler angles": _euler,
    "interpolation": _interp,
    "tracks and key reduction": _tracks,
    "kinematics": _kinematics,
    "fitting": _fitting,
    "commands and file I/O": _commands,
}

#: Groups whose kernels follow the files' dtypes, not the step's: run once.
_ONCE = ("commands and file I/O",)


def warm_ups() -> list[tuple[str, str, int]]:
    """The steps of :func:`compile_all`: (group, dtype name, rows)."""
    from ._jit import PARALLEL_THRESHOLD

    return [
        (group, dtype, rows)
        for group in GROUPS
        for dtype in ("float64", "float32")
        for rows in (1, PARALLEL_THRESHOLD)
        if group not in _ONCE
    ] + [(group, "float64", 1) for group in _ONCE]


@dataclass
class Step:
    """One step of :func:`compile_all`: what it ran, what it compiled, how long it took."""

    group: str
    dtype: str
    rows: int
    seconds: float
    compiled: list[str]
    called: list[str]  # the public functions its group called

    def label(self) -> str:
        if self.group in _ONCE:
            return self.group
        return f"{self.group} ({self.dtype}, {self.rows} row{'s' if self.rows != 1 else ''})"


def _run_step(step: tuple[str, str, int]) -> Step:
    from numba.core import event

    group, dtype, rows = step
    recorder = event.RecordingListener()
    start = time.perf_counter()
    qb.called.clear()
    with event.install_listener("numba:compile", recorder):
        GROUPS[group](rows, np.dtype(dtype))
    compiled = [
        f"{e.data['dispatcher'].py_func.__module__}.{e.data['dispatcher'].py_func.__qualname__}"
        f"{e.data['args']}"
        for _, e in recorder.buffer
        if e.is_start
    ]
    return Step(group, dtype, rows, time.perf_counter() - start, compiled, sorted(qb.called))


@dataclass
class CompileReport:
    """What :func:`compile_all` did: its steps, the cache folders and their size."""

    steps: list[Step]
    seconds: float
    cache_dirs: list[Path]
    cache_bytes: int

    @property
    def compiled(self) -> list[str]:
        """Every specialization compiled, as ``module.function(argument types)``."""
        return [c for s in self.steps for c in s.compiled]


def cache_dirs() -> list[Path]:
    """The folders that hold quatbatch's cached kernels (``NUMBA_CACHE_DIR`` or the package's)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return [Path(user)]
    root = Path(__file__).resolve().parent
    return sorted({p.parent for p in root.rglob("*.nbi")})


def _cache_bytes(folders: Iterable[Path]) -> int:
    return sum(
        f.stat().st_size
        for d in folders
        if d.is_dir()
        for f in d.rglob("*")
        if f.suffix in (".nbi", ".nbc")
    )


def check_jobs(jobs: int) -> int:
    """`jobs` when :func:`compile_all` takes it (an integer >= 0), else the ValueError.

    Examples
    --------
    >>> check_jobs(0)
    0
    >>> check_jobs(-1)
    Traceback (most recent call last):
    ...
    ValueError: `jobs` must be an integer >= 0, got -1.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0:
        raise ValueError(f"`jobs` must be an integer >= 0, got {jobs!r}.")
    return jobs


def compile_all(
    *, jobs: int = 1, progress: Callable[[int, int, str], None] | None = None
) -> CompileReport:
    """Compile every kernel for float32 and float64, small and large batches, into the cache.

    Parameters
    ----------
    jobs : int, default 1
        Processes to compile in (each takes whole steps; Numba writes each
        kernel's cache entry atomically). 0 means one per CPU.
    progress : callable, optional
        Called as ``progress(done, total, label)`` after each step.

    Returns
    -------
    CompileReport

    Examples
    --------
    >>> from quatbatch.compile import warm_ups
    >>> len(warm_ups())   # 6 groups x 2 dtypes x (1 row, a large batch), and the commands
    25
    """
    check_jobs(jobs)
    from ._jit import CACHE

    if not CACHE:
        raise ValueError(
            "There is no cache to compile into: QUATBATCH_DISABLE_CACHE is set, or no cache "
            "folder is writable (set NUMBA_CACHE_DIR to a writable folder)."
        )
    steps = warm_ups()
    workers = jobs or os.cpu_count() or 1
    start = time.perf_counter()
    done: list[Step] = []
    if workers == 1:
        results: Iterable[Step] = map(_run_step, steps)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        results = pool.map(_run_step, steps)
    try:
        for r in results:
            done.append(r)
            if progress is not None:
                progress(len(done), len(steps), r.label())
    finally:
        if pool is not None:
            pool.shutdown()
    cold = unwarmed(name for step in done for name in step.called)
    if cold:
        raise RuntimeError(
            f"The compile plan calls no warm-up of {', '.join(cold)}: every public function "
            "that quatbatch declares needs one (quatbatch/compile.py, GROUPS)."
        )
    folders = cache_dirs()
    return CompileReport(done, time.perf_counter() - start, folders, _cache_bytes(folders))


def _bar(stream: TextIO) -> Callable[[int, int, str], None]:
    def draw(done: int, total: int, label: str) -> None:
        width = 30
        fill = width * done // total
        end = "\n" if done == total else ""
        stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} {label:50.50}{end}")
        stream.flush()

    return draw


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch compile`` (also ``python -m quatbatch.compile``)."""
    parser.add_argument("--jobs", "-j", type=int, default=1, metavar="N",
                        help="compile in N processes (0: one per CPU; default 1)")  # fmt: skip
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    parser.add_argument("--verbose", "-v", action="store_true",
                        help="list every specialization compiled, under its step")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Compile with parsed options; print where the cache is and its size; the exit status."""
    try:
        check_jobs(args.jobs)  # compile_all's rule, first: a usage error (2), not a failure (1)
    except ValueError:
        print(f"quatbatch compile: --jobs must be >= 0, got {args.jobs}", file=sys.stderr)
        return 2
    show = not args.quiet and sys.stderr.isatty()
    report = compile_all(jobs=args.jobs, progress=_bar(sys.stderr) if show else None)
    for step in report.steps:
        print(f"  {step.label():55} {len(step.compiled):3} compiled  {step.seconds:6.1f} s")
        if args.verbose:
            for name in step.compiled:
                print(f"      {name}")
    folders = ", ".join(str(d) for d in report.cache_dirs) or "(none found)"
    kernels = len({c.split("(")[0] for c in report.compiled})
    print(
        f"compiled {len(report.compiled)} specializations of {kernels} kernels in "
        f"{len(report.steps)} steps (every public function for float32 and float64, small "
        f"and large batches, and every command) in {report.seconds:.1f} s; cache: {folders}, "
        f"{report.cache_bytes / 1e6:.1f} MB"
    )
    shipped = _shipped_note()
    if shipped:
        print(shipped)
    return 0


def _shipped_note() -> str | None:
    """A line on the shipped kernels when they served this machine (nothing left to compile)."""
    from numba.core.registry import cpu_target

    from . import _shipped

    if _shipped.why_not(cpu_target.target_context.codegen()) is None:
        return f"the kernels shipped in this install ({_shipped.TIER}) serve this machine"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quatbatch.compile [--jobs N] [--quiet]``."""
    parser = argparse.ArgumentParser(prog="python -m quatbatch.compile",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
