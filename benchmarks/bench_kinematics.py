"""forward_kinematics against a per-joint scipy loop (pytest-benchmark; not in the default run).

The skeleton is CMU's 31-joint hierarchy (the parents of ``cmu_01_03.bvh``),
with random local rotations, offsets and root positions for 1e5 frames. The
scipy reference loops over the joints in parent-first order, each step
vectorized over all frames (``Rotation`` products and ``apply``), and returns
the same arrays as quatbatch (global quaternions, scalar first, and positions).

Run ``pytest benchmarks/bench_kinematics.py`` (pytest-benchmark tables), or
``python benchmarks/bench_kinematics.py`` for a best-of-N ratio.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import quatbatch as qb

N_FRAMES = 100_000
#: Parents of the 31 joints of the CMU BVH skeleton (Hips first).
PARENTS = np.array(
    [-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 13, 17, 18, 19, 20, 21, 20, 13,
     24, 25, 26, 27, 28, 27]
)  # fmt: skip


def make_inputs(n_frames: int = N_FRAMES, seed: int = 0):
    rng = np.random.default_rng(seed)
    nj = len(PARENTS)
    local = rng.normal(size=(n_frames, nj, 4))
    local /= np.linalg.norm(local, axis=-1, keepdims=True)
    offsets = rng.normal(size=(nj, 3))
    root = rng.normal(size=(n_frames, 3))
    return local, offsets, root


def scipy_fk(local, parents, offsets, root):
    """The per-joint loop: parents come first in ``parents``."""
    nj = local.shape[1]
    rots: list = [None] * nj
    pos: list = [None] * nj
    for j in range(nj):
        lr = Rotation.from_quat(local[:, j], scalar_first=True)
        p = parents[j]
        if p < 0:
            rots[j] = lr
            pos[j] = root + offsets[j]
        else:
            rots[j] = rots[p] * lr
            pos[j] = pos[p] + rots[p].apply(offsets[j])
    return np.stack([r.as_quat(scalar_first=True) for r in rots], axis=1), np.stack(pos, axis=1)


def quatbatch_fk(local, parents, offsets, root):
    return qb.forward_kinematics(local, parents, offsets=offsets, root_positions=root)


def check_agreement(inputs) -> None:
    rot, pos = quatbatch_fk(*_args(inputs))
    ref_rot, ref_pos = scipy_fk(*_args(inputs))
    sign = np.where(np.sum(rot * ref_rot, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    assert np.abs(rot * sign - ref_rot).max() < 1e-12
    assert np.abs(pos - ref_pos).max() < 1e-11


def _args(inputs):
    local, offsets, root = inputs
    return local, PARENTS, offsets, root


@pytest.fixture(scope="module")
def inputs():
    x = make_inputs()
    check_agreement(tuple(a[:1000] if a.shape[0] == N_FRAMES else a for a in x))
    quatbatch_fk(*_args(x))  # compile (or load from the cache) outside the timing
    return x


@pytest.mark.benchmark(group="forward_kinematics 1e5 frames x 31 joints")
def test_forward_kinematics_quatbatch(benchmark, inputs):
    benchmark(quatbatch_fk, *_args(inputs))


@pytest.mark.benchmark(group="forward_kinematics 1e5 frames x 31 joints")
def test_forward_kinematics_quatbatch_rotations_only(benchmark, inputs):
    benchmark(qb.forward_kinematics, inputs[0], PARENTS)


@pytest.mark.benchmark(group="forward_kinematics 1e5 frames x 31 joints")
def test_forward_kinematics_scipy_per_joint_loop(benchmark, inputs):
    benchmark.pedantic(scipy_fk, args=_args(inputs), rounds=3, iterations=1)


def _best(fn, args, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best


if __name__ == "__main__":
    x = make_inputs()
    check_agreement(tuple(a[:1000] if a.shape[0] == N_FRAMES else a for a in x))
    quatbatch_fk(*_args(x))
    t_qb = _best(quatbatch_fk, _args(x), 20)
    t_sp = _best(scipy_fk, _args(x), 3)
    print(f"forward_kinematics {N_FRAMES} frames x {len(PARENTS)} joints (float64)")
    print(f"  quatbatch        {t_qb * 1e3:8.2f} ms")
    print(f"  scipy per joint  {t_sp * 1e3:8.2f} ms")
    print(f"  ratio            {t_sp / t_qb:8.1f}x")
