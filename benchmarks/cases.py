"""The report's cases: agreement checks, the memory-bandwidth floor, the kernel rows.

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

import importlib
import pkgutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import harness, peers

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
    """Time every call of a prepared case (:func:`benchmarks.harness.time_call`), s per call."""
    out = {}
    for name, fn in case.calls.items():
        # A peer's checked call is its first sample; quatbatch's may have compiled.
        first = case.first.get(name) if name in case.first and name != peers.QB else None
        out[name] = harness.time_call(fn, repeats, min_time, budget, first)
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
