"""New scenes: a node hierarchy with stick-figure bone meshes and its animations."""

from __future__ import annotations

import base64
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ...convert import to_xyzw
from ...storage import check_quantize
from .compression import check_compression
from .container import DATA_URI_HEADER, FLOAT, UINT, USHORT, Document, is_int
from .layout import Blob, channel_storages
from .model import Animation, Node, real_array
from .write import load_pygltflib, write_document

_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


#: Triangles of one octahedral bone (vertices: base, tip, then a ring of four), counter-
#: clockwise seen from outside.
_BONE_TRIANGLES = np.array(
    [tri for k in range(4) for tri in ((1, 2 + k, 2 + (k + 1) % 4), (0, 2 + (k + 1) % 4, 2 + k))]
)


def _bones(b: np.ndarray) -> np.ndarray:
    """Octahedral bones from the origin to each row of `b` (B, 3): vertices (B, 6, 3), float64."""
    length = np.linalg.norm(b, axis=1)[:, None]
    d = b / length
    ref = np.where((np.abs(d[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(d, ref)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(d, u)
    w = 0.1 * length
    ring = [0.15 * b + w * r for r in (u, v, -u, -v)]
    return np.stack([np.zeros_like(b), b, *ring], axis=1)


def _bone_meshes(
    nodes: list[Node], translations: list[np.ndarray | None]
) -> tuple[dict[int, int], list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]], bytes]:
    """Stick-figure meshes, a bone from each node towards each child: JSON parts and bytes.

    One pass over the nodes finds every bone (a child with a non-zero
    translation, neither end a camera), and the bones' vertices are computed
    together: linear in the number of nodes.
    """
    owners: list[int] = []  # the parent of each bone, children in node order
    tips: list[np.ndarray] = []
    for child, t in zip(nodes, translations, strict=True):
        p = child.parent
        if p >= 0 and nodes[p].camera is None and child.camera is None:
            if t is not None and np.any(t != 0):
                owners.append(p)
                tips.append(t)
    blob = Blob()
    meshes: list[dict[str, Any]] = []
    accessors: list[dict[str, Any]] = []
    views: list[dict[str, Any]] = []
    node_mesh: dict[int, int] = {}
    if not owners:
        return node_mesh, meshes, accessors, views, blob.bytes()
    order = np.argsort(np.array(owners), kind="stable")  # by parent, children in node order
    owner = np.array(owners)[order]
    verts_all = _bones(np.array(tips, dtype=np.float64)[order]).astype("<f4")
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    ends = np.r_[starts[1:], owner.shape[0]]
    flat = verts_all.reshape(-1, 3)
    lows = np.minimum.reduceat(flat, 6 * starts).tolist()  # each mesh's accessor min and max
    highs = np.maximum.reduceat(flat, 6 * starts).tolist()
    for s, e, low, high in zip(starts.tolist(), ends.tolist(), lows, highs, strict=True):
        i = int(owner[s])
        verts = verts_all[s:e].reshape(-1, 3)
        tris = (_BONE_TRIANGLES + 6 * np.arange(e - s)[:, None, None]).reshape(-1)
        tris = tris.astype("<u2" if verts.shape[0] < 65536 else "<u4")
        for data, target in ((verts, _ARRAY_BUFFER), (tris, _ELEMENT_ARRAY_BUFFER)):
            views.append(
                {
                    "buffer": 0,
                    "byteOffset": blob.add(data),
                    "byteLength": data.nbytes,
                    "target": target,
                }
            )
        accessors.append(
            {
                "bufferView": len(views) - 2,
                "componentType": FLOAT,
                "count": verts.shape[0],
                "type": "VEC3",
                "min": low,
                "max": high,
            }
        )
        accessors.append(
            {
                "bufferView": len(views) - 1,
                "componentType": USHORT if tris.dtype == np.dtype("<u2") else UINT,
                "count": tris.shape[0],
                "type": "SCALAR",
            }
        )
        prim = {
            "attributes": {"POSITION": len(accessors) - 2},
            "indices": len(accessors) - 1,
            "material": 0,
            "mode": 4,
        }
        mesh: dict[str, Any] = {"primitives": [prim]}
        if nodes[i].name is not None:
            mesh = {"name": f"{nodes[i].name} bones", **mesh}
        node_mesh[i] = len(meshes)
        meshes.append(mesh)
    return node_mesh, meshes, accessors, views, blob.bytes()


def _vector(x: Any, n: int, where: str) -> np.ndarray | None:
    """A node's rest translation, rotation or scale: `n` numbers, finite as float32.

    glTF readers hold them as float32 (and the bone meshes are float32), so a
    value beyond float32's range is refused like NaN and infinity.
    """
    if x is None:
        return None
    arr = real_array(x, where).astype(np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{where} must be {n} finite numbers, got shape {arr.shape}.")
    with np.errstate(over="ignore"):
        if not np.all(np.isfinite(arr.astype(np.float32))):
            raise ValueError(
                f"{where} must be {n} finite numbers (within float32's range), "
                f"got {arr.tolist()}."
            )
    return arr


def save_scene(
    path: str | os.PathLike[str],
    nodes: Sequence[Node],
    animations: Sequence[Animation] = (),
    *,
    bones: bool = True,
    quantize: Literal["int16", "int8"] | None = None,
    compression: Literal["meshopt", "meshopt-khr"] | None = None,
) -> Path:
    """Write a new glTF 2.0 file: a node hierarchy and its animations.

    For a skeleton (a BVH motion, say) whose joints should be viewable in any
    glTF viewer: each node gets its rest transform, the scene's roots are the
    nodes with ``parent == -1``, and with ``bones=True`` every node with
    children carries a small mesh (one octahedral bone towards each child, in
    the node's own frame, so it moves with the animation: a stick figure).
    Channels refer to nodes by their index in `nodes`. A ``.glb`` path writes
    a binary file (one BIN chunk), any other a ``.gltf`` with its data in
    base64 ``data:`` URIs (a single file). The file is written to a temporary
    name and then moved into place.

    Parameters
    ----------
    path : str or path-like
    nodes : sequence of Node
        Parents precede their children (``nodes[j].parent < j``).
    animations : sequence of Animation
        As for :func:`save_animations` (each with at least one channel).
    bones : bool, default True
        Add the stick-figure meshes (a shared material, no normals: viewers
        shade them flat).
    quantize : {"int16", "int8"} or None
        As for :func:`save_animations`.
    compression : {"meshopt", "meshopt-khr"} or None
        As for :func:`save_animations` (the key data is compressed, the
        bone meshes are not).

    Returns
    -------
    pathlib.Path
        `path`.

    Raises
    ------
    ValueError
        A parent out of range, a misshapen transform, one that is not finite
        as float32 (NaN, infinity, beyond float32's range) or a rotation of
        zero norm, an invalid channel (as for :func:`save_animations`: keys
        that are not finite as float32, rotation keys of zero norm as stored).
    ImportError
        pygltflib (the ``[gltf]`` extra) is not installed, or `compression`
        is given without the ``meshopt`` package (the ``[meshopt]`` extra).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np, quatbatch as qb
    >>> from quatbatch.io.gltf import Animation, Channel, Node, load_animations, load_nodes
    >>> from quatbatch.io.gltf import save_scene
    >>> arm = [Node("shoulder"), Node("elbow", 0, translation=[0.3, 0.0, 0.0]),
    ...        Node("hand", 1, translation=[0.25, 0.0, 0.0])]
    >>> bend = Channel(1, "elbow", "rotation", "LINEAR", np.array([0.0, 1.0]),
    ...                qb.from_axis_angle([0.0, 0.0, 1.0], [0.0, np.pi / 2]))
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "arm.glb"
    >>> out = save_scene(path, arm, [Animation("bend", [bend])])
    >>> [anim] = load_animations(out)
    >>> anim.channels[0].node_name, anim.channels[0].sample(0.5).round(4)
    ('elbow', array([0.9239, 0.    , 0.    , 0.3827], dtype=float32))
    >>> [(n.name, n.parent, n.mesh) for n in load_nodes(out)]   # bone meshes on the parents
    [('shoulder', -1, 0), ('elbow', 0, 1), ('hand', 1, None)]
    """
    load_pygltflib()
    check_quantize(quantize)
    check_compression(compression)
    if isinstance(nodes, (str, bytes)) or not hasattr(nodes, "__iter__"):
        raise TypeError("`nodes` must be a sequence of Node.")
    nodes = list(nodes)
    out_nodes: list[dict[str, Any]] = []
    cameras: list[dict[str, Any]] = []
    translations: list[np.ndarray | None] = []
    for j, node in enumerate(nodes):
        if not isinstance(node, Node):
            raise TypeError(f"`nodes[{j}]` must be a Node, got {type(node).__name__}.")
        if not is_int(node.parent) or not -1 <= node.parent < j:
            raise ValueError(
                f"`nodes[{j}].parent` must be in [-1, {j - 1}] (parents first), "
                f"got {node.parent!r}."
            )
        obj: dict[str, Any] = {}
        if node.name is not None:
            obj["name"] = str(node.name)
        t = _vector(node.translation, 3, f"`nodes[{j}].translation`")
        r = _vector(node.rotation, 4, f"`nodes[{j}].rotation`")
        s = _vector(node.scale, 3, f"`nodes[{j}].scale`")
        translations.append(t)
        if r is not None:
            if not np.any(r != 0.0):
                raise ValueError(
                    f"`nodes[{j}].rotation` has a zero-norm quaternion: "
                    "a rest rotation must be a rotation."
                )
            r = r / np.max(np.abs(r))  # first: the norm of a tiny quaternion would underflow
            r = r / np.linalg.norm(r)
            obj["rotation"] = to_xyzw(r).tolist()
        if s is not None:
            obj["scale"] = s.tolist()
        if t is not None:
            obj["translation"] = t.tolist()
        if node.camera is not None:
            if not isinstance(node.camera, dict):
                raise TypeError(f"`nodes[{j}].camera` must be a dict (a glTF camera object).")
            obj["camera"] = len(cameras)
            cameras.append(dict(node.camera))
        if node.extras is not None:
            obj["extras"] = node.extras
        out_nodes.append(obj)
    for j, node in enumerate(nodes):
        if node.parent >= 0:
            out_nodes[node.parent].setdefault("children", []).append(j)
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "quatbatch"},
        "scene": 0,
        "scenes": [{"nodes": [j for j, n in enumerate(nodes) if n.parent < 0]}],
        "nodes": out_nodes,
    }
    if cameras:
        doc["cameras"] = cameras
    data = b""
    if bones:
        node_mesh, meshes, accessors, views, data = _bone_meshes(nodes, translations)
        if meshes:
            for j, m in node_mesh.items():
                out_nodes[j]["mesh"] = m
            doc["materials"] = [
                {
                    "name": "bone",
                    "doubleSided": True,
                    "pbrMetallicRoughness": {
                        "baseColorFactor": [0.85, 0.8, 0.7, 1.0],
                        "metallicFactor": 0.0,
                        "roughnessFactor": 0.7,
                    },
                }
            ]
            doc["meshes"], doc["accessors"], doc["bufferViews"] = meshes, accessors, views
    target = Path(path)
    is_glb = target.suffix.lower() == ".glb"
    has_keys = any(anim.channels for anim in animations if isinstance(anim, Animation))
    if data:
        buffer: dict[str, Any] = {"byteLength": len(data)}
        if not is_glb:
            buffer["uri"] = DATA_URI_HEADER + base64.b64encode(data).decode("ascii")
        doc["buffers"] = [buffer]
    elif is_glb and has_keys:
        doc["buffers"] = [{"byteLength": 0}]  # becomes the BIN chunk the keys go to
    bin_chunk = data if (data or has_keys) else None
    storages = channel_storages(animations, quantize)
    write_document(Document.new(doc, target, bin_chunk), target, animations, storages,
                   compression=compression)  # fmt: skip
    return target
