"""glTF 2.0 animations: real files, an independent decoder, samplers, round trips, bad files."""

from __future__ import annotations

import base64
import hashlib
import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import EPS32, SHARED_DATA
from gltf_reference import (
    QUANT_HALF_STEP,
    assert_file_holds,
    pygltflib_animations,
    raw_json_and_bin,
    ref_accessor,
    ref_animations,
    to_wxyz,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("pygltflib", reason="pygltflib (the [gltf] extra) is not installed")

from quatbatch.io.gltf import Animation, Channel, load_animations, save_animations

GLTF_DIR = SHARED_DATA / "gltf"
REFERENCE = SHARED_DATA / "reference" / "nanogl_gltf_expected_values.json"
needs_data = pytest.mark.skipif(
    not GLTF_DIR.is_dir(), reason=f"the team's real glTF files ({GLTF_DIR}) are absent"
)

REAL_FILES = [
    "InterpolationTest/InterpolationTest.gltf",
    "AnimatedCube/AnimatedCube.gltf",
    "AnimatedTriangle/AnimatedTriangle.gltf",
    "SimpleMorph/SimpleMorph.gltf",
    "BoxAnimated/BoxAnimated.gltf",
    "BoxAnimated/BoxAnimated.glb",
    "RiggedFigure/RiggedFigure.glb",
    "RiggedSimple/RiggedSimple.gltf",
    "RiggedSimple/RiggedSimple_2018.glb",
    "CesiumMan/CesiumMan.glb",
    "CesiumMilkTruck/CesiumMilkTruck.glb",
    "SimpleSkin/SimpleSkin.gltf",
    "AnimatedMorphCube/AnimatedMorphCube.gltf",
    "blender-roundtrip/01_cs_rotate/01_cs_rotate.gltf",
    "blender-roundtrip/01_cs_scale/01_cs_scale.gltf",
    "blender-roundtrip/01_cs_translate/01_cs_translate.gltf",
    "blender-roundtrip/03_all_animations/03_all_animations.gltf",
    "blender-roundtrip/03_animated_cube/03_animated_cube.gltf",
    "blender-roundtrip/03_skinned_cylinder/03_skinned_cylinder.gltf",
    "blender-roundtrip/06_parent-inverse-anim/06_parent-inverse-anim.gltf",
    "blender-roundtrip/07_nla-anim/07_nla-anim.gltf",
]
ROUND_TRIP_FILES = [
    "InterpolationTest/InterpolationTest.gltf",  # every interpolation, an image
    "AnimatedCube/AnimatedCube.gltf",  # png images copied beside the copy
    "SimpleSkin/SimpleSkin.gltf",  # data-URI buffers
    "SimpleMorph/SimpleMorph.gltf",  # weights, two .bin files
    "blender-roundtrip/01_cs_rotate/01_cs_rotate.gltf",  # cubic-spline rotation
    "BoxAnimated/BoxAnimated.glb",
    "RiggedSimple/RiggedSimple_2018.glb",
    "CesiumMan/CesiumMan.glb",
]


# ------------------------------------------------------------------ a synthetic-file builder


class Builder:
    """Writes small glTF files for the tests, with struct and NumPy only."""

    def __init__(self):
        self.data = bytearray()
        self.doc = {
            "asset": {"version": "2.0"},
            "nodes": [],
            "accessors": [],
            "bufferViews": [],
            "buffers": [],
            "animations": [],
        }

    def view(self, payload: bytes, stride=None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        bv = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(payload)}
        if stride:
            bv["byteStride"] = stride
        self.data += payload
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array, ctype, atype, normalized=False, stride=None, sparse=None) -> int:
        array = np.asarray(array)
        dtype = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5126: "<f4"}[ctype]
        rows = array.astype(dtype).reshape(array.shape[0], -1)
        if stride:  # pad every element out to `stride` bytes
            pad = stride - rows.itemsize * rows.shape[1]
            payload = b"".join(r.tobytes() + b"\xee" * pad for r in rows)
        else:
            payload = rows.tobytes()
        acc = {
            "bufferView": self.view(payload, stride),
            "componentType": ctype,
            "count": rows.shape[0],
            "type": atype,
        }
        if normalized:
            acc["normalized"] = True
        if atype == "SCALAR" and ctype == 5126:
            acc["min"], acc["max"] = [float(rows.min())], [float(rows.max())]
        if sparse is not None:
            idx, vals = sparse
            acc["sparse"] = {
                "count": len(idx),
                "indices": {
                    "bufferView": self.view(np.asarray(idx, "<u2").tobytes()),
                    "componentType": 5123,
                },
                "values": {"bufferView": self.view(np.asarray(vals).astype(dtype).tobytes())},
            }
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def channel(self, node, path, times, out_acc, interpolation="LINEAR", anim=0):
        while len(self.doc["animations"]) <= anim:
            self.doc["animations"].append({"channels": [], "samplers": []})
        a = self.doc["animations"][anim]
        t_acc = self.accessor(np.asarray(times, np.float32), 5126, "SCALAR")
        a["samplers"].append({"input": t_acc, "output": out_acc, "interpolation": interpolation})
        a["channels"].append(
            {"sampler": len(a["samplers"]) - 1, "target": {"node": node, "path": path}}
        )

    def write(self, path: Path, container="bin") -> Path:
        doc = json.loads(json.dumps(self.doc))
        blob = bytes(self.data) + b"\0" * (-len(self.data) % 4)
        doc["buffers"] = [{"byteLength": len(blob)}]
        if container == "glb":
            text = json.dumps(doc).encode()
            text += b" " * (-len(text) % 4)
            body = struct.pack("<II", len(text), 0x4E4F534A) + text
            body += struct.pack("<II", len(blob), 0x004E4942) + blob
            path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
            return path
        if container == "datauri":
            doc["buffers"][0]["uri"] = (
                "data:application/gltf-buffer;base64," + base64.b64encode(blob).decode()
            )
        else:
            doc["buffers"][0]["uri"] = path.stem + "%20data.bin"  # a URI-escaped space
            (path.parent / (path.stem + " data.bin")).write_bytes(blob)
        path.write_text(json.dumps(doc, indent=1))
        return path


def synthetic(tmp: Path, container="bin", name="synth") -> Path:
    """A file with every decoding feature: normalized ints, sparse, strides, cubic, weights."""
    b = Builder()
    b.doc["nodes"] = [{"name": "n0"}, {"name": "n1", "mesh": 0}, {}]
    b.doc["meshes"] = [{"primitives": [{"attributes": {}, "targets": [{}, {}, {}]}]}]
    q = np.array([[0, 0, 0, 1], [0, 0.6, 0, 0.8], [0, 0, -1, 0], [0.5, -0.5, 0.5, -0.5]])
    b.channel(0, "rotation", [0, 1, 2, 3], b.accessor(q, 5126, "VEC4", stride=20))
    b.channel(
        2,
        "rotation",
        [0, 1, 2, 3],
        b.accessor(np.round(q * 127), 5120, "VEC4", normalized=True),
        "STEP",
    )
    b.channel(
        0,
        "translation",
        [0.5, 1.5],
        b.accessor([[1, 2, 3], [4, 5, 6]], 5126, "VEC3", sparse=([1], [[7, 8, 9]])),
    )
    b.channel(
        1,
        "weights",
        [0, 2],
        b.accessor([0, 65535, 32768, 1, 0, 65535], 5123, "SCALAR", normalized=True),
        anim=1,
    )
    cubic = np.arange(2 * 3 * 3, dtype=float).reshape(6, 3) / 10  # (a, v, b) for 2 keys
    b.channel(2, "scale", [0.0, 0.25], b.accessor(cubic, 5126, "VEC3"), "CUBICSPLINE", anim=1)
    b.channel(
        1,
        "rotation",
        [0.0, 1.0],
        b.accessor([[-128, 127, 0, 5], [-127, 1, 2, 3]], 5120, "VEC4", normalized=True),
    )
    return b.write(tmp / f"{name}.{'glb' if container == 'glb' else 'gltf'}", container)


@pytest.mark.parametrize(("quantize", "ctype", "right", "wrong"), [
    ("int16", 5122, 32767, 32768),
    ("int8", 5120, 127, 128),
])  # fmt: skip
def test_independent_readers_catch_a_wrong_divisor(tmp_path, quantize, ctype, right, wrong):
    """Keys stored as round(v * 32768) (or 128) are off by v / 32767 > half a step: caught."""
    q = np.array([[0.0, 0.6, 0.0, 0.8], [0.5, -0.5, 0.5, -0.5], [0.9, 0.1, 0.3, 0.2984]])
    want = [Animation(None, [Channel(0, None, "rotation", "LINEAR", np.arange(3.0), q)])]
    for scale, ok in ((right, True), (wrong, False)):
        b = Builder()
        b.doc["nodes"] = [{}]
        b.channel(0, "rotation", [0, 1, 2], b.accessor(np.round(to_wxyz_inv(q) * scale), ctype,
                                                        "VEC4", normalized=True))  # fmt: skip
        path = b.write(tmp_path / f"{scale}.gltf")
        if ok:
            assert_file_holds(path, want, quantize)
        else:
            with pytest.raises(AssertionError):
                assert_file_holds(path, want, quantize)


def to_wxyz_inv(a):
    """(w, x, y, z) to glTF's (x, y, z, w)."""
    return np.asarray(a)[..., [1, 2, 3, 0]]


# --------------------------------------------------------------------------- real files


@needs_data
def test_real_file_list_is_complete():
    found = sorted(
        str(p.relative_to(GLTF_DIR)) for p in GLTF_DIR.rglob("*") if p.suffix in (".gltf", ".glb")
    )
    assert found == sorted(REAL_FILES)


@needs_data
@pytest.mark.parametrize("name", REAL_FILES)
def test_real_file_loads_with_counts_from_the_json(name):
    path = GLTF_DIR / name
    doc, _ = raw_json_and_bin(path)
    anims = load_animations(path)
    assert len(anims) == len(doc["animations"]) >= 1
    for anim, raw in zip(anims, doc["animations"], strict=True):
        assert anim.name == raw.get("name")
        raw_channels = [c for c in raw["channels"] if "node" in c["target"]]
        assert len(anim.channels) == len(raw_channels)
        for ch, rc in zip(anim.channels, raw_channels, strict=True):
            sampler = raw["samplers"][rc["sampler"]]
            interp = sampler.get("interpolation", "LINEAR")
            k = doc["accessors"][sampler["input"]]["count"]
            n_out = doc["accessors"][sampler["output"]]["count"]
            per_key = 3 if interp == "CUBICSPLINE" else 1
            width = {"rotation": 4, "translation": 3, "scale": 3}.get(rc["target"]["path"])
            if width is None:  # weights: M per key
                width = n_out // (k * per_key)
            assert (ch.node, ch.path, ch.interpolation) == (
                rc["target"]["node"],
                rc["target"]["path"],
                interp,
            )
            assert ch.node_name == doc["nodes"][ch.node].get("name")
            assert ch.times.shape == (k,) and ch.values.shape == (k, width)
            assert ch.times.dtype == ch.values.dtype == np.float32
            assert n_out == k * per_key * (width if rc["target"]["path"] == "weights" else 1)
            tangents = (ch.in_tangents, ch.out_tangents)
            if per_key == 3:
                assert all(x.shape == (k, width) for x in tangents)
            else:
                assert tangents == (None, None)


@needs_data
@pytest.mark.parametrize("name", REAL_FILES)
def test_real_values_equal_an_independent_decode(name):
    path = GLTF_DIR / name
    doc, _ = raw_json_and_bin(path)
    anims = load_animations(path)
    for anim, raw in zip(anims, doc["animations"], strict=True):
        for ch, rc in zip(anim.channels, raw["channels"], strict=True):
            sampler = raw["samplers"][rc["sampler"]]
            times = ref_accessor(path, sampler["input"])[:, 0]
            out = ref_accessor(path, sampler["output"])
            np.testing.assert_array_equal(ch.times, times)
            k = times.shape[0]
            if ch.interpolation == "CUBICSPLINE":
                out = out.reshape(k, 3, -1)
                parts = (ch.in_tangents, ch.values, ch.out_tangents)
                expected = [out[:, j] for j in range(3)]
            else:
                parts, expected = (ch.values,), [out.reshape(k, -1)]
            for got, want in zip(parts, expected, strict=True):
                if ch.path == "rotation":
                    want = to_wxyz(want)  # glTF stores (x, y, z, w)
                np.testing.assert_array_equal(got, want)
    # the second independent reader (pygltflib + frombuffer) agrees with the first
    for (n1, c1), (n2, c2) in zip(ref_animations(path), pygltflib_animations(path), strict=True):
        assert n1 == n2 and len(c1) == len(c2)
        for a, b in zip(c1, c2, strict=True):
            for key in ("times", "values", "in_tangents", "out_tangents"):
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name} {key}")


@needs_data
def test_nanogl_cubic_spline_scale():
    ref = json.loads(REFERENCE.read_text())["InterpolationTest"]["cubic_scale"]
    anim = load_animations(GLTF_DIR / "InterpolationTest/InterpolationTest.gltf")[
        ref["animation_index"]
    ]
    assert anim.name == ref["animation_name"]
    [ch] = anim.channels
    t, want = np.array(ref["t_value"]).T
    got = ch.sample(t)[:, ref["component"]]
    assert got.dtype == np.float32
    # nanogl computes in float64 from float32 keys and stores float32: 1 float32 ulp at most.
    np.testing.assert_allclose(got, want.astype(np.float32), rtol=0, atol=EPS32)


@needs_data
def test_nanogl_step_scale_boundaries():
    ref = json.loads(REFERENCE.read_text())["InterpolationTest"]["step_scale"]
    anim = load_animations(GLTF_DIR / "InterpolationTest/InterpolationTest.gltf")[
        ref["animation_index"]
    ]
    assert anim.name == ref["animation_name"]
    [ch] = anim.channels
    assert ch.times[0] > 0  # the trap: t = 0 is before the first key
    for label, t, want in ref["cases"]:
        np.testing.assert_array_equal(ch.sample(t), np.float32(want), err_msg=label)


@needs_data
def test_nanogl_animated_triangle_rotation():
    ref = json.loads(REFERENCE.read_text())["AnimatedTriangle"]
    anim = load_animations(GLTF_DIR / "AnimatedTriangle/AnimatedTriangle.gltf")[
        ref["animation_index"]
    ]
    [ch] = [c for c in anim.channels if c.path == ref["path"]]
    for label, t, want_xyzw in ref["cases"]:
        got = ch.sample(t)
        want = to_wxyz(np.array(want_xyzw, float))
        # "approximate" in nanogl: its keys are the stored 0.707 (norm 0.99985), ours normalized.
        np.testing.assert_allclose(got, want / np.linalg.norm(want), atol=4 * EPS32, err_msg=label)
        np.testing.assert_allclose(got, want, atol=2e-4, err_msg=label)


@needs_data
def test_trap_non_unit_quaternions_loaded_as_stored_then_sampled_unit():
    [anim] = load_animations(GLTF_DIR / "AnimatedTriangle/AnimatedTriangle.gltf")
    [ch] = anim.channels
    norms = np.linalg.norm(ch.values.astype(np.float64), axis=1)
    assert np.abs(norms - 1).max() > 1e-4  # 0.99985 as stored, not renormalized
    np.testing.assert_array_equal(ch.values[1], np.float32([0.707, 0, 0, 0.707]))
    t = np.linspace(-1, 2, 61)
    q = ch.sample(t)
    np.testing.assert_allclose(np.linalg.norm(q.astype(np.float64), axis=-1), 1, atol=4 * EPS32)
    [skin] = load_animations(GLTF_DIR / "SimpleSkin/SimpleSkin.gltf")
    norms = np.linalg.norm(skin.channels[0].values.astype(np.float64), axis=1)
    assert 1e-4 < np.abs(norms - 1).max() < 3e-4


@needs_data
@pytest.mark.parametrize(
    "name",
    ["AnimatedCube/AnimatedCube.gltf", "blender-roundtrip/03_animated_cube/03_animated_cube.gltf"],
)
def test_trap_keys_180_degrees_apart(name):
    [anim] = load_animations(GLTF_DIR / name)
    [ch] = [c for c in anim.channels if c.path == "rotation"]
    v = ch.values.astype(np.float64)
    dots = np.sum(v[1:] * v[:-1], axis=1)
    assert np.all(np.abs(dots) < 1e-7)  # 180 degrees apart: the sign rule sees rounding noise
    mid = (ch.times[:-1] + ch.times[1:]) / 2
    q = ch.sample(mid).astype(np.float64)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=4 * EPS32)
    # Whichever way it spins, halfway is a 90-degree turn from both keys.
    np.testing.assert_allclose(np.abs(np.sum(q * v[:-1], axis=1)), np.sqrt(0.5), atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(q * v[1:], axis=1)), np.sqrt(0.5), atol=1e-6)


def _ref_rotation(ch, t):
    """The spec's Appendix C for rotations, written out in float64, then normalized."""
    x = ch.times.astype(np.float64)
    v = ch.values.astype(np.float64)
    t = np.clip(np.float64(np.float32(t)), x[0], x[-1])
    k = min(max(np.searchsorted(x, t, side="right") - 1, 0), len(x) - 2)
    u = (t - x[k]) / (x[k + 1] - x[k])
    if ch.interpolation == "STEP":
        q = v[k] if u < 1 else v[k + 1]
    elif ch.interpolation == "LINEAR":
        p, r = v[k] / np.linalg.norm(v[k]), v[k + 1] / np.linalg.norm(v[k + 1])
        d = p @ r
        s, a = np.sign(d) or 1.0, np.arccos(min(abs(d), 1.0))
        q = p if a < 1e-12 else (np.sin(a * (1 - u)) * p + s * np.sin(a * u) * r) / np.sin(a)
    else:
        td = x[k + 1] - x[k]
        q = (
            (2 * u**3 - 3 * u**2 + 1) * v[k]
            + td * (u**3 - 2 * u**2 + u) * ch.out_tangents[k]
            + (-2 * u**3 + 3 * u**2) * v[k + 1]
            + td * (u**3 - u**2) * ch.in_tangents[k + 1]
        )
    return q / np.linalg.norm(q)


@needs_data
@pytest.mark.parametrize(
    "name",
    [
        "InterpolationTest/InterpolationTest.gltf",
        "blender-roundtrip/01_cs_rotate/01_cs_rotate.gltf",
        "CesiumMilkTruck/CesiumMilkTruck.glb",
    ],
)
def test_rotation_sampling_follows_appendix_c(name):
    from conftest import assert_same_rotation

    for anim in load_animations(GLTF_DIR / name):
        for ch in (c for c in anim.channels if c.path == "rotation"):
            t = np.linspace(ch.times[0] - 0.5, ch.times[-1] + 0.5, 97)
            got = ch.sample(t)
            assert got.shape == (97, 4) and got.dtype == np.float32
            want = np.array([_ref_rotation(ch, ti) for ti in t])
            assert_same_rotation(got, want, atol=8 * EPS32)
            key = ch.values[2].astype(np.float64)  # at a key: that key, normalized
            np.testing.assert_allclose(
                ch.sample(ch.times[2]), key / np.linalg.norm(key), rtol=0, atol=EPS32
            )


# --------------------------------------------------------------------------- componentwise sampler


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
def test_componentwise_cubic_matches_scipy_hermite(dtype, rng):
    from scipy.interpolate import CubicHermiteSpline

    x = np.cumsum(rng.uniform(0.1, 1.0, 8))
    v, a, b = rng.normal(size=(3, 8, 3))
    ch = Channel(
        0,
        None,
        "translation",
        "CUBICSPLINE",
        x.astype(dtype),
        v.astype(dtype),
        a.astype(dtype),
        b.astype(dtype),
    )
    t = np.sort(rng.uniform(x[0], x[-1], 500)).astype(dtype)
    got = ch.sample(t)
    assert got.dtype == dtype and got.shape == (500, 3)
    xs, vs, as_, bs = (np.asarray(z, dtype).astype(np.float64) for z in (x, v, a, b))
    want = np.empty((500, 3))
    for i, ti in enumerate(t.astype(np.float64)):
        k = min(np.searchsorted(xs, ti, side="right") - 1, 6)  # segment [x_k, x_k+1]
        seg = CubicHermiteSpline(xs[k : k + 2], vs[k : k + 2], np.stack([bs[k], as_[k + 1]]))
        want[i] = seg(ti)
    # float32: computed in float64, rounded once; float64: a few roundings in either code.
    tol = (1 if dtype == np.float32 else 64) * np.finfo(dtype).eps * np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
def test_componentwise_step_linear_clamp_and_shapes(dtype):
    x = np.array([1.0, 2.0, 4.0], dtype)
    v = np.array([[0, 10], [1, 20], [3, 0]], dtype)
    step = Channel(1, None, "weights", "STEP", x, v)
    lin = Channel(1, None, "weights", "LINEAR", x, v)
    t = np.array([[0.0, 1.0, 1.5], [2.0, 3.0, 9.0]])
    np.testing.assert_array_equal(
        step.sample(t), np.array([[[0, 10], [0, 10], [0, 10]], [[1, 20], [1, 20], [3, 0]]], dtype)
    )
    np.testing.assert_array_equal(
        lin.sample(t), np.array([[[0, 10], [0, 10], [0.5, 15]], [[1, 20], [2, 10], [3, 0]]], dtype)
    )
    assert lin.sample(3.0).shape == (2,) and lin.sample(3.0).dtype == dtype
    assert lin.sample(np.empty((0, 5))).shape == (0, 5, 2)
    assert np.all(np.isnan(step.sample([np.nan]))) and np.all(np.isnan(lin.sample([np.nan])))
    one = Channel(0, None, "scale", "LINEAR", x[:1], np.ones((1, 3), dtype))
    np.testing.assert_array_equal(one.sample([-5.0, 5.0]), np.ones((2, 3), dtype))
    t_in = np.array([1.5, 3.0])
    t_in.setflags(write=False)
    lin.sample(t_in)  # read-only input works and is unchanged
    np.testing.assert_array_equal(t_in, [1.5, 3.0])


def test_sample_validates_the_channel():
    with pytest.raises(ValueError, match="`values` of a scale channel must have shape"):
        Channel(0, None, "scale", "LINEAR", np.arange(3.0), np.zeros((3, 4))).sample(0.5)
    with pytest.raises(ValueError, match="`times` must be finite and strictly increasing"):
        Channel(0, None, "scale", "LINEAR", np.array([0, 1, 1.0]), np.zeros((3, 3))).sample(0)
    with pytest.raises(ValueError, match="needs `in_tangents` and `out_tangents`"):
        Channel(0, None, "scale", "CUBICSPLINE", np.arange(3.0), np.zeros((3, 3))).sample(0)
    with pytest.raises(ValueError, match="`interpolation` must be one of"):
        Channel(0, None, "scale", "linear", np.arange(3.0), np.zeros((3, 3))).sample(0)
    with pytest.raises(ValueError, match="`path` must be one of"):
        Channel(0, None, "pointer", "LINEAR", np.arange(3.0), np.zeros((3, 3))).sample(0)
    with pytest.raises(TypeError, match="`values` must be a real array"):
        Channel(0, None, "scale", "LINEAR", np.arange(3.0), np.full((3, 3), "a")).sample(0)


# --------------------------------------------------------------------------- synthetic decoding


@pytest.mark.parametrize("container", ["bin", "datauri", "glb"])
def test_synthetic_features_decode_like_the_reference(tmp_path, container):
    path = synthetic(tmp_path, container)
    doc, _ = raw_json_and_bin(path)
    anims = load_animations(path)
    assert [len(a.channels) for a in anims] == [4, 2]
    for anim, raw in zip(anims, doc["animations"], strict=True):
        for ch, rc in zip(anim.channels, raw["channels"], strict=True):
            sampler = raw["samplers"][rc["sampler"]]
            want = ref_accessor(path, sampler["output"])
            if ch.interpolation == "CUBICSPLINE":
                want = want.reshape(len(ch.times), 3, -1)
                got = np.stack([ch.in_tangents, ch.values, ch.out_tangents], axis=1)
            else:
                got = ch.values.reshape(len(ch.times), -1)
                want = want.reshape(got.shape)
            if ch.path == "rotation":
                want = to_wxyz(want)
            np.testing.assert_array_equal(got, want.astype(np.float32))
    _, rot8, trans, rot_i8 = anims[0].channels
    assert rot8.values[2, 3] == np.float32(-1.0)  # int8 -127 -> -1 (z of row 2)
    assert rot_i8.values[0, 1] == np.float32(-1.0)  # int8 -128 clamps to -1, not -128/127
    assert rot_i8.values[0, 0] == np.float32(5 / 127)
    np.testing.assert_array_equal(trans.values, np.float32([[1, 2, 3], [7, 8, 9]]))  # sparse
    weights, scale = anims[1].channels
    assert weights.values.shape == (2, 3)  # the mesh has 3 morph targets
    np.testing.assert_array_equal(
        weights.values, np.float32([[0, 1, 32768 / 65535], [1 / 65535, 0, 1]])
    )
    assert (weights.node_name, scale.node_name) == ("n1", None)


# --------------------------------------------------------------------------- round trips


def _digest(folder: Path):
    return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.rglob("*") if p.is_file()}


def _assert_same_channels(got, want, quantize=None):
    assert [a.name for a in got] == [a.name for a in want]
    for ga, wa in zip(got, want, strict=True):
        assert len(ga.channels) == len(wa.channels)
        for g, w in zip(ga.channels, wa.channels, strict=True):
            assert (g.node, g.node_name, g.path, g.interpolation) == (
                w.node,
                w.node_name,
                w.path,
                w.interpolation,
            )
            np.testing.assert_array_equal(g.times, w.times)
            for gx, wx in (
                (g.values, w.values),
                (g.in_tangents, w.in_tangents),
                (g.out_tangents, w.out_tangents),
            ):
                if wx is None:
                    assert gx is None
                elif quantize and g.path == "rotation":
                    assert gx.dtype == np.float32
                    err = np.abs(gx.astype(np.float64) - wx).max()
                    assert err <= QUANT_HALF_STEP[quantize] + EPS32
                else:
                    assert gx.dtype == wx.dtype
                    np.testing.assert_array_equal(gx, wx)  # bit-exact


def _check_rest_unchanged(src: Path, dst: Path, quantize):
    a, abin = raw_json_and_bin(src)
    b, bbin = raw_json_and_bin(dst)
    for key in set(a) | set(b):
        if key not in ("animations", "accessors", "bufferViews", "buffers", "extensionsUsed"):
            assert a.get(key) == b.get(key), key
    for key in ("accessors", "bufferViews"):
        assert b[key][: len(a[key])] == a[key]  # the old ones, kept as they were
    new_accessors = b["accessors"][len(a["accessors"]) :]
    assert len(b["bufferViews"]) == len(a["bufferViews"]) + 1
    for anim in b["animations"]:
        for c in anim["channels"]:
            s = anim["samplers"][c["sampler"]]
            acc = b["accessors"][s["input"]]
            assert acc["componentType"] == 5126 and "min" in acc and "max" in acc
            assert acc in new_accessors
            out = b["accessors"][s["output"]]
            if quantize and c["target"]["path"] == "rotation":
                assert (out["componentType"], out["normalized"]) == (
                    {"int16": 5122, "int8": 5120}[quantize],
                    True,
                )
            else:
                assert out["componentType"] == 5126 and "normalized" not in out
    if abin is not None:  # GLB: appended to the BIN chunk
        assert bbin[: len(abin)] == abin
        assert b["buffers"][1:] == a["buffers"][1:]
        assert {**b["buffers"][0], "byteLength": 0} == {**a["buffers"][0], "byteLength": 0}
    else:  # .gltf: one new data-URI buffer
        assert b["buffers"][:-1] == a["buffers"]
        assert b["buffers"][-1]["uri"].startswith("data:application/octet-stream;base64,")
    # normalized-integer rotation outputs are core glTF 2.0: no extension is declared
    assert b.get("extensionsUsed") == a.get("extensionsUsed")
    assert b.get("extensionsRequired") == a.get("extensionsRequired")


@needs_data
@pytest.mark.parametrize("quantize", [None, "int16", "int8"])
@pytest.mark.parametrize("name", ROUND_TRIP_FILES)
def test_round_trip_real_files(tmp_path, name, quantize):
    src = GLTF_DIR / name
    before = _digest(src.parent)
    original = load_animations(src)
    dst = tmp_path / "out" / ("copy" + src.suffix)
    dst.parent.mkdir()
    save_animations(src, dst, original, quantize=quantize)
    assert _digest(src.parent) == before  # src and its files untouched
    _assert_same_channels(load_animations(dst), original, quantize)
    assert_file_holds(dst, original, quantize)  # read back by two independent decoders
    _check_rest_unchanged(src, dst, quantize)
    assert not list(dst.parent.glob(".*.tmp"))
    doc, _ = raw_json_and_bin(src)
    for key in ("buffers", "images"):  # external files copied beside the copy, unchanged
        for obj in doc.get(key, []):
            if "uri" in obj and not obj["uri"].startswith("data:"):
                assert (dst.parent / obj["uri"]).read_bytes() == (
                    src.parent / obj["uri"]
                ).read_bytes()


@pytest.mark.parametrize("container", ["bin", "datauri", "glb"])
def test_round_trip_synthetic_and_new_animations(tmp_path, container, rng):
    src = synthetic(tmp_path, container)
    original = load_animations(src)
    dst = tmp_path / ("copy" + src.suffix)
    save_animations(src, dst, original)
    _assert_same_channels(load_animations(dst), original)
    assert_file_holds(dst, original)
    # Replace the animations with new float64 data: stored as float32.
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    new = [
        Animation(
            "new",
            [
                Channel(1, "n1", "rotation", "LINEAR", np.arange(6.0) / 7, q),
                Channel(1, "n1", "weights", "STEP", np.arange(3.0), rng.uniform(size=(3, 3))),
            ],
        )
    ]
    save_animations(src, dst, new, quantize="int8")  # overwrites the earlier copy
    assert_file_holds(dst, new, "int8")
    save_animations(src, dst, new, quantize="int16")
    assert_file_holds(dst, new, "int16")
    save_animations(src, dst, new, quantize="int8")
    [got] = load_animations(dst)
    assert got.name == "new"
    np.testing.assert_array_equal(got.channels[0].times, np.float32(np.arange(6.0) / 7))
    assert np.abs(got.channels[0].values - q).max() <= 0.5 / 127 + EPS32
    np.testing.assert_array_equal(got.channels[1].values, new[0].channels[1].values.astype("f4"))
    save_animations(src, dst, [])  # no animations at all
    assert load_animations(dst) == []
    assert "animations" not in raw_json_and_bin(dst)[0]


def test_round_trip_in_the_same_folder_writes_only_dst(tmp_path):
    src = synthetic(tmp_path, "bin")
    before = _digest(tmp_path)
    save_animations(src, tmp_path / "b.gltf", load_animations(src))
    after = _digest(tmp_path)
    assert set(after) - set(before) == {tmp_path / "b.gltf"}
    assert all(after[p] == h for p, h in before.items())
    _assert_same_channels(load_animations(tmp_path / "b.gltf"), load_animations(src))
    assert_file_holds(tmp_path / "b.gltf", load_animations(src))


def test_save_errors(tmp_path):
    src = synthetic(tmp_path, "bin")
    anims = load_animations(src)
    with pytest.raises(ValueError, match="`quantize` must be None, 'int16' or 'int8', got 'int4'"):
        save_animations(src, tmp_path / "x.gltf", anims, quantize="int4")
    with pytest.raises(ValueError, match="`dst` must differ from `src`"):
        save_animations(src, src, anims)
    bad = [Animation("a", [Channel(7, None, "scale", "LINEAR", np.arange(2.0), np.ones((2, 3)))])]
    with pytest.raises(ValueError, match=r"`animations\[0\].channels\[0\]`: node 7 is not in"):
        save_animations(src, tmp_path / "x.gltf", bad)
    with pytest.raises(ValueError, match=r"`animations\[0\]` has no channels"):
        save_animations(src, tmp_path / "x.gltf", [Animation("a", [])])
    with pytest.raises(TypeError, match=r"`animations\[0\]` must be an Animation"):
        save_animations(src, tmp_path / "x.gltf", [anims[0].channels[0]])
    big = [
        Animation(
            "a",
            [
                Channel(
                    0,
                    None,
                    "rotation",
                    "LINEAR",
                    np.arange(2.0),
                    np.array([[2.0, 0, 0, 0], [1, 0, 0, 0]]),
                )
            ],
        )
    ]
    with pytest.raises(ValueError, match=r"rotation values must lie in \[-1, 1\] to be quantized"):
        save_animations(src, tmp_path / "x.gltf", big, quantize="int16")
    close = [
        Animation(
            "a", [Channel(0, None, "scale", "LINEAR", np.array([1.0, 1.0 + 1e-9]), np.ones((2, 3)))]
        )
    ]
    with pytest.raises(ValueError, match="not strictly increasing once rounded to float32"):
        save_animations(src, tmp_path / "x.gltf", close)
    one = [
        Animation(
            "a",
            [
                Channel(
                    0,
                    None,
                    "scale",
                    "CUBICSPLINE",
                    np.zeros(1),
                    np.ones((1, 3)),
                    np.ones((1, 3)),
                    np.ones((1, 3)),
                )
            ],
        )
    ]
    with pytest.raises(ValueError, match="CUBICSPLINE channel needs at least 2 keys"):
        save_animations(src, tmp_path / "x.gltf", one)
    assert not (tmp_path / "x.gltf").exists() and not list(tmp_path.glob(".*.tmp"))


def test_save_refuses_to_overwrite_a_different_resource(tmp_path):
    src = synthetic(tmp_path, "bin")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "synth data.bin").write_bytes(b"other")
    with pytest.raises(ValueError, match=r"exists and differs from .*refusing to overwrite"):
        save_animations(src, tmp_path / "elsewhere" / "c.gltf", load_animations(src))


# --------------------------------------------------------------------------- malformed files


def _mutated(tmp_path, change, container="bin"):
    """The synthetic file with `change(doc)` applied to its JSON."""
    path = synthetic(tmp_path, container)
    doc, binary = raw_json_and_bin(path)
    change(doc)
    if container == "glb":
        text = json.dumps(doc).encode()
        text += b" " * (-len(text) % 4)
        body = struct.pack("<II", len(text), 0x4E4F534A) + text
        body += struct.pack("<II", len(binary), 0x004E4942) + binary
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    else:
        path.write_text(json.dumps(doc))
    return path


MALFORMED = [
    (
        "accessor index",
        lambda d: d["animations"][0]["samplers"][0].update(output=99),
        r"refers to accessors\[99\], but the file has \d+",
    ),
    (
        "wrong type",
        lambda d: d["accessors"][d["animations"][0]["samplers"][0]["output"]].update(type="VEC3"),
        r"has type 'VEC3'; a rotation output must be VEC4",
    ),
    (
        "wrong component",
        lambda d: d["accessors"][d["animations"][0]["samplers"][2]["output"]].update(
            componentType=5121, normalized=True
        ),
        r"a translation output must be one of \[5126\]",
    ),
    (
        "not normalized",
        lambda d: d["accessors"][d["animations"][0]["samplers"][1]["output"]].pop("normalized"),
        r"componentType 5120 must be normalized",
    ),
    (
        "count mismatch",
        lambda d: d["accessors"][d["animations"][0]["samplers"][0]["input"]].update(count=3),
        r"count mismatch: input has 3 keys, the LINEAR output has 4 elements",
    ),
    (
        "weights mismatch",
        lambda d: d["meshes"][0]["primitives"][0]["targets"].append({}),
        r"count mismatch: input has 2 keys, the weights output has 6 values",
    ),
    (
        "view out of range",
        lambda d: d["bufferViews"][0].update(byteLength=10**6),
        r"bufferViews\[0\] \(bytes 0\.\.1000000\) runs past the end of buffers\[0\]",
    ),
    (
        "accessor past view",
        lambda d: d["accessors"][d["animations"][0]["samplers"][0]["output"]].update(byteOffset=8),
        r"4 elements from byte 8 need 84 bytes, bufferViews\[\d+\] has 80",
    ),
    (
        "missing buffer file",
        lambda d: d["buffers"][0].update(uri="nowhere.bin"),
        r"buffers\[0\]: cannot read buffer file .*nowhere\.bin",
    ),
    (
        "short buffer",
        lambda d: d["buffers"][0].update(byteLength=10**6),
        r"buffers\[0\]: byteLength is 1000000 but its data has \d+ bytes",
    ),
    (
        "bad base64",
        lambda d: d["buffers"][0].update(uri="data:application/gltf-buffer;base64,@@"),
        r"buffers\[0\]: bad base64 data URI",
    ),
    (
        "remote uri",
        lambda d: d["buffers"][0].update(uri="https://example.com/a.bin"),
        r"cannot read buffer URI 'https://example.com/a.bin' \(not a relative path\)",
    ),
    (
        "unknown path",
        lambda d: d["animations"][0]["channels"][0]["target"].update(path="color"),
        r"target\.path must be one of .*got 'color'",
    ),
    (
        "bad interpolation",
        lambda d: d["animations"][0]["samplers"][0].update(interpolation="CUBIC"),
        r"interpolation must be one of .*got 'CUBIC'",
    ),
    (
        "sampler index",
        lambda d: d["animations"][0]["channels"][0].update(sampler=40),
        r"channels\[0\]\.sampler 40 is not an object",
    ),
    (
        "float index",
        lambda d: d["animations"][0]["channels"][0]["target"].update(node=1.0),
        r"target\.node must be an integer >= 0, got 1\.0",
    ),
    (
        "node index",
        lambda d: d["animations"][0]["channels"][0]["target"].update(node=9),
        r"refers to nodes\[9\], but the file has 3",
    ),
    ("missing count", lambda d: d["accessors"][0].pop("count"), r"accessors\[0\].* has no `count`"),
    (
        "stride",
        lambda d: d["bufferViews"][
            d["accessors"][d["animations"][0]["samplers"][0]["output"]]["bufferView"]
        ].update(byteStride=8),
        r"byteStride 8 is smaller than an element \(16 bytes\)",
    ),
    (
        "sparse index",
        lambda d: d["accessors"][d["animations"][0]["samplers"][2]["output"]]["sparse"].update(
            count=5
        ),
        r"sparse\.count 5 exceeds the accessor count 2",
    ),
    ("not an object", lambda d: d.update(animations=[3]), r"animations\[0\] must be an object"),
]


# a GLB's buffer 0 is its BIN chunk: the buffer-URI cases apply to .gltf files only
_URI_CASES = ("missing buffer file", "bad base64", "remote uri")
MALFORMED_CASES = [
    pytest.param(container, *case, id=f"{case[0]}-{container}")
    for container in ("bin", "glb")
    for case in MALFORMED
    if not (container == "glb" and case[0] in _URI_CASES)
]


@pytest.mark.parametrize(("container", "label", "change", "message"), MALFORMED_CASES)
def test_malformed_files_name_the_file_and_problem(tmp_path, label, change, message, container):
    path = _mutated(tmp_path, change, container)
    with pytest.raises(ValueError, match=re.escape(str(path)) + ": .*" + message):
        load_animations(path)


def test_bad_json_and_bad_glb(tmp_path):
    p = tmp_path / "a.gltf"
    p.write_text('{"asset": {"version": "2.0"}, ')
    with pytest.raises(ValueError, match=re.escape(str(p)) + ": invalid JSON"):
        load_animations(p)
    p.write_text("[1, 2]")
    with pytest.raises(ValueError, match="the JSON must be an object, got list"):
        load_animations(p)
    p.write_bytes(b"\xff\xfe{}")
    with pytest.raises(ValueError, match="invalid JSON"):
        load_animations(p)
    glb = synthetic(tmp_path, "glb").read_bytes()
    g = tmp_path / "b.glb"
    cases = [
        (b"glTX" + glb[4:], "not a GLB file"),
        (glb[:4] + struct.pack("<I", 1) + glb[8:], "GLB version 1, expected 2"),
        (glb[:-4], f"the GLB header says {len(glb)} bytes, the file has {len(glb) - 4}"),
        (glb[:12], "truncated GLB: 12 bytes"),
        (glb[:16] + struct.pack("<I", 0x004E4942) + glb[20:], "the first GLB chunk must be JSON"),
        (
            glb[:12] + struct.pack("<I", 10**6) + glb[16:],
            r"GLB chunk at byte 12 \(1000000 bytes\) runs past the end of the file",
        ),
    ]
    for data, message in cases:
        g.write_bytes(data)
        with pytest.raises(ValueError, match=re.escape(str(g)) + ": " + message):
            load_animations(g)
    with pytest.raises(FileNotFoundError):
        load_animations(tmp_path / "absent.gltf")


def test_channel_without_node_is_skipped(tmp_path):
    path = _mutated(tmp_path, lambda d: d["animations"][0]["channels"][0]["target"].pop("node"))
    assert [len(a.channels) for a in load_animations(path)] == [3, 2]


# --------------------------------------------------------------------------- fuzzing


_FUZZ_CHARS = st.sampled_from([*'0123456789-.e,:[]{}"ax ', "null", "true", "1e999", "-1"])
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf_fuzz")
    synthetic(folder, "bin", "fuzz")
    synthetic(folder, "glb", "fuzzb")
    return folder


#: Where a load error may point: a JSON line/column or byte, a GLB header or chunk, or an
#: object path such as ``accessors[3] (animations[0].samplers[1].input)``.
_PLACE = (
    r"(invalid JSON: .*(line \d+ column \d+|position \d+)|the JSON must be an object"
    r"|(not a |truncated |the first )?GLB|the GLB header"
    r"|`?(animations|accessors|bufferViews|buffers|nodes|meshes|skins|scenes)`?(\[\d+\]|\s))"
)


def _load_or_value_error(path):
    """A mutated file loads and round-trips, or raises a ValueError naming the file and place.

    As the BVH fuzz test: a successful load must agree with the independent reader on the
    same bytes and survive save_animations -> load_animations unchanged (garbage that
    loads would fail here).
    """
    try:
        anims = load_animations(path)
    except ValueError as e:
        assert re.match(re.escape(str(path)) + ": " + _PLACE, str(e)), str(e)
        return
    assert_file_holds(path, anims, written=False)  # what we loaded is what the bytes say
    dst = path.parent / "rt" / ("rt" + path.suffix)
    dst.parent.mkdir(exist_ok=True)
    try:
        save_animations(path, dst, anims)
    except ValueError as e:  # a loadable file whose other parts cannot be copied
        assert re.match(re.escape(str(path)) + ": |`", str(e)), str(e)
        return
    _assert_same_channels(load_animations(dst), anims)


@FUZZ
@given(
    edits=st.lists(
        st.tuples(st.integers(0, 10**6), st.integers(0, 3), _FUZZ_CHARS), min_size=1, max_size=4
    )
)
def test_fuzz_json_text(fuzz_dir, edits):
    text = (fuzz_dir / "fuzz.gltf").read_text()
    for pos, cut, new in edits:
        pos %= len(text)
        text = text[:pos] + new + text[pos + cut :]
    path = fuzz_dir / "case.gltf"
    path.write_text(text)
    _load_or_value_error(path)


@FUZZ
@given(
    flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=6),
    cut=st.none() | st.integers(0, 10**6),
)
def test_fuzz_glb_bytes(fuzz_dir, flips, cut):
    data = bytearray((fuzz_dir / "fuzzb.glb").read_bytes())
    for pos, value in flips:
        data[pos % len(data)] = value
    if cut is not None:
        data = data[: cut % (len(data) + 1)]
    path = fuzz_dir / "case.glb"
    path.write_bytes(bytes(data))
    _load_or_value_error(path)


_JSON_VALUES = st.sampled_from(
    [None, -1, 0, 1, 2, 3, 1.5, 2**40, True, "x", "VEC4", "rotation", "CUBICSPLINE", 5120, [], {}]
)


def _json_paths(obj, prefix=()):
    if prefix:
        yield prefix
    items = (
        obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    )
    for key, value in items:
        yield from _json_paths(value, (*prefix, key))


@FUZZ
@given(
    edits=st.lists(
        st.tuples(st.integers(0, 10**6), st.booleans(), _JSON_VALUES), min_size=1, max_size=3
    )
)
def test_fuzz_json_values(fuzz_dir, edits):
    """Structure-aware: replace (or delete) values anywhere in the JSON tree."""
    doc = json.loads((fuzz_dir / "fuzz.gltf").read_text())
    for pos, delete, value in edits:
        paths = list(_json_paths(doc))
        *parents, key = paths[pos % len(paths)]
        obj = doc
        for k in parents:
            obj = obj[k]
        if delete and isinstance(obj, dict):
            del obj[key]
        else:
            obj[key] = json.loads(json.dumps(value))
    path = fuzz_dir / "case.gltf"
    path.write_text(json.dumps(doc))
    _load_or_value_error(path)


def test_fuzz_seeds_load_cleanly(fuzz_dir):
    assert [len(a.channels) for a in load_animations(fuzz_dir / "fuzz.gltf")] == [4, 2]
    assert [len(a.channels) for a in load_animations(fuzz_dir / "fuzzb.glb")] == [4, 2]


@needs_data
def test_byte_flips_in_a_real_glb(tmp_path):
    data = (GLTF_DIR / "BoxAnimated/BoxAnimated.glb").read_bytes()
    path = tmp_path / "box_case.glb"
    for pos in range(0, len(data), 37):
        flipped = bytearray(data)
        flipped[pos] ^= 0x5A
        path.write_bytes(bytes(flipped))
        _load_or_value_error(path)


@pytest.mark.parametrize(
    ("times", "message"), [([0, 2, 1], "strictly increasing"), ([0, np.nan, 1], "finite")]
)
def test_bad_key_times(tmp_path, times, message):
    b = Builder()
    b.doc["nodes"] = [{}]
    b.channel(0, "scale", times, b.accessor(np.ones((3, 3)), 5126, "VEC3"))
    path = b.write(tmp_path / "t.gltf")
    with pytest.raises(
        ValueError,
        match=re.escape(str(path)) + r": animations\[0\]\.samplers\[0\]"
        r"\.input: key times must be finite and strictly increasing",
    ):
        load_animations(path)


def test_glb_without_bin_chunk_gets_a_data_uri_buffer(tmp_path):
    doc = json.loads(synthetic(tmp_path, "datauri").read_text())
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text
    src = tmp_path / "json_only.glb"
    src.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    original = load_animations(src)
    save_animations(src, tmp_path / "copy.glb", original)
    _assert_same_channels(load_animations(tmp_path / "copy.glb"), original)
    assert_file_holds(tmp_path / "copy.glb", original)
    new, binary = raw_json_and_bin(tmp_path / "copy.glb")
    assert binary is None and new["buffers"][0] == doc["buffers"][0] and len(new["buffers"]) == 2


def test_save_refuses_resources_outside_the_folder(tmp_path):
    (tmp_path / "a" / "x").mkdir(parents=True)
    src = synthetic(tmp_path / "a" / "x", "bin")
    doc = json.loads(src.read_text())
    (tmp_path / "a" / "shared.bin").write_bytes((src.parent / "synth data.bin").read_bytes())
    doc["buffers"][0]["uri"] = "../shared.bin"
    src.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"buffers\[0\]: uri '\.\./shared\.bin' leads outside"):
        load_animations(src)  # not without the opt-in
    anims = load_animations(src, allow_outside_paths=True)
    (tmp_path / "b").mkdir()
    with pytest.raises(ValueError, match=r"buffers\[0\] uri '\.\./shared\.bin' points outside"):
        save_animations(src, tmp_path / "b" / "c.gltf", anims, allow_outside_paths=True)
    # From a sibling folder the same relative URI reaches the same file: nothing to copy.
    (tmp_path / "a" / "y").mkdir()
    save_animations(src, tmp_path / "a" / "y" / "c.gltf", anims, allow_outside_paths=True)
    assert sorted(p.name for p in (tmp_path / "a" / "y").iterdir()) == ["c.gltf"]
    out = load_animations(tmp_path / "a" / "y" / "c.gltf", allow_outside_paths=True)
    _assert_same_channels(out, anims)
    assert_file_holds(tmp_path / "a" / "y" / "c.gltf", anims)
