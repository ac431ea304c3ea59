"""The package's layout: no import cycle, no module over 600 lines, no "lecture" in it.

All read the source only (``ast``, lines, text): nothing is imported. The
imports are those a reader sees, at module level and inside functions,
relative ones resolved; ``from package import name`` depends on the
submodule ``package.name`` when there is one, else on the package. A module
loaded by name at run time (the dispatcher's plug-in load of the Dask wing,
``importlib.import_module(WING)``) is not an import: the core uses no name
of the wing, the wing registers itself. The same holds for the CLI's load of
``quatbatch.compile``, whose plan runs every command and so sits above the CLI.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "quatbatch"
MAX_LINES = 600


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``)."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The quatbatch modules that module ``name`` imports, anywhere in its source."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            targets = []
            for alias in node.names:
                sub = f"{stem}.{alias.name}"
                targets.append(sub if sub in known else stem)
        else:
            continue
        for target in targets:
            while target and target not in known:  # `import quatbatch.io.bvh as x` and the like
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports(name, path, set(mods)) for name, path in mods.items()}


def test_the_import_walker_sees_what_a_reader_sees():
    graph = import_graph()
    # module level, relative: `from ._validate import ...`, `from .kernels import algebra as k`
    assert {"quatbatch._validate", "quatbatch.kernels.algebra"} <= graph["quatbatch.algebra"]
    # inside a package's __init__: `from . import mean, rows, scans`
    assert {"quatbatch.dask.mean", "quatbatch.dask.rows"} <= graph["quatbatch.dask"]
    # two levels up: `from .. import algebra` in quatbatch/dask/rows.py
    assert "quatbatch.algebra" in graph["quatbatch.dask.rows"]
    # the core never imports the Dask wing, and the dispatcher imports nothing of quatbatch
    core = [m for m in graph if not m.startswith(("quatbatch.dask", "quatbatch.cli"))]
    assert not [m for m in core if any(t.startswith("quatbatch.dask") for t in graph[m])]
    assert graph["quatbatch._dispatch"] == set()
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    found = cycles(import_graph())
    assert not found, "import cycles among quatbatch modules:\n" + "\n".join(
        " <-> ".join(c) for c in found
    )


def test_no_module_over_600_lines():
    long = {
        str(path.relative_to(PACKAGE.parent)): n
        for path in modules().values()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def package_files() -> list[Path]:
    """Every file under quatbatch/ that is not a build output (``__pycache__``: bytecode, Numba)."""
    return sorted(
        path
        for path in PACKAGE.rglob("*")
        if path.is_file() and "__pycache__" not in path.relative_to(PACKAGE).parts
    )


def test_no_lecture_in_the_package():
    # The docstrings speak for the library; the README's "Where the lecture is wrong or
    # ambiguous" is the one place for what quatbatch does differently from the lecture.
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{number}: {line.strip()}"
        for path in package_files()
        for number, line in enumerate(
            path.read_bytes().decode("utf-8", errors="replace").splitlines(), 1
        )
        if "lecture" in line.lower()
    ]
    assert not found, "'lecture' in quatbatch/ (say what the library does):\n" + "\n".join(found)
