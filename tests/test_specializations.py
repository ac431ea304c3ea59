"""One compiled specialization per kernel where the inputs differ only in ways the kernel ignores.

Numba compiles a kernel once per argument-type signature, seconds each in a
cold process. These tests pin the cases that used to compile a second copy:
read-only inputs (a BVH ``Motion``'s fields, ``np.broadcast_to``, a memory map
opened ``"r"``), float32 keys (a ``.glb``'s) next to float64 ones, a constant
``0`` passed to a jitted helper (typed ``Literal[int](0)`` first), and slerp
with one endpoint for many ``t`` (the README quick start). The compile events
are recorded in a fresh process with an empty cache; the value tests check
that the routes taken instead give the documented answers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import EPS64, SHARED_DATA, random_quaternions
from scipy.spatial.transform import Rotation as R
from scipy.spatial.transform import Slerp

import quatbatch as qb
from quatbatch import interp
from quatbatch.io import bvh
from quatbatch.tracks import sample_components

BVH_TEXT = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 2 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0 0 10 20 30 5 6 7
1 0 0 15 25 35 8 9 10
2 0 0 20 30 40 11 12 13
"""

#: Run in a fresh process with an empty cache; prints {function: [signatures compiled]}.
SCENARIOS = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from numba.core import event
    recorder = event.RecordingListener()
    event.register("numba:compile", recorder)
    import quatbatch as qb
    from quatbatch.io import bvh
    from quatbatch.tracks import sample_components
    from quatbatch.kernels.tracks import reduce_vectors

    # read-only inputs: a BVH Motion's fields, a memory map opened "r", np.broadcast_to
    m = bvh.loads(sys.argv[1])
    rot = m.rotations.reshape(-1, 4)  # from_euler of the read-only euler
    qb.from_euler(np.ones((5, 3)), "ZXY", degrees=True)
    qb.angle_between(rot[:-1], rot[1:])
    qb.angle_between(np.ones((5, 4)), np.ones((5, 4)))
    np.save(sys.argv[2], np.ones((3000, 3)))  # 72 KB: viewed, not copied
    qb.from_euler(np.load(sys.argv[2], mmap_mode="r"), "xyz")
    big = np.ones((3000, 4))
    big.flags.writeable = False
    qb.angle_between(big, big)
    qb.angle_between(np.broadcast_to(rot[:1], (5, 4)), np.ones((5, 4)))

    # float32 keys next to float64 ones
    times = np.linspace(0.0, 1.0, 6)
    keys = np.tile([0.5, 0.5, 0.5, 0.5], (6, 1))
    t = np.linspace(-0.1, 1.1, 9)
    for dtype in (np.float64, np.float32):
        qb.sample(times, keys.astype(dtype), t)
        sample_components(times, keys[:, :3].astype(dtype), t)

    # constants inside the kernels: the key searches and sample_components' locate
    qb.reduce_keys(times, keys, 0.01, storage="float32")
    ref = np.ones((6, 3))
    reduce_vectors(times, times, ref, ref.astype(np.float32), 0.1, False,
                    np.empty(6, np.intp))

    # the README quick start's slerp: one pair of endpoints, many t; one endpoint, many rows
    q = qb.from_euler([[0, 90, 0], [90, 0, 90]], "xyz", degrees=True)
    qb.slerp(q[0], q[1], np.linspace(0, 1, 5))
    qb.slerp(q[:1], np.tile(q[1], (7, 1)), np.linspace(0, 1, 7))

    compiled = {}
    for _, e in recorder.buffer:
        if e.is_start:
            f = e.data["dispatcher"].py_func
            compiled.setdefault(f"{f.__module__}.{f.__qualname__}", []).append(
                str(tuple(e.data["args"])))
    print(json.dumps(compiled))
    """
)


@pytest.fixture(scope="module")
def compiled(tmp_path_factory) -> dict[str, list[str]]:
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("NUMBA_DISABLE_JIT is set: nothing is compiled")
    tmp = tmp_path_factory.mktemp("specializations")
    env = {k: v for k, v in os.environ.items() if k != "QUATBATCH_DISABLE_CACHE"}
    env["NUMBA_CACHE_DIR"] = str(tmp / "cache")  # empty: every kernel reached compiles here
    done = subprocess.run(
        [sys.executable, "-c", SCENARIOS, BVH_TEXT, str(tmp / "angles.npy")],
        capture_output=True, text=True, env=env, timeout=1200,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def signatures(compiled: dict[str, list[str]], name: str) -> list[str]:
    return compiled.get(f"quatbatch.{name}", [])


def test_read_only_inputs_compile_no_specialization_of_their_own(compiled):
    for name in ("kernels.euler.from_euler", "kernels.interp.angle_between"):
        sigs = signatures(compiled, name)
        assert len(sigs) == 1, sigs  # writeable, read-only, memory-mapped, broadcast: one
        assert "'C', True" not in sigs[0]  # the writeable signature (Numba's `readonly` slot)


def test_float32_and_float64_keys_share_one_specialization(compiled):
    for name in ("linear_segments", "sample_linear", "linear_run", "sample_components"):
        sigs = signatures(compiled, f"kernels.tracks.{name}")
        assert len(sigs) == 1, (name, sigs)
        assert "float32" not in sigs[0]


def test_constant_arguments_compile_no_literal_copy(compiled):
    for name in (
        "kernels.tracks._fits",
        "kernels.tracks._vector_fits",
        "kernels.tracks.load",
        "kernels.search.segment_u",
        "kernels.search.locate",
    ):
        sigs = signatures(compiled, name)
        assert sigs, f"{name} was not reached"
        assert not [s for s in sigs if "Literal" in s], (name, sigs)
    assert len(signatures(compiled, "kernels.tracks._fits")) == 1
    assert len(signatures(compiled, "kernels.tracks._vector_fits")) == 1


def test_one_endpoint_slerp_needs_only_the_main_kernel(compiled):
    assert len(signatures(compiled, "kernels.interp.slerp")) == 1
    assert signatures(compiled, "kernels.interp.slerp_rows") == []
    assert signatures(compiled, "kernels.interp._slerp_row") == []


# --------------------------------------------------------------------------- read-only inputs


def test_read_only_inputs_give_the_writeable_answers_and_stay_read_only(tmp_path):
    angles = np.random.default_rng(3).uniform(-3, 3, (3000, 3))  # 72 KB: viewed, not copied
    want = qb.from_euler(angles, "ZXY")
    np.save(tmp_path / "a.npy", angles)
    mapped = np.load(tmp_path / "a.npy", mmap_mode="r")
    frozen = angles.copy()
    frozen.flags.writeable = False
    for x in (mapped, frozen, frozen[:5]):  # (five rows: copied)
        np.testing.assert_array_equal(qb.from_euler(x, "ZXY"), want[: len(x)])
        assert not x.flags.writeable  # the caller's array keeps its flag
    np.testing.assert_array_equal(frozen, angles)
    q = qb.from_euler(angles, "xyz")
    one = np.broadcast_to(q[0], q.shape)  # read-only, stride 0
    got = qb.angle_between(one, q)
    np.testing.assert_array_equal(got, qb.angle_between(np.tile(q[0], (3000, 1)), q))
    rq = R.from_quat(q, scalar_first=True)
    np.testing.assert_allclose(got, (rq.inv() * rq[0]).magnitude(), atol=1e-14)


def test_bvh_motion_rotations_match_scipy_from_its_read_only_angles():
    m = bvh.loads(BVH_TEXT)
    assert not m.euler.flags.writeable  # the Motion's fields stay read-only copies
    for j, order in enumerate(m.orders):
        ref = R.from_euler(order, m.euler[:, j], degrees=True).as_quat(scalar_first=True)
        got = m.rotations[:, j]
        np.testing.assert_allclose(got * np.sign(got[:, :1] * ref[:, :1]), ref, atol=4 * EPS64)
    assert not m.rotations.flags.writeable


def test_resample_at_read_only_times_returns_a_new_array():
    times = np.linspace(0.0, 1.0, 5)
    t = np.linspace(0.0, 1.0, 9)
    t.flags.writeable = False
    new_t, _ = qb.resample(times, random_quaternions(5, 4), t=t)
    assert not np.shares_memory(new_t, t) and new_t.flags.writeable
    np.testing.assert_array_equal(new_t, np.linspace(0.0, 1.0, 9))
    assert not t.flags.writeable


GLTF_FILES = [
    "CesiumMan/CesiumMan.glb",
    "InterpolationTest/InterpolationTest.gltf",
    "AnimatedMorphCube/AnimatedMorphCube.gltf",
    "RiggedFigure/RiggedFigure.glb",
]


@pytest.mark.skipif(
    not (SHARED_DATA / "gltf").is_dir(),
    reason=f"the team's real glTF files ({SHARED_DATA / 'gltf'}) are absent",
)
@pytest.mark.parametrize("name", GLTF_FILES)
def test_gltf_loader_hands_out_writeable_arrays(name):
    pytest.importorskip("pygltflib", reason="pygltflib (the [gltf] extra) is not installed")
    from quatbatch.io.gltf import load_animations

    arrays = 0
    for anim in load_animations(SHARED_DATA / "gltf" / name):
        for ch in anim.channels:
            for a in (ch.times, ch.values, ch.in_tangents, ch.out_tangents):
                if a is not None:
                    assert a.flags.writeable and a.flags.c_contiguous and a.flags.aligned
                    arrays += 1
    assert arrays >= 2


# --------------------------------------------------------------------------- float32 keys


@pytest.mark.parametrize("mode", ["step", "linear", "cubic"])
def test_float32_keys_sample_as_float64_keys_rounded_once(mode):
    """sample and sample_components compute in float64 whatever the keys' dtype (documented),
    so float32 keys give the float64 answer of the same (exactly widened) keys, rounded."""
    rng = np.random.default_rng(11)
    times = np.sort(rng.uniform(0.0, 4.0, 30))
    keys = (random_quaternions(60, 12).reshape(30, 2, 4) * 1.2).astype(np.float32)
    tan = rng.normal(size=keys.shape).astype(np.float32)
    t = np.concatenate([rng.uniform(-1.0, 5.0, 500), times, [np.nan, np.inf]])
    kw = {"in_tangents": tan, "out_tangents": tan * 2} if mode == "cubic" else {}
    kw64 = {k: v.astype(np.float64) for k, v in kw.items()}
    got = qb.sample(times, keys, t, interpolation=mode, **kw)
    want = qb.sample(times, keys.astype(np.float64), t, interpolation=mode, **kw64)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want.astype(np.float32))
    if mode == "linear":  # and the float64 samples are scipy's Slerp of the widened keys
        inside = t[(t >= times[0]) & (t <= times[-1])]
        ref = Slerp(times, R.from_quat(keys[:, 0].astype(np.float64), scalar_first=True))(inside)
        mine = R.from_quat(want[(t >= times[0]) & (t <= times[-1]), 0], scalar_first=True)
        assert np.max((mine.inv() * ref).magnitude()) < 1e-13
    v = rng.normal(size=(30, 3)).astype(np.float32)
    ckw = {"in_tangents": v * 0.5, "out_tangents": v * 3} if mode == "cubic" else {}
    got = sample_components(times, v, t, interpolation=mode, **ckw)
    want = sample_components(
        times, v.astype(np.float64), t, interpolation=mode,
        **{k: a.astype(np.float64) for k, a in ckw.items()},
    )  # fmt: skip
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want.astype(np.float32))


# --------------------------------------------------------------------------- one-endpoint slerp


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_one_endpoint_slerp_equals_that_endpoint_on_every_row(dtype, monkeypatch):
    """A broadcast endpoint gives the answer of the same endpoint repeated on every row: also
    across the blocks it is repeated in (a block of 7 rows here), with a value of t per row or
    one for all, and for rows beyond the fast range (the libm pass)."""
    monkeypatch.setattr(interp, "_BROADCAST_BLOCK", 7)
    p = random_quaternions(1, 21).astype(dtype)
    q = random_quaternions(30, 22).astype(dtype)
    t = np.linspace(-0.5, 1.5, 30).astype(dtype)
    rep = np.repeat(p, 30, axis=0)
    for tt in (t, dtype(0.3), t * dtype(1e9)):
        for shortest in (True, False):
            want = qb.slerp(rep, q, tt, shortest=shortest)
            np.testing.assert_array_equal(qb.slerp(p, q, tt, shortest=shortest), want)
            np.testing.assert_array_equal(qb.slerp(q, p[0], tt, shortest=shortest),
                                          qb.slerp(q, rep, tt, shortest=shortest))  # fmt: skip


def test_one_pair_many_t_matches_scipy():
    """The quick start's call: one pair of endpoints, many t (both endpoints broadcast)."""
    q = qb.from_euler([[0, 90, 0], [90, 0, 90]], "xyz", degrees=True)
    t = np.linspace(0.0, 1.0, 5)
    got = qb.slerp(q[0], q[1], t)
    ref = Slerp([0.0, 1.0], R.from_quat(q, scalar_first=True))(t).as_quat(scalar_first=True)
    np.testing.assert_allclose(got * np.sign(got[:, :1] * ref[:, :1]), ref, atol=4 * EPS64)
    np.testing.assert_array_equal(got, qb.slerp(np.tile(q[0], (5, 1)), np.tile(q[1], (5, 1)), t))


def test_one_endpoint_slerp_zero_endpoint_and_empty_t(monkeypatch):
    monkeypatch.setattr(interp, "_BROADCAST_BLOCK", 3)
    q = random_quaternions(8, 23)
    with pytest.raises(ValueError, match=r"`q0` has a zero-norm quaternion: slerp needs non-zero"):
        qb.slerp(np.zeros(4), q, 0.5)
    bad = q.copy()
    bad[6] = 0.0  # in the third block
    with pytest.raises(ValueError, match=r"`q1` has a zero-norm quaternion at index \(6,\)"):
        qb.slerp(q[0], bad, np.linspace(0, 1, 8))
    assert qb.slerp(q[0], q[1], np.empty(0)).shape == (0, 4)
