"""The kernels shipped in the wheel: used on a match (nothing compiled), ignored otherwise.

The tier is built here from a copy of the package, for a few public functions (the
wheel's build compiles every kernel the same way: setup.py, ``_shipped.build``), and
each fresh process runs with an empty ``NUMBA_CACHE_DIR``. Results are checked against
closed forms and scipy, and a process that loads the tier against one that compiles.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import quatbatch
from quatbatch import _shipped

PACKAGE = Path(quatbatch.__file__).resolve().parent

#: What the tier is built with and each probe then calls.
CALLS = textwrap.dedent(
    """
    import numpy as np, quatbatch as qb
    p = np.array([[0.5, 0.5, 0.5, 0.5], [0.0, 1.0, 0.0, 0.0]])
    q = np.array([[0.0, 0.6, 0.0, 0.8], [np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0]])
    angles = np.array([[0.1, -0.7, 2.5], [3.0, 0.2, -1.1]])
    results = {"multiply": qb.multiply(p, q), "from_euler": qb.from_euler(angles, "ZYX"),
               "from_euler32": qb.from_euler(angles.astype(np.float32), "xyz")}
    """
)

PROBE = textwrap.dedent(
    """
    import json, sys
    from numba.core import event
    recorder = event.RecordingListener()
    event.register("numba:compile", recorder)
    exec(sys.argv[1])
    from numba.core.registry import cpu_target
    from quatbatch import _shipped
    print(json.dumps({
        "file": __import__("quatbatch").__file__,
        "why_not": _shipped.why_not(cpu_target.target_context.codegen()),
        "compiled": sorted({e.data["dispatcher"].py_func.__qualname__
                            for _, e in recorder.buffer if e.is_start}),
        "results": {k: v.tolist() for k, v in results.items()},
        "dtypes": {k: str(v.dtype) for k, v in results.items()},
    }))
    """
)

pytestmark = pytest.mark.skipif(
    _shipped.can_build() is not None,
    reason=f"the shipped tier is x86-64-v3 code: {_shipped.can_build()}",
)


def _copy_package(into: Path) -> Path:
    shutil.copytree(PACKAGE, into / "quatbatch",
                    ignore=shutil.ignore_patterns("__pycache__", "_compiled"))  # fmt: skip
    return into / "quatbatch"


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A copy of the package with a tier built for CALLS (the folder above the package)."""
    root = tmp_path_factory.mktemp("shipped")
    tag = _shipped.build(_copy_package(root), calls=CALLS)
    assert tag["magic"][1] == "x86-64-v3" and tag["files"] > 0
    return root


def _clone(built: Path, tmp_path: Path) -> Path:
    shutil.copytree(built / "quatbatch", tmp_path / "quatbatch")
    return tmp_path


def _probe(root: Path, tmp_path: Path, **env: str) -> dict:
    cache = tmp_path / "numba-cache"
    cache.mkdir(exist_ok=True)
    environ = {k: v for k, v in os.environ.items()
               if not k.startswith(("NUMBA_", "QUATBATCH_"))}  # fmt: skip
    environ.update(PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache), **env)
    done = subprocess.run([sys.executable, "-c", PROBE, CALLS], env=environ, cwd=tmp_path,
                          capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    result = json.loads(done.stdout.splitlines()[-1])
    assert Path(result["file"]).resolve().parent == (root / "quatbatch").resolve()
    return result


def _check_values(result: dict) -> None:
    """The probe's results against closed forms and scipy (independent of quatbatch)."""
    p = np.array([[0.5, 0.5, 0.5, 0.5], [0.0, 1.0, 0.0, 0.0]])
    q = np.array([[0.0, 0.6, 0.0, 0.8], [np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0]])
    w1, v1, w2, v2 = p[:, :1], p[:, 1:], q[:, :1], q[:, 1:]
    hamilton = np.hstack([w1 * w2 - np.sum(v1 * v2, axis=1, keepdims=True),
                          w1 * v2 + w2 * v1 + np.cross(v1, v2)])  # fmt: skip
    np.testing.assert_allclose(result["results"]["multiply"], hamilton, rtol=0, atol=4e-16)
    angles = np.array([[0.1, -0.7, 2.5], [3.0, 0.2, -1.1]])
    for name, seq, atol in (("from_euler", "ZYX", 4e-16), ("from_euler32", "xyz", 3e-7)):
        xyzw = Rotation.from_euler(seq, angles).as_quat()
        ref = np.hstack([xyzw[:, 3:], xyzw[:, :3]])
        got = np.array(result["results"][name])
        signs = np.sign(np.sum(got * ref, axis=1, keepdims=True))
        np.testing.assert_allclose(got, ref * signs, rtol=0, atol=atol)
    assert result["dtypes"] == {"multiply": "float64", "from_euler": "float64",
                                "from_euler32": "float32"}  # fmt: skip


def test_a_fresh_process_loads_the_shipped_kernels_and_compiles_nothing(built, tmp_path):
    result = _probe(built, tmp_path)
    assert result["why_not"] is None
    assert result["compiled"] == []  # every kernel came from the tier
    assert not any((tmp_path / "numba-cache").rglob("*.nbc"))  # and nothing was cached anew
    _check_values(result)


def test_the_tier_gives_the_bits_a_local_compile_gives(built, tmp_path):
    shipped = _probe(built, tmp_path)
    (tmp_path / "off").mkdir()
    compiled = _probe(built, tmp_path / "off", QUATBATCH_SHIPPED_KERNELS="0")
    assert compiled["why_not"] == "QUATBATCH_SHIPPED_KERNELS=0"
    assert "multiply" in compiled["compiled"] and "from_euler" in compiled["compiled"]
    assert shipped["results"] == compiled["results"]


def _edit_tag(root: Path, **changes) -> None:
    path = root / "quatbatch" / "_compiled" / "tag.json"
    tag = json.loads(path.read_text())
    tag.update(changes)
    path.write_text(json.dumps(tag))


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"numba": "0.0.1"}, "built for Numba 0.0.1"),
        ({"python": "2.7"}, "built for Python 2.7"),
        ({"numpy": "0.1"}, "built with NumPy 0.1"),
        ({"triple": "aarch64-unknown-linux-gnu"}, "built for aarch64-unknown-linux-gnu"),
    ],
    ids=["numba", "python", "numpy", "triple"],
)
def test_a_mismatched_tag_falls_back_to_compiling_with_the_same_results(
    built, tmp_path, change, reason
):
    root = _clone(built, tmp_path)
    _edit_tag(root, **change)
    result = _probe(root, tmp_path)
    assert result["why_not"].startswith(reason)
    assert {"multiply", "from_euler"} <= set(result["compiled"])
    _check_values(result)


def test_an_edited_source_file_turns_the_tier_off(built, tmp_path):
    # kernels/scalar.py holds inlined helpers: Numba's own cache would not notice an edit there
    root = _clone(built, tmp_path)
    helper = root / "quatbatch" / "kernels" / "scalar.py"
    helper.write_text(helper.read_text() + "\n# edited\n")
    result = _probe(root, tmp_path)
    assert result["why_not"] == "the package's sources differ from the build's"
    assert "multiply" in result["compiled"]
    _check_values(result)


@pytest.mark.parametrize(
    ("env", "reason"),
    [({"NUMBA_CPU_NAME": "generic"}, "NUMBA_CPU_NAME is set (generic)"),
     ({"QUATBATCH_SHIPPED_KERNELS": "off"}, "QUATBATCH_SHIPPED_KERNELS=0")],
    ids=["numba-cpu-name", "switched-off"],
)  # fmt: skip
def test_the_tier_steps_aside_when_asked(built, tmp_path, env, reason):
    result = _probe(built, tmp_path, **env)
    assert result["why_not"] == reason
    assert "multiply" in result["compiled"]
    _check_values(result)


def test_a_damaged_tier_file_is_a_miss_not_a_failure(built, tmp_path):
    root = _clone(built, tmp_path)
    damaged = sorted((root / "quatbatch" / "_compiled").rglob("algebra.multiply-*.nbc"))
    assert damaged
    for f in damaged:
        f.write_bytes(f.read_bytes()[:40])
    result = _probe(root, tmp_path)
    assert result["why_not"] is None
    assert "multiply" in result["compiled"] and "from_euler" not in result["compiled"]
    _check_values(result)


class _Codegen:
    def __init__(self, features: str):
        self._features = features

    def magic_tuple(self):
        return ("x86_64-unknown-linux-gnu", "some-cpu", self._features)


def test_a_cpu_without_the_x86_64_v3_features_does_not_use_the_tier(monkeypatch, tmp_path):
    import numba

    tag = {"numba": numba.__version__, "python": "{}.{}".format(*sys.version_info[:2]),
           "numpy": ".".join(np.__version__.split(".")[:2]),
           "triple": "x86_64-unknown-linux-gnu", "sources": _shipped.source_digest()}  # fmt: skip
    (tmp_path / "tag.json").write_text(json.dumps(tag))
    monkeypatch.setattr(_shipped, "TIER", tmp_path)
    monkeypatch.delenv("QUATBATCH_SHIPPED_KERNELS", raising=False)
    monkeypatch.setattr("numba.config.CPU_NAME", None)
    v3 = ",".join("+" + f for f in _shipped.LEVEL_FEATURES)
    assert _shipped.why_not(_Codegen(v3)) is None  # the same tag on a v3 CPU: used
    assert _shipped.why_not(_Codegen(v3.replace("+avx2", "-avx2").replace("+fma", "-fma"))) == (
        "this CPU lacks ['avx2', 'fma']"
    )


def test_a_read_only_install_uses_the_tier_and_warns_once(built, tmp_path):
    """No cache folder can be made (a file stands where each ``__pycache__`` would go, which
    stops root too), no home, no NUMBA_CACHE_DIR: it runs on the shipped code, warns once."""
    root = _clone(built, tmp_path / "site")
    for folder in [root / "quatbatch", *(root / "quatbatch").rglob("*")]:
        if folder.is_dir():
            (folder / "__pycache__").touch()
    environ = {k: v for k, v in os.environ.items()
               if not k.startswith(("NUMBA_", "QUATBATCH_", "XDG_"))}  # fmt: skip
    environ.update(PYTHONPATH=str(root), HOME=os.devnull, XDG_CACHE_HOME=os.devnull + "/cache",
                   PYTHONDONTWRITEBYTECODE="1")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", PROBE, CALLS], env=environ, cwd=tmp_path,
                          capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["why_not"] is None and result["compiled"] == []
    assert done.stderr.count("no writable folder for Numba's cache") == 1, done.stderr
    _check_values(result)
