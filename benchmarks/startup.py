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

``python -m benchmarks.startup [--compile-all]`` prints the figures as JSON.
"""

from __future__ import annotations

import argparse
import compileall
import ctypes
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]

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
    for m in pkgutil.iter_modules(kp.__path__):
        mod = importlib.import_module(kp.__name__ + '.' + m.name)
        for obj in vars(mod).values():
            for d in (obj if isinstance(obj, tuple) else (obj,)):
                if isinstance(d, CPUDispatcher) and d.signatures:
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
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if "PYTHONPATH" in env else "")
    for key in drop:
        env.pop(key, None)
    env.update(extra or {})
    return env


def _run(code: str, env: dict[str, str], cwd: str | Path = REPO, preexec=None,
         timeout: float = 600) -> tuple[float, Any]:
    """Run ``code`` in a fresh interpreter; return the wall time and its last stdout line (JSON)."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True,
                       text=True, timeout=timeout, preexec_fn=preexec)
    wall = time.perf_counter() - t0
    if r.returncode:
        raise RuntimeError(f"child failed ({r.returncode}):\n{r.stderr[-2000:]}")
    lines = r.stdout.strip().splitlines()
    return wall, (json.loads(lines[-1]) if lines else None)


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
        for d in (obj if isinstance(obj, tuple) else (obj,)):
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
