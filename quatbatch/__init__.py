"""quatbatch: batch quaternion math on NumPy arrays, in Numba kernels.

Quaternions are the last axis of a float32/float64 array, scalar first
``(w, x, y, z)``; every function broadcasts over leading axes. Importing the
package compiles nothing: each kernel is compiled (or loaded from the on-disk
cache) on its first call.
"""

from .algebra import (
    canonicalize,
    conjugate,
    identity,
    inverse,
    multiply,
    norm,
    normalize,
    random,
    rotate,
)

__version__ = "0.1.0"

__all__ = [
    "canonicalize",
    "conjugate",
    "identity",
    "inverse",
    "multiply",
    "norm",
    "normalize",
    "random",
    "rotate",
]
