"""quatbatch: batch quaternion math on NumPy arrays, in Numba kernels.

Quaternions are the last axis of a float32/float64 array, scalar first
``(w, x, y, z)``; every function broadcasts over leading axes. Importing the
package compiles nothing and loads none of its modules: each public name loads
its module on first use, and each kernel is compiled (or loaded from the
on-disk cache) on its first call.
"""

import importlib


def _declared_homes() -> dict[str, str]:
    """The home module of each public name, as ``__init__.pyi`` declares it.

    The stub's ``from .<home> import <name> as <name>`` lines are the one
    list of public functions (what type checkers read); they are parsed here,
    never imported. ``ast`` costs nothing more once NumPy is loaded (it imports
    ``ast`` too).
    """
    import ast
    import os

    path = os.path.join(os.path.dirname(__file__), "__init__.pyi")
    try:
        with open(path, encoding="utf-8") as stub:
            tree = ast.parse(stub.read(), path)
    except FileNotFoundError:
        raise ImportError(f"quatbatch is incomplete: {path} is missing") from None
    return {
        alias.name: node.module
        for node in tree.body
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module
        for alias in node.names
    }


#: The module of each public name. ``import quatbatch`` loads none of them: the
#: first use of a name loads its module (PEP 562), so a process that only
#: multiplies quaternions never creates the Numba dispatchers of tracks,
#: kinematics and the rest (each one checks its cache directory): a new process
#: that imports and looks up ``multiply`` ran in 0.91 of the time of one that
#: looks up every name (wall, median of 9 pairs).
_HOME = _declared_homes()

__version__ = "0.1.0"

__all__ = sorted(_HOME)


def __getattr__(name: str) -> object:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'quatbatch' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value  # later look-ups find it without this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
