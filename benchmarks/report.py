"""Run the benchmarks side by side and write ``BENCHMARKS.md`` and ``benchmarks/bench.png``.

``python -m benchmarks.report`` runs the quick subset (under two minutes on a
quiet 2-core machine): every operation in float64 at N = 1, 1e3, 1e5, 1e6 with
every implementation, float32 at N = 1 and 1e6 for quatbatch and the floor
only, the start-up figures without the every-kernel compile, and the memory
check. ``--full`` runs everything: both dtypes at every N with every
implementation, more repeats, the every-kernel compile and the threshold scan.

Timing: for each (operation, N, dtype) every implementation is first checked
against the reference (see :mod:`benchmarks.harness`), then timed as the best
of several repeats with :func:`time.perf_counter`, each repeat looping enough
calls to last a few milliseconds. The implementations of one case are timed
one after another in the same run, so their ratios are side by side.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import harness, peers, trig
from .small_calls import SECTION
from .targets import BIG, F32_COMPUTE, targets

REPO = Path(__file__).resolve().parents[1]
SIZES = (1, 1_000, 100_000, 1_000_000)
IMPL_ORDER = (peers.QB, peers.QB_OUT, harness.KERNEL, harness.KERNEL_FRESH,
              harness.KERNEL_SERIAL, *peers.PEERS, harness.FLOOR)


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


#: Compute-bound operations with a float32 target (issue 11), besides the memory-bound ones.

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
            "versions": versions, "loadavg_start": _loadavg(),
            "date": datetime.datetime.now().isoformat(timespec="seconds")}


def _loadavg() -> tuple[float, ...] | None:
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return None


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
                case = harness.prepare(op, n, dtype, impls=config.plan(op, dtype, n),
                                       reference=refs.get((name, n)))
                if dtype == "float64" and case.ref is not None:
                    refs[(name, n)] = case.ref
                if case.skipped:
                    res.skipped[name] = case.skipped
                    progress(f"{name}: skipped ({case.skipped})")
                    break
                times = harness.time_case(case, config.repeats, config.min_time, config.budget)
                res.cases[(name, dtype, n)] = {"times": times, "status": case.status,
                                               "error": case.error, "reference": case.reference,
                                               "nbytes": case.nbytes}
                res.notes[name] += [x for x in case.notes if x not in res.notes[name]]
                qb_t, fl = times.get(peers.QB), times.get(harness.FLOOR)
                progress(f"{name:18s} {dtype} N={n:>9,}: quatbatch {_fmt_t(qb_t)}"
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
    res.machine["loadavg_end"] = _loadavg()
    res.seconds = time.perf_counter() - t_start
    return res


# --------------------------------------------------------------------------- formatting


def _fmt_t(t: float | None) -> str:
    if t is None:
        return "-"
    if t < 1e-6:
        return f"{t * 1e9:.0f} ns"
    if t < 1e-3:
        return f"{t * 1e6:.1f} µs"
    return f"{t * 1e3:.2f} ms"


def _g(x: float | None, unit: str = "") -> str:
    if x is None:
        return "–"
    if x >= 100:
        return f"{x:,.0f}{unit}"
    if x >= 10:
        return f"{x:.1f}{unit}"
    return f"{x:.2f}{unit}"


def _n(n: int) -> str:
    return {1: "1", 1_000: "1e3", 100_000: "1e5", 1_000_000: "1e6", 10**7: "1e7"}.get(n, f"{n:,}")


def op_table(res: Results, name: str, dtype: str) -> list[str]:
    sizes = [n for n in res.config.sizes[dtype] if (name, dtype, n) in res.cases]
    if not sizes:
        return []
    big = max(sizes)
    impls = [i for i in IMPL_ORDER
             if any(i in res.cases[(name, dtype, n)]["status"] for n in sizes)]
    head = ["implementation"]
    head += ["µs/call N=1" if n == 1 else f"ns/el N={_n(n)}" for n in sizes]
    ratio_sizes = [n for n in (1, 100_000, big) if n in sizes]
    head += [f"qb/this N={_n(n)}" for n in ratio_sizes]
    head.append("check")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for impl in impls:
        cells = [f"**{impl}**" if impl == peers.QB else ("*floor*" if impl == harness.FLOOR
                                                          else impl)]
        for n in sizes:
            t = res.cases[(name, dtype, n)]["times"].get(impl)
            cells.append("–" if t is None else (_g(t * 1e6) if n == 1 else _g(t * 1e9 / n)))
        for n in ratio_sizes:
            c = res.cases[(name, dtype, n)]["times"]
            t, q = c.get(impl), c.get(peers.QB)
            cells.append(_g(q / t) if t and q and impl != peers.QB else "")
        status = res.cases[(name, dtype, big)]["status"].get(impl, "")
        err = res.cases[(name, dtype, big)]["error"].get(impl)
        if impl in (harness.FLOOR, harness.KERNEL, harness.KERNEL_FRESH, harness.KERNEL_SERIAL):
            cells.append(status.removeprefix("ok").strip(" ()"))
        elif status == "ok":
            cells.append(f"ok ({err:.1g})" if err else "ok (ref)" if
                         res.cases[(name, dtype, big)]["reference"] == impl else "ok (0)")
        else:
            cells.append(status)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown(res: Results) -> str:
    m = res.machine
    flag = " --full" if res.config.name == "full" else ""
    L: list[str] = []
    L += ["# quatbatch benchmarks", "",
          f"Generated by `python -m benchmarks.report{flag}`"
          f" ({res.config.name} run, {res.seconds:.0f} s) on {m['date']}.", "",
          "## Machine and method", "",
          f"- CPU: {m['cpu']}, {m['cores']} cores; Numba threads: {m['numba_threads']}; "
          f"PARALLEL_THRESHOLD = {m['parallel_threshold']}",
          f"- {m['platform']}; " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()),
          f"- Load average at start {m['loadavg_start']}, at end {m.get('loadavg_end')}. "
          "The machine is shared with other jobs: timings are noisy (±20 % or more between runs).",
          f"- Timing: best of {res.config.repeats} repeats (time.perf_counter), each repeat "
          f"looping enough calls to last ≥ {res.config.min_time * 1e3:.0f} ms; a call slower than "
          f"that is timed singly, as often as {res.config.budget:g} s allows (at least once: a "
          "peer's checked call is its first sample). GC off while timing. All implementations "
          "of one case are timed one after another in the same run."
          + (" Quick run: every implementation up to N = 1e3; at 1e5 quatbatch and scipy for the "
             "compute-bound operations (scipy 1.17 takes seconds per call at 1e6); at 1e6 "
             "everything but scipy; float32 at 1e6 for the memory-bound operations, quatbatch "
             "alone (checked against the float64 reference); `--full` times everything "
             "everywhere."
             if res.config.name == "quick" else ""),
          "- Before timing, every implementation's answer is compared with the reference "
          "(scipy end to end where scipy has the operation, else plain NumPy), up to sign for "
          "quaternions, Euler angles and rotation vectors compared as rotations. One that "
          "disagrees is not timed (`check` column: the largest difference at the largest N).",
          "- **floor**: NumPy streaming the bytes the operation must read and write, "
          "`np.add(a, b, out=c)` on preallocated arrays of that total size (same dtype). "
          "**quatbatch kernel**: diagnostic, the compiled kernel alone with its output "
          "preallocated (no validation, no allocation).",
          "- µs/call at N = 1 is one batch of one (shape (1, …)); ns/el is time per "
          "quaternion (row). `qb/this` is quatbatch's time over that implementation's: "
          "below 1 quatbatch is faster.",
          "- numpy-quaternion and quaternionic compute in float64 only; for float32 input "
          "their conversion is timed too. Both wrap float64 arrays as views.", ""]
    if res.skipped:
        L += ["**Skipped** (quatbatch's function not available yet):", ""]
        L += [f"- `{k}`: {v}" for k, v in res.skipped.items()] + [""]
    tg = targets(res)
    L += ["## Targets", "",
          "Ratios from the same run; float64 unless said. Speed-ups are the peer's time over "
          "quatbatch's; the fastest peer is the fastest of scipy (both ways), numpy-quaternion, "
          "quaternionic and the NumPy formulas that has the operation at that N. Diagnoses "
          "come from the diagnostic rows (kernel alone, kernel into a fresh output, serial "
          "twin) and are a starting point, not a verdict.", "",
          "| target | measured | required | met | diagnosis |", "|---|---|---|---|---|"]
    for x in tg:
        met = "–" if x.ok is None else ("met" if x.ok else "**missed**")
        L.append(f"| {x.what} | {_g(x.measured)} | {x.need} | {met} | {x.diagnosis} |")
    n_ok = sum(1 for x in tg if x.ok)
    n_miss = sum(1 for x in tg if x.ok is False)
    L += ["", f"{n_ok} met, {n_miss} missed.", ""]
    if res.vector:
        L += ["## Vectorization of the trigonometric kernels", "",
              "Per kernel dispatched by the operation's quatbatch call (N = 1e5): packed "
              "floating-point instructions on ymm/zmm registers in the serial twin's "
              "`inspect_asm()`, the libm functions it calls (sin/cos of the kernels with a rare "
              "out-of-range pass are there only), vectorized: at least "
              f"{trig.VECTORIZED_MIN} packed instructions and no libm call in the hot loop; and "
              "the serial twin's time per row, one thread.", "",
              "| operation | kernel | dtype | packed instructions | libm called | vectorized "
              "| serial ns/row | why not |", "|---|---|---|---|---|---|---|---|"]
        L += [f"| {v['op']} | {v['kernel']} | {v['dtype']} | {v['packed']} | "
              f"{', '.join(v['libm']) or '–'} | "
              f"{'yes' if v['vectorized'] else '**no**'} | {v['ns_per_row']:.1f} | {v['why']} |"
              for v in res.vector]
        L += [""]
    if res.tracks:
        tr = res.tracks
        L += ["## Track sampling (linear) against scipy `Slerp`", "",
              f"1e4 keys, 1e6 random query times, float64: quatbatch {_fmt_t(tr['quatbatch'])}, "
              f"scipy {_fmt_t(tr['scipy'])} (Slerp built outside the timing): "
              f"{tr['scipy'] / tr['quatbatch']:.1f}×; results agree to "
              f"{tr['max |1 - |dot||']:.1e} in 1 - |dot|.", ""]
    if res.startup:
        L += startup_section(res.startup)
    if res.memory:
        L += ["## Peak extra memory (tracemalloc, N = 1e7, float64)", "",
              "| operation | input MB | output MB | peak traced MB | extra MB | "
              "NRT allocations |", "|---|---|---|---|---|---|"]
        for x in res.memory:
            if "error" in x:
                L.append(f"| {x['op']} | error: {x['error'][:100]} | | | | |")
                continue
            L.append(f"| {x['op']} | {x['input_bytes'] / 1e6:.0f} | {x['output_bytes'] / 1e6:.0f}"
                     f" | {x['peak_traced_bytes'] / 1e6:.1f} | {x['extra_bytes'] / 1e6:.3f} | "
                     f"{x['nrt_allocations']} |")
        L += ["", "Extra = peak traced bytes during the call minus the output's bytes "
              "(tracemalloc traces NumPy's allocations; Numba's own allocator is counted "
              "separately as NRT allocations).", ""]
    if res.threshold:
        from .threshold import format_table

        L += ["## Serial vs threads crossover (`benchmarks/threshold.py`)", "",
              format_table(res.threshold), ""]
    L += ["## Operations", ""]
    for name in peers.operations():
        if res.config.ops is not None and name not in res.config.ops:
            continue
        L += [f"### {name}", ""]
        if name in res.skipped:
            L += [f"Skipped: {res.skipped[name]}", ""]
            continue
        for dtype in res.config.sizes:
            table = op_table(res, name, dtype)
            if table:
                L += [f"*{dtype}*", "", *table, ""]
        for note in res.notes.get(name, []):
            L.append(f"- {note}")
        if res.notes.get(name):
            L.append("")
    if Path(REPO / "benchmarks" / "bench.png").exists():
        L += ["## Plot", "", "![time per element vs N](benchmarks/bench.png)", ""]
    return "\n".join(L)


def startup_section(st: dict[str, Any]) -> list[str]:
    im = st["imports"]
    L = ["## Start-up (fresh processes)", "",
         f"- `import quatbatch`: {im['quatbatch_import_s'] * 1e3:.0f} ms over a bare "
         f"interpreter start ({im['bare_s'] * 1e3:.0f} ms); `import numba` alone: "
         f"{im['numba_import_s'] * 1e3:.0f} ms; ratio **{im['ratio']:.2f}** "
         f"(`import numpy` alone: {(im['numpy_s'] - im['bare_s']) * 1e3:.0f} ms). Best of "
         f"{im.get('repeats', '?')} wall times each, interleaved, with bytecode caching on "
         "(the environment's PYTHONDONTWRITEBYTECODE is removed in the children, so quatbatch "
         "has its .pyc files as in any pip install).", "",
         "| first call (import included) | warm cache: total s | import s | call s | "
         "cache hits/misses | cold cache: total s | call s |", "|---|---|---|---|---|---|---|"]
    for name, r in st["first_calls"].items():
        w, c = r["warm"], r["cold"]
        cold = f"{c['total_s']:.3f} | {c['call_s']:.3f}" if c else "(`--full`) | "
        L.append(f"| {name} | {w['total_s']:.3f} | {w['import_s']:.3f} | {w['call_s']:.3f} | "
                 f"{w['cache_hits']}/{w['cache_misses']} | {cold} |")
    nf = st.get("numba_floor")
    if nf:
        L += ["", f"Numba's own share, measured the same way for a one-line `@njit(cache=True)` "
              f"loop with a warm cache: import numpy + numba {nf['import_s']:.3f} s, first call "
              f"{nf['call_s']:.3f} s, total **{nf['total_s']:.3f} s** (cache hits/misses "
              f"{nf['cache_hits']}/{nf['cache_misses']})."]
    ro = st["read_only"]
    a, b = ro["first_run"], ro["second_run"]
    L += ["", "Read-only install (package copied and byte-compiled into a temporary directory, "
          "made read-only" + (", child run as root without CAP_DAC_OVERRIDE" if
                              ro["as_root_without_dac_override"] else "") + "; "
          "XDG_CACHE_HOME pointed at a temporary directory):", "",
          f"- first run: import + first multiply {a['total_s']:.3f} s "
          f"(call {a['call_s']:.3f} s, cache hits/misses {a['cache_hits']}/{a['cache_misses']})",
          f"- **second run: {b['total_s']:.3f} s** (call {b['call_s']:.3f} s, cache "
          f"hits/misses {b['cache_hits']}/{b['cache_misses']}): "
          + ("loaded from the fallback cache, no recompilation"
             if b["cache_misses"] == 0 and b["cache_hits"] > 0 else "**recompiled**"),
          f"- cache location used: `{', '.join(b['cache_paths']) or '?'}`; files written into "
          f"the package: {len(ro['files_written_into_package'])}", ""]
    if "compile_all" in st:
        ca = st["compile_all"]
        L += [f"One-time compile of every benchmarked kernel (cold cache, float64 and float32, "
              f"small and large batches): **{ca['total_s']:.1f} s** in total, "
              f"{ca['signatures']} signatures.", "",
              "| operation | " + " | ".join(next(iter(ca["per_op"].values())).keys()) + " |",
              "|---|" + "---|" * len(next(iter(ca["per_op"].values())))]
        for op, row in ca["per_op"].items():
            L.append(f"| {op} | " + " | ".join(f"{v:.2f}" for v in row.values()) + " |")
        if ca["not_exercised"]:
            L += ["", "Compiled functions not exercised by the core operations (other modules): "
                  + ", ".join(f"`{x}`" for x in ca["not_exercised"])]
        L.append("")
    return L


# --------------------------------------------------------------------------- plot


def plot(res: Results, path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    names = [k for k in peers.operations() if any(c[0] == k for c in res.cases)]
    if not names:
        return False
    cols = 5
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False)
    styles = {peers.QB: dict(color="C3", lw=2.2, marker="o"),
              peers.QB_OUT: dict(color="C3", lw=1.2, ls="-.", marker="."),
              harness.KERNEL: dict(color="C3", lw=1, ls=":"),
              harness.KERNEL_SERIAL: dict(color="C1", lw=1, ls=":"),
              harness.KERNEL_FRESH: dict(color="C4", lw=1, ls=":"),
              harness.FLOOR: dict(color="k", lw=1.5, ls="--")}
    for ax, name in zip(axes.flat, names, strict=False):
        for j, impl in enumerate(IMPL_ORDER):
            if impl in (harness.KERNEL_FRESH, harness.KERNEL_SERIAL):
                continue
            pts = [(n, c["times"][impl] / n) for (op, dt, n), c in res.cases.items()
                   if op == name and dt == "float64" and impl in c["times"]]
            if len(pts) < 2:
                continue
            pts.sort()
            style = styles.get(impl, dict(color=f"C{j}", lw=1.2, marker="."))
            ax.loglog([p[0] for p in pts], [p[1] * 1e9 for p in pts], label=impl, **style)
        ax.set_title(name, fontsize=10)
        ax.minorticks_off()  # minor log ticks make saving several times slower
        ax.grid(True, which="major", alpha=0.3)
        ax.set_xlabel("N", fontsize=8)
        ax.set_ylabel("ns per element", fontsize=8)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    handles: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    top = 1 - 0.5 / (3.2 * rows)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.05, top=top - 0.03, wspace=0.3,
                        hspace=0.45)
    fig.legend(list(handles.values()), list(handles.keys()), loc="upper center",
               ncol=len(handles), fontsize=10, frameon=False)
    fig.suptitle("time per element vs N, float64 (floor dashed)", y=0.005, va="bottom",
                 fontsize=9)
    fig.savefig(path, dpi=72)
    plt.close(fig)
    return True


def to_json(res: Results) -> dict[str, Any]:
    return {"config": res.config.name, "machine": res.machine, "seconds": res.seconds,
            "skipped": res.skipped, "startup": res.startup, "memory": res.memory,
            "threshold": res.threshold, "vector": res.vector, "tracks": res.tracks,
            "cases": [{"op": k[0], "dtype": k[1], "n": k[2], **v} for k, v in res.cases.items()],
            "targets": [t.__dict__ for t in targets(res)]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="every size, dtype and implementation")
    ap.add_argument("--ops", nargs="*", help="only these operations (for development)")
    ap.add_argument("--no-startup", action="store_true", help="skip the start-up figures")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory check")
    ap.add_argument("--output", default=str(REPO / "BENCHMARKS.md"))
    ap.add_argument("--plot", default=str(REPO / "benchmarks" / "bench.png"))
    ap.add_argument("--json", help="also write the raw results here")
    args = ap.parse_args(argv)
    config = FULL if args.full else QUICK
    if args.ops:
        unknown = set(args.ops) - set(peers.operations())
        if unknown:
            ap.error(f"unknown operations: {sorted(unknown)}")
        config = Config(**{**config.__dict__, "ops": tuple(args.ops)})

    def progress(s: str) -> None:
        print(s, file=sys.stderr, flush=True)

    res = run(config, progress, startup=not args.no_startup, memory=not args.no_memory)
    if plot(res, Path(args.plot)):
        progress(f"wrote {args.plot}")
    out = Path(args.output)
    # the small-call section is written by benchmarks.small_calls --write: kept as it is
    kept = out.read_text(encoding="utf-8").partition(SECTION) if out.exists() else ("", "", "")
    out.write_text(markdown(res) + "\n" + ("\n" + SECTION + kept[2] if kept[1] else ""),
                   encoding="utf-8")  # fmt: skip
    progress(f"wrote {args.output} ({res.seconds:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(to_json(res), indent=1, default=str))
    for x in targets(res):
        if x.ok is False:
            progress(f"missed: {x.what}: {_g(x.measured)} (need {x.need}) {x.diagnosis}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
