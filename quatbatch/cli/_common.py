"""Shared pieces of the command line: names, number formats, the table, the input kind."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

PROG = "quatbatch"
SUFFIXES = (".bvh", ".glb", ".gltf")
GLTF_SUFFIXES = (".glb", ".gltf")


class CliError(Exception):
    """A problem with the user's input or files, reported as one line (no traceback)."""


# --------------------------------------------------------------------------- small helpers


def fmt_int(n: int) -> str:
    return f"{n:,}"


def fmt_num(x: float, digits: int = 6) -> str:
    return f"{x:.{digits}g}"


def fmt_seconds(x: float) -> str:
    return f"{x:.4g} s"


def table(header: Sequence[str], rows: Sequence[Sequence[Any]], indent: str = "  ") -> list[str]:
    """Plain text columns: text left-aligned, numbers right-aligned."""
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    numeric = [
        all(isinstance(r[i], (int, float, np.integer, np.floating)) for r in rows) and bool(rows)
        for i in range(len(header))
    ]
    out = []
    for r in cells:
        parts = [c.rjust(w) if num else c.ljust(w) for c, w, num in zip(r, widths, numeric)]
        out.append((indent + "  ".join(parts)).rstrip())
    return out


def kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix in GLTF_SUFFIXES:
        return "gltf"
    raise CliError(
        f"{path}: unknown format {suffix or '(no suffix)'!r} (expected .gltf, .glb or .bvh)"
    )
