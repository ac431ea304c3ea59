"""Fuzz: seeded mutations of glTF, GLB and BVH files through the loaders and the command line.

The documented outcomes, and nothing else, are asserted for every mutated file
(tests/fuzz_inputs.py makes them: byte flips, truncations, JSON field
mutations, NaN/inf/huge values, broken hierarchies, odd encodings):

* a loader (``gltf.load_animations``, ``gltf.load_nodes``, ``bvh.load``)
  raises a ``ValueError`` or ``TypeError`` whose message is one line naming
  the file, or returns data whose key times, values, tangents, rest
  transforms, offsets and frame rate are finite, with rotation keys (and
  node rotations) of non-zero norm; it warns with nothing but ``UserWarning``;
* ``quatbatch info FILE`` and ``quatbatch convert FILE -o OUT`` exit 0 (and
  ``convert`` writes a file that loads as above, and no temporary file), or
  exit 1 printing exactly one line on stderr that names the file, with no
  traceback and no exception class, and leave the output folder empty.

A loader case runs in-process under a time bound of ``CASE_SECONDS`` (an
alarm: it interrupts Python code, not a long call into C); a command runs in a
subprocess killed after ``CLI_SECONDS``. By default 300 loader cases and 20
command cases run (well under a minute); ``QUATBATCH_FUZZ=N`` runs N loader
cases and N // 15 command cases, ``QUATBATCH_FUZZ_SEED=S`` another seed. A
failure names the seed, the case, the mutation, the file it wrote and how to
run that case alone (``python tests/fuzz_inputs.py SEED INDEX`` writes it).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import os
import re
import signal
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
from fuzz_inputs import KINDS, bases, case

from quatbatch import cli
from quatbatch.io import bvh, gltf

#: Reading glTF needs only NumPy; writing it (``convert``) needs the [gltf] extra.
needs_pygltflib = pytest.mark.skipif(
    importlib.util.find_spec("pygltflib") is None,
    reason="pygltflib (the [gltf] extra) is not installed",
)

REPO = Path(__file__).resolve().parents[1]
SEED = int(os.environ.get("QUATBATCH_FUZZ_SEED", "24"))
_LONG = int(os.environ.get("QUATBATCH_FUZZ", "0"))
API_CASES = _LONG or 300
CLI_CASES = max(_LONG // 15, 20)
#: The command cases are drawn after every loader case: other files, same generator.
CLI_FIRST = 10**6
CASE_SECONDS = 20
CLI_SECONDS = 60
#: Output kinds of ``convert``: every path through it (BVH and glTF in, each container out).
CLI_SUFFIXES = (".glb", ".bvh", ".gltf")
#: What a command case runs: ``info``, or ``convert`` to one of the suffixes.
CLI_ROUTES = ("info", *CLI_SUFFIXES)
#: Exceptions of other kinds that are ValueErrors too: never the library's answer.
_NOT_OURS = (UnicodeError, LookupError, ArithmeticError, json.JSONDecodeError)


class CaseTimeout(BaseException):
    """Raised by the alarm; a BaseException, so that no ``except Exception`` hides it."""


@contextlib.contextmanager
def time_bound(seconds: float):
    """Raise CaseTimeout in the block after `seconds` (POSIX main thread; else no bound)."""
    if not hasattr(signal, "setitimer") or threading.current_thread() != threading.main_thread():
        yield
        return

    def alarm(signum, frame):
        raise CaseTimeout

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


# --------------------------------------------------------------------------- outcomes


def _finite(name: str, a) -> None:
    if a is None:
        return
    a = np.atleast_1d(np.asarray(a, dtype=np.float64))
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        raise AssertionError(f"{name} holds {a[tuple(bad[0])]} at {tuple(map(int, bad[0]))}")


def _nonzero_rotations(name: str, q) -> None:
    zero = np.flatnonzero(np.all(np.asarray(q).reshape(-1, 4) == 0, axis=1))
    if zero.size:
        raise AssertionError(f"{name} has a zero-norm rotation at row {zero[0]}")


def check_loaded(data) -> None:
    """Finite values where the file loaded: animations, nodes or a BVH motion."""
    if isinstance(data, bvh.Motion):
        for field in ("offsets", "euler", "positions", "end_site_offsets", "rotations"):
            _finite(f"motion.{field}", getattr(data, field))
        _finite("motion.fps", data.fps)
        return
    for i, item in enumerate(data):
        if isinstance(item, gltf.Animation):
            for c, ch in enumerate(item.channels):
                where = f"animations[{i}].channels[{c}] ({ch.path})"
                for field in ("times", "values", "in_tangents", "out_tangents"):
                    _finite(f"{where}.{field}", getattr(ch, field))
                if ch.path == "rotation":
                    _nonzero_rotations(f"{where}.values", ch.values)
        else:
            for field in ("translation", "rotation", "scale"):
                _finite(f"nodes[{i}].{field}", getattr(item, field))
            _nonzero_rotations(f"nodes[{i}].rotation", item.rotation)


def check_refusal(exc: BaseException, path: Path) -> None:
    msg, kind = str(exc), type(exc).__name__
    if isinstance(exc, _NOT_OURS):
        raise AssertionError(f"{kind} (not the library's own): {msg}")
    if not msg or "\n" in msg:
        raise AssertionError(f"{kind} message is not one line: {msg!r}")
    if str(path) not in msg:
        raise AssertionError(f"{kind} message does not name the file: {msg}")


def _loaders(path: Path):
    if path.suffix == ".bvh":
        return [("bvh.load", bvh.load)]
    return [("gltf.load_animations", gltf.load_animations), ("gltf.load_nodes", gltf.load_nodes)]


def load_checked(path: Path) -> dict[str, str | None]:
    """Each loader's refusal message on `path` (None: loaded); AssertionError for any other end."""
    refusals: dict[str, str | None] = {}
    for name, load in _loaders(path):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                try:
                    data = load(path)
                except (ValueError, TypeError) as exc:
                    check_refusal(exc, path)
                    refusals[name] = str(exc)
                else:
                    check_loaded(data)
                    refusals[name] = None
            except AssertionError as exc:
                raise AssertionError(f"{name}: {exc}") from None
            except Exception as exc:
                raise AssertionError(f"{name} raised {type(exc).__name__}: {exc}") from exc
        other = [w for w in caught if not issubclass(w.category, UserWarning)]
        if other:
            raise AssertionError(f"{name} warned {other[0].category.__name__}: {other[0].message}")
    return refusals


def _refused(refusals: dict[str, str | None]) -> str:
    """The refusals, one per loader, as text ("" when every loader loaded the file)."""
    return "; ".join(f"{name}: {msg}" for name, msg in refusals.items() if msg is not None)


def _reproduce(c, path: Path) -> str:
    """Where the input is, and the commands that run this case alone or write it again."""
    env = f"QUATBATCH_FUZZ_SEED={c.seed}" + (f" QUATBATCH_FUZZ={_LONG}" if _LONG else "")
    node = os.environ.get("PYTEST_CURRENT_TEST", "tests/test_fuzz.py").rsplit(" ", 1)[0]
    return (
        f"\n  input: {path}\n  rerun: {env} python -m pytest '{node}'"
        f"\n  write it again: python tests/fuzz_inputs.py {c.seed} {c.index} FOLDER"
    )


def _ident(i: int) -> str:
    return f"case{i}-{KINDS[i % len(KINDS)]}"


# --------------------------------------------------------------------------- the loaders


@pytest.mark.parametrize("index", range(API_CASES), ids=_ident)
def test_loaders_refuse_in_one_line_or_load_finite_values(index, tmp_path):
    c = case(SEED, index)
    path = tmp_path / c.filename
    path.write_bytes(c.data)
    try:
        with time_bound(CASE_SECONDS):
            load_checked(path)
    except CaseTimeout:
        problem = f"no answer in {CASE_SECONDS} s"
    except AssertionError as exc:
        problem = str(exc)
    else:
        return
    pytest.fail(f"{c.describe()}: {problem}" + _reproduce(c, path), pytrace=False)


# --------------------------------------------------------------------------- the command line


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run(
        [sys.executable, "-m", "quatbatch", *args],
        capture_output=True,
        text=True,
        errors="replace",
        env=env,
        cwd=cwd,
        timeout=CLI_SECONDS,
    )


@pytest.fixture(scope="module")
def converted_bases(tmp_path_factory) -> dict[str, str]:
    """The base files converted in-process: label -> problem ("" if none).

    The three small ones to every output kind (which fills Numba's cache, so
    that the command cases' time bound measures the cases), the real ones to
    one kind each, in turn.
    """
    folder = tmp_path_factory.mktemp("bases")
    problems = {}
    for i, b in enumerate(bases()):
        src = folder / b.name
        src.write_bytes(b.data)
        for suffix in CLI_SUFFIXES if b.name.startswith("tiny.") else [CLI_SUFFIXES[i % 3]]:
            dst = folder / suffix[1:] / f"{src.name.replace('.', '_')}{suffix}"
            dst.parent.mkdir(exist_ok=True)
            err = io.StringIO()
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                code = cli.main(["convert", str(src), "-o", str(dst)])
            problem = err.getvalue().strip() if code else ""
            if not problem:
                refused = _refused(load_checked(dst))
                problem = f"the written {dst.name} is refused: {refused}" if refused else ""
            problems[f"{b.name} -> {suffix}"] = problem
    return problems


#: Real files whose first animation has nothing a BVH file can hold (only weights, only scale).
_NO_BVH = {
    f"{name} -> .bvh": "has no rotation or translation channels"
    for name in ("SimpleMorph.gltf", "InterpolationTest.gltf")
}


@needs_pygltflib
def test_every_base_file_loads_with_finite_values_and_converts(converted_bases, tmp_path):
    for b in bases():
        path = tmp_path / b.name
        path.write_bytes(b.data)
        refused = _refused(load_checked(path))
        assert not refused, refused
    refused = {k: v for k, v in converted_bases.items() if k in _NO_BVH}
    assert all(_NO_BVH[k] in v for k, v in refused.items()), refused
    failed = {k: v for k, v in converted_bases.items() if v and k not in _NO_BVH}
    assert not failed, "\n".join(f"{k}: {v}" for k, v in failed.items())


_EXCEPTION_NAME = re.compile(r"\b[A-Za-z_][\w.]*(Error|Exception|Exit|Interrupt|Warning): ")


def _check_command(src: Path, dst: Path | None, res) -> None:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    if "Traceback" in res.stderr:
        raise AssertionError(f"a traceback:\n{res.stderr[-2000:]}")
    out_files = sorted(p.name for p in dst.parent.iterdir()) if dst is not None else []
    if res.returncode == 0:
        extra = [ln for ln in lines if not ln.startswith("quatbatch: warning: ")]
        if extra:
            raise AssertionError(f"exit 0 with stderr {extra}")
        if dst is None:
            return
        temps = [n for n in out_files if n.startswith(".") or n.endswith(".tmp")]
        if dst.name not in out_files or temps:
            raise AssertionError(f"exit 0, and the output folder holds {out_files}")
        try:
            refused = _refused(load_checked(dst))
        except AssertionError as exc:
            raise AssertionError(f"the written {dst.name}: {exc}") from None
        if refused:
            raise AssertionError(f"exit 0, but the written {dst.name} is refused: {refused}")
        return
    if res.returncode != 1:
        raise AssertionError(f"exit status {res.returncode}: {res.stderr[-2000:]}")
    if len(lines) != 1 or not lines[0].startswith("quatbatch: error: "):
        raise AssertionError(f"{len(lines)} lines on stderr, not one error line: {lines[:5]}")
    line = lines[0]
    if str(src) not in line:
        raise AssertionError(f"the error does not name the file: {line}")
    found = _EXCEPTION_NAME.search(line[len("quatbatch: error: ") :])
    if found:
        raise AssertionError(f"an exception class in the error ({found.group(0)!r}): {line}")
    if out_files:
        raise AssertionError(f"exit 1, but the output folder holds {out_files}")


def _cli_ident(i: int) -> str:
    return f"case{i}-{KINDS[(CLI_FIRST + i) % len(KINDS)]}-{_route(i).lstrip('.')}"


def _route(i: int) -> str:
    """``info`` or the output suffix of ``convert``: every kind meets every route in 24 cases."""
    return CLI_ROUTES[(i + i // len(KINDS)) % len(CLI_ROUTES)]


@needs_pygltflib
@pytest.mark.parametrize("index", range(CLI_CASES), ids=_cli_ident)
def test_command_line_refuses_in_one_line_or_writes_a_file_that_loads(
    index, tmp_path, converted_bases
):
    c = case(SEED, CLI_FIRST + index)
    (tmp_path / "in").mkdir()
    (tmp_path / "out").mkdir()
    src = tmp_path / "in" / c.filename
    src.write_bytes(c.data)
    route = _route(index)
    if route == "info":
        dst, args = None, ["info", str(src)]
    else:
        dst = tmp_path / "out" / f"out{route}"
        args = ["convert", str(src), "-o", str(dst)]
    try:
        _check_command(src, dst, _cli(*args, cwd=tmp_path))
        return
    except subprocess.TimeoutExpired:
        problem = f"no answer in {CLI_SECONDS} s"
    except AssertionError as exc:
        problem = str(exc)
    pytest.fail(
        f"{c.describe()}: quatbatch {' '.join(args[:1] + args[2:])}: {problem}"
        + _reproduce(c, src),
        pytrace=False,
    )
