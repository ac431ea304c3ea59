"""Route a call that carries a Dask array to the function's Dask implementation.

``@dask_dispatch`` sits on each public array function of the core. With NumPy
input (or lists, scalars) the function runs as written: the wrapper's check
is one dictionary look-up while ``dask.array`` is not imported (this module
never imports it), plus a type test per argument once it is. When an
argument is a ``dask.array.Array`` the call goes to the implementation
registered for the function, which returns a lazy Dask array.

The implementations live in the Dask wing, :mod:`quatbatch.dask`, above the
core: it imports the core and registers itself here. The core never imports
it; this module loads it by name on the first Dask argument, a plug-in load
(the wing is only ever needed once the caller has imported Dask).
"""

from __future__ import annotations

import functools
import importlib
import sys
from collections.abc import Callable
from typing import Any, TypeVar

from numpy import ndarray

__all__ = ["WING", "dask_dispatch", "register"]

F = TypeVar("F", bound=Callable[..., Any])

#: The package whose import registers the Dask implementations.
WING = "quatbatch.dask"

_modules = sys.modules
_implementations: dict[Callable[..., Any], Callable[..., Any]] = {}


def register(public: Callable[..., Any], implementation: Callable[..., Any]) -> None:
    """Make ``implementation(*args, **kwargs)`` answer calls of ``public`` with a Dask argument."""
    if getattr(public, "__wrapped__", None) is None:
        raise TypeError(f"`{public.__name__}` is not decorated with dask_dispatch.")
    _implementations[public] = implementation


def dask_dispatch(func: F) -> F:
    """Decorate a public array function: Dask arguments go to its registered implementation.

    The wrapper keeps ``func``'s name, docstring and signature (``__wrapped__``)
    and pickles by reference like ``func`` would.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if "dask.array" in _modules:  # (inline: a helper call would double the cost)
            array = _modules["dask.array"].Array
            for a in args:
                if type(a) is not ndarray and isinstance(a, array):
                    return _route(wrapper, args, kwargs)
            if kwargs:
                for a in kwargs.values():
                    if type(a) is not ndarray and isinstance(a, array):
                        return _route(wrapper, args, kwargs)
        if kwargs:
            return func(*args, **kwargs)
        return func(*args)  # (without the empty dict: the common call, a little faster)

    return wrapper  # type: ignore[return-value]


def _route(public: Callable[..., Any], args: tuple, kwargs: dict) -> Any:
    implementation = _implementations.get(public)
    if implementation is None:
        importlib.import_module(WING)  # registers every implementation
        implementation = _implementations.get(public)
        if implementation is None:
            raise TypeError(f"`{public.__name__}` does not take Dask arrays.")
    return implementation(*args, **kwargs)
