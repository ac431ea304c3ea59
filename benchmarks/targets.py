"""The issue targets, each measured from a report run: :func:`targets` gives the table's rows.

A target reads the run's timings through ``Results.t`` (:mod:`benchmarks.suite`);
:mod:`benchmarks.report` writes the table.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import harness, peers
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
    fl = res.t(op, harness.FLOOR, n, dtype)
    parts = {k: res.t(op, k, n, dtype) for k in (peers.QB, harness.KERNEL, harness.KERNEL_FRESH,
                                                harness.KERNEL_SERIAL)}
    if not fl or not parts[harness.KERNEL]:
        return ""
    x = {k: v / fl for k, v in parts.items() if v}
    text = [f"kernel {x[harness.KERNEL]:.2f}× floor"]
    if harness.KERNEL_SERIAL in x:
        text.append(f"serial twin {x[harness.KERNEL_SERIAL]:.2f}×")
    if harness.KERNEL_FRESH in x:
        text.append(f"kernel into a fresh np.empty {x[harness.KERNEL_FRESH]:.2f}×")
    why = []
    if x.get(harness.KERNEL_SERIAL, 9e9) < x[harness.KERNEL]:
        why.append("the threaded twin is slower than the serial one (thread wake-up on a busy "
                   "2-core machine)")
    if min(x[harness.KERNEL], x.get(harness.KERNEL_SERIAL, 9e9)) > 1.0:
        why.append("the kernel itself streams slower than np.add")
    fresh = x.get(harness.KERNEL_FRESH)
    if fresh and fresh - x[harness.KERNEL] > 0.15:
        why.append("allocating the output (fresh pages: first-touch faults, zeroing)")
    if fresh and x[peers.QB] - fresh > 0.15:
        why.append("the rest is outside the kernel call (wrapper copies, or run-to-run noise)")
    return "; ".join(text) + (": " + ", ".join(why) if why else "")


def targets(res: Results) -> list[Target]:
    """Every target of the issue, measured (only for the operations that were run)."""
    out: list[Target] = []
    t = res.t
    ran = {k[0] for k in res.cases} | set(res.skipped)
    memory_bound = [op for op in peers.MEMORY_BOUND if op in ran]
    compute_bound = [op for op in peers.COMPUTE_BOUND if op in ran]
    small = [op for op in ("multiply", "rotate", "to_matrix", "slerp",
                           *(f"from_euler[{s}]" for s in peers.EULER_SEQS)) if op in ran]
    for op in memory_bound:
        if op in res.skipped:
            out.append(Target(f"{op}: quatbatch/floor, N=1e6", None, "≤ 1.0", None, "skipped"))
            continue
        r = _ratio(t(op, peers.QB), t(op, harness.FLOOR))
        diag = _memory_diagnosis(res, op) if r is not None and r > 1.0 else ""
        out.append(Target(f"{op}: quatbatch/floor, N=1e6", r, "≤ 1.0",
                          None if r is None else r <= 1.0, diag))
        r_out = _ratio(t(op, peers.QB_OUT), t(op, harness.FLOOR))
        if r_out is not None:
            out.append(Target(f"{op}: quatbatch with out=/floor, N=1e6", r_out, "≤ 1.0",
                              r_out <= 1.0))
        if t(op, peers.NQ) is not None:
            s = _ratio(t(op, peers.NQ), t(op, peers.QB))
            out.append(Target(f"{op}: speed-up over numpy-quaternion, N=1e6", s, "≥ 1.3×",
                              None if s is None else s >= 1.3))
            s = _ratio(t(op, peers.NQ), t(op, peers.QB_OUT))
            if s is not None:
                out.append(Target(f"{op}: speed-up (out=) over numpy-quaternion, N=1e6", s,
                                  "≥ 1.3×", s >= 1.3))
    for op in compute_bound:
        if op in res.skipped:
            out.append(Target(f"{op}: speed-up over scipy", None, "≥ 20×", None, "skipped"))
            continue
        n_s = next((n for n in (BIG, 100_000) if t(op, peers.SCIPY, n)), BIG)
        s = _ratio(t(op, peers.SCIPY, n_s), t(op, peers.QB, n_s))
        where = "N=1e6" if n_s == BIG else "N=1e5 (quick run; `--full` for 1e6)"
        out.append(Target(f"{op}: speed-up over scipy end to end, {where}", s, "≥ 20×",
                          None if s is None else s >= 20,
                          "" if s is not None else "scipy has no such operation"))
        best = None
        for p in peers.PEERS:
            tp = t(op, p)
            if tp and (best is None or tp < best[1]):
                best = (p, tp)
        if best:
            s = _ratio(best[1], t(op, peers.QB))
            out.append(Target(f"{op}: speed-up over fastest peer ({best[0]}), N=1e6", s, "≥ 3×",
                              None if s is None else s >= 3))
    f32 = memory_bound + [op for op in F32_COMPUTE if op in ran]
    for op in f32:
        s = _ratio(t(op, peers.QB), t(op, peers.QB, dtype="float32"))
        out.append(Target(f"{op}: float32 speed-up over float64, N=1e6", s, "≥ 1.5×",
                          None if s is None else s >= 1.5))
        s = _ratio(t(op, peers.QB_OUT), t(op, peers.QB_OUT, dtype="float32"))
        if s is not None:
            out.append(Target(f"{op}: float32 speed-up over float64 (out=), N=1e6", s,
                              "≥ 1.5×", s >= 1.5))
    for op in small:
        q1 = t(op, peers.QB, 1)
        k1 = t(op, harness.KERNEL, 1)
        diag = ""
        if q1 and k1 and q1 > 3e-6:
            diag = (f"kernel call alone {k1 * 1e6:.2f} µs (Numba dispatch); the wrapper "
                    f"(validation, allocation, reshape) adds {(q1 - k1) * 1e6:.2f} µs")
        out.append(Target(f"{op}: µs per call at N=1", None if q1 is None else q1 * 1e6,
                          "≤ 3 µs", None if q1 is None else q1 <= 3e-6, diag))
        if t(op, peers.NQ, 1):
            s = _ratio(t(op, peers.NQ, 1), q1)
            out.append(Target(f"{op}: N=1 speed-up over numpy-quaternion", s, "≥ 3×",
                              None if s is None else s >= 3))
        s = _ratio(t(op, peers.SCIPY, 1), q1)
        out.append(Target(f"{op}: N=1 speed-up over scipy end to end", s, "≥ 10×",
                          None if s is None else s >= 10))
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
