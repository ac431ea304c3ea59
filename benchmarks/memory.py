"""Peak extra memory of one quatbatch call: bytes allocated beyond the output.

The operations run one after another in a fresh process (``NUMBA_NRT_STATS=1``)
on a batch of ``n`` rows (default 1e7, made by tiling a random batch): each
one's kernels are compiled first on small inputs (both twins), then
:mod:`tracemalloc` (which sees every NumPy allocation) is started and one
call made. ``extra`` is the peak traced memory minus the
output's bytes: 0 means no temporary besides the output. Numba's own
allocator is not traced by tracemalloc, so the number of NRT allocations made
during the call is reported too (kernels should make none per row).

``python -m benchmarks.memory [--n N] [OP ...]`` prints JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import tracemalloc
from typing import Any

import numpy as np

from . import harness

DEFAULT_OPS = ("multiply", "to_matrix", "slerp", "from_euler[xyz]")


def _children(names: list[str], n: int, dtype: str) -> list[dict[str, Any]]:
    return [_child(name, n, dtype) for name in names]


def _child(name: str, n: int, dtype: str) -> dict[str, Any]:
    from numba.core.runtime import rtsys

    import quatbatch._jit as jit

    from . import peers

    op = peers.operations()[name]
    dt = np.dtype(dtype)
    for rows in (4, max(jit.PARALLEL_THRESHOLD, 4) + 1):  # compile both twins first
        op.impls[peers.QB](op.make(rows, dt, np.random.default_rng(0)))[0]()
    # n rows made by tiling a smaller random batch: only the sizes matter here
    m = min(n, 100_000)
    x = tuple(np.ascontiguousarray(np.tile(a, (-(-n // m),) + (1,) * (a.ndim - 1))[:n])
              for a in op.make(m, dt, np.random.default_rng(1)))
    call, _ = op.impls[peers.QB](x)
    before = rtsys.get_allocation_stats()
    tracemalloc.start()
    out = call()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    after = rtsys.get_allocation_stats()
    out_bytes = int(np.asarray(out).nbytes)
    in_bytes = int(sum(a.nbytes for a in x))
    del x, call, out  # free before the next operation
    return {
        "op": name, "n": n, "dtype": dtype, "input_bytes": in_bytes,
        "output_bytes": out_bytes, "peak_traced_bytes": int(peak),
        "extra_bytes": int(peak) - out_bytes, "extra_over_output": (peak - out_bytes) / out_bytes,
        "nrt_allocations": int(after.alloc - before.alloc),
    }


def measure(ops: tuple[str, ...] = DEFAULT_OPS, n: int = 10**7,
            dtype: str = "float64") -> list[dict[str, Any]]:
    """Measure the operations one after another in one fresh process; one record each."""
    r = harness.run_python("-m", "benchmarks.memory", "--child", "--n", str(n), "--dtype", dtype,
                           *ops, env=harness.child_env({"NUMBA_NRT_STATS": "1"}), timeout=600,
                           check=False)  # fmt: skip
    if r.returncode:
        return [{"op": name, "n": n, "dtype": dtype, "error": r.stderr.strip()[-500:]}
                for name in ops]
    return r.last_json()


def section(found: list[dict[str, Any]]) -> list[str]:
    """The report's memory section, from :func:`measure`'s records (Markdown lines)."""
    L: list[str] = []
    L += ["## Peak extra memory (tracemalloc, N = 1e7, float64)", "",
          "| operation | input MB | output MB | peak traced MB | extra MB | "
          "NRT allocations |", "|---|---|---|---|---|---|"]
    for x in found:
        if "error" in x:
            L.append(f"| {x['op']} | error: {x['error'][:100]} | | | | |")
            continue
        L.append(f"| {x['op']} | {x['input_bytes'] / 1e6:.0f} | {x['output_bytes'] / 1e6:.0f}"
                 f" | {x['peak_traced_bytes'] / 1e6:.1f} | {x['extra_bytes'] / 1e6:.3f} | "
                 f"{x['nrt_allocations']} |")
    L += ["", "Extra = peak traced bytes during the call minus the output's bytes "
          "(tracemalloc traces NumPy's allocations; Numba's own allocator is counted "
          "separately as NRT allocations).", ""]
    return L


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ops", nargs="*", default=list(DEFAULT_OPS))
    ap.add_argument("--n", type=int, default=10**7)
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_children(args.ops, args.n, args.dtype)))
    else:
        print(json.dumps(measure(tuple(args.ops), args.n, args.dtype), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
