"""What files may hold: finite keys, rotations of non-zero norm, and linear work per joint.

Every file here is built byte by byte in this module (JSON, ``struct``/NumPy
bytes, BVH text), never by quatbatch's writers, and every expected value is a
closed form of how it was built (the offsets of a generated skeleton, the key
that was spoiled) or an exact documented message.

* glTF: NaN, infinity and zero-norm rotation keys (float, normalized int16/int8,
  sparse), CUBICSPLINE tangents, morph weights, node rest transforms (JSON's
  ``NaN``, ``Infinity``, ``1e400``) are refused on load, naming the file, the
  channel, its node and path, and the key; the writers refuse them (and values
  beyond float32's range) before anything is written.
* BVH: ``nan``, ``inf``, ``1e309`` ... in MOTION rows and OFFSETs, bad Frame
  Times, refused with the file and line; the writer refuses non-finite values.
* Scale: converting a BVH skeleton to a glTF scene, and a glTF hierarchy to a
  BVH, does work linear in the joints (counted in executed Python lines, not
  timed), and the bone meshes of 2,000- and 8,000-joint skeletons are those
  their offsets give.
"""

from __future__ import annotations

import base64
import json
import re
import struct
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from gltf_reference import raw_json_and_bin

import quatbatch
from quatbatch import cli
from quatbatch.io import bvh, gltf
from quatbatch.io.skeleton import motion_to_scene, scene_nodes, scene_to_motion

FLOAT, BYTE, SHORT, UBYTE = 5126, 5120, 5122, 5121
_SQ = 0.5**0.5


# --------------------------------------------------------------------------- glTF files by hand


def write_gltf(
    path: Path,
    output: np.ndarray,
    *,
    target: str = "rotation",
    interpolation: str = "LINEAR",
    ctype: int = FLOAT,
    sparse: tuple[list[int], np.ndarray] | None = None,
    node: dict | None = None,
) -> Path:
    """A one-channel glTF (a data URI buffer, or a GLB if `path` ends in .glb).

    `output` is the output accessor's elements as the file stores them (x, y, z, w
    for rotations; three elements per key for CUBICSPLINE), in the NumPy dtype of
    `ctype`; key times are 0, 1, 2, ... `sparse` = (indices, values) overrides
    elements through a sparse accessor.
    """
    per_key = 3 if interpolation == "CUBICSPLINE" else 1
    width = {"rotation": 4, "translation": 3, "scale": 3, "weights": 1}[target]
    out = np.asarray(output).reshape(-1, width)
    k = out.shape[0] // per_key
    if target == "weights":
        k = out.shape[0] // per_key  # one morph target
    blob = bytearray()
    views: list[dict] = []

    def view(arr: np.ndarray) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": arr.nbytes})
        blob.extend(arr.tobytes())
        return len(views) - 1

    times = np.arange(k, dtype="<f4")
    out_acc = {
        "bufferView": view(out),
        "componentType": ctype,
        "count": out.shape[0],
        "type": {4: "VEC4", 3: "VEC3", 1: "SCALAR"}[width],
    }
    if ctype != FLOAT:
        out_acc["normalized"] = True
    if sparse is not None:
        idx, vals = sparse
        out_acc["sparse"] = {
            "count": len(idx),
            "indices": {"bufferView": view(np.array(idx, "<u2")), "componentType": 5123},
            "values": {"bufferView": view(np.asarray(vals, out.dtype).reshape(-1, width))},
        }
    doc = {
        "asset": {"version": "2.0"},
        "nodes": [node if node is not None else {"name": "box"}],
        "accessors": [
            {
                "bufferView": view(times),
                "componentType": FLOAT,
                "count": k,
                "type": "SCALAR",
                "min": [0.0],
                "max": [float(k - 1)],
            },
            out_acc,
        ],
        "bufferViews": views,
        "animations": [
            {
                "channels": [{"sampler": 0, "target": {"node": 0, "path": target}}],
                "samplers": [{"input": 0, "output": 1, "interpolation": interpolation}],
            }
        ],
    }
    data = bytes(blob)
    if path.suffix == ".glb":
        doc["buffers"] = [{"byteLength": len(data)}]
        text = json.dumps(doc).encode()
        text += b" " * (-len(text) % 4)
        data += b"\0" * (-len(data) % 4)
        body = struct.pack("<II", len(text), 0x4E4F534A) + text
        body += struct.pack("<II", len(data), 0x004E4942) + data
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    else:
        uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
        doc["buffers"] = [{"byteLength": len(data), "uri": uri}]
        path.write_text(json.dumps(doc))
    return path


def rotations(*rows) -> np.ndarray:
    """Rotation keys as a file stores them (x, y, z, w), float32."""
    return np.array(rows, dtype="<f4")


def channel_error(path: Path, target: str = "rotation", accessor: int = 1) -> str:
    """The start of every key error of write_gltf's channel: the file, channel, node, path."""
    return re.escape(
        f"{path}: animations[0].channels[0] (node 0 'box', {target}; output accessors[{accessor}])"
    )


# --------------------------------------------------------------------------- glTF: load


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_load_refuses_a_non_finite_rotation_key_naming_file_channel_and_key(tmp_path, bad, suffix):
    keys = rotations([0, 0, 0, 1], [0, 0, _SQ, _SQ], [0, bad, 0, 1])
    path = write_gltf(tmp_path / f"spin{suffix}", keys)
    with pytest.raises(
        ValueError,
        match=channel_error(path)
        + re.escape(
            f" has a non-finite value at key 2 ({float(bad)!r}): key values must be finite."
        ),
    ):
        gltf.load_animations(path)


@pytest.mark.parametrize(
    ("target", "keys"),
    [
        ("translation", [[0, 0, 0], [1, np.nan, 0]]),
        ("scale", [[1, 1, 1], [np.inf, 1, 1]]),
        ("weights", [[0.0], [np.nan]]),  # morph weights, one target
    ],
)
def test_load_refuses_non_finite_translation_scale_and_weight_keys(tmp_path, target, keys):
    path = write_gltf(tmp_path / "a.gltf", np.array(keys, "<f4"), target=target)
    with pytest.raises(
        ValueError,
        match=channel_error(path, target) + " has a non-finite value "
        r"at key 1 \((nan|inf)\)",
    ):
        gltf.load_animations(path)


@pytest.mark.parametrize(("slot", "what"), [(0, "in-tangent"), (2, "out-tangent")])
def test_load_refuses_non_finite_cubicspline_tangents(tmp_path, slot, what):
    per_key = np.zeros((2, 3, 3), "<f4")  # (key, [a_k, v_k, b_k], xyz)
    per_key[1, slot, 2] = np.inf
    path = write_gltf(
        tmp_path / "c.gltf", per_key, target="translation", interpolation="CUBICSPLINE"
    )
    with pytest.raises(
        ValueError,
        match=channel_error(path, "translation")
        + re.escape(f" has a non-finite {what} at key 1 (inf)"),
    ):
        gltf.load_animations(path)


def test_load_refuses_a_zero_norm_rotation_key(tmp_path):
    path = write_gltf(tmp_path / "z.gltf", rotations([0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 1]))
    with pytest.raises(
        ValueError,
        match=channel_error(path)
        + re.escape(" has a zero-norm quaternion at key 1: a key must be a rotation."),
    ):
        gltf.load_animations(path)


@pytest.mark.parametrize(("ctype", "dtype"), [(SHORT, "<i2"), (BYTE, "i1")])
def test_load_refuses_normalized_integer_rotations_that_decode_to_zero(tmp_path, ctype, dtype):
    top = 32767 if ctype == SHORT else 127
    keys = np.array([[0, 0, 0, top], [0, 0, 0, 0]], dtype)
    path = write_gltf(tmp_path / "q.gltf", keys, ctype=ctype)
    with pytest.raises(
        ValueError, match=channel_error(path) + " has a zero-norm quaternion at key 1"
    ):
        gltf.load_animations(path)


def test_load_refuses_a_nan_that_a_sparse_accessor_puts_in(tmp_path):
    keys = rotations([0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 1])
    path = write_gltf(tmp_path / "s.gltf", keys, sparse=([3], [[0, 0, np.nan, 1]]))
    with pytest.raises(ValueError, match=channel_error(path) + r" has a non-finite value at key 3"):
        gltf.load_animations(path)


def test_load_keeps_non_unit_rotation_keys_as_stored(tmp_path):
    """Non-zero keys of any norm load unchanged (and sample to unit quaternions)."""
    keys = rotations([0, 0, 0, 2], [0, 0, 3, 3], [1e-20, 0, 0, 0])
    path = write_gltf(tmp_path / "n.gltf", keys)
    (ch,) = gltf.load_animations(path)[0].channels
    np.testing.assert_array_equal(ch.values, keys[:, [3, 0, 1, 2]])  # (w, x, y, z), as stored
    np.testing.assert_allclose(ch.sample([0.0, 1.0]), [[1, 0, 0, 0], [_SQ, 0, 0, _SQ]], atol=1e-7)


def _node_file(tmp_path: Path, node_json: str) -> Path:
    """A glTF whose one node is the JSON text `node_json` (NaN and Infinity are JSON to Python)."""
    path = tmp_path / "nodes.gltf"
    path.write_text('{"asset": {"version": "2.0"}, "nodes": [{"name": "Hips"}, ' + node_json + "]}")
    return path


@pytest.mark.parametrize(
    ("node", "key", "n"),
    [
        ('{"name": "Knee", "translation": [0, NaN, 0]}', "translation", 3),
        ('{"name": "Knee", "translation": [0, 1e400, 0]}', "translation", 3),
        ('{"name": "Knee", "translation": [0, 1' + "0" * 400 + ", 0]}", "translation", 3),  # int
        ('{"name": "Knee", "scale": [1, -Infinity, 1]}', "scale", 3),
        ('{"name": "Knee", "rotation": [0, 0, Infinity, 1]}', "rotation", 4),
        (
            '{"name": "Knee", "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, NaN, 0, 0, 1]}',
            "matrix",
            16,
        ),
    ],
)
def test_load_nodes_refuses_non_finite_rest_transforms_naming_the_node(tmp_path, node, key, n):
    path = _node_file(tmp_path, node)
    with pytest.raises(
        ValueError,
        match=re.escape(f"{path}: nodes[1].{key} (node 'Knee') must be {n} finite numbers, got ["),
    ):
        gltf.load_nodes(path)


def test_load_nodes_refuses_a_zero_norm_rest_rotation(tmp_path):
    path = _node_file(tmp_path, '{"name": "Knee", "rotation": [0, 0, 0, 0]}')
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"{path}: nodes[1].rotation (node 'Knee') has a zero-norm quaternion: "
            "a rest rotation must be a rotation."
        ),
    ):
        gltf.load_nodes(path)


@pytest.mark.parametrize("big", [1e308, -1.7e308])
def test_load_nodes_refuses_a_matrix_whose_scale_overflows(tmp_path, big):
    # every entry finite, but the column norms (the scale) are beyond float64: sqrt(3) * 1e308
    cols = [big, big, big, 0, big, -big, 0, 0, big, 0, -big, 0, 0, 0, 0, 1]
    path = _node_file(tmp_path, f'{{"name": "Knee", "matrix": {cols}}}')
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning escapes either
        with pytest.raises(
            ValueError,
            match=re.escape(f"{path}: nodes[1]: the matrix has a zero or non-finite scale."),
        ):
            gltf.load_nodes(path)


def test_load_nodes_keeps_a_non_unit_rest_rotation_as_stored(tmp_path):
    path = _node_file(tmp_path, '{"name": "Knee", "rotation": [0, 0, 0, 2]}')
    np.testing.assert_array_equal(gltf.load_nodes(path)[1].rotation, [2.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("children", "message"),
    [
        ("[true]", "nodes[0].children has True, not another node's index"),
        ("[0]", "nodes[0].children has 0, not another node's index"),
        ("[1, 1]", "nodes[1] is a child of nodes[0] and nodes[0]"),
    ],
)
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_a_copy_refuses_a_node_hierarchy_that_load_nodes_refuses(tmp_path, children, message,
                                                                suffix):  # fmt: skip
    src = _node_file(tmp_path, '{"name": "Knee"}')
    doc = json.loads(src.read_text())
    doc["nodes"][0]["children"] = json.loads(children)
    src.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=re.escape(f"{src}: {message}")):
        gltf.load_nodes(src)
    dst = tmp_path / f"copy{suffix}"
    with pytest.raises(ValueError, match=re.escape(f"{src}: {message}")):
        gltf.save_animations(src, dst, [])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nodes.gltf"]  # nothing written
    assert cli.main(["convert", str(src), str(dst)]) == 1
    assert not dst.exists()


def test_a_copy_keeps_a_cyclic_free_forest_of_nodes(tmp_path):
    src = _node_file(tmp_path, '{"name": "Knee"}')
    doc = json.loads(src.read_text())
    doc["nodes"][0]["children"] = [1]
    src.write_text(json.dumps(doc))
    gltf.save_animations(src, tmp_path / "copy.glb", [])
    assert [n.parent for n in gltf.load_nodes(tmp_path / "copy.glb")] == [-1, 0]


@pytest.mark.parametrize("command", ["info", "convert"])
def test_info_and_convert_refuse_a_zero_norm_key_in_one_line(capsys, tmp_path, command):
    path = write_gltf(tmp_path / "z.glb", rotations([0, 0, 0, 1], [0, 0, 0, 0]))
    out = tmp_path / "out.bvh"
    args = [command, str(path)] + ([str(out)] if command == "convert" else [])
    code = cli.main(args)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ": error: " in ln]
    assert code == 1 and len(lines) == 1 and "Traceback" not in err, err
    assert f"{path}: animations[0].channels[0] (node 0 'box', rotation" in lines[0]
    assert "zero-norm quaternion at key 1" in lines[0]
    assert not out.exists()


# --------------------------------------------------------------------------- glTF: write


def _src(tmp_path: Path) -> Path:
    src = tmp_path / "src.gltf"
    src.write_text(json.dumps({"asset": {"version": "2.0"}, "nodes": [{"name": "box"}]}))
    return src


@pytest.mark.parametrize(
    ("path", "field", "values", "shown"),
    [
        ("rotation", "values", [[1, 0, 0, 0], [np.nan, 0, 0, 1]], "(nan)"),
        ("translation", "values", [[0, 0, 0], [0, -np.inf, 0]], "(-inf)"),
        ("translation", "values", [[0, 0, 0], [0, 1e39, 0]], "(1e+39, beyond float32's range)"),
        ("scale", "values", [[1, 1, 1], [-1e39, 1, 1]], "(-1e+39, beyond float32's range)"),
        ("weights", "values", [[0.5], [np.nan]], "(nan)"),
    ],
)
def test_save_animations_refuses_keys_that_are_not_finite_in_float32(
    tmp_path, path, field, values, shown
):
    ch = gltf.Channel(0, "box", path, "LINEAR", np.array([0.0, 1.0]), np.array(values, float))
    dst = tmp_path / "out.glb"
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"`animations[0].channels[0]`: `{field}` has a non-finite value at key 1 {shown}: "
            "key values must be finite."
        ),
    ):
        gltf.save_animations(_src(tmp_path), dst, [gltf.Animation("a", [ch])])
    assert not dst.exists()


def test_save_animations_refuses_times_beyond_float32(tmp_path):
    ch = gltf.Channel(0, "box", "scale", "STEP", np.array([0.0, 1e39]), np.ones((2, 3)))
    with pytest.raises(
        ValueError,
        match=re.escape("`times` has a non-finite value at key 1 (1e+39, beyond float32's range)"),
    ):
        gltf.save_animations(_src(tmp_path), tmp_path / "o.gltf", [gltf.Animation("a", [ch])])


@pytest.mark.parametrize("name", ["in_tangents", "out_tangents"])
def test_save_animations_refuses_non_finite_cubicspline_tangents(tmp_path, name):
    tangents = {"in_tangents": np.zeros((2, 3)), "out_tangents": np.zeros((2, 3))}
    tangents[name][0, 1] = np.nan
    ch = gltf.Channel(
        0, "box", "translation", "CUBICSPLINE", np.array([0.0, 1.0]), np.zeros((2, 3)), **tangents
    )
    with pytest.raises(
        ValueError, match=re.escape(f"`{name}` has a non-finite value at key 0 (nan)")
    ):
        gltf.save_animations(_src(tmp_path), tmp_path / "o.glb", [gltf.Animation("a", [ch])])


@pytest.mark.parametrize(("quantize", "small"), [("int16", 1e-5), ("int8", 3e-3)])
@pytest.mark.parametrize("interpolation", ["LINEAR", "CUBICSPLINE"])
def test_save_animations_refuses_a_rotation_key_that_quantizes_to_zero(tmp_path, quantize, small,
                                                                       interpolation):  # fmt: skip
    # round(1e-5 * 32767) = 0 and round(3e-3 * 127) = 0: the stored key would be (0, 0, 0, 0)
    keys = np.array([[1.0, 0, 0, 0], [small, 0, 0, 0]])
    tangents = np.zeros_like(keys) if interpolation == "CUBICSPLINE" else None  # zero is fine
    ch = gltf.Channel(0, "box", "rotation", interpolation, np.array([0.0, 1.0]), keys,
                      in_tangents=tangents, out_tangents=tangents)  # fmt: skip
    dst = tmp_path / "o.glb"
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"`animations[0].channels[0]`: rotation key 1 rounds to the zero quaternion as "
            f"{quantize}: a key must be a rotation"
        ),
    ):
        gltf.save_animations(_src(tmp_path), dst, [gltf.Animation("a", [ch])], quantize=quantize)
    assert not dst.exists()
    # one step above the rounding threshold it is stored, and loads as the identity's sign
    keys = keys.copy()
    keys[1, 0] = 1.0 / (32767 if quantize == "int16" else 127)
    ch = gltf.Channel(0, "box", "rotation", interpolation, np.array([0.0, 1.0]), keys,
                      in_tangents=tangents, out_tangents=tangents)  # fmt: skip
    gltf.save_animations(_src(tmp_path), dst, [gltf.Animation("a", [ch])], quantize=quantize)
    [anim] = gltf.load_animations(dst)
    assert anim.channels[0].values[1, 0] > 0


@pytest.mark.parametrize(
    "key", [[0.0, 0.0, 0.0, 0.0], [1e-50, 0.0, 0.0, 0.0]], ids=["zero", "zero-in-float32"]
)
def test_save_animations_refuses_a_rotation_key_of_zero_norm_as_stored(tmp_path, key):
    ch = gltf.Channel(
        0, "box", "rotation", "LINEAR", np.array([0.0, 1.0]), np.array([[1.0, 0, 0, 0], key])
    )
    dst = tmp_path / "o.glb"
    with pytest.raises(
        ValueError,
        match=re.escape(
            "`animations[0].channels[0]`: `values` has a zero-norm quaternion at key 1: "
            "a key must be a rotation."
        ),
    ):
        gltf.save_animations(_src(tmp_path), dst, [gltf.Animation("a", [ch])])
    assert not dst.exists()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("translation", [0.0, np.nan, 0.0], r"`nodes\[1\].translation` must be 3 finite numbers"),
        (
            "translation",
            [0.0, 1e39, 0.0],
            r"`nodes\[1\].translation` must be 3 finite numbers "
            r"\(within float32's range\), got \[0.0, 1e\+39, 0.0\]",
        ),
        ("scale", [1.0, np.inf, 1.0], r"`nodes\[1\].scale` must be 3 finite numbers"),
        (
            "rotation",
            [0.0, 0.0, 0.0, 0.0],
            r"`nodes\[1\].rotation` has a zero-norm quaternion: "
            "a rest rotation must be a rotation.",
        ),
    ],
)
def test_save_scene_refuses_rest_transforms_a_file_cannot_hold(tmp_path, field, value, message):
    nodes = [gltf.Node("Hips"), gltf.Node("Knee", 0, **{field: value})]
    dst = tmp_path / "s.glb"
    with pytest.raises(ValueError, match=message):
        gltf.save_scene(dst, nodes)
    assert not dst.exists()


def test_save_scene_normalizes_a_tiny_rest_rotation_without_underflow(tmp_path):
    dst = gltf.save_scene(tmp_path / "t.gltf", [gltf.Node("a", rotation=[0, 0, 1e-200, 1e-200])])
    doc = json.loads(dst.read_text())
    np.testing.assert_allclose(doc["nodes"][0]["rotation"], [0.0, _SQ, _SQ, 0.0], rtol=1e-15)


# --------------------------------------------------------------------------- BVH: load

BVH = """HIERARCHY
ROOT Hips
{{
  OFFSET {root} 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {{
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {{
      OFFSET 0 {end} 0
    }}
  }}
}}
MOTION
Frames: {frames}
Frame Time: {ft}
1 2 3 4 5 6 7 8 9

1 2 3 4 5 6 7 8 {last}
"""


def bvh_text(root="1", end="2", frames="2", ft="0.1", last="9") -> str:
    return BVH.format(root=root, end=end, frames=frames, ft=ft, last=last)


@pytest.mark.parametrize(
    "token", ["nan", "NaN", "+nan", "inf", "-inf", "+inf", "Infinity", "1e309", "-1e309"]
)
def test_bvh_refuses_non_finite_motion_values_naming_line_frame_and_channel(token):
    # line 21 holds the second row (a blank line 20 between the rows): frame index 1
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"x.bvh, line 21: frame index 1, channel Spine.Xrotation: {token!r} is not a finite "
            "number (MOTION values must be finite)."
        ),
    ):
        bvh.loads(bvh_text(last=token), source="x.bvh")


@pytest.mark.parametrize("token", ["0x1p3", "1_0", "nan(1)", "١"])
def test_bvh_refuses_hex_underscores_and_other_numerals_in_motion_rows(token):
    with pytest.raises(ValueError, match=re.escape(f"x.bvh, line 21: not a number {token!r}")):
        bvh.loads(bvh_text(last=token), source="x.bvh")


def test_bvh_reads_an_underflowing_motion_value_as_zero():
    m = bvh.loads(bvh_text(last="1e-400"))
    assert m.euler[1, 1, 2] == 0.0  # Spine's third rotation channel (Xrotation)


@pytest.mark.parametrize(
    ("where", "line", "label"),
    [("root", 4, "joint 'Hips'"), ("end", 12, "the End Site of joint 'Spine'")],
)
@pytest.mark.parametrize("token", ["nan", "inf", "-inf", "0x1p3", "1e309", "-1e309"])
def test_bvh_refuses_non_finite_offsets_naming_line_and_joint(where, line, label, token):
    beyond = token.endswith("1e309")
    want = (
        f"expected a finite number in OFFSET, got {token!r}, beyond float64 ({label})."
        if beyond
        else f"expected a number in OFFSET, got {token!r} ({label})."
    )
    with pytest.raises(ValueError, match=re.escape(f"x.bvh, line {line}: {want}")):
        bvh.loads(bvh_text(**{where: token}), source="x.bvh")


@pytest.mark.parametrize("ft", ["0", "-0.1", "nan", "inf", "1e309", "1e-320", "0x1p3", ""])
def test_bvh_refuses_frame_times_that_are_not_positive_finite_rates(ft):
    with pytest.raises(
        ValueError,
        match=r"x\.bvh, line 18: (expected a positive number of "
        r"seconds \(finite, with a finite frame rate 1/T\) after 'Frame Time:', "
        rf"got {re.escape(repr(ft))}\.|expected 'Frame Time: T')",
    ):
        bvh.loads(bvh_text(ft=ft), source="x.bvh")


@pytest.mark.parametrize("frames", ["0", "1", "3"])
def test_bvh_frame_count_that_disagrees_with_the_rows_warns_with_file_and_line(frames):
    with pytest.warns(
        UserWarning,
        match=re.escape(
            f"x.bvh: the header says {frames} frames (line 17) but the MOTION block has 2 rows; "
            "using the 2 rows."
        ),
    ):
        m = bvh.loads(bvh_text(frames=frames), source="x.bvh")
    assert m.n_frames == 2


def test_motion_refuses_a_frame_time_whose_rate_overflows():
    with pytest.raises(ValueError, match=r"`frame_time` to be positive and finite, with a finite"):
        bvh.Motion(["a"], [-1], [[0, 0, 0]], [[]], 1e-320, np.zeros((1, 1, 3)), np.zeros((1, 1, 3)))


# --------------------------------------------------------------------------- BVH: write


def _motion(**changes) -> bvh.Motion:
    import dataclasses

    base = bvh.loads(bvh_text())
    fields = {}
    for name, (index, value) in changes.items():
        arr = np.array(getattr(base, name))
        arr[index] = value
        fields[name] = arr
    return dataclasses.replace(base, **fields)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"euler": ((1, 1, 2), np.nan)},
            "`motion.euler` at frame 1, channel Spine.Xrotation, is nan",
        ),
        (
            {"euler": ((0, 0, 0), np.inf)},
            "`motion.euler` at frame 0, channel Hips.Zrotation, is inf",
        ),
        (
            {"positions": ((1, 0, 1), -np.inf)},
            "`motion.positions` at frame 1, channel Hips.Yposition, is -inf",
        ),
        ({"offsets": ((1, 0), np.nan)}, "`motion.offsets[1]` (joint 'Spine') is [nan, 5.0, 0.0]"),
        (
            {"end_site_offsets": ((0, 2), np.inf)},
            "`motion.end_site_offsets[0]` (the End Site of joint 'Spine') is [0.0, 2.0, inf]",
        ),
    ],
)
def test_bvh_writer_refuses_non_finite_values_before_writing(tmp_path, change, message):
    m = _motion(**change)
    dst = tmp_path / "out.bvh"
    dst.write_text("old")
    for write in (lambda: bvh.dumps(m), lambda: bvh.save(dst, m)):
        with pytest.raises(ValueError, match=re.escape(message + ": BVH values must be finite.")):
            write()
    assert dst.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.bvh"]


def test_bvh_writer_refuses_non_finite_values_after_a_change_of_order(tmp_path):
    m = _motion(euler=((1, 0, 1), np.nan))  # Hips' Xrotation (ZXY); in ZYX all of its angles
    with pytest.raises(
        ValueError,
        match=re.escape(
            "`motion.euler` at frame 1, channel Hips.Zrotation, is nan: BVH values must be finite."
        ),
    ):
        bvh.save(tmp_path / "out.bvh", m, order="ZYX")
    assert list(tmp_path.iterdir()) == []


def test_bvh_writer_ignores_non_finite_positions_it_does_not_write():
    """Spine has no position channels: its positions are not written, its offset is."""
    m = _motion(positions=((1, 1, 0), np.nan))
    assert bvh.loads(bvh.dumps(m)).euler.tolist() == m.euler.tolist()


def test_bvh_to_gltf_refuses_offsets_and_positions_beyond_float32(tmp_path):
    big_offset = _motion(offsets=((1, 1), 1e39))
    nodes, anim, _ = motion_to_scene(big_offset, "a")
    with pytest.raises(
        ValueError,
        match=r"`nodes\[1\].translation` must be 3 finite numbers "
        r"\(within float32's range\)",
    ):
        gltf.save_scene(tmp_path / "a.glb", nodes, [anim])
    big_root = _motion(positions=((1, 0, 0), 1e39))
    nodes, anim, _ = motion_to_scene(big_root, "a")
    with pytest.raises(
        ValueError,
        match=re.escape(
            "`animations[0].channels[2]`: `values` has a non-finite value at key 1 "
            "(1e+39, beyond float32's range)"
        ),
    ):
        gltf.save_scene(tmp_path / "b.glb", nodes, [anim])
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- scale


def chain_bvh(n: int) -> str:
    """A chain of `n` joints: joint j at OFFSET (0, 1 + j % 3, 0); an end site (0, 1, 0)."""
    out = ["HIERARCHY"]
    for j in range(n):
        out += [
            f"{'ROOT' if j == 0 else 'JOINT'} J{j}",
            "{",
            f"OFFSET 0 {1 + j % 3} 0",
            "CHANNELS 3 Zrotation Xrotation Yrotation",
        ]
    out += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * n
    return "\n".join(out + ["MOTION", "Frames: 2", "Frame Time: 0.04"] + ["0 " * 3 * n] * 2) + "\n"


def wide_bvh(n: int) -> str:
    """A root with `n` - 1 children, child j at OFFSET (j % 5, 1, 0), each with an end site."""
    out = ["HIERARCHY", "ROOT J0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for j in range(1, n):
        out += [
            f"JOINT J{j}",
            "{",
            f"OFFSET {j % 5} 1 0",
            "CHANNELS 3 Zrotation Xrotation Yrotation",
            "End Site",
            "{",
            "OFFSET 0 1 0",
            "}",
            "}",
        ]
    out += ["}"]
    return "\n".join(out + ["MOTION", "Frames: 2", "Frame Time: 0.04"] + ["0 " * 3 * n] * 2) + "\n"


def expected_bones(shape: str, n: int) -> dict[int, np.ndarray]:
    """Node index -> the tips of its bones (its children's offsets), from the generators above."""
    if shape == "chain":
        bones = {j: np.array([[0.0, 1 + (j + 1) % 3, 0.0]]) for j in range(n - 1)}
        bones[n - 1] = np.array([[0.0, 1.0, 0.0]])  # towards the end site
        return bones
    bones = {0: np.array([[j % 5, 1.0, 0.0] for j in range(1, n)])}
    bones.update({j: np.array([[0.0, 1.0, 0.0]]) for j in range(1, n)})
    return bones


def python_lines(run) -> int:
    """Python lines of quatbatch executed by `run()`: a deterministic measure of its work."""
    root = str(Path(quatbatch.__file__).parent)
    count = 0

    def local(frame, event, arg):
        nonlocal count
        count += event == "line"
        return local

    def calls(frame, event, arg):
        return local if frame.f_code.co_filename.startswith(root) else None

    previous = sys.gettrace()
    sys.settrace(calls)
    try:
        run()
    finally:
        sys.settrace(previous)
    return count


def _bvh_to_scene(text: str, path: Path) -> None:
    motion = bvh.loads(text)
    nodes, _, _ = motion_to_scene(motion, "a")
    gltf.save_scene(path, nodes)  # bone meshes and nodes (the channels are checked elsewhere)


@pytest.mark.parametrize("make", [chain_bvh, wide_bvh], ids=["chain", "wide"])
def test_bvh_to_gltf_scene_work_grows_linearly_with_the_joints(tmp_path, make):
    _bvh_to_scene(make(50), tmp_path / "warm.glb")  # first calls (imports, kernels) done
    small = python_lines(lambda: _bvh_to_scene(make(250), tmp_path / "small.glb"))
    large = python_lines(lambda: _bvh_to_scene(make(1000), tmp_path / "large.glb"))
    # 4x the joints: 4x the lines when linear (the per-node pair loop this replaces made it ~13x)
    assert large < 4.2 * small, (small, large)


def _gltf_chain(path: Path, n: int) -> Path:
    """A glTF chain of `n` nodes, all named "bone", each with a rotation channel (shared keys)."""
    keys = np.array([[0, 0, 0, 1], [0, 0, _SQ, _SQ]], "<f4")
    times = np.array([0.0, 1.0], "<f4")
    data = times.tobytes() + keys.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {
                "name": "bone",
                "translation": [0, 1, 0],
                **({"children": [j + 1]} if j + 1 < n else {}),
            }
            for j in range(n)
        ],
        "buffers": [
            {
                "byteLength": len(data),
                "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode(),
            }
        ],
        "bufferViews": [
            {"buffer": 0, "byteLength": 8},
            {"buffer": 0, "byteOffset": 8, "byteLength": 32},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": FLOAT,
                "count": 2,
                "type": "SCALAR",
                "min": [0.0],
                "max": [1.0],
            },
            {"bufferView": 1, "componentType": FLOAT, "count": 2, "type": "VEC4"},
        ],
        "animations": [
            {
                "channels": [
                    {"sampler": j, "target": {"node": j, "path": "rotation"}} for j in range(n)
                ],
                "samplers": [{"input": 0, "output": 1} for _ in range(n)],
            }
        ],
    }
    path.write_text(json.dumps(doc))
    return path


def test_gltf_to_bvh_work_grows_linearly_with_the_joints(tmp_path):
    paths = {n: _gltf_chain(tmp_path / f"c{n}.gltf", n) for n in (30, 200, 800)}
    scene_to_motion(paths[30])
    small = python_lines(lambda: scene_to_motion(paths[200]))
    large = python_lines(lambda: scene_to_motion(paths[800]))
    assert large < 4.2 * small, (small, large)
    motion, info = scene_to_motion(paths[800])
    assert motion.names == ["bone"] + [f"bone_{k}" for k in range(2, 801)]  # unique, in order
    assert motion.parents.tolist() == list(range(-1, 799)) and info.roots == ["bone"]


def _bones_in(path: Path) -> tuple[dict, dict[int, np.ndarray]]:
    """The JSON and each node's bone-mesh POSITION vertices, read with json and NumPy."""
    doc, binary = raw_json_and_bin(path)
    out = {}
    for j, node in enumerate(doc["nodes"]):
        if "mesh" in node:
            (prim,) = doc["meshes"][node["mesh"]]["primitives"]
            acc = doc["accessors"][prim["attributes"]["POSITION"]]
            view = doc["bufferViews"][acc["bufferView"]]
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            out[j] = np.frombuffer(binary, "<f4", acc["count"] * 3, start).reshape(-1, 6, 3)
    return doc, out


@pytest.mark.parametrize("shape", ["chain", "wide"])
@pytest.mark.parametrize("n", [2000, 8000])
def test_bone_meshes_of_large_skeletons_follow_their_offsets(tmp_path, shape, n):
    motion = bvh.loads(chain_bvh(n) if shape == "chain" else wide_bvh(n))
    path = gltf.save_scene(tmp_path / "big.glb", scene_nodes(motion))
    doc, bones = _bones_in(path)
    want = expected_bones(shape, n)
    assert sorted(bones) == sorted(want)  # a mesh on every node with a child, and only there
    assert all(bones[j].shape == (len(tips), 6, 3) for j, tips in want.items())
    got = np.concatenate([bones[j] for j in sorted(want)])  # (bones, 6, xyz): base, tip, ring
    tips = np.concatenate([want[j] for j in sorted(want)])
    np.testing.assert_array_equal(got[:, 0], 0.0)
    np.testing.assert_array_equal(got[:, 1], np.float32(tips))
    # the ring: four points 0.1 |b| from 0.15 b, in the plane normal to b
    length = np.linalg.norm(tips, axis=1)[:, None]
    spoke = got[:, 2:].astype(np.float64) - 0.15 * tips[:, None]
    np.testing.assert_allclose(
        np.linalg.norm(spoke, axis=2), np.repeat(0.1 * length, 4, axis=1), rtol=1e-6
    )
    np.testing.assert_allclose(np.einsum("bkx,bx->bk", spoke, tips), 0.0, atol=1e-5)
    ends = doc["nodes"][n:]
    assert all(node["extras"] == {"bvh": "End Site"} and "mesh" not in node for node in ends)


def test_bone_meshes_skip_zero_offsets_and_cameras(tmp_path):
    nodes = [
        gltf.Node("root"),
        gltf.Node("same place", 0, translation=[0.0, 0.0, 0.0]),  # no bone: zero length
        gltf.Node(
            "cam",
            0,
            translation=[0.0, 0.0, 2.0],
            camera={"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.05}},
        ),
        gltf.Node("arm", 0, translation=[1.0, 0.0, 0.0]),
        gltf.Node("hand", 2, translation=[0.0, 1.0, 0.0]),  # under the camera: no bone
    ]
    path = gltf.save_scene(tmp_path / "s.glb", nodes)
    _, bones = _bones_in(path)
    assert list(bones) == [0]
    np.testing.assert_array_equal(bones[0][:, 1], [[1.0, 0.0, 0.0]])
