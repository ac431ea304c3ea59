"""Run the benchmarks side by side; the report and the plot (``BENCHMARKS.md``, ``bench.png``).

``python -m benchmarks.report`` runs the quick subset (under two minutes on a
quiet 2-core machine): every operation in float64 at N = 1, 1e3, 1e5, 1e6 with
every implementation, float32 at N = 1 and 1e6 for quatbatch and the floor
only, the start-up figures without the every-kernel compile, and the memory
check. ``--full`` runs everything: both dtypes at every N with every
implementation, more repeats, the every-kernel compile and the threshold scan.
What is run and how it is timed: :mod:`benchmarks.suite`. The results go to
``benchmarks/results/report.json`` and the report is rendered from them
(:mod:`benchmarks.render`; :func:`markdown` and :func:`plot` are its parts).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from . import cases, harness, memory, peers, startup, trig
from .suite import FULL, QUICK, Config, Results, fmt_time, run
from .targets import targets

REPO = harness.REPO
IMPL_ORDER = (peers.QB, peers.QB_OUT, cases.KERNEL, cases.KERNEL_FRESH,
              cases.KERNEL_SERIAL, *peers.PEERS, cases.FLOOR)


# --------------------------------------------------------------------------- formatting


def _g(x: float | None, unit: str = "") -> str:
    if x is None:
        return "–"
    if x >= 100:
        return f"{x:,.0f}{unit}"
    if x >= 10:
        return f"{x:.1f}{unit}"
    return f"{x:.2f}{unit}"


def _load(avg: Any) -> str:
    return str(tuple(avg)) if avg is not None else "None"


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
        cells = [f"**{impl}**" if impl == peers.QB else ("*floor*" if impl == cases.FLOOR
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
        if impl in (cases.FLOOR, cases.KERNEL, cases.KERNEL_FRESH, cases.KERNEL_SERIAL):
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
          f"Measured by `python -m benchmarks.report{flag}` ({res.config.name} run, "
          f"{res.seconds:.0f} s) on {m['date']}; every section rendered from "
          "`benchmarks/results/` by `python -m benchmarks.render`, which the test suite "
          "holds this file to.", "",
          "## Machine and method", "",
          f"- CPU: {m['cpu']}, {m['cores']} cores; Numba threads: {m['numba_threads']}; "
          f"PARALLEL_THRESHOLD = {m['parallel_threshold']}",
          f"- {m['platform']}; " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()),
          f"- Load average at start {_load(m['loadavg_start'])}, "
          f"at end {_load(m.get('loadavg_end'))}. "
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
              f"1e4 keys, 1e6 random query times, float64: quatbatch {fmt_time(tr['quatbatch'])}, "
              f"scipy {fmt_time(tr['scipy'])} (Slerp built outside the timing): "
              f"{tr['scipy'] / tr['quatbatch']:.1f}×; results agree to "
              f"{tr['max |1 - |dot||']:.1e} in 1 - |dot|.", ""]
    if res.startup:
        L += startup.section(res.startup)
    if res.memory:
        L += memory.section(res.memory)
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
    L += ["## Plot", "", "![time per element vs N](benchmarks/bench.png)", ""]
    return "\n".join(L)


# --------------------------------------------------------------------------- plot


def plot(res: Results, path: Path, metadata: dict[str, str] | None = None) -> bool:
    """Time per element against N for every operation (float64); False without matplotlib."""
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
              cases.KERNEL: dict(color="C3", lw=1, ls=":"),
              cases.KERNEL_SERIAL: dict(color="C1", lw=1, ls=":"),
              cases.KERNEL_FRESH: dict(color="C4", lw=1, ls=":"),
              cases.FLOOR: dict(color="k", lw=1.5, ls="--")}
    for ax, name in zip(axes.flat, names, strict=False):
        for j, impl in enumerate(IMPL_ORDER):
            if impl in (cases.KERNEL_FRESH, cases.KERNEL_SERIAL):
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
    fig.savefig(path, dpi=72, metadata=metadata)
    plt.close(fig)
    return True


def to_json(res: Results) -> dict[str, Any]:
    """A run's results as JSON data (``benchmarks/results/report.json``); see :func:`from_json`."""
    return {"config": res.config.name, "ops": res.config.ops, "machine": res.machine,
            "seconds": res.seconds, "skipped": res.skipped, "notes": res.notes,
            "startup": res.startup, "memory": res.memory, "threshold": res.threshold,
            "vector": res.vector, "tracks": res.tracks,
            "cases": [{"op": k[0], "dtype": k[1], "n": k[2], **v} for k, v in res.cases.items()],
            "targets": [t.__dict__ for t in targets(res)]}


def from_json(raw: dict[str, Any]) -> Results:
    """The :class:`Results` that :func:`to_json` wrote (what the report is rendered from)."""
    config = FULL if raw["config"] == "full" else QUICK
    if raw.get("ops"):
        config = Config(**{**config.__dict__, "ops": tuple(raw["ops"])})
    fields = ("skipped", "notes", "startup", "memory", "threshold", "vector", "tracks")
    return Results(
        config, machine=raw["machine"], seconds=raw["seconds"],
        cases={(c["op"], c["dtype"], c["n"]): {k: v for k, v in c.items()
                                               if k not in ("op", "dtype", "n")}
               for c in raw["cases"]},
        **{k: raw.get(k) or ({} if k in ("skipped", "notes") else None) for k in fields},
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="every size, dtype and implementation")
    ap.add_argument("--ops", nargs="*", help="only these operations (for development)")
    ap.add_argument("--no-startup", action="store_true", help="skip the start-up figures")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory check")
    ap.add_argument("--json", type=Path, help="write the results here instead (the report "
                    "and benchmarks/results/ untouched: for before/after pairs)")  # fmt: skip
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
    if args.json:
        args.json.write_text(json.dumps(to_json(res), indent=1, default=str))
    else:
        harness.save_results("report", to_json(res))
    progress(f"{res.seconds:.0f} s")
    for x in targets(res):
        if x.ok is False:
            progress(f"missed: {x.what}: {_g(x.measured)} (need {x.need}) {x.diagnosis}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
