"""The table of commands: the parser, the dispatcher and the help all read it.

Each command is one module that declares ``HELP`` (its one line, also the
description of its ``--help``), ``EPILOG`` (the rest of its ``--help``: what
it does, examples), ``OPTIONS`` (the shared option groups it takes, from
:mod:`quatbatch.cli._options`), ``add_arguments(parser)`` (its own options)
and ``run(args) -> exit status``. Adding a command is its module and one line
here; ``quatbatch --help`` lists the commands in this order.
"""

from __future__ import annotations

from types import ModuleType

from quatbatch.cli import compile as compile_command
from quatbatch.cli import compress, convert, demo, info, reduce, resample

#: Every command: its name -> its module.
COMMANDS: dict[str, ModuleType] = {
    "info": info,
    "resample": resample,
    "reduce": reduce,
    "convert": convert,
    "compress": compress,
    "demo": demo,
    "compile": compile_command,
}
