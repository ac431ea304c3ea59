"""Two glTF 2.0 animation readers that share no code with quatbatch.io.gltf.

* ``ref_accessor`` / ``ref_animations``: plain ``json`` + ``struct``, one component
  at a time (the byte-level reader of tests/test_gltf.py, now shared).
* ``pygltflib_animations``: pygltflib parses the container (GLB chunks, data URIs,
  external buffers) and NumPy's ``frombuffer`` decodes the accessors.

Both decode normalized integers by the spec's rule (Specification.adoc, "Animations"
and the accessor section, quoted in shared/data/reference/): int8 (5120) as
``max(c / 127, -1)``, uint8 (5121) ``c / 255``, int16 (5122) ``max(c / 32767, -1)``,
uint16 (5123) ``c / 65535``. Every file a test writes is read back by both
(``assert_file_holds``), so the same mistake on quatbatch's write and read sides
(dividing by 32768, say) cannot pass.
"""

from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from pathlib import Path

import numpy as np

COMP = {
    5120: ("b", 1),
    5121: ("B", 1),
    5122: ("h", 2),
    5123: ("H", 2),
    5125: ("I", 4),
    5126: ("f", 4),
}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
#: The spec's divisors for normalized integer components.
DIVISOR = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
#: Half the quantization step of a normalized rotation component, plus float32 rounding.
QUANT_HALF_STEP = {"int16": 0.5 / 32767, "int8": 0.5 / 127}


def to_wxyz(a):
    return a[..., [3, 0, 1, 2]]


# --------------------------------------------------------------------------- json + struct


def raw_json_and_bin(path: Path):
    data = Path(path).read_bytes()
    if data[:4] != b"glTF":
        return json.loads(data), None
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    pos = 20 + json_len
    binary = None
    if pos < len(data):
        n = struct.unpack_from("<I", data, pos)[0]
        binary = data[pos + 8 : pos + 8 + n]
    return doc, binary


def raw_buffer(path: Path, doc, binary, index):
    uri = doc["buffers"][index].get("uri")
    if uri is None:
        return binary
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    return (Path(path).parent / urllib.parse.unquote(uri)).read_bytes()


def ref_accessor(path: Path, index: int) -> np.ndarray:
    """Accessor `index` decoded one component at a time with struct, as float64 (count, width)."""
    path = Path(path)
    doc, binary = raw_json_and_bin(path)
    acc = doc["accessors"][index]
    fmt, size = COMP[acc["componentType"]]
    width = WIDTH[acc["type"]]
    out = np.zeros((acc["count"], width))

    def read(view_index, offset, count, w, fmt, size, stride=None):
        bv = doc["bufferViews"][view_index]
        buf = raw_buffer(path, doc, binary, bv["buffer"])
        base = bv.get("byteOffset", 0) + offset
        step = stride or w * size
        return [
            [struct.unpack_from("<" + fmt, buf, base + i * step + j * size)[0] for j in range(w)]
            for i in range(count)
        ]

    if "bufferView" in acc:
        stride = doc["bufferViews"][acc["bufferView"]].get("byteStride")
        out[:] = read(
            acc["bufferView"], acc.get("byteOffset", 0), acc["count"], width, fmt, size, stride
        )
    if "sparse" in acc:
        sp = acc["sparse"]
        ifmt, isize = COMP[sp["indices"]["componentType"]]
        idx = read(
            sp["indices"]["bufferView"],
            sp["indices"].get("byteOffset", 0),
            sp["count"],
            1,
            ifmt,
            isize,
        )
        vals = read(
            sp["values"]["bufferView"],
            sp["values"].get("byteOffset", 0),
            sp["count"],
            width,
            fmt,
            size,
        )
        for (i,), v in zip(idx, vals, strict=True):
            out[i] = v
    if acc.get("normalized"):
        out = np.maximum(out / DIVISOR[acc["componentType"]], -1.0)
    return out


def _split(doc, raw_anim, decode):
    """Channels of one raw animation as dicts, values split per key (rotations to w first)."""
    channels = []
    for rc in raw_anim["channels"]:
        if "node" not in rc["target"]:
            continue
        s = raw_anim["samplers"][rc["sampler"]]
        interp = s.get("interpolation", "LINEAR")
        times = decode(s["input"])[:, 0]
        out = decode(s["output"])
        k = len(times)
        parts = out.reshape(k, 3, -1) if interp == "CUBICSPLINE" else out.reshape(k, 1, -1)
        if rc["target"]["path"] == "rotation":
            parts = to_wxyz(parts)
        ch = {
            "node": rc["target"]["node"],
            "path": rc["target"]["path"],
            "interpolation": interp,
            "times": times,
            "componentType": doc["accessors"][s["output"]]["componentType"],
            "normalized": bool(doc["accessors"][s["output"]].get("normalized")),
        }
        if interp == "CUBICSPLINE":
            ch["in_tangents"], ch["values"], ch["out_tangents"] = (parts[:, i] for i in range(3))
        else:
            ch["values"], ch["in_tangents"], ch["out_tangents"] = parts[:, 0], None, None
        channels.append(ch)
    return channels


def ref_animations(path: Path) -> list[tuple[str | None, list[dict]]]:
    """Every animation as (name, channels), decoded by ``ref_accessor`` (float64)."""
    doc, _ = raw_json_and_bin(path)
    return [
        (a.get("name"), _split(doc, a, lambda i: ref_accessor(path, i)))
        for a in doc.get("animations", [])
    ]


# --------------------------------------------------------------------------- pygltflib + numpy


def pygltflib_animations(path: Path) -> list[tuple[str | None, list[dict]]]:
    """Every animation as (name, channels): pygltflib for the container, np.frombuffer for data."""
    import pygltflib

    path = Path(path)
    g = pygltflib.GLTF2().load(str(path))
    buffers = []
    for b in g.buffers:
        if b.uri is None:
            buffers.append(g.binary_blob())
        elif b.uri.startswith(pygltflib.DATA_URI_HEADER):
            buffers.append(g.decode_data_uri(b.uri))
        elif b.uri.startswith("data:"):  # pygltflib knows only application/octet-stream
            buffers.append(base64.b64decode(b.uri.split(",", 1)[1]))
        else:
            buffers.append((path.parent / urllib.parse.unquote(b.uri)).read_bytes())
    np_type = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}

    def view_rows(view_index, offset, count, width, ctype):
        bv = g.bufferViews[view_index]
        buf = buffers[bv.buffer]
        item = np.dtype(np_type[ctype]).itemsize * width
        stride = bv.byteStride or item
        start = (bv.byteOffset or 0) + offset
        raw = np.frombuffer(buf, np.uint8, count=stride * (count - 1) + item if count else 0,
                            offset=start)  # fmt: skip
        rows = np.lib.stride_tricks.as_strided(raw, (count, item), (stride, 1)) if count else raw
        return np.ascontiguousarray(rows).view(np_type[ctype]).reshape(count, width)

    def decode(index):
        acc = g.accessors[index]
        width = WIDTH[acc.type]
        out = np.zeros((acc.count, width))
        if acc.bufferView is not None:
            out[:] = view_rows(acc.bufferView, acc.byteOffset or 0, acc.count, width,
                               acc.componentType)  # fmt: skip
        if acc.sparse is not None:
            sp = acc.sparse
            idx = view_rows(sp.indices.bufferView, sp.indices.byteOffset or 0, sp.count, 1,
                            sp.indices.componentType)[:, 0]  # fmt: skip
            out[idx] = view_rows(sp.values.bufferView, sp.values.byteOffset or 0, sp.count,
                                 width, acc.componentType)  # fmt: skip
        if acc.normalized:
            out = np.maximum(out / DIVISOR[acc.componentType], -1.0)
        return out

    doc = json.loads(g.to_json())
    return [(a.get("name"), _split(doc, a, decode)) for a in doc.get("animations", [])]


# --------------------------------------------------------------------------- the check


def assert_file_holds(
    path: Path, expected, quantize: str | None = None, atol: float = 0.0, written: bool = True
):
    """Both independent readers find `expected` (quatbatch Animations) in the written `path`.

    Key times and unquantized values must equal the float32 rounding of `expected`
    exactly (``atol`` = 0) or within ``atol``; quantized rotations (int16 / int8,
    componentType 5122 / 5120, normalized) must lie within half a quantization step
    of the float source. Also checks quatbatch's own reader against the same bytes.
    ``written=False`` (a file quatbatch did not write, fuzzed, say) skips the
    component-type checks and reads with the struct reader only (pygltflib's own
    parser raises on malformed meshes that are no concern of an animation reader).
    """
    from quatbatch.io.gltf import load_animations

    path = Path(path)
    ours = load_animations(path)
    for reader in (ref_animations, pygltflib_animations) if written else (ref_animations,):
        found = reader(path)
        assert [name for name, _ in found] == [a.name for a in expected], reader.__name__
        for (_, chans), want, got in zip(found, expected, ours, strict=True):
            assert len(chans) == len(want.channels) == len(got.channels), reader.__name__
            for c, w, o in zip(chans, want.channels, got.channels, strict=True):
                where = f"{reader.__name__}: {path.name} node {c['node']} {c['path']}"
                assert (c["node"], c["path"], c["interpolation"]) == (
                    w.node,
                    w.path,
                    w.interpolation,
                ), where
                np.testing.assert_array_equal(c["times"], np.float32(w.times), err_msg=where)
                np.testing.assert_array_equal(o.times, c["times"], err_msg=where)
                quantized = quantize is not None and c["path"] == "rotation"
                if quantized:
                    ctype = {"int16": 5122, "int8": 5120}[quantize]
                    assert (c["componentType"], c["normalized"]) == (ctype, True), where
                elif written:
                    assert c["componentType"] == 5126 and not c["normalized"], where
                for key in ("values", "in_tangents", "out_tangents"):
                    wv, cv = getattr(w, key), c[key]
                    if wv is None:
                        assert cv is None, where
                        continue
                    wv = np.asarray(wv, np.float64).reshape(cv.shape)
                    if quantized:
                        assert np.isfinite(cv).all(), where
                        err = np.abs(cv - wv).max()
                        assert err <= QUANT_HALF_STEP[quantize] + 1.2e-7, (where, err)
                    elif atol:
                        np.testing.assert_allclose(cv, wv, rtol=0, atol=atol, err_msg=where)
                    else:
                        np.testing.assert_array_equal(np.float32(cv), np.float32(wv), err_msg=where)
                    # quatbatch's reader: the same numbers, rounded once to float32
                    np.testing.assert_array_equal(
                        getattr(o, key), np.float32(cv).reshape(getattr(o, key).shape),
                        err_msg="quatbatch vs " + where,
                    )  # fmt: skip
