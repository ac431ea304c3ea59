"""The trigonometric kernels' figures for the report: vectorization, and track sampling.

``vectorization_rows`` runs each trigonometric operation's quatbatch call once,
captures the kernels it dispatches, and reports per kernel and dtype whether
its compiled loop has packed (ymm/zmm) arithmetic and what the serial twin
costs per row (:func:`vectorization`). ``sample_vs_scipy``
times ``quatbatch.sample`` (linear) against scipy's ``Slerp`` on a 1e4-key track
at 1e6 random query times, side by side.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from . import cases, harness, peers

#: Operations whose work is trigonometry (the issue's list), by benchmark name.
TRIG_OPS = ("to_euler[ZYX]", "to_euler[ZYZ]", "from_euler[xyz]", "from_euler[ZYZ]",
            "to_rotvec", "from_rotvec", "slerp", "power", "angle_between", "nlerp")
#: Below this many packed instructions in a kernel's assembly its loop is not
#: vectorized (scalar kernels have a few dozen from set-up code; vectorized ones 150-600).
VECTORIZED_MIN = 100


def _vectorized(packed: int, libm: list[str]) -> bool:
    """Packed instructions and no libm call in the kernel (the rare libm passes of from_euler,
    from_rotvec, power and slerp are kernels of their own, called only when a row needs one)."""
    return packed >= VECTORIZED_MIN and not libm


#: Why a kernel's loop is left scalar (shown where the diagnostic says "no").
WHY_NOT = {
    "sample (linear)": "the slerp evaluation vectorizes over structure-of-arrays blocks "
                       "(tracks.linear_run); the per-query segment search and the gather of "
                       "each segment's set-up stay scalar (data-dependent loads, about 60 % of "
                       "its time); linear_segments and bucket_index are per-call set-up, scalar",
}


def vectorization_rows(ops: dict[str, peers.Operation], n: int = 100_000) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for name in TRIG_OPS:
        if name not in ops:
            continue
        for dtype in ("float64", "float32"):
            for r in vectorization(ops[name], dtype, n):
                ok = _vectorized(r["packed"], r["libm"])
                why = "" if ok else WHY_NOT.get(name.split("[")[0], "")
                rows.append({"op": name, **r, "vectorized": ok, "why": why})
    rows += _sample_rows(n)
    return rows


def _track(n_keys: int, n_query: int, dtype: Any = np.float64, seed: int = 5):
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(0, 100, n_keys))
    q = rng.normal(size=(n_keys, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.uniform(times[0], times[-1], n_query)
    return times, q.astype(dtype), t


def _sample_rows(n: int) -> list[dict[str, Any]]:
    import quatbatch as qb

    track = _track(10_000, n, "float64")
    out = []
    for r in kernel_figures(lambda: qb.sample(*track), "float64"):
        ok = _vectorized(r["packed"], r["libm"])
        out.append({"op": "sample (linear)", **r, "vectorized": ok,
                    "why": "" if ok else WHY_NOT["sample (linear)"]})
    return out


def sample_vs_scipy(n_keys: int = 10_000, n_query: int = 1_000_000) -> dict[str, float]:
    """Seconds per call: quatbatch ``sample`` (linear) and scipy ``Slerp`` (built outside)."""
    from scipy.spatial.transform import Rotation, Slerp

    import quatbatch as qb

    times, q, t = _track(n_keys, n_query)
    slerp = Slerp(times, Rotation.from_quat(q, scalar_first=True))
    ours = qb.sample(times, q, t)
    theirs = slerp(t).as_quat(scalar_first=True)
    agree = float(np.abs(np.abs(np.sum(ours * theirs, axis=1)) - 1).max())
    return {"quatbatch": harness.time_call(lambda: qb.sample(times, q, t), repeats=3, budget=3),
            "scipy": harness.time_call(lambda: slerp(t), repeats=3, budget=6),
            "max |1 - |dot||": agree}


#: Packed floating-point instructions (arithmetic, moves, shuffles, blends) on 256-bit
#: (AVX2) or 512-bit registers, in AT&T syntax.
_PACKED = re.compile(r"\bv\w+p[sd]\s[^\n]*%[yz]mm")


_LIBM = re.compile(r"\$(sin|cos|tan|atan2|atan|asin|acos|exp|log|pow|frexp|ldexp)f?\b")


def packed_count(dispatcher: Any, sig: Any) -> tuple[int, set[str]]:
    """Packed floating-point instructions in the compiled ``sig`` of ``dispatcher``, and the
    libm functions its code calls.

    Numba cannot inspect code it loaded from its cache, so the function is
    compiled again, uncached, with the same options, for the inspection alone.
    """
    import warnings

    import numba

    opts = {k: v for k, v in dispatcher.targetoptions.items() if k not in ("cache", "nopython")}
    fresh = numba.njit(**opts)(dispatcher.py_func)
    fresh.compile(sig)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        asm = fresh.inspect_asm(fresh.signatures[0])
    return len(_PACKED.findall(asm)), set(_LIBM.findall(asm))


def vectorization(op: peers.Operation, dtype: Any, n: int = 100_000,
                  seed: int = 1234) -> list[dict[str, Any]]:
    """Per kernel that ``op``'s quatbatch call dispatches: packed instructions and serial ns/row.

    The kernel's serial twin is timed alone on the call's own arguments (one
    thread, so the figure is per-row work, not the machine's parallelism); its
    assembly (``inspect_asm``) is searched for packed arithmetic on ymm/zmm
    registers. A loop LLVM did not vectorize has none, or only a handful from
    set-up code outside the loop; the vectorized ones have hundreds.
    """
    dtype = np.dtype(dtype)
    call, _ = op.impls[peers.QB](op.make(n, dtype, np.random.default_rng(seed)))
    return kernel_figures(call, dtype.name)


def kernel_figures(call: Any, dtype: str) -> list[dict[str, Any]]:
    """Per ``Twins`` kernel that ``call`` dispatches: packed instructions, the libm functions
    called and the serial twin's ns per row on the call's own arguments."""
    out = []
    for label, twins, rows, args in cases.capture_kernels(call):
        serial = twins.serial
        serial(*args)
        types = tuple(serial.typeof_pyval(a) for a in args)
        sig = next((s for s in serial.signatures if tuple(s) == types), serial.signatures[-1])
        t = harness.time_call(lambda a=args, f=serial: f(*a), repeats=3, min_time=0.01, budget=0.5)
        packed, libm = packed_count(serial, sig)
        out.append({"kernel": label, "dtype": dtype, "packed": packed,
                    "libm": sorted(libm), "ns_per_row": t / max(rows, 1) * 1e9})
    return out
