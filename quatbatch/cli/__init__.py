"""The ``quatbatch`` command: inspect, resample, reduce and convert glTF and BVH animations.

Commands (``quatbatch COMMAND --help`` explains each, with an example):

* ``info FILE...``: a table per file (animations and channels, or joints),
  key counts, duration, frame rate, interpolation, rotation orders.
* ``resample FILE... --fps F -o OUT``: bake every channel to F frames per second.
* ``reduce FILE... --tolerance DEG -o OUT``: keyframe reduction of the rotation
  channels with an error bound, and the error measured afterwards.
* ``convert IN OUT``: BVH to glTF/GLB, glTF to BVH, BVH to BVH in another
  rotation order.
* ``demo``: the main job, on built-in data (see :mod:`quatbatch.cli.demo`).
* ``compress FILE... --precision P --shell D -o OUT``: keyframe compression of
  every channel under an object-space error bound, verified on the written file.
* ``compile``: every kernel into Numba's cache ahead of time
  (:mod:`quatbatch.compile`).

The benchmark report is not a command: it lives in a source checkout's
``benchmarks/`` (``python -m benchmarks.report`` there).

The modules: ``_parser`` (the options), ``_files`` (inputs and outputs),
``_runner`` (the command table and the ways of running the per-file tasks),
one module per command (``info``, ``bake``: resample and reduce, ``convert``,
``demo``, with ``demo_data`` for its walk); the domain work is the library's
(:mod:`quatbatch.io.skeleton`, :mod:`quatbatch.io.bvh`, :mod:`quatbatch.io.gltf`,
:mod:`quatbatch.tracks`).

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

import importlib
import os
import sys
import traceback
from collections.abc import Sequence
from typing import Any

from quatbatch.cli._common import GLTF_SUFFIXES, PROG, SUFFIXES, CliError
from quatbatch.cli._files import expand, plan, suffix_convert, suffix_reduce, suffix_same
from quatbatch.cli._parser import build_parser
from quatbatch.cli._runner import Progress, Result, Task, dask_client, one_line, run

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


#: The parsed options that reach the per-file functions.
_OPTIONS = (
    "fps", "tolerance", "order", "animation", "quantize", "scale", "bones", "allow_outside_paths",
    "precision", "shell", "report", "weights_tolerance",
)  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 1 a file failed, 2 usage)."""
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.command is None:
        parser.print_help()
        return 2
    try:
        if args.command == "demo":
            from quatbatch.cli import demo

            return demo.run(args)
        if args.command == "compile":  # (by name, as in build_parser)
            return importlib.import_module("quatbatch.compile").run(args)
        if args.command == "info":
            outside = {"allow_outside_paths": args.allow_outside_paths}
            items: list[Task | Result] = [
                x if isinstance(x, Result) else Task("info", str(x[0]), None, outside)
                for x in expand(args.inputs)
            ]
            return run(items, args)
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
            suffix = suffix_same
        elif args.command in ("reduce", "compress"):
            suffix = suffix_reduce
        else:
            suffix = suffix_convert(args.to, args.order)
        with dask_client(args) as dask:
            items = plan(args.command, expand(inputs), output, suffix, options, args.force)
            return run(items, args, dask)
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
        print(f"{PROG}: error: {one_line(exc, '')}", file=sys.stderr)
        return 1
