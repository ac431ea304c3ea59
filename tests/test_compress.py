"""quatbatch.compress: the shell-error evaluator against scipy and closed forms; compress.

The references are independent of the code under test: scipy's Rotation and
per-frame, per-joint 4x4 matrix products in plain NumPy for the evaluator;
closed forms (``2 D sin(theta / 2)``) for hand-built skeletons; for
``compress``, the written file is read back by the glTF reader and its error
re-measured here against the source with the scipy reference evaluator.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from conftest import EPS32, SHARED_DATA
from scipy.spatial.transform import Rotation

import quatbatch as qb
from quatbatch.compress import Skeleton, compress, shell_error
from quatbatch.io import bvh, gltf
from quatbatch.io.gltf import Animation, Channel, Node, save_scene

BVH_DIR = SHARED_DATA / "bvh"
GLTF_DIR = SHARED_DATA / "gltf"
needs_data = pytest.mark.skipif(not BVH_DIR.is_dir(), reason=f"no shared data at {SHARED_DATA}")


def reference_vertices(parents, t, r, s, shell):
    """World positions of the 3 shell vertices of every joint, (F, J, 3, 3), by 4x4 products.

    ``r`` are scipy Rotations per joint (each over F frames); plain loops, one
    frame and one joint at a time.
    """
    nf, nj = t.shape[0], t.shape[1]
    out = np.empty((nf, nj, 3, 3))
    for f in range(nf):
        world = [None] * nj
        for j in range(nj):  # parents precede children in these skeletons
            m = np.eye(4)
            m[:3, :3] = r[j][f].as_matrix() @ np.diag(s[f, j])
            m[:3, 3] = t[f, j]
            world[j] = m if parents[j] < 0 else world[parents[j]] @ m
            for k in range(3):
                v = np.zeros(4)
                v[k], v[3] = shell, 1.0
                out[f, j, k] = (world[j] @ v)[:3]
    return out


# --------------------------------------------------------------------------- the evaluator


@needs_data
def test_evaluator_matches_scipy_on_cmu_skeleton():
    m = bvh.load(BVH_DIR / "cmu_01_01.bvh")
    frames = np.arange(0, m.n_frames, 97)[:24]
    nf, nj = frames.shape[0], m.n_joints
    rng = np.random.default_rng(3)
    euler = m.euler[frames]
    noisy = euler + rng.normal(0.0, 0.3, euler.shape)
    shift = rng.normal(0.0, 0.05, (nf, 3))
    scale = 1.0 + rng.normal(0.0, 0.02, (nf, nj, 3))  # scale too, so it is composed right
    t0 = np.broadcast_to(m.offsets, (nf, nj, 3)).copy()
    t0[:, 0] = m.positions[frames, 0]
    t1 = t0.copy()
    t1[:, 0] += shift
    ones = np.ones((nf, nj, 3))
    rot0 = [Rotation.from_euler(m.orders[j], euler[:, j], degrees=True) for j in range(nj)]
    rot1 = [Rotation.from_euler(m.orders[j], noisy[:, j], degrees=True) for j in range(nj)]
    shell = 0.7
    ref = np.linalg.norm(
        reference_vertices(m.parents, t0, rot0, ones, shell)
        - reference_vertices(m.parents, t1, rot1, scale, shell),
        axis=-1,
    ).max(axis=-1)
    times = frames * m.frame_time

    def channels(rots, t, s):
        out = []
        for j in range(nj):
            q = rots[j].as_quat(scalar_first=True)
            out.append(Channel(j, None, "rotation", "LINEAR", times, q))
            out.append(Channel(j, None, "translation", "LINEAR", times, t[:, j]))
            out.append(Channel(j, None, "scale", "LINEAR", times, s[:, j]))
        return out

    sk = Skeleton(m.parents, translation=m.offsets)
    err = shell_error(sk, channels(rot0, t0, ones), channels(rot1, t1, scale), times, shell=shell)
    np.testing.assert_allclose(err.errors, ref, rtol=1e-9, atol=1e-9)
    f, j = np.unravel_index(np.argmax(ref), ref.shape)
    assert (err.frame, err.joint) == (f, j)
    assert err.max == pytest.approx(ref.max(), rel=1e-9)
    assert err.p99 == pytest.approx(np.percentile(ref, 99.0), rel=1e-9)
    assert err.time == pytest.approx(times[f])


@pytest.mark.parametrize("theta", [1e-4, 0.3, 2.0, np.pi])
@pytest.mark.parametrize("shell", [0.03, 3.0])
def test_one_joint_rotated_moves_vertex_by_chord(theta, shell):
    # three joints; only the middle one turns, about its own z axis: its x and y
    # vertices move on a circle of radius D, by the chord 2 D sin(theta / 2)
    sk = Skeleton([-1, 0, 0], translation=[[0, 0, 0], [0, 5, 0], [0, -5, 0]])
    q = qb.from_axis_angle([0.0, 0.0, 1.0], [theta])
    turn = Channel(1, None, "rotation", "LINEAR", np.array([0.0]), q)
    err = shell_error(sk, [], [turn], [0.0], shell=shell)
    assert err.max == pytest.approx(2.0 * shell * np.sin(theta / 2.0), rel=1e-12)
    assert (err.frame, err.joint) == (0, 1)
    assert err.errors[0, 0] == 0.0 and err.errors[0, 2] == 0.0


def test_parent_error_moves_every_descendant():
    # a chain along x: joint k sits at x = k; a turn of the root by theta about z
    # moves joint k's farthest vertex (x = k + D) by 2 (k + D) sin(theta / 2)
    n, shell, theta = 6, 0.5, 0.01
    parents = [-1, 0, 1, 2, 3, 4, 0]  # joint 6: a second child of the root, at y = 2
    offsets = [[0, 0, 0]] + [[1, 0, 0]] * (n - 1) + [[0, 2, 0]]
    sk = Skeleton(parents, translation=offsets)
    q = qb.from_axis_angle([0.0, 0.0, 1.0], [theta])
    err = shell_error(sk, [], [Channel(0, None, "rotation", "LINEAR", np.array([0.0]), q)],
                      [0.0], shell=shell)  # fmt: skip
    chord = 2.0 * np.sin(theta / 2.0)
    np.testing.assert_allclose(err.errors[0, :n], chord * (np.arange(n) + shell), rtol=1e-10)
    assert err.errors[0, 6] == pytest.approx(chord * np.hypot(2.0 + shell, 0.0), rel=1e-10)
    # the same error at joint 3 moves joints 3, 4, 5 only
    err = shell_error(sk, [], [Channel(3, None, "rotation", "LINEAR", np.array([0.0]), q)],
                      [0.0], shell=shell)  # fmt: skip
    np.testing.assert_allclose(err.errors[0, :3], 0.0, atol=0.0)
    np.testing.assert_allclose(err.errors[0, 3:n], chord * (np.arange(3) + shell), rtol=1e-10)
    assert err.errors[0, 6] == 0.0


def test_row_blocks_of_frames_match_the_reference(monkeypatch):
    # the parallel twins cut the frames into blocks; with as many frames as joints the
    # per-joint tables (order, parents) have the frames' length and must still pass whole
    import quatbatch._jit as jit

    monkeypatch.setattr(jit, "PARALLEL_THRESHOLD", 0)
    nf = nj = 9
    rng = np.random.default_rng(21)
    parents = [-1, 0, 1, 1, 3, 0, 5, 6, 2]
    offsets = rng.normal(size=(nj, 3))
    times = np.arange(nf, dtype=float)
    t1 = offsets + rng.normal(0.0, 0.1, (nf, nj, 3))
    s1 = 1.0 + rng.normal(0.0, 0.05, (nf, nj, 3))
    rot1 = [Rotation.random(nf, random_state=40 + j) for j in range(nj)]
    channels = []
    for j in range(nj):
        channels.append(Channel(j, None, "rotation", "LINEAR", times,
                                rot1[j].as_quat(scalar_first=True)))  # fmt: skip
        channels.append(Channel(j, None, "translation", "LINEAR", times, t1[:, j]))
        channels.append(Channel(j, None, "scale", "LINEAR", times, s1[:, j]))
    sk = Skeleton(parents, translation=offsets)
    err = shell_error(sk, [], channels, times, shell=0.4)
    still = [Rotation.identity(nf)] * nj
    ref = np.linalg.norm(
        reference_vertices(parents, np.broadcast_to(offsets, (nf, nj, 3)), still,
                           np.ones((nf, nj, 3)), 0.4)
        - reference_vertices(parents, t1, rot1, s1, 0.4),
        axis=-1,
    ).max(axis=-1)  # fmt: skip
    np.testing.assert_allclose(err.errors, ref, rtol=1e-10, atol=1e-12)


def test_translation_and_scale_errors():
    sk = Skeleton([-1, 0], translation=[[0, 0, 0], [1, 0, 0]])
    move = Channel(0, None, "translation", "LINEAR", np.array([0.0]), np.array([[0.0, 0.2, 0.0]]))
    err = shell_error(sk, [], [move], [0.0], shell=1.0)
    np.testing.assert_allclose(err.errors, [[0.2, 0.2]], rtol=1e-12)
    # the root scaled by 2: the child moves from x = 1 to 2, its x vertex from 2 to 4
    grow = Channel(0, None, "scale", "LINEAR", np.array([0.0]), np.array([[2.0, 2.0, 2.0]]))
    err = shell_error(sk, [], [grow], [0.0], shell=1.0)
    np.testing.assert_allclose(err.errors, [[1.0, 2.0]], rtol=1e-12)


def test_evaluator_bad_input():
    sk = Skeleton([-1])
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="`shell`"):
            shell_error(sk, [], [], [0.0], shell=bad)
    with pytest.raises(TypeError, match="`shell`"):
        shell_error(sk, [], [], [0.0], shell="3")
    with pytest.raises(ValueError, match="cycle"):
        Skeleton([1, 2, 0])
    far = Channel(4, None, "rotation", "LINEAR", np.array([0.0]), np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="not a joint"):
        shell_error(sk, [far], [], [0.0], shell=1.0)


# --------------------------------------------------------------------------- compress

#: ACL's defaults in the CMU files' units (about 5.6 cm: their thigh + shin, LeftUpLeg to
#: LeftFoot, is 14.65 units, an adult's 82 cm).
CMU_UNIT_CM = 5.6


def reference_errors(parents, t0, m0, s0, t1, m1, s1, shell):
    """Shell errors (F, J) from 4x4 products in NumPy, vectorized over frames (m: (F, J, 3, 3))."""
    nf, nj = t0.shape[:2]

    def world(t, m, s):
        out = np.empty((nf, nj, 4, 4))
        for j in range(nj):  # parents first in every skeleton used here
            loc = np.zeros((nf, 4, 4))
            loc[:, :3, :3] = m[:, j] * s[:, j, None, :]
            loc[:, :3, 3] = t[:, j]
            loc[:, 3, 3] = 1.0
            out[:, j] = loc if parents[j] < 0 else out[:, parents[j]] @ loc
        return out

    verts = np.concatenate([shell * np.eye(3), np.ones((1, 3))])  # columns: the 3 vertices
    a, b = world(t0, m0, s0) @ verts, world(t1, m1, s1) @ verts
    return np.linalg.norm(a[..., :3, :] - b[..., :3, :], axis=-2).max(axis=-1)


def written_pose(path, frames):
    """Parents and local TRS (matrices from scipy) at `frames` of a written file, via its reader."""
    nodes = gltf.load_nodes(path)
    [anim] = gltf.load_animations(path)
    nf, nj = frames.shape[0], len(nodes)
    t = np.array([[n.translation for n in nodes]] * nf, dtype=np.float64)
    q = np.array([[n.rotation for n in nodes]] * nf, dtype=np.float64)
    s = np.array([[n.scale for n in nodes]] * nf, dtype=np.float64)
    for ch in anim.channels:
        v = ch.sample(frames).astype(np.float64)
        {"translation": t, "rotation": q, "scale": s}[ch.path][:, ch.node] = v
    m = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(nf, nj, 3, 3)
    return nodes, anim, t, m, s


def segments_ok(anim, frames):
    """Whether no rotation segment that skips frames spans 120 degrees or more (scipy angles)."""
    index = {float(np.float32(x)): i for i, x in enumerate(frames)}
    skipped = 0
    for ch in anim.channels:
        if ch.path != "rotation" or len(ch.times) < 2:
            continue
        at = np.array([index[float(x)] for x in ch.times])
        r = Rotation.from_quat(ch.values.astype(np.float64), scalar_first=True)
        angle = (r[:-1].inv() * r[1:]).magnitude()
        skips = np.diff(at) > 1
        skipped += int(skips.sum())
        if np.any(skips & (angle >= np.radians(120.0))):
            return False, skipped
    return True, skipped


@needs_data
@pytest.mark.parametrize(
    ("name", "unit_cm"), [("cmu_01_01", CMU_UNIT_CM), ("cmu_01_03", CMU_UNIT_CM),
                          ("Boxing_Toes", 1.0)]  # its knee to ankle: 43.4 units
)  # fmt: skip
def test_compress_bvh_bound_on_written_file(tmp_path, name, unit_cm):
    precision, shell = 0.01 / unit_cm, 3.0 / unit_cm  # ACL's defaults
    src = BVH_DIR / f"{name}.bvh"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Boxing_Toes' frame count
        m = bvh.load(src)
        dst = tmp_path / f"{name}.glb"
        report = compress(src, dst, precision=precision, shell=shell)
    frames = np.arange(m.n_frames) * m.frame_time
    nodes, anim, t1, m1, s1 = written_pose(dst, frames.astype(np.float32))
    # the source, independently: scipy's Euler angles, the BVH offsets and positions
    nj, nf = m.n_joints, m.n_frames
    assert [n.name for n in nodes[:nj]] == m.names
    t0 = np.array(t1)  # end sites: their rest offsets, as written
    t0[:, :nj] = m.offsets
    for j, chs in enumerate(m.channels):
        if any(c.endswith("position") for c in chs):
            t0[:, j] = m.positions[:, j]
    np.testing.assert_allclose(t0[0, nj:], m.end_site_offsets, rtol=1e-6)
    m0 = np.array(m1)
    for j in range(nj):
        m0[:, j] = Rotation.from_euler(m.orders[j], m.euler[:, j], degrees=True).as_matrix()
    parents = [n.parent for n in nodes]
    err = reference_errors(parents, t0, m0, np.ones((nf, len(nodes), 3)), t1, m1, s1, shell)
    assert err.max() <= precision
    assert report["max_error"] == pytest.approx(err.max(), rel=1e-3, abs=1e-7)
    assert report["raw_bytes"] == 40 * nj * nf
    assert report["bytes_after"] < report["raw_bytes"] / 3
    ok, _ = segments_ok(anim, frames)
    assert ok


def gltf_files():
    if not GLTF_DIR.is_dir():
        return []
    return sorted(p for p in GLTF_DIR.rglob("*") if p.suffix in (".gltf", ".glb"))


@needs_data
@pytest.mark.parametrize("src", gltf_files(), ids=lambda p: p.name)
def test_compress_every_gltf_bound_on_written_file(tmp_path, src):
    precision, shell = 1e-3, 0.05
    dst = tmp_path / f"out{'.gltf' if src.suffix == '.glb' else '.glb'}"  # the other container
    report = compress(src, dst, precision=precision, shell=shell)
    before = gltf.load_animations(src)
    after = gltf.load_animations(dst)
    assert len(after) == len(before)
    nodes = gltf.load_nodes(src)
    parents = [n.parent for n in nodes]
    order = np.argsort([len(_chain(parents, j)) for j in range(len(nodes))], kind="stable")
    worst = 0.0
    for a, b in zip(before, after, strict=True):
        frames = np.unique(np.concatenate([ch.times for ch in a.channels]))
        poses = [_pose(nodes, anim, frames) for anim in (a, b)]
        new = {j: i for i, j in enumerate(order)}
        p_sorted = [-1 if parents[j] < 0 else new[parents[j]] for j in order]
        err = reference_errors(p_sorted, *[x[:, order] for x in poses[0]],
                               *[x[:, order] for x in poses[1]], shell)  # fmt: skip
        worst = max(worst, float(err.max()) if err.size else 0.0)
        ok, _ = segments_ok(b, frames.astype(np.float32)) if _all_linear(a) else (True, 0)
        assert ok
    assert worst <= precision
    assert report["max_error"] >= worst * (1 - 1e-3) - 1e-9  # the report saw at least as much
    assert report["bytes_after"] <= report["bytes_before"]  # never larger than the input's keys


def _chain(parents, j):
    out = [j]
    while parents[out[-1]] >= 0:
        out.append(parents[out[-1]])
    return out


def _all_linear(anim):
    return all(ch.interpolation == "LINEAR" for ch in anim.channels)


def _pose(nodes, anim, frames):
    nf, nj = frames.shape[0], len(nodes)
    t = np.array([[n.translation for n in nodes]] * nf, dtype=np.float64)
    q = np.array([[n.rotation for n in nodes]] * nf, dtype=np.float64)
    s = np.array([[n.scale for n in nodes]] * nf, dtype=np.float64)
    for ch in anim.channels:
        if ch.path != "weights":
            {"translation": t, "rotation": q, "scale": s}[ch.path][:, ch.node] = ch.sample(frames)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    m = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(nf, nj, 3, 3)
    return t, m, s


def _scene(tmp_path, channels, nodes=None, name="src.glb"):
    nodes = nodes or [Node("root"), Node("arm", 0, translation=[1.0, 0.0, 0.0]),
                      Node("hand", 1, translation=[1.0, 0.0, 0.0])]  # fmt: skip
    return save_scene(tmp_path / name, nodes, [Animation("a", channels)], bones=False)


def test_no_new_segment_of_120_degrees(tmp_path):
    # a steady spin of 50 degrees per key: slerp over any span reproduces it exactly, so
    # only the segment rule keeps keys: two keys apart make 100 degrees, three 150
    t = np.arange(13.0)
    spin = qb.from_axis_angle([0.0, 0.0, 1.0], np.radians(50.0) * t)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t, spin)])
    dst = tmp_path / "out.glb"
    compress(src, dst, precision=1e-2, shell=1.0)
    [anim] = gltf.load_animations(dst)
    ok, skipped = segments_ok(anim, t)
    assert ok and skipped > 0  # keys were dropped, never across 120 degrees
    ch = anim.channels[0]
    r = Rotation.from_quat(ch.values.astype(np.float64), scalar_first=True)
    assert np.all((r[:-1].inv() * r[1:]).magnitude() < np.radians(120.0))


def test_constant_channels_collapse(tmp_path):
    t = np.linspace(0.0, 1.0, 50)
    fixed = qb.from_axis_angle([1.0, 0.0, 0.0], np.full(50, 0.7))  # constant, not the rest
    rest = np.tile([1.0, 0.0, 0.0], (50, 1))  # equals the hand's rest translation
    moving = qb.from_axis_angle([0.0, 0.0, 1.0], np.sin(3.0 * t))
    src = _scene(tmp_path, [
        Channel(0, "root", "rotation", "LINEAR", t, fixed),
        Channel(2, "hand", "translation", "LINEAR", t, rest),
        Channel(1, "arm", "rotation", "LINEAR", t, moving),
    ])  # fmt: skip
    dst = tmp_path / "out.gltf"
    report = compress(src, dst, precision=0.02, shell=0.1)
    [anim] = gltf.load_animations(dst)
    by = {(ch.node, ch.path): ch for ch in anim.channels}
    assert set(by) == {(0, "rotation"), (1, "rotation")}  # the rest translation is dropped
    assert len(by[0, "rotation"].times) == 1
    np.testing.assert_allclose(
        Rotation.from_quat(by[0, "rotation"].values.astype(float), scalar_first=True).magnitude(),
        0.7, atol=1e-4)  # fmt: skip
    assert 2 < len(by[1, "rotation"].times) < 50
    assert report["keys_after"] == {"rotation": len(by[1, "rotation"].times) + 1, "translation": 0}
    doc = json.loads(dst.read_text())
    inputs = [s["input"] for s in doc["animations"][0]["samplers"]]
    assert len(inputs) == 2


def _component_types(path):
    doc = json.loads(path.read_text())
    acc = doc["accessors"]
    return [acc[s["output"]]["componentType"] for s in doc["animations"][0]["samplers"]]


@pytest.mark.parametrize("path", ["translation", "scale", "weights"])
def test_componentwise_reduction_at_tolerance_zero_drops_exactly_reproduced_keys(path):
    # the componentwise twin of reduce_keys (translations, scales; weights measured by
    # their largest component): at tolerance 0 a key goes only where the line through
    # its neighbours, computed as a reader does from the float32 keys, gives it back
    # exactly: constant values and values linear in time with binary-exact steps
    from quatbatch.compress.search import Plan, _reduce

    frames = np.arange(10.0)
    width = 2 if path == "weights" else 3
    tracks = {
        "constant": np.tile([1.0, -2.0, 0.5][:width], (10, 1)),
        "zero": np.zeros((10, width)),
        "linear": np.stack([frames, 2.0 * frames, -0.25 * frames][:width], axis=1),
    }
    for name, values in tracks.items():
        plan = Plan(0, path, "LINEAR", values, np.zeros(0, np.intp), tolerance=0.0)
        keep = _reduce(plan, frames, "float32")
        np.testing.assert_array_equal(keep, [0, 9], err_msg=name)
        back = Channel(0, None, path, "LINEAR", frames[keep].astype(np.float32),
                       values[keep].astype(np.float32)).sample(frames)  # fmt: skip
        np.testing.assert_array_equal(back, values)  # what a reader gets: exactly the values
    bump = tracks["linear"].copy()
    bump[5, 0] += 2.0**-10  # one key off the line: it and its neighbours stay
    plan = Plan(0, path, "LINEAR", bump, np.zeros(0, np.intp), tolerance=0.0)
    np.testing.assert_array_equal(_reduce(plan, frames, "float32"), [0, 4, 5, 6, 9])


def test_int8_only_when_it_fits(tmp_path):
    t = np.linspace(0.0, 1.0, 30)
    q = qb.from_axis_angle([0.0, 0.0, 1.0], 0.5 * t**2)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t, q)])
    # int8 keys are off by up to ~1/127 per component: about 0.01 rad, 0.03 at reach 2.1
    loose, tight = tmp_path / "loose.gltf", tmp_path / "tight.gltf"
    compress(src, loose, precision=0.2, shell=0.1)
    compress(src, tight, precision=1e-3, shell=0.1)
    assert _component_types(loose) == [5120]  # BYTE
    assert _component_types(tight) == [5122]  # SHORT
    # the int8 keys: their own quantization error times the reach still fits 0.2
    [anim] = gltf.load_animations(loose)
    r = Rotation.from_quat(anim.channels[0].values.astype(float), scalar_first=True)
    exact = Rotation.from_quat(qb.sample(t, q, anim.channels[0].times.astype(float)),
                               scalar_first=True)  # fmt: skip
    assert np.all((r.inv() * exact).magnitude() * 2.1 <= 0.2)


@needs_data
def test_too_tight_bound_keeps_input_keys(tmp_path):
    src = GLTF_DIR / "RiggedSimple" / "RiggedSimple.gltf"
    dst = tmp_path / "out.glb"
    report = compress(src, dst, precision=1e-9, shell=0.05)
    assert report["max_error"] <= 1e-9
    [a] = gltf.load_animations(src)
    [b] = gltf.load_animations(dst)
    moving = {(c.node, c.path): c for c in a.channels}
    for ch in b.channels:  # input keys only (where a key is exactly on a line it may go),
        old = moving[ch.node, ch.path]  # stored exactly: float32, no quantization
        at = np.searchsorted(old.times, ch.times)
        np.testing.assert_array_equal(old.times[at], ch.times)
        v = old.values[at].astype(np.float64)
        if ch.path == "rotation":  # written normalized, to the float32 rounding
            v /= np.linalg.norm(v, axis=-1, keepdims=True)
        np.testing.assert_allclose(ch.values, v, rtol=0.0, atol=2 * EPS32)
    types = {t for t in _component_types_glb(dst)}
    assert types == {5126}


def _component_types_glb(path):
    from quatbatch.io.gltf.container import Document

    doc = Document(path).json
    return [
        doc["accessors"][s["output"]]["componentType"] for s in doc["animations"][0]["samplers"]
    ]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"precision": 0.0, "shell": 1.0}, "`precision`"),
        ({"precision": -1.0, "shell": 1.0}, "`precision`"),
        ({"precision": 1.0, "shell": 0.0}, "`shell`"),
        ({"precision": 1.0, "shell": -2.0}, "`shell`"),
    ],
)
def test_bad_numbers_leave_no_output(tmp_path, kwargs, match):
    t = np.arange(3.0)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t,
                                    qb.from_axis_angle([0.0, 0.0, 1.0], t))])  # fmt: skip
    with pytest.raises(ValueError, match=match):
        compress(src, tmp_path / "out.glb", **kwargs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src.glb"]


def test_bad_files_leave_no_output(tmp_path):
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"not a glb at all")
    with pytest.raises(ValueError, match=r"junk\.glb"):
        compress(junk, tmp_path / "out.glb", precision=1.0, shell=1.0)
    cyclic = tmp_path / "cycle.gltf"
    cyclic.write_text(json.dumps({"asset": {"version": "2.0"},
                                  "nodes": [{"children": [1]}, {"children": [0]}]}))  # fmt: skip
    with pytest.raises(ValueError, match=r"cycle|two parents"):
        compress(cyclic, tmp_path / "out.glb", precision=1.0, shell=1.0)
    with pytest.raises(ValueError, match="`dst`"):
        compress(junk, tmp_path / "out.bvh", precision=1.0, shell=1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cycle.gltf", "junk.glb"]


def test_failed_bound_leaves_no_output(tmp_path, monkeypatch):
    from quatbatch.compress import api

    t = np.arange(3.0)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t,
                                    qb.from_axis_angle([0.0, 0.0, 1.0], t))])  # fmt: skip

    def fail(*args):
        raise ValueError("the written file's shell error exceeds the precision")

    monkeypatch.setattr(api, "_measure", fail)
    with pytest.raises(ValueError, match="exceeds"):
        compress(src, tmp_path / "out.gltf", precision=1.0, shell=1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src.glb"]  # no temporary folder


# The last line of defence: whatever was planned, the written file is read back and
# measured; a file worse than planned is refused and nothing is left. Each test below
# makes the written file worse than the plan by corrupting one stored key on its way
# into the file (below everything that planned it), so each check runs on a real file.


def _corrupt_encoder(monkeypatch, turn):
    """Route the writer's integer encoder of rotation keys through one that stores the
    middle key of every channel as ``turn`` instead (the plan is made with the real one)."""
    from quatbatch.io.gltf import layout as write  # the one glTF writer, compress's too

    encode = write.encode_normalized
    corrupted = []

    def corrupt(values, storage, where="`values`"):
        data = encode(values, storage, where)
        k = len(data) // 2
        data[k] = encode(qb.to_xyzw(turn)[None], storage)[0]
        corrupted.append(k)
        return data

    monkeypatch.setattr(write, "encode_normalized", corrupt)
    return corrupted


def _left_in(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_file_worse_than_planned_is_refused_on_its_shell_error(tmp_path, monkeypatch, suffix):
    t = np.linspace(0.0, 1.0, 30)
    q = qb.from_axis_angle([0.0, 0.0, 1.0], 0.5 * t**2)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t, q)])
    corrupted = _corrupt_encoder(monkeypatch, qb.from_axis_angle([1.0, 0.0, 0.0], 0.5))
    with pytest.raises(ValueError, match=r"the written file's shell error \S+ exceeds the "
                       r"precision 0\.001 at \{'clip': 0, .*\}: nothing written"):  # fmt: skip
        compress(src, tmp_path / f"out{suffix}", precision=1e-3, shell=0.1)
    assert corrupted  # the keys were stored as integers, through the corrupted encoder
    assert _left_in(tmp_path) == ["src.glb"]  # no output, no .bin, no temporary folder


def test_file_whose_weights_are_worse_than_planned_is_refused(tmp_path, monkeypatch):
    from conftest import write_morph_gltf

    from quatbatch.io.gltf import write  # the one glTF writer, compress's too

    t = np.linspace(0.0, 2.0, 61)
    src = write_morph_gltf(tmp_path / "morph.gltf", t, np.stack([0.5 + 0.5 * np.sin(3 * t),
                                                              0.5 - 0.5 * np.cos(2 * t)], 1))
    layout = write.with_animations

    def corrupt(doc, animations, storages, **options):  # one weight off by 0.01 (tol 0.001)
        new, data, laid = layout(doc, animations, storages, **options)
        [sampler] = new["animations"][0]["samplers"]
        out = new["accessors"][sampler["output"]]
        at = out["byteOffset"] + 4 * (out["count"] // 2)
        data = bytearray(data)
        value = np.frombuffer(bytes(data[at : at + 4]), "<f4")[0]
        data[at : at + 4] = np.float32(value + 0.01).tobytes()
        return new, bytes(data), laid

    monkeypatch.setattr(write, "with_animations", corrupt)
    with pytest.raises(ValueError, match=r"morph weights of node 0 exceed `weights_tolerance`"):
        compress(src, tmp_path / "out.glb", precision=1e-3, shell=0.1, weights_tolerance=1e-3)
    assert _left_in(tmp_path) == ["morph.gltf"]


def test_file_with_a_longer_segment_than_planned_is_refused(tmp_path, monkeypatch):
    # a steady spin of 30 degrees per key keeps segments of 3 or 4 frames (exact, under
    # 120 degrees; one key would move the hand's vertices by up to 4); the middle kept key
    # stored 60 degrees further on moves them by 2 sin(30 deg) 2 = 2, within the precision
    # of 3, and makes the segment before it 150 degrees or more: the segment check alone
    # refuses the file
    t = np.arange(13.0)
    spin = qb.from_axis_angle([0.0, 0.0, 1.0], np.radians(30.0) * t)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t, spin)])
    plain = tmp_path / "plain" / "out.glb"
    compress(src, plain, precision=3.0, shell=1.0)
    [anim] = gltf.load_animations(plain)
    kept = anim.channels[0].times.astype(int)  # the plan, which the corruption builds on
    middle = len(kept) // 2
    assert kept[middle] - kept[middle - 1] >= 3
    turn = np.radians(30.0 * kept[middle] + 60.0)
    _corrupt_encoder(monkeypatch, qb.from_axis_angle([0.0, 0.0, 1.0], turn))
    with pytest.raises(ValueError, match=r"new rotation segment of 120 degrees or more on node 1"):
        compress(src, tmp_path / "out.glb", precision=3.0, shell=1.0)
    assert _left_in(tmp_path) == ["plain", "src.glb"]


def test_compress_file_lines_and_report(tmp_path):
    from quatbatch.cli.compress import compress_file, report_path

    t = np.linspace(0.0, 1.0, 40)
    src = _scene(tmp_path, [Channel(1, "arm", "rotation", "LINEAR", t,
                                    qb.from_axis_angle([0.0, 0.0, 1.0], t))])  # fmt: skip
    dst = tmp_path / "out.glb"
    lines = compress_file(src, dst, {"precision": 1e-3, "shell": 0.1, "report": True})
    report = json.loads(report_path(dst).read_text())
    assert report["keys_before"] == {"rotation": 40} and report["keys_after"]["rotation"] == 2
    assert report["max_error"] <= 1e-3
    assert report["raw_bytes"] == 40 * 40  # one animated joint, 40 frames
    assert "rotation 40 -> 2" in lines[0] and str(report_path(dst)) in lines[1]
    # the values are the library's to check (the command line reads them with its rule)
    for opts, error, match in (({"precision": -1, "shell": 1}, ValueError, "`precision`"),
                               ({"precision": 1, "shell": 0}, ValueError, "`shell`"),
                               ({"shell": 1}, TypeError, "`precision` to be a real number"),
                               ({"precision": 1, "shell": 1, "scale": -1}, ValueError, "`scale`"),
                               ({"precision": 1, "shell": 1, "weights_tolerance": -1}, ValueError,
                                "`weights_tolerance`")):  # fmt: skip
        with pytest.raises(error, match=match):
            compress_file(src, tmp_path / "bad.glb", opts)
    assert not (tmp_path / "bad.glb").exists()


@needs_data
def test_command_line_writes_what_the_library_writes(tmp_path, capsys):
    """`quatbatch compress` is the library call: the same bytes, its report, its errors."""
    from quatbatch import cli

    src = BVH_DIR / "cmu_01_01.bvh"
    precision, shell = 0.01 / CMU_UNIT_CM, 3.0 / CMU_UNIT_CM
    args = ["compress", str(src), "-o", str(tmp_path / "cli.glb"), "--precision",
            str(precision), "--shell", str(shell), "--report"]  # fmt: skip
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "measured on the written file" in out
    report = compress(src, tmp_path / "lib.glb", precision=precision, shell=shell)
    assert (tmp_path / "cli.glb").read_bytes() == (tmp_path / "lib.glb").read_bytes()
    written = json.loads((tmp_path / "cli.report.json").read_text())
    assert written["max_error"] == pytest.approx(report["max_error"])
    assert written["max_error"] <= precision
    assert cli.main(args) == 1  # exists: not replaced without --force
    assert "exists (use --force" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        cli.main(["compress", str(src), "-o", str(tmp_path / "x.glb"), "--precision", "0",
                  "--shell", "3"])  # fmt: skip
    assert stop.value.code == 2 and not (tmp_path / "x.glb").exists()
