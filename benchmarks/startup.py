"""Start-up costs, each measured in fresh processes.

* ``import quatbatch`` minus a bare interpreter start, next to ``import numba``
  minus the same (best of several runs, the three kinds interleaved).
* The first call in a fresh process, import included, with a warm cache (the
  package's own ``__pycache__``, populated first) and with a cold one
  (``NUMBA_CACHE_DIR`` pointed at a new temporary directory).
* The one-time compile of every kernel (cold cache; every benchmarked
  operation in float64 and float32, small and large batches).
* Numba's own share of that: ``import numba`` plus the first call of a
  trivial cached ``@njit`` function, cache warm.
* A read-only install: the package copied (byte-compiled) into a temporary
  directory made read-only, then run twice in fresh processes. Numba cannot
  write next to the source, so it must fall back to its user-wide cache
  (``$XDG_CACHE_HOME/numba``, here a temporary directory) and the second run
  must load from there instead of compiling again. When run as root the child
  processes drop ``CAP_DAC_OVERRIDE`` so that the permissions bind.

The small-call section's fresh-process figures are here too
(:func:`paired_first_calls`, :func:`compile_table`, :func:`demo_times`; written
by :mod:`benchmarks.small_calls`): cold and warm first calls, each the median
of several processes and paired with a trivial ``@njit`` process of its round;
per kernel, compile seconds in one new process with an empty cache; ``quatbatch
demo`` cold and warm.

``python -m benchmarks.startup [--compile-all]`` prints the report's figures as JSON.
"""

from __future__ import annotations

import argparse
import compileall
import ctypes
import json
import os
import shutil
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from . import harness

REPO = harness.REPO

#: The operations whose first call is measured, as code run in the child (q, q2, v, t, e given).
FIRST_CALLS = {
    "multiply": "qb.multiply(q, q2)",
    "rotate": "qb.rotate(q, v)",
    "to_matrix": "qb.to_matrix(q)",
    "slerp": "qb.slerp(q, q2, t)",
    "from_euler": "qb.from_euler(e, 'xyz')",
}

_INPUTS = (
    "import numpy as np\n"
    "q = np.array([[0.5, 0.5, 0.5, 0.5]]); q2 = np.array([[0.0, 0.6, 0.0, 0.8]])\n"
    "v = np.array([[1.0, 2.0, 3.0]]); t = np.array([0.3]); e = np.array([[0.1, 0.2, 0.3]])\n"
)

_STATS = """
def _cache_stats():
    import importlib, pkgutil, quatbatch.kernels as kp
    from numba.core.registry import CPUDispatcher
    hits = misses = 0
    paths = set()
    found = {}  # a Twins kernel's serial dispatcher (its parallel twin runs that one)
    for m in pkgutil.iter_modules(kp.__path__):
        mod = importlib.import_module(kp.__name__ + '.' + m.name)
        for obj in vars(mod).values():
            for d in (obj if isinstance(obj, tuple) else (getattr(obj, 'serial', obj),)):
                if isinstance(d, CPUDispatcher) and d.signatures:
                    found[id(d)] = d
    for d in found.values():
        s = d.stats
        hits += sum(s.cache_hits.values()); misses += sum(s.cache_misses.values())
        if s.cache_path:
            paths.add(s.cache_path)
    return {'cache_hits': hits, 'cache_misses': misses, 'cache_paths': sorted(paths)}
"""


def _child_env(extra: dict[str, str] | None = None, drop: tuple[str, ...] = ()) -> dict[str, str]:
    """The environment of a child: the repository importable, bytecode caching on.

    ``PYTHONDONTWRITEBYTECODE`` is removed so that quatbatch's ``.pyc`` files exist
    after the first run, as they do in any pip install; otherwise every
    import would compile the package's source again.
    """
    return harness.child_env(extra, drop=("PYTHONDONTWRITEBYTECODE", *drop))


def _run(code: str, env: dict[str, str], cwd: str | Path = REPO, preexec=None) -> tuple[float, Any]:
    """Run ``code`` in a fresh interpreter; return the wall time and its last stdout line (JSON)."""
    ran = harness.run_python("-c", code, env=env, cwd=cwd, preexec=preexec, timeout=600)
    return ran.seconds, ran.last_json()


def import_times(repeats: int = 5) -> dict[str, float]:
    """Best wall time of fresh processes doing nothing, ``import numba``, ``import quatbatch``."""
    env = _child_env()
    stmts = {"bare": "pass", "numpy": "import numpy", "numba": "import numba",
             "quatbatch": "import quatbatch"}
    best = dict.fromkeys(stmts, float("inf"))
    _run("import quatbatch", env, cwd=tempfile.gettempdir())  # write the .pyc files once
    for _ in range(repeats):
        for key, stmt in stmts.items():  # interleaved so that load drifts hit all alike
            best[key] = min(best[key], _run(stmt, env, cwd=tempfile.gettempdir())[0])
    out = {f"{k}_s": v for k, v in best.items()}
    out["numba_import_s"] = best["numba"] - best["bare"]
    out["quatbatch_import_s"] = best["quatbatch"] - best["bare"]
    out["ratio"] = out["quatbatch_import_s"] / out["numba_import_s"]
    out["repeats"] = repeats
    return out


def _first_call_code(call: str) -> str:
    return (
        "import time, json\n"
        "t0 = time.perf_counter()\n"
        "import quatbatch as qb\n"
        "t1 = time.perf_counter()\n"
        + _INPUTS
        + "t2 = time.perf_counter()\n"
        + f"{call}\n"
        + "t3 = time.perf_counter()\n"
        + _STATS
        + "print(json.dumps(dict(import_s=t1 - t0, call_s=t3 - t2,"
        " total_s=(t1 - t0) + (t3 - t2), **_cache_stats())))\n"
    )


def first_call(name: str, cache_dir: str | None = None, preexec=None,
               env_extra: dict[str, str] | None = None, cwd: str | Path = REPO,
               pythonpath: str | None = None) -> dict[str, Any]:
    """Import plus first call of one operation in a fresh process (times in seconds)."""
    extra = dict(env_extra or {})
    if cache_dir is not None:
        extra["NUMBA_CACHE_DIR"] = cache_dir
    env = _child_env(extra, drop=("NUMBA_CACHE_DIR",) if cache_dir is None else ())
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    wall, res = _run(_first_call_code(FIRST_CALLS[name]), env, cwd=cwd, preexec=preexec)
    res["wall_s"] = wall
    return res


def first_calls(repeats: int = 3, populate: bool = True, cold: tuple[str, ...] | None = None,
                names: tuple[str, ...] | None = None) -> dict[str, dict[str, Any]]:
    """Warm (the package's own cache) and cold first calls of FIRST_CALLS; best of ``repeats`` warm.

    ``populate`` makes one untimed run first, in case the in-tree cache is stale
    (unneeded right after the benchmarks ran the same kernels in this checkout).
    ``cold`` limits the cold-cache runs to these operations (default: all),
    ``names`` the operations (default: all of FIRST_CALLS).
    """
    out: dict[str, dict[str, Any]] = {}
    for name in names or tuple(FIRST_CALLS):
        if populate:
            first_call(name)
        warm = min((first_call(name) for _ in range(repeats)), key=lambda r: r["total_s"])
        out[name] = {"warm": warm, "cold": None}
        if cold is None or name in cold:
            with tempfile.TemporaryDirectory(prefix="qb-cold-") as cold_dir:
                out[name]["cold"] = first_call(name, cache_dir=cold_dir)
    return out


_NUMBA_MOD = """
import numba


@numba.njit(cache=True, nogil=True, error_model="numpy")
def add(a, b, out):
    for i in range(out.shape[0]):
        out[i] = a[i] + b[i]
"""

_NUMBA_CALL = """
import time, json
t0 = time.perf_counter()
import numpy as np
import numba
import _qb_numba_floor as m
t1 = time.perf_counter()
a = np.ones(4)
out = np.empty(4)
t2 = time.perf_counter()
m.add(a, a, out)
t3 = time.perf_counter()
s = m.add.stats
print(json.dumps(dict(import_s=t1 - t0, call_s=t3 - t2, total_s=(t1 - t0) + (t3 - t2),
                      cache_hits=sum(s.cache_hits.values()),
                      cache_misses=sum(s.cache_misses.values()))))
"""


def numba_floor(repeats: int = 2) -> dict[str, Any]:
    """Numba's own share: ``import numba`` plus the first call of a trivial cached function.

    The same measurement as :func:`first_call` for a one-line ``@njit(cache=True)``
    loop (cache warmed by an untimed run): what any Numba package pays.
    """
    with tempfile.TemporaryDirectory(prefix="qb-numba-floor-") as tmp:
        Path(tmp, "_qb_numba_floor.py").write_text(_NUMBA_MOD)
        env = _child_env({"NUMBA_CACHE_DIR": str(Path(tmp, "cache")), "PYTHONPATH": tmp})
        _run(_NUMBA_CALL, env, cwd=tmp)
        runs = [_run(_NUMBA_CALL, env, cwd=tmp)[1] for _ in range(repeats)]
    return min(runs, key=lambda r: r["total_s"])


_COMPILE_ALL = """
import json, time, importlib, pkgutil
import numpy as np
import quatbatch as qb, quatbatch._jit as jit
from benchmarks import peers
from numba.core.registry import CPUDispatcher
res = {}
total0 = time.perf_counter()
for name, op in peers.operations().items():
    row = {}
    for dt in (np.float64, np.float32):
        for twin, threshold in (("serial", 1 << 62), ("parallel", 0)):
            jit.PARALLEL_THRESHOLD = threshold
            x = op.make(4, np.dtype(dt), np.random.default_rng(0))
            call, _ = op.impls[peers.QB](x)
            t0 = time.perf_counter()
            call()
            row[np.dtype(dt).name + " " + twin] = time.perf_counter() - t0
    res[name] = row
total = time.perf_counter() - total0
unused = []; compiled = 0
import quatbatch.kernels as kp
for m in pkgutil.iter_modules(kp.__path__):
    mod = importlib.import_module(kp.__name__ + "." + m.name)
    for attr, obj in vars(mod).items():
        for d in (obj if isinstance(obj, tuple) else (getattr(obj, "serial", obj),)):
            if isinstance(d, CPUDispatcher) and d.__module__ == mod.__name__:
                if d.signatures: compiled += len(d.signatures)
                elif m.name + "." + attr not in unused: unused.append(m.name + "." + attr)
print(json.dumps(dict(per_op=res, total_s=total, signatures=compiled, not_exercised=unused)))
"""


def compile_all() -> dict[str, Any]:
    """Cold compile of every benchmarked operation (both dtypes, both twins) in one process."""
    with tempfile.TemporaryDirectory(prefix="qb-compile-") as cache:
        wall, res = _run(_COMPILE_ALL, _child_env({"NUMBA_CACHE_DIR": cache}))
    res["wall_s"] = wall
    return res


def _drop_dac_override() -> None:
    """preexec_fn: drop CAP_DAC_OVERRIDE/READ_SEARCH so that root obeys file permissions."""
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


def read_only(name: str = "multiply") -> dict[str, Any]:
    """First call of ``name`` twice from a read-only copy of the package."""
    tmp = Path(tempfile.mkdtemp(prefix="qb-readonly-"))
    try:
        site = tmp / "site"
        shutil.copytree(REPO / "quatbatch", site / "quatbatch",
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
        compileall.compile_dir(site / "quatbatch", quiet=1)  # as pip does at install time
        for root, _dirs, files in os.walk(site):
            for f in files:
                os.chmod(Path(root) / f, 0o444)
            os.chmod(root, 0o555)
        cache_home = tmp / "xdg-cache"
        cache_home.mkdir()
        preexec = _drop_dac_override if os.geteuid() == 0 else None
        env = {"XDG_CACHE_HOME": str(cache_home), "HOME": str(tmp)}
        runs = [first_call(name, None, preexec, env, cwd=tmp, pythonpath=str(site))
                for _ in range(2)]
        writable = os.access(site / "quatbatch", os.W_OK) and preexec is None
        leftovers = sorted(str(p.relative_to(site)) for p in site.rglob("*.nbi"))
        return {"first_run": runs[0], "second_run": runs[1], "package_writable": writable,
                "files_written_into_package": leftovers, "as_root_without_dac_override":
                preexec is not None}
    finally:
        for root, _dirs, _files in os.walk(tmp):
            os.chmod(root, 0o755)
        shutil.rmtree(tmp, ignore_errors=True)


def measure(compile_every_kernel: bool = False, repeats: int = 5) -> dict[str, Any]:
    out: dict[str, Any] = {"imports": import_times(repeats), "first_calls": first_calls(3),
                           "numba_floor": numba_floor(),
                           "read_only": read_only()}
    if compile_every_kernel:
        out["compile_all"] = compile_all()
    return out


def section(st: dict[str, Any]) -> list[str]:
    """The report's start-up section, from the figures of a report run (Markdown lines)."""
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


# --------------------------------------------------------------------------- small-call section

_SCRIPTS = Path(tempfile.mkdtemp(prefix="quatbatch-first-calls-"))


def _script(code: str, name: str | None = None) -> Path:
    """``code`` as a file that stays the same between runs: Numba caches only functions that
    live in a file, keyed by its path and modification time."""
    script = _SCRIPTS / (name or f"call_{abs(hash(code)):x}.py")
    if name or not script.exists():
        script.write_text(code)
    return script


def _child(code: str, env: dict[str, str]) -> float:
    """Wall seconds of one fresh interpreter running ``code`` (from a file, :func:`_script`)."""
    return harness.run_python(_script(code), env=env).seconds


FIRST = {
    "multiply": "qb.multiply(q, q)",
    "slerp": "qb.slerp(q[0], q[1], 0.3)",
    "from_euler": "qb.from_euler(np.zeros((2, 3)), 'xyz')",
    "to_euler": "qb.to_euler(q, 'xyz')",
    "sample": "qb.sample([0.0, 1.0], q, [0.5])",
}
TRIVIAL = (
    "import numba\n@numba.njit(cache=True)\ndef f(x):\n    return x + 1\nf(1)\n"
)


def paired_first_calls(runs: int) -> dict[str, Any]:
    """Median seconds of fresh processes: cold and warm first calls of FIRST, and the trivial
    baselines, each ratio paired with the baseline of its own round (the small-call section)."""
    base = harness.child_env(drop=harness.CACHE_VARIABLES)
    prefix = "import numpy as np, quatbatch as qb\nq = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])\n"
    res: dict[str, Any] = {"cold": {}, "warm": {}}
    with tempfile.TemporaryDirectory() as warm_dir:
        warm = {**base, "NUMBA_CACHE_DIR": warm_dir}
        for call in FIRST.values():
            _child(prefix + call, warm)  # fill the warm cache
        _child(TRIVIAL, warm)
        cold_t, trivial_cold, warm_t, trivial_warm = {}, [], {}, []
        # cold and warm processes in separate rounds: a warm start timed right after a
        # cold one (seconds of compiling on both cores) ran slower than after another
        # warm one (to_euler, 4 pairs: median 1.66 against 1.57 s)
        for _ in range(runs):
            for name, call in FIRST.items():
                with tempfile.TemporaryDirectory() as d:
                    cold_t.setdefault(name, []).append(
                        _child(prefix + call, {**base, "NUMBA_CACHE_DIR": d}))
            with tempfile.TemporaryDirectory() as d:
                trivial_cold.append(_child(TRIVIAL, {**base, "NUMBA_CACHE_DIR": d}))
        for _ in range(runs):
            for name, call in FIRST.items():
                warm_t.setdefault(name, []).append(_child(prefix + call, warm))
            trivial_warm.append(_child(TRIVIAL, warm))
    res["trivial_cold_s"] = statistics.median(trivial_cold)
    res["trivial_warm_s"] = statistics.median(trivial_warm)
    res["cold"] = {k: statistics.median(v) for k, v in cold_t.items()}
    res["warm"] = {k: statistics.median(v) for k, v in warm_t.items()}
    # the ratios pair each process with the trivial one of its own round (as a paired
    # benchmark does): the trivial baseline alone moved by a third between runs
    res["cold_ratio"] = {k: statistics.median(c / t for c, t in zip(v, trivial_cold))
                         for k, v in cold_t.items()}  # fmt: skip
    res["warm_ratio"] = {k: statistics.median(w / t for w, t in zip(v, trivial_warm))
                         for k, v in warm_t.items()}  # fmt: skip
    return res


COMPILE_TABLE = """
import json, sys, time
from numba.core import event
recorder = event.RecordingListener()
event.register("numba:compile", recorder)
import numpy as np, quatbatch as qb
q = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
calls = %s
rows = []
for name, call in calls.items():
    start = time.perf_counter()
    exec(call)
    first = time.perf_counter() - start
    rows.append((name, first))
opened = {}
spent = {}
for ts, ev in recorder.buffer:
    d = ev.data["dispatcher"].py_func
    key = d.__module__.replace("quatbatch.kernels.", "") + "." + d.__qualname__
    if ev.is_start:
        opened[key] = ts
    else:
        spent[key] = spent.get(key, 0.0) + ts - opened.pop(key)
print(json.dumps({"first_call_s": dict(rows), "compile_s": spent}))
"""


def compile_table() -> dict[str, Any]:
    """Per public call, its first-call seconds, and per kernel its compile seconds (inclusive of
    the helpers it compiles), in one new process with an empty cache; then the same calls'
    first-call seconds in a new process loading them from the cache."""
    env = harness.child_env(drop=harness.CACHE_VARIABLES)
    script = _script(COMPILE_TABLE % repr(FIRST), "compile_table.py")
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as d:
        for label in ("cold", "warm"):
            out[label] = harness.run_python(script, env={**env, "NUMBA_CACHE_DIR": d}).last_json()
    return out


def demo_times() -> dict[str, float]:
    """Seconds of ``quatbatch demo`` (default size) with an empty cache, then a warm one."""
    code = "import sys\nfrom quatbatch.cli import main\nsys.exit(main(['demo', '--out', "
    code += "sys.argv[1]]))"
    with tempfile.TemporaryDirectory() as d:
        env = harness.child_env({"NUMBA_CACHE_DIR": str(Path(d) / "cache")},
                                drop=["QUATBATCH_DISABLE_CACHE"])
        cold, warm = (harness.run_python("-c", code, Path(d) / "out", env=env).seconds
                      for _ in range(2))  # fmt: skip
    return {"cold_s": cold, "warm_s": warm}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compile-all", action="store_true", help="also time the cold compile of "
                    "every kernel (slow: minutes)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    print(json.dumps(measure(args.compile_all, args.repeats), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
