"""Tests for quatbatch.kinematics: Euler filter, forward kinematics, angular velocity.

External oracles: scipy's ``Rotation`` (Euler decomposition, products, apply,
``RotationSpline`` derivatives), closed forms (constant-rate rotation), and the
real CMU motion-capture skeleton in the team's shared data folder.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import (
    EPS32,
    EPS64,
    EULER_SEQS,
    SHARED_DATA,
    assert_same_rotation,
    edge_quaternions,
    euler_jump_bound,
    random_quaternions,
)
from scipy.spatial.transform import Rotation, RotationSpline

import quatbatch as qb

CMU = SHARED_DATA / "bvh" / "cmu_01_03.bvh"


def _eps(dtype):
    return EPS32 if dtype == np.float32 else EPS64


def _quat(r: Rotation) -> np.ndarray:
    return r.as_quat(scalar_first=True)


def _rot(q) -> Rotation:
    return Rotation.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def _layouts(a: np.ndarray):
    """The same values as a Fortran array, a strided view, and a read-only array."""
    f = np.asfortranarray(a)
    big = np.zeros((*a.shape[:-1], 2 * a.shape[-1]), dtype=a.dtype)
    big[..., ::2] = a
    ro = a.copy()
    ro.flags.writeable = False
    return {"fortran": f, "strided": big[..., ::2], "readonly": ro}


# --------------------------------------------------------------------------- BVH (test-local)


def _read_bvh(path):
    """Joints, parents, offsets, channel names and the motion rows of a BVH file."""
    lines = path.read_text().splitlines()
    names, parents, offsets, channels = [], [], [], []
    stack, current = [], None
    for n, line in enumerate(lines):
        tok = line.split()
        if not tok:
            continue
        if tok[0] in ("ROOT", "JOINT"):
            parents.append(stack[-1] if stack else -1)
            names.append(tok[1])
            current = len(names) - 1
        elif tok[0] == "End":
            current = None
        elif tok[0] == "{":
            stack.append(current)
        elif tok[0] == "}":
            stack.pop()
        elif tok[0] == "OFFSET" and current is not None and len(offsets) == current:
            offsets.append([float(v) for v in tok[1:4]])
        elif tok[0] == "CHANNELS":
            channels.append(tok[2:])
        elif tok[0] == "MOTION":
            motion = np.loadtxt(lines[n + 3 :], ndmin=2)
            break
    col, rot_cols, seqs, pos_cols = 0, [], [], None
    for j, ch in enumerate(channels):
        rc = [c for c in ch if c.endswith("rotation")]
        # "Zrotation Yrotation Xrotation": R = Rz Ry Rx applied to the child, i.e. intrinsic "ZYX".
        seqs.append("".join(c[0] for c in rc))
        rot_cols.append([col + ch.index(c) for c in rc])
        if j == 0:
            pos_cols = [col + ch.index(f"{a}position") for a in "XYZ"]
        col += len(ch)
    assert col == motion.shape[1]
    return {
        "names": names,
        "parents": np.array(parents),
        "offsets": np.array(offsets),
        "seqs": seqs,
        "euler": np.stack([motion[:, c] for c in rot_cols], axis=1),  # (F, J, 3) degrees
        "root": motion[:, pos_cols],
    }


@pytest.fixture(scope="module")
def cmu():
    if not CMU.exists():
        pytest.skip(f"real-data check: {CMU} is absent (the team's shared data folder)")
    bvh = _read_bvh(CMU)
    assert bvh["euler"].shape == (4511, 31, 3)
    assert set(bvh["seqs"]) == {"ZYX"}
    return bvh


# --------------------------------------------------------------------------- unwrap_euler


def _synthetic(seq: str, n: int = 1500, phase: float = 0.0) -> np.ndarray:
    """A smooth Euler curve (degrees) that crosses the principal range of the middle angle.

    The first and third angles turn several times; the middle one crosses +-90
    (asymmetric sequences) or 0 and 180 (symmetric ones), so a decomposer must
    switch to the other solution there. No sample is within 0.02 degrees of gimbal lock.
    ``phase`` changes the first and third angles only.
    """
    s = np.linspace(0.0, 1.0, n)
    a = 720.0 * s + 30.0 * np.sin(7.0 * s + phase)
    c = -540.0 * s + 50.0 * np.cos(5.0 * s + 2 * phase)
    if seq[0].lower() == seq[2].lower():
        b = 40.0 + 160.0 * np.sin(2 * np.pi * 1.5 * s + 0.1)
        lock = np.minimum(np.abs(b), np.abs(np.abs(b) - 180.0))
    else:
        b = 100.0 * np.sin(2 * np.pi * 1.5 * s)
        lock = np.abs(np.abs(b) - 90.0)
    assert lock.min() > 0.02
    return np.stack([a, b, c], axis=-1)


def _wrapped(seq, angles, degrees=True):
    return Rotation.from_euler(seq, angles, degrees=degrees).as_euler(seq, degrees=degrees)


def _expect_shifted(out, orig, wrapped0, atol, turn=360.0):
    """``out`` equals ``orig`` up to one constant multiple of a turn per angle."""
    shift = turn * np.round((wrapped0 - orig[..., :1, :]) / turn)
    np.testing.assert_allclose(out, orig + shift, rtol=0, atol=atol)


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_unwrap_euler_all_sequences_restore_smooth_curve(seq):
    orig = _synthetic(seq)
    wrapped = _wrapped(seq, orig)
    assert np.abs(np.diff(wrapped, axis=0)).max() > 170  # the input does jump
    out = qb.unwrap_euler(wrapped, seq, degrees=True)
    # Tolerance: scipy's decomposition near (not at) gimbal lock, ~eps / cos(b) degrees.
    _expect_shifted(out, orig, wrapped[:1], atol=1e-8)
    assert np.abs(np.diff(out, axis=0)).max() < 5
    # The alternative solution was needed: the middle angle leaves the principal range.
    mid = out[:, 1]
    assert (
        (mid.max() > 90 and mid.min() < -90)
        if seq[0] != seq[2]
        else (mid.min() < 0 < mid.max() - 180)
    )
    # Every frame encodes the input rotation.
    assert_same_rotation(
        _quat(Rotation.from_euler(seq, out, degrees=True)),
        _quat(Rotation.from_euler(seq, wrapped, degrees=True)),
        atol=64 * EPS64,
    )


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_unwrap_euler_radians(seq):
    orig = np.radians(_synthetic(seq))
    wrapped = _wrapped(seq, orig, degrees=False)
    out = qb.unwrap_euler(wrapped, seq)
    _expect_shifted(out, orig, wrapped[:1], atol=1e-10, turn=2 * np.pi)


def test_unwrap_euler_float32(dtype):
    orig = _synthetic("ZXY")
    wrapped = _wrapped("ZXY", orig).astype(dtype)
    out = qb.unwrap_euler(wrapped, "ZXY", degrees=True)
    assert out.dtype == dtype
    # Rounding of the input (<= 180) and of the shifted output (<= 900 degrees).
    atol = 1e-8 if dtype == np.float64 else 4 * EPS32 * 1024
    _expect_shifted(out, orig, wrapped[:1].astype(np.float64), atol=atol)


def test_unwrap_euler_alternative_solution_by_hand():
    # (180, 80, 180) in "ZYX" is (0, 100, 0): pitch past 90 comes back from scipy
    # as the other solution.
    wrapped = _wrapped("ZYX", [[0.0, 80.0, 0.0], [0.0, 100.0, 0.0]])
    np.testing.assert_allclose(np.abs(wrapped[1]), [180, 80, 180], atol=1e-12)
    out = qb.unwrap_euler(wrapped, "ZYX", degrees=True)
    np.testing.assert_allclose(out, [[0, 80, 0], [0, 100, 0]], atol=1e-12)
    # Symmetric: (10, -5, 20) comes back as (-170, 5, -160).
    wrapped = _wrapped("zxz", [[10.0, 5.0, 20.0], [10.0, -5.0, 20.0]])
    np.testing.assert_allclose(wrapped[1], [-170, 5, -160], atol=1e-12)
    out = qb.unwrap_euler(wrapped, "zxz", degrees=True)
    np.testing.assert_allclose(out, [[10, 5, 20], [10, -5, 20]], atol=1e-12)


def test_unwrap_euler_plain_turns():
    out = qb.unwrap_euler([[170.0, 10, -175], [-170, 10, 175], [-90, 10, 0]], "xyz", degrees=True)
    np.testing.assert_array_equal(out, [[170, 10, -175], [190, 10, -185], [270, 10, -360]])


@pytest.mark.usefixtures("parallel_path")
def test_unwrap_euler_axis_and_batches():
    seqs = ["XYZ", "ZYX", "xzx", "yzy", "zxy", "XZX"]
    orig = np.stack([_synthetic(s, phase=0.3 * i) for i, s in enumerate(seqs)], axis=1)  # (K, 6, 3)
    wrapped = np.stack([_wrapped(s, orig[:, i]) for i, s in enumerate(seqs)], axis=1)
    # The filter depends only on symmetry: one call handles tracks of different sequences
    # sharing symmetry, so split by it.
    asym = [0, 1, 4]
    o, w = orig[:, asym], wrapped[:, asym]
    base = qb.unwrap_euler(w, "xyz", degrees=True)
    _expect_shifted(np.moveaxis(base, 0, 1), np.moveaxis(o, 0, 1), w[:1].transpose(1, 0, 2), 1e-8)
    # Frames on axis 1 of (3, K, 3) and on axis 1 of (1, K, 3, 3).
    out = qb.unwrap_euler(np.moveaxis(w, 0, 1), "xyz", axis=1, degrees=True)
    np.testing.assert_array_equal(out, np.moveaxis(base, 0, 1))
    out = qb.unwrap_euler(w[None], "xyz", axis=-2, degrees=True)
    np.testing.assert_array_equal(out[0], base)
    sym = [2, 3, 5]
    out = qb.unwrap_euler(wrapped[:, sym], "zxz", degrees=True)
    for i, j in enumerate(sym):
        _expect_shifted(out[:, i], orig[:, j], wrapped[:1, j], 1e-8)


def test_unwrap_euler_layouts_and_input_unchanged():
    orig = _synthetic("YZX")
    wrapped = _wrapped("YZX", orig)
    for name, arr in _layouts(np.stack([wrapped, wrapped], axis=1)).items():
        before = arr.copy()
        out = qb.unwrap_euler(arr, "YZX", degrees=True)
        np.testing.assert_array_equal(arr, before, err_msg=name)
        for m in range(2):
            _expect_shifted(out[:, m], orig, wrapped[:1], 1e-8)
    # Frames taken two at a time (a strided frame axis) still filter.
    out = qb.unwrap_euler(wrapped[::2], "YZX", degrees=True)
    _expect_shifted(out, orig[::2], wrapped[:1], 1e-8)


def test_unwrap_euler_nonfinite_frames_are_skipped():
    orig = _synthetic("xyz")
    wrapped = _wrapped("xyz", orig)
    wrapped[100] = np.nan
    wrapped[500, 1] = np.inf
    out = qb.unwrap_euler(wrapped, "xyz", degrees=True)
    assert np.all(np.isnan(out[100]))
    assert out[500, 1] == np.inf
    good = np.ones(len(orig), bool)
    good[[100, 500]] = False
    _expect_shifted(out[good], orig[good], wrapped[:1], 1e-8)


def test_unwrap_euler_shapes_and_dtypes():
    assert qb.unwrap_euler(np.zeros((0, 3)), "xyz").shape == (0, 3)
    assert qb.unwrap_euler(np.zeros((4, 0, 3)), "xyz").shape == (4, 0, 3)
    assert qb.unwrap_euler(np.zeros((0, 5, 3)), "xyz", axis=1).shape == (0, 5, 3)
    out = qb.unwrap_euler([[1, 2, 3], [361, 2, 3]], "xyz", degrees=True)  # ints become float64
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, [[1, 2, 3], [1, 2, 3]])
    one = qb.unwrap_euler([[400.0, 2, 3]], "xyz", degrees=True)  # the first frame is kept
    np.testing.assert_array_equal(one, [[400, 2, 3]])


@pytest.mark.parametrize("seq", ["xyq", "xXy", "xxy", "xy", "xyzx", "", "XYY"])
def test_unwrap_euler_bad_seq(seq):
    with pytest.raises(ValueError, match="`seq`"):
        qb.unwrap_euler(np.zeros((2, 3)), seq)


def test_unwrap_euler_bad_input():
    with pytest.raises(TypeError, match="`seq` to be a str"):
        qb.unwrap_euler(np.zeros((2, 3)), 123)
    with pytest.raises(ValueError, match=r"`angles` to have shape \(\.\.\., 3\)"):
        qb.unwrap_euler(np.zeros((2, 4)), "xyz")
    with pytest.raises(ValueError, match=r"`angles`.*at least one frame axis"):
        qb.unwrap_euler(np.zeros(3), "xyz")
    with pytest.raises(ValueError, match="`axis`=2 is out of range"):
        qb.unwrap_euler(np.zeros((2, 2, 3)), "xyz", axis=2)
    with pytest.raises(TypeError, match="`axis` to be an integer"):
        qb.unwrap_euler(np.zeros((2, 3)), "xyz", axis=0.0)
    with pytest.raises(TypeError, match="`angles` to be an array of real numbers"):
        qb.unwrap_euler(np.zeros((2, 3), bool), "xyz")


def test_unwrap_euler_cmu(cmu):
    """Real mocap: angles beyond 360 degrees, decomposed again by scipy (wrapping them)."""
    euler, seq = cmu["euler"], "ZYX"
    rots = Rotation.from_euler(seq, euler.reshape(-1, 3), degrees=True)
    wrapped = rots.as_euler(seq, degrees=True).reshape(euler.shape)
    assert np.abs(euler).max() > 360
    out = qb.unwrap_euler(wrapped, seq, degrees=True)  # (F, J, 3), frames on axis 0
    assert_same_rotation(
        _quat(Rotation.from_euler(seq, out.reshape(-1, 3), degrees=True)),
        _quat(rots),
        atol=64 * EPS64,
    )
    # Jumps are judged where the motion itself is continuous: the file has a rest pose
    # in frame 0 and glitches of up to 175 degrees in the hands; those steps are left out.
    q = _quat(rots).reshape((*euler.shape[:2], 4))
    step = (_rot(q[1:].reshape(-1, 4)) * _rot(q[:-1].reshape(-1, 4)).inv()).magnitude()
    step = step.reshape(q.shape[0] - 1, q.shape[1])
    smooth = step < np.radians(30)
    assert smooth.mean() > 0.99
    jumps_in = np.abs(np.diff(wrapped, axis=0)).max(axis=-1)[smooth]
    jumps_out = np.abs(np.diff(out, axis=0)).max(axis=-1)[smooth]
    assert jumps_in.max() > 300  # scipy's wrapping does create jumps
    # No more than the turn allows, 1.1 step / |cos(pitch)| capped at 90 (conftest's
    # euler_jump_bound says why); a loose "< 90" would pass a filter that slips by 60.
    bound = euler_jump_bound(np.degrees(step), out[..., 1], symmetric=False)[smooth]
    over = np.flatnonzero(jumps_out > bound)
    assert over.size == 0, (over[:5], jumps_out[over[:5]], bound[over[:5]])


# --------------------------------------------------------------------------- forward_kinematics


def _fk_reference(local, parents, offsets=None, root=None):
    """Per-joint loop with scipy products and apply, in any joint order (recursive)."""
    nf, nj = local.shape[:2]
    rots: list = [None] * nj
    pos: list = [None] * nj

    def solve(j):
        if rots[j] is not None:
            return
        p = parents[j]
        lr = _rot(local[:, j])
        if p < 0:
            rots[j] = lr
            if offsets is not None:
                pos[j] = (np.zeros((nf, 3)) if root is None else root) + offsets[j]
        else:
            solve(p)
            rots[j] = rots[p] * lr
            if offsets is not None:
                pos[j] = pos[p] + rots[p].apply(offsets[j])

    for j in range(nj):
        solve(j)
    r = np.stack([_quat(x) for x in rots], axis=1)
    return r if offsets is None else (r, np.stack(pos, axis=1))


def _random_tree(nj, rng, roots=2):
    parents = np.array([-1 if j < roots else rng.integers(0, j) for j in range(nj)])
    return parents


def _shuffle(parents, perm):
    """Relabel joints: new joint i is old joint perm[i]."""
    inv = np.argsort(perm)
    old = parents[perm]
    return np.where(old < 0, -1, inv[np.maximum(old, 0)])


def test_forward_kinematics_cmu(cmu):
    euler = cmu["euler"][::7]  # every 7th frame keeps the test quick
    nf, nj = euler.shape[:2]
    local = _quat(Rotation.from_euler("ZYX", euler.reshape(-1, 3), degrees=True)).reshape(nf, nj, 4)
    root = cmu["root"][::7]
    rot, pos = qb.forward_kinematics(
        local, cmu["parents"], offsets=cmu["offsets"], root_positions=root
    )
    ref_rot, ref_pos = _fk_reference(local, cmu["parents"], cmu["offsets"], root)
    assert rot.shape == (nf, nj, 4) and pos.shape == (nf, nj, 3)
    # Chains are at most 8 deep; each product and rotation adds a few eps.
    assert_same_rotation(rot, ref_rot, atol=64 * EPS64)
    scale = np.abs(ref_pos).max()
    np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=64 * EPS64 * scale)
    # Rotations only.
    np.testing.assert_array_equal(qb.forward_kinematics(local, cmu["parents"]), rot)


@pytest.mark.usefixtures("parallel_path")
def test_forward_kinematics_random_trees_and_shuffled_order(dtype, rng):
    nf, nj = 300, 40
    parents = _random_tree(nj, rng, roots=3)
    local = random_quaternions(nf * nj, seed=3).reshape(nf, nj, 4)
    edges = edge_quaternions()
    local[0, :, :] = edges[:nj]
    local[1, :, :] = edges[-nj:]
    offsets = rng.normal(size=(nj, 3))
    root = rng.normal(size=(nf, 3)) * 10
    eps = _eps(dtype)
    args = [x.astype(dtype) for x in (local, offsets, root)]
    ref_rot, ref_pos = _fk_reference(
        *[x.astype(np.float64) for x in args[:1]],
        parents,
        args[1].astype(np.float64),
        args[2].astype(np.float64),
    )
    rot, pos = qb.forward_kinematics(args[0], parents, offsets=args[1], root_positions=args[2])
    assert rot.dtype == dtype and pos.dtype == dtype
    depth = 40  # a bound on the chain length
    assert_same_rotation(rot, ref_rot, atol=4 * depth * eps)
    np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=4 * depth * eps * np.abs(ref_pos).max())
    # Children before parents: the same skeleton under a random relabelling.
    perm = rng.permutation(nj)
    sp = _shuffle(parents, perm)
    assert np.any(sp >= np.arange(nj))  # some child precedes its parent
    rot_s, pos_s = qb.forward_kinematics(
        args[0][:, perm], sp, offsets=args[1][perm], root_positions=args[2]
    )
    ref_rot_s, ref_pos_s = _fk_reference(
        args[0][:, perm].astype(np.float64), sp, args[1][perm].astype(np.float64),
        args[2].astype(np.float64),
    )  # fmt: skip
    assert_same_rotation(rot_s, ref_rot_s, atol=4 * depth * eps)
    np.testing.assert_allclose(
        pos_s, ref_pos_s, rtol=0, atol=4 * depth * eps * np.abs(ref_pos).max()
    )
    np.testing.assert_array_equal(rot_s, rot[:, perm])
    np.testing.assert_array_equal(pos_s, pos[:, perm])


@pytest.mark.usefixtures("parallel_path")
def test_forward_kinematics_row_blocks_cut_frames_only(rng):
    # As many frames as joints: the per-joint tables (order, parents) have the
    # frames' length, and must still pass whole to every block of frames.
    nj = nf = 24
    parents = _random_tree(nj, rng, roots=2)
    local = random_quaternions(nf * nj, seed=5).reshape(nf, nj, 4)
    for offsets in (rng.normal(size=(nj, 3)), rng.normal(size=(nf, nj, 3))):
        root = rng.normal(size=(1, 3))  # one row, reused for every frame
        rot, pos = qb.forward_kinematics(local, parents, offsets=offsets, root_positions=root)
        off = np.broadcast_to(offsets, (nf, nj, 3)).copy()
        ref_rot, ref_pos = zip(*(_fk_reference(local[f:f + 1], parents, off[f], root)
                                 for f in range(nf)))  # fmt: skip
        assert_same_rotation(rot, np.concatenate(ref_rot), atol=4 * nj * EPS64)
        np.testing.assert_allclose(pos, np.concatenate(ref_pos), rtol=0, atol=1e-12)


def test_forward_kinematics_deep_chain():
    nj = 200
    parents = np.arange(nj) - 1
    local = random_quaternions(5 * nj, seed=9).reshape(5, nj, 4)
    offsets = np.tile([[0.0, 1.0, 0.0]], (nj, 1))
    rot, pos = qb.forward_kinematics(local, parents, offsets=offsets)
    ref_rot, ref_pos = _fk_reference(local, parents, offsets)
    assert_same_rotation(rot, ref_rot, atol=4 * nj * EPS64)
    np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=4 * nj * EPS64 * nj)
    # Reversed labels: the whole chain is children-first.
    rev = np.arange(nj)[::-1]
    rot_r, pos_r = qb.forward_kinematics(
        local[:, rev], _shuffle(parents, rev), offsets=offsets[rev]
    )
    np.testing.assert_array_equal(rot_r, rot[:, rev])
    np.testing.assert_array_equal(pos_r, pos[:, rev])


def test_forward_kinematics_shapes_broadcast_layouts():
    rng = np.random.default_rng(4)
    parents = np.array([-1, 0, 1, 1, -1, 4])
    nj = len(parents)
    local = random_quaternions(2 * 3 * nj, seed=5).reshape(2, 3, nj, 4)
    offsets = rng.normal(size=(nj, 3))
    root = rng.normal(size=(3, 3))  # broadcasts against the (2, 3) leading axes
    rot, pos = qb.forward_kinematics(local, parents, offsets=offsets, root_positions=root)
    assert rot.shape == (2, 3, nj, 4) and pos.shape == (2, 3, nj, 3)
    for a in range(2):
        ref_rot, ref_pos = _fk_reference(local[a], parents, offsets, root)
        assert_same_rotation(rot[a], ref_rot, atol=16 * EPS64)
        np.testing.assert_allclose(pos[a], ref_pos, rtol=0, atol=64 * EPS64)
    # A single pose (J, 4) and its offsets; zero root translation.
    r1, p1 = qb.forward_kinematics(local[0, 0], parents, offsets=offsets)
    ref_rot, ref_pos = _fk_reference(local[0, :1], parents, offsets)
    assert r1.shape == (nj, 4) and p1.shape == (nj, 3)
    assert_same_rotation(r1, ref_rot[0], atol=16 * EPS64)
    np.testing.assert_allclose(p1, ref_pos[0], rtol=0, atol=64 * EPS64)
    # Per-frame offsets (F, J, 3) broadcast with one pose.
    offs = rng.normal(size=(4, nj, 3))
    r4, p4 = qb.forward_kinematics(local[0, 0], parents, offsets=offs)
    assert r4.shape == (4, nj, 4)
    for f in range(4):
        np.testing.assert_allclose(
            p4[f], _fk_reference(local[0, :1], parents, offs[f])[1][0], rtol=0, atol=64 * EPS64
        )
    # Layouts; inputs unchanged.
    flat = local.reshape(6, nj, 4)
    for name, arr in _layouts(flat).items():
        before = arr.copy()
        r, p = qb.forward_kinematics(arr, list(parents), offsets=offsets)
        np.testing.assert_array_equal(arr, before, err_msg=name)
        np.testing.assert_array_equal(r, qb.forward_kinematics(flat, parents))
    # Empty batches; no joints.
    r0, p0 = qb.forward_kinematics(np.zeros((0, nj, 4)), parents, offsets=offsets)
    assert r0.shape == (0, nj, 4) and p0.shape == (0, nj, 3)
    assert qb.forward_kinematics(np.zeros((3, 0, 4)), np.zeros(0, int)).shape == (3, 0, 4)
    # Integer input becomes float64; float32 mixed with float64 offsets gives float64.
    r = qb.forward_kinematics(np.tile([1, 0, 0, 0], (2, nj, 1)), parents)
    assert r.dtype == np.float64
    r, p = qb.forward_kinematics(local.astype(np.float32), parents, offsets=offsets)
    assert r.dtype == p.dtype == np.float64


def test_forward_kinematics_nan_propagates():
    local = np.tile([1.0, 0, 0, 0], (2, 3, 1))
    local[1, 1] = np.nan
    rot, pos = qb.forward_kinematics(local, [-1, 0, 1], offsets=np.ones((3, 3)))
    assert np.all(np.isfinite(rot[0])) and np.all(np.isfinite(pos[0]))
    assert np.all(np.isnan(rot[1, 1:])) and np.all(np.isnan(pos[1, 2]))
    assert np.all(np.isfinite(pos[1, :2]))  # a joint's own rotation moves its children only


def test_forward_kinematics_errors():
    local = np.tile([1.0, 0, 0, 0], (2, 3, 1))
    with pytest.raises(ValueError, match="`parents` has a cycle: 1 -> 2 -> 1"):
        qb.forward_kinematics(local, [-1, 2, 1])
    with pytest.raises(ValueError, match="`parents` has a cycle"):
        qb.forward_kinematics(local, [1, 2, 0])
    with pytest.raises(ValueError, match=r"`parents` entries in \[-1, 2\].*parents\[2\] = 3"):
        qb.forward_kinematics(local, [-1, 0, 3])
    with pytest.raises(ValueError, match=r"`parents` entries.*parents\[0\] = -2"):
        qb.forward_kinematics(local, [-2, 0, 1])
    with pytest.raises(ValueError, match=r"`parents\[1\]` = 1: a joint cannot be its own parent"):
        qb.forward_kinematics(local, [-1, 1, 0])
    with pytest.raises(ValueError, match=r"`parents` to have shape \(3,\)"):
        qb.forward_kinematics(local, [-1, 0])
    with pytest.raises(TypeError, match="`parents` to be an array of integers"):
        qb.forward_kinematics(local, [-1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"`local_rotations` to have shape \(\.\.\., 4\)"):
        qb.forward_kinematics(np.zeros((2, 3, 3)), [-1, 0, 1])
    with pytest.raises(ValueError, match=r"`local_rotations` to have shape \(F, J, 4\)"):
        qb.forward_kinematics(np.zeros(4), [-1])
    with pytest.raises(ValueError, match=r"`offsets` to have shape \(3, 3\)"):
        qb.forward_kinematics(local, [-1, 0, 1], offsets=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="`root_positions` needs `offsets`"):
        qb.forward_kinematics(local, [-1, 0, 1], root_positions=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"Leading shapes do not broadcast.*`root_positions`"):
        qb.forward_kinematics(
            local, [-1, 0, 1], offsets=np.zeros((3, 3)), root_positions=np.zeros((5, 3))
        )
    bad = local.copy()
    bad[1, 2] = 0
    with pytest.raises(
        ValueError, match=r"`local_rotations` has a zero-norm quaternion at index \(1, 2\)"
    ):
        qb.forward_kinematics(bad, [-1, 0, 1], offsets=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="`local_rotations` has a zero-norm"):
        qb.forward_kinematics(bad, [-1, 0, 1])


# --------------------------------------------------------------------------- angular_velocity


def _uneven_times(n, rng, lo=0.002, hi=0.02):
    return np.cumsum(rng.uniform(lo, hi, n)) - 0.3


def _tilted_axis():
    n = np.array([1.0, -2.0, 0.5])
    return n / np.linalg.norm(n)


@pytest.mark.usefixtures("parallel_path")
@pytest.mark.parametrize("rate", [2.3, 60.0])  # 60 rad/s: up to 2.4 rad between q[k-1] and q[k+1]
def test_angular_velocity_constant_rate(dtype, rng, rate):
    t = _uneven_times(200, rng)
    w = rate * _tilted_axis()
    q0 = _rot(np.concatenate([edge_quaternions(), random_quaternions(50, seed=2)]))
    m = len(q0)
    steps = Rotation.from_rotvec(np.outer(t, w))  # (K,)
    world = np.stack([_quat(steps[k] * q0) for k in range(len(t))])  # exp(w t) q0, (K, M, 4)
    body = np.stack([_quat(q0 * steps[k]) for k in range(len(t))])  # q0 exp(w t)
    signs = rng.choice([-1.0, 1.0], size=(*world.shape[:2], 1))  # the sign of q is irrelevant
    world, body = (world * signs).astype(dtype), (body * signs).astype(dtype)
    eps = _eps(dtype)
    # rotvec error ~ a few eps (of the quaternions), divided by the shortest 2-step interval.
    atol = 32 * eps / np.diff(t).min() * max(1.0, rate * 0.04)
    ww = qb.angular_velocity(t, world)
    assert ww.shape == (len(t), m, 3) and ww.dtype == dtype
    np.testing.assert_allclose(ww, np.broadcast_to(w, ww.shape), rtol=0, atol=atol)
    bb = qb.angular_velocity(t, body, frame="body")
    np.testing.assert_allclose(bb, np.broadcast_to(w, bb.shape), rtol=0, atol=atol)
    # The other frame of each track: constant too, the axis seen from q0.
    wb = qb.angular_velocity(t, world, frame="body")
    np.testing.assert_allclose(wb, np.broadcast_to(q0.inv().apply(w), wb.shape), rtol=0, atol=atol)
    bw = qb.angular_velocity(t, body, frame="world")
    np.testing.assert_allclose(bw, np.broadcast_to(q0.apply(w), bw.shape), rtol=0, atol=atol)


def _spline_track(n, lo=0.1, hi=1.9):
    rng = np.random.default_rng(0)
    keys = Rotation.from_rotvec(rng.normal(size=(9, 3)) * 0.8)
    spline = RotationSpline(np.linspace(0, 2, 9), keys)
    t = np.linspace(lo, hi, n)
    return t, spline(t), spline(t, 1)  # scipy's rate is in the body frame


def test_angular_velocity_matches_rotation_spline_second_order():
    errors = {"world": [], "body": []}
    for n in (501, 1001, 2001):
        t, r, rate = _spline_track(n)
        q = _quat(r)
        ref = {"body": rate, "world": r.apply(rate)}
        for frame in errors:
            om = qb.angular_velocity(t, q, frame=frame)
            errors[frame].append(np.abs(om - ref[frame])[1:-1].max())
    for frame, e in errors.items():
        # Central differences: the error is c h^2 (c ~ |third derivative| / 6), so halving h
        # divides it by 4; a first-order formula would give 2.
        ratios = np.array(e[:-1]) / np.array(e[1:])
        assert np.all((ratios > 3.6) & (ratios < 4.4)), (frame, e)
        assert e[-1] < 3e-4, (frame, e)  # |omega| ~ 10 rad/s


def test_angular_velocity_ends_are_one_sided():
    t, r, _rate = _spline_track(2001)
    q = _quat(r)
    om = qb.angular_velocity(t, q, frame="world")
    first = r[1] * r[0].inv()
    np.testing.assert_allclose(om[0], first.as_rotvec() / (t[1] - t[0]), rtol=0, atol=1e-9)
    last = r[-1] * r[-2].inv()
    np.testing.assert_allclose(om[-1], last.as_rotvec() / (t[-1] - t[-2]), rtol=0, atol=1e-9)
    om = qb.angular_velocity(t, q, frame="body")
    np.testing.assert_allclose(
        om[0], (r[0].inv() * r[1]).as_rotvec() / (t[1] - t[0]), rtol=0, atol=1e-9
    )
    # Interior samples against scipy's log map, non-uniform times.
    k = np.arange(1, len(t) - 1)
    ref = (r[k + 1] * r[k - 1].inv()).as_rotvec() / (t[k + 1] - t[k - 1])[:, None]
    np.testing.assert_allclose(qb.angular_velocity(t, q)[1:-1], ref, rtol=0, atol=1e-9)


def test_angular_velocity_shapes_dtypes_layouts():
    rng = np.random.default_rng(1)
    t = _uneven_times(20, rng)
    q = random_quaternions(20 * 6, seed=7).reshape(20, 2, 3, 4) * 0.1
    q[1:] = q[:1]  # keep neighbouring samples close enough: constant track
    q = q + 0.01 * random_quaternions(20 * 6, seed=8).reshape(20, 2, 3, 4)
    out = qb.angular_velocity(t, q)
    assert out.shape == (20, 2, 3, 3)
    for a in range(2):
        np.testing.assert_allclose(out[:, a], qb.angular_velocity(t, q[:, a]), rtol=0, atol=0)
    np.testing.assert_array_equal(qb.angular_velocity(t, q[:, 0, 0]), out[:, 0, 0])
    assert qb.angular_velocity([0, 1], np.zeros((2, 0, 4))).shape == (2, 0, 3)
    r = qb.angular_velocity([0, 1, 2], [[1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]])
    assert r.dtype == np.float64  # integers become float64
    np.testing.assert_allclose(r, [[0, 0, 0], [np.pi / 2, 0, 0], [np.pi, 0, 0]], atol=1e-15)
    assert qb.angular_velocity(t.astype(np.float32), q.astype(np.float32)).dtype == np.float32
    flat = q.reshape(20, 6, 4)
    for name, arr in _layouts(flat).items():
        before = arr.copy()
        np.testing.assert_array_equal(
            qb.angular_velocity(t, arr), out.reshape(20, 6, 3), err_msg=name
        )
        np.testing.assert_array_equal(arr, before)
    times_ro = t.copy()
    times_ro.flags.writeable = False
    np.testing.assert_array_equal(qb.angular_velocity(times_ro[::1], flat), out.reshape(20, 6, 3))


def test_angular_velocity_nan_propagates():
    q = np.tile([1.0, 0, 0, 0], (5, 1))
    q[2] = np.nan
    out = qb.angular_velocity(np.arange(5.0), q)
    assert np.all(np.isnan(out[[1, 3]])) and np.all(out[[0, 2, 4]] == 0)


def test_angular_velocity_errors():
    q = np.tile([1.0, 0, 0, 0], (3, 1))
    with pytest.raises(ValueError, match="`frame` to be 'world' or 'body', got 'space'"):
        qb.angular_velocity([0, 1, 2], q, frame="space")
    with pytest.raises(ValueError, match="`frame`"):
        qb.angular_velocity([0, 1, 2], q, frame=None)
    with pytest.raises(ValueError, match="`q` to have at least 2 samples along axis 0, got 1"):
        qb.angular_velocity([0], q[:1])
    with pytest.raises(ValueError, match=r"`q` to have shape \(K, \.\.\., 4\)"):
        qb.angular_velocity([0], q[0])
    with pytest.raises(ValueError, match=r"`q` to have shape \(\.\.\., 4\)"):
        qb.angular_velocity([0, 1, 2], q[:, :3])
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        qb.angular_velocity([0, 1, 1], q)
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        qb.angular_velocity([0, np.nan, 2], q)
    with pytest.raises(ValueError, match=r"`times` to have shape \(3,\).*got \(2,\)"):
        qb.angular_velocity([0, 1], q)
    with pytest.raises(ValueError, match=r"`times` to have shape \(3,\).*got \(\)"):
        qb.angular_velocity(1.0, q)
    with pytest.raises(TypeError, match="`times` to be an array of real numbers"):
        qb.angular_velocity([True, False, True], q)
    bad = q.copy()
    bad[2] = 0
    with pytest.raises(ValueError, match=r"`q` has a zero-norm quaternion at index \(2,\)"):
        qb.angular_velocity([0, 1, 2], bad)


# ------------------------------------------------------------------ integrate_angular_velocity


def _scipy_integrate(q0, omega, dt, body):
    r = _rot(q0)
    out = [_quat(r)]
    for k in range(len(omega)):
        step = Rotation.from_rotvec(omega[k] * dt[k])
        r = r * step if body else step * r
        out.append(_quat(r))
    return np.stack(out)


@pytest.mark.usefixtures("parallel_path")
@pytest.mark.parametrize("frame", ["world", "body"])
def test_integrate_matches_scipy_composition(dtype, frame):
    rng = np.random.default_rng(6)
    q0 = np.concatenate([edge_quaternions(), random_quaternions(100, seed=4)])
    nk, m = 50, len(q0)
    omega = rng.normal(size=(nk, m, 3)) * 5
    dt = rng.uniform(0.001, 0.05, nk)
    out = qb.integrate_angular_velocity(
        q0.astype(dtype), omega.astype(dtype), dt.astype(dtype), frame=frame
    )
    assert out.shape == (nk + 1, m, 4) and out.dtype == dtype
    ref = _scipy_integrate(
        q0,
        omega.astype(dtype).astype(np.float64),
        dt.astype(dtype).astype(np.float64),
        frame == "body",
    )
    np.testing.assert_array_equal(out[0], q0.astype(dtype))
    # Each step adds a few eps of rounding: 50 steps.
    assert_same_rotation(out, ref, atol=4 * nk * _eps(dtype))


@pytest.mark.parametrize("frame", ["world", "body"])
def test_integrate_constant_omega_then_differentiate(frame):
    w = 3.0 * _tilted_axis()
    q0 = np.concatenate([edge_quaternions(), random_quaternions(20, seed=1)])
    nk, dt = 200, 0.01
    out = qb.integrate_angular_velocity(q0, np.broadcast_to(w, (nk, 3)), dt, frame=frame)
    assert out.shape == (nk + 1, len(q0), 4)
    om = qb.angular_velocity(dt * np.arange(nk + 1), out, frame=frame)
    # rotvec error of a few eps over 2 dt; the tracks drift by O(k eps) from unit norm only.
    np.testing.assert_allclose(om, np.broadcast_to(w, om.shape), rtol=0, atol=64 * EPS64 / dt)
    # Closed form: exp(w t) q0 (world) or q0 exp(w t) (body) at the last sample.
    end = Rotation.from_rotvec(w * nk * dt)
    ref = _quat(end * _rot(q0)) if frame == "world" else _quat(_rot(q0) * end)
    assert_same_rotation(out[-1], ref, atol=4 * nk * EPS64)


@pytest.mark.parametrize("frame", ["world", "body"])
def test_integrate_one_step_recovered_to_rounding(frame, dtype):
    # One step, two samples: both ends are one-sided, log(exp(w dt)) / dt = w for |w dt| < pi.
    rng = np.random.default_rng(2)
    q0 = random_quaternions(5000, seed=11).astype(dtype)
    axis = rng.normal(size=(5000, 3))
    angle = np.concatenate([np.zeros(10), np.full(10, 1e-9), rng.uniform(0, 3.1, 4980)])
    dt = 0.1
    omega = (axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle[:, None] / dt)[None]
    omega = omega.astype(dtype)
    track = qb.integrate_angular_velocity(q0, omega, dt, frame=frame)
    om = qb.angular_velocity([0.0, dt], track, frame=frame)
    scale = np.linalg.norm(omega, axis=-1, keepdims=True)[0] + 1
    err = np.abs(om - omega[[0, 0]]) / scale
    assert err.max() < 64 * _eps(dtype) / dt


@pytest.mark.parametrize("frame", ["world", "body"])
def test_integrate_smooth_omega_then_differentiate_second_order(frame):
    errors = []
    for n in (200, 400, 800):
        h = 2.0 / n
        tm = (np.arange(n) + 0.5) * h  # midpoint rule: omega_k = omega(t_k + h/2)
        omega = np.stack([np.sin(3 * tm), 2 * np.cos(2 * tm), 0.5 + tm], axis=-1)
        track = qb.integrate_angular_velocity([1.0, 0, 0, 0], omega, h, frame=frame)
        t = np.arange(n + 1) * h
        om = qb.angular_velocity(t, track, frame=frame)
        exact = np.stack([np.sin(3 * t), 2 * np.cos(2 * t), 0.5 + t], axis=-1)
        errors.append(np.abs(om - exact)[1:-1].max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), errors
    assert errors[-1] < 1e-4


def test_integrate_shapes_broadcast_layouts():
    rng = np.random.default_rng(3)
    q0 = random_quaternions(6, seed=3)
    omega = rng.normal(size=(5, 6, 3))
    dt = rng.uniform(0.01, 0.1, 5)
    full = qb.integrate_angular_velocity(q0, omega, dt)
    assert full.shape == (6, 6, 4)
    # One q0 for many tracks, and one omega track for many q0.
    out = qb.integrate_angular_velocity(q0[0], omega, dt)
    assert out.shape == (6, 6, 4)
    for m in range(6):
        np.testing.assert_array_equal(
            out[:, m], qb.integrate_angular_velocity(q0[0], omega[:, m], dt)
        )
    out = qb.integrate_angular_velocity(q0, omega[:, 0], dt)
    for m in range(6):
        np.testing.assert_array_equal(
            out[:, m], qb.integrate_angular_velocity(q0[m], omega[:, 0], dt)
        )
    out = qb.integrate_angular_velocity(q0.reshape(2, 3, 4), omega[:, :3][:, None], dt)
    assert out.shape == (6, 2, 3, 4)
    np.testing.assert_array_equal(
        out[:, 1], qb.integrate_angular_velocity(q0[3:], omega[:, :3], dt)
    )
    # Scalar dt equals a constant dt array.
    np.testing.assert_array_equal(
        qb.integrate_angular_velocity(q0, omega, 0.05),
        qb.integrate_angular_velocity(q0, omega, np.full(5, 0.05)),
    )
    # Empty: no steps, no tracks.
    np.testing.assert_array_equal(
        qb.integrate_angular_velocity(q0, np.zeros((0, 6, 3)), 0.1), q0[None]
    )
    assert qb.integrate_angular_velocity(np.zeros((0, 4)), np.zeros((3, 0, 3)), 0.1).shape == (
        4,
        0,
        4,
    )
    # Negative dt runs back.
    back = qb.integrate_angular_velocity(full[-1], omega[::-1], -dt[::-1])
    assert_same_rotation(back[-1], q0, atol=64 * EPS64)
    # Layouts; inputs unchanged; integer input.
    for name, arr in _layouts(omega).items():
        before = arr.copy()
        np.testing.assert_array_equal(
            qb.integrate_angular_velocity(q0, arr, dt), full, err_msg=name
        )
        np.testing.assert_array_equal(arr, before)
    for name, arr in _layouts(q0).items():
        np.testing.assert_array_equal(
            qb.integrate_angular_velocity(arr, omega, dt), full, err_msg=name
        )
    r = qb.integrate_angular_velocity([1, 0, 0, 0], [[0, 0, 0]], 1)
    assert r.dtype == np.float64
    np.testing.assert_array_equal(r, [[1, 0, 0, 0], [1, 0, 0, 0]])
    # float32 q0 with float64 omega: float64, like any binary op.
    assert qb.integrate_angular_velocity(q0.astype(np.float32), omega, dt).dtype == np.float64
    r = qb.integrate_angular_velocity(q0.astype(np.float32), omega.astype(np.float32), dt)
    assert r.dtype == np.float32  # dt takes the dtype of the rotations


def test_integrate_errors():
    q0 = np.array([1.0, 0, 0, 0])
    with pytest.raises(ValueError, match="`frame` to be 'world' or 'body'"):
        qb.integrate_angular_velocity(q0, np.zeros((2, 3)), 0.1, frame="World")
    with pytest.raises(ValueError, match=r"`omega` to have shape \(K, \.\.\., 3\)"):
        qb.integrate_angular_velocity(q0, np.zeros(3), 0.1)
    with pytest.raises(ValueError, match=r"`omega` to have shape \(\.\.\., 3\)"):
        qb.integrate_angular_velocity(q0, np.zeros((2, 4)), 0.1)
    with pytest.raises(ValueError, match=r"`q0` to have shape \(\.\.\., 4\)"):
        qb.integrate_angular_velocity(q0[:3], np.zeros((2, 3)), 0.1)
    with pytest.raises(ValueError, match=r"`dt` to be a scalar or have shape \(2,\).*got \(3,\)"):
        qb.integrate_angular_velocity(q0, np.zeros((2, 3)), [0.1, 0.1, 0.1])
    with pytest.raises(TypeError, match="`dt` to be an array of real numbers"):
        qb.integrate_angular_velocity(q0, np.zeros((2, 3)), "0.1")
    with pytest.raises(ValueError, match="Leading shapes do not broadcast: `q0`"):
        qb.integrate_angular_velocity(np.tile(q0, (3, 1)), np.zeros((2, 4, 3)), 0.1)
    with pytest.raises(ValueError, match=r"`q0` has a zero-norm quaternion at index \(1,\)"):
        qb.integrate_angular_velocity([[1, 0, 0, 0], [0, 0, 0, 0]], np.zeros((2, 2, 3)), 0.1)
