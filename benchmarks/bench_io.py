"""File-reading benchmarks (pytest-benchmark; not part of the default test run).

Run: ``python -m pytest benchmarks/bench_io.py --benchmark-only``

- ``bvh-load``: ``bvh.load`` of the team's ``cmu_01_03.bvh`` (4,511 frames x 31
  joints) and its quaternions (``Motion.rotations``), kernels warm. This was a
  ``< 1 s`` assertion in ``tests/test_bvh.py``; timings belong here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from quatbatch.io import bvh

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh" / "cmu_01_03.bvh"


def _load_with_rotations(path):
    m = bvh.load(path)
    _ = m.rotations
    return m


@pytest.mark.skipif(not CMU.is_file(), reason=f"{CMU} is absent")
@pytest.mark.benchmark(group="bvh-load")
def test_bvh_load_cmu_01_03(benchmark):
    _load_with_rotations(CMU)  # warm the kernels outside the timing
    m = benchmark.pedantic(_load_with_rotations, (CMU,), rounds=3, iterations=1)
    assert m.n_frames == 4511
