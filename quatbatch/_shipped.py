"""Kernels compiled when the wheel was built, shipped inside it as a read-only cache tier.

A fresh process spends most of its first calls compiling. A wheel built by
``pip install .`` or ``python -m build`` (``setup.py``) runs
:func:`quatbatch.compile.compile_all` once for the baseline x86-64-v3 CPU level
(``NUMBA_CPU_NAME=x86-64-v3``) and packs Numba's cache files into
``quatbatch/_compiled/``. At run time each kernel's dispatcher looks there
before its own cache (:class:`ShippedFirst`), and uses an entry only when all of
these match what the tier was built with (``_compiled/tag.json``):

- the Numba version and the Python minor (Numba's own index and file names
  check them too), and the NumPy minor,
- the target triple, and every CPU feature of x86-64-v3 on this CPU,
- the bytes of every ``.py`` file of the installed package (so an edited
  callee in another file, which Numba's own cache would not notice, turns
  the whole tier off),
- and neither ``NUMBA_CPU_NAME`` nor ``QUATBATCH_SHIPPED_KERNELS=0`` is set.

Anything else (another CPU, an ARM machine, an editable install, which has no
tier) falls back to Numba's normal compile-and-cache, with the same results.
The tier is read, never written, so a read-only install uses it as it is.
It relies on Numba's cache format (``numba.core.caching``); ``pyproject.toml``
pins Numba to the versions this is tested with, and any error while reading
the tier is a miss, never a failure.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

PACKAGE = Path(__file__).resolve().parent
TIER = PACKAGE / "_compiled"
TAG = "tag.json"

#: The baseline the tier is compiled for, and what a CPU needs to run it: the
#: x86-64-v3 level of the x86-64 psABI (v1 + v2 + v3), in LLVM's feature names.
CPU_LEVEL = "x86-64-v3"
LEVEL_FEATURES = (
    "cmov", "cx8", "fxsr", "mmx", "sse", "sse2",  # v1
    "cx16", "popcnt", "sahf", "sse3", "sse4.1", "sse4.2", "ssse3",  # v2
    "avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt", "movbe", "xsave",  # v3
)  # fmt: skip


def _switched_off() -> bool:
    value = os.environ.get("QUATBATCH_SHIPPED_KERNELS", "")
    return value.lower() in ("0", "false", "no", "off")


def source_digest(package: Path = PACKAGE) -> str:
    """SHA-256 over the relative path and bytes of every ``.py`` file of the package."""
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()


class _Tier:
    """The tier's folder and the magic tuple its index keys were written with."""

    __slots__ = ("folder", "magic")

    def __init__(self, folder: Path, magic: tuple[str, str, str]):
        self.folder = folder
        self.magic = magic


_checked: list[_Tier | None] = []  # [] until the first lookup, then [tier or None]


def tier(codegen: Any) -> _Tier | None:
    """The shipped tier if this process may use it (checked once), else None."""
    if not _checked:
        _checked.append(_check(codegen))
    return _checked[0]


def why_not(codegen: Any) -> str | None:
    """None if the tier is used in this process, else the first reason it is not."""
    import numba

    if _switched_off():
        return "QUATBATCH_SHIPPED_KERNELS=0"
    cpu_name = numba.config.CPU_NAME  # type: ignore[attr-defined]  # (numba.config: set at run time)
    if cpu_name is not None:
        return f"NUMBA_CPU_NAME is set ({cpu_name})"
    tag = _tag()
    if tag is None:
        return "this install has no shipped kernels (an editable install, or built without them)"
    triple, have = _cpu(codegen)
    checks = (
        (tag.get("numba") == numba.__version__, f"built for Numba {tag.get('numba')}"),
        (tag.get("python") == _python_minor(), f"built for Python {tag.get('python')}"),
        (tag.get("numpy") == _numpy_minor(), f"built with NumPy {tag.get('numpy')}"),
        (tag.get("triple") == triple, f"built for {tag.get('triple')}, this is {triple}"),
        (have.issuperset(LEVEL_FEATURES), f"this CPU lacks {sorted(set(LEVEL_FEATURES) - have)}"),
        (tag.get("sources") == source_digest(), "the package's sources differ from the build's"),
    )  # fmt: skip
    for ok, reason in checks:
        if not ok:
            return reason
    return None


def _tag() -> dict[str, Any] | None:
    try:
        tag: dict[str, Any] = json.loads((TIER / TAG).read_text())
        return tag
    except (OSError, ValueError):
        return None


def _cpu(codegen: Any) -> tuple[str, set[str]]:
    """The target triple and the CPU features LLVM reports (``+avx2`` -> ``avx2``)."""
    triple, _, features = codegen.magic_tuple()
    return triple, {f[1:] for f in features.split(",") if f.startswith("+")}


def _python_minor() -> str:
    return "{}.{}".format(*sys.version_info[:2])


def _numpy_minor() -> str:
    import numpy

    return ".".join(numpy.__version__.split(".")[:2])


def _check(codegen: Any) -> _Tier | None:
    try:
        if why_not(codegen) is not None:
            return None
        return _Tier(TIER, tuple(_tag()["magic"]))  # type: ignore[index]
    except Exception:  # a tier we cannot read is no tier
        return None


def _filename_base(py_func: Any) -> str:
    """Numba's cache file name stem for ``py_func`` (``caching._CacheImpl``)."""
    module = os.path.splitext(os.path.basename(py_func.__code__.co_filename))[0]
    qualname = py_func.__qualname__.replace("<", "").replace(">", "")
    major, minor = sys.version_info[:2]
    line = py_func.__code__.co_firstlineno
    return f"{module}.{qualname}-{line}.py{major}{minor}{getattr(sys, 'abiflags', '')}"


def _index_key(py_func: Any, sig: Any, magic: tuple[str, str, str]) -> tuple[Any, ...]:
    """Numba's index key (``caching.Cache._index_key``) with the tier's magic tuple."""
    from numba.core.serialize import dumps

    closure = py_func.__closure__
    cells = dumps(tuple(c.cell_contents for c in closure)) if closure is not None else b""
    code = py_func.__code__.co_code
    return (sig, magic, (hashlib.sha256(code).hexdigest(), hashlib.sha256(cells).hexdigest()))


class ShippedFirst:
    """A dispatcher's cache with the shipped tier looked up first; everything else is Numba's."""

    def __init__(self, own: Any, py_func: Any):
        self._own = own
        self._py_func = py_func

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        shipped = self._load_shipped(sig, target_context)
        return shipped if shipped is not None else self._own.load_overload(sig, target_context)

    def _load_shipped(self, sig: Any, target_context: Any) -> Any:
        found = tier(target_context.codegen())
        if found is None:
            return None
        try:
            from numba.core import caching, compiler

            source = Path(self._py_func.__code__.co_filename).resolve()
            folder = found.folder / source.parent.relative_to(PACKAGE)
            stamp = caching._hash_source_file(
                str(source), source.stat().st_mtime, source.stat().st_size
            )
            index = caching.IndexDataCacheFile(str(folder), _filename_base(self._py_func), stamp)
            payload = index.load(_index_key(self._py_func, sig, found.magic))
            if payload is None:
                return None
            target_context.refresh()
            return compiler.CompileResult._rebuild(target_context, *payload)
        except Exception:  # a miss, never a failure: Numba compiles as it would have
            return None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._own, name)


def attach(dispatcher: Any) -> Any:
    """Put :class:`ShippedFirst` in front of ``dispatcher``'s cache when a tier is installed."""
    if _INSTALLED:
        dispatcher._cache = ShippedFirst(dispatcher._cache, dispatcher.py_func)
    return dispatcher


_INSTALLED = (TIER / TAG).is_file()


# --- the build side (run by setup.py; also by tests on a copy of the package) ---


def build(package: Path, jobs: int = 0, calls: str | None = None) -> dict[str, Any]:
    """Compile every kernel of the package at ``package`` for x86-64-v3 into ``package/_compiled``.

    Runs :func:`quatbatch.compile.compile_all` (or the Python statements
    ``calls``, for tests) in a child with an empty cache folder and
    ``NUMBA_CPU_NAME=x86-64-v3``, then lays the cache files out by the
    package's own folders and writes the tag. Returns the tag.
    """
    import tempfile

    package = package.resolve()
    target = package / "_compiled"
    shutil.rmtree(target, ignore_errors=True)
    with tempfile.TemporaryDirectory(prefix="quatbatch-build-") as cache:
        paths = [str(package.parent), *filter(None, [os.environ.get("PYTHONPATH")])]
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, NUMBA_CPU_NAME=CPU_LEVEL,
                   NUMBA_CPU_FEATURES="", QUATBATCH_SHIPPED_KERNELS="0",
                   PYTHONPATH=os.pathsep.join(paths))  # fmt: skip
        env.pop("QUATBATCH_DISABLE_CACHE", None)
        code = (
            "import json, sys; from quatbatch.compile import compile_all\n"
            "import time; start = time.perf_counter()\n"
            + (calls if calls is not None else f"compile_all(jobs={int(jobs)})") + "\n"
            "from numba.core.registry import cpu_target\n"
            "print(json.dumps({'seconds': time.perf_counter() - start,"
            " 'magic': cpu_target.target_context.codegen().magic_tuple()}))"
        )
        done = subprocess.run([sys.executable, "-c", code], env=env, cwd=cache,
                              capture_output=True, text=True, check=False)  # fmt: skip
        if done.returncode != 0:
            raise RuntimeError(f"compiling the shipped kernels failed:\n{done.stderr[-4000:]}")
        result = json.loads(done.stdout.splitlines()[-1])
        files = 0
        for folder in [package, *sorted(p for p in package.rglob("*") if p.is_dir())]:
            name = folder.name + "_" + hashlib.sha1(str(folder).encode()).hexdigest()
            cached = Path(cache) / name
            if not cached.is_dir():
                continue
            into = target / folder.relative_to(package)
            into.mkdir(parents=True, exist_ok=True)
            for f in cached.iterdir():
                if f.suffix in (".nbi", ".nbc"):
                    shutil.copy2(f, into / f.name)
                    files += 1
    import numba

    tag = {
        "numba": numba.__version__,
        "python": _python_minor(),
        "numpy": _numpy_minor(),
        "triple": result["magic"][0],
        "magic": result["magic"],
        "sources": source_digest(package),
        "files": files,
        "compile_seconds": round(result["seconds"], 1),
    }
    (target / TAG).write_text(json.dumps(tag, indent=1) + "\n")
    return tag


def can_build() -> str | None:
    """None if this machine can build the tier (x86-64 with the v3 features), else why not."""
    from numba.core.registry import cpu_target

    triple, have = _cpu(cpu_target.target_context.codegen())
    if not triple.startswith("x86_64"):
        return f"not an x86-64 machine ({triple})"
    missing = sorted(set(LEVEL_FEATURES) - have)
    return f"this CPU lacks {missing}" if missing else None
