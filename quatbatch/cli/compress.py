"""``quatbatch compress``: keyframe compression under an object-space error bound."""

from __future__ import annotations

from pathlib import Path


def compress(src: Path, dst: Path, opts: dict) -> list[str]:
    """Compress one file (:func:`quatbatch.compress.command.compress_file`); lines to print."""
    from quatbatch.compress.command import compress_file  # imported when the command runs

    return compress_file(src, dst, opts)
