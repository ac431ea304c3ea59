"""Route a call that carries a Dask array to the function's Dask implementation.

``@dask_dispatch`` sits on each public array function of the core. With NumPy
input (or lists, scalars) the function runs as written: the wrapper's check
is one dictionary look-up while ``dask.array`` is not imported (this module
never imports it), plus a type test per argument once it is. When an
argument is a ``dask.array.Array`` the call goes to the implementation
registered for the function, which returns a lazy Dask array. The functions
with a small-call path (one rotation at a time) carry the decorator on their
general path instead (``public=``), so that path pays no wrapper at all.

The implementations live in the Dask wing, :mod:`quatbatch.dask`, above the
core: it imports the core and registers itself here. The core never imports
it; this module loads it by name on the first Dask argument, a plug-in load
(the wing is only ever needed once the caller has imported Dask).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import sys
from collections.abc import Callable
from types import FunctionType
from typing import Any, TypeVar, overload

from numpy import ndarray

__all__ = ["WING", "dask_dispatch", "implemented", "register", "routed"]

F = TypeVar("F", bound=Callable[..., Any])

#: The package whose import registers the Dask implementations.
WING = "quatbatch.dask"

_modules = sys.modules
_implementations: dict[Callable[..., Any], Callable[..., Any]] = {}
_routed: set[Callable[..., Any]] = set()  # the public functions whose Dask calls are routed


def register(public: Callable[..., Any], implementation: Callable[..., Any]) -> None:
    """Make ``implementation(*args, **kwargs)`` answer calls of ``public`` with a Dask argument."""
    if public not in _routed:
        raise TypeError(f"`{public.__name__}` is not decorated with dask_dispatch.")
    _implementations[public] = implementation


def routed() -> set[Callable[..., Any]]:
    """The public functions decorated with ``dask_dispatch`` (of the modules loaded so far)."""
    return set(_routed)


def implemented() -> set[Callable[..., Any]]:
    """The public functions with a registered Dask implementation (once the wing is loaded)."""
    return set(_implementations)


@overload
def dask_dispatch(func: F, *, public: Callable[..., Any] | None = None) -> F: ...
@overload
def dask_dispatch(
    func: None = None, *, public: Callable[..., Any] | None = None
) -> Callable[[F], F]: ...
def dask_dispatch(
    func: F | None = None, *, public: Callable[..., Any] | None = None
) -> F | Callable[[F], F]:
    """Decorate a public array function: Dask arguments go to its registered implementation.

    The wrapper has ``func``'s own parameter list (written out and compiled
    once here, as :mod:`dataclasses` writes its methods), not ``*args,
    **kwargs``: packing and unpacking those cost a tenth of a one-rotation
    call. It keeps ``func``'s name, docstring, defaults and signature
    (``__wrapped__``) and pickles by reference like ``func`` would.

    ``@dask_dispatch(public=f)`` decorates instead the general path of a public
    function ``f`` that starts with a small-call path of its own (plain NumPy
    arrays, which are never Dask arrays) and calls the decorated function, with
    its own parameters, for every other input: the small call then runs without
    the wrapper's frame (a twentieth of it), and a Dask argument still reaches
    the implementation registered for ``f``. ``f.__wrapped__`` is set to the
    undecorated general path, the NumPy function the Dask wing runs on blocks.
    """
    if func is None:
        return functools.partial(dask_dispatch, public=public)
    params = inspect.signature(func).parameters.values()
    for p in params:
        if p.kind not in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
            raise TypeError(f"`{func.__name__}`: dask_dispatch takes named parameters only.")
    positional = [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD]
    keyword = [p.name for p in params if p.kind is p.KEYWORD_ONLY]
    if public is not None and inspect.signature(public) != inspect.signature(func):
        raise TypeError(f"`{func.__name__}` must have the parameters of `{public.__name__}`.")
    # defaults are set from func's own after the definition (None is a placeholder)
    head = [n if func.__defaults__ is None or i < len(positional) - len(func.__defaults__)
            else f"{n}=None" for i, n in enumerate(positional)]  # fmt: skip
    if keyword:
        head += ["*", *keyword]
    names = positional + keyword
    kwargs = "{" + ", ".join(f"{n!r}: {n}" for n in keyword) + "}"
    call = ", ".join(positional + [f"{n}={n}" for n in keyword])
    source = (
        f"def wrapper({', '.join(head)}):\n"
        f"    if 'dask.array' in _modules:\n"
        f"        array = _modules['dask.array'].Array\n"
        f"        for a in ({', '.join(names)},):\n"
        f"            if type(a) is not ndarray and isinstance(a, array):\n"
        f"                return _route(public or wrapper, ({', '.join(positional)},), {kwargs})\n"
        f"    return func({call})\n"
    )
    namespace: dict[str, Any] = {"_modules": _modules, "ndarray": ndarray, "_route": _route,
                                 "func": func, "public": public}  # fmt: skip
    exec(source, namespace)  # (our own text, built from the parameter names)
    wrapper: FunctionType = namespace["wrapper"]
    wrapper.__defaults__ = func.__defaults__
    wrapper.__kwdefaults__ = func.__kwdefaults__
    functools.update_wrapper(wrapper, func)
    if public is None:
        _routed.add(wrapper)
    else:
        public.__wrapped__ = func  # type: ignore[attr-defined]
        _routed.add(public)
    return wrapper


def _route(public: Callable[..., Any], args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    implementation = _implementations.get(public)
    if implementation is None:
        importlib.import_module(WING)  # registers every implementation
        implementation = _implementations.get(public)
        if implementation is None:
            raise TypeError(f"`{public.__name__}` does not take Dask arrays.")
    return implementation(*args, **kwargs)
