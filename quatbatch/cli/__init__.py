"""The ``quatbatch`` command: inspect, resample, reduce and convert glTF and BVH animations.

Commands (``quatbatch COMMAND --help`` explains each, with an example):

* ``info FILE...``: a table per file (animations and channels, or joints),
  key counts, duration, frame rate, interpolation, rotation orders.
* ``resample FILE... --fps F -o OUT``: bake every channel to F frames per second.
* ``reduce FILE... --tolerance DEG -o OUT``: keyframe reduction of the rotation
  channels with an error bound, and the error measured afterwards.
* ``convert IN OUT``: BVH to glTF/GLB, glTF to BVH, BVH to BVH in another
  rotation order.
* ``bench``: the benchmark report (in a source checkout).
* ``demo``: the main job, on built-in data (see :mod:`quatbatch.demo`).

Inputs may be files, folders (searched recursively for ``*.gltf``, ``*.glb``,
``*.bvh``) and glob patterns. ``-o`` is a file for a single input file, a folder
otherwise (created when missing; files found in an input folder keep their
relative path under it). A file that fails is reported on stderr in one line
(``--debug`` adds the traceback) and the others go on; the exit status is 0
when every file succeeded, 1 when any failed, 2 for a usage error. Outputs are
written to a temporary name and renamed into place, so a failure never leaves
a partial file, and an existing output is only replaced with ``--force``.
``--jobs N`` spreads the files over N processes; a progress bar is drawn on
stderr for work that takes more than a moment when stderr is a terminal (or
always, with ``--progress``).

``resample``, ``reduce`` and ``convert`` can also spread the files over the
workers of a Dask cluster: ``--scheduler ADDRESS`` connects to a running one
(its workers must see the same files, by the same absolute paths, and have
quatbatch installed; ``--jobs`` is then ignored, with a note), ``--dask``
starts a local one for the run (``--jobs`` worker processes, default 2, one
thread each) and closes it at the end. Each file is one task running the same
per-file function as ``--jobs`` (inside a worker, every kernel runs its serial
twin: the workers are the parallelism), with the same outputs, progress,
reports and exit status. Dask's ``distributed`` package is an optional extra,
imported only when one of these options is given.
"""

from __future__ import annotations

import os
import subprocess
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from quatbatch.cli._common import GLTF_SUFFIXES, PROG, SUFFIXES, CliError
from quatbatch.cli._files import _expand, _plan, _suffix_convert, _suffix_reduce, _suffix_same
from quatbatch.cli._parser import build_parser
from quatbatch.cli._runner import Progress, Result, Task, _dask_client, _one_line, _run

# The per-command table and the resample command, as the Dask tests patch them on the workers.
from quatbatch.cli._runner import _COMMANDS as _COMMANDS  # isort: skip
from quatbatch.cli.bake import _resample as _resample  # isort: skip

__all__ = [
    "GLTF_SUFFIXES",
    "PROG",
    "SUFFIXES",
    "CliError",
    "Progress",
    "Result",
    "Task",
    "build_parser",
    "main",
]


def _benchmarks_root() -> Path | None:
    """The source checkout holding ``benchmarks/report.py`` next to the package, if any."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "benchmarks" / "report.py").is_file() else None


def _bench(extra: list[str]) -> int:
    root = _benchmarks_root()
    if root is None:
        raise CliError(
            "the benchmarks are not installed with the package: they live in benchmarks/ of "
            "a source checkout (git clone, then run 'quatbatch bench' or "
            "'python -m benchmarks.report' there)"
        )
    if extra[:1] == ["--"]:
        extra = extra[1:]
    return subprocess.call([sys.executable, "-m", "benchmarks.report", *extra], cwd=root)


#: The parsed options that reach the per-file functions.
_OPTIONS = (
    "fps", "tolerance", "order", "animation", "quantize", "scale", "bones", "allow_outside_paths",
)  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 1 a file failed, 2 usage)."""
    parser = build_parser()
    args, extra = parser.parse_known_args(list(sys.argv[1:] if argv is None else argv))
    if args.command is None:
        parser.print_help()
        return 2
    if extra and args.command != "bench":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        if args.command == "bench":
            return _bench(extra)
        if args.command == "demo":
            from quatbatch import demo

            return demo.run(args)
        if args.command == "info":
            outside = {"allow_outside_paths": args.allow_outside_paths}
            items: list[Task | Result] = [
                x if isinstance(x, Result) else Task("info", str(x[0]), None, outside)
                for x in _expand(args.inputs)
            ]
            return _run(items, args)
        inputs = list(args.inputs)
        output = args.output
        if args.command == "convert" and output is None:
            if len(inputs) < 2:
                raise CliError("convert needs an output: convert IN OUT (or -o OUT)")
            output = inputs.pop()
        if args.scheduler is not None and args.jobs is not None:
            print(
                f"{PROG}: note: --jobs is ignored with --scheduler (the cluster's workers "
                "set the parallelism)",
                file=sys.stderr,
            )
        options: dict[str, Any] = {k: getattr(args, k, None) for k in _OPTIONS}
        if args.command == "resample":
            suffix = _suffix_same
        elif args.command == "reduce":
            suffix = _suffix_reduce
        else:
            suffix = _suffix_convert(args.to, args.order)
        with _dask_client(args) as dask:
            items = _plan(args.command, _expand(inputs), output, suffix, options, args.force)
            return _run(items, args, dask)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:
        if getattr(args, "debug", False):
            traceback.print_exc()
        print(f"{PROG}: error: {_one_line(exc, '')}", file=sys.stderr)
        return 1
