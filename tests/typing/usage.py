"""Typed use of quatbatch, for ``mypy --strict`` (``make typecheck``, tests/test_typing.py).

Each ``assert_type`` fails the check when a public signature stops giving the
type a caller expects. The functions are type-checked, never called. The
arrays' dtype is declared as ``np.floating``: float32 input stays float32 and
other real input becomes float64, which the signatures do not tell apart.
"""

from __future__ import annotations

from pathlib import Path
from typing import assert_type

import dask.array as da
import numpy as np
from numpy.typing import NDArray

import quatbatch as qb
from quatbatch.io.gltf import Animation, Channel, load_animations, save_animations


def quick_start() -> None:
    """The README's quick start."""
    q = qb.from_euler([[0, 90, 0], [90, 0, 90]], "xyz", degrees=True)
    assert_type(q, NDArray[np.floating])
    assert_type(qb.rotate(q, [1.0, 0.0, 0.0]), NDArray[np.floating])
    assert_type(qb.to_matrix(q), NDArray[np.floating])
    mid = qb.slerp(q[0], q[1], np.linspace(0, 1, 5))
    assert_type(mid, NDArray[np.floating])
    assert_type(qb.angle_between(mid[:-1], mid[1:]), NDArray[np.floating])
    assert_type(qb.to_euler(mid, "xyz", degrees=True), NDArray[np.floating])
    q32 = qb.from_euler(np.zeros((2, 3), np.float32), "xyz")  # float32 in, float32 out
    assert_type(q32, NDArray[np.floating])


def gltf_round_trip(src: Path, dst: Path) -> None:
    """Read a file's animations, canonicalize the rotation keys, write a copy."""
    animations = load_animations(src)
    assert_type(animations, list[Animation])
    for animation in animations:
        assert_type(animation.name, str | None)
        for channel in animation.channels:
            assert_type(channel, Channel)
            assert_type(channel.times, NDArray[np.floating])
            if channel.path == "rotation":
                channel.values = qb.canonicalize(channel.values)
    assert_type(save_animations(src, dst, animations, quantize="int16"), None)


def dask_call() -> None:
    """A public function on a Dask array: what its signature promises (at run time the result
    is a lazy ``dask.array.Array``, which the NumPy signature does not say)."""
    lazy = da.from_array(np.tile([1.0, 0.0, 0.0, 0.0], (1000, 1)), chunks=(250, 4))
    assert_type(qb.rotate(lazy, [1.0, 0.0, 0.0]), NDArray[np.floating])
