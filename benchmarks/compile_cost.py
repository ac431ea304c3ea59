"""What a fresh process compiles: every kernel, its specializations and its compile seconds.

Each scenario runs in a new process with an empty Numba cache (``NUMBA_CACHE_DIR``
pointed at a new temporary folder) and Numba's compile-event recorder
(``numba.core.event``, kind ``"numba:compile"``) installed before the first
kernel. A compile event nests the compiles of the helpers it calls that are not
inlined, so each dispatcher is charged its *exclusive* seconds (its own minus
those nested in it); the totals add up to the process's compile time.

Scenarios: the README quick start, ``quatbatch convert`` and ``quatbatch
compress`` (ACL's defaults) of ``cmu_01_01.bvh`` from ``../shared/data``, and
``quatbatch demo`` (``--minutes 0.5``; ``--demo`` adds it, it is the slowest).

``python -m benchmarks.compile_cost [--demo] [--top N] [--json FILE]`` prints a
Markdown table per scenario (the top kernels, then the total) and, with
``--json``, every event. ``--before FILE`` (an earlier run's ``--json``, from
another commit) sets its figures beside this run's, kernel by kernel, and
``--write`` saves the pair in ``benchmarks/results/compile_cost.json`` and
renders the report's compile-cost section from it (:func:`section`).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

from . import harness

REPO = harness.REPO
BVH = REPO.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"

QUICK_START = """
import numpy as np
import quatbatch as qb
q = qb.from_euler([[0, 90, 0], [90, 0, 90]], "xyz", degrees=True)
qb.rotate(q, [1.0, 0.0, 0.0])
qb.to_matrix(q)
mid = qb.slerp(q[0], q[1], np.linspace(0, 1, 5))
qb.angle_between(mid[:-1], mid[1:])
qb.to_euler(mid, "xyz", degrees=True)
"""


def _cli(*args: str) -> str:
    return f"from quatbatch.cli import main\nmain({list(args)!r})\n"


def scenarios(out: Path, demo: bool = False) -> dict[str, str]:
    """Scenario name -> the code its child process runs (``out``: a folder for outputs)."""
    cases = {"quick start": QUICK_START}
    if BVH.is_file():
        cases["convert"] = _cli("convert", str(BVH), "-o", str(out / "convert.glb"))
        cases["compress"] = _cli("compress", str(BVH), "-o", str(out / "compress"),
                                 "--precision", "0.01", "--shell", "1.0")  # fmt: skip
    if demo:
        cases["demo"] = _cli("demo", "--no-scipy", "--minutes", "0.5", "--out", str(out / "demo"))
    return cases


#: Run in the child before the scenario: record every compile event, dump them at exit.
_RECORDER = """
import atexit, json, sys, time
from numba.core import event

_events = []

class _Recorder(event.Listener):
    def on_start(self, ev):
        _events.append(("start", time.perf_counter(), _name(ev)))
    def on_end(self, ev):
        _events.append(("end", time.perf_counter(), _name(ev)))

def _name(ev):
    d = ev.data["dispatcher"]
    f = d.py_func
    return f"{f.__module__}.{f.__qualname__}", str(tuple(ev.data["args"]))

event.register("numba:compile", _Recorder())
atexit.register(lambda: print("COMPILE-EVENTS " + json.dumps(_events), file=sys.__stderr__))
"""


def exclusive_seconds(events: list[list[Any]]) -> dict[tuple[str, str], float]:
    """(function, signature) -> seconds spent compiling it, nested compiles excluded."""
    stack: list[list[Any]] = []  # [key, start, seconds of nested compiles]
    own: dict[tuple[str, str], float] = defaultdict(float)
    for kind, t, name in events:
        key = (name[0], name[1])
        if kind == "start":
            stack.append([key, t, 0.0])
            continue
        k, start, nested = stack.pop()
        total = t - start
        own[k] += total - nested
        if stack:
            stack[-1][2] += total
    return dict(own)


def measure(code: str, cache: Path, cwd: Path) -> dict[tuple[str, str], float]:
    """Run ``code`` in a fresh process with the empty cache ``cache``; its compile seconds."""
    env = harness.child_env({"NUMBA_CACHE_DIR": str(cache)}, drop=["QUATBATCH_DISABLE_CACHE"])
    done = harness.run_python("-c", _RECORDER + code, env=env, cwd=cwd, timeout=1800, check=False)
    line = next((s for s in done.stderr.splitlines() if s.startswith("COMPILE-EVENTS ")), None)
    if done.returncode != 0 or line is None:
        raise RuntimeError(f"the scenario failed:\n{done.stderr[-3000:]}")
    return exclusive_seconds(json.loads(line.removeprefix("COMPILE-EVENTS ")))


def per_function(seconds: dict[tuple[str, str], float]) -> list[tuple[str, int, float]]:
    """(function, specializations, seconds), the most expensive first."""
    rows: dict[str, list[float]] = defaultdict(list)
    for (name, _sig), s in seconds.items():
        rows[name].append(s)
    table = [(name, len(s), sum(s)) for name, s in rows.items()]
    return sorted(table, key=lambda r: -r[2])


def markdown(name: str, seconds: dict[tuple[str, str], float], top: int) -> str:
    rows = per_function(seconds)
    total = sum(r[2] for r in rows)
    lines = [f"**{name}**: {len(rows)} functions, {len(seconds)} specializations, "
             f"{total:.1f} s compiling", "",
             "| kernel | specializations | compile s | share |", "|---|---|---|---|"]  # fmt: skip
    for fn, n, s in rows[:top]:
        short = fn.removeprefix("quatbatch.")
        lines.append(f"| `{short}` | {n} | {s:.2f} | {s / total:.0%} |")
    if len(rows) > top:
        rest = sum(r[2] for r in rows[top:])
        lines.append(f"| {len(rows) - top} others | {sum(r[1] for r in rows[top:])} | "
                     f"{rest:.2f} | {rest / total:.0%} |")  # fmt: skip
    return "\n".join(lines)


SECTION = "## Compile cost (a fresh process, empty cache)"

Found = dict[str, dict[tuple[str, str], float]]


def parse(raw: dict[str, list]) -> Found:
    """A ``--json`` file's data: scenario -> {(function, signature): seconds}."""
    return {name: {(f, sig): s for f, sig, s in rows} for name, rows in raw.items()}


def section(raw: dict[str, Any]) -> str:
    """The report's compile-cost section, from ``--write``'s results: every scenario of the
    run beside the same scenario of the earlier one."""
    before, after = parse(raw["before"]), parse(raw["after"])
    parts = [comparison(name, before[name], seconds, raw["top"]) if name in before
             else markdown(name, seconds, raw["top"]) for name, seconds in after.items()]
    return "\n\n".join([SECTION, raw["about"], *parts])


def comparison(name: str, before: dict[tuple[str, str], float],
               after: dict[tuple[str, str], float], top: int) -> str:
    """One scenario before and after, the kernels that cost most in either first."""
    b = {fn: (n, s) for fn, n, s in per_function(before)}
    a = {fn: (n, s) for fn, n, s in per_function(after)}
    names = sorted(set(a) | set(b), key=lambda fn: -max(a.get(fn, (0, 0.0))[1],
                                                         b.get(fn, (0, 0.0))[1]))
    tb, ta = sum(before.values()), sum(after.values())
    lines = [f"**{name}**: {len(b)} → {len(a)} functions, {len(before)} → {len(after)} "
             f"specializations, {tb:.1f} → {ta:.1f} s compiling ({ta / tb:.2f}×)", "",
             "| kernel | specializations before → after | compile s before → after |",
             "|---|---|---|"]  # fmt: skip

    def cell(fn: str) -> tuple[str, str]:
        nb, sb = b.get(fn, (0, 0.0))
        na, sa = a.get(fn, (0, 0.0))
        return f"{nb} → {na}", f"{sb:.2f} → {sa:.2f}"

    for fn in names[:top]:
        n, sec = cell(fn)
        lines.append(f"| `{fn.removeprefix('quatbatch.')}` | {n} | {sec} |")
    rest = names[top:]
    if rest:
        nb = sum(b.get(fn, (0, 0.0))[0] for fn in rest)
        na = sum(a.get(fn, (0, 0.0))[0] for fn in rest)
        sb = sum(b.get(fn, (0, 0.0))[1] for fn in rest)
        sa = sum(a.get(fn, (0, 0.0))[1] for fn in rest)
        lines.append(f"| {len(rest)} others | {nb} → {na} | {sb:.2f} → {sa:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.compile_cost",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--demo", action="store_true", help="also the demo (slow)")
    parser.add_argument("--top", type=int, default=8, help="kernels listed per scenario")
    parser.add_argument("--json", type=Path, help="write every scenario's events here")
    parser.add_argument("--before", type=Path, help="an earlier --json to compare against")
    parser.add_argument("--label", default="before", help="what --before was (a commit)")
    parser.add_argument("--write", action="store_true",
                        help="with --before: the comparison into BENCHMARKS.md")  # fmt: skip
    args = parser.parse_args(argv)
    if args.write and not args.before:
        parser.error("--write needs --before")
    raw_before = json.loads(args.before.read_text()) if args.before else None
    before = parse(raw_before) if raw_before else None
    found: dict[str, Any] = {}
    parts = []
    with tempfile.TemporaryDirectory(prefix="quatbatch-compile-cost-") as tmp:
        for i, (name, code) in enumerate(scenarios(Path(tmp), args.demo).items()):
            seconds = measure(code, Path(tmp) / f"cache{i}", Path(tmp))
            found[name] = [[k[0], k[1], s] for k, s in seconds.items()]
            if before is not None and name in before:
                parts.append(comparison(name, before[name], seconds, args.top))
            else:
                parts.append(markdown(name, seconds, args.top))
            print(parts[-1], end="\n\n", flush=True)
    if args.json:
        args.json.write_text(json.dumps(found, indent=1))
    if args.write:
        command = shlex.join(["python", "-m", "benchmarks.compile_cost", *(argv or sys.argv[1:])])
        about = (f"Exclusive compile seconds per kernel (Numba's compile events), before = "
                 f"{args.label}, after = this tree; each scenario a new process with an empty "
                 f"`NUMBA_CACHE_DIR` and no shipped kernels (an editable tree). `{command}`.")
        harness.save_results("compile_cost", {"about": about, "top": args.top,
                                              "before": raw_before, "after": found})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
