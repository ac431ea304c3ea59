"""What every benchmark shares: the timing loops, the process runner, the report writer, and
the agreement checks and memory-bandwidth floor of the report's cases.

* :func:`time_call` (one call, best of repeats, loops grown for tiny calls) and
  :func:`interleaved` (several calls sampled in rounds, for their ratios) are
  the in-process timings.
* :func:`run_python` / :func:`run_process` start every child process, with the
  environment of :func:`child_env` (this repository first on ``PYTHONPATH``).
* :func:`write_section` replaces one ``## `` section of ``BENCHMARKS.md``.

A benchmark case is one operation at one batch size and dtype. Preparing it
runs every implementation once and compares its answer with the reference
(scipy end to end where scipy has the operation, else the plain NumPy
formula): an implementation that disagrees is marked and never timed, so a
fast wrong answer cannot win. While quatbatch's function raises
``NotImplementedError`` the whole operation is skipped, with a note.

Two extra rows are timed for every case:

``floor``
    NumPy streaming the bytes the operation must move: ``np.add(a, b, out=c)``
    on preallocated arrays of the same dtype whose total size is the bytes of
    the inputs plus the bytes of the output.
``quatbatch kernel``
    A diagnostic: quatbatch's compiled kernel alone, called with the arguments
    its wrapper passed (output preallocated; no validation, no allocation, no
    shape handling). The gap to ``quatbatch`` is wrapper overhead.
``quatbatch kernel (fresh output)``
    The kernel writing into a new ``np.empty`` output at each call: the gap to
    ``quatbatch kernel`` is allocation and first-touch page faults, the gap to
    ``quatbatch`` is validation and Python overhead.
``quatbatch kernel (serial)``
    Where the wrapper chose the threaded twin: the serial twin on the same
    arguments, to show what the threads bring.
"""

from __future__ import annotations

import gc
import importlib
import json
import os
import pkgutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from . import peers

REPO = Path(__file__).resolve().parents[1]
REPORT = REPO / "BENCHMARKS.md"

FLOOR = "floor"
KERNEL = "quatbatch kernel"
KERNEL_SERIAL = "quatbatch kernel (serial)"
KERNEL_FRESH = "quatbatch kernel (fresh output)"

#: Base agreement tolerance per dtype (absolute, on unit-scale quantities).
BASE_TOL = {np.dtype(np.float64): 1e-9, np.dtype(np.float32): 2e-4}


@dataclass
class Case:
    """One operation at one size and dtype, with every implementation checked."""

    op: peers.Operation
    n: int
    dtype: np.dtype
    inputs: tuple[np.ndarray, ...] = ()
    calls: dict[str, Callable[[], Any]] = field(default_factory=dict)
    #: "ok", or why an implementation is not timed ("disagrees ...", "error ...").
    status: dict[str, str] = field(default_factory=dict)
    #: Largest difference from the reference, per implementation.
    error: dict[str, float] = field(default_factory=dict)
    reference: str = ""
    #: The reference result, as compared (see :func:`as_compared`).
    ref: np.ndarray | None = None
    #: Duration of each implementation's checked call (seconds).
    first: dict[str, float] = field(default_factory=dict)
    nbytes: int = 0
    #: Set when the whole operation is skipped (quatbatch not implemented yet).
    skipped: str = ""
    notes: list[str] = field(default_factory=list)


def _to_quat(x: np.ndarray, how: str) -> np.ndarray:
    """Rows of Euler angles or rotation vectors as unit quaternions (plain NumPy formulas)."""
    if how.startswith("euler:"):
        return peers.np_from_euler(x, how[6:])
    return peers.np_from_rotvec(x)


def as_compared(x: np.ndarray, how: str) -> np.ndarray:
    """A result in the form it is compared in: float64, one row per rotation."""
    x = np.asarray(x, dtype=np.float64)
    if how.startswith("euler:") or how == "rotvec":
        return x.reshape(-1, 3)
    if how == "quat":
        return x.reshape(-1, 4)
    return x.reshape(-1)


def difference(a: np.ndarray, ref: np.ndarray, how: str) -> float:
    """Largest difference of ``a`` from ``ref`` (already :func:`as_compared`), the way ``how`` says.

    Quaternions are compared up to sign, row by row. Euler angles and rotation
    vectors are compared as the rotations they stand for: rows whose numbers
    agree (angles modulo 2π) pass at once, the others are converted to
    quaternions and compared up to sign (a different but equivalent triple,
    or the two rotation vectors of a half turn, then agree).
    """
    a = as_compared(a, how)
    if a.shape != ref.shape:
        return float("inf")
    if a.ndim == 1:
        return float(np.max(np.abs(a - ref), initial=0.0))
    if how == "quat":
        d = np.minimum(np.abs(a - ref).max(axis=-1), np.abs(a + ref).max(axis=-1))
        return float(np.max(d, initial=0.0))
    d = a - ref
    if how.startswith("euler:"):
        d = np.remainder(d + np.pi, 2 * np.pi) - np.pi
    d = np.abs(d).max(axis=-1)
    off = d > 1e-12
    if np.any(off):
        qa, qr = _to_quat(a[off], how), _to_quat(ref[off], how)
        d[off] = np.minimum(np.abs(qa - qr).max(axis=-1), np.abs(qa + qr).max(axis=-1))
    return float(np.max(d, initial=0.0))


def tolerance(op: peers.Operation, n: int, dtype: np.dtype) -> float:
    return BASE_TOL[np.dtype(dtype)] * op.tol(n)


def floor_call(nbytes: int, dtype: np.dtype) -> Callable[[], Any]:
    """``np.add(a, b, out=c)`` streaming ``nbytes`` in total (a, b read; c written)."""
    item = np.dtype(dtype).itemsize
    m = max(1, -(-nbytes // (3 * item)))
    a = np.full(m, 1.0, dtype=dtype)
    b = np.full(m, 2.0, dtype=dtype)
    c = np.empty(m, dtype=dtype)
    c.fill(0.0)  # touch the pages now, not inside the timing
    return lambda: np.add(a, b, out=c)


def kernel_modules() -> list[Any]:
    import quatbatch.kernels as kpkg

    return [importlib.import_module(f"{kpkg.__name__}.{m.name}")
            for m in pkgutil.iter_modules(kpkg.__path__)]


def capture_kernels(call: Callable[[], Any]) -> list[tuple[str, Any, int, tuple]]:
    """Run ``call`` and record every ``Twins`` kernel it dispatches: (name, twins, n, args).

    Each ``Twins`` attribute of the ``quatbatch.kernels`` modules is replaced by a
    recorder for the duration of the call (the wrappers look their kernels up
    as module attributes, ``k.name(n)``), then restored.
    """
    from quatbatch._jit import Twins

    seen: list[tuple[str, Any, int, tuple]] = []

    class Recorder:
        #: no compiled entry points, so that small calls come through __call__ too
        entries: ClassVar[dict] = {}

        def __init__(self, twins: Twins, label: str):
            self.twins, self.label = twins, label

        def __call__(self, n: int, key: Any = None):
            fn = self.twins(n)  # (no key: the recorded call goes through the dispatcher)

            def record(*args):
                seen.append((self.label, self.twins, n, args))
                return fn(*args)

            return record

        def __getattr__(self, name):
            return getattr(self.twins, name)

    patched = []
    for mod in kernel_modules():
        for name, obj in list(vars(mod).items()):
            if isinstance(obj, Twins):
                patched.append((mod, name, obj))
                setattr(mod, name, Recorder(obj, f"{mod.__name__.rsplit('.', 1)[-1]}.{name}"))
    try:
        call()
    finally:
        for mod, name, obj in patched:
            setattr(mod, name, obj)
    return seen


def prepare(op: peers.Operation, n: int, dtype: Any, impls: tuple[str, ...] | None = None,
            extras: bool = True, seed: int = 1234, reference: np.ndarray | None = None) -> Case:
    """Make the inputs, run and check every implementation, build the timed calls.

    ``impls`` limits the implementations timed (quatbatch always is). The
    reference is scipy if it is timed, else the NumPy formula, else the first
    peer that has the operation; when none of them is timed, the reference
    result ``reference`` (the :attr:`Case.ref` of the float64 case with the
    same seed: the same inputs before rounding) is used if given, else the
    reference is run for the check alone.
    """
    dtype = np.dtype(dtype)
    case = Case(op, n, dtype, notes=list(op.notes))
    case.inputs = op.make(n, dtype, np.random.default_rng(seed))
    timed = [k for k in op.impls if impls is None or k in impls or k == peers.QB]
    check = [k for k in (peers.SCIPY, peers.NUMPY, peers.NQ, peers.QN) if k in op.impls]
    if check and not any(k in timed for k in check) and reference is None:
        timed.append(check[0])  # the reference, run for the check only
        case.status[check[0]] = "checked, not timed"
    results: dict[str, np.ndarray] = {}
    for name in timed:
        try:
            call, extract = op.impls[name](case.inputs)
            t0 = time.perf_counter()
            out = call()
            case.first[name] = time.perf_counter() - t0
            results[name] = extract(out)
        except NotImplementedError:
            if name == peers.QB:
                case.skipped = "quatbatch raises NotImplementedError (not written yet)"
                return case
            case.status[name] = "error: NotImplementedError"
            continue
        except ImportError as exc:
            case.status[name] = f"not installed ({exc.name})"
            continue
        except Exception as exc:  # a peer that cannot do this case
            if name == peers.QB:
                case.skipped = f"quatbatch raised {type(exc).__name__}: {exc}"
                return case
            case.status[name] = f"error: {type(exc).__name__}: {str(exc)[:80]}"
            continue
        if case.status.get(name) != "checked, not timed":
            case.calls[name] = call
    for name in (peers.SCIPY, peers.NUMPY, peers.NQ, peers.QN, peers.QB):
        if name in results and (name != peers.QB or reference is None):
            case.reference = name
            ref = as_compared(results[name], op.compare)
            break
    else:
        case.reference = "float64 reference"
        ref = reference
    case.ref = ref
    tol = tolerance(op, n, dtype)
    for name, res in results.items():
        err = difference(res, ref, op.compare)
        case.error[name] = err
        if err > tol:
            case.status[name] = f"disagrees with {case.reference} by {err:.2g} (tol {tol:.2g})"
            case.calls.pop(name, None)
        elif name in case.calls:
            case.status[name] = "ok"
    case.nbytes = (sum(a.nbytes for a in case.inputs)
                   + np.asarray(results[peers.QB]).astype(dtype).nbytes)
    if op.name == "slerp" and n == 1000:  # informational: once per run is enough
        _check_raw_slerps(case, ref, tol)
    if extras:
        case.calls[FLOOR] = floor_call(case.nbytes, dtype)
        case.status[FLOOR] = "ok"
        try:
            seen = capture_kernels(case.calls[peers.QB])
        except Exception as exc:  # the diagnostic must never break a benchmark
            seen = []
            case.notes.append(f"kernel capture failed: {exc}")
        if len(seen) == 1:
            label, twins, rows, args = seen[0]
            fn = twins(rows)
            case.calls[KERNEL] = lambda: fn(*args)
            twin = "parallel" if fn is twins.parallel else "serial"
            case.status[KERNEL] = f"ok ({label}, {twin})"
            last = args[-1] if args else None
            if isinstance(last, np.ndarray) and last.size == np.asarray(results[peers.QB]).size:
                # the kernel writing into a new np.empty each call, as the wrapper does
                head = args[:-1]
                case.calls[KERNEL_FRESH] = lambda: fn(*head, np.empty_like(last))
                case.status[KERNEL_FRESH] = f"ok ({label}, {twin})"
            if fn is twins.parallel:  # how much the threads bring (or cost, on a busy machine)
                case.calls[KERNEL_SERIAL] = lambda: twins.serial(*args)
                case.status[KERNEL_SERIAL] = f"ok ({label}, serial)"
    return case


def time_case(case: Case, repeats: int = 5, min_time: float = 0.01,
              budget: float = float("inf")) -> dict[str, float]:
    """Time every call of a prepared case (see :func:`time_call`); seconds per call."""
    out = {}
    for name, fn in case.calls.items():
        # A peer's checked call is its first sample; quatbatch's may have compiled.
        first = case.first.get(name) if name in case.first and name != peers.QB else None
        out[name] = time_call(fn, repeats, min_time, budget, first)
    return out


def _check_raw_slerps(case: Case, ref: np.ndarray, tol: float) -> None:
    """Record whether the peers' own slerps (without our flip) take the short arc."""
    for name, adapter in peers.raw_peer_slerps().items():
        if name not in case.calls:
            continue
        try:
            call, extract = adapter(case.inputs)
            err = difference(extract(call()), ref, "quat")
        except Exception as exc:  # pragma: no cover - informational only
            case.notes.append(f"{name} raw slerp failed: {exc}")
            continue
        if err > tol:
            p, q = case.inputs[0], case.inputs[1]
            frac = float(np.mean(np.sum(p.astype(float) * q, axis=-1) < 0))
            case.notes.append(
                f"{name}'s own slerp takes the long arc ({100 * frac:.0f}% of these pairs have "
                f"p·q < 0; max error {err:.2g}): timed with the flip."
            )
        else:
            case.notes.append(f"{name}'s own slerp takes the short arc here (max error {err:.2g}).")


def time_call(fn: Callable[[], Any], repeats: int = 5, min_time: float = 0.01,
              budget: float = float("inf"), first: float | None = None) -> float:
    """Best time of one call, in seconds: best of ``repeats`` runs of ``loops`` calls.

    ``loops`` is grown until one run lasts at least ``min_time`` (so that
    timer resolution and loop overhead do not matter for tiny calls), then the
    best of ``repeats`` runs (time.perf_counter) is kept, with the garbage
    collector off as in :mod:`timeit`. A call slower than ``min_time`` is
    timed singly, and only as often as ``budget`` seconds allow (at least
    once); ``first`` is the duration of a call already made (the agreement
    check), counted as a sample, else a warm-up call is made first.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        if first is None:
            fn()
            first = _run(fn, 1)
        if first >= min_time:
            samples = [first]
            while len(samples) < repeats and (len(samples) + 1) * min(samples) <= budget:
                samples.append(_run(fn, 1))
            return min(samples)
        loops = 1
        while True:
            t = _run(fn, loops)
            if t >= min_time or loops >= 1 << 22:
                break
            loops = max(2 * loops, int(loops * 1.2 * min_time / max(t, 1e-9)))
        more = interleaved({"fn": per_call(fn, loops)}, repeats - 1, warm=False)["fn"]
        best = min([t / loops, *more])
    finally:
        if enabled:
            gc.enable()
    return best


def _run(fn: Callable[[], Any], loops: int) -> float:
    perf = time.perf_counter
    t0 = perf()
    for _ in range(loops):
        fn()
    return perf() - t0


def interleaved(samplers: Mapping[str, Callable[[], float]], rounds: int, *, least: int = 0,
                budget: float = float("inf"), warm: bool = True) -> dict[str, list[float]]:
    """The samples of every sampler (each call of one returns one sample, in seconds), in rounds.

    Every round takes one sample of each sampler, one after another, so that a
    busy spell of the machine (other jobs) touches all of them alike: the best
    of many rounds is each one's quiet time, and ratios between them hold up on
    a loaded machine where sequential best-of-N runs do not. ``rounds`` rounds
    at most; after ``least`` of them, the rounds stop once the samples add up
    to ``budget`` seconds. ``warm``: each sampler is called once first, untimed
    (compiles, caches). The garbage collector is off while sampling.

    Examples
    --------
    >>> found = interleaved({"a": lambda: 1.0, "b": lambda: 2.0}, rounds=3)
    >>> found
    {'a': [1.0, 1.0, 1.0], 'b': [2.0, 2.0, 2.0]}
    >>> len(interleaved({"a": lambda: 1.0}, rounds=9, least=2, budget=3.0)["a"])
    3
    """
    found: dict[str, list[float]] = {name: [] for name in samplers}
    enabled = gc.isenabled()
    gc.disable()
    try:
        if warm:
            for sample in samplers.values():
                sample()
        spent = 0.0
        for done in range(rounds):
            if done >= least and spent >= budget:
                break
            for name, sample in samplers.items():
                found[name].append(sample())
                spent += found[name][-1]
    finally:
        if enabled:
            gc.enable()
    return found


def loadavg() -> tuple[float, ...] | None:
    """The machine's load averages (1, 5, 15 minutes), where the system has them."""
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return None


def per_call(fn: Callable[[], Any], loops: int = 1) -> Callable[[], float]:
    """A sampler for :func:`interleaved`: seconds per call of ``fn``, over ``loops`` calls."""
    return lambda: _run(fn, loops) / loops


# --------------------------------------------------------------------------- processes

#: Variables the start-up figures drop: a cache switched off, or a cache folder chosen
#: by the caller, would measure another set-up than the one a user has.
CACHE_VARIABLES = ("NUMBA_CACHE_DIR", "QUATBATCH_DISABLE_CACHE")


def child_env(extra: Mapping[str, str] | None = None, drop: Iterable[str] = ()) -> dict[str, str]:
    """A child's environment: this one's, the repository first on ``PYTHONPATH`` (the children
    run this tree), the variables ``drop`` removed, then ``extra`` set (``PYTHONPATH`` too).

    Examples
    --------
    >>> env = child_env({"NUMBA_CACHE_DIR": "/tmp/c"}, drop=["HOME"])
    >>> env["PYTHONPATH"].split(os.pathsep)[0] == str(REPO), "HOME" in env, env["NUMBA_CACHE_DIR"]
    (True, False, '/tmp/c')
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    for key in drop:
        env.pop(key, None)
    env.update(extra or {})
    return env


@dataclass
class Ran:
    """What a child process did: its wall seconds, exit status and output."""

    seconds: float
    returncode: int
    stdout: str
    stderr: str

    def last_json(self) -> Any:
        """The last line of its standard output, read as JSON (None if it printed nothing)."""
        lines = self.stdout.strip().splitlines()
        return json.loads(lines[-1]) if lines else None


def run_process(argv: Sequence[str], env: Mapping[str, str] | None = None, *,
                cwd: str | Path = REPO, timeout: float | None = None,
                preexec: Callable[[], None] | None = None, check: bool = True) -> Ran:
    """Run ``argv`` (output captured as text) and time it, wall clock.

    ``env`` defaults to :func:`child_env`. With ``check`` a failure raises
    ``RuntimeError`` with the end of its standard error.

    Examples
    --------
    >>> ran = run_process([sys.executable, "-c", "print('[1, 2]')"])
    >>> ran.returncode, ran.last_json(), ran.seconds > 0
    (0, [1, 2], True)
    """
    start = time.perf_counter()
    done = subprocess.run(list(argv), env=dict(env) if env is not None else child_env(), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=preexec)
    ran = Ran(time.perf_counter() - start, done.returncode, done.stdout, done.stderr)
    if check and done.returncode:
        raise RuntimeError(f"{' '.join(map(str, argv))[:200]} failed ({done.returncode}):\n"
                           f"{done.stderr[-3000:]}")
    return ran


def run_python(*args: str | Path, **options: Any) -> Ran:
    """:func:`run_process` of this interpreter; ``args``: ``"-c", code``, a script, ``"-m"``..."""
    return run_process([sys.executable, *map(str, args)], **options)


# --------------------------------------------------------------------------- the report


def write_section(text: str, report: Path = REPORT, until: str = "\n## ") -> None:
    r"""Put ``text`` into ``report`` in place of the part that starts with its first line and ends
    before the next ``until`` (a ``## `` heading; the end of the file if there is none); append
    it where the report has no such part. Text before and after is kept as it is.

    Examples
    --------
    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "B.md"
    >>> _ = path.write_text("# B\n\n## One\n\nold\n\n## Two\n\nkept\n")
    >>> write_section("## One\n\nnew\n", path)
    >>> write_section("## Three\n\nadded", path)
    >>> print(path.read_text(), end="")
    # B
    <BLANKLINE>
    ## One
    <BLANKLINE>
    new
    <BLANKLINE>
    ## Two
    <BLANKLINE>
    kept
    <BLANKLINE>
    ## Three
    <BLANKLINE>
    added
    """
    title = text.split("\n", 1)[0]
    old = report.read_text(encoding="utf-8") if report.exists() else ""
    head, found, tail = old.partition(title)
    rest = tail[tail.find(until) + 1:] if found and until in tail else ""
    head = head.rstrip("\n")
    new = (head + "\n\n" if head else "") + text.rstrip("\n") + "\n" + ("\n" + rest if rest else "")
    report.write_text(new, encoding="utf-8")
