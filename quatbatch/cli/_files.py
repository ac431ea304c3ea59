"""Inputs and outputs: expanding files, folders and globs; planning outputs; ``--force``."""

from __future__ import annotations

import glob
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from quatbatch.cli._common import SUFFIXES, CliError, kind
from quatbatch.cli._runner import PerFile, Result, Task, one_line


def expand(patterns: Sequence[str]) -> list[tuple[Path, Path | None] | Result]:
    """Files from paths, folders (recursive) and globs; a Result for each pattern that fails.

    Each file comes with the folder it was found in (None for a file named
    directly), so that outputs can keep the relative layout.
    """
    out: list[tuple[Path, Path | None] | Result] = []
    seen: set[Path] = set()

    def add(f: Path, base: Path | None) -> None:
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            out.append((f, base))

    def folder(d: Path) -> int:
        files = sorted(f for f in d.rglob("*") if f.suffix.lower() in SUFFIXES and f.is_file())
        for f in files:
            add(f, d)
        return len(files)

    for pat in patterns:
        p = Path(pat)
        if p.is_dir():
            if not folder(p):
                out.append(Result(pat, error=f"{pat}: no .gltf, .glb or .bvh file in this folder"))
        elif p.exists():
            add(p, None)
        elif glob.has_magic(pat):
            matches = sorted(glob.glob(pat, recursive=True))
            found = 0
            for m in matches:
                mp = Path(m)
                if mp.is_dir():
                    found += folder(mp)
                elif mp.suffix.lower() in SUFFIXES:
                    add(mp, None)
                    found += 1
            if not found:
                out.append(Result(pat, error=f"{pat}: no .gltf, .glb or .bvh file matches"))
        else:
            out.append(Result(pat, error=f"{pat}: no such file or folder"))
    return out


def plan(
    command: str,
    work: PerFile,
    inputs: list[tuple[Path, Path | None] | Result],
    output: str,
    suffix_for: Callable[[Path, str | None], str],
    options: dict[str, Any],
    force: bool,
) -> list[Task | Result]:
    """Pair each input with its output path (a Task of `work`); per-file problems become failed
    Results."""
    files = [x for x in inputs if not isinstance(x, Result)]
    out = Path(output)
    if not files:  # nothing to write: only the failures to report
        return [x for x in inputs if isinstance(x, Result)]
    single = len(inputs) == 1 and files[0][1] is None
    to_file = single and not out.is_dir() and out.suffix.lower() in SUFFIXES
    if not to_file and out.exists() and not out.is_dir():
        raise CliError(f"-o {output}: not a folder (several inputs need an output folder)")
    if not to_file and out.suffix.lower() in SUFFIXES and not out.exists():
        raise CliError(
            f"-o {output}: with several inputs (or a folder) -o must be a folder, not a "
            f"{out.suffix} file"
        )
    items: list[Task | Result] = []
    targets: dict[Path, str] = {}
    for x in inputs:
        if isinstance(x, Result):
            items.append(x)
            continue
        src, base = x
        try:
            if to_file:
                suffix = suffix_for(src, out.suffix.lower())
                dst = out
            else:
                suffix = suffix_for(src, None)
                rel = src.relative_to(base) if base is not None else Path(src.name)
                dst = out / rel.with_suffix(suffix)
            key = dst.resolve()
            if key == src.resolve():
                raise CliError(f"{src}: the output is the input file itself")
            if key in targets:
                raise CliError(f"{src}: the output {dst} is also that of {targets[key]}")
            if dst.exists() and not force:
                raise CliError(f"{dst} exists (use --force to replace it)")
            targets[key] = str(src)
            dst.parent.mkdir(parents=True, exist_ok=True)
            items.append(Task(command, str(src), str(dst), options, work))
        except CliError as exc:
            items.append(Result(str(src), error=str(exc)))
        except OSError as exc:
            items.append(Result(str(src), error=one_line(exc, str(src))))
    return items


def suffix_same(src: Path, requested: str | None) -> str:
    fmt = kind(src)
    suffix = src.suffix.lower()
    if requested is not None and kind(Path("x" + requested)) != fmt:
        raise CliError(f"{src}: resample keeps the format ({suffix}); use convert to change it")
    return requested or suffix  # .gltf <-> .glb: the container changes, the content not


def suffix_reduce(src: Path, requested: str | None) -> str:
    fmt = kind(src)
    if fmt == "gltf":
        return suffix_same(src, requested)
    if requested == ".bvh":
        raise CliError(
            f"{src}: a BVH file stores every frame at one fixed rate, so reduced keys cannot "
            "be written as BVH; give -o a .glb or .gltf file (or a folder: .glb)"
        )
    return requested or ".glb"


def suffix_convert(to: str | None, order: str | None) -> Callable[[Path, str | None], str]:
    def suffix(src: Path, requested: str | None) -> str:
        fmt = kind(src)
        want = requested or (f".{to}" if to else None)
        if want is None:
            want = ".bvh" if fmt == "gltf" or order else ".glb"
        return want

    return suffix
