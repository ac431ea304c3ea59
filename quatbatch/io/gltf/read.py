"""Reading: the animations and the node hierarchy of a glTF 2.0 file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._parents import parents_problem
from ..._validate import time_order_problem
from ...convert import from_matrix, from_xyzw
from .container import REQUIRED, Document, is_int, short
from .model import INTERPOLATIONS, PATHS, Animation, Channel, Node, check_keys


def _read_channel(doc: Document, anim: dict[str, Any], a: int, c: int) -> Channel | None:
    where = f"animations[{a}].channels[{c}]"
    ch = doc.typed(anim, "channels", "list", f"animations[{a}]", REQUIRED)[c]
    if not isinstance(ch, dict):
        raise doc.error(f"{where} must be an object")
    target = doc.typed(ch, "target", "dict", where, REQUIRED)
    node = doc.typed(target, "node", "int>=0", f"{where}.target")
    path = doc.typed(target, "path", "str", f"{where}.target", REQUIRED)
    if node is None:  # the spec: "When node isn't defined, channel SHOULD be ignored."
        return None
    if path not in PATHS:
        raise doc.error(f"{where}.target.path must be one of {sorted(PATHS)}, got {short(path)}")
    node_obj = doc.item("nodes", node, f"{where}.target.node")
    samplers = doc.typed(anim, "samplers", "list", f"animations[{a}]", REQUIRED)
    s = doc.typed(ch, "sampler", "int>=0", where, REQUIRED)
    if s >= len(samplers) or not isinstance(samplers[s], dict):
        raise doc.error(
            f"{where}.sampler {s} is not an object in animations[{a}].samplers "
            f"({len(samplers)} samplers)"
        )
    sampler = samplers[s]
    swhere = f"animations[{a}].samplers[{s}]"
    interp = doc.typed(sampler, "interpolation", "str", swhere, "LINEAR")
    if interp not in INTERPOLATIONS:
        raise doc.error(
            f"{swhere}.interpolation must be one of {sorted(INTERPOLATIONS)}, got {short(interp)}"
        )
    inp = doc.typed(sampler, "input", "int>=0", swhere, REQUIRED)
    out = doc.typed(sampler, "output", "int>=0", swhere, REQUIRED)
    # Check the counts from the JSON before decoding anything.
    in_acc = doc.item("accessors", inp, f"{swhere}.input")
    out_acc = doc.item("accessors", out, f"{swhere}.output")
    k = doc.typed(in_acc, "count", "int>=1", f"accessors[{inp}]", REQUIRED)
    n_out = doc.typed(out_acc, "count", "int>=1", f"accessors[{out}]", REQUIRED)
    per_key = 3 if interp == "CUBICSPLINE" else 1
    m = 0  # morph targets: a weights channel's only
    if path == "weights":
        found = _morph_target_count(doc, node_obj)
        m = n_out // (k * per_key) if found is None else found
        if m < 1 or n_out != k * per_key * m:
            raise doc.error(
                f"{swhere}: count mismatch: input has {k} keys, the weights output "
                f"has {n_out} values, not {k} x {per_key} x {max(m, 1)} morph "
                "targets"
            )
    elif n_out != k * per_key:
        raise doc.error(
            f"{swhere}: count mismatch: input has {k} keys, the {interp} output has "
            f"{n_out} elements (expected {k * per_key})"
        )
    _, times = doc.accessor(inp, f"{swhere}.input", "input")
    _, vals = doc.accessor(out, f"{swhere}.output", "output", path)
    times = times[:, 0]
    if time_order_problem(times) is not None:
        raise doc.error(f"{swhere}.input: key times must be finite and strictly increasing")
    if path == "weights":
        vals = vals.reshape(k, per_key, m) if per_key == 3 else vals.reshape(k, m)
    elif per_key == 3:
        vals = vals.reshape(k, 3, vals.shape[1])
    if path == "rotation":
        vals = from_xyzw(vals)
    a_tan = b_tan = None
    if per_key == 3:
        a_tan, vals, b_tan = (np.ascontiguousarray(vals[:, j]) for j in range(3))
    name = node_obj.get("name")
    name = name if isinstance(name, str) else None
    label = f"node {node}" + ("" if name is None else f" {name!r}")
    channel = f"{doc.path}: {where} ({label}, {path}; output accessors[{out}])"
    check_keys(vals, channel, rotation=path == "rotation")
    for what, tan in (("in-tangent", a_tan), ("out-tangent", b_tan)):
        if tan is not None:
            check_keys(tan, channel, what)
    return Channel(node, name, path, interp, times, vals, a_tan, b_tan)


def _morph_target_count(doc: Document, node_obj: dict[str, Any]) -> int | None:
    """Number of morph targets of the node's mesh, when the file says."""
    mesh_index = node_obj.get("mesh")
    if not is_int(mesh_index):
        return None
    meshes = doc.json.get("meshes")
    if not isinstance(meshes, list) or not 0 <= mesh_index < len(meshes):
        return None
    prims = meshes[mesh_index].get("primitives") if isinstance(meshes[mesh_index], dict) else None
    if isinstance(prims, list) and prims and isinstance(prims[0], dict):
        targets = prims[0].get("targets")
        if isinstance(targets, list) and targets:
            return len(targets)
    return None


def load_animations(
    path: str | os.PathLike[str], *, allow_outside_paths: bool = False
) -> list[Animation]:
    """Read every animation of a glTF 2.0 file.

    Parameters
    ----------
    path : str or path-like
        A ``.gltf`` (buffers in ``.bin`` files beside it or in base64 ``data:``
        URIs) or a ``.glb`` (recognized by its magic bytes).
    allow_outside_paths : bool, default False
        Read buffer URIs that lead outside the file's folder (``../x.bin``);
        by default they are a ValueError, so that a batch run on files from
        others never reads elsewhere on the machine.

    Returns
    -------
    list of Animation
        In file order. Channels without a target node are skipped, as the spec
        says. Rotation values and tangents are scalar-first ``(w, x, y, z)``,
        converted from glTF's ``(x, y, z, w)`` without normalizing; normalized
        integer data is decoded as the spec says (``int8``:
        ``max(c / 127, -1)``, ``uint8``: ``c / 255``, ...); arrays are float32.

    Raises
    ------
    ValueError
        For a malformed file (invalid JSON or GLB, missing or short buffers,
        indices or byte ranges out of range, an accessor of the wrong type for
        its path, input and output counts that disagree, times not strictly
        increasing), or keys a file must not hold: a NaN or infinite value or
        tangent, a rotation key of zero norm (as decoded: normalized integers
        that are all 0 too). The message names the file and the problem (for
        keys: ``animations[a].channels[c]``, its node and path, the key index).
    OSError
        When `path` itself cannot be read.

    Examples
    --------
    See :func:`save_animations`.
    """
    doc = Document(Path(path), allow_outside_paths)
    result = []
    for a, anim in enumerate(doc.array("animations")):
        if not isinstance(anim, dict):
            raise doc.error(f"animations[{a}] must be an object")
        channels = doc.typed(anim, "channels", "list", f"animations[{a}]", REQUIRED)
        read = (_read_channel(doc, anim, a, c) for c in range(len(channels)))
        name = doc.typed(anim, "name", "str", f"animations[{a}]")
        result.append(Animation(name, [ch for ch in read if ch is not None]))
    return result


def _decompose(matrix: Any, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation, rotation (w, x, y, z) and scale of a column-major 4x4 glTF matrix."""
    m = np.array(matrix, dtype=np.float64).reshape(4, 4).T  # glTF stores columns
    t = m[:3, 3].copy()
    basis = m[:3, :3]
    with np.errstate(over="ignore", under="ignore"):  # (judged just below)
        s = np.linalg.norm(basis, axis=0)
    if not (np.all(s > 0) and np.all(np.isfinite(s)) and np.all(np.isfinite(m))):
        raise ValueError(f"{where}: the matrix has a zero or non-finite scale.")
    if np.linalg.det(basis) < 0:
        s[0] = -s[0]
    r = basis / s
    u, _, vt = np.linalg.svd(r)  # nearest rotation (a matrix with shear is not exactly TRS)
    return t, from_matrix(u @ vt), s


def load_nodes(path: str | os.PathLike[str], *, allow_outside_paths: bool = False) -> list[Node]:
    """Read the node hierarchy of a glTF 2.0 file: names, parents, rest transforms.

    Parameters
    ----------
    path : str or path-like
        A ``.gltf`` or ``.glb`` file.
    allow_outside_paths : bool, default False
        As for :func:`load_animations` (nodes need no buffers; the rule holds
        for the same file wherever it is read).

    Returns
    -------
    list of Node
        In file order (``nodes[i]`` is the file's node ``i``; a parent may come
        after its child, unlike in :func:`save_scene`). ``translation``,
        ``rotation`` ``(w, x, y, z)`` and ``scale`` are float64 arrays (the
        defaults 0, identity, 1 when absent; a ``matrix`` is decomposed, its
        rotation taken as the nearest one). ``camera`` is the node's camera
        object, ``mesh`` its mesh index, ``skin`` its skin's joint nodes,
        ``extras`` its extras.

    Raises
    ------
    ValueError
        A malformed file, a child index out of range, a node with two parents,
        a cycle, a ``translation``, ``rotation``, ``scale`` or ``matrix`` that
        is not all finite numbers (JSON's ``NaN``, ``Infinity``, ``1e400``), a
        ``rotation`` of zero norm (other non-unit rotations are kept as
        stored).

    Examples
    --------
    See :func:`save_scene`: ``load_nodes`` reads back its nodes.
    """
    doc = Document(Path(path), allow_outside_paths)
    items = doc.array("nodes")
    out: list[Node] = []
    for i in range(len(items)):
        obj = doc.item("nodes", i, f"nodes[{i}]")
        where = f"nodes[{i}]"
        if "matrix" in obj:
            mat = _json_vector(doc, obj, "matrix", 16, None, where)
            t, r, s = _decompose(mat, f"{doc.path}: {where}")
        else:
            t = _json_vector(doc, obj, "translation", 3, [0.0, 0.0, 0.0], where)
            r = from_xyzw(_json_vector(doc, obj, "rotation", 4, [0.0, 0.0, 0.0, 1.0], where))
            s = _json_vector(doc, obj, "scale", 3, [1.0, 1.0, 1.0], where)
            if not np.any(r != 0.0):
                raise doc.error(
                    f"{where}.rotation{_of_node(obj)} has a zero-norm quaternion: "
                    "a rest rotation must be a rotation"
                )
        cam = doc.typed(obj, "camera", "int>=0", where)
        camera = dict(doc.item("cameras", cam, f"{where}.camera")) if cam is not None else None
        extras = obj.get("extras")
        name = doc.typed(obj, "name", "str", where)
        skin = doc.typed(obj, "skin", "int>=0", where)
        joints = None
        if skin is not None:
            skin_obj = doc.item("skins", skin, f"{where}.skin")
            joints = doc.typed(skin_obj, "joints", "list", f"skins[{skin}]", REQUIRED)
            if not all(is_int(n) and 0 <= n < len(items) for n in joints):
                raise doc.error(f"skins[{skin}].joints must be node indices below {len(items)}")
            joints = list(joints)
        out.append(
            Node(
                name,
                -1,
                t,
                r,
                s,
                camera=camera,
                extras=extras if isinstance(extras, dict) else None,
                mesh=doc.typed(obj, "mesh", "int>=0", where),
                skin=joints,
            )
        )
    for node, parent in zip(out, node_parents(doc)):
        node.parent = parent
    return out


def node_parents(doc: Document) -> list[int]:
    """Each node's parent index (-1 for a root), from the ``children`` lists.

    The rule "the nodes form a forest": each child another node's index, no
    node the child of two, no cycle. Copies of a file (``save_animations``)
    check it too, so that what is written is what ``load_nodes`` reads.
    """
    items = doc.array("nodes")
    parents = [-1] * len(items)
    for i in range(len(items)):
        for c in doc.typed(doc.item("nodes", i, f"nodes[{i}]"), "children", "list",
                           f"nodes[{i}]", []):  # fmt: skip
            if not is_int(c) or not 0 <= c < len(items) or c == i:
                raise doc.error(f"nodes[{i}].children has {short(c)}, not another node's index")
            if parents[c] != -1:
                raise doc.error(f"nodes[{c}] is a child of nodes[{parents[c]}] and nodes[{i}]")
            parents[c] = i
    bad = parents_problem(np.array(parents, dtype=np.int64))
    if bad is not None:  # children lists give no range or self problem: a cycle
        raise doc.error(f"the parents of nodes[{bad.joint}] form a cycle")
    return parents


def _json_vector(
    doc: Document, obj: dict[str, Any], key: str, n: int, default: list[Any] | None, where: str
) -> NDArray[np.float64]:
    """``obj[key]``: `n` finite numbers (JSON's NaN, Infinity and 1e400 are refused)."""
    value = obj.get(key, default)
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
    ):
        raise doc.error(f"{where}.{key} must be {n} numbers, got {short(value)}")
    try:
        arr = np.array(value, dtype=np.float64)
    except OverflowError:  # an integer beyond float64
        arr = np.full(n, np.inf)
    if not np.all(np.isfinite(arr)):
        raise doc.error(
            f"{where}.{key}{_of_node(obj)} must be {n} finite numbers, got {short(value)}"
        )
    return arr


def _of_node(obj: dict[str, Any]) -> str:
    name = obj.get("name")
    return f" (node {name!r})" if isinstance(name, str) else ""
