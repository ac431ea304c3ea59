"""What every benchmark shares: the timing loops, the process runner, the report writer.

* :func:`time_call` (one call, best of repeats, loops grown for tiny calls) and
  :func:`interleaved` (several calls sampled in rounds, for their ratios) are
  the in-process timings.
* :func:`run_python` / :func:`run_process` start every child process, with the
  environment of :func:`child_env` (this repository first on ``PYTHONPATH``).
* :func:`save_results` keeps a measuring command's results in ``benchmarks/results/``
  and renders ``BENCHMARKS.md`` from them (:mod:`benchmarks.render`).

The report's cases (agreement checks, floor, kernel rows): :mod:`benchmarks.cases`.
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
REPORT = REPO / "BENCHMARKS.md"
#: What the benchmarks measured, as data: the report is rendered from it (benchmarks.render).
RESULTS = REPO / "benchmarks" / "results"


def time_call(fn: Callable[[], Any], repeats: int = 5, min_time: float = 0.01,
              budget: float = float("inf"), first: float | None = None) -> float:
    """Best time of one call, in seconds: best of ``repeats`` runs of ``loops`` calls.

    ``loops`` is grown until one run lasts at least ``min_time`` (so that
    timer resolution and loop overhead do not matter for tiny calls), then the
    best of ``repeats`` runs (time.perf_counter) is kept, with the garbage
    collector off as in :mod:`timeit`. A call slower than ``min_time`` is
    timed singly, and only as often as ``budget`` seconds allow (at least
    once); ``first`` is the duration of a call already made (the agreement
    check), counted as a sample, else a warm-up call is made first.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        if first is None:
            fn()
            first = _run(fn, 1)
        if first >= min_time:
            samples = [first]
            while len(samples) < repeats and (len(samples) + 1) * min(samples) <= budget:
                samples.append(_run(fn, 1))
            return min(samples)
        loops = 1
        while True:
            t = _run(fn, loops)
            if t >= min_time or loops >= 1 << 22:
                break
            loops = max(2 * loops, int(loops * 1.2 * min_time / max(t, 1e-9)))
        more = interleaved({"fn": per_call(fn, loops)}, repeats - 1, warm=False)["fn"]
        best = min([t / loops, *more])
    finally:
        if enabled:
            gc.enable()
    return best


def _run(fn: Callable[[], Any], loops: int) -> float:
    perf = time.perf_counter
    t0 = perf()
    for _ in range(loops):
        fn()
    return perf() - t0


def interleaved(samplers: Mapping[str, Callable[[], float]], rounds: int, *, least: int = 0,
                budget: float = float("inf"), warm: bool = True) -> dict[str, list[float]]:
    """The samples of every sampler (each call of one returns one sample, in seconds), in rounds.

    Every round takes one sample of each sampler, one after another, so that a
    busy spell of the machine (other jobs) touches all of them alike: the best
    of many rounds is each one's quiet time, and ratios between them hold up on
    a loaded machine where sequential best-of-N runs do not. ``rounds`` rounds
    at most; after ``least`` of them, the rounds stop once the samples add up
    to ``budget`` seconds. ``warm``: each sampler is called once first, untimed
    (compiles, caches). The garbage collector is off while sampling.

    Examples
    --------
    >>> found = interleaved({"a": lambda: 1.0, "b": lambda: 2.0}, rounds=3)
    >>> found
    {'a': [1.0, 1.0, 1.0], 'b': [2.0, 2.0, 2.0]}
    >>> len(interleaved({"a": lambda: 1.0}, rounds=9, least=2, budget=3.0)["a"])
    3
    """
    found: dict[str, list[float]] = {name: [] for name in samplers}
    enabled = gc.isenabled()
    gc.disable()
    try:
        if warm:
            for sample in samplers.values():
                sample()
        spent = 0.0
        for done in range(rounds):
            if done >= least and spent >= budget:
                break
            for name, sample in samplers.items():
                found[name].append(sample())
                spent += found[name][-1]
    finally:
        if enabled:
            gc.enable()
    return found


def loadavg() -> tuple[float, ...] | None:
    """The machine's load averages (1, 5, 15 minutes), where the system has them."""
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return None


def per_call(fn: Callable[[], Any], loops: int = 1) -> Callable[[], float]:
    """A sampler for :func:`interleaved`: seconds per call of ``fn``, over ``loops`` calls."""
    return lambda: _run(fn, loops) / loops


# --------------------------------------------------------------------------- processes

#: Variables the start-up figures drop: a cache switched off, or a cache folder chosen
#: by the caller, would measure another set-up than the one a user has.
CACHE_VARIABLES = ("NUMBA_CACHE_DIR", "QUATBATCH_DISABLE_CACHE")


def child_env(extra: Mapping[str, str] | None = None, drop: Iterable[str] = ()) -> dict[str, str]:
    """A child's environment: this one's, the repository first on ``PYTHONPATH`` (the children
    run this tree), the variables ``drop`` removed, then ``extra`` set (``PYTHONPATH`` too).

    Examples
    --------
    >>> env = child_env({"NUMBA_CACHE_DIR": "/tmp/c"}, drop=["HOME"])
    >>> env["PYTHONPATH"].split(os.pathsep)[0] == str(REPO), "HOME" in env, env["NUMBA_CACHE_DIR"]
    (True, False, '/tmp/c')
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    for key in drop:
        env.pop(key, None)
    env.update(extra or {})
    return env


@dataclass
class Ran:
    """What a child process did: its wall seconds, exit status and output."""

    seconds: float
    returncode: int
    stdout: str
    stderr: str

    def last_json(self) -> Any:
        """The last line of its standard output, read as JSON (None if it printed nothing)."""
        lines = self.stdout.strip().splitlines()
        return json.loads(lines[-1]) if lines else None


def run_process(argv: Sequence[str], env: Mapping[str, str] | None = None, *,
                cwd: str | Path = REPO, timeout: float | None = None,
                preexec: Callable[[], None] | None = None, check: bool = True) -> Ran:
    """Run ``argv`` (output captured as text) and time it, wall clock.

    ``env`` defaults to :func:`child_env`. With ``check`` a failure raises
    ``RuntimeError`` with the end of its standard error.

    Examples
    --------
    >>> ran = run_process([sys.executable, "-c", "print('[1, 2]')"])
    >>> ran.returncode, ran.last_json(), ran.seconds > 0
    (0, [1, 2], True)
    """
    start = time.perf_counter()
    done = subprocess.run(list(argv), env=dict(env) if env is not None else child_env(), cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=preexec)
    ran = Ran(time.perf_counter() - start, done.returncode, done.stdout, done.stderr)
    if check and done.returncode:
        raise RuntimeError(f"{' '.join(map(str, argv))[:200]} failed ({done.returncode}):\n"
                           f"{done.stderr[-3000:]}")
    return ran


def run_python(*args: str | Path, **options: Any) -> Ran:
    """:func:`run_process` of this interpreter; ``args``: ``"-c", code``, a script, ``"-m"``..."""
    return run_process([sys.executable, *map(str, args)], **options)


# --------------------------------------------------------------------------- the results


def save_results(name: str, data: Any, results: Path = RESULTS) -> Path:
    """Save a measuring command's results as ``results/<name>.json``, then render the report
    from every results file (``python -m benchmarks.render``, a child process: the renderer
    imports the measuring modules, not the other way round). The file saved."""
    path = results / f"{name}.json"
    path.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    print(run_python("-m", "benchmarks.render").stdout, end="")
    return path
