"""Compilation: nothing at import, lazy per dtype, and the on-disk cache reused by a new process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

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
                if isinstance(obj.parallel, numba.core.registry.CPUDispatcher):
                    yield f"{info.name}.{name}.parallel", obj.parallel  # (not RowBlocks)
            elif isinstance(obj, numba.core.registry.CPUDispatcher):
                yield f"{info.name}.{name}", obj

compiled_at_import = [n for n, d in dispatchers() if d.signatures]
qb.multiply([1.0, 0, 0, 0], [0, 1.0, 0, 0])
mode = sys.argv[1]
if mode == "both":
    import numpy as np
    out = np.empty((2, 4))
    ka.multiply.parallel(np.ones((2, 4)), np.ones((2, 4)), out)
print(json.dumps({
    "compiled_at_import": compiled_at_import,
    "serial": sum(ka.multiply.serial.stats.cache_hits.values()),
    "serial_misses": sum(ka.multiply.serial.stats.cache_misses.values()),
    "parallel_hits": sum(ka.multiply.parallel.stats.cache_hits.values()),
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
    # the prange twin has its own cache entry: loaded, not recompiled, not the serial one
    assert second["parallel_hits"]
    # The first call's cost with a warm cache is measured in benchmarks/startup.py; here the
    # counts above (hits, no misses) say the cache was used, which a timing cannot.


def test_cache_can_be_disabled(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), QUATBATCH_DISABLE_CACHE="1")
    code = "import quatbatch._jit as j; print(j.OPTIONS['cache'])"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"
