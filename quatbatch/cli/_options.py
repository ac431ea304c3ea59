"""The options several commands share, and the argparse types that read numbers and orders.

A command module names the groups it takes in its ``OPTIONS`` (:func:`common`,
:func:`batch`, :func:`writes`, :func:`cluster`, :func:`gltf_out`,
:func:`scene`): each is a function that makes a fresh argparse parent, so
that every :func:`quatbatch.cli._parser.build_parser` gets its own.

Every number option is read with the rule of the library function it feeds
(:func:`library_rule`; ``--fps``, ``--scale``, ``--precision``, ``--shell``
with :func:`quatbatch._validate.positive_number`, ``--tolerance`` and
``--weights-tolerance`` with :func:`~quatbatch._validate.nonnegative_number`):
the check runs at parse time and its error becomes argparse's one-line usage
error; the per-file functions do not check again.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any, Literal

from quatbatch import _validate

#: The help of the per-file commands' positional FILE...
INPUTS_HELP = "files, folders or glob patterns"
#: The help of ``--force`` (every command that writes files has it).
FORCE_HELP = "replace existing outputs (a replaced file keeps its permissions)"


# --------------------------------------------------------------------------- types


def rotation_order(text: str) -> str:
    """An argparse type: a BVH rotation order such as ``ZXY`` (upper-cased)."""
    s = text.upper()
    if len(s) != 3 or any(a not in "XYZ" for a in s) or s[0] == s[1] or s[1] == s[2]:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a rotation order (three of X, Y, Z, consecutive axes different, "
            "such as ZYX or ZXY)"
        )
    return s


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def library_rule(rule: Callable[[float], object], need: str) -> Callable[[str], float]:
    """An argparse type: a number that `rule`, the library's own check, accepts.

    `rule` raises TypeError or ValueError for a value the library refuses;
    the user reads ``'TEXT' is not NEED`` (argparse adds the option and the
    exit status 2), before any file is touched.

    Examples
    --------
    >>> import argparse
    >>> def rule(x):
    ...     if not x > 0:
    ...         raise ValueError(f"Expected `x` to be > 0, got {x!r}.")
    >>> parse = library_rule(rule, "a positive number")
    >>> parse("0.5")
    0.5
    >>> parse("-1")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: '-1' is not a positive number
    >>> parse("one")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: 'one' is not a number
    """

    def parse(text: str) -> float:
        x = _float(text)
        try:
            rule(x)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"{text!r} is not {need}") from None
        return x

    return parse


def positive(name: str) -> Callable[[str], float]:
    """An argparse type: what the library accepts as `name`, a positive finite number."""
    return library_rule(lambda x: _validate.positive_number(x, name), "a positive number")


def nonnegative(name: str) -> Callable[[str], float]:
    """An argparse type: what the library accepts as `name`, a finite number >= 0."""
    return library_rule(lambda x: _validate.nonnegative_number(x, name), "a number >= 0")


# --------------------------------------------------------------------------- shared groups


def common() -> argparse.ArgumentParser:
    """``--debug``: every command."""
    group = argparse.ArgumentParser(add_help=False)
    group.add_argument("--debug", action="store_true", help="print tracebacks on errors")
    return group


def batch() -> argparse.ArgumentParser:
    """The per-file commands: ``--allow-outside-paths``, ``--jobs``, ``--progress`` (and common)."""
    group = argparse.ArgumentParser(add_help=False, parents=[common()])
    group.add_argument(
        "--allow-outside-paths",
        action="store_true",
        help="glTF: read buffer and image URIs that lead outside the file's folder "
        "(refused by default; use only for trusted asset libraries)",
    )
    group.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=None,
        metavar="N",
        help="spread the files over N processes (0: one per CPU; default 1)",
    )
    group.add_argument(
        "--progress",
        action="store_true",
        help="draw the progress bar on stderr even when it is not a terminal",
    )
    return group


def writes() -> argparse.ArgumentParser:
    """The commands that write one file per input: ``-o`` (required), ``--force`` (and batch)."""
    group = argparse.ArgumentParser(add_help=False, parents=[batch()])
    group.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="output file (one input file) or folder (several, or a folder); missing "
        "folders are created",
    )
    group.add_argument("--force", "-f", action="store_true", help=FORCE_HELP)
    return group


def cluster() -> argparse.ArgumentParser:
    """``--scheduler`` or ``--dask``: the files on the workers of a Dask cluster."""
    group = argparse.ArgumentParser(add_help=False)
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="spread the files over the workers of the running Dask cluster at ADDRESS "
        "(e.g. tcp://10.0.0.5:8786); the workers must see the files at the same absolute "
        "paths and have quatbatch installed; --jobs is ignored (with a note)",
    )
    where.add_argument(
        "--dask",
        action="store_true",
        help="spread the files over a local Dask cluster started for the run: --jobs "
        "worker processes (default 2) of one thread each, closed at the end",
    )
    return group


def gltf_out() -> argparse.ArgumentParser:
    """``--quantize``: how a written glTF stores its rotation keys."""
    group = argparse.ArgumentParser(add_help=False)
    group.add_argument(
        "--quantize",
        choices=["int16", "int8"],
        help="store glTF rotation keys as normalized integers",
    )
    return group


#: ``--meshopt`` choices and the writers' ``compression=`` for each.
MESHOPT: dict[str, Literal["meshopt", "meshopt-khr"]] = {"ext": "meshopt", "khr": "meshopt-khr"}


def meshopt() -> argparse.ArgumentParser:
    """``--meshopt [ext|khr]``: a written glTF's key data compressed with meshoptimizer."""
    group = argparse.ArgumentParser(add_help=False)
    group.add_argument(
        "--meshopt",
        nargs="?",
        const="ext",
        choices=sorted(MESHOPT),
        help="compress the written key data losslessly with meshoptimizer: ext (default) as "
        "EXT_meshopt_compression, khr as KHR_meshopt_compression (smaller; fewer readers "
        "yet); needs quatbatch[meshopt]",
    )
    return group


def compression(opts: dict[str, Any]) -> Literal["meshopt", "meshopt-khr"] | None:
    """The writers' ``compression=`` for the parsed ``--meshopt`` (None without it)."""
    choice = opts.get("meshopt")
    return MESHOPT[choice] if choice is not None else None


def scene() -> argparse.ArgumentParser:
    """BVH to glTF: ``--no-bones``, ``--scale``."""
    group = argparse.ArgumentParser(add_help=False)
    group.add_argument(
        "--no-bones",
        dest="bones",
        action="store_false",
        help="BVH to glTF: no stick-figure bone meshes, only the nodes",
    )
    group.add_argument("--scale", type=positive("scale"), default=1.0, metavar="S",
                       help="multiply offsets and positions by S (e.g. 0.01 for a BVH in cm to "
                            "a glTF in m); default 1")  # fmt: skip
    return group
