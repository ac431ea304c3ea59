"""Shared pieces of the command line: names, formats, the one-line error, small helpers."""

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


def _fmt_int(n: int) -> str:
    return f"{n:,}"


def _fmt_num(x: float, digits: int = 6) -> str:
    return f"{x:.{digits}g}"


def _fmt_seconds(x: float) -> str:
    return f"{x:.4g} s"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], indent: str = "  ") -> list[str]:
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


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix in GLTF_SUFFIXES:
        return "gltf"
    raise CliError(
        f"{path}: unknown format {suffix or '(no suffix)'!r} (expected .gltf, .glb or .bvh)"
    )


def _reduced(
    times: np.ndarray, values: np.ndarray, tolerance: float, quantize: str | None
) -> tuple[np.ndarray, float]:
    """Kept key indices for a LINEAR rotation track, and the max error in degrees.

    The keys are checked as a reader decodes them from the glTF file: float32
    times, and float32 or normalized-integer values (``quantize``); the error is
    measured the same way, at every original key time.
    """
    import quatbatch as qb
    from quatbatch.storage import as_stored

    storage = quantize or "float32"
    idx = qb.reduce_keys(times, values, tolerance, degrees=True, storage=storage)
    stored_times = np.asarray(times, dtype=np.float32).astype(np.float64)
    back = qb.sample(stored_times[idx], as_stored(np.asarray(values)[idx], storage), times)
    return idx, _max_angle_deg(back, qb.normalize(values))


def _max_angle_deg(p: np.ndarray, q: np.ndarray) -> float:
    import quatbatch as qb

    if p.size == 0:
        return 0.0
    return float(np.degrees(np.max(qb.angle_between(p, q))))


def _check_fps(fps: Any) -> float:
    if fps is None:
        raise CliError("--fps is required")
    if not (np.isfinite(fps) and fps > 0):
        raise CliError(f"--fps must be a positive number, got {fps}")
    return float(fps)
