"""Files that every reader accepts.

* Every kind of glTF file quatbatch writes passes the Khronos glTF-Validator
  with no error and no warning that its source did not already have.
* ``reduce_keys`` never makes a new segment of 120 degrees or more (where a
  float32 reader may turn the other way), and its bound holds on the values as
  written (float32 or normalized integers), re-measured from the files with an
  independent decoder and scipy's ``Slerp``.
* ``.gltf`` <-> ``.glb`` round trips keep channels, meshes, skins and images
  byte for byte; BVH -> BVH keeps each joint's order; resampling keeps the last
  frame of a file whose frame time is rounded; URIs that leave the file's folder
  are refused unless asked for.
"""

from __future__ import annotations

import base64
import hashlib
import itertools
import json
import os
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA
from gltf_reference import raw_buffer, raw_json_and_bin, ref_accessor
from scipy.spatial.transform import Rotation, Slerp

import quatbatch as qb
from quatbatch import cli
from quatbatch.io import bvh, gltf

ROOT = Path(__file__).resolve().parents[1]
NODE_MODULES = ROOT / ".node" / "node_modules"
SCRIPT = ROOT / "tests" / "node" / "validate_gltf.js"
NODE = shutil.which("node")
GLTF_DIR = SHARED_DATA / "gltf"
BVH_DIR = SHARED_DATA / "bvh"

needs_data = pytest.mark.skipif(
    not SHARED_DATA.is_dir(), reason="the team's shared/data folder of real files is absent"
)
needs_validator = pytest.mark.skipif(
    NODE is None or not (NODE_MODULES / "gltf-validator").is_dir(),
    reason="the Khronos glTF-Validator needs Node and `make node-tools` (npm install into .node/)",
)


def run_cli(*args: str) -> None:
    code = cli.main([str(a) for a in args])
    assert code == 0, args


# --------------------------------------------------------------------------- the validator


def validate(paths: list[Path]) -> dict[Path, dict]:
    """The validator's report of each file (one Node process for all)."""
    env = {**os.environ, "NODE_PATH": str(NODE_MODULES)}
    done = subprocess.run(
        [NODE, str(SCRIPT), *map(str, paths)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=True,
    )
    return {Path(r["file"]): r for r in map(json.loads, done.stdout.splitlines())}


def problems(report: dict) -> Counter:
    """Errors and warnings (severity 0 and 1) by code; information and hints left out."""
    return Counter(m["code"] for m in report["messages"] if m["severity"] <= 1)


def write_every_kind(out: Path) -> dict[str, tuple[Path, Path | None]]:
    """Every kind of output quatbatch writes: name -> (file, its glTF source or None)."""
    made: dict[str, tuple[Path, Path | None]] = {}
    sources = {
        "AnimatedCube": GLTF_DIR / "AnimatedCube" / "AnimatedCube.gltf",  # .bin + PNG files
        "BoxAnimated": GLTF_DIR / "BoxAnimated" / "BoxAnimated.glb",
        "CesiumMan": GLTF_DIR / "CesiumMan" / "CesiumMan.glb",  # embedded JPEG, skin
        "AnimatedMorphCube": GLTF_DIR / "AnimatedMorphCube" / "AnimatedMorphCube.gltf",
        "SimpleSkin": GLTF_DIR / "SimpleSkin" / "SimpleSkin.gltf",
    }
    for name, src in sources.items():
        anims = gltf.load_animations(src)
        for quantize in (None, "int16", "int8"):
            for suffix in (".gltf", ".glb"):
                dst = out / f"save_animations-{name}-{quantize or 'float'}{suffix}"
                gltf.save_animations(src, dst, anims, quantize=quantize)
                made[dst.name] = (dst, src)
    walk = BVH_DIR / "cmu_01_01.bvh"
    motion = bvh.load(walk)
    nodes = [gltf.Node(motion.names[j], int(motion.parents[j]), translation=motion.offsets[j])
             for j in range(motion.n_joints)]  # fmt: skip
    times = np.arange(motion.n_frames) * motion.frame_time
    channels = [gltf.Channel(j, None, "rotation", "LINEAR", times, motion.rotations[:, j])
                for j in range(motion.n_joints)]  # fmt: skip
    for quantize in (None, "int16", "int8"):
        for suffix in (".gltf", ".glb"):
            for bones in (True, False):
                dst = out / f"save_scene-{quantize or 'float'}-bones{int(bones)}{suffix}"
                gltf.save_scene(dst, nodes, [gltf.Animation("walk", channels)], bones=bones,
                                quantize=quantize)  # fmt: skip
                made[dst.name] = (dst, None)
    commands = {
        "convert-bvh.glb": (["convert", walk], None),
        "convert-bvh.gltf": (["convert", walk], None),
        "convert-bvh-int16.glb": (["convert", walk, "--quantize", "int16"], None),
        "convert-glb.gltf": (["convert", sources["CesiumMan"]], sources["CesiumMan"]),
        "convert-gltf.glb": (["convert", sources["AnimatedCube"]], sources["AnimatedCube"]),
        "resample-glb.glb": (["resample", sources["CesiumMan"], "--fps", "24"],
                             sources["CesiumMan"]),
        "resample-gltf.gltf": (["resample", GLTF_DIR / "InterpolationTest" /
                                "InterpolationTest.gltf", "--fps", "30"],
                               GLTF_DIR / "InterpolationTest" / "InterpolationTest.gltf"),
        "resample-gltf-int8.glb": (["resample", sources["AnimatedCube"], "--fps", "30",
                                    "--quantize", "int8"], sources["AnimatedCube"]),
        "reduce-bvh.glb": (["reduce", walk, "-t", "0.5"], None),
        "reduce-bvh-int8.gltf": (["reduce", walk, "-t", "1", "--quantize", "int8"], None),
        "reduce-glb-int16.glb": (["reduce", sources["CesiumMan"], "-t", "0.5", "--quantize",
                                  "int16"], sources["CesiumMan"]),
        "reduce-gltf.gltf": (["reduce", sources["BoxAnimated"].with_suffix(".gltf"), "-t", "1"],
                             sources["BoxAnimated"].with_suffix(".gltf")),
    }  # fmt: skip
    for name, (args, src) in commands.items():
        dst = out / name
        run_cli(*args[:2], "-o", dst, *args[2:])
        made[name] = (dst, src)
    run_cli("demo", "--out", out / "demo", "--minutes", "0.02", "--no-scipy")
    made["demo walk.glb"] = (out / "demo" / "walk.glb", None)
    return made


@pytest.fixture(scope="module")
def validated(tmp_path_factory):
    made = write_every_kind(tmp_path_factory.mktemp("every-kind"))
    sources = sorted({src for _, src in made.values() if src is not None})
    reports = validate([p for p, _ in made.values()] + sources)
    return {name: (reports[p], None if s is None else reports[s]) for name, (p, s) in made.items()}


@needs_data
@needs_validator
def test_every_output_kind_is_validator_clean(validated):
    """Zero errors and zero warnings that the source did not already have, per output kind."""
    assert len(validated) == 30 + 12 + 12 + 1
    bad = {}
    for name, (report, source) in sorted(validated.items()):
        new = problems(report) - (problems(source) if source is not None else Counter())
        if new:
            bad[name] = dict(new)
    assert not bad, bad
    # outputs made from BVH or from scratch are clean outright
    clean = [r for r, s in validated.values() if s is None]
    assert all(r["errors"] == 0 and r["warnings"] == 0 for r in clean)


@needs_data
@needs_validator
def test_quantized_outputs_declare_no_extension(validated, tmp_path):
    """Normalized int8/int16 rotation outputs are core glTF 2.0: nothing is declared."""
    src = GLTF_DIR / "BoxAnimated" / "BoxAnimated.gltf"
    for quantize in ("int16", "int8"):
        dst = tmp_path / f"q-{quantize}.gltf"
        gltf.save_animations(src, dst, gltf.load_animations(src), quantize=quantize)
        doc = json.loads(dst.read_text())
        assert "extensionsUsed" not in doc and "extensionsRequired" not in doc
    for name, (report, _) in validated.items():
        assert "NON_REQUIRED_EXTENSION" not in problems(report), name


def test_validator_sees_a_broken_file(tmp_path):
    """The check can fail: an accessor past the end of its buffer is an error."""
    if NODE is None or not (NODE_MODULES / "gltf-validator").is_dir():
        pytest.skip("the Khronos glTF-Validator needs Node and `make node-tools`")
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": 4, "uri": "data:application/octet-stream;base64,AAAAAA=="}],
        "bufferViews": [{"buffer": 0, "byteLength": 64}],
    }
    (tmp_path / "bad.gltf").write_text(json.dumps(doc))
    [report] = validate([tmp_path / "bad.gltf"]).values()
    assert report["errors"] >= 1 and "BUFFER_VIEW_TOO_LONG" in problems(report)


# --------------------------------------------------------------------------- segment limit


def steady_spin(keys: int = 200, step_deg: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    """A constant-speed spin about (1, 2, 3): `step_deg` per key (scipy builds it)."""
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    angles = np.radians(step_deg) * np.arange(keys)
    xyzw = Rotation.from_rotvec(angles[:, None] * axis).as_quat()
    return np.arange(keys, dtype=np.float64) / 30.0, qb.from_xyzw(xyzw)


def assert_safe_segments(values: np.ndarray, idx: np.ndarray, limit_deg: float = 120.0) -> None:
    """No new kept segment at or above the limit, and float32 agrees on every dot's sign."""
    unit = values / np.linalg.norm(values, axis=-1, keepdims=True)
    for a, b in itertools.pairwise(idx):
        p, q = unit[a], unit[b]
        dot64 = np.sum(p * q, axis=-1)
        dot32 = np.sum(p.astype(np.float32) * q.astype(np.float32), axis=-1, dtype=np.float32)
        if b > a + 1:
            angle = np.degrees(2.0 * np.arccos(np.clip(np.abs(dot64), 0.0, 1.0)))
            assert np.all(angle < limit_deg), (a, b, angle)
            assert np.all(np.sign(dot32) == np.sign(dot64)), (a, b)


def test_steady_spin_keeps_no_segment_that_a_float32_reader_turns_the_other_way():
    times, values = steady_spin()
    idx = qb.reduce_keys(times, values, 0.5, degrees=True)
    assert_safe_segments(values, idx)
    # 60 degrees per key: two keys apart is 120 degrees, at the limit (kept or not by the
    # rounding of the angle), three apart 180 degrees, never; without the limit the
    # reduction kept 180-degree segments with |dot| ~ 1e-9
    assert np.diff(idx).max() <= 2
    free = qb.reduce_keys(times, values, 0.5, degrees=True, max_segment_angle=180.0)
    assert np.diff(free).max() >= 3  # the limit is what keeps them out
    # a slower spin is still reduced, within the limit, and reproduces the spin (scipy's Slerp)
    times, values = steady_spin(step_deg=25.0)
    idx = qb.reduce_keys(times, values, 0.5, degrees=True)
    assert_safe_segments(values, idx)
    assert 40 < len(idx) < 100  # 4 keys (100 degrees) per segment at most
    back = Slerp(times[idx], Rotation.from_quat(qb.to_xyzw(values[idx])))(times)
    err = (back.inv() * Rotation.from_quat(qb.to_xyzw(values))).magnitude()
    assert np.degrees(err.max()) <= 0.5


def test_segment_limit_argument():
    times, values = steady_spin(keys=40, step_deg=25.0)
    for limit, most in ((60.0, 2), (90.0, 3), (120.0, 4), (170.0, 6)):
        idx = qb.reduce_keys(times, values, 1.0, degrees=True, max_segment_angle=limit)
        assert np.diff(idx).max() <= most, limit  # (most) * 25 degrees < limit
        assert_safe_segments(values, idx, limit)
    rad = qb.reduce_keys(times, values, np.radians(1.0), max_segment_angle=np.radians(90.0))
    np.testing.assert_array_equal(
        rad, qb.reduce_keys(times, values, 1.0, degrees=True, max_segment_angle=90.0)
    )
    for bad in (0.0, -1.0, 181.0, np.nan, np.inf):
        with pytest.raises(ValueError, match=r"`max_segment_angle` to be in \(0, 180 degrees\]"):
            qb.reduce_keys(times, values, 1.0, degrees=True, max_segment_angle=bad)
    with pytest.raises(ValueError, match=r"`max_segment_angle` to be in \(0, pi\]"):
        qb.reduce_keys(times, values, 0.1, max_segment_angle=4.0)
    with pytest.raises(TypeError, match="`max_segment_angle` to be a real number, got str"):
        qb.reduce_keys(times, values, 0.1, max_segment_angle="90")


def test_segments_the_source_already_had_are_kept_whatever_their_angle():
    """Keys 150 degrees apart: each neighbouring pair is the source's own segment."""
    times, values = steady_spin(keys=10, step_deg=150.0)
    np.testing.assert_array_equal(qb.reduce_keys(times, values, 5.0, degrees=True), np.arange(10))


@needs_data
def test_animated_triangle_keeps_its_quarter_turns(tmp_path):
    """AnimatedTriangle: 90 degrees per key; dropping t = 0.25 made a 180-degree segment."""
    src = GLTF_DIR / "AnimatedTriangle" / "AnimatedTriangle.gltf"
    [anim] = gltf.load_animations(src)
    [ch] = anim.channels
    idx = qb.reduce_keys(ch.times, ch.values, 0.5, degrees=True)
    np.testing.assert_array_equal(idx, np.arange(len(ch.times)))
    assert_safe_segments(np.asarray(ch.values, dtype=np.float64), idx)
    run_cli("reduce", src, "-t", "0.5", "-o", tmp_path / "tri.gltf")
    doc, _ = raw_json_and_bin(tmp_path / "tri.gltf")
    sampler = doc["animations"][0]["samplers"][0]
    assert doc["accessors"][sampler["input"]]["count"] == len(ch.times)


# --------------------------------------------------------------------------- bound as written


def bvh_rotations(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(frame times, (F, J) scipy Rotations as xyzw) from the file's own Euler numbers."""
    m = bvh.load(path)
    rots = np.empty((m.n_frames, m.n_joints, 4))
    for j, order in enumerate(m.orders):
        rots[:, j] = Rotation.from_euler(order, m.euler[:, j], degrees=True).as_quat()
    return np.arange(m.n_frames) * m.frame_time, rots


def read_rotation_channels(path: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """node -> (times, xyzw values) of every rotation channel, by the independent decoder."""
    doc, _ = raw_json_and_bin(path)
    out = {}
    for ch in doc["animations"][0]["channels"]:
        if ch["target"]["path"] != "rotation":
            continue
        s = doc["animations"][0]["samplers"][ch["sampler"]]
        out[ch["target"]["node"]] = (ref_accessor(path, s["input"])[:, 0],
                                     ref_accessor(path, s["output"]))  # fmt: skip
    return out


BVH_FILES = ["cmu_01_01.bvh", "cmu_01_03.bvh", "Boxing_Toes.bvh"]


@needs_data
@pytest.mark.parametrize("name", BVH_FILES)
def test_reduction_bound_holds_on_the_written_file(tmp_path, name):
    """The file never exceeds the tolerance it was written with (float32 and int16 keys).

    Re-measured from the file: accessors decoded element by element with struct, the
    kept keys interpolated by scipy's Slerp at every source frame, against the source
    file's Euler angles through scipy.
    """
    src = BVH_DIR / name
    times, source = bvh_rotations(src)
    for tolerance in (0.1, 0.5, 1.0):
        for quantize in (None, "int16"):
            dst = tmp_path / f"{tolerance}-{quantize}.glb"
            args = ["--quantize", quantize] if quantize else []
            run_cli("reduce", src, "-t", str(tolerance), "-o", dst, "--no-bones", *args)
            channels = read_rotation_channels(dst)
            assert sorted(channels) == list(range(source.shape[1]))
            worst = 0.0
            for j, (t, xyzw) in channels.items():
                assert t[0] == np.float32(times[0]) and t[-1] == np.float32(times[-1])
                back = Slerp(t, Rotation.from_quat(xyzw))(np.clip(times, t[0], t[-1]))
                err = (back.inv() * Rotation.from_quat(source[:, j])).magnitude()
                worst = max(worst, float(np.degrees(err.max())))
                assert_safe_segments(qb.from_xyzw(xyzw), np.arange(len(t)))
            assert worst <= tolerance, (tolerance, quantize, worst)


def test_reduce_keys_checks_the_stored_values():
    """With storage, the bound holds for the keys as a reader decodes them."""
    rng = np.random.default_rng(5)
    times = np.cumsum(rng.uniform(0.005, 0.02, 3000))
    rv = np.cumsum(rng.normal(scale=0.01, size=(3000, 3)), axis=0)
    values = qb.from_xyzw(Rotation.from_rotvec(rv).as_quat())
    for storage, tol in (("float32", np.radians(0.05)), ("int16", np.radians(0.05)),
                         ("int8", np.radians(1.0))):  # fmt: skip
        idx = qb.reduce_keys(times, values, tol, storage=storage)
        kt = times.astype(np.float32).astype(np.float64)[idx]
        xyzw = qb.to_xyzw(values[idx])
        if storage == "float32":
            stored = xyzw.astype(np.float32)
        else:
            scale = {"int16": 32767.0, "int8": 127.0}[storage]
            stored = np.maximum(np.round(xyzw * scale) / scale, -1.0)  # glTF's decoding
        back = Slerp(kt, Rotation.from_quat(stored))(np.clip(times, kt[0], kt[-1]))
        err = (back.inv() * Rotation.from_quat(qb.to_xyzw(values))).magnitude()
        assert err.max() <= tol, storage
    # int8 steps are 1/127 (up to ~0.45 degrees per key): a bound it cannot keep is refused
    tol = np.radians(0.05)
    with pytest.raises(ValueError, match="`tolerance` to exceed the error of storing the keys"):
        qb.reduce_keys(times, values, tol, storage="int8")
    with pytest.raises(ValueError, match="`storage` must be one of 'float64', 'float32'"):
        qb.reduce_keys(times, values, tol, storage="float16")
    with pytest.raises(ValueError, match="must lie in \\[-1, 1\\] to be quantized"):
        qb.reduce_keys(times, 1.5 * values, tol, storage="int16")
    with pytest.raises(ValueError, match="strictly increasing once rounded to float32"):
        qb.reduce_keys(1e6 + np.arange(3) * 1e-4, values[:3], tol, storage="float32")


# --------------------------------------------------------------------------- containers


def view_bytes(path: Path, doc: dict, binary: bytes | None, v: int) -> bytes:
    bv = doc["bufferViews"][v]
    buf = raw_buffer(path, doc, binary, bv["buffer"])
    start = bv.get("byteOffset", 0)
    return buf[start : start + bv["byteLength"]]


def accessor_bytes(path: Path, doc: dict, binary: bytes | None, a: int) -> bytes:
    """The bytes accessor `a` covers (its bufferView from the accessor's offset on)."""
    acc = doc["accessors"][a]
    if "bufferView" not in acc:
        return b""
    return view_bytes(path, doc, binary, acc["bufferView"])[acc.get("byteOffset", 0) :]


def image_bytes(path: Path, doc: dict, binary: bytes | None, i: int) -> bytes:
    image = doc["images"][i]
    if "bufferView" in image:
        return view_bytes(path, doc, binary, image["bufferView"])
    uri = image["uri"]
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    return (path.parent / uri).read_bytes()


def without_layout(obj):
    """A JSON tree without the keys that say where bytes are (they move between containers)."""
    if isinstance(obj, dict):
        return {k: without_layout(v) for k, v in obj.items() if k not in ("bufferView",
                                                                         "byteOffset")}
    if isinstance(obj, list):
        return [without_layout(v) for v in obj]
    return obj


WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
SIZES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}


def accessor_span(doc: dict, a: int) -> int:
    """How many bytes accessor `a` reads from its offset (strided views included)."""
    acc = doc["accessors"][a]
    element = WIDTHS[acc["type"]] * SIZES[acc["componentType"]]
    stride = doc["bufferViews"][acc["bufferView"]].get("byteStride", element)
    return (acc["count"] - 1) * stride + element


def assert_same_content(a: Path, b: Path) -> None:
    """Everything but the buffers' layout is the same: JSON parts, accessor bytes, images."""
    da, ba = raw_json_and_bin(a)
    db, bb = raw_json_and_bin(b)
    for key in ("nodes", "meshes", "skins", "materials", "textures", "samplers", "scenes",
                "cameras"):  # fmt: skip
        assert without_layout(da.get(key)) == without_layout(db.get(key)), key
    old = da.get("accessors", [])  # kept at their indices; the new keys' accessors follow
    assert without_layout(db.get("accessors", [])[: len(old)]) == without_layout(old)
    for i, acc in enumerate(old):
        if "bufferView" in acc:
            n = accessor_span(da, i)
            assert accessor_bytes(a, da, ba, i)[:n] == accessor_bytes(b, db, bb, i)[:n], i
    for x, y in zip(da.get("animations", []), db.get("animations", []), strict=True):
        assert x.get("name") == y.get("name") and x["channels"] == y["channels"]
        for s, t in zip(x["samplers"], y["samplers"], strict=True):
            assert s.get("interpolation") == t.get("interpolation")
            for key in ("input", "output"):  # the keys, decoded element by element
                np.testing.assert_array_equal(ref_accessor(a, s[key]), ref_accessor(b, t[key]))
    for i in range(len(da.get("images", []))):
        assert image_bytes(a, da, ba, i) == image_bytes(b, db, bb, i), i


ROUND_TRIPS = [
    "AnimatedCube/AnimatedCube.gltf",  # external .bin and two PNG files
    "BoxAnimated/BoxAnimated.gltf",
    "InterpolationTest/InterpolationTest.gltf",  # a JPEG file, sparse-free CUBICSPLINE
    "SimpleSkin/SimpleSkin.gltf",  # data URIs
    "CesiumMan/CesiumMan.glb",  # embedded JPEG, skin, then .gltf and back
    "RiggedFigure/RiggedFigure.glb",
]


@needs_data
@pytest.mark.parametrize("name", ROUND_TRIPS)
def test_container_round_trip_keeps_every_byte_that_matters(tmp_path, name):
    src = GLTF_DIR / name
    other = ".glb" if src.suffix == ".gltf" else ".gltf"
    middle = tmp_path / "m" / ("x" + other)
    back = tmp_path / "b" / ("y" + src.suffix)
    middle.parent.mkdir()
    back.parent.mkdir()
    gltf.save_animations(src, middle, gltf.load_animations(src))
    gltf.save_animations(middle, back, gltf.load_animations(middle))
    for path in (middle, back):
        assert_same_content(src, path)
        for a, b in zip(gltf.load_animations(src), gltf.load_animations(path), strict=True):
            for x, y in zip(a.channels, b.channels, strict=True):
                np.testing.assert_array_equal(x.times, y.times)
                np.testing.assert_array_equal(x.values, y.values)
    if other == ".glb":  # everything inside one file: nothing else was written
        assert sorted(p.name for p in middle.parent.iterdir()) == ["x.glb"]
        doc, _ = raw_json_and_bin(middle)
        assert len(doc["buffers"]) == 1 and "uri" not in doc["buffers"][0]
        assert all("uri" not in im for im in doc.get("images", []))
    else:  # the BIN chunk as x.<hash>.bin, embedded images as files, no dead image bytes
        doc, _ = raw_json_and_bin(middle)
        bin_name = doc["buffers"][0]["uri"]
        bin_bytes = (middle.parent / bin_name).read_bytes()
        assert bin_name == f"x.{hashlib.sha256(bin_bytes).hexdigest()[:16]}.bin"  # by content
        names = {im["uri"] for im in doc.get("images", [])}
        assert sorted(p.name for p in middle.parent.iterdir()) == sorted({"x.gltf", bin_name}
                                                                          | names)  # fmt: skip
        for i in range(len(names)):
            assert image_bytes(middle, doc, None, i) not in bin_bytes


@needs_data
def test_gltf_to_glb_refuses_an_image_outside_the_folder(tmp_path):
    src_dir = tmp_path / "asset"
    shutil.copytree(GLTF_DIR / "AnimatedCube", src_dir)
    doc = json.loads((src_dir / "AnimatedCube.gltf").read_text())
    (tmp_path / "shared.png").write_bytes((src_dir / doc["images"][0]["uri"]).read_bytes())
    doc["images"][0]["uri"] = "../shared.png"
    (src_dir / "AnimatedCube.gltf").write_text(json.dumps(doc))
    src = src_dir / "AnimatedCube.gltf"
    anims = gltf.load_animations(src)  # the buffers are inside: loading is fine
    with pytest.raises(ValueError, match=r"images\[0\]: uri '\.\./shared\.png' leads outside"):
        gltf.save_animations(src, tmp_path / "out.glb", anims)
    assert not (tmp_path / "out.glb").exists()
    gltf.save_animations(src, tmp_path / "out.glb", anims, allow_outside_paths=True)
    out_doc, out_bin = raw_json_and_bin(tmp_path / "out.glb")
    assert image_bytes(tmp_path / "out.glb", out_doc, out_bin, 0) == (
        tmp_path / "shared.png"
    ).read_bytes()


# --------------------------------------------------------------------------- paths outside


def outside_file(tmp_path: Path, how: str) -> Path:
    """A .gltf in `tmp_path/in` whose buffer is `tmp_path/secret.bin`, reached by `how`."""
    src = GLTF_DIR / "BoxAnimated" / "BoxAnimated.gltf"
    folder = tmp_path / "in"
    folder.mkdir()
    doc = json.loads(src.read_text())
    (tmp_path / "secret.bin").write_bytes((src.parent / doc["buffers"][0]["uri"]).read_bytes())
    if how == "dotdot":
        doc["buffers"][0]["uri"] = "../secret.bin"
    elif how == "escaped":
        doc["buffers"][0]["uri"] = "sub/..%2F..%2Fsecret.bin"
        (folder / "sub").mkdir()
    else:  # a link inside the folder that points out of it
        (folder / "link.bin").symlink_to(tmp_path / "secret.bin")
        doc["buffers"][0]["uri"] = "link.bin"
    (folder / "box.gltf").write_text(json.dumps(doc))
    return folder / "box.gltf"


@needs_data
@pytest.mark.parametrize("how", ["dotdot", "escaped", "link"])
def test_uris_outside_the_folder_are_refused_unless_allowed(tmp_path, capsys, how):
    path = outside_file(tmp_path, how)
    with pytest.raises(ValueError, match=r"box\.gltf: buffers\[0\]: uri .* leads outside"):
        gltf.load_animations(path)
    want = gltf.load_animations(GLTF_DIR / "BoxAnimated" / "BoxAnimated.gltf")
    got = gltf.load_animations(path, allow_outside_paths=True)
    np.testing.assert_array_equal(got[0].channels[0].values, want[0].channels[0].values)
    assert cli.main(["info", str(path)]) == 1
    assert "leads outside the file's folder" in capsys.readouterr().err
    assert cli.main(["info", str(path), "--allow-outside-paths"]) == 0
    out = path.parent / "r.gltf"  # beside the source: the same URI reaches the same file
    assert cli.main(["resample", str(path), "--fps", "10", "-o", str(out)]) == 1
    assert not out.exists()
    assert cli.main(["resample", str(path), "--fps", "10", "-o", str(out),
                     "--allow-outside-paths"]) == 0  # fmt: skip
    assert out.exists()


# --------------------------------------------------------------------------- last frame


def rounded_bvh(frames: int, frame_time: str) -> str:
    """A one-joint BVH spinning about Y, 3 degrees per frame, with a printed frame time."""
    rows = "\n".join(f"0 0 0 0 {3.0 * i:.4f} 0" for i in range(frames))
    return (
        "HIERARCHY\nROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Yrotation Xrotation\n  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\n"
        f"MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n{rows}\n"
    )


def test_resampling_keeps_the_last_frame_of_a_rounded_frame_time(tmp_path):
    """69 frames at 'Frame Time: 0.0333333' to 30 fps: 69 frames, the last one the last key."""
    src = tmp_path / "r.bvh"
    src.write_text(rounded_bvh(69, "0.0333333"))
    run_cli("resample", src, "--fps", "30", "-o", tmp_path / "r30.bvh")
    text = (tmp_path / "r30.bvh").read_text()
    assert "Frames: 69" in text
    last = [float(x) for x in text.strip().splitlines()[-1].split()]
    np.testing.assert_allclose(last[3:], [0.0, 3.0 * 68, 0.0], atol=1e-9)
    # glTF resampling: the 30 fps grid lands on the last key, which is kept as it is
    times, values = np.arange(69) * 0.0333333, qb.from_euler(
        np.radians(np.c_[np.zeros(69), 3.0 * np.arange(69), np.zeros(69)]), "ZYX"
    )
    new_t, new_v = qb.resample(times, values, fps=30.0)
    assert new_t.shape == (69,) and new_t[-1] == times[-1]
    np.testing.assert_allclose(np.diff(new_t[:-1]), 1 / 30, rtol=1e-12)
    np.testing.assert_array_equal(new_v[-1], qb.normalize(values[-1]))
    # a genuinely shorter last frame is still appended, not merged
    new_t, _ = qb.resample(times[:61], values[:61], fps=24.0)  # 2.0 s -> 48.0 frames of 24 fps
    np.testing.assert_allclose(new_t[-1], times[60])
    assert new_t.shape == (49,)
