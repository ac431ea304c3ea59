"""Keyframe-track benchmarks (pytest-benchmark; not part of the default test run).

Run: ``python -m pytest benchmarks/bench_tracks.py --benchmark-only``
(add ``--benchmark-group-by=group`` to compare within each group).

- ``sample-linear``: 1e6 query times on a 1e4-key track, quatbatch's glTF slerp
  against scipy's ``Slerp`` evaluation on the same keys (built once, outside the
  timing).
- ``sample-tracks``: 1,000 tracks with different key times (50 to 200 keys) at
  1,000 query times in one ``sample_tracks`` call (1e6 samples), against one
  track of 125 keys at 1e6 query times (the per-sample cost of a single track),
  and against a Python loop of 1,000 ``sample`` calls.
- ``reduce-keys``: ``reduce_keys`` on a smooth 1e5-key track at 0.5 degrees.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb


def smooth_track(k, seed, duration):
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(0.0, duration, k))
    times[0], times[-1] = 0.0, duration
    amp = rng.uniform(0.2, 1.5, 3)
    freq = rng.uniform(0.1, 0.8, 3)
    phase = rng.uniform(0.0, 2 * np.pi, 3)
    rv = amp * np.sin(2 * np.pi * freq * times[:, None] + phase)
    return times, Rotation.from_rotvec(rv).as_quat(scalar_first=True)


@pytest.fixture(scope="module")
def long_track():
    times, q = smooth_track(10_000, seed=1, duration=100.0)
    t = np.random.default_rng(2).uniform(0.0, 100.0, 1_000_000)
    return times, q, t


@pytest.fixture(scope="module")
def many_tracks():
    rng = np.random.default_rng(3)
    tracks = [smooth_track(int(rng.integers(50, 201)), seed=10 + i, duration=10.0)
              for i in range(1000)]  # fmt: skip
    t = rng.uniform(0.0, 10.0, 1000)
    return tracks, t


@pytest.mark.benchmark(group="sample-linear")
def test_sample_linear_quatbatch(benchmark, long_track):
    times, q, t = long_track
    qb.sample(times, q, t[:10])  # compile / load the cache outside the timing
    out = benchmark(qb.sample, times, q, t)
    assert out.shape == (1_000_000, 4)


@pytest.mark.benchmark(group="sample-linear")
def test_sample_linear_scipy_slerp(benchmark, long_track):
    times, q, t = long_track
    slerp = Slerp(times, Rotation.from_quat(q, scalar_first=True))
    out = benchmark.pedantic(lambda: slerp(t).as_quat(scalar_first=True), rounds=3, iterations=1)
    assert out.shape == (1_000_000, 4)


@pytest.mark.benchmark(group="sample-tracks")
def test_sample_tracks_1000_by_1000(benchmark, many_tracks):
    tracks, t = many_tracks
    qb.sample_tracks(tracks[:2], t[:2])
    out = benchmark(qb.sample_tracks, tracks, t)
    assert out.shape == (1000, 1000, 4)


@pytest.mark.benchmark(group="sample-tracks")
def test_sample_single_track_1e6_queries(benchmark):
    times, q = smooth_track(125, seed=4, duration=10.0)
    t = np.random.default_rng(5).uniform(0.0, 10.0, 1_000_000)
    qb.sample(times, q, t[:10])
    out = benchmark(qb.sample, times, q, t)
    assert out.shape == (1_000_000, 4)


@pytest.mark.benchmark(group="sample-tracks")
def test_sample_python_loop_over_tracks(benchmark, many_tracks):
    tracks, t = many_tracks
    qb.sample(*tracks[0], t[:2])
    out = benchmark.pedantic(
        lambda: [qb.sample(ti, qi, t) for ti, qi in tracks], rounds=3, iterations=1
    )
    assert len(out) == 1000


@pytest.mark.benchmark(group="reduce-keys")
def test_reduce_keys_1e5(benchmark):
    times, q = smooth_track(100_000, seed=6, duration=1000.0)
    qb.reduce_keys(times[:100], q[:100], 0.01)
    idx = benchmark.pedantic(
        qb.reduce_keys, (times, q, 0.5), {"degrees": True}, rounds=3, iterations=1
    )
    assert idx[0] == 0 and idx[-1] == len(times) - 1
