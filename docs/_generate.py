"""Pages written from the code at each build (``conf.py`` calls :func:`write_all`).

Nothing here is copied by hand: the API pages list ``quatbatch.__all__`` (the
names ``quatbatch/__init__.pyi`` declares) grouped by home module, and each
entry point's ``__all__``; the CLI page is the argparse parser's own ``--help``
of every command. A function added to the stub appears on the next build.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import ClassVar

import quatbatch

DOCS = Path(__file__).resolve().parent
API = DOCS / "api"

#: The entry points beside the top-level functions: module -> page title.
ENTRY_POINTS = {
    "quatbatch.io.gltf": "glTF 2.0 files (quatbatch.io.gltf)",
    "quatbatch.io.bvh": "BVH files (quatbatch.io.bvh)",
    "quatbatch.compress": "Compression (quatbatch.compress)",
}


def _title(text: str, mark: str = "=") -> list[str]:
    return [text, mark * len(text), ""]


def _autosummary(module: str, names: list[str]) -> list[str]:
    lines = [f".. currentmodule:: {module}", "", ".. autosummary::", "   :toctree: generated", ""]
    return lines + [f"   {name}" for name in names] + [""]


def _first_line(module: str) -> str:
    doc = importlib.import_module(module).__doc__ or module
    return doc.strip().splitlines()[0].rstrip(".")


def functions_page() -> str:
    """Every public function, one section per home module, in ``__all__``'s order."""
    by_home: dict[str, list[str]] = {}
    for name in quatbatch.__all__:
        home = getattr(quatbatch, name).__module__
        by_home.setdefault(home, []).append(name)
    lines = [*_title("Functions"), "All importable from ``quatbatch``.", ""]
    for home, names in sorted(by_home.items()):
        lines += _title(f"{_first_line(home)} ({home})", "-")
        lines += _autosummary("quatbatch", names)
    return "\n".join(lines)


def entry_point_page(module: str, title: str) -> str:
    names = list(importlib.import_module(module).__all__)
    lines = [*_title(title), f".. automodule:: {module}", "   :no-members:", ""]
    return "\n".join(lines + _autosummary(module, names))


def dask_page() -> str:
    """The Dask wing: its package docstring and modules (it has no functions of its own)."""
    import quatbatch.dask as wing

    lines = [*_title("Dask arrays (quatbatch.dask)"), ".. automodule:: quatbatch.dask",
             "   :no-members:", ""]
    return "\n".join(lines + _autosummary("quatbatch.dask", list(wing.__all__)))


def cli_page() -> str:
    """``quatbatch --help`` and each command's ``--help``, from the parser itself."""
    from quatbatch.cli._parser import build_parser

    os.environ["COLUMNS"] = "100"  # argparse wraps to this width: the same page on any terminal
    parser = build_parser()
    lines = [*_title("Command-line reference"),
             "Generated from the argparse parser at build time: each block is the command's "
             "``--help``.", ""]
    sections = [("quatbatch", parser)]
    for action in parser._subparsers._group_actions:  # the one sub-parsers action
        sections += [(f"quatbatch {name}", sub) for name, sub in action.choices.items()]
    for name, sub in sections:
        lines += [f".. _cli-{name.replace(' ', '-')}:", "", *_title(name, "-")]
        lines += [".. code-block:: text", ""]
        lines += [f"   {row}".rstrip() for row in sub.format_help().splitlines()] + [""]
    return "\n".join(lines)


def _write(path: Path, text: str) -> None:
    """Write only what changed, so that Sphinx rebuilds only what changed."""
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def write_all() -> None:
    _write(API / "functions.rst", functions_page())
    for module, title in ENTRY_POINTS.items():
        _write(API / f"{module.rsplit('.', 1)[-1]}.rst", entry_point_page(module, title))
    _write(API / "dask.rst", dask_page())
    _write(DOCS / "cli.rst", cli_page())


class GalleryArgv:
    """The command line each gallery example runs with (sphinx-gallery's ``reset_argv``).

    A class, not a function, so that Sphinx can pickle the configuration. The
    files an example writes go under ``docs/_build``, never into ``examples/``,
    and the out-of-core example converts 1e7 rows instead of its default 2e8
    (the same code path; its stores would otherwise take ~5 GB of temporary disk).
    """

    ARGS: ClassVar[dict[str, list[str]]] = {
        "euler_vs_slerp.py": ["--out", "../docs/_build/euler_vs_slerp.png"],  # (cwd: examples/)
        "out_of_core.py": ["--rows", "1e7", "--in-memory-rows", "1e6"],
    }

    def __repr__(self) -> str:
        return "GalleryArgv"

    def __call__(self, gallery_conf: dict, script_vars: dict) -> list[str]:
        return list(self.ARGS.get(Path(script_vars["src_file"]).name, []))
