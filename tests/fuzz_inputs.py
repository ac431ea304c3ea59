"""Seeded mutations of glTF, GLB and BVH files, for the fuzz test (tests/test_fuzz.py).

``case(seed, index)`` is one mutated file: a base file and one mutation of the
kind ``KINDS[index % len(KINDS)]``, every choice drawn from a generator seeded
by ``(seed, index)`` alone, so a case is reproduced from those two numbers:

    python tests/fuzz_inputs.py SEED INDEX [FOLDER]   # writes the case's file

The base files are three small ones written here (a ``.gltf`` with a ``data:``
buffer, the same as a ``.glb``, a 3-joint ``.bvh``), so that the fuzz runs
without ../shared/data, and, when that folder is present, a few of its real
files (external buffers and images embedded as ``data:`` URIs, BVH files cut
to their first frames). The kinds:

* ``byte_flip``: 1-8 bytes XORed with random values (in a ``.gltf``, half the
  time in a decoded ``data:`` buffer, so that the data changes, not the base64).
* ``truncate``: a GLB cut at a chunk boundary +-1 (its header length left or
  made to match), a BVH at a token boundary, a ``.gltf`` anywhere.
* ``json_field``: one glTF field deleted, of the wrong type, a negative or
  huge integer, a huge count/byteLength/byteOffset/byteStride, an index out of
  range, a sparse accessor with bad indices, integer or normalized outputs
  that are not allowed, CUBICSPLINE with the wrong counts, odd strings and
  URIs, 100,000 nested JSON arrays.
* ``numeric``: NaN, +-inf, +-3.4e38, -0.0, denormals or a zero quaternion in
  accessor data (sampler outputs, tangents and inputs), NaN/Infinity/1e309 in
  the JSON; for BVH, the same in MOTION rows, OFFSETs and ``Frame Time``.
* ``hierarchy``: glTF nodes with cycles, duplicated children, self-parents, two
  parents, a chain of 5,000; BVH files with missing or extra braces, an extra
  End Site, channel counts that disagree, huge CHANNELS numbers, 10,000 nested
  joints, and lines deleted, repeated or swapped.
* ``encoding``: byte-order marks, UTF-16/32, NUL bytes, bytes that are not
  UTF-8, Latin-1 names, control characters, CR line endings.
"""

from __future__ import annotations

import base64
import functools
import json
import math
import random
import re
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KINDS = ("byte_flip", "truncate", "json_field", "numeric", "hierarchy", "encoding")
_GLTF_ONLY = {"json_field"}

#: Real files from ../shared/data used as bases (small ones: every case re-reads its file).
_SHARED_GLTF = (
    "AnimatedTriangle/AnimatedTriangle.gltf",
    "SimpleMorph/SimpleMorph.gltf",
    "InterpolationTest/InterpolationTest.gltf",
    "SimpleSkin/SimpleSkin.gltf",
    "blender-roundtrip/01_cs_rotate/01_cs_rotate.gltf",
    "blender-roundtrip/06_parent-inverse-anim/06_parent-inverse-anim.gltf",
    "BoxAnimated/BoxAnimated.glb",
    "RiggedSimple/RiggedSimple_2018.glb",
)
_SHARED_BVH = ("cmu_01_01.bvh", "Boxing_Toes.bvh")
_BVH_FRAMES = 8

FLOAT, SHORT, BYTE, UBYTE, USHORT, UINT = 5126, 5122, 5120, 5121, 5123, 5125
_DATA_URI = "data:application/octet-stream;base64,"


@dataclass(frozen=True)
class Base:
    name: str
    suffix: str  # ".gltf", ".glb" or ".bvh"
    data: bytes

    @property
    def is_bvh(self) -> bool:
        return self.suffix == ".bvh"


@dataclass(frozen=True)
class Case:
    seed: int
    index: int
    kind: str
    detail: str
    base: str
    suffix: str
    data: bytes

    @property
    def filename(self) -> str:
        return f"case{self.index}{self.suffix}"

    def describe(self) -> str:
        return (
            f"seed {self.seed}, case {self.index}, kind {self.kind} ({self.detail}), "
            f"base {self.base}"
        )


# --------------------------------------------------------------------------- base files


def _pack(fmt: str, rows: list) -> bytes:
    return b"".join(struct.pack(fmt, *r) for r in rows)


def tiny_gltf_parts() -> tuple[dict, bytes]:
    """A 3-node glTF (root > spine > head) with 6 channels in 2 animations, and its buffer.

    It holds a LINEAR float rotation, a STEP translation through a strided
    view, a CUBICSPLINE scale, morph weights, a normalized int16 rotation and a
    sparse translation without a bufferView.
    """
    s = 0.70710677
    parts = [
        _pack("<f", [(0.0,), (0.5,), (1.0,)]),  # times
        _pack("<4f", [(0, 0, 0, 1), (0, s, 0, s), (0, 1, 0, 0)]),  # rotation xyzw
        _pack("<3f4x", [(0, 0, 0), (1, 2, 3), (2, 4, 6)]),  # translation, stride 16
        _pack("<3f", [(0, 0, 0), (1, 1, 1), (0.5, 0, 0)] * 3),  # cubic scale a, v, b
        _pack("<4h", [(0, 0, 0, 32767), (0, 23170, 0, 23170), (0, 32767, 0, 0)]),
        _pack("<B3x", [(1,)]),  # sparse index
        _pack("<3f", [(5, 5, 5)]),  # sparse value
        _pack("<2f", [(0, 1), (0.5, 0.5), (1, 0)]),  # weights of 2 targets
    ]
    offsets = [sum(len(p) for p in parts[:i]) for i in range(len(parts))]
    views = [{"buffer": 0, "byteOffset": o, "byteLength": len(p)} for o, p in zip(offsets, parts)]
    views[2]["byteStride"] = 16
    acc = [
        {"bufferView": 0, "componentType": FLOAT, "count": 3, "type": "SCALAR",
         "min": [0.0], "max": [1.0]},
        {"bufferView": 1, "componentType": FLOAT, "count": 3, "type": "VEC4"},
        {"bufferView": 2, "componentType": FLOAT, "count": 3, "type": "VEC3"},
        {"bufferView": 3, "componentType": FLOAT, "count": 9, "type": "VEC3"},
        {"bufferView": 4, "componentType": SHORT, "normalized": True, "count": 3, "type": "VEC4"},
        {"componentType": FLOAT, "count": 3, "type": "VEC3",
         "sparse": {"count": 1, "indices": {"bufferView": 5, "componentType": UBYTE},
                    "values": {"bufferView": 6}}},
        {"bufferView": 7, "componentType": FLOAT, "count": 6, "type": "SCALAR"},
    ]  # fmt: skip

    def sampler(out: int, interp: str) -> dict:
        return {"input": 0, "output": out, "interpolation": interp}

    def channel(s: int, node: int, path: str) -> dict:
        return {"sampler": s, "target": {"node": node, "path": path}}

    doc = {
        "asset": {"version": "2.0", "generator": "quatbatch fuzz"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "root", "children": [1], "translation": [0.0, 1.0, 0.0]},
            {"name": "spine", "children": [2], "translation": [0.0, 0.5, 0.0]},
            {"name": "head", "translation": [0.0, 0.25, 0.0], "rotation": [0.0, 0.0, 0.0, 1.0]},
        ],
        "animations": [
            {"name": "walk",
             "samplers": [sampler(1, "LINEAR"), sampler(2, "STEP"), sampler(3, "CUBICSPLINE"),
                          sampler(6, "LINEAR")],
             "channels": [channel(0, 1, "rotation"), channel(1, 0, "translation"),
                          channel(2, 2, "scale"), channel(3, 2, "weights")]},
            {"name": "quantized",
             "samplers": [sampler(4, "LINEAR"), sampler(5, "LINEAR")],
             "channels": [channel(0, 2, "rotation"), channel(1, 1, "translation")]},
        ],
        "accessors": acc,
        "bufferViews": views,
        "buffers": [{"byteLength": sum(len(p) for p in parts)}],
    }  # fmt: skip
    return doc, b"".join(parts)


def glb(doc: dict, bin_chunk: bytes | None, text: bytes | None = None) -> bytes:
    """A GLB of `doc` (or of the JSON bytes `text`) and a BIN chunk, padded as the spec says."""
    js = text if text is not None else dump(doc).encode("utf-8")
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if bin_chunk is not None:
        b = bytes(bin_chunk) + b"\0" * (-len(bin_chunk) % 4)
        body += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def tiny_gltf() -> bytes:
    doc, buf = tiny_gltf_parts()
    doc["buffers"][0]["uri"] = _DATA_URI + base64.b64encode(buf).decode()
    return dump(doc).encode("utf-8")


def tiny_glb() -> bytes:
    doc, buf = tiny_gltf_parts()
    return glb(doc, buf)


TINY_BVH = """\
HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 0.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0.0 10.0 0.0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0.0 5.0 0.0
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0.0 3.0 0.0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 4
Frame Time: 0.033333
0.0 90.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0
1.0 90.5 0.0 10.0 -5.0 2.5 15.0 0.0 0.0 -30.0 0.0 90.0
2.0 91.0 0.5 20.0 -10.0 5.0 30.0 0.0 0.0 -60.0 0.0 180.0
3.0 91.5 1.0 30.0 -15.0 7.5 45.0 0.0 0.0 -90.0 0.0 270.0
"""


def _embedded(path: Path) -> bytes:
    """A real .gltf with its buffers (and images) as data URIs: one self-contained file."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    for key in ("buffers", "images"):
        for item in doc.get(key, []):
            uri = item.get("uri")
            if uri is not None and not uri.startswith("data:"):
                data = (path.parent / uri).read_bytes()
                item["uri"] = _DATA_URI + base64.b64encode(data).decode()
    return dump(doc).encode("utf-8")


def _bvh_head(path: Path, frames: int) -> bytes:
    """A real BVH cut to its first `frames` rows (the header's count made to match)."""
    text = path.read_text(encoding="utf-8", errors="strict")
    head, _, motion = text.partition("MOTION")
    lines = motion.splitlines()
    rows = [ln for ln in lines[3:] if ln.strip()][:frames]
    return (head + "MOTION\n" + f"Frames: {len(rows)}\n" + lines[2] + "\n"
            + "\n".join(rows) + "\n").encode("utf-8")  # fmt: skip


@functools.cache
def bases() -> tuple[Base, ...]:
    """The base files: the three written here, then the real ones when ../shared/data exists."""
    from conftest import SHARED_DATA

    out = [
        Base("tiny.gltf", ".gltf", tiny_gltf()),
        Base("tiny.glb", ".glb", tiny_glb()),
        Base("tiny.bvh", ".bvh", TINY_BVH.encode("utf-8")),
    ]
    if SHARED_DATA.is_dir():
        for rel in _SHARED_GLTF:
            p = SHARED_DATA / "gltf" / rel
            data = p.read_bytes() if p.suffix == ".glb" else _embedded(p)
            out.append(Base(p.name, p.suffix, data))
        for rel in _SHARED_BVH:
            p = SHARED_DATA / "bvh" / rel
            out.append(Base(p.name, ".bvh", _bvh_head(p, _BVH_FRAMES)))
    return tuple(out)


# --------------------------------------------------------------------------- glTF helpers


def dump(doc: Any) -> str:
    """JSON text; a string ``"@@raw:TEXT@@"`` becomes the raw TEXT (1e309, deep nesting)."""
    text = json.dumps(doc, separators=(",", ":"))
    return re.sub(r'"@@raw:(.*?)@@"', lambda m: m.group(1), text)


def raw(text: str) -> str:
    return f"@@raw:{text}@@"


def split(data: bytes) -> tuple[dict, bytes | None]:
    """The JSON and the BIN chunk of a valid base (.gltf text or .glb)."""
    if data[:4] != b"glTF":
        return json.loads(data.decode("utf-8-sig")), None
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + n].decode("utf-8"))
    rest = data[20 + n :]
    bin_chunk = rest[8 : 8 + struct.unpack_from("<I", rest, 0)[0]] if len(rest) >= 8 else None
    return doc, bin_chunk


class Gltf:
    """A base's JSON and buffers, to mutate and write back in the base's container."""

    def __init__(self, base: Base):
        self.is_glb = base.suffix == ".glb"
        self.doc, bin_chunk = split(base.data)
        self.bufs: list[bytearray | None] = []  # None: the buffer's uri is left as it is
        for i, b in enumerate(self.doc.get("buffers", [])):
            uri = b.get("uri")
            if uri is None and i == 0 and bin_chunk is not None:
                self.bufs.append(bytearray(bin_chunk))
            else:
                self.bufs.append(bytearray(base64.b64decode(uri.partition(",")[2])))

    def append(self, data: bytes) -> int:
        """Append `data` to buffer 0 (4-byte aligned) in a new bufferView; its index."""
        if not self.bufs:
            self.doc["buffers"] = [{"byteLength": 0}]
            self.bufs.append(bytearray())
        buf = self.bufs[0]
        buf += b"\0" * (-len(buf) % 4)
        views = self.doc.setdefault("bufferViews", [])
        views.append({"buffer": 0, "byteOffset": len(buf), "byteLength": len(data)})
        buf += data
        self.doc["buffers"][0]["byteLength"] = len(buf)
        return len(views) - 1

    def bytes(self, text: str | None = None) -> bytes:
        bin_chunk = None
        for i, (b, buf) in enumerate(zip(self.doc.get("buffers", []), self.bufs)):
            if self.is_glb and i == 0 and "uri" not in b:
                bin_chunk = bytes(buf)
            elif isinstance(b, dict) and buf is not None:
                b["uri"] = _DATA_URI + base64.b64encode(bytes(buf)).decode()
        js = (dump(self.doc) if text is None else text).encode("utf-8", "surrogatepass")
        return glb(self.doc, bin_chunk, js) if self.is_glb else js

    # -- what the animations use

    def samplers(self) -> list[tuple[dict, dict]]:
        """(sampler, channel) pairs of every animation."""
        out = []
        for anim in self.doc.get("animations", []):
            for ch in anim.get("channels", []):
                out.append((anim["samplers"][ch["sampler"]], ch))
        return out

    def element_address(self, acc_index: int, k: int) -> tuple[int, int, int] | None:
        """(buffer, byte offset, component type) of element `k` of an accessor, if stored."""
        acc = self.doc["accessors"][acc_index]
        ctype = acc["componentType"]
        size = {FLOAT: 4, UINT: 4, SHORT: 2, USHORT: 2}.get(ctype, 1)
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}.get(acc["type"], 1)
        if "bufferView" in acc:
            bv = self.doc["bufferViews"][acc["bufferView"]]
            stride = bv.get("byteStride", size * width)
            start = bv.get("byteOffset", 0) + acc.get("byteOffset", 0)
            return bv["buffer"], start + k * stride, ctype
        if "sparse" in acc:
            vals = acc["sparse"]["values"]
            bv = self.doc["bufferViews"][vals["bufferView"]]
            j = k % acc["sparse"]["count"]
            start = bv.get("byteOffset", 0) + vals.get("byteOffset", 0)
            return bv["buffer"], start + j * size * width, ctype
        return None


def _locations(obj: Any, path: str = "") -> list[tuple[Any, Any, str]]:
    """Every (container, key, path) in a JSON value, depth first."""
    out = []
    if isinstance(obj, dict):
        items = list(obj.items())
    else:
        items = list(enumerate(obj)) if isinstance(obj, list) else []
    for k, v in items:
        here = f"{path}.{k}" if isinstance(k, str) else f"{path}[{k}]"
        out.append((obj, k, here))
        out += _locations(v, here)
    return out


# --------------------------------------------------------------------------- byte flips, truncation


def _flip(data: bytearray, rng: random.Random) -> str:
    n = min(rng.choice((1, 1, 2, 3, 4, 8)), len(data))
    at = sorted(rng.sample(range(len(data)), n))
    for i in at:
        data[i] ^= rng.randrange(1, 256)
    return f"{n} byte(s) at {at[:4]}"


def byte_flip(base: Base, rng: random.Random) -> tuple[str, bytes]:
    """Flipped bytes of the file, or of a .gltf's decoded buffer (its base64 kept valid)."""
    if base.suffix == ".gltf" and rng.random() < 0.5:
        g = Gltf(base)
        i = rng.randrange(len(g.bufs))
        detail = _flip(g.bufs[i], rng)
        return f"buffers[{i}]: {detail}", g.bytes()
    data = bytearray(base.data)
    detail = _flip(data, rng)
    return detail, bytes(data)


def _bvh_token_bounds(text: str) -> list[int]:
    bounds = set()
    for m in re.finditer(r"[{}]|[^\s{}]+", text):
        bounds.update((m.start(), m.end()))
    return sorted(bounds)


def truncate(base: Base, rng: random.Random) -> tuple[str, bytes]:
    data = base.data
    if base.suffix == ".glb":
        n_json = struct.unpack_from("<I", data, 12)[0]
        marks = [0, 4, 8, 12, 16, 20, 20 + n_json, 24 + n_json, 28 + n_json, len(data)]
        at = max(0, min(len(data) - 1, rng.choice(marks) + rng.choice((-1, 0, 1))))
        out = bytearray(data[:at])
        fixed = at >= 12 and rng.random() < 0.5
        if fixed:  # the header's length made to match: the chunk checks must catch it
            struct.pack_into("<I", out, 8, at)
        return f"GLB cut at byte {at}{' (length fixed)' if fixed else ''}", bytes(out)
    if base.is_bvh:
        text = data.decode("utf-8")
        at = rng.choice(_bvh_token_bounds(text))
        return f"BVH cut at character {at}", text[:at].encode("utf-8")
    at = rng.randrange(len(data))
    return f".gltf cut at byte {at}", data[:at]


# --------------------------------------------------------------------------- JSON fields

_WRONG = [None, True, False, "", "x", "0", 1.5, -1, 0, [], {}, [0], {"a": 1},
          2**64, -(2**63), raw("1e309"), raw("NaN"), raw("-Infinity")]  # fmt: skip
_BAD_INTS = [-1, -(2**31), 2**31 - 1, 2**31, 2**32, 2**53 + 1, 2**63, 2**64, 10**30]
_HUGE = [0, 1, 3, 4, 5, 252, 253, 2**16, 2**26, 2**28, 2**31 - 1, 2**32, 2**40, 2**62, 10**20]
_SIZES = {
    "accessors": ("count", "byteOffset"),
    "bufferViews": ("byteLength", "byteOffset", "byteStride"),
    "buffers": ("byteLength",),
}
_INDEX_KEYS = {"node", "sampler", "input", "output", "bufferView", "buffer", "mesh", "skin",
               "camera", "scene", "skeleton", "children", "joints", "nodes"}  # fmt: skip
#: The array each index field points into.
_INDEXED = {"sampler": "samplers", "input": "accessors", "output": "accessors",
            "bufferView": "bufferViews", "buffer": "buffers", "mesh": "meshes", "skin": "skins",
            "camera": "cameras", "scene": "scenes"}  # fmt: skip
_URIS = ["", ".", "%00", "x%00.bin", "missing.bin", "../outside.bin", "%2e%2e/x.bin",
         "/etc/hostname", "file:///etc/hostname", "http://localhost/x.bin", "data:,abc",
         "data:application/octet-stream;base64,!!!!", "data:application/octet-stream;base64,AA",
         "data:;base64," + "A" * 7, "\u00e9.bin", "a/../../b.bin", "C:\\x.bin"]  # fmt: skip


def _j_delete(g: Gltf, rng: random.Random) -> str:
    parent, key, where = rng.choice(_locations(g.doc))
    del parent[key]
    return f"deleted {where}"


def _j_wrong_type(g: Gltf, rng: random.Random) -> str:
    parent, key, where = rng.choice(_locations(g.doc))
    parent[key] = value = rng.choice(_WRONG)
    return f"{where} = {value!r}"


def _j_bad_int(g: Gltf, rng: random.Random) -> str:
    locs = [x for x in _locations(g.doc) if type(x[0][x[1]]) is int]
    parent, key, where = rng.choice(locs)
    v = parent[key]
    parent[key] = new = rng.choice([*_BAD_INTS, v + 1, v - 1, v * 1000, -v])
    return f"{where} = {new}"


def _j_huge_size(g: Gltf, rng: random.Random) -> str:
    table = rng.choice([t for t in _SIZES if g.doc.get(t)])
    i = rng.randrange(len(g.doc[table]))
    field = rng.choice(_SIZES[table])
    g.doc[table][i][field] = v = rng.choice(_HUGE)
    return f"{table}[{i}].{field} = {v}"


def _j_bad_index(g: Gltf, rng: random.Random) -> str:
    locs = [x for x in _locations(g.doc) if x[1] in _INDEX_KEYS or
            (isinstance(x[1], int) and x[2].rpartition("[")[0].endswith(
                (".children", ".joints", ".nodes")))]  # fmt: skip
    parent, key, where = rng.choice(locs)
    target = _INDEXED.get(key, "nodes")
    n = len(g.doc.get(target, []))
    value = rng.choice([n, n + 1, n + 1000, -1, 2**40])
    if isinstance(parent[key], list):
        parent[key] = parent[key] + [value]
    else:
        parent[key] = value
    return f"{where} = {value} (of {n} {target})"


def _output_accessors(g: Gltf) -> list[tuple[int, str, dict]]:
    return [(s["output"], ch["target"]["path"], s) for s, ch in g.samplers()]


def _j_sparse(g: Gltf, rng: random.Random) -> str:
    out, _, _ = rng.choice(_output_accessors(g))
    acc = g.doc["accessors"][out]
    count = acc["count"]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc["type"]]
    n = rng.choice([1, 2, min(count, 3), count, count + 1])
    choice = rng.choice(["beyond", "decreasing", "repeated", "uint8 wrap", "huge count"])
    if choice == "beyond":
        idx = [count + i for i in range(n)]
    elif choice == "decreasing":
        idx = list(range(n))[::-1] if n > 1 else [count]
    elif choice == "repeated":
        idx = [0] * n
    else:
        idx = [255] * n
    ctype = rng.choice([UBYTE, USHORT, UINT, FLOAT, SHORT])
    fmt = {UBYTE: "B", USHORT: "H", UINT: "I", FLOAT: "f", SHORT: "h"}[ctype]
    iv = g.append(struct.pack(f"<{len(idx)}{fmt}", *idx))
    vsize = {FLOAT: 4, SHORT: 2, BYTE: 1}.get(acc["componentType"], 2)
    vv = g.append(bytes(n * width * vsize))
    acc["sparse"] = {"count": 2**31 if choice == "huge count" else n,
                     "indices": {"bufferView": iv, "componentType": ctype},
                     "values": {"bufferView": vv}}  # fmt: skip
    return f"accessors[{out}].sparse: {choice} indices {idx[:4]} as {ctype}"


def _j_component(g: Gltf, rng: random.Random) -> str:
    out, path, _ = rng.choice(_output_accessors(g))
    acc = g.doc["accessors"][out]
    acc["componentType"] = ct = rng.choice([FLOAT, SHORT, BYTE, UBYTE, USHORT, UINT, 5124, 0])
    acc["normalized"] = norm = rng.choice([True, False])
    if rng.random() < 0.3:
        acc["type"] = rng.choice(["SCALAR", "VEC2", "VEC3", "VEC4", "MAT4", "vec4"])
    return f"accessors[{out}] ({path} output): componentType {ct}, normalized {norm}"


def _j_cubic(g: Gltf, rng: random.Random) -> str:
    out, path, sampler = rng.choice(_output_accessors(g))
    acc = g.doc["accessors"][out]
    if rng.random() < 0.5:
        sampler["interpolation"] = new = (
            "LINEAR" if sampler.get("interpolation") == "CUBICSPLINE" else "CUBICSPLINE"
        )
        return f"{path} sampler interpolation -> {new}"
    acc["count"] = new = max(1, acc["count"] + rng.choice([-2, -1, 1, 2]))
    return f"accessors[{out}] ({path} output) count -> {new}"


def _j_strings(g: Gltf, rng: random.Random) -> str:
    s, ch = rng.choice(g.samplers())
    what = rng.choice(["path", "interpolation", "type", "name"])
    value = rng.choice(["", "linear", "ROTATION", "weights", "scale", "rotation", "STEP",
                        "SCALAR", "\u0000", "x" * 100000])  # fmt: skip
    if what == "path":
        ch["target"]["path"] = value
    elif what == "interpolation":
        s["interpolation"] = value
    elif what == "type":
        g.doc["accessors"][s["input"]]["type"] = value
    else:
        g.doc["nodes"][ch["target"]["node"]]["name"] = value
    return f"{what} = {value[:20]!r}"


def _j_uri(g: Gltf, rng: random.Random) -> str:
    i = rng.randrange(len(g.doc["buffers"]))
    g.doc["buffers"][i]["uri"] = uri = rng.choice(_URIS)
    g.bufs[i] = None
    return f"buffers[{i}].uri = {uri[:40]!r}"


def _j_deep(g: Gltf, rng: random.Random) -> str:
    depth = rng.choice([1000, 100_000])
    g.doc.setdefault("extras", {})["deep"] = raw("[" * depth + "]" * depth)
    return f"extras nested {depth} arrays deep"


def _j_matrix(g: Gltf, rng: random.Random) -> str:
    i = rng.randrange(len(g.doc["nodes"]))
    m = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0]
    choice = rng.choice(["15 numbers", "zero", "NaN", "1e309", "huge", "strings", "shear"])
    if choice == "15 numbers":
        m = m[:15]
    elif choice == "zero":
        m = [0.0] * 16
    elif choice in ("NaN", "1e309"):
        m[rng.randrange(16)] = raw(choice)
    elif choice == "huge":
        m = [1e308 if x else 0.0 for x in m]
    elif choice == "strings":
        m = ["1"] * 16
    else:
        m[4] = 1e10
    g.doc["nodes"][i]["matrix"] = m
    return f"nodes[{i}].matrix: {choice}"


_JSON_MUTATIONS = [_j_delete, _j_wrong_type, _j_bad_int, _j_huge_size, _j_bad_index, _j_sparse,
                   _j_component, _j_cubic, _j_strings, _j_uri, _j_deep, _j_matrix]  # fmt: skip


def json_field(base: Base, rng: random.Random) -> tuple[str, bytes]:
    g = Gltf(base)
    mutate = rng.choice(_JSON_MUTATIONS)
    detail = mutate(g, rng)
    return f"{mutate.__name__[3:]}: {detail}", g.bytes()


# --------------------------------------------------------------------------- numeric values

_F32_SPECIALS = {
    "NaN": math.nan, "inf": math.inf, "-inf": -math.inf, "max": 3.4028235e38,
    "-max": -3.4028235e38, "-0.0": -0.0, "denormal": 1e-45, "small denormal": 1e-40,
}  # fmt: skip
_TEXT_SPECIALS = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e309", "-1e309", "-0.0",
                  "4.9e-324", "1e-310", "1e308", "1.7976931348623157e308", "0x10",
                  "1e"]  # fmt: skip


def _numeric_gltf(base: Base, rng: random.Random) -> tuple[str, bytes]:
    g = Gltf(base)
    if rng.random() < 0.25:  # in the JSON: a node's rest transform
        i = rng.randrange(len(g.doc["nodes"]))
        key, n = rng.choice([("translation", 3), ("rotation", 4), ("scale", 3)])
        value = rng.choice(["NaN", "Infinity", "-Infinity", "1e309", "zeros", "1e308"])
        vec: list[Any] = [0.0] * n
        if value == "zeros":
            pass
        elif value == "1e308":
            vec = [1e308] * n
        else:
            vec[rng.randrange(n)] = raw(value)
        g.doc["nodes"][i].pop("matrix", None)
        g.doc["nodes"][i][key] = vec
        return f"nodes[{i}].{key} = {value}", g.bytes()
    s, ch = rng.choice(g.samplers())
    role = "input" if rng.random() < 0.2 else "output"
    acc_index = s[role]
    acc = g.doc["accessors"][acc_index]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc["type"]]
    keys = range(acc["count"]) if rng.random() < 0.2 else [rng.randrange(acc["count"])]
    size = 4 if acc["componentType"] == FLOAT else 2 if acc["componentType"] == SHORT else 1
    if acc["componentType"] == FLOAT:
        name = rng.choice([*_F32_SPECIALS, "zero key", "denormal key"])
    else:
        name = rng.choice(["zero key", "minimum"])
    comps = range(width) if name.endswith("key") else [rng.randrange(width)]
    for k in keys:
        address = g.element_address(acc_index, k)
        if address is None:
            return f"{role} accessor {acc_index} has no data", g.bytes()
        b, off, ctype = address
        for c in comps:
            at = off + c * size
            if ctype == FLOAT:
                v = {"zero key": 0.0, "denormal key": 1e-45}.get(name, _F32_SPECIALS.get(name))
                struct.pack_into("<f", g.bufs[b], at, v)
            else:
                low = {SHORT: -32768, BYTE: -128}.get(ctype, 0)
                fmt = {SHORT: "<h", BYTE: "<b", USHORT: "<H", UBYTE: "<B"}[ctype]
                struct.pack_into(fmt, g.bufs[b], at, 0 if name == "zero key" else low)
    where = f"{ch['target']['path']} {role} accessors[{acc_index}]"
    return f"{name} at {where} keys {list(keys)[:4]}", g.bytes()


def _numeric_bvh(base: Base, rng: random.Random) -> tuple[str, bytes]:
    text = base.data.decode("utf-8")
    head, _, motion = text.partition("MOTION")
    value = rng.choice(_TEXT_SPECIALS)
    where = rng.choice(["row", "row", "rows", "offset", "frame time", "frames"])
    if where == "frame time":
        value = rng.choice(["nan", "inf", "1e309", "0", "-0.0", "4.9e-324", "1e-300", "1e300"])
        motion = re.sub(r"(Frame Time:\s*)\S+", lambda m: m.group(1) + value, motion)
        return f"Frame Time: {value}", (head + "MOTION" + motion).encode("utf-8")
    if where == "frames":
        value = rng.choice(["0", "-1", "1e3", "99999999999", "9" * 20, "nan"])
        motion = re.sub(r"(Frames:\s*)\S+", lambda m: m.group(1) + value, motion)
        return f"Frames: {value}", (head + "MOTION" + motion).encode("utf-8")
    if where == "offset":
        offsets = list(re.finditer(r"OFFSET((?:[ \t]+\S+){3})", head))
        m = rng.choice(offsets)
        nums = m.group(1).split()
        nums[rng.randrange(3)] = value
        head = head[: m.start()] + "OFFSET " + " ".join(nums) + head[m.end() :]
        return f"OFFSET value {value}", (head + "MOTION" + motion).encode("utf-8")
    lines = motion.split("\n")
    rows = [i for i in range(3, len(lines)) if lines[i].strip()]
    for i in rows if where == "rows" else [rng.choice(rows)]:
        nums = lines[i].split()
        nums[rng.randrange(len(nums))] = value
        lines[i] = " ".join(nums)
    return f"MOTION {where} value {value}", (head + "MOTION" + "\n".join(lines)).encode("utf-8")


def numeric(base: Base, rng: random.Random) -> tuple[str, bytes]:
    return _numeric_bvh(base, rng) if base.is_bvh else _numeric_gltf(base, rng)


# --------------------------------------------------------------------------- hierarchies


def _gltf_hierarchy(base: Base, rng: random.Random) -> tuple[str, bytes]:
    g = Gltf(base)
    nodes = g.doc["nodes"]
    n = len(nodes)
    choice = rng.choice(["cycle", "ring", "duplicate child", "self parent", "two parents",
                         "long chain", "non-int child"])  # fmt: skip
    a, b = rng.randrange(n), rng.randrange(n)
    for nd in nodes if choice == "ring" else ():
        nd.pop("children", None)
    if choice == "cycle":
        nodes[a].setdefault("children", []).append(b)
        nodes[b].setdefault("children", []).append(a)
    elif choice == "ring":
        for i in range(n):
            nodes[i]["children"] = [(i + 1) % n]
    elif choice == "duplicate child":
        kids = nodes[a].setdefault("children", [b])
        kids.append(kids[0])
    elif choice == "self parent":
        nodes[a].setdefault("children", []).append(a)
    elif choice == "two parents":
        c = next((x for x in range(n) if x not in (a,)), a)
        nodes[a].setdefault("children", []).append(c)
        nodes[(a + 1) % n].setdefault("children", []).append(c)
    elif choice == "long chain":  # 5,000 nodes under node a, the last one animated
        first = len(nodes)
        nodes[a].setdefault("children", []).append(first)
        for i in range(5_000):
            nodes.append({"name": f"n{i}", "children": [first + i + 1] if i < 4_999 else []})
        _, ch = rng.choice(g.samplers())
        ch["target"]["node"] = first + 4_999
    else:
        nodes[a]["children"] = [rng.choice([1.0, "1", None, True, [1]])]
    return f"nodes: {choice} ({a}, {b})", g.bytes()


_END_SITE = "End Site\n{\nOFFSET 0 1 0\n}\n"


def _deep_bvh(depth: int) -> str:
    """A chain of `depth` nested joints of 3 channels each, and 2 frames."""
    parts = ["HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
             "Zrotation Yrotation Xrotation\n"]  # fmt: skip
    for i in range(1, depth):
        parts.append(f"JOINT J{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n")
    parts.append(_END_SITE + "}\n" * depth)
    n = 3 * depth + 3
    row = " ".join(["0.5"] * n)
    parts.append(f"MOTION\nFrames: 2\nFrame Time: 0.1\n{row}\n{row}\n")
    return "".join(parts)


def _bvh_hierarchy(base: Base, rng: random.Random) -> tuple[str, bytes]:
    text = base.data.decode("utf-8")
    head, _, motion = text.partition("MOTION")
    choice = rng.choice(["drop brace", "extra close", "extra open", "extra End Site",
                         "End Site in End Site", "channel count", "huge CHANNELS",
                         "deep nesting", "delete line", "repeat line", "swap lines",
                         "no MOTION", "row length", "second ROOT"])  # fmt: skip
    if choice == "deep nesting":
        depth = rng.choice([10_000, 2_000])
        return f"{depth} nested joints", _deep_bvh(depth).encode("utf-8")
    lines = head.split("\n")
    if choice in ("drop brace", "extra close", "extra open"):
        braces = [i for i, ln in enumerate(lines) if ln.strip() in "{}" and ln.strip()]
        i = rng.choice(braces)
        if choice == "drop brace":
            del lines[i]
        else:
            lines.insert(i, "}" if choice == "extra close" else "{")
    elif choice in ("extra End Site", "End Site in End Site"):
        key = "End Site" if choice == "End Site in End Site" else "OFFSET"
        spots = [i for i, ln in enumerate(lines) if key in ln]
        i = rng.choice(spots) + (2 if key == "End Site" else rng.choice((1, 2)))
        lines.insert(min(i, len(lines)), _END_SITE)
    elif choice in ("channel count", "huge CHANNELS"):
        spots = [i for i, ln in enumerate(lines) if "CHANNELS" in ln]
        i = rng.choice(spots)
        m = re.search(r"CHANNELS\s+(\d+)", lines[i])
        n = int(m.group(1))
        new = rng.choice([n - 1, n + 1, 0]) if choice == "channel count" else rng.choice(
            ["99999", "100000000000000000000", "-3", "3.0", "\u0663", "0x3"])  # fmt: skip
        lines[i] = lines[i][: m.start(1)] + str(new) + lines[i][m.end(1) :]
        choice += f" {n} -> {new}"
    elif choice in ("delete line", "repeat line", "swap lines"):
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        if choice == "delete line":
            del lines[i]
        elif choice == "repeat line":
            lines.insert(i, lines[i])
        else:
            lines[i], lines[j] = lines[j], lines[i]
        choice += f" {i + 1}"
    elif choice == "no MOTION":
        return choice, head.encode("utf-8")
    elif choice == "row length":
        rows = motion.split("\n")
        k = rng.randrange(3, len(rows) - 1)
        rows[k] = rows[k] + " 1.0" if rng.random() < 0.5 else " ".join(rows[k].split()[:-1])
        motion = "\n".join(rows)
    else:
        root = head.index("ROOT")
        lines = (head[:root] + head[root:] + head[root:].replace("ROOT ", "ROOT B")).split("\n")
    return choice, ("\n".join(lines) + "MOTION" + motion).encode("utf-8")


def hierarchy(base: Base, rng: random.Random) -> tuple[str, bytes]:
    return _bvh_hierarchy(base, rng) if base.is_bvh else _gltf_hierarchy(base, rng)


# --------------------------------------------------------------------------- encodings

_NOT_UTF8 = [b"\xff", b"\xfe\xff", b"\xc3", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\x80",
             b"\xc0\xaf", b"\xe9"]  # fmt: skip


def encoding(base: Base, rng: random.Random) -> tuple[str, bytes]:
    if base.suffix == ".glb":
        doc, bin_chunk = split(base.data)
        detail, text = _encode(dump(doc).encode("utf-8"), rng, is_json=True)
        return f"JSON chunk: {detail}", glb(doc, bin_chunk, text)
    return _encode(base.data, rng, is_json=not base.is_bvh)


def _encode(data: bytes, rng: random.Random, is_json: bool) -> tuple[str, bytes]:
    text = data.decode("utf-8")
    choice = rng.choice(["BOM", "two BOMs", "UTF-16", "UTF-16-LE", "UTF-32", "NUL", "not UTF-8",
                         "Latin-1 name", "NUL in name", "control characters", "CR endings",
                         "unicode spaces"])  # fmt: skip
    if choice == "BOM":
        return choice, b"\xef\xbb\xbf" + data
    if choice == "two BOMs":
        return choice, b"\xef\xbb\xbf\xef\xbb\xbf" + data
    if choice in ("UTF-16", "UTF-16-LE", "UTF-32"):
        return choice, text.encode(choice.lower())
    if choice in ("NUL", "not UTF-8"):
        out = bytearray(data)
        for _ in range(rng.choice((1, 2, 3))):
            at = rng.randrange(len(out) + 1)
            out[at:at] = b"\0" if choice == "NUL" else rng.choice(_NOT_UTF8)
        return choice, bytes(out)
    if choice == "CR endings":
        return choice, text.replace("\n", rng.choice(["\r", "\r\n", "\n\r"])).encode("utf-8")
    names = list(re.finditer(r'"name":"' if is_json else r"(?:ROOT|JOINT)[ \t]+", text))
    if not names:
        return choice + " (no name)", data
    at = rng.choice(names).end()
    insert = {
        "Latin-1 name": b"\xe9t\xe9",
        "NUL in name": b"\\u0000" if is_json else b"\0",
        "control characters": b"\\u001b\\u000b" if is_json else b"\x1b\x0b\x0c",
        "unicode spaces": "\u00a0\u2028\u3000".encode(),
    }[choice]
    raw_at = len(text[:at].encode("utf-8"))
    return choice, data[:raw_at] + insert + data[raw_at:]


# --------------------------------------------------------------------------- cases

_MUTATORS = {
    "byte_flip": byte_flip,
    "truncate": truncate,
    "json_field": json_field,
    "numeric": numeric,
    "hierarchy": hierarchy,
    "encoding": encoding,
}


def case(seed: int, index: int) -> Case:
    """Case `index` of the run seeded with `seed`: the same bytes on every machine."""
    rng = random.Random(f"quatbatch-fuzz:{seed}:{index}")
    kind = KINDS[index % len(KINDS)]
    pool = bases()
    if kind in _GLTF_ONLY or rng.random() < 0.5:
        pool = tuple(b for b in pool if not b.is_bvh) or pool
    else:
        pool = tuple(b for b in pool if b.is_bvh)
    base = rng.choice(pool)
    detail, data = _MUTATORS[kind](base, rng)
    return Case(seed, index, kind, detail, base.name, base.suffix, data)


if __name__ == "__main__":
    seed, index = int(sys.argv[1]), int(sys.argv[2])
    folder = Path(sys.argv[3] if len(sys.argv) > 3 else ".")
    c = case(seed, index)
    (folder / c.filename).write_bytes(c.data)
    print(f"{folder / c.filename}: {c.describe()}")
