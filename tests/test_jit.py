"""Compilation: nothing at import, lazy per dtype, and the on-disk cache reused by a new process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, sys
import quatbatch as qb
from quatbatch import _jit
import quatbatch.kernels.algebra as ka

def dispatchers():
    import importlib, pkgutil, numba
    import quatbatch.kernels as pkg
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"quatbatch.kernels.{info.name}")
        for name, obj in vars(mod).items():
            if isinstance(obj, _jit.Twins):
                yield f"{info.name}.{name}.serial", obj.serial
                if (isinstance(obj.parallel, numba.core.registry.CPUDispatcher)
                        and obj.parallel is not obj.serial):  # (not RowBlocks, not serial-only)
                    yield f"{info.name}.{name}.parallel", obj.parallel
            elif isinstance(obj, numba.core.registry.CPUDispatcher):
                yield f"{info.name}.{name}", obj

compiled_at_import = [n for n, d in dispatchers() if d.signatures]
qb.multiply([1.0, 0, 0, 0], [0, 1.0, 0, 0])
mode = sys.argv[1]
if mode == "both":
    import numpy as np
    out = np.empty((2, 4))
    ka.multiply.parallel(np.ones((2, 4)), np.ones((2, 4)), out)  # row blocks of the serial twin
print(json.dumps({
    "compiled_at_import": compiled_at_import,
    "serial": sum(ka.multiply.serial.stats.cache_hits.values()),
    "serial_misses": sum(ka.multiply.serial.stats.cache_misses.values()),
    "serial_signatures": len(ka.multiply.serial.signatures),
    "parallel_copies": [n for n, d in dispatchers() if n.endswith(".parallel")],
    "n_dispatchers": len(list(dispatchers())),
}, default=str))
"""


def run_probe(cache_dir: Path, mode: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    env.pop("QUATBATCH_DISABLE_CACHE", None)
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_compiles_nothing_and_a_second_process_reuses_the_cache(tmp_path):
    first = run_probe(tmp_path, "both")
    assert first["n_dispatchers"] > 50  # the probe really looked at the kernels
    assert first["compiled_at_import"] == []
    assert first["serial_misses"], "a cold cache must compile"
    second = run_probe(tmp_path, "both")
    assert second["compiled_at_import"] == []
    assert second["serial"], "the second process must load multiply from the on-disk cache"
    assert not second["serial_misses"]
    # the parallel twin runs the serial kernel's one compiled version: no parallel=True copy
    assert first["parallel_copies"] == [] and second["parallel_copies"] == []
    assert second["serial_signatures"] == 1
    # The first call's cost with a warm cache is measured in benchmarks/startup.py; here the
    # counts above (hits, no misses) say the cache was used, which a timing cannot.


def test_cache_can_be_disabled(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), QUATBATCH_DISABLE_CACHE="1")
    code = "import quatbatch._jit as j; print(j.OPTIONS['cache'])"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"


CONCURRENT = r"""
import sys, threading
import numpy as np
from scipy.spatial.transform import Rotation
import numba
import quatbatch as qb

n = 70_000                               # above every kernel's threshold: the parallel twins
p, q = qb.random(n, rng=1), qb.random(n, rng=2)
times = np.linspace(0.0, 1.0, n)
queries = np.random.default_rng(3).uniform(0.0, 1.0, n)
calls = {
    "multiply": lambda: qb.multiply(p, q),                 # row blocks
    "normalize": lambda: qb.normalize(p * 3.0),            # row blocks with a reduction
    "slerp": lambda: qb.slerp(p, q, 0.25),
    "sample": lambda: qb.sample(times, p, queries),        # row blocks of queries
    "cumprod": lambda: qb.cumprod(p.reshape(-1, 8, 4)),    # ranges of columns
    "mean": lambda: qb.mean(p),                            # ranges of partial sums
}
expected = {name: f() for name, f in calls.items()}      # one thread first
mismatches = []

def work(name):
    for _ in range(10):
        if not np.array_equal(calls[name](), expected[name]):
            mismatches.append(name)

threads = [threading.Thread(target=work, args=(name,)) for name in calls for _ in range(2)]
for t in threads:
    t.start()
for t in threads:
    t.join()
try:  # no kernel launches on Numba's threading layer: quatbatch's own threads run them
    layer = numba.threading_layer()
except ValueError:
    layer = "unused"
# an independent check of what the threads compared against
ref = (Rotation.from_quat(p, scalar_first=True) * Rotation.from_quat(q, scalar_first=True))
err = np.abs(np.abs(np.sum(ref.as_quat(scalar_first=True) * expected["multiply"], axis=1)) - 1)
print(layer, sorted(set(mismatches)), float(err.max()))
"""


def test_concurrent_calls_are_safe_under_the_workqueue_threading_layer():
    # workqueue is what Numba falls back to when neither TBB nor OpenMP loads; it aborts the
    # process ("Concurrent access has been detected") on two parallel launches at once. The
    # parallel twins run the serial kernels on quatbatch's own threads, so they never start it.
    env = dict(os.environ, NUMBA_THREADING_LAYER="workqueue", NUMBA_NUM_THREADS="2")
    out = subprocess.run(
        [sys.executable, "-c", CONCURRENT], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    layer, rest = out.stdout.strip().splitlines()[-1].split(" ", 1)
    assert layer == "unused"
    mismatched, err = rest.rsplit(" ", 1)
    assert mismatched == "[]", "threads got other results than one thread: " + mismatched
    assert float(err) < 1e-14


def _read_only_copy(tmp_path: Path) -> Path:
    """A copy of the package where no ``__pycache__`` can be made (a file stands in each place).

    As root (CI) permission bits do not stop a write, but a file where a folder must go
    does: Numba's in-tree cache locator then fails as it does on a read-only install.
    """
    import shutil

    site = tmp_path / "site"
    shutil.copytree(ROOT / "quatbatch", site / "quatbatch",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))  # fmt: skip
    for folder in [site / "quatbatch", *(site / "quatbatch").rglob("*")]:
        if folder.is_dir():
            (folder / "__pycache__").touch()
    return site


def test_a_read_only_install_without_a_writable_cache_still_runs_and_says_so_once(tmp_path):
    site = _read_only_copy(tmp_path)
    unset = ("NUMBA_CACHE_DIR", "QUATBATCH_DISABLE_CACHE")
    env = {k: v for k, v in os.environ.items() if k not in unset}
    env.update(PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1",
               XDG_CACHE_HOME=os.devnull + "/cache", HOME=os.devnull)  # fmt: skip
    code = (
        "import quatbatch as qb, quatbatch._jit as j\n"
        "print(qb.__file__, j.CACHE, j.cache_folder())\n"
        "print(*qb.multiply([1.0, 0, 0, 0], [0, 1.0, 0, 0]))\n"
        "print(*qb.slerp([1.0, 0, 0, 0], [0, 0, 0, 1.0], 1 / 3).round(12))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    where, product, mid = out.stdout.splitlines()
    assert where == f"{site / 'quatbatch' / '__init__.py'} False None"
    assert product == "0.0 1.0 0.0 0.0"
    # one third of the way along a 180° turn about z: cos 30°, sin 30° (closed form)
    assert [float(x) for x in mid.split()] == pytest.approx([np.sqrt(3) / 2, 0, 0, 0.5], abs=1e-12)
    assert out.stderr.count("no writable folder for Numba's cache") == 1, out.stderr
    assert "NUMBA_CACHE_DIR" in out.stderr
    # with a writable NUMBA_CACHE_DIR the same copy caches there, silently
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0 and "Numba's cache" not in out.stderr, out.stderr[-2000:]
    _, cached, folder = out.stdout.splitlines()[0].split()
    assert cached == "True" and folder.startswith(str(tmp_path / "cache"))
    assert list((tmp_path / "cache").rglob("*.nbi"))
