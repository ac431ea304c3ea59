"""The argument parser of the ``quatbatch`` command: one sub-parser per entry of the table."""

from __future__ import annotations

import argparse
from typing import NoReturn

from quatbatch.cli._commands import COMMANDS
from quatbatch.cli._common import PROG


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``quatbatch CMD: error: ... (see --help)``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``quatbatch`` command (one sub-parser per command).

    Each command of :data:`quatbatch.cli._commands.COMMANDS` gets its
    sub-parser from its module: ``HELP`` (the line ``quatbatch --help`` lists
    and the description), ``EPILOG``, the shared groups of ``OPTIONS``, then
    its ``add_arguments``.
    """
    from quatbatch import __version__

    parser = _Parser(
        prog=PROG,
        description="Batch quaternion tools for animation files (glTF 2.0 and BVH).",
        formatter_class=_Formatter,
        epilog="examples:\n"
        "  quatbatch info walk.bvh scenes/\n"
        "  quatbatch resample walk.bvh --fps 30 -o walk30.bvh\n"
        "  quatbatch reduce anims/ --tolerance 0.5 -o reduced/ --jobs 2\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --scheduler tcp://10.0.0.5:8786\n"
        "  quatbatch convert walk.bvh walk.glb\n"
        "  quatbatch demo\n"
        "  quatbatch compile --jobs 2\n"
        "run 'quatbatch COMMAND --help' for the options of each command",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.HELP, description=command.HELP,
                           epilog=command.EPILOG, formatter_class=_Formatter,
                           parents=[group() for group in command.OPTIONS])  # fmt: skip
        command.add_arguments(p)
    return parser
