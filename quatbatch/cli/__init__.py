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

The modules: one per command (``info``, ``resample``, ``reduce``,
``convert``, ``compress``, ``demo`` with ``demo_data`` for its walk,
``compile``), each declaring its help, its options and its ``run``;
``_commands`` (the table of them, which the parser, the dispatcher below and
the help read), ``_parser`` (the parser built from the table), ``_options``
(the option groups several commands share, and the argparse types),
``_batch`` (what the per-file commands do with their files), ``_files``
(inputs and outputs), ``_runner`` (the ways of running the per-file tasks).
The domain work is the library's (:mod:`quatbatch.io.skeleton`,
:mod:`quatbatch.io.bvh`, :mod:`quatbatch.io.gltf`, :mod:`quatbatch.tracks`,
:mod:`quatbatch.compress`), and so are the rules of the options that feed it
(``--precision`` and ``--shell`` are read with ``compress``'s own check).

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
import sys
import traceback
from collections.abc import Sequence

from quatbatch.cli._commands import COMMANDS
from quatbatch.cli._common import GLTF_SUFFIXES, PROG, SUFFIXES, CliError
from quatbatch.cli._parser import build_parser
from quatbatch.cli._runner import Progress, Result, Task, one_line

__all__ = [
    "COMMANDS",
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 1 a file failed, 2 usage)."""
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.command is None:
        parser.print_help()
        return 2
    try:
        status: int = COMMANDS[args.command].run(args)
        return status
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
