"""What every per-file command does with its files: expand, plan, run, on processes or Dask."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quatbatch.cli._common import PROG
from quatbatch.cli._files import expand, plan
from quatbatch.cli._runner import PerFile, Result, Task, dask_client, run

#: Parsed options that steer the run itself; the rest reach the per-file function.
_RUN_OPTIONS = ("command", "inputs", "output", "force", "jobs", "progress", "debug",
                "scheduler", "dask")  # fmt: skip


def file_options(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed options the per-file function reads (``fps``, ``precision``, ...)."""
    return {k: v for k, v in vars(args).items() if k not in _RUN_OPTIONS}


def describe_each(args: argparse.Namespace, work: PerFile) -> int:
    """Run `work` on every input (no output: ``dst`` is None); the exit status."""
    options = file_options(args)
    items: list[Task | Result] = [
        x if isinstance(x, Result) else Task(args.command, str(x[0]), None, options, work)
        for x in expand(args.inputs)
    ]
    return run(items, args)


def write_each(
    args: argparse.Namespace,
    work: PerFile,
    suffix_for: Callable[[Path, str | None], str],
    inputs: list[str],
    output: str,
) -> int:
    """Run `work` on every input, each with its output under `output`; the exit status.

    ``--scheduler`` / ``--dask`` run the files on Dask workers
    (:func:`quatbatch.cli._runner.dask_client`), else ``--jobs`` processes.
    """
    if args.scheduler is not None and args.jobs is not None:
        print(
            f"{PROG}: note: --jobs is ignored with --scheduler (the cluster's workers "
            "set the parallelism)",
            file=sys.stderr,
        )
    options = file_options(args)
    with dask_client(args) as dask:
        items = plan(args.command, work, expand(inputs), output, suffix_for, options, args.force)
        return run(items, args, dask)
