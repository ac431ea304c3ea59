"""``quatbatch compile``: every kernel into Numba's cache now (:mod:`quatbatch.compile`).

:mod:`quatbatch.compile` is loaded by name, not imported: its plan runs every
command, so it sits above the command line. Its ``add_arguments`` and ``run``
are the command's.
"""

from __future__ import annotations

import argparse
import importlib
from types import ModuleType

from quatbatch.cli import _options

HELP = "Compile every kernel into Numba's cache now (for images and workers)."
EPILOG = (
    "Compiles every kernel for float32 and float64, serial and parallel, so that a\n"
    "new process calls them without compiling (a container build step, or a shared\n"
    "NUMBA_CACHE_DIR for Dask workers); prints where the cache is and its size.\n\n"
    "examples:\n  quatbatch compile\n  quatbatch compile --jobs 2\n"
    "  NUMBA_CACHE_DIR=/opt/numba-cache quatbatch compile"
)
OPTIONS = (_options.common,)


def _library() -> ModuleType:
    return importlib.import_module("quatbatch.compile")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch compile`` besides :data:`OPTIONS`: the library's own."""
    _library().add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Compile every kernel (:func:`quatbatch.compile.run`); the exit status."""
    status: int = _library().run(args)
    return status
