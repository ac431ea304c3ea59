"""The package's layout: no import cycle among quatbatch's modules, no module over 600 lines,
no private name taken from a module of another package, no "lecture" in it. The first two
rules hold for ``benchmarks/`` too (its own modules; what it imports of quatbatch is the
package's business).

All read the source only (``ast``, lines, text): nothing is imported. The
imports are those a reader sees, at module level and inside functions,
relative ones resolved; ``from package import name`` depends on the
submodule ``package.name`` when there is one, else on the package. A module
loaded by name at run time (the dispatcher's plug-in load of the Dask wing,
``importlib.import_module(WING)``) is not an import: the core uses no name
of the wing, the wing registers itself. The same holds for the CLI's load of
``quatbatch.compile``, whose plan runs every command and so sits above the CLI.

A package is a folder of ``quatbatch/`` (the top level, ``kernels``, ``io``,
``io.gltf``, ``compress``...). A private name (``_check_seq``) is its
module's and its package's own business; one another package needs is an
interface and gets a public name. Private *modules* (``_jit``,
``_validate``) are not private names: their public names serve every package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "quatbatch"
BENCHMARKS = PACKAGE.parent / "benchmarks"
MAX_LINES = 600


def modules(root: Path = PACKAGE) -> dict[str, Path]:
    """Every module under ``root`` (a package folder) by dotted name (a package by its
    ``__init__``)."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def import_stem(package: str, node: ast.ImportFrom) -> str:
    """The module a ``from ... import`` names, relative dots resolved against ``package``."""
    if not node.level:
        return node.module or ""
    base = package.split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of ``known`` that module ``name`` imports, anywhere in its source."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            stem = import_stem(package, node)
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


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the modules under the same ``root`` it imports."""
    mods = modules(root)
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


def test_the_import_walker_sees_the_benchmarks():
    graph = import_graph(BENCHMARKS)
    # `from . import cases, harness, peers` and `from benchmarks import cases, peers`
    assert {"benchmarks.harness", "benchmarks.peers"} <= graph["benchmarks.threshold"]
    assert {"benchmarks.cases", "benchmarks.peers"} <= graph["benchmarks.bench_core"]
    # the package is not the benchmarks' business here: only their own modules are nodes
    assert all(m.startswith("benchmarks") for targets in graph.values() for m in targets)


ROOTS = pytest.mark.parametrize("root", [PACKAGE, BENCHMARKS], ids=lambda p: p.name)


@ROOTS
def test_no_import_cycle(root):
    found = cycles(import_graph(root))
    assert not found, f"import cycles among {root.name} modules:\n" + "\n".join(
        " <-> ".join(c) for c in found
    )


@ROOTS
def test_no_module_over_600_lines(root):
    long = {
        str(path.relative_to(root.parent)): n
        for path in modules(root).values()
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
    # The docstrings speak for the library; the README's "Where the lecture is wrong" is the
    # one place for what quatbatch does differently from the lecture.
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{number}: {line.strip()}"
        for path in package_files()
        for number, line in enumerate(
            path.read_bytes().decode("utf-8", errors="replace").splitlines(), 1
        )
        if "lecture" in line.lower()
    ]
    assert not found, "'lecture' in quatbatch/ (say what the library does):\n" + "\n".join(found)


def package_of(name: str, path: Path) -> str:
    """The package (folder) a module belongs to: a package's ``__init__`` is its own folder's."""
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def is_private(name: str) -> bool:
    """A leading underscore, dunders aside (``__version__``, ``__all__`` are for everyone)."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_reaches(name: str, tree: ast.AST, mods: dict[str, Path]) -> list[tuple[int, str, str]]:
    """Where module ``name`` takes a private name of a module in another package.

    Two ways: ``from X import _name`` and ``X._name`` (or ``getattr(X, "_name")``)
    on a local name bound to module ``X`` by an import. A private *module*
    (``from .. import _jit``, ``quatbatch._jit``) is not a private name. Each
    finding is ``(line, private name, module it belongs to)``.
    """
    own = package_of(name, mods[name])
    package = own
    bound: dict[str, str] = {}  # local name -> the quatbatch module it stands for
    found = []

    def crosses(provider: str) -> bool:
        return package_of(provider, mods[provider]) != own

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname and alias.name in mods:
                    bound[alias.asname] = alias.name
                elif not alias.asname and alias.name.partition(".")[0] in mods:
                    bound[alias.name.partition(".")[0]] = alias.name.partition(".")[0]
        elif isinstance(node, ast.ImportFrom):
            stem = import_stem(package, node)
            for alias in node.names:
                sub = f"{stem}.{alias.name}"
                if sub in mods:
                    bound[alias.asname or alias.name] = sub
                elif stem in mods and is_private(alias.name) and crosses(stem):
                    found.append((node.lineno, alias.name, stem))

    def module_of(node: ast.AST) -> str | None:
        """The quatbatch module an expression names (``k``, ``quatbatch.io.gltf``), if any."""
        if isinstance(node, ast.Name):
            return bound.get(node.id)
        if isinstance(node, ast.Attribute):
            outer = module_of(node.value)
            if outer and f"{outer}.{node.attr}" in mods:
                return f"{outer}.{node.attr}"
        return None

    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            target, attr = node.value, node.attr
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "getattr"
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
        ):
            target, attr = node.args[0], node.args[1].value
        else:
            continue
        provider = module_of(target)
        if provider and f"{provider}.{attr}" not in mods and is_private(attr) and crosses(provider):
            found.append((node.lineno, attr, provider))
    return sorted(found)


def test_the_private_name_finder_sees_both_ways_in():
    mods = {
        "quatbatch": Path("quatbatch/__init__.py"),
        "quatbatch.kinematics": Path("quatbatch/kinematics.py"),
        "quatbatch.euler": Path("quatbatch/euler.py"),
        "quatbatch._jit": Path("quatbatch/_jit.py"),
        "quatbatch.compress": Path("quatbatch/compress/__init__.py"),
        "quatbatch.compress.skeleton": Path("quatbatch/compress/skeleton.py"),
        "quatbatch.compress.error": Path("quatbatch/compress/error.py"),
    }
    source = """
from ..kinematics import _parents, topological_order
from .. import _jit, euler as e
from .error import _positive
import quatbatch.kinematics
import quatbatch.euler as qe
from quatbatch import __version__

def f():
    from .. import kinematics
    return kinematics._tree, e._check_seq, qe.euler_to_quat, _jit._cached, e.__doc__

quatbatch.kinematics._depth
getattr(qe, "_step")
"""
    found = private_reaches("quatbatch.compress.skeleton", ast.parse(source), mods)
    assert found == [
        (2, "_parents", "quatbatch.kinematics"),
        (11, "_cached", "quatbatch._jit"),
        (11, "_check_seq", "quatbatch.euler"),
        (11, "_tree", "quatbatch.kinematics"),
        (13, "_depth", "quatbatch.kinematics"),
        (14, "_step", "quatbatch.euler"),
    ]
    # the same names within one package are its own business
    inside = ast.parse("from .euler import _check_seq")
    assert private_reaches("quatbatch.kinematics", inside, mods) == []
    # a package's __init__ is in its own folder: the top level reaching into compress crosses
    across = ast.parse("from .compress.error import _positive")
    assert private_reaches("quatbatch", across, mods) == [
        (1, "_positive", "quatbatch.compress.error")
    ]


def test_no_private_name_taken_from_another_package():
    mods = modules()
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {private} from {provider}"
        for name, path in mods.items()
        for line, private, provider in private_reaches(
            name, ast.parse(path.read_text(encoding="utf-8"), str(path)), mods
        )
    ]
    assert not found, (
        "private names taken from a module in another package (give the name a public one "
        "in the layer it belongs to, or move the code to its users):\n" + "\n".join(found)
    )


#: Where Numba compiling is allowed: the kernels layer, and the module that defines the decorators.
COMPILING = ("quatbatch.kernels", "quatbatch._jit")
#: The modules whose names compile a function: Numba's, and quatbatch's decorators over them.
COMPILERS = ("numba", "quatbatch._jit")
#: Names of those modules that compile what they are applied to (decorators, their factories).
NUMBA_DECORATORS = frozenset(
    {
        "jit", "njit", "row_twins", "serial_kernel", "inline", "vectorize", "guvectorize",
        "cfunc", "stencil", "generated_jit", "jitclass", "intrinsic", "overload",
        "overload_method", "overload_attribute", "register_jitable",
    }
)  # fmt: skip


def is_compiler(module: str) -> bool:
    return any(module == c or module.startswith(c + ".") for c in COMPILERS)


def numba_uses(name: str, tree: ast.AST, mods: dict[str, Path]) -> list[tuple[int, str]]:
    """Where module ``name`` uses a Numba decorator: ``@jit``, ``row_twins(...)``, ``numba.njit``.

    Any use counts (a decorator, a call, ``partial(numba.njit, ...)``): the
    names ``from numba... import`` or ``from quatbatch._jit import`` binds, and
    attributes of a local name bound to one of those modules. Each finding is
    ``(line, the name as written)``.
    """
    package = package_of(name, mods[name])
    names: dict[str, str] = {}  # local name -> the compiling module it comes from
    modules_bound: set[str] = set()  # local names bound to a compiling module
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if is_compiler(alias.name):
                    modules_bound.add(alias.asname or alias.name.partition(".")[0])
        elif isinstance(node, ast.ImportFrom):
            stem = import_stem(package, node)
            for alias in node.names:
                local = alias.asname or alias.name
                if is_compiler(f"{stem}.{alias.name}") and f"{stem}.{alias.name}" in mods:
                    modules_bound.add(local)  # `from .. import _jit`
                elif is_compiler(stem) and alias.name in NUMBA_DECORATORS:
                    names[local] = stem

    def written(node: ast.AST) -> str | None:
        """``jit``, ``numba.njit``, ``_jit.row_twins``: a compiling name, as written; else None."""
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load) and node.id in names:
            return node.id
        if isinstance(node, ast.Attribute) and node.attr in NUMBA_DECORATORS:
            root = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in modules_bound:
                return ast.unparse(node)
        return None

    return sorted({(node.lineno, w) for node in ast.walk(tree) if (w := written(node))})


def test_the_numba_finder_sees_every_way_to_compile():
    mods = {
        "quatbatch": Path("quatbatch/__init__.py"),
        "quatbatch._jit": Path("quatbatch/_jit.py"),
        "quatbatch.compress": Path("quatbatch/compress/__init__.py"),
        "quatbatch.compress.error": Path("quatbatch/compress/error.py"),
    }
    source = """
from functools import partial
from .._jit import jit, row_twins as twins, serial_only, PARALLEL_THRESHOLD
from .. import _jit
import numba
import numba as nb
from numba import njit, vectorize as vec, types

@jit
def a(x): return x

@twins(split=(0, 1))
def b(x): return x

with serial_only():
    c = _jit.serial_kernel(a)

d = partial(numba.njit, cache=True)
e = nb.core.decorators.jit(a)

@njit
@vec(["f8(f8)"])
def f(x): return types.float64(x)

def inline(x): return x  # a local function of that name is no compiler
n = PARALLEL_THRESHOLD + _jit.threads() + inline(1) + numba.config.NUMBA_NUM_THREADS
"""
    found = numba_uses("quatbatch.compress.error", ast.parse(source), mods)
    assert found == [
        (9, "jit"),
        (12, "twins"),
        (16, "_jit.serial_kernel"),
        (18, "numba.njit"),
        (19, "nb.core.decorators.jit"),
        (21, "njit"),
        (22, "vec"),
    ]


def test_no_numba_decorator_outside_the_kernels():
    # The kernels layer holds every compiled function; the layers above validate and call them.
    mods = modules()
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {what}"
        for name, path in mods.items()
        if not any(name == c or name.startswith(c + ".") for c in COMPILING)
        for line, what in numba_uses(name, ast.parse(path.read_text(encoding="utf-8")), mods)
    ]
    assert not found, (
        "Numba decorators outside quatbatch/kernels/ (move the function into the kernels "
        "layer, under a public name, and call it from here):\n" + "\n".join(found)
    )


def skeleton_classes(tree: ast.AST) -> list[tuple[int, str]]:
    """The classes a module defines (at any depth) whose name ends in ``Skeleton``, any case."""
    return sorted(
        (node.lineno, node.name)
        for node in ast.walk(tree)
        if isinstance(node, ast.ClassDef) and node.name.lower().endswith("skeleton")
    )


def test_the_skeleton_class_finder_sees_every_spelling():
    source = """
class Skeleton: ...
class _Skeleton: ...
class BvhSkeleton: ...
def f():
    class inner_skeleton: ...
class SkeletonStats: ...
class Joints: ...
"""
    assert skeleton_classes(ast.parse(source)) == [
        (2, "Skeleton"),
        (3, "_Skeleton"),
        (4, "BvhSkeleton"),
        (6, "inner_skeleton"),
    ]


def test_one_skeleton_class():
    # One skeleton model (quatbatch.skeleton.Skeleton) for BVH, glTF scenes, kinematics and
    # compression: a second one is a second hierarchy to keep in step.
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {name}"
        for path in modules().values()
        for line, name in skeleton_classes(ast.parse(path.read_text(encoding="utf-8")))
    ]
    assert len(found) == 1 and found[0].startswith("quatbatch/skeleton.py:"), (
        "exactly one skeleton class, quatbatch/skeleton.py's Skeleton, expected:\n"
        + "\n".join(found)
    )


#: The floors, bottom up; a module imports only from its own floor and those below. The
#: pipelines over skeletons and animations (the BVH <-> glTF bridges, reduce-and-measure,
#: compression) sit above the file formats and the core (which holds the one Skeleton), and
#: below the command line (and ``quatbatch.compile``, whose plan runs every command).
FLOORS = ("core", "formats", "pipelines", "cli")
PIPELINES = ("quatbatch.io.animation", "quatbatch.io.skeleton", "quatbatch.compress")
COMMAND_LINE = ("quatbatch.cli", "quatbatch.compile", "quatbatch.__main__")


def floor_of(name: str) -> int:
    def under(prefixes: tuple[str, ...]) -> bool:
        return any(name == p or name.startswith(p + ".") for p in prefixes)

    if under(COMMAND_LINE):
        return FLOORS.index("cli")
    if under(PIPELINES):
        return FLOORS.index("pipelines")
    if under(("quatbatch.io",)):
        return FLOORS.index("formats")
    return FLOORS.index("core")


def imports_from_above(graph: dict[str, set[str]]) -> list[str]:
    """Each import of a module on a higher floor, as ``"importer -> imported"``."""
    return sorted(
        f"{m} -> {t}" for m, targets in graph.items() for t in targets if floor_of(t) > floor_of(m)
    )


def test_the_floor_finder_sees_each_floor():
    graph = {
        "quatbatch.skeleton": {"quatbatch.kinematics"},
        "quatbatch.kinematics": {"quatbatch.io.gltf.model"},  # core -> formats
        "quatbatch.io.bvh.model": {"quatbatch.skeleton", "quatbatch.io.skeleton"},  # -> pipelines
        "quatbatch.io.skeleton": {"quatbatch.io.bvh.model", "quatbatch.compress.api"},
        "quatbatch.compress.api": {"quatbatch.io.animation", "quatbatch.cli._files"},  # -> cli
        "quatbatch.compile": {"quatbatch.cli", "quatbatch.compress"},
    }
    assert imports_from_above(graph) == [
        "quatbatch.compress.api -> quatbatch.cli._files",
        "quatbatch.io.bvh.model -> quatbatch.io.skeleton",
        "quatbatch.kinematics -> quatbatch.io.gltf.model",
    ]


def test_each_floor_imports_only_from_below():
    found = imports_from_above(import_graph())
    assert not found, "imports from a higher floor (" + " < ".join(FLOORS) + "):\n" + "\n".join(
        found
    )


# --------------------------------------------------------------------------- the layout map (docs)

MAP = PACKAGE.parent / "docs" / "internals.md"  # the documentation's "How it is built"


def mapped_modules(text: str) -> list[str]:
    """The modules the "How it is built" page's first block lists, in its order, by dotted name
    (``quatbatch/x/__init__.py`` as ``quatbatch.x``; the stub ``__init__.pyi`` is not a module)."""
    section = text.split("How it is built\n", 1)[1]
    block = section.split("```\n", 2)[1]
    names = []
    for line in block.splitlines():
        path = line.split(" ", 1)[0]
        if path.startswith("quatbatch/") and path.endswith(".py"):
            parts = Path(path).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def out_of_order(listed: list[str], graph: dict[str, set[str]]) -> list[str]:
    """Each module listed before one it imports, as ``"importer -> imported"``."""
    position = {name: i for i, name in enumerate(listed)}
    return sorted(
        f"{m} -> {t}"
        for m, targets in graph.items()
        for t in targets
        if m in position and t in position and position[t] > position[m]
    )


def test_the_map_reader_sees_order_and_gaps():
    text = (
        "intro\n## How it is built\n\ntext\n```\nquatbatch/a.py  the a\nquatbatch/b/__init__.py"
        "  b\nquatbatch/__init__.pyi  stub\n  quatbatch/c.py continued line\ntests/  t\n```\n"
    )
    assert mapped_modules(text) == ["quatbatch.a", "quatbatch.b"]
    graph = {"quatbatch.a": {"quatbatch.b"}, "quatbatch.b": set()}
    assert out_of_order(["quatbatch.a", "quatbatch.b"], graph) == ["quatbatch.a -> quatbatch.b"]
    assert out_of_order(["quatbatch.b", "quatbatch.a"], graph) == []


def test_the_layout_map_lists_every_module_once_in_dependency_order():
    listed = mapped_modules(MAP.read_text(encoding="utf-8"))
    graph = import_graph()
    doubles = sorted({m for m in listed if listed.count(m) > 1})
    assert not doubles, f"listed twice in docs/internals.md: {doubles}"
    assert sorted(set(graph) - set(listed)) == [], "modules missing from docs/internals.md's map"
    assert sorted(set(listed) - set(graph)) == [], "docs/internals.md lists missing modules"
    found = out_of_order(listed, graph)
    assert not found, "docs/internals.md lists a module above one it imports:\n" + "\n".join(found)
