"""``quatbatch compile``: afterwards a new process's first call of any function compiles nothing."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import SHARED_DATA

import quatbatch as qb
from quatbatch import compile as qc

#: One call per public function (float64 and float32, 1 row and a parallel batch), written
#: here apart from quatbatch.compile's own plan, so that a kernel the plan misses shows up.
CALLS = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from numba.core import event
    recorder = event.RecordingListener()
    event.register("numba:compile", recorder)
    import quatbatch as qb
    from quatbatch._jit import PARALLEL_THRESHOLD
    from quatbatch.tracks import sample_components

    def unit(n, dtype):
        q = np.random.default_rng(1).normal(size=(n, 4))
        return (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(dtype)

    called = set()
    for dtype in (np.float64, np.float32):
        for n in (1, PARALLEL_THRESHOLD):
            q, p, v = unit(n, dtype), unit(n, dtype)[::-1].copy(), np.ones((n, 3), dtype)
            t = np.linspace(0.0, 1.0, n).astype(dtype)
            s = np.random.default_rng(2).normal(size=(n, 3, 3)).astype(dtype)
            times, keys = np.arange(8.0), unit(8, dtype)
            calls = {
                "angle_between": lambda: qb.angle_between(p, q),
                "angular_velocity": lambda: qb.angular_velocity(np.arange(n + 1.0),
                                                                unit(n + 1, dtype)),
                "canonicalize": lambda: qb.canonicalize(q),
                "conjugate": lambda: qb.conjugate(q),
                "cumprod": lambda: qb.cumprod(q),
                "forward_kinematics": lambda: qb.forward_kinematics(
                    unit(2 * n, dtype).reshape(n, 2, 4), [-1, 0], offsets=np.ones((2, 3), dtype)),
                "fit_rigid": lambda: [qb.fit_rigid(s, qb.rotate(q[:, None], s), np.ones((n, 3),
                                      dtype), scale=c, full=f) for c in (0, 1) for f in (0, 1)],
                "fit_rotation": lambda: [qb.fit_rotation(s, qb.rotate(q[:, None], s), w, full=f)
                                         for f in (False, True) for w in (None, s[..., 0] ** 2)],
                "from_6d": lambda: [qb.from_6d(qb.to_6d(q, layout=o), layout=o)
                                    for o in ("columns", "rows")],
                "from_axis_angle": lambda: qb.from_axis_angle(v, t),
                "from_euler": lambda: [qb.from_euler(v, s) for s in ("xyz", "ZYX", "zxz")]
                + [qb.from_euler(v * 1e9, "xyz")],  # half angles beyond the fast range
                "from_matrix": lambda: qb.from_matrix(np.tile(np.eye(3, dtype=dtype), (n, 1, 1))),
                "from_rotvec": lambda: (qb.from_rotvec(v), qb.from_rotvec(v * 1e9)),
                "from_scipy": None,
                "from_two_vectors": lambda: qb.from_two_vectors(v, s[:, 0]),
                "from_xyzw": lambda: qb.from_xyzw(q),
                "identity": lambda: qb.identity((n,), dtype=dtype),
                "integrate_angular_velocity": lambda: qb.integrate_angular_velocity(q[0], v, 0.1),
                "inverse": lambda: qb.inverse(q),
                "mean": lambda: qb.mean(q),
                "multiply": lambda: qb.multiply(p, q),
                "nearest_rotation": lambda: qb.nearest_rotation(qb.to_matrix(q)),
                "nlerp": lambda: qb.nlerp(p, q, t),
                "norm": lambda: qb.norm(q),
                "normalize": lambda: qb.normalize(q),
                "power": lambda: (qb.power(q, t), qb.power(q[0], t), qb.power(q, t * 1e9)),
                "random": lambda: qb.random(n, dtype=dtype),
                "reduce_keys": lambda: qb.reduce_keys(times, keys, 0.01),
                "resample": lambda: qb.resample(times, keys, fps=3.0),
                "rotate": lambda: qb.rotate(q, v),
                "sample": lambda: [qb.sample(times, keys, t, interpolation=m)
                                   for m in ("step", "linear", "squad")],
                "sample_tracks": lambda: qb.sample_tracks([(times, keys)], t),
                "slerp": lambda: (qb.slerp(p, q, t), qb.slerp(p, q, 0.25),
                                  qb.slerp(q[0], p, 0.25), qb.slerp(p, q, t * 1e9)),
                "to_6d": lambda: qb.to_6d(q),
                "to_axis_angle": lambda: qb.to_axis_angle(q),
                "to_euler": lambda: [qb.to_euler(q, s) for s in ("xyz", "ZYX", "zxz")],
                "to_matrix": lambda: qb.to_matrix(q),
                "to_rotvec": lambda: qb.to_rotvec(q),
                "to_scipy": None,
                "to_xyzw": lambda: qb.to_xyzw(q),
                "unflip": lambda: qb.unflip(q),
                "unwrap_euler": lambda: qb.unwrap_euler(v, "xyz"),
            }
            for name, call in calls.items():
                called.add(name)
                if call is not None:
                    call()
            sample_components(times, keys[:, :3], t)
    # every command, on files it did not write itself: the demo's, and real ones where present
    import contextlib, io, pathlib, tempfile
    from quatbatch.cli import main
    commands = set()
    with tempfile.TemporaryDirectory() as d:
        d = pathlib.Path(d)
        sink = io.StringIO()
        with contextlib.redirect_stdout(sink):
            assert main(["demo", "--out", str(d), "--minutes", "0.01", "--no-scipy"]) == 0
        inputs = [d / "walk.bvh", d / "walk.glb"] + [pathlib.Path(p) for p in sys.argv[1:]]
        for i, src in enumerate(inputs):
            keys = ".glb" if src.suffix == ".bvh" else src.suffix  # (reduced keys: not BVH)
            runs = {"info": ["info", str(src)],
                    "resample": ["resample", str(src), "--fps", "24",
                                 "-o", str(d / f"r{i}{src.suffix}")],
                    "reduce": ["reduce", str(src), "--tolerance", "1",
                               "-o", str(d / f"k{i}{keys}")],
                    "convert": ["convert", str(src), str(d / f"c{i}.gltf")],
                    "compress": ["compress", str(src), "--precision", "0.1", "--shell", "3",
                                 "-o", str(d / f"z{i}.glb")]}
            for name, argv in runs.items():
                with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                    status = main(argv)
                assert status == 0, (argv, sink.getvalue()[-2000:])
                commands.add(name)
    compiled = sorted({e.data["dispatcher"].py_func.__qualname__
                       for _, e in recorder.buffer if e.is_start})
    print(json.dumps({"called": sorted(called), "commands": sorted(commands),
                      "compiled": compiled}))
    """
)

#: Real files for the commands (when ../shared/data is present): a BVH capture and glTF
#: animations the compile plan never saw (skins, cubic and step channels).
REAL_FILES = [SHARED_DATA / "bvh" / "cmu_01_01.bvh",
              SHARED_DATA / "gltf" / "CesiumMan" / "CesiumMan.glb",
              SHARED_DATA / "gltf" / "InterpolationTest" / "InterpolationTest.gltf"]  # fmt: skip


def _env(cache: Path | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "QUATBATCH_DISABLE_CACHE"}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    return env


@pytest.mark.skipif(
    os.environ.get("QUATBATCH_DISABLE_CACHE", "").lower() not in ("", "0", "false", "no"),
    reason="the on-disk cache is disabled (QUATBATCH_DISABLE_CACHE)",
)
def test_after_compile_a_new_process_compiles_nothing(tmp_path):
    # an empty cache of its own: what the new process finds is what compile wrote
    cache = tmp_path / "numba-cache"
    done = subprocess.run(
        [sys.executable, "-m", "quatbatch.compile", "--quiet", "--jobs", "2"],
        capture_output=True, text=True, env=_env(cache), timeout=1800, check=True,
    )  # fmt: skip
    summary = done.stdout.splitlines()[-1]
    assert re.match(r"compiled \d+ specializations of \d+ kernels in 25 steps ", summary), summary
    assert "cache: " in summary and " MB" in summary and "(none found)" not in summary
    steps = [line for line in done.stdout.splitlines() if line.startswith("  ")]
    assert len(steps) == 25 and steps[-1].split()[:4] == ["commands", "and", "file", "I/O"]
    real = [str(p) for p in REAL_FILES if p.is_file()]  # (without them: the demo's files only)
    after = subprocess.run(
        [sys.executable, "-c", CALLS, *real], capture_output=True, text=True, env=_env(cache),
        timeout=900,
    )  # fmt: skip
    assert after.returncode == 0, after.stderr[-3000:]
    result = json.loads(after.stdout.splitlines()[-1])
    assert set(result["called"]) == set(qb.__all__)  # every public function was called
    assert result["commands"] == ["compress", "convert", "info", "reduce", "resample"]
    assert result["compiled"] == []  # and none of them compiled anything
    # the command line's `quatbatch compile` on that cache: all 25 steps, nothing left to compile
    again = subprocess.run(
        [sys.executable, "-m", "quatbatch", "compile", "--quiet", "--verbose"],
        capture_output=True, text=True, env=_env(cache), timeout=900, check=True,
    )  # fmt: skip
    lines = again.stdout.splitlines()
    summary = [line for line in lines if line.startswith("compiled ")]
    assert len(summary) == 1 and " in 25 steps " in summary[0] and "cache: " in summary[0]
    assert summary[0].startswith("compiled 0 specializations of 0 kernels"), summary[0]
    assert sum(line.startswith("  ") for line in lines) == 25


def test_compile_options_are_checked():
    with pytest.raises(ValueError, match="`jobs` must be an integer >= 0, got -1"):
        qc.compile_all(jobs=-1)
    with pytest.raises(ValueError, match=r"`jobs` must be an integer >= 0, got 1\.5"):
        qc.compile_all(jobs=1.5)  # type: ignore[arg-type]
    assert len(qc.warm_ups()) == 25
    assert {g for g, _, _ in qc.warm_ups()} == set(qc.GROUPS)


def test_the_plan_calls_every_declared_public_function():
    # what the groups call, read from their source (the plan is not run here: minutes):
    # every public function quatbatch declares but the scipy bridges, and nothing else
    tree = ast.parse(Path(qc.__file__).read_text(encoding="utf-8"))
    groups = {f.__name__ for f in qc.GROUPS.values()}
    called = {
        node.attr
        for f in tree.body
        if isinstance(f, ast.FunctionDef) and f.name in groups
        for node in ast.walk(f)
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
        and node.value.id == "qb"
    }  # fmt: skip
    assert called == set(qc.to_warm()) == set(qb.__all__) - {"from_scipy", "to_scipy"}


def test_a_plan_that_misses_a_declared_function_fails(monkeypatch):
    assert qc.unwarmed(qb.__all__) == []
    assert qc.unwarmed(set(qb.__all__) - {"slerp", "mean"}) == ["mean", "slerp"]
    # compile_all itself: a plan of one group that calls `identity` only (no kernel)
    monkeypatch.setattr(qc, "GROUPS", {"identity only": lambda rows, dtype: qc.qb.identity(rows)})
    monkeypatch.setattr(qc, "warm_ups", lambda: [("identity only", "float64", 1)])
    with pytest.raises(RuntimeError, match=r"calls no warm-up of angle_between, angular_veloc"):
        qc.compile_all()


def test_the_command_step_runs_without_pygltflib():
    # without the [gltf] extra nothing can write glTF: compile leaves those runs out and
    # still warms every command that can run (the BVH ones)
    code = textwrap.dedent(
        """
        import sys
        sys.modules["pygltflib"] = None  # as in an install without the [gltf] extra
        import numpy as np
        from quatbatch import compile as qc
        qc._commands(1, np.dtype(np.float64))
        print("ok")
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=_env(), timeout=900)  # fmt: skip
    assert done.returncode == 0 and done.stdout.split()[-1] == "ok", done.stderr[-3000:]
