"""``import quatbatch`` loads no module of the package; each public name loads its own on first use.

The one declaration of the public functions is ``quatbatch/__init__.pyi``
(read here with ``ast``), what type checkers see; held to it here: its form
(``from .<home> import <name> as <name>`` only, the form a stub re-exports),
``__all__``, the lazy look-up, the ``__all__`` of each home module, and the
package data that ships the stub.
"""

from __future__ import annotations

import ast
import importlib
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import quatbatch as qb

STUB = Path(qb.__file__).with_suffix(".pyi")
PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def _stub_imports() -> dict[str, str]:
    """Each name the stub imports, and its home module, checking every line's form on the way."""
    seen = {}
    tree = ast.parse(STUB.read_text(encoding="utf-8"))
    for node in tree.body[1:]:  # (the first is its docstring)
        if isinstance(node, ast.AnnAssign):
            assert ast.unparse(node) in ("__version__: str", "__all__: list[str]")
            continue
        assert isinstance(node, ast.ImportFrom) and node.level == 1, ast.unparse(node)
        for alias in node.names:
            assert alias.asname == alias.name, ast.unparse(node)  # else not re-exported
            assert alias.name not in seen, f"{alias.name} is declared twice"
            seen[alias.name] = node.module
    return seen


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_every_public_name_has_one_home_that_defines_it():
    seen = _stub_imports()
    assert sorted(seen) == sorted(qb.__all__) == sorted(qb._HOME)
    for name, module in seen.items():
        assert qb._HOME[name] == module
        home = importlib.import_module(f"quatbatch.{module}")
        assert name in home.__all__
        assert getattr(qb, name) is getattr(home, name)
        assert getattr(qb, name).__module__ == f"quatbatch.{module}"
    assert qb.__all__ == sorted(qb.__all__) and isinstance(qb.__version__, str)


def test_the_stub_ships_with_the_package():
    # without it the installed package has no public names (and type checkers see none)
    data = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["tool"]["setuptools"]
    assert STUB.name in data["package-data"]["quatbatch"]
    assert STUB.parent.name == "quatbatch" and STUB.is_file()


def test_without_the_stub_the_import_says_what_is_missing(tmp_path):
    (tmp_path / "quatbatch").mkdir()
    shutil.copy(qb.__file__, tmp_path / "quatbatch" / "__init__.py")
    done = subprocess.run([sys.executable, "-c", "import quatbatch"], cwd=tmp_path,
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    stub = tmp_path / "quatbatch" / "__init__.pyi"
    assert last == f"ImportError: quatbatch is incomplete: {stub} is missing"


def test_import_loads_no_module_of_the_package():
    code = (
        "import sys, quatbatch\nprint(sorted(m for m in sys.modules if m.startswith('quatbatch.')))"
    )
    assert _run(code) == "[]"


def test_a_name_loads_its_module_and_what_it_imports_only():
    code = (
        "import sys, numpy as np, quatbatch as qb\n"
        "qb.multiply(np.eye(4)[:1], np.eye(4)[:1])\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('quatbatch.'))))"
    )
    loaded = set(_run(code).split())
    assert "quatbatch.algebra" in loaded and "quatbatch.kernels.algebra" in loaded
    assert not loaded & {"quatbatch.tracks", "quatbatch.kinematics", "quatbatch.interp",
                         "quatbatch.kernels.tracks", "quatbatch.euler"}  # fmt: skip


def test_star_import_dir_and_unknown_names():
    namespace: dict = {}
    exec("from quatbatch import *", namespace)
    assert {n for n in namespace if not n.startswith("__")} == set(qb.__all__)
    assert set(qb.__all__) <= set(dir(qb))
    with pytest.raises(AttributeError, match="module 'quatbatch' has no attribute 'slurp'"):
        qb.slurp  # noqa: B018
    from quatbatch import to_euler  # a from-import goes through the same look-up

    assert to_euler is qb.to_euler
