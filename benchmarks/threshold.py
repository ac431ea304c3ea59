"""The serial-versus-threads crossover, for setting ``quatbatch._jit.PARALLEL_THRESHOLD``.

For a few kernels (multiply, slerp, from_euler) the wrapper is run once to
capture the exact arguments it passes to its ``Twins`` kernel, then
``kernel.serial(*args)`` (one thread) and ``kernel.parallel(*args)`` (the same
kernel on row blocks in quatbatch's threads, ``_jit.RowBlocks``) are timed
directly (single calls, interleaved, best and median kept) at batch sizes from
1e2 to 1e6. The crossover is the smallest size from which the threads are
faster at every larger size measured, interpolated geometrically between the
two sizes around it; a kernel's ``scale`` is its crossover over the threshold.

``python -m benchmarks.threshold`` prints a table and the crossover per
kernel, and the threshold it suggests (the largest crossover, so that no
kernel is sent to threads before they pay).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from typing import Any

import numpy as np

from . import cases, harness, peers

DEFAULT_KERNELS = ("multiply", "slerp", "from_euler[xyz]")
DEFAULT_SIZES = tuple(round(10**e) for e in np.arange(2.0, 6.01, 0.25))


def kernel_args(name: str, n: int, dtype: Any = np.float64) -> tuple[str, Any, tuple]:
    """(label, twins, args) of the one Twins kernel behind operation ``name`` at ``n`` rows."""
    op = peers.operations()[name]
    call, _ = op.impls[peers.QB](op.make(n, np.dtype(dtype), np.random.default_rng(0)))
    call()  # compile outside the capture
    seen = cases.capture_kernels(call)
    if len(seen) != 1:
        raise RuntimeError(f"{name} dispatched {len(seen)} Twins kernels, expected 1")
    label, twins, _, args = seen[0]
    return label, twins, args


def crossover(sizes: list[int], serial: list[float], parallel: list[float]) -> float | None:
    """Smallest size from which ``parallel < serial`` holds at every larger size."""
    faster = [p < s for s, p in zip(serial, parallel, strict=True)]
    if not faster or not faster[-1]:
        return None
    i = len(faster) - 1
    while i > 0 and faster[i - 1]:
        i -= 1
    if i == 0:
        return float(sizes[0])
    # geometric interpolation of where log(parallel/serial) crosses 0
    r0 = math.log(parallel[i - 1] / serial[i - 1])
    r1 = math.log(parallel[i] / serial[i])
    f = r0 / (r0 - r1) if r0 != r1 else 0.5
    lo, hi = math.log(sizes[i - 1]), math.log(sizes[i])
    return float(math.exp(lo + f * (hi - lo)))


def _samples(serial: Any, parallel: Any, args: tuple, budget: float,
             most: int = 201) -> tuple[list[float], list[float]]:
    """Single-call times of the two twins, interleaved so that both see the same load: at least
    15 rounds, then until ``budget`` seconds are spent, ``most`` rounds at most."""
    found = harness.interleaved({"serial": harness.per_call(lambda: serial(*args)),
                                 "parallel": harness.per_call(lambda: parallel(*args))},
                                most, least=15, budget=budget)  # fmt: skip
    return found["serial"], found["parallel"]


def measure(kernels: tuple[str, ...] = DEFAULT_KERNELS, sizes: tuple[int, ...] = DEFAULT_SIZES,
            budget: float = 0.3, dtype: Any = np.float64, progress: Any = None) -> dict[str, Any]:
    """Time both twins at each size: single calls, interleaved, the best and the median kept.

    The best is the figure for a quiet machine (the other cores free to take
    a share at once); the median shows this machine as it is. On a machine
    whose cores are busy with other work handing a block to a thread waits for a
    scheduler tick (milliseconds), which the median shows and the best hides.
    """
    import numba

    result: dict[str, Any] = {"threads": numba.get_num_threads(), "dtype": np.dtype(dtype).name,
                              "sizes": list(sizes), "kernels": {}, "loadavg": harness.loadavg()}
    for name in kernels:
        rows: dict[str, list[float]] = {"serial_s": [], "parallel_s": [], "serial_median_s": [],
                                        "parallel_median_s": []}
        label = ""
        for n in sizes:
            label, twins, args = kernel_args(name, n, dtype)
            ts, tp = _samples(twins.serial, twins.parallel, args, budget)
            rows["serial_s"].append(min(ts))
            rows["parallel_s"].append(min(tp))
            rows["serial_median_s"].append(statistics.median(ts))
            rows["parallel_median_s"].append(statistics.median(tp))
            if progress:
                progress(f"threshold {name} n={n}: serial {min(ts) * 1e6:.1f} us, parallel "
                         f"{min(tp) * 1e6:.1f} us (medians {statistics.median(ts) * 1e6:.1f}, "
                         f"{statistics.median(tp) * 1e6:.1f})")
        result["kernels"][name] = {
            "kernel": label, **rows,
            "crossover": crossover(list(sizes), rows["serial_s"], rows["parallel_s"]),
            "crossover_median": crossover(list(sizes), rows["serial_median_s"],
                                          rows["parallel_median_s"]),
        }
    found = [k["crossover"] for k in result["kernels"].values() if k["crossover"] is not None]
    result["suggested_threshold"] = int(max(found)) if found else None
    return result


def format_table(res: dict[str, Any]) -> str:
    lines = [f"serial vs row blocks in threads ({res['threads']} threads, {res['dtype']}, "
             f"load average {res.get('loadavg')}): best single call in µs (median in "
             "brackets), and parallel/serial of the best", ""]
    head = "| N | " + " | ".join(f"{k} serial | {k} parallel | ratio" for k in res["kernels"])
    lines += [head + " |", "|" + "---|" * (1 + 3 * len(res["kernels"]))]
    for i, n in enumerate(res["sizes"]):
        cells = []
        for k in res["kernels"].values():
            s, p = k["serial_s"][i], k["parallel_s"][i]
            sm, pm = k["serial_median_s"][i], k["parallel_median_s"][i]
            cells += [f"{s * 1e6:.1f} ({sm * 1e6:.0f})", f"{p * 1e6:.1f} ({pm * 1e6:.0f})",
                      f"{p / s:.2f}"]
        lines.append(f"| {n:,} | " + " | ".join(cells) + " |")
    lines.append("")
    for name, k in res["kernels"].items():
        c, cm = k["crossover"], k["crossover_median"]
        lines.append(
            f"- crossover {name} ({k['kernel']}): "
            + (f"N ≈ {c:,.0f}" if c else "parallel never wins at the sizes measured")
            + " (best calls); "
            + (f"N ≈ {cm:,.0f}" if cm else "never") + " (medians, this machine as loaded)")
    lines.append(f"- suggested PARALLEL_THRESHOLD (largest best-call crossover): "
                 f"{res['suggested_threshold']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kernels", nargs="*", default=list(DEFAULT_KERNELS))
    ap.add_argument("--budget", type=float, default=0.3, help="seconds of samples per size")
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args(argv)
    res = measure(tuple(args.kernels), budget=args.budget, dtype=args.dtype,
                  progress=lambda s: print(s, file=sys.stderr))
    print(json.dumps(res, indent=2) if args.json else format_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
