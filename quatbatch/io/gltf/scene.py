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
from .container import FLOAT, UINT, USHORT, Document, is_int
from .model import Animation, Node, real_array
from .write import Blob, load_pygltflib, write_document

_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _bone(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An octahedral bone from the origin to `b`: 6 vertices (float64), 8 triangles."""
    length = float(np.linalg.norm(b))
    d = b / length
    u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    w = 0.1 * length
    ring = [0.15 * b + w * r for r in (u, v, -u, -v)]
    verts = np.array([np.zeros(3), b, *ring])
    tris = []
    for k in range(4):
        r0, r1 = 2 + k, 2 + (k + 1) % 4
        tris += [(1, r0, r1), (0, r1, r0)]  # counter-clockwise seen from outside
    return verts, np.array(tris)


def _bone_meshes(
    nodes: list[Node], translations: list[np.ndarray | None]
) -> tuple[dict[int, int], list[dict], list[dict], list[dict], bytes]:
    """Stick-figure meshes, a bone from each node towards each child: JSON parts and bytes."""
    blob = Blob()
    meshes: list[dict] = []
    accessors: list[dict] = []
    views: list[dict] = []
    node_mesh: dict[int, int] = {}
    for i, node in enumerate(nodes):
        if node.camera is not None:
            continue
        parts = []
        for c, child in enumerate(nodes):
            t = translations[c]
            if child.parent == i and child.camera is None and t is not None and np.any(t != 0):
                parts.append(_bone(t))
        if not parts:
            continue
        verts = np.concatenate([p[0] for p in parts]).astype("<f4")
        tris = np.concatenate([p[1] + 6 * k for k, p in enumerate(parts)]).reshape(-1)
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
                "min": verts.min(axis=0).tolist(),
                "max": verts.max(axis=0).tolist(),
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
        mesh = {"primitives": [prim]}
        if node.name is not None:
            mesh = {"name": f"{node.name} bones", **mesh}
        node_mesh[i] = len(meshes)
        meshes.append(mesh)
    return node_mesh, meshes, accessors, views, blob.bytes()


def _vector(x: Any, n: int, where: str) -> np.ndarray | None:
    if x is None:
        return None
    arr = real_array(x, where).astype(np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where} must be {n} finite numbers, got shape {arr.shape}.")
    return arr


def save_scene(
    path: str | os.PathLike,
    nodes: Sequence[Node],
    animations: Sequence[Animation] = (),
    *,
    bones: bool = True,
    quantize: Literal["int16", "int8"] | None = None,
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

    Returns
    -------
    pathlib.Path
        `path`.

    Raises
    ------
    ValueError
        A parent out of range, a misshapen transform, an invalid channel.
    ImportError
        pygltflib (the ``[gltf]`` extra) is not installed.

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
    pg = load_pygltflib()
    check_quantize(quantize)
    if isinstance(nodes, (str, bytes)) or not hasattr(nodes, "__iter__"):
        raise TypeError("`nodes` must be a sequence of Node.")
    nodes = list(nodes)
    out_nodes: list[dict] = []
    cameras: list[dict] = []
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
            buffer["uri"] = pg.DATA_URI_HEADER + base64.b64encode(data).decode("ascii")
        doc["buffers"] = [buffer]
    elif is_glb and has_keys:
        doc["buffers"] = [{"byteLength": 0}]  # becomes the BIN chunk the keys go to
    bin_chunk = data if (data or has_keys) else None
    write_document(Document.new(doc, target, bin_chunk), target, animations, quantize, pg)
    return target
