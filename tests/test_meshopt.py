"""EXT_meshopt_compression and KHR_meshopt_compression, read and written.

* Reading: every ``gltfpack -c`` / ``-cc`` packing of the shared glTF scenes
  loads with the channels and key times of gltfpack's uncompressed packing of
  the same scene (``-c`` is lossless: equal values; ``-cc``'s filters within
  their rounding), and glTF-Transform's ``meshopt`` output within its
  quantization of the source. The files are made by the npm tools in a
  temporary folder (``make node-tools``); without them the tests skip.
* A file that requires an extension quatbatch cannot decode is refused by
  name; a corrupt stream is a one-line ValueError naming the bufferView.
* Writing (``compression="meshopt"`` / ``"meshopt-khr"``, ``--meshopt``): the
  values read back equal those of the same file written uncompressed, three.js
  (GLTFLoader with its MeshoptDecoder) reads the same values, the layout is one
  bufferView per accessor in a fallback buffer, and compress's bound holds on
  the compressed file.
"""

from __future__ import annotations

import base64
import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA
from test_file_validity import needs_validator, problems, validate

import quatbatch as qb
from quatbatch import cli
from quatbatch.io import gltf
from quatbatch.io.gltf.compression import meshopt_extension

try:
    import meshopt
except ImportError:  # the tests that need the codec skip; those of its absence run
    meshopt = None
needs_meshopt = pytest.mark.skipif(
    meshopt is None, reason="the meshopt package (the [meshopt] extra) is not installed"
)
pytest.importorskip("pygltflib", reason="pygltflib (the [gltf] extra) is not installed")

ROOT = Path(__file__).resolve().parents[1]
NODE_MODULES = ROOT / ".node" / "node_modules"
GLTFPACK = NODE_MODULES / ".bin" / "gltfpack"
GLTF_TRANSFORM = NODE_MODULES / ".bin" / "gltf-transform"
THREE = NODE_MODULES / "three"
NODE = shutil.which("node")
GLTF_DIR = SHARED_DATA / "gltf"

needs_data = pytest.mark.skipif(not GLTF_DIR.is_dir(), reason="the shared/data folder is absent")
needs_gltfpack = pytest.mark.skipif(
    NODE is None or not GLTFPACK.exists(),
    reason="gltfpack needs Node and `make node-tools` (npm install into .node/)",
)
needs_gltf_transform = pytest.mark.skipif(
    NODE is None or not GLTF_TRANSFORM.exists(),
    reason="glTF-Transform needs Node and `make node-tools` (npm install into .node/)",
)
MESHOPT_DECODER = THREE / "examples" / "jsm" / "libs" / "meshopt_decoder.module.js"
needs_three = pytest.mark.skipif(
    NODE is None or not MESHOPT_DECODER.exists(),
    reason="three.js needs Node and `make node-tools` (npm install into .node/)",
)


def scenes() -> list[Path]:
    if not GLTF_DIR.is_dir():
        return []
    return sorted(p for p in GLTF_DIR.rglob("*") if p.suffix in (".gltf", ".glb"))


def run_tool(*args) -> None:
    subprocess.run([str(a) for a in args], check=True, capture_output=True, timeout=120)


def glb_json(path: Path) -> dict:
    data = path.read_bytes()
    if data[:4] != b"glTF":
        return json.loads(data)
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + n])


def channels(path: Path) -> dict:
    """(animation, node, path) -> channel, of every animation of a file."""
    return {
        (a, ch.node, ch.path): ch
        for a, anim in enumerate(gltf.load_animations(path))
        for ch in anim.channels
    }


# --------------------------------------------------------------------------- reading


@pytest.fixture(scope="module")
def gltfpack_outputs(tmp_path_factory) -> dict[Path, dict[str, Path]]:
    """Each shared scene packed by gltfpack: plain (uncompressed), ``-c`` and ``-cc``."""
    out = tmp_path_factory.mktemp("gltfpack")
    made = {}
    for i, src in enumerate(scenes()):
        paths = {}
        for kind, flags in (("plain", []), ("c", ["-c"]), ("cc", ["-cc"])):
            paths[kind] = out / f"{i}_{src.stem}.{kind}.glb"
            run_tool(GLTFPACK, "-i", src, "-o", paths[kind], *flags)
        made[src] = paths
    return made


def _max_rows_error(a: np.ndarray, b: np.ndarray, path: str) -> float:
    """The largest difference of two channels' values; rotations as rotations (q = -q)."""
    a, b = a.astype(np.float64), b.astype(np.float64)
    err = np.abs(a - b).reshape(len(a), -1).max(axis=1, initial=0.0)
    if path == "rotation":  # the QUATERNION filter stores one sign of each
        err = np.minimum(err, np.abs(a + b).reshape(len(a), -1).max(axis=1, initial=0.0))
    return float(np.max(err, initial=0.0))


@needs_meshopt
@needs_data
@needs_gltfpack
def test_every_gltfpack_packing_loads_as_the_uncompressed_one(gltfpack_outputs):
    """``-c`` equals the uncompressed packing; ``-cc`` within its filters' rounding."""
    assert len(gltfpack_outputs) >= 12
    loaded = 0
    for src, paths in gltfpack_outputs.items():
        plain = channels(paths["plain"])
        for kind in ("c", "cc"):
            doc = glb_json(paths[kind])
            assert "EXT_meshopt_compression" in doc["extensionsRequired"], src
            got = channels(paths[kind])
            assert got.keys() == plain.keys(), (src, kind)
            for key, ch in plain.items():
                other = got[key]
                assert other.interpolation == ch.interpolation
                np.testing.assert_array_equal(other.times, ch.times)
                err = _max_rows_error(other.values, ch.values, ch.path)
                # -c: the same bytes, losslessly coded. -cc: QUATERNION (12-bit components
                # of the smallest three, a step of 2^-11 / sqrt 2 each) and EXPONENTIAL
                # (gltfpack keeps 16-bit mantissas: a relative step of 2^-15) filters.
                scale = max(1.0, float(np.max(np.abs(ch.values), initial=0.0)))
                bound = 0.0 if kind == "c" else 1e-3 * scale
                assert err <= bound, (src.name, kind, key, err)
            loaded += 1
    assert loaded == 2 * len(gltfpack_outputs)


@needs_meshopt
@needs_data
@needs_gltf_transform
def test_every_gltf_transform_meshopt_output_loads_as_its_source(tmp_path):
    """glTF-Transform's ``meshopt`` keeps every channel and key time; its quantization of the
    values (measured: at most 2.7e-4 of the largest value, on SimpleSkin) stays within 1e-3."""
    compressed = 0  # files whose animation outputs are compressed
    for i, src in enumerate(scenes()):
        out = tmp_path / f"{i}_{src.stem}.glb"
        run_tool(GLTF_TRANSFORM, "meshopt", src, out)
        doc = glb_json(out)
        assert "EXT_meshopt_compression" in doc.get("extensionsUsed", []), src.name
        outputs = [doc["accessors"][s["output"]] for a in doc.get("animations", [])
                   for s in a["samplers"]]  # fmt: skip
        compressed += any("extensions" in doc["bufferViews"][acc["bufferView"]]
                          for acc in outputs)  # fmt: skip
        want, got = channels(src), channels(out)
        assert got.keys() == want.keys(), src.name
        for key, ch in want.items():
            np.testing.assert_array_equal(got[key].times, ch.times)
            err = _max_rows_error(got[key].values, ch.values, ch.path)
            assert err <= 1e-3 * max(1.0, float(np.max(np.abs(ch.values)))), (src.name, key, err)
    assert compressed >= 15


def _stream_file(tmp_path: Path, name: str, views: list[tuple[bytes, dict, int]]) -> Path:
    """A .gltf whose bufferViews are the given streams (bytes, extension fields, decoded size)."""
    data = b"".join(stream + b"\0" * (-len(stream) % 4) for stream, _, _ in views)
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": [name], "extensionsRequired": [name],
           "buffers": [{"byteLength": len(data),
                        "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(data).decode()},
                       {"byteLength": sum(n for _, _, n in views),
                        "extensions": {name: {"fallback": True}}}],
           "bufferViews": []}  # fmt: skip
    at = fallback_at = 0
    for stream, fields, size in views:
        doc["bufferViews"].append({"buffer": 1, "byteOffset": fallback_at, "byteLength": size,
                                   "extensions": {name: {"buffer": 0, "byteOffset": at,
                                                         "byteLength": len(stream),
                                                         **fields}}})  # fmt: skip
        at += len(stream) + (-len(stream) % 4)
        fallback_at += size
    path = tmp_path / "streams.gltf"
    path.write_text(json.dumps(doc))
    return path


def _meshopt_file(tmp_path: Path) -> Path:
    """A .gltf with one translation channel, its times and values compressed by meshoptimizer's
    encoder (EXT, codec version 0) into a data URI, its bufferViews in a fallback buffer."""
    t = np.linspace(0.0, 1.0, 11, dtype=np.float32)
    v = np.c_[t, -t, 2 * t].astype(np.float32)
    streams = [meshopt.encode_gltf_buffer(x.reshape(11, -1), "ATTRIBUTES") for x in (t, v)]
    path = _stream_file(tmp_path, "EXT_meshopt_compression", [
        (streams[0], {"mode": "ATTRIBUTES", "byteStride": 4, "count": 11}, t.nbytes),
        (streams[1], {"mode": "ATTRIBUTES", "byteStride": 12, "count": 11}, v.nbytes),
    ])  # fmt: skip
    doc = json.loads(path.read_text())
    doc["nodes"] = [{"name": "box"}]
    doc["accessors"] = [
        {"bufferView": 0, "componentType": 5126, "count": 11, "type": "SCALAR", "min": [0.0],
         "max": [1.0]},
        {"bufferView": 1, "componentType": 5126, "count": 11, "type": "VEC3"},
    ]  # fmt: skip
    target = {"node": 0, "path": "translation"}
    doc["animations"] = [{"channels": [{"sampler": 0, "target": target}],
                          "samplers": [{"input": 0, "output": 1}]}]  # fmt: skip
    path.write_text(json.dumps(doc))
    [anim] = gltf.load_animations(path)  # as made: it reads
    np.testing.assert_array_equal(anim.channels[0].values, v)
    return path


@needs_meshopt
def test_every_mode_and_filter_decodes_to_what_was_encoded(tmp_path):
    """Streams made by meshoptimizer's encoder, read back through a file's bufferViews: each
    equals its source data (the lossless modes) or lies within its filter's rounding."""
    rng = np.random.default_rng(7)
    triangles = rng.integers(0, 300, 3 * 200).astype(np.uint32)
    sequence = np.sort(rng.integers(0, 70000, 500)).astype(np.uint32)
    floats = rng.normal(size=(64, 3)).astype(np.float32)
    q = qb.normalize(rng.normal(size=(64, 4)))
    normals = rng.normal(size=(64, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    colors = rng.random((64, 4)).astype(np.float32)

    def attributes(rows: np.ndarray, version: int = 0) -> bytes:
        return meshopt.encode_vertex_buffer_level(rows, 2, version)

    ext_views = [
        (meshopt.encode_index_buffer(triangles), {"mode": "TRIANGLES", "byteStride": 4,
                                                  "count": triangles.size}, triangles.nbytes),
        (meshopt.encode_index_sequence(sequence), {"mode": "INDICES", "byteStride": 4,
                                                   "count": sequence.size}, sequence.nbytes),
        (attributes(floats.view(np.uint8).reshape(64, 12)),
         {"mode": "ATTRIBUTES", "byteStride": 12, "count": 64}, floats.nbytes),
        (attributes(meshopt.encode_filter_quat(qb.to_xyzw(q), 8, 12)),
         {"mode": "ATTRIBUTES", "byteStride": 8, "count": 64, "filter": "QUATERNION"}, 64 * 8),
        (attributes(meshopt.encode_filter_oct(np.c_[normals, np.ones(64)], 8, 12)),
         {"mode": "ATTRIBUTES", "byteStride": 8, "count": 64, "filter": "OCTAHEDRAL"}, 64 * 8),
        (attributes(meshopt.encode_filter_exp(floats, 15, "Separate")),
         {"mode": "ATTRIBUTES", "byteStride": 12, "count": 64, "filter": "EXPONENTIAL"}, 64 * 12),
    ]  # fmt: skip
    doc = gltf.container.Document(_stream_file(tmp_path, "EXT_meshopt_compression", ext_views))

    def view(i: int, dtype) -> np.ndarray:
        return np.frombuffer(bytes(doc._view(i, "test")[0]), dtype)

    decoded = view(0, "<u4").reshape(-1, 3)  # the codec may rotate a triangle's corners
    assert sorted(map(tuple, np.sort(decoded, axis=1))) == sorted(
        map(tuple, np.sort(triangles.reshape(-1, 3), axis=1))
    )
    np.testing.assert_array_equal(view(1, "<u4"), sequence)
    np.testing.assert_array_equal(view(2, "<f4").reshape(64, 3), floats)
    got_q = qb.from_xyzw(view(3, "<i2").reshape(64, 4) / 32767.0)
    angle = qb.angle_between(got_q, q)  # 12-bit smallest three: ~1e-3 rad at most
    assert np.max(angle) < 2e-3
    got_n = view(4, "<i2").reshape(64, 4)[:, :3] / 32767.0
    assert np.max(np.abs(got_n - normals)) < 2e-3
    got_f = view(5, "<f4").reshape(64, 3)
    assert np.max(np.abs(got_f - floats) / np.maximum(np.abs(floats), 1e-3)) < 2.0**-13

    # KHR: codec version 1 streams and the COLOR filter (8-bit YCoCg with alpha)
    khr_views = [
        (attributes(floats.view(np.uint8).reshape(64, 12), 1),
         {"mode": "ATTRIBUTES", "byteStride": 12, "count": 64}, floats.nbytes),
        (attributes(meshopt.encode_filter_color(colors, 4, 8), 1),
         {"mode": "ATTRIBUTES", "byteStride": 4, "count": 64, "filter": "COLOR"}, 64 * 4),
    ]  # fmt: skip
    doc = gltf.container.Document(_stream_file(tmp_path, "KHR_meshopt_compression", khr_views))
    np.testing.assert_array_equal(view(0, "<f4").reshape(64, 3), floats)
    got_c = view(1, "u1").reshape(64, 4) / 255.0
    assert np.max(np.abs(got_c - colors)) < 3.0 / 255.0
    # EXT allows codec version 0 only; COLOR is KHR's
    bad = [khr_views[0]]
    doc = gltf.container.Document(_stream_file(tmp_path, "EXT_meshopt_compression", bad))
    with pytest.raises(ValueError, match=r"bufferViews\[0\].*version 0"):
        view(0, "<f4")
    doc = gltf.container.Document(_stream_file(tmp_path, "EXT_meshopt_compression",
                                               [khr_views[1]]))  # fmt: skip
    with pytest.raises(ValueError, match=r"bufferViews\[0\].*filter must be one of"):
        view(0, "u1")


@needs_meshopt
@needs_data
@needs_gltfpack
def test_every_compressed_buffer_view_of_gltfpack_decodes(gltfpack_outputs):
    """Meshes too: ``-c``'s views equal the uncompressed packing's bytes (triangles up to the
    rotation of their corners, which the index codec may change); ``-cc``'s all decode."""
    modes, compared = set(), 0
    for paths in gltfpack_outputs.values():
        plain = gltf.container.Document(paths["plain"])
        for kind in ("c", "cc"):
            doc = gltf.container.Document(paths[kind])
            for i, view in enumerate(doc.json["bufferViews"]):
                ext = view.get("extensions", {}).get("EXT_meshopt_compression")
                if ext is None:
                    continue
                got = bytes(doc._view(i, "test")[0])
                modes.add((ext["mode"], ext.get("filter", "NONE")))
                if kind == "cc" or len(plain.json["bufferViews"]) != len(doc.json["bufferViews"]):
                    assert len(got) == view["byteLength"]
                    continue
                want = bytes(plain._view(i, "test")[0])
                if ext["mode"] == "TRIANGLES":
                    dtype = "<u2" if ext["byteStride"] == 2 else "<u4"
                    a = np.sort(np.frombuffer(got, dtype).reshape(-1, 3), axis=1)
                    b = np.sort(np.frombuffer(want, dtype).reshape(-1, 3), axis=1)
                    assert sorted(map(tuple, a)) == sorted(map(tuple, b))
                else:
                    assert got == want, (paths[kind].name, i)
                compared += 1
    assert compared >= 100
    assert {("ATTRIBUTES", "NONE"), ("TRIANGLES", "NONE"), ("ATTRIBUTES", "QUATERNION"),
            ("ATTRIBUTES", "OCTAHEDRAL"), ("ATTRIBUTES", "EXPONENTIAL")} <= modes  # fmt: skip



@needs_meshopt
@needs_data
@needs_gltfpack
def test_every_command_that_reads_gltf_reads_a_meshopt_file(tmp_path, capsys):
    packed = tmp_path / "cesium.glb"
    run_tool(GLTFPACK, "-i", GLTF_DIR / "CesiumMan" / "CesiumMan.glb", "-o", packed, "-c")
    assert cli.main(["info", str(packed)]) == 0
    assert "25 channels" in capsys.readouterr().out
    for command, extra in (("convert", []), ("resample", ["--fps", "10"]),
                           ("reduce", ["--tolerance", "0.1"]),
                           ("compress", ["--precision", "1e-4", "--shell", "0.03"])):  # fmt: skip
        out = tmp_path / f"{command}.gltf"
        assert cli.main([command, str(packed), "-o", str(out), *extra]) == 0, command
        assert len(gltf.load_animations(out)[0].channels) > 0
    assert cli.main(["convert", str(packed), "-o", str(tmp_path / "walk.bvh")]) == 0


def test_an_unsupported_required_extension_is_refused_by_name(tmp_path):
    path = tmp_path / "x.gltf"
    doc = {"asset": {"version": "2.0"}, "nodes": [{}], "extensionsUsed": ["KHR_future_thing"],
           "extensionsRequired": ["KHR_future_thing"]}  # fmt: skip
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="requires the glTF extension KHR_future_thing"):
        gltf.load_animations(path)
    assert cli.main(["info", str(path)]) != 0
    doc["extensionsRequired"] = ["KHR_mesh_quantization"]  # a mesh-only one: read
    path.write_text(json.dumps(doc))
    assert gltf.load_animations(path) == []


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda e, v: e.update(byteLength=e["byteLength"] - 3), "cannot decode"),  # truncated
        (lambda e, v: e.update(count=e["count"] + 1), "count"),
        (lambda e, v: e.update(byteStride=e["byteStride"] + 4), "byteStride"),
        (lambda e, v: e.update(filter="ZIGZAG"), "filter must be one of"),
        (lambda e, v: e.update(mode="STRIPS"), "mode must be one of"),
        (lambda e, v: e.update(byteOffset=10**9), "runs past the end"),
        (lambda e, v: e.update(count="many"), "count must be an integer"),
    ],
)
@needs_meshopt
def test_a_corrupt_stream_is_a_one_line_error_naming_the_buffer_view(tmp_path, change, words):
    path = _meshopt_file(tmp_path)
    doc = json.loads(path.read_text())
    v = doc["accessors"][doc["animations"][0]["samplers"][0]["output"]]["bufferView"]
    ext = doc["bufferViews"][v]["extensions"]["EXT_meshopt_compression"]
    change(ext, doc["bufferViews"][v])
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError) as info:
        gltf.load_animations(path)
    message = str(info.value)
    assert "\n" not in message and f"bufferViews[{v}]" in message and words in message, message


@needs_meshopt
def test_a_stream_of_garbage_bytes_is_an_error_not_a_crash(tmp_path):
    path = _meshopt_file(tmp_path)
    doc = json.loads(path.read_text())
    buffer = doc["buffers"][-2]  # the data URI that holds the streams
    head, _, payload = buffer["uri"].partition(",")
    data = bytearray(base64.b64decode(payload))
    data[1:] = bytes((b * 7 + 13) % 256 for b in data[1:])
    buffer["uri"] = head + "," + base64.b64encode(bytes(data)).decode()
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"bufferViews\[\d+\]"):
        gltf.load_animations(path)


@needs_meshopt
def test_reading_a_compressed_file_without_the_codec_names_the_extra(tmp_path, monkeypatch):
    import sys

    path = _meshopt_file(tmp_path)
    monkeypatch.setitem(sys.modules, "meshopt", None)
    with pytest.raises(ImportError, match=r"pip install 'quatbatch\[meshopt\]'"):
        gltf.load_animations(path)


# --------------------------------------------------------------------------- writing


def _animations() -> list:
    """Every kind of channel: float and quantized rotations, cubic, STEP, weights."""
    t = np.linspace(0.0, 2.0, 41)
    q = qb.from_axis_angle(np.c_[np.sin(t), np.cos(t), t + 0.5], t)
    cubic_t = np.array([0.0, 0.5, 1.5])
    tangents = np.full((3, 3), 0.25)
    return [
        gltf.Animation("walk", [
            gltf.Channel(1, "b", "rotation", "LINEAR", t, q),
            gltf.Channel(1, "b", "translation", "STEP", t, np.c_[t, -t, 2 * t]),
            gltf.Channel(2, "c", "scale", "CUBICSPLINE", cubic_t, 1.0 + np.c_[cubic_t, cubic_t,
                         cubic_t], tangents, -tangents),
            gltf.Channel(0, "a", "rotation", "LINEAR", t, q[::-1]),
        ]),
        gltf.Animation(None, [gltf.Channel(2, "c", "translation", "LINEAR", t, np.c_[t, t, t])]),
    ]  # fmt: skip


def _nodes():
    return [gltf.Node("a"), gltf.Node("b", 0, translation=[0, 1, 0]),
            gltf.Node("c", 1, translation=[0, 1, 0])]  # fmt: skip


@needs_meshopt
@pytest.mark.parametrize("compression", ["meshopt", "meshopt-khr"])
@pytest.mark.parametrize("quantize", [None, "int16", "int8"])
@pytest.mark.parametrize("pair", [(".glb", ".glb"), (".gltf", ".gltf"), (".gltf", ".glb"),
                                  (".glb", ".gltf")])  # fmt: skip
def test_a_compressed_file_reads_back_as_the_uncompressed_one(tmp_path, compression, quantize,
                                                              pair):  # fmt: skip
    src = gltf.save_scene(tmp_path / f"src{pair[0]}", _nodes(), [])
    plain, packed = tmp_path / f"plain{pair[1]}", tmp_path / f"packed{pair[1]}"
    gltf.save_animations(src, plain, _animations(), quantize=quantize)
    gltf.save_animations(src, packed, _animations(), quantize=quantize, compression=compression)
    want, got = channels(plain), channels(packed)
    assert got.keys() == want.keys()
    for key, ch in want.items():
        for field in ("times", "values", "in_tangents", "out_tangents"):
            a, b = getattr(ch, field), getattr(got[key], field)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)  # lossless: bit for bit
    doc = glb_json(packed)
    name = {"meshopt": "EXT_meshopt_compression", "meshopt-khr": "KHR_meshopt_compression"}[
        compression
    ]
    assert name in doc["extensionsUsed"] and name in doc["extensionsRequired"]
    fallback = doc["buffers"][-1]
    assert "uri" not in fallback and fallback["extensions"] == {name: {"fallback": True}}
    used = [doc["accessors"][i] for a in doc["animations"] for s in a["samplers"]
            for i in (s["input"], s["output"])]  # fmt: skip
    views = [acc["bufferView"] for acc in used]
    assert len(set(views)) == len(used)  # one tight bufferView per accessor
    for acc in used:
        view = doc["bufferViews"][acc["bufferView"]]
        ext = view["extensions"][name]
        assert view["buffer"] == len(doc["buffers"]) - 1 and "byteOffset" not in acc
        assert ext["count"] == acc["count"] and ext["mode"] == "ATTRIBUTES"
        assert view["byteLength"] == ext["count"] * ext["byteStride"]
    # the codec version each extension allows: EXT only 0 (stream header 0xA0), KHR 1 (0xA1)
    reader = gltf.container.Document(packed)
    first = doc["bufferViews"][views[0]]["extensions"][name]
    head = reader.buffer(first["buffer"], "test")[first.get("byteOffset", 0)]
    assert head == (0xA0 if compression == "meshopt" else 0xA1)


@needs_meshopt
def test_a_meshopt_file_converts_between_containers(tmp_path):
    """A compressed .glb to .gltf and back: the streams move with the buffers."""
    src = gltf.save_scene(tmp_path / "src.glb", _nodes(), [])
    a = tmp_path / "a.glb"
    gltf.save_animations(src, a, _animations(), compression="meshopt")
    want = channels(a)
    b, c = tmp_path / "b.gltf", tmp_path / "c.glb"
    assert cli.main(["convert", str(a), str(b)]) == 0
    assert cli.main(["convert", str(b), str(c)]) == 0
    for path in (b, c):
        got = channels(path)
        for key, ch in want.items():
            np.testing.assert_array_equal(got[key].values, ch.values)


@needs_meshopt
@needs_data
@needs_gltfpack
def test_a_gltfpack_file_converts_to_gltf_and_back(tmp_path):
    """Mesh streams and fallback buffers of a gltfpack file survive either container."""
    packed = tmp_path / "cesium.glb"
    run_tool(GLTFPACK, "-i", GLTF_DIR / "CesiumMan" / "CesiumMan.glb", "-o", packed, "-cc")
    want = channels(packed)
    b, c = tmp_path / "b.gltf", tmp_path / "c.glb"
    assert cli.main(["convert", str(packed), str(b), "--meshopt"]) == 0
    assert cli.main(["convert", str(b), str(c), "--meshopt", "khr"]) == 0
    for path in (b, c):
        got = channels(path)
        assert got.keys() == want.keys()
        for key, ch in want.items():
            np.testing.assert_array_equal(got[key].values, ch.values)
    doc = glb_json(c)  # the mesh views of gltfpack keep their streams, now in buffer 0
    meshes = [v for v in doc["bufferViews"] if "EXT_meshopt_compression" in v.get("extensions", {})]
    assert meshes and all(v["extensions"]["EXT_meshopt_compression"]["buffer"] == 0
                          for v in meshes)  # fmt: skip
    # every compressed view of the source (meshes too) decodes to the same bytes in the copies,
    # whose streams moved (the image left the .bin of b.gltf; c.glb merged the buffers again)
    source = decoded_views(packed)
    for path in (b, c):
        copy = decoded_views(path)
        assert all(copy.count(x) >= source.count(x) for x in source), path.name
    if NODE is not None and (NODE_MODULES / "gltf-validator").is_dir():
        reports = validate([packed, b, c])
        for path in (b, c):  # no error or warning that gltfpack's file did not have
            assert problems(reports[path]) - problems(reports[packed]) == {}, path.name


def decoded_views(path: Path) -> list[bytes]:
    """The decoded bytes of every meshopt-compressed bufferView of a file."""
    doc = gltf.container.Document(path)
    return [bytes(doc._view(i, "test")[0]) for i, v in enumerate(doc.json["bufferViews"])
            if meshopt_extension(v) is not None]  # fmt: skip


@needs_meshopt
@needs_three
@pytest.mark.parametrize("compression", ["meshopt", "meshopt-khr"])
def test_three_js_reads_what_quatbatch_writes(tmp_path, compression):
    """GLTFLoader + MeshoptDecoder decode the same times and values as quatbatch's reader."""
    src = gltf.save_scene(tmp_path / "src.glb", _nodes(), [])
    path = tmp_path / "out.glb"
    gltf.save_animations(src, path, _animations(), quantize="int16", compression=compression)
    done = subprocess.run(
        [NODE, str(ROOT / "tests" / "node" / "three_tracks.mjs"), str(THREE), str(path)],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    [report] = [json.loads(line) for line in done.stdout.splitlines()]
    ours = gltf.load_animations(path)
    prop = {"rotation": "quaternion", "translation": "position", "scale": "scale"}
    assert len(report["animations"]) == len(ours)
    for anim, clip in zip(ours, report["animations"], strict=True):
        tracks = {t["name"]: t for t in clip["tracks"]}
        assert len(tracks) == len(anim.channels)
        for ch in anim.channels:
            track = tracks[f"{ch.node_name}.{prop[ch.path]}"]
            np.testing.assert_array_equal(np.float32(track["times"]), ch.times)
            keys = [ch.values] if ch.in_tangents is None else [ch.in_tangents, ch.values,
                                                               ch.out_tangents]  # fmt: skip
            if ch.path == "rotation":
                keys = [qb.to_xyzw(k) for k in keys]
            want = np.stack(keys, axis=1).reshape(-1)
            np.testing.assert_array_equal(np.float32(track["values"]), want)


@needs_meshopt
@needs_data
@pytest.mark.parametrize("kind", ["ext", "khr"])
def test_compress_with_meshopt_holds_the_bound_on_the_written_file(tmp_path, kind):
    """Per-channel bit rates: the bound holds on the written, decoded file, in fewer bytes
    than the same keys in core glTF, and the reported bytes are the streams' own."""
    src = GLTF_DIR / "CesiumMan" / "CesiumMan.glb"
    from quatbatch.compress import compress

    plain = compress(src, tmp_path / "plain.glb", precision=1e-4, shell=0.03)
    packed = compress(src, tmp_path / "packed.glb", precision=1e-4, shell=0.03,
                      compression={"ext": "meshopt", "khr": "meshopt-khr"}[kind])  # fmt: skip
    assert packed["max_error"] <= 1e-4 and plain["max_error"] <= 1e-4
    assert packed["bytes_after"] < 0.7 * plain["bytes_after"]  # the streams, counted as stored
    doc = glb_json(tmp_path / "packed.glb")
    views = doc["bufferViews"]
    streams = {a["bufferView"] for a in doc["accessors"][len(glb_json(src)["accessors"]):]}
    assert packed["bytes_after"] == sum(
        next(iter(views[v]["extensions"].values()))["byteLength"] for v in streams
    )


@needs_meshopt
def test_the_command_line_option(tmp_path):
    src = gltf.save_scene(tmp_path / "src.glb", _nodes(), _animations())
    for command, extra in (("convert", []), ("resample", ["--fps", "10"]),
                           ("reduce", ["--tolerance", "0.1"]),
                           ("compress", ["--precision", "1e-3", "--shell", "0.1"])):  # fmt: skip
        for choice, name in (([], "EXT"), (["khr"], "KHR")):
            out = tmp_path / f"{command}{name}.glb"
            assert cli.main([command, str(src), "-o", str(out), *extra, "--meshopt", *choice]) == 0
            assert glb_json(out)["extensionsRequired"] == [f"{name}_meshopt_compression"]
            assert gltf.load_animations(out)


def test_without_the_codec_the_error_names_the_extra(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "meshopt", None)
    src = gltf.save_scene(tmp_path / "src.glb", _nodes(), [])
    with pytest.raises(ImportError, match=r"quatbatch\[meshopt\]"):
        gltf.save_animations(src, tmp_path / "x.glb", _animations(), compression="meshopt")
    assert not (tmp_path / "x.glb").exists()
    with pytest.raises(ValueError, match="`compression` must be"):
        gltf.save_animations(src, tmp_path / "x.glb", _animations(), compression="zstd")



@needs_meshopt
@needs_validator
def test_the_khronos_validator_finds_no_error_or_warning(tmp_path):
    """What quatbatch writes with meshopt, in every container pair, validates clean.

    The validator checks the JSON, the fallback buffer and the bufferViews'
    layout, but it cannot check meshopt content: it knows the extensions'
    schema, not their codec, so it never decodes a stream (the reading and
    three.js tests above do).
    """
    written = []
    for pair in ((".glb", ".glb"), (".gltf", ".gltf"), (".gltf", ".glb"), (".glb", ".gltf")):
        src = gltf.save_scene(tmp_path / f"src{pair[0]}", _nodes(), [])
        for compression in ("meshopt", "meshopt-khr"):
            out = tmp_path / f"{pair[0][1:]}_{compression}{pair[1]}"
            gltf.save_animations(src, out, _animations(), quantize="int16",
                                 compression=compression)  # fmt: skip
            written.append(out)
    reports = validate(written)
    for path in written:
        assert problems(reports[path]) == {}, (path.name, reports[path]["messages"])


@needs_meshopt
def test_compress_measures_the_bound_on_the_decoded_streams(tmp_path, monkeypatch):
    """One rotation key corrupted inside the encoder (after the plan, before the codec): the
    verification decodes the written streams, finds the error and leaves no file."""
    from quatbatch.compress import compress
    from quatbatch.io.gltf import layout

    t = np.linspace(0.0, 1.0, 30)
    q = qb.from_axis_angle([0.0, 0.0, 1.0], 0.5 * t**2)
    nodes = [gltf.Node("root"), gltf.Node("arm", 0, translation=[0.0, 1.0, 0.0]),
             gltf.Node("hand", 1, translation=[0.0, 1.0, 0.0])]  # fmt: skip
    arm = gltf.Channel(1, "arm", "rotation", "LINEAR", t, q)
    src = gltf.save_scene(tmp_path / "src.glb", nodes, [gltf.Animation("a", [arm])])
    encode = layout.encode_rows
    turned = np.round(qb.to_xyzw(qb.from_axis_angle([1.0, 0.0, 0.0], 0.5)) * 32767).astype("<i2")
    corrupted = []

    def corrupt(rows, version):
        if rows.shape[1] == 8:  # int16 rotation keys: the middle one turned away
            rows = rows.copy()
            rows[len(rows) // 2] = turned.view(np.uint8)
            corrupted.append(len(rows))
        return encode(rows, version)

    monkeypatch.setattr(layout, "encode_rows", corrupt)
    out = tmp_path / "out" / "small.glb"
    with pytest.raises(ValueError, match=r"the written file's shell error \S+ exceeds"):
        compress(src, out, precision=1e-3, shell=0.1, compression="meshopt")
    assert corrupted and not out.exists()


@needs_meshopt
def test_optional_compression_with_real_fallback_data_reads_without_codec(tmp_path, monkeypatch):
    """Not required, and the fallback buffer holds the plain bytes: read those (the spec's
    fallback), so such a file loads where meshopt is not installed."""
    import sys

    path = _meshopt_file(tmp_path)
    doc = json.loads(path.read_text())
    t = np.linspace(0.0, 1.0, 11, dtype=np.float32)
    v = np.c_[t, -t, 2 * t].astype(np.float32)
    plain = t.tobytes() + v.tobytes()
    doc["buffers"][1] = {"byteLength": len(plain), "uri": "data:application/octet-stream;base64,"
                         + base64.b64encode(plain).decode()}  # fmt: skip
    doc["extensionsRequired"] = []
    path.write_text(json.dumps(doc))
    monkeypatch.setitem(sys.modules, "meshopt", None)
    [anim] = gltf.load_animations(path)
    np.testing.assert_array_equal(anim.channels[0].values, v)
    np.testing.assert_array_equal(anim.channels[0].times, t)
