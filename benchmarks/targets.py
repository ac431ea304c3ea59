"""The issue targets, each measured from a report run: :func:`targets` gives the table's rows.

A target reads the run's timings through ``Results.t`` (:mod:`benchmarks.suite`);
:mod:`benchmarks.report` formats the table (rendered by :mod:`benchmarks.render`).
"""

from __future__ import annotations

from dataclasses import dataclass

from . import cases, peers
from .suite import BIG, F32_COMPUTE, Results


@dataclass
class Target:
    what: str
    measured: float | None
    need: str
    ok: bool | None
    diagnosis: str = ""


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a and b else None


def _memory_diagnosis(res: Results, op: str, n: int = BIG, dtype: str = "float64") -> str:
    """Which part of a memory-bound call is over the floor, from the diagnostic rows."""
    fl = res.t(op, cases.FLOOR, n, dtype)
    parts = {k: res.t(op, k, n, dtype) for k in (peers.QB, cases.KERNEL, cases.KERNEL_FRESH,
                                                cases.KERNEL_SERIAL)}
    if not fl or not parts[cases.KERNEL]:
        return ""
    x = {k: v / fl for k, v in parts.items() if v}
    text = [f"kernel {x[cases.KERNEL]:.2f}× floor"]
    if cases.KERNEL_SERIAL in x:
        text.append(f"serial twin {x[cases.KERNEL_SERIAL]:.2f}×")
    if cases.KERNEL_FRESH in x:
        text.append(f"kernel into a fresh np.empty {x[cases.KERNEL_FRESH]:.2f}×")
    why = []
    if x.get(cases.KERNEL_SERIAL, 9e9) < x[cases.KERNEL]:
        why.append("the threaded twin is slower than the serial one (thread wake-up on a busy "
                   "2-core machine)")
    if min(x[cases.KERNEL], x.get(cases.KERNEL_SERIAL, 9e9)) > 1.0:
        why.append("the kernel itself streams slower than np.add")
    fresh = x.get(cases.KERNEL_FRESH)
    if fresh and fresh - x[cases.KERNEL] > 0.15:
        why.append("allocating the output (fresh pages: first-touch faults, zeroing)")
    if fresh and x[peers.QB] - fresh > 0.15:
        why.append("the rest is outside the kernel call (wrapper copies, or run-to-run noise)")
    return "; ".join(text) + (": " + ", ".join(why) if why else "")


@dataclass(frozen=True)
class Ratio:
    """One throughput target read from a run: ``top``'s time over ``bottom``'s for one operation.

    ``bottom`` None: ``top``'s own time, times ``scale`` (µs per call). The row is
    met when the value is at most ``limit`` (at least, with ``above``). ``optional``
    rows are left out where either time is missing; ``needs``: only where that
    implementation was timed at this N.
    """

    what: str
    top: str
    bottom: str | None
    need: str
    limit: float
    above: bool = False
    n: int = BIG
    top_dtype: str = "float64"
    bottom_dtype: str = "float64"
    optional: bool = False
    needs: str | None = None
    scale: float = 1.0

    def row(self, res: Results, op: str) -> Target | None:
        t = res.t
        if self.needs is not None and t(op, self.needs, self.n) is None:
            return None
        top = t(op, self.top, self.n, self.top_dtype)
        if self.bottom is None:
            value = None if top is None else top * self.scale
        else:
            value = _ratio(top, t(op, self.bottom, self.n, self.bottom_dtype))
        if value is None and self.optional:
            return None
        ok = None if value is None else value >= self.limit if self.above else value <= self.limit
        return Target(f"{op}: {self.what}", value, self.need, ok)


_MEMORY = (
    Ratio("quatbatch/floor, N=1e6", peers.QB, cases.FLOOR, "≤ 1.0", 1.0),
    Ratio("quatbatch with out=/floor, N=1e6", peers.QB_OUT, cases.FLOOR, "≤ 1.0", 1.0,
          optional=True),
    Ratio("speed-up over numpy-quaternion, N=1e6", peers.NQ, peers.QB, "≥ 1.3×", 1.3, True,
          needs=peers.NQ),
    Ratio("speed-up (out=) over numpy-quaternion, N=1e6", peers.NQ, peers.QB_OUT, "≥ 1.3×", 1.3,
          True, optional=True, needs=peers.NQ),
)  # fmt: skip
_FLOAT32 = (
    Ratio("float32 speed-up over float64, N=1e6", peers.QB, peers.QB, "≥ 1.5×", 1.5, True,
          bottom_dtype="float32"),
    Ratio("float32 speed-up over float64 (out=), N=1e6", peers.QB_OUT, peers.QB_OUT, "≥ 1.5×",
          1.5, True, bottom_dtype="float32", optional=True),
)  # fmt: skip
_SMALL = (
    Ratio("µs per call at N=1", peers.QB, None, "≤ 3 µs", 3.0, n=1, scale=1e6),
    Ratio("N=1 speed-up over numpy-quaternion", peers.NQ, peers.QB, "≥ 3×", 3.0, True, n=1,
          needs=peers.NQ),
    Ratio("N=1 speed-up over scipy end to end", peers.SCIPY, peers.QB, "≥ 10×", 10.0, True, n=1),
)  # fmt: skip
#: The operations of the small-call targets.
SMALL_OPS = ("multiply", "rotate", "to_matrix", "slerp",
             *(f"from_euler[{s}]" for s in peers.EULER_SEQS))  # fmt: skip


def _memory_rows(res: Results, op: str) -> list[Target | None]:
    rows = [r.row(res, op) for r in _MEMORY]
    first = rows[0]
    if first is not None and first.measured is not None and first.measured > 1.0:
        first.diagnosis = _memory_diagnosis(res, op)
    return rows


def _compute_rows(res: Results, op: str) -> list[Target | None]:
    """Against scipy (at 1e6, else the quick run's 1e5) and against the fastest peer at 1e6."""
    t = res.t
    n_s = next((n for n in (BIG, 100_000) if t(op, peers.SCIPY, n)), BIG)
    where = "N=1e6" if n_s == BIG else "N=1e5 (quick run; `--full` for 1e6)"
    scipy = Ratio(f"speed-up over scipy end to end, {where}", peers.SCIPY, peers.QB, "≥ 20×",
                  20.0, True, n=n_s).row(res, op)  # fmt: skip
    if scipy is not None and scipy.measured is None:
        scipy.diagnosis = "scipy has no such operation"
    timed = [(t(op, p), p) for p in peers.PEERS if t(op, p)]
    if not timed:
        return [scipy]
    fastest = next(p for tp, p in timed if tp == min(timed)[0])  # the first of equal times
    return [scipy, Ratio(f"speed-up over fastest peer ({fastest}), N=1e6", fastest, peers.QB,
                         "≥ 3×", 3.0, True).row(res, op)]  # fmt: skip


def _small_rows(res: Results, op: str) -> list[Target | None]:
    rows = [r.row(res, op) for r in _SMALL]
    q1, k1 = res.t(op, peers.QB, 1), res.t(op, cases.KERNEL, 1)
    if q1 and k1 and q1 > 3e-6:
        rows[0].diagnosis = (f"kernel call alone {k1 * 1e6:.2f} µs (Numba dispatch); the wrapper "
                             f"(validation, allocation, reshape) adds {(q1 - k1) * 1e6:.2f} µs")
    return rows


#: The throughput targets, group by group in the table's order: (the operations, their rows,
#: the row a skipped operation gets instead (what, need), or None: its rows, unmeasured).
GROUPS = (
    (peers.MEMORY_BOUND, _memory_rows, ("quatbatch/floor, N=1e6", "≤ 1.0")),
    (peers.COMPUTE_BOUND, _compute_rows, ("speed-up over scipy", "≥ 20×")),
    (peers.MEMORY_BOUND + F32_COMPUTE, lambda res, op: [r.row(res, op) for r in _FLOAT32], None),
    (SMALL_OPS, _small_rows, None),
)


def targets(res: Results) -> list[Target]:
    """Every target of the issue, measured (only for the operations that were run)."""
    out: list[Target] = []
    ran = {k[0] for k in res.cases} | set(res.skipped)
    for ops, rows, skipped in GROUPS:
        for op in (op for op in ops if op in ran):
            if skipped and op in res.skipped:
                out.append(Target(f"{op}: {skipped[0]}", None, skipped[1], None, "skipped"))
            else:
                out += [row for row in rows(res, op) if row is not None]
    if res.tracks:
        s = _ratio(res.tracks["scipy"], res.tracks["quatbatch"])
        out.append(Target("sample (linear), 1e6 random times, 1e4 keys: speed-up over scipy "
                          "Slerp", s, "≥ 30×", None if s is None else s >= 30))
    for v in res.vector or []:
        if v["op"] in ("nlerp",):
            continue
        out.append(Target(f"{v['op']} ({v['kernel']}, {v['dtype']}): hot loop vectorized",
                          v["packed"], "packed ymm", v["vectorized"],
                          f"serial {v['ns_per_row']:.1f} ns/row" + (f"; {v['why']}" if v["why"]
                                                                   else "")))
    st = res.startup
    if st:
        r = st["imports"]["ratio"]
        out.append(Target("import quatbatch / import numba (fresh processes)", r, "≤ 1.2×",
                          r <= 1.2))
        worst = max(st["first_calls"].items(), key=lambda kv: kv[1]["warm"]["total_s"])
        w = worst[1]["warm"]["total_s"]
        nf = st.get("numba_floor")
        diag = ""
        if nf and w > 0.6:
            diag = (f"import {worst[1]['warm']['import_s']:.2f} s + call "
                    f"{worst[1]['warm']['call_s']:.2f} s (cache hit); a trivial cached @njit "
                    f"function costs {nf['total_s']:.2f} s the same way (import numba "
                    f"{nf['import_s']:.2f} s + first call {nf['call_s']:.2f} s)")
        out.append(Target(f"first call, warm cache, import included (worst: {worst[0]}), s", w,
                          "≤ 0.6 s", w <= 0.6, diag))
    if res.memory:
        for m in res.memory:
            if "error" in m:
                out.append(Target(f"{m['op']}: extra bytes at N=1e7", None, "0", None, m["error"]))
                continue
            x = m["extra_bytes"]
            out.append(Target(f"{m['op']}: temporaries beyond the output at N=1e7 (MB)",
                              x / 1e6, "no batch-size temporary",
                              x < 0.01 * m["output_bytes"] and m["nrt_allocations"] < 16))
    return out


# --------------------------------------------------------------------------- markdown
