"""quatbatch.io.bvh: real files, round trips, messy and malformed text, atomic saves, fuzzing.

Expected values come from the file text (parsed here independently, with ``float``
on split lines) and from scipy's ``Rotation``; nothing is checked against our own output
except round trips.
"""

from __future__ import annotations

import dataclasses
import os
import re
import warnings

import numpy as np
import pytest
from conftest import EPS64, SHARED_DATA, assert_same_rotation, euler_jump_bound
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation as R

from quatbatch.io import bvh

BVH_DIR = SHARED_DATA / "bvh"
needs_data = pytest.mark.skipif(
    not BVH_DIR.is_dir(), reason=f"shared BVH files not found at {BVH_DIR} (team-only data)"
)

#: (file, joints, rows, frame_time text value, rotation order, header frame count)
REAL = [
    ("cmu_01_01.bvh", 31, 2752, 0.0083333, "ZYX", 2752),
    ("cmu_01_03.bvh", 31, 4511, 0.0083333, "ZYX", 4511),
    ("Boxing_Toes.bvh", 21, 3070, 0.01, "ZXY", 3069),
]

# A small file with every feature: two rotation orders, a 6-channel non-root joint whose
# position channels come after its rotations, a root offset that the channels override,
# nested and sibling end sites, angles beyond 360 degrees.
SYNTH = """HIERARCHY
ROOT Hips
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT Head
    {
      OFFSET 0 4 0.5
      CHANNELS 6 Xrotation Yrotation Zrotation Xposition Yposition Zposition
      End Site
      {
        OFFSET 0 2 0
      }
    }
  }
  JOINT Leg
  {
    OFFSET -1 -3 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 -4 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
10.5 20 -3 30 -45 60 15 -25 35 400 -100 -370 0.25 4.5 1 -80 10 120
11 21 -2.5 31 -44 61 14 -24 36 401 -101 -371 0.5 4 1.5 -81 11 119
11.5 22.25 -2 32.5 -43 62 13 -23 37 402 -102 -372 0.75 3.5 2 -82 12 118
"""
SYNTH_NAMES = ["Hips", "Spine", "Head", "Leg"]
SYNTH_PARENTS = [-1, 0, 1, 0]


def line_of(text: str, needle: str, nth: int = 0) -> int:
    """1-based number of the ``nth`` line of ``text`` that contains ``needle``."""
    hits = [i + 1 for i, line in enumerate(text.split("\n")) if needle in line]
    return hits[nth]


def text_channels(text: str) -> list[list[str]]:
    """CHANNELS lists in file order (one per joint), from the text."""
    out = []
    for line in text.splitlines():
        tok = line.split()
        if tok and tok[0] == "CHANNELS":
            out.append(tok[2:])
    return out


def text_offsets(text: str) -> tuple[np.ndarray, np.ndarray]:
    """Joint and end-site OFFSET rows in file order, from the text."""
    joints, sites, in_site = [], [], False
    for line in text.splitlines():
        tok = line.split()
        if tok[:2] == ["End", "Site"]:
            in_site = True
        elif tok and tok[0] == "OFFSET":
            (sites if in_site else joints).append([float(v) for v in tok[1:4]])
            in_site = False
    return np.array(joints), np.array(sites).reshape(-1, 3)


def text_rows(text: str) -> list[list[float]]:
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().startswith("Frame Time")) + 1
    return [[float(v) for v in line.split()] for line in lines[start:] if line.strip()]


def expected_frame(row: list[float], channels: list[list[str]], offsets: np.ndarray):
    """(euler (J, 3), positions (J, 3), orders) of one MOTION row, by walking the channels."""
    euler = np.zeros((len(channels), 3))
    pos = np.array(offsets, dtype=float)
    orders = []
    col = 0
    for j, chs in enumerate(channels):
        k = 0
        order = ""
        for c in chs:
            if c.endswith("rotation"):
                euler[j, k] = row[col]
                order += c[0]
                k += 1
            else:
                pos[j, "XYZ".index(c[0])] = row[col]
            col += 1
        orders.append(order)
    assert col == len(row)
    return euler, pos, orders


def scipy_local(m: bvh.Motion, orders: list[str]) -> list[R]:
    return [R.from_euler(o, m.euler[:, j], degrees=True) for j, o in enumerate(orders)]


def scipy_fk(m: bvh.Motion, orders: list[str]) -> tuple[list[R], np.ndarray]:
    """Global rotations and positions with scipy, joint by joint (parents come first)."""
    local = scipy_local(m, orders)
    glob: list[R] = []
    pos = np.empty_like(m.positions)
    for j, p in enumerate(m.parents):
        if p < 0:
            glob.append(local[j])
            pos[:, j] = m.positions[:, j]
        else:
            glob.append(glob[p] * local[j])
            pos[:, j] = pos[:, p] + glob[p].apply(np.array(m.positions[:, j]))  # scipy: writable
    return glob, pos


def geodesic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle between quaternions (w, x, y, z), radians, with scipy."""
    ra = R.from_quat(np.reshape(a, (-1, 4)), scalar_first=True)
    rb = R.from_quat(np.reshape(b, (-1, 4)), scalar_first=True)
    return (ra.inv() * rb).magnitude()


def load_quiet(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return bvh.load(path)


@pytest.fixture(scope="module")
def real_motions():
    if not BVH_DIR.is_dir():
        pytest.skip(f"shared BVH files not found at {BVH_DIR}")
    return {name: load_quiet(BVH_DIR / name) for name, *_ in REAL}


# --------------------------------------------------------------------------- real files


@needs_data
@pytest.mark.parametrize(("name", "n_joints", "n_rows", "frame_time", "order", "header"), REAL)
def test_real_file_loads(name, n_joints, n_rows, frame_time, order, header):
    path = BVH_DIR / name
    text = path.read_text()
    if header != n_rows:
        with pytest.warns(UserWarning, match=rf"{re.escape(name)}.*{header} frames.*{n_rows} rows"):
            m = bvh.load(path)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            m = bvh.load(path)
    assert m.n_joints == len(m.names) == n_joints
    assert m.n_frames == n_rows
    assert m.euler.shape == m.positions.shape == (n_rows, n_joints, 3)
    assert m.rotations.shape == (n_rows, n_joints, 4)
    assert m.root_positions.shape == (n_rows, 3)
    assert m.frame_time == frame_time
    assert m.fps == pytest.approx(1 / frame_time)
    assert set(m.orders) == {order}
    assert m.names[0] == "Hips" and m.parents[0] == -1
    assert np.all(m.parents[1:] >= 0) and np.all(m.parents < np.arange(n_joints))
    chans = text_channels(text)
    assert m.channels == chans
    offsets, sites = text_offsets(text)
    np.testing.assert_array_equal(m.offsets, offsets)
    np.testing.assert_array_equal(m.end_site_offsets, sites)
    assert len(m.end_site_parents) == text.count("End Site")
    rows = text_rows(text)
    assert len(rows) == n_rows
    for f in (0, 1, n_rows // 2, n_rows - 1):
        euler, pos, orders = expected_frame(rows[f], chans, offsets)
        np.testing.assert_array_equal(m.euler[f], euler)
        np.testing.assert_array_equal(m.positions[f], pos)
        np.testing.assert_array_equal(m.root_positions[f], rows[f][:3])
        assert m.orders == orders


@needs_data
def test_cmu_angles_beyond_360(real_motions):
    m = real_motions["cmu_01_03.bvh"]
    assert np.abs(m.euler).max() > 360  # the trap SOURCES.md names


@needs_data
@pytest.mark.parametrize("name", [r[0] for r in REAL])
def test_real_rotations_and_fk_match_scipy(real_motions, name):
    m = real_motions[name]
    for j, ref in enumerate(scipy_local(m, m.orders)):
        assert_same_rotation(m.rotations[:, j], ref.as_quat(scalar_first=True), 8 * EPS64)
    glob, pos = scipy_fk(m, m.orders)
    g = m.global_rotations()
    for j, ref in enumerate(glob):
        assert_same_rotation(g[:, j], ref.as_quat(scalar_first=True), 64 * EPS64)
    scale = np.abs(pos).max()
    np.testing.assert_allclose(m.global_positions(), pos, rtol=0, atol=64 * EPS64 * scale)
    ends = m.end_site_positions()
    for e, p in enumerate(m.end_site_parents):
        want = pos[:, p] + glob[p].apply(np.array(m.end_site_offsets[e]))
        np.testing.assert_allclose(ends[:, e], want, rtol=0, atol=64 * EPS64 * scale)


@needs_data
def test_load_real_file_counts():
    # Load time is measured in benchmarks/bench_io.py, not asserted here.
    m = bvh.load(BVH_DIR / "cmu_01_03.bvh")
    assert (m.n_frames, m.n_joints) == (4511, 31)  # SOURCES.md
    assert m.rotations.shape == (4511, 31, 4)


# --------------------------------------------------------------------------- round trips


def assert_same_motion(a: bvh.Motion, b: bvh.Motion) -> None:
    assert a.names == b.names and a.channels == b.channels and a.orders == b.orders
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_array_equal(a.end_site_parents, b.end_site_parents)
    np.testing.assert_array_equal(a.end_site_offsets, b.end_site_offsets)
    assert a.frame_time == b.frame_time


@needs_data
@pytest.mark.parametrize("name", ["cmu_01_03.bvh", "Boxing_Toes.bvh"])
def test_real_round_trip_exact(real_motions, tmp_path, name):
    m = real_motions[name]
    out = bvh.save(tmp_path / "out.bvh", m)
    assert out == tmp_path / "out.bvh"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the written header count is right
        m2 = bvh.load(out)
    assert_same_motion(m, m2)
    np.testing.assert_array_equal(m2.euler, m.euler)
    np.testing.assert_array_equal(m2.positions, m.positions)
    assert geodesic(m2.rotations, m.rotations).max() <= 1e-9
    assert "e" not in out.read_text().split("Frame Time:")[1]


def _steps(q: np.ndarray) -> np.ndarray:
    """Rotation angle between consecutive frames, degrees, (F - 1, J)."""
    f, j = q.shape[:2]
    return np.degrees(geodesic(q[1:], q[:-1])).reshape(f - 1, j)


@needs_data
@pytest.mark.parametrize(("name", "order", "back", "raw_wraps"), [
    ("cmu_01_03.bvh", "XYZ", "ZYX", True),
    ("cmu_01_01.bvh", "ZXY", "ZYX", False),
    ("Boxing_Toes.bvh", "ZYX", "ZXY", True),
])  # fmt: skip
def test_real_round_trip_with_order(real_motions, tmp_path, name, order, back, raw_wraps):
    m = real_motions[name]
    m2 = bvh.load(bvh.save(tmp_path / "a.bvh", m, order=order))
    assert set(m2.orders) == {order}
    rot = [f"{a}rotation" for a in order]
    assert all(c[-3:] == rot for c in m2.channels)
    assert m2.channels[0][:3] == ["Xposition", "Yposition", "Zposition"]
    np.testing.assert_array_equal(m2.positions, m.positions)
    assert geodesic(m2.rotations, m.rotations).max() <= 1e-9
    m3 = bvh.load(bvh.save(tmp_path / "b.bvh", m2, order=back))
    assert m3.channels == m.channels
    assert geodesic(m3.rotations, m.rotations).max() <= 1e-9
    # Continuity: wherever the rotation itself turns less than 20 degrees between frames
    # (the CMU files also have real jumps of up to 180 degrees), no angle jumps by more
    # than the turn allows: 1.1 step / |cos(middle angle)|, capped at 90 (euler_jump_bound
    # states why; measured ratio <= 1.01 on these files). Two of the raw files do have
    # 360-degree wraps, which the filter removes.
    steps = _steps(m.rotations)
    small = steps < 20
    assert (np.abs(np.diff(m.euler, axis=0)).max(axis=-1)[small].max() > 300) == raw_wraps
    for mm in (m2, m3):
        jumps = np.abs(np.diff(mm.euler, axis=0)).max(axis=-1)
        bound = euler_jump_bound(steps, mm.euler[..., 1], mm.orders[0][0] == mm.orders[0][2])
        over = np.argwhere(small & (jumps > bound))
        assert over.size == 0, (mm.orders[0], over[:5], jumps[small].max())


def test_synthetic_round_trip_exact(tmp_path):
    m = bvh.loads(SYNTH)
    m2 = bvh.load(bvh.save(tmp_path / "s.bvh", m))
    assert_same_motion(m, m2)
    np.testing.assert_array_equal(m2.euler, m.euler)
    np.testing.assert_array_equal(m2.positions, m.positions)
    assert bvh.dumps(m2) == bvh.dumps(m)


@pytest.mark.parametrize("order", ["XYZ", "ZYX", "YZX", "ZXZ"])
def test_synthetic_round_trip_with_order(order):
    m = bvh.loads(SYNTH)
    m2 = bvh.loads(bvh.dumps(m, order=order))
    assert m2.orders == [order] * 4
    assert m2.channels[2] == ["Xposition", "Yposition", "Zposition"] + [
        f"{a}rotation" for a in order
    ]
    np.testing.assert_array_equal(m2.positions, m.positions)
    assert geodesic(m2.rotations, m.rotations).max() <= 1e-9
    np.testing.assert_allclose(m2.global_positions(), m.global_positions(), atol=1e-9)


def test_with_order_matches_scipy_and_keeps_other_fields():
    m = bvh.loads(SYNTH)
    c = m.with_order("XYZ")
    for j in range(4):
        ref = R.from_euler("XYZ", c.euler[:, j], degrees=True).as_quat(scalar_first=True)
        assert_same_rotation(ref, m.rotations[:, j], 1e-12)
    assert c.names == m.names and c.frame_time == m.frame_time
    assert m.orders == ["ZXY", "ZYX", "XYZ", "YXZ"]  # the original is unchanged
    # The joint already in XYZ (Head) keeps its frame-0 angles exactly.
    np.testing.assert_array_equal(c.euler[0, 2], m.euler[0, 2])


def test_written_numbers_have_no_exponent():
    m = bvh.loads(SYNTH)
    euler = np.array(m.euler)
    euler[0, 0] = [1e-7, -3.5e-12, 1e20]
    pos = np.array(m.positions)
    pos[1, 2] = [2.5e-300, 1e-5, -0.0]
    m2 = dataclasses.replace(m, euler=euler, positions=pos)
    text = bvh.dumps(m2)
    body = text.split("Frame Time:")[1]
    assert "e" not in body and "0.0000001" in body
    m3 = bvh.loads(text)
    np.testing.assert_array_equal(m3.euler, euler)
    np.testing.assert_array_equal(m3.positions, pos)


# --------------------------------------------------------------------------- synthetic file


def test_synthetic_values():
    m = bvh.loads(SYNTH)
    assert m.names == SYNTH_NAMES
    np.testing.assert_array_equal(m.parents, SYNTH_PARENTS)
    assert m.orders == ["ZXY", "ZYX", "XYZ", "YXZ"]
    assert m.channels == text_channels(SYNTH)
    offsets, sites = text_offsets(SYNTH)
    np.testing.assert_array_equal(m.offsets, offsets)
    np.testing.assert_array_equal(m.end_site_parents, [2, 3])
    np.testing.assert_array_equal(m.end_site_offsets, sites)
    assert m.frame_time == 0.0333333 and m.n_frames == 3
    for f, row in enumerate(text_rows(SYNTH)):
        euler, pos, _ = expected_frame(row, text_channels(SYNTH), offsets)
        np.testing.assert_array_equal(m.euler[f], euler)
        np.testing.assert_array_equal(m.positions[f], pos)
    # Channels override offsets: the root's (1, 2, 3) and the Head's (0, 4, 0.5).
    np.testing.assert_array_equal(m.root_positions[:, 0], [10.5, 11, 11.5])
    np.testing.assert_array_equal(m.positions[:, 2, 0], [0.25, 0.5, 0.75])
    np.testing.assert_array_equal(m.positions[:, 1], np.tile([0.0, 5, 0], (3, 1)))
    for j, ref in enumerate(scipy_local(m, m.orders)):
        assert_same_rotation(m.rotations[:, j], ref.as_quat(scalar_first=True), 8 * EPS64)
    glob, pos = scipy_fk(m, m.orders)
    np.testing.assert_allclose(m.global_positions(), pos, atol=1e-12)
    for j, ref in enumerate(glob):
        assert_same_rotation(m.global_rotations()[:, j], ref.as_quat(scalar_first=True), 1e-14)


def test_synthetic_partial_channels_and_spelling():
    text = (
        "HIERARCHY\nROOT Base {\n OFFSET 0 0 0\n CHANNELS 2 xrotation ZROTATION\n"
        " JOINT Left Hand\n {\n  OFFSET 1 0 0\n  CHANNELS 1 Yrotation\n"
        "  JOINT Tip { OFFSET 1 0 0 CHANNELS 0 }\n"
        " }\n JOINT Pin\n {\n  OFFSET 0 1 0\n  CHANNELS 1 Zposition\n"
        "  End Site lower\n  {\n   OFFSET 0 1 0\n  }\n }\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.5\n30 40 50 7\n-30 -40 -50 8\n"
    )
    m = bvh.loads(text)
    assert m.names == ["Base", "Left Hand", "Tip", "Pin"]
    np.testing.assert_array_equal(m.parents, [-1, 0, 1, 0])
    assert m.channels[0] == ["Xrotation", "Zrotation"]
    assert m.orders == ["XZY", "YXZ", "XYZ", "XYZ"]
    np.testing.assert_array_equal(m.euler[:, 0], [[30, 40, 0], [-30, -40, 0]])
    np.testing.assert_array_equal(m.euler[:, 1], [[50, 0, 0], [-50, 0, 0]])
    np.testing.assert_array_equal(m.positions[:, 3], [[0, 1, 7], [0, 1, 8]])
    assert_same_rotation(m.rotations[:, 0],
                         R.from_euler("XZ", [[30, 40], [-30, -40]], degrees=True)
                         .as_quat(scalar_first=True), 8 * EPS64)  # fmt: skip
    assert_same_rotation(m.rotations[:, 1],
                         R.from_euler("Y", [[50], [-50]], degrees=True).as_quat(scalar_first=True),
                         8 * EPS64)  # fmt: skip
    np.testing.assert_array_equal(m.rotations[:, 2:], np.tile([1.0, 0, 0, 0], (2, 2, 1)))
    m2 = bvh.loads(bvh.dumps(m))
    assert_same_motion(m, m2)
    np.testing.assert_array_equal(m2.euler, m.euler)
    m3 = bvh.loads(bvh.dumps(m, order="ZYX"))
    assert all(c[-3:] == ["Zrotation", "Yrotation", "Xrotation"] for c in m3.channels)
    assert geodesic(m3.rotations, m.rotations).max() <= 1e-9


def test_several_roots():
    text = (
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 4 Xposition Yposition Zposition Yrotation\n"
        "JOINT B\n{\nOFFSET 1 0 0\nCHANNELS 1 Zrotation\nEnd Site\n{\nOFFSET 1 0 0\n}\n}\n}\n"
        "ROOT C\n{\nOFFSET 5 5 5\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 1\n1 2 3 90 90 -1 -2 -3\n"
    )
    m = bvh.loads(text)
    np.testing.assert_array_equal(m.parents, [-1, 0, -1])
    np.testing.assert_array_equal(m.root_positions, [[1, 2, 3]])
    pos = m.global_positions()
    np.testing.assert_allclose(pos[0], [[1, 2, 3], [1, 2, 2], [-1, -2, -3]], atol=1e-14)
    np.testing.assert_allclose(m.end_site_positions()[0], [[1, 3, 2]], atol=1e-14)
    m2 = bvh.loads(bvh.dumps(m))
    assert_same_motion(m, m2)
    np.testing.assert_array_equal(m2.positions, m.positions)


def test_empty_motion():
    text = SYNTH.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.1\n"
    m = bvh.loads(text)
    assert m.n_frames == 0 and m.rotations.shape == (0, 4, 4)
    assert m.global_positions().shape == (0, 4, 3)
    assert bvh.loads(bvh.dumps(m)).n_frames == 0
    assert bvh.loads(bvh.dumps(m, order="XYZ")).orders == ["XYZ"] * 4


def test_header_count_disagrees():
    text = SYNTH.replace("Frames: 3", "Frames: 5")
    with pytest.warns(UserWarning, match=r"<string>: the header says 5 frames \(line 31\).*3 rows"):
        m = bvh.loads(text)
    assert m.n_frames == 3


# --------------------------------------------------------------------------- messy text


@pytest.mark.parametrize("variant", ["crlf", "cr", "tabs", "tabs+crlf", "bom", "blank-lines"])
def test_messy_text_variants(tmp_path, variant):
    text = SYNTH
    if "tabs" in variant:
        text = re.sub(r" +", "\t", text)
    if "crlf" in variant:
        text = text.replace("\n", "\r\n")
    if variant == "cr":
        text = text.replace("\n", "\r")
    if variant == "blank-lines":
        text = text.replace("\n", "\n\n").replace("{", "{ \t")
    path = tmp_path / "v.bvh"
    path.write_bytes(("\ufeff" + text if variant == "bom" else text).encode())
    m, ref = bvh.load(path), bvh.loads(SYNTH)
    assert_same_motion(m, ref)
    np.testing.assert_array_equal(m.euler, ref.euler)
    np.testing.assert_array_equal(m.positions, ref.positions)


@needs_data
def test_real_file_crlf_tabs(tmp_path):
    text = (BVH_DIR / "Boxing_Toes.bvh").read_text()
    head, motion = text.split("MOTION\n")
    lines = motion.split("\n")
    small = head + "MOTION\nFrames: 40\n" + "\n".join(lines[1:42]) + "\n"
    path = tmp_path / "small.bvh"
    path.write_bytes(re.sub(r" +", "\t", small).replace("\n", "\r\n").encode())
    m, ref = bvh.load(path), bvh.loads(small)
    assert m.n_frames == 40
    assert_same_motion(m, ref)
    np.testing.assert_array_equal(m.euler, ref.euler)
    np.testing.assert_array_equal(m.euler[0], load_quiet(BVH_DIR / "Boxing_Toes.bvh").euler[0])


def test_latin1_names_are_decoded(tmp_path):
    path = tmp_path / "l.bvh"
    path.write_bytes(SYNTH.replace("Spine", "Rücken").encode("latin-1"))
    m = bvh.load(path)
    assert m.names[1] == "Rücken"
    assert bvh.load(bvh.save(tmp_path / "u.bvh", m)).names[1] == "Rücken"


# --------------------------------------------------------------------------- malformed


def _rows_line(n: int) -> int:
    return line_of(SYNTH, "Frame Time") + 1 + n


MALFORMED = [
    ("truncated row", lambda t: t[: t.rindex(" 12 ")] + "\n", _rows_line(2),
     r"expected 18 values .*got 16"),
    ("long row", lambda t: t.replace("-80 10 120", "-80 10 120 5"), _rows_line(0),
     r"expected 18 values .*got 19"),
    ("non-number", lambda t: t.replace("-24", "abc"), _rows_line(1), r"not a number 'abc'"),
    ("comma", lambda t: t.replace("-24 36", "-24,36"), _rows_line(1), r"not a number"),
    ("missing close brace", lambda t: t.replace("    }\n  }\n  JOINT Leg", "    }\n  JOINT Leg"),
     line_of(SYNTH, "MOTION") - 1, r"MOTION inside joint 'Hips'.*line 3 .*unbalanced"),
    ("extra close brace", lambda t: t.replace("}\nMOTION", "}\n}\nMOTION"),
     line_of(SYNTH, "MOTION"), r"'\}' without a matching '\{'"),
    ("missing open brace", lambda t: t.replace("JOINT Leg\n  {", "JOINT Leg"),
     line_of(SYNTH, "JOINT Leg") + 1, r"expected '\{' after JOINT 'Leg', got 'OFFSET'"),
    ("unknown channel", lambda t: t.replace("Yrotation Xrotation Zrotation", "Yrotation Wrotation"
                                           " Zrotation"),
     line_of(SYNTH, "Yrotation Xrotation Zrotation"), r"Unknown channel 'Wrotation'"),
    ("channel count", lambda t: t.replace("CHANNELS 3 Zrotation Y", "CHANNELS 4 Zrotation Y"),
     line_of(SYNTH, "CHANNELS 3 Zrotation Y"), r"CHANNELS 4 is followed by 3 channel names"),
    ("repeated axis", lambda t: t.replace("3 Zrotation Yrotation Xrotation",
                                          "3 Zrotation Zrotation Xrotation"),
     line_of(SYNTH, "3 Zrotation Yrotation Xrotation"), r"same axis"),
    ("four rotations", lambda t: t.replace("3 Zrotation Yrotation Xrotation",
                                           "4 Zrotation Yrotation Xrotation Yrotation"),
     line_of(SYNTH, "3 Zrotation Yrotation Xrotation"), r"More than 3 rotation channels"),
    ("repeated position", lambda t: t.replace("6 Xposition Yposition", "6 Xposition Xposition"),
     5, r"Repeated position channel"),
    ("bad offset", lambda t: t.replace("OFFSET 0 5 0", "OFFSET 0 5.1.2 0"),
     line_of(SYNTH, "OFFSET 0 5 0"), r"expected a number in OFFSET, got '5.1.2'"),
    ("short offset", lambda t: t.replace("OFFSET 0 5 0", "OFFSET 0 5"),
     line_of(SYNTH, "OFFSET 0 5 0"), r"expected 3 numbers after OFFSET, got 2"),
    ("missing offset", lambda t: t.replace("    OFFSET 0 5 0\n", ""),
     line_of(SYNTH, "JOINT Leg") - 2, r"joint 'Spine' \(line 6\) has no OFFSET"),
    ("missing MOTION", lambda t: t.split("MOTION")[0], line_of(SYNTH, "MOTION"),
     r"missing MOTION section"),
    ("no joints", lambda t: "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n", 2, r"no joints"),
    ("empty", lambda t: "", 1, r"empty"),
    ("no HIERARCHY", lambda t: t.replace("HIERARCHY", "HIERARCH"), 1, r"expected HIERARCHY"),
    ("missing Frames", lambda t: t.replace("Frames: 3\n", ""), line_of(SYNTH, "Frames"),
     r"expected 'Frames: N'"),
    ("bad Frames", lambda t: t.replace("Frames: 3", "Frames: three"), line_of(SYNTH, "Frames"),
     r"whole number of frames, got 'three'"),
    ("zero frame time", lambda t: t.replace("0.0333333", "0"), line_of(SYNTH, "Frame Time"),
     r"positive number of seconds"),
    ("end of file in header", lambda t: t[: t.index("JOINT Leg")], line_of(SYNTH, "JOINT Leg"),
     r"ends inside joint 'Hips' \(its '\{' at line 3 is never closed\)"),
    ("channels in end site", lambda t: t.replace("OFFSET 0 -4 0", "OFFSET 0 -4 0\nCHANNELS 0"),
     line_of(SYNTH, "OFFSET 0 -4 0") + 1, r"CHANNELS inside the End Site of joint 'Leg'"),
    ("joint without name", lambda t: t.replace("JOINT Leg", "JOINT"), line_of(SYNTH, "JOINT Leg"),
     r"JOINT without a name"),
    ("stray word", lambda t: t.replace("  JOINT Leg", "  BONE Leg"), line_of(SYNTH, "JOINT Leg"),
     r"unexpected 'BONE'"),
    ("extra channel name", lambda t: t.replace("3 Zrotation Yrotation Xrotation",
                                                "2 Zrotation Yrotation Xrotation"),
     line_of(SYNTH, "3 Zrotation Yrotation Xrotation"), r"CHANNELS 2 is followed by 3"),
    ("text after MOTION", lambda t: t.replace("MOTION", "MOTION 3"), line_of(SYNTH, "MOTION"),
     r"unexpected '3' after MOTION"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("case", "mutate", "line", "match"), MALFORMED, ids=[m[0] for m in MALFORMED]
)
def test_malformed_raises_with_line(tmp_path, case, mutate, line, match):
    path = tmp_path / "bad.bvh"
    path.write_text(mutate(SYNTH))
    with pytest.raises(ValueError, match=re.escape(f"{path}, line {line}: ") + ".*" + match):
        bvh.load(path)
    # The same through loads, with its default source name.
    with pytest.raises(ValueError, match=re.escape(f"<string>, line {line}: ") + ".*" + match):
        bvh.loads(mutate(SYNTH))


def test_loads_type_error():
    with pytest.raises(TypeError, match="`text`"):
        bvh.loads(SYNTH.encode())


# --------------------------------------------------------------------------- atomic save


def test_failed_save_leaves_no_file(tmp_path, monkeypatch):
    m = bvh.loads(SYNTH)
    target = tmp_path / "out.bvh"
    real = bvh.writer._format_rows
    calls = []

    def failing(block):
        calls.append(sorted(p.name for p in tmp_path.iterdir()))
        if len(calls) == 2:
            raise OSError("disk full")
        return real(block)

    monkeypatch.setattr(bvh.writer, "_CHUNK_FRAMES", 1)  # 3 chunks: fail in the middle
    monkeypatch.setattr(bvh.writer, "_format_rows", failing)
    with pytest.raises(OSError, match="disk full"):
        bvh.save(target, m)
    assert len(calls[1]) == 1 and calls[1][0].startswith(".out.bvh.")  # it was mid-write
    assert list(tmp_path.iterdir()) == []

    target.write_text("old contents")
    calls.clear()
    with pytest.raises(OSError, match="disk full"):
        bvh.save(target, m)
    assert target.read_text() == "old contents"
    assert list(tmp_path.iterdir()) == [target]

    monkeypatch.setattr(bvh.writer, "_format_rows", real)
    bvh.save(target, m)
    assert list(tmp_path.iterdir()) == [target]
    np.testing.assert_array_equal(bvh.load(target).euler, m.euler)


def test_failed_replace_leaves_old_file(tmp_path, monkeypatch):
    m = bvh.loads(SYNTH)
    target = tmp_path / "out.bvh"
    target.write_text("old contents")

    def refuse(src, dst):
        raise PermissionError("no")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(PermissionError):
        bvh.save(target, m)
    assert target.read_text() == "old contents"
    assert list(tmp_path.iterdir()) == [target]


def test_save_checks_before_writing(tmp_path):
    m = bvh.loads(SYNTH)
    target = tmp_path / "out.bvh"
    bad_name = dataclasses.replace(m, names=["Hips", "Sp{ine", "Head", "Leg"])
    cases = [
        (dict(motion=m, order="zyx"), ValueError, r"`order`.*'zyx'"),
        (dict(motion=m, order="ZZY"), ValueError, r"`order`"),
        (dict(motion=m, order="ZY"), ValueError, r"`order`"),
        (dict(motion=m, order=3), TypeError, r"`order`"),
        (dict(motion="m"), TypeError, r"`motion`"),
        (dict(motion=bad_name), ValueError, r"`names\[1\]`"),
    ]
    for kwargs, err, match in cases:
        with pytest.raises(err, match=match):
            bvh.save(target, **kwargs)
        assert list(tmp_path.iterdir()) == []


def test_save_needs_depth_first_joints():
    f = 2
    m = bvh.Motion(
        names=["a", "b", "c", "d"],
        parents=[-1, 0, 0, 1],
        offsets=np.zeros((4, 3)),
        channels=[["Zrotation"]] * 4,
        frame_time=0.1,
        euler=np.zeros((f, 4, 3)),
        positions=np.zeros((f, 4, 3)),
    )
    with pytest.raises(ValueError, match="depth-first order"):
        bvh.dumps(m)


# --------------------------------------------------------------------------- Motion


def test_motion_is_frozen_and_read_only():
    m = bvh.loads(SYNTH)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.names = []
    for arr in (m.euler, m.positions, m.offsets, m.parents, m.rotations, m.end_site_offsets):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0
    assert repr(m) == "Motion(4 joints, 3 frames, frame_time=0.0333333)"


def test_motion_validation():
    m = bvh.loads(SYNTH)
    cases = [
        (dict(euler=np.zeros((3, 3, 3))), ValueError, r"`euler` to have shape \(F, 4, 3\)"),
        (dict(positions=np.zeros((2, 4, 3))), ValueError, r"`positions` to have shape \(3, 4, 3\)"),
        (dict(offsets=np.zeros((4, 2))), ValueError, r"`offsets` to have shape \(4, 3\)"),
        (dict(parents=[-1, 0, 3, 0]), ValueError, r"parents\[2\] = 3"),
        (dict(parents=[-1.0, 0, 1, 0]), TypeError, r"`parents`"),
        (dict(channels=[["Xrotation"]] * 3), ValueError, r"`channels` to have 4 entries"),
        (dict(channels=[["Xrotation"]] * 3 + [["Qrotation"]]), ValueError,
         r"Unknown channel 'Qrotation' in `channels\[3\]`"),
        (dict(frame_time=0.0), ValueError, r"`frame_time`"),
        (dict(frame_time="x"), TypeError, r"`frame_time`"),
        (dict(names=[1, 2, 3, 4]), TypeError, r"`names`"),
        (dict(end_site_parents=[2, 4]), ValueError, r"end_site_parents\[1\] = 4"),
        (dict(end_site_offsets=np.zeros((3, 3))), ValueError, r"`end_site_offsets`"),
        (dict(euler=[["a"]]), TypeError, r"`euler`"),
    ]  # fmt: skip
    for kwargs, err, match in cases:
        with pytest.raises(err, match=match):
            dataclasses.replace(m, **kwargs)


def test_with_order_errors():
    m = bvh.loads(SYNTH)
    with pytest.raises(ValueError, match=r"`order`.*'xyz'"):
        m.with_order("xyz")
    with pytest.raises(TypeError, match=r"`order`"):
        m.with_order(None)


# --------------------------------------------------------------------------- fuzzing


@pytest.fixture(scope="module")
def warm_kernels():
    bvh.loads(SYNTH).global_positions()  # compile (or load) the kernels before the examples


# Positions anywhere, or inside the MOTION block (hypothesis favours small integers).
_AT = st.integers(0, len(SYNTH)) | st.integers(SYNTH.index("MOTION"), len(SYNTH))
_CUT = st.tuples(st.just("cut"), _AT, st.just(""))
_SET = st.tuples(
    st.just("set"), _AT, st.sampled_from("{}\n\r\t -.e0123456789XYZabcO") | st.characters()
)
_INSERT = st.tuples(st.just("insert"), _AT,
                    st.sampled_from(["{", "}", "\n", " 1", "End Site", "JOINT x {",
                                     "CHANNELS 99", "nan", "\x00", "\ufeff", "Frames: 9"])
                    | st.text(max_size=8))  # fmt: skip
_BRACE = st.tuples(st.just("brace"), st.integers(0, 20), st.just(""))
_LINE = st.tuples(st.just("line"), st.integers(0, 40), st.just(""))


def _mutate(text: str, ops) -> str:
    for kind, i, s in ops:
        i = min(i, len(text))
        if kind == "cut":
            text = text[:i]
        elif kind == "set" and i < len(text):
            text = text[:i] + s + text[i + 1 :]
        elif kind == "insert":
            text = text[:i] + s + text[i:]
        elif kind == "brace":
            spots = [k for k, c in enumerate(text) if c in "{}"]
            if spots:
                k = spots[i % len(spots)]
                text = text[:k] + text[k + 1 :]
        elif kind == "line":
            lines = text.split("\n")
            del lines[i % len(lines)]
            text = "\n".join(lines)
    return text


@settings(max_examples=300, deadline=None)  # no per-example time limit: no timing asserts
@given(st.lists(st.one_of(_CUT, _SET, _INSERT, _BRACE, _LINE), min_size=1, max_size=4))
def test_fuzz_load_succeeds_or_raises_value_error(warm_kernels, ops):
    text = _mutate(SYNTH, ops)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = bvh.loads(text)
    except ValueError as e:
        assert re.match(r"<string>, line \d+: ", str(e)), str(e)
        return
    assert m.rotations.shape == (m.n_frames, m.n_joints, 4)
    assert m.global_positions().shape == (m.n_frames, m.n_joints, 3)
    m2 = bvh.loads(bvh.dumps(m))
    np.testing.assert_array_equal(m2.euler, m.euler)
