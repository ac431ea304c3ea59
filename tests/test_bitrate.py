"""Per-channel meshopt storage levels (quatbatch.compress.bitrate) against the
EXT_meshopt_compression specification's decode formulas and the shell metric.

Edge cases: every quaternion bit count 6-16 and the exponential filter at 6-23
bits against the spec's filter decode (written here from the spec, Appendix B);
quaternions with each component the largest (the filter's index bits) and with
w < 0 (the double cover); the byte codec lossless in both versions (EXT v0, KHR
v1); the level search's result measured by the public shell_error on the
channels as decoded; the missing package named with its extra.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import SHARED_DATA

meshopt = pytest.importorskip("meshopt", reason="the [meshopt] extra (pip install meshopt)")

from quatbatch.compress import bitrate  # noqa: E402

RNG = np.random.default_rng(7)
needs_data = pytest.mark.skipif(not (SHARED_DATA / "bvh").is_dir(),
                                reason=f"no shared data at {SHARED_DATA}")  # fmt: skip


def unit_quaternions(n: int) -> np.ndarray:
    q = RNG.normal(size=(n, 4))
    q[:4] = np.eye(4) * [1, -1, 1, -1]  # each component the largest once, signs mixed
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def spec_quaternion_decode(rows: np.ndarray) -> np.ndarray:
    """EXT_meshopt_compression, Appendix B, filter 2, in float32 as written there."""
    inp = rows.astype(np.int32)
    one = (inp[:, 3] | 3).astype(np.float32)
    rng = np.float32(1.0 / np.sqrt(2.0))
    x, y, z = (inp[:, k].astype(np.float32) / one * rng for k in range(3))
    w = np.sqrt(np.maximum(np.float32(0), np.float32(1) - x * x - y * y - z * z))
    maxcomp = inp[:, 3] & 3
    out = np.empty((rows.shape[0], 4), dtype=np.int16)
    idx = np.arange(rows.shape[0])
    for k, v in enumerate((w, x, y, z)):
        out[idx, (maxcomp + k) % 4] = np.round(v * np.float32(32767.0))
    return out


def spec_exponential_decode(rows: np.ndarray) -> np.ndarray:
    """Appendix B, filter 3: 2^e * m, e the top 8 bits, m the low 24 (two's complement)."""
    v = rows.view(np.int32).astype(np.int64)
    e = v >> 24
    m = ((v << 40) >> 40)  # sign-extend the low 24 bits (an int64 holds them)
    return (np.ldexp(m.astype(np.float64), e.astype(np.int64))).astype(np.float32)


@pytest.mark.parametrize("bits", range(6, 17))
def test_quaternion_levels_decode_as_the_spec_says(bits):
    q = unit_quaternions(500)
    level = bitrate.Level("quaternion", bits)
    rows = level.filtered(q, "rotation").view(np.int16).reshape(-1, 4)
    spec = spec_quaternion_decode(rows)  # x, y, z, w as int16
    expected = np.maximum(spec.astype(np.float64) / 32767.0, -1.0)[:, [3, 0, 1, 2]]
    stored = level.stored(q, "rotation")
    assert stored.dtype == np.float32 and stored.shape == q.shape
    # the spec fixes the result to one unit in the last place of the int16
    assert np.max(np.abs(stored - expected)) <= 1.0 / 32767.0 + 1e-7
    # and the filter keeps K bits of each small component (scaled by sqrt 2)
    step = 1.0 / np.sqrt(2.0) / (2 ** (bits - 1) - 1)
    sign = np.sign(np.sum(stored * q, axis=1, keepdims=True))
    assert np.max(np.abs(stored - sign * q)) <= step + 2.0 / 32767.0


@pytest.mark.parametrize("bits", [6, 12, 18, 23])
@pytest.mark.parametrize("path", ["translation", "rotation"])
def test_exponential_levels_decode_as_the_spec_says(bits, path):
    x = RNG.normal(scale=30.0, size=(400, 4 if path == "rotation" else 3))
    if path == "rotation":
        x /= np.linalg.norm(x, axis=1, keepdims=True)
    level = bitrate.Level("exponential", bits)
    rows = np.ascontiguousarray(level.filtered(x, path)).view(np.uint32).reshape(x.shape[0], -1)
    spec = spec_exponential_decode(rows)
    stored = level.stored(x, path)
    order = [1, 2, 3, 0] if path == "rotation" else [0, 1, 2]
    np.testing.assert_array_equal(stored[:, order], spec)
    # one exponent per component: the error is half a step of the largest magnitude's
    top = np.max(np.abs(x), axis=0)
    assert np.all(np.abs(stored - x) <= top * 2.0 ** (1 - bits) + 1e-6 * top)


@pytest.mark.parametrize("version", [0, 1])
def test_the_byte_codec_is_lossless_in_both_versions(version):
    q = np.cumsum(RNG.normal(scale=0.01, size=(300, 4)), axis=0) + np.array([1.0, 0, 0, 0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for level in bitrate.ROTATION_LEVELS:
        rows = np.ascontiguousarray(level.filtered(q, "rotation"))
        data = level.encoded(q, "rotation", version)
        stride = rows.nbytes // rows.shape[0]
        back = meshopt.decode_gltf_buffer(data, rows.shape[0], stride, "ATTRIBUTES")
        assert np.ascontiguousarray(back).tobytes() == rows.tobytes(), level
        assert level.cost(q, "rotation", version) == len(data)


def test_float32_and_int16_levels_are_the_plain_storages():
    q = unit_quaternions(50)
    f32 = bitrate.Level("float32").stored(q, "rotation")
    np.testing.assert_array_equal(f32, q.astype(np.float32))
    i16 = bitrate.Level("int16").stored(q, "rotation")
    expected = np.maximum(np.round(q * 32767) / 32767, -1).astype(np.float32)
    np.testing.assert_array_equal(i16, expected)


def test_a_missing_codec_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "meshopt", None)
    with pytest.raises(ImportError, match=r"pip install 'quatbatch\[meshopt\]'"):
        bitrate.Level("quaternion", 12).stored(unit_quaternions(8), "rotation")


@needs_data
def test_the_level_search_keeps_the_bound_on_a_real_capture():
    """cmu_01_01's first 240 frames at ACL's defaults: every channel's level chosen, the
    shell error of the channels as decoded (the public shell_error, its own sampling)
    within the precision, and fewer encoded bytes than the same keys in int16."""
    from quatbatch.compress import search
    from quatbatch.compress.error import ShellEvaluator, shell_error
    from quatbatch.io import bvh
    from quatbatch.io.skeleton import motion_to_scene
    from quatbatch.skeleton import Skeleton, local_pose

    m = bvh.load(SHARED_DATA / "bvh" / "cmu_01_01.bvh")
    nodes, anim, _ = motion_to_scene(m, "clip")
    sk = Skeleton.from_nodes(nodes)
    frames = np.arange(240) * m.frame_time
    channels = [ch for ch in anim.channels]
    pose = local_pose(sk, channels, frames)
    ev = ShellEvaluator(sk, pose, 3.0, frames)
    plans = search.plan_channels(sk, channels, frames, pose, ev, 0.01, 1e-3)
    search.repair(sk, plans, frames, ev, 0.01)
    int16 = sum(bitrate.Level(p.storage if p.path == "rotation" else "float32")
                .cost(p.values[p.keep], p.path, 0) for p in plans if p.keep.size)  # fmt: skip

    def errors_of(pl):
        return ev.errors(search.candidate_pose(sk, pl, frames))

    bitrate.choose_levels(sk, plans, 0.01, 0, errors_of=errors_of, distance=search._distance)
    keyed = [p for p in plans if p.keep.size]
    assert all(p.level is not None for p in keyed)
    decoded = [p.channel(frames) for p in keyed]
    measured = shell_error(sk, channels, decoded, frames, shell=3.0)
    assert measured.max <= 0.01
    chosen = sum(p.level.cost(p.values[p.keep], p.path, 0) for p in keyed)
    assert chosen < 0.6 * int16
    assert {p.level.kind for p in keyed if p.path == "rotation"} & {"quaternion"}


def _capture_plans(precision: float, frames_used: int = 600):
    from quatbatch.compress import search
    from quatbatch.compress.error import ShellEvaluator
    from quatbatch.io import bvh
    from quatbatch.io.skeleton import motion_to_scene
    from quatbatch.skeleton import Skeleton, local_pose

    m = bvh.load(SHARED_DATA / "bvh" / "cmu_01_01.bvh")
    nodes, anim, _ = motion_to_scene(m, "clip")
    sk = Skeleton.from_nodes(nodes)
    frames = np.arange(frames_used) * m.frame_time
    pose = local_pose(sk, anim.channels, frames)
    ev = ShellEvaluator(sk, pose, 3.0, frames)
    plans = search.plan_channels(sk, anim.channels, frames, pose, ev, precision, 1e-3)
    search.repair(sk, plans, frames, ev, precision)

    def errors_of(pl):
        return ev.errors(search.candidate_pose(sk, pl, frames))

    return sk, anim.channels, frames, plans, errors_of


def _file_bytes(plans, frames, version):
    keyed = [p for p in plans if p.keep.size]
    times = {p.keep.tobytes(): p.keep for p in keyed}
    return (sum(p.level.cost(p.values[p.keep], p.path, version) for p in keyed)
            + sum(bitrate.time_cost(frames[k], version) for k in times.values()))  # fmt: skip


@needs_data
def test_shared_key_times_save_bytes_and_keep_the_bound():
    """At a looser bound (0.05 cm) the channels keep different keys, each set a time
    accessor; merging key sets where one accessor saves bytes keeps the bound (measured
    by the public shell_error on the decoded channels) and makes the file smaller."""
    from quatbatch.compress import search
    from quatbatch.compress.error import shell_error

    sk, channels, frames, plans, errors_of = _capture_plans(0.05)
    bitrate.choose_levels(sk, plans, 0.05, 1, errors_of=errors_of, distance=search._distance)
    before = _file_bytes(plans, frames, 1)
    accessors = len({p.keep.tobytes() for p in plans if p.keep.size})
    merges = bitrate.share_key_times(plans, frames, 1, 0.05, errors_of=errors_of)
    assert merges >= 1
    assert len({p.keep.tobytes() for p in plans if p.keep.size}) == accessors - merges
    assert _file_bytes(plans, frames, 1) < before
    decoded = [p.channel(frames) for p in plans if p.keep.size]
    assert shell_error(sk, channels, decoded, frames, shell=3.0).max <= 0.05
