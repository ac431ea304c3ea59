"""``import quatbatch`` loads no module of the package; each public name loads its own on first use.

The names, the modules they come from and what a type checker sees are held to
one another here: ``__all__``, the ``TYPE_CHECKING`` imports of
``quatbatch/__init__.py`` (read with ``ast``) and the ``__all__`` of each module.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import quatbatch as qb

INIT = Path(qb.__file__)


def _type_checking_imports() -> dict[str, str]:
    tree = ast.parse(INIT.read_text(encoding="utf-8"))
    block = next(
        n for n in tree.body if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test)
    )
    return {a.name: node.module for node in block.body for a in node.names}


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_every_public_name_has_one_home_that_defines_it():
    seen = _type_checking_imports()
    assert sorted(seen) == sorted(qb.__all__) == sorted(qb._HOME)
    for name, module in seen.items():
        assert qb._HOME[name] == module
        home = importlib.import_module(f"quatbatch.{module}")
        assert name in home.__all__
        assert getattr(qb, name) is getattr(home, name)
        assert getattr(qb, name).__module__ == f"quatbatch.{module}"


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
