"""The skeleton bridge: a BVH :class:`~quatbatch.io.bvh.Motion` as a glTF scene, and back.

:func:`motion_to_scene` gives glTF nodes (:func:`scene_nodes`: joints and end
sites) and an animation, its rotation keys optionally reduced (checked and
measured on the keys as stored, by :mod:`quatbatch.io.animation`);
:func:`scene_to_motion` gives a BVH motion from one animation of a glTF file,
its joints chosen on the file's :class:`~quatbatch.skeleton.Skeleton`. The
command line's ``convert`` and ``reduce``, :func:`quatbatch.compress.compress`
(a BVH input) and the demo call these.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import (
    from_matrix,
    multiply,
    normalize,
    rotate,
    to_matrix,
)
from .._validate import nonnegative_number, positive_number
from ..skeleton import Skeleton
from ..tracks import frame_count
from . import gltf
from .animation import reduce_and_measure
from .bvh import Motion
from .bvh.model import check_order

__all__ = [
    "MAX_AUTO_FPS",
    "MotionInfo",
    "SceneStats",
    "fps_from_keys",
    "motion_to_scene",
    "scene_nodes",
    "scene_to_motion",
]

#: Largest frame rate picked from the keys of a glTF file for a BVH (``fps`` overrides).
MAX_AUTO_FPS = 240.0


# --------------------------------------------------------------------------- BVH -> glTF


@dataclass(frozen=True)
class SceneStats:
    """What :func:`motion_to_scene` made.

    Attributes
    ----------
    rotation_channels, translation_channels, keys_before, keys_after : int
        Channels in the animation; rotation keys before and after the reduction.
    error : float
        The reduction's largest rotation error in degrees, on the stored keys.
    """

    rotation_channels: int
    translation_channels: int
    keys_before: int
    keys_after: int
    error: float


def scene_nodes(motion: Motion, *, scale: float = 1.0) -> list[gltf.Node]:
    """glTF nodes for a motion's skeleton: one per joint, then one per end site.

    Each joint's node has the joint's name and ``OFFSET`` (times ``scale``) as
    its rest translation; the end sites follow the joints as
    ``"<joint>_End"`` nodes with ``extras={"bvh": "End Site"}``.

    Parameters
    ----------
    motion : quatbatch.io.bvh.Motion
    scale : float, default 1.0
        Multiplies the offsets (0.01 for a BVH in cm to a glTF in m).

    Returns
    -------
    list of quatbatch.io.gltf.Node
        ``J + E`` nodes; ``nodes[j]`` is joint ``j``.

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io.bvh import Motion
    >>> from quatbatch.io.skeleton import scene_nodes
    >>> m = Motion(["Hips", "Knee"], [-1, 0], [[0, 0, 0], [0, -10, 0]],
    ...            [["Zrotation"], ["Xrotation"]], 0.04, np.zeros((2, 2, 3)),
    ...            np.zeros((2, 2, 3)), [1], [[0, -10, 0]])
    >>> [(n.name, n.parent, float(n.translation[1])) for n in scene_nodes(m, scale=0.01)]
    [('Hips', -1, 0.0), ('Knee', 0, -0.1), ('Knee_End', 1, -0.1)]
    """
    nodes = [
        gltf.Node(motion.names[j], int(motion.parents[j]), translation=scale * motion.offsets[j])
        for j in range(motion.n_joints)
    ]
    for p, off in zip(motion.end_site_parents.tolist(), motion.end_site_offsets, strict=True):
        nodes.append(
            gltf.Node(
                f"{motion.names[p]}_End", p, translation=scale * off, extras={"bvh": "End Site"}
            )
        )
    return nodes


def motion_to_scene(
    motion: Motion,
    name: str | None,
    *,
    scale: float = 1.0,
    tolerance: float | None = None,
    quantize: str | None = None,
) -> tuple[list[gltf.Node], gltf.Animation, SceneStats]:
    """glTF nodes and one animation for a BVH motion; with ``tolerance``, reduced rotation keys.

    The nodes are :func:`scene_nodes`; the animation has a LINEAR rotation
    channel per joint (the frames as keys, or those kept by
    :func:`~quatbatch.io.animation.reduce_and_measure`) and a LINEAR translation channel, at every
    frame, per joint with position channels. Write them with
    :func:`quatbatch.io.gltf.save_scene`.

    Parameters
    ----------
    motion : quatbatch.io.bvh.Motion
    name : str or None
        The animation's name.
    scale : float, default 1.0
        Multiplies offsets and positions.
    tolerance : float, optional
        Reduce the rotation keys to this error bound, in degrees.
    quantize : {None, "int16", "int8"}, optional
        How the file will store the rotation keys: the reduction is checked
        and measured on them as stored.

    Returns
    -------
    nodes : list of quatbatch.io.gltf.Node
    animation : quatbatch.io.gltf.Animation
    stats : SceneStats

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io import bvh
    >>> from quatbatch.io.skeleton import motion_to_scene
    >>> angles = np.zeros((5, 1, 3))
    >>> angles[:, 0, 0] = np.linspace(0.0, 40.0, 5)            # a steady turn about z
    >>> m = bvh.Motion(["Hips"], [-1], [[0, 0, 0]],
    ...                [["Xposition", "Yposition", "Zposition", "Zrotation"]], 0.1, angles,
    ...                np.zeros((5, 1, 3)))
    >>> nodes, anim, stats = motion_to_scene(m, "turn", tolerance=0.1)
    >>> [(c.path, len(c.times)) for c in anim.channels]
    [('rotation', 2), ('translation', 5)]
    >>> stats.keys_before, stats.keys_after, stats.error < 0.1
    (5, 2, True)
    """
    positive_number(scale, "scale")
    if tolerance is not None:
        nonnegative_number(tolerance, "tolerance")  # also for a one-frame motion
    nj = motion.n_joints
    times = np.arange(motion.n_frames) * motion.frame_time
    rotations = motion.rotations
    channels = []
    before = after = 0
    error = 0.0
    for j in range(nj):
        rot = rotations[:, j]
        keep: Any = slice(None)
        if tolerance is not None and motion.n_frames > 1:
            keep, err = reduce_and_measure(times, rot, tolerance, quantize=quantize)
            error = max(error, err)
        before += motion.n_frames
        after += len(times[keep])
        channels.append(
            gltf.Channel(j, motion.names[j], "rotation", "LINEAR", times[keep], rot[keep])
        )
    moving = [
        j for j, chs in enumerate(motion.channels) if any(c.endswith("position") for c in chs)
    ]
    for j in moving:
        channels.append(
            gltf.Channel(
                j, motion.names[j], "translation", "LINEAR", times, scale * motion.positions[:, j]
            )
        )
    stats = SceneStats(nj, len(moving), before, after, error)
    return scene_nodes(motion, scale=scale), gltf.Animation(name, channels), stats


# --------------------------------------------------------------------------- glTF -> BVH


@dataclass(frozen=True)
class MotionInfo:
    """Where the motion of :func:`scene_to_motion` came from.

    Attributes
    ----------
    animation : int
        The animation's index in the file (``name``: its name).
    name : str or None
    fps : float
        The frame rate it was sampled at.
    roots : list of str
        The BVH root joints.
    start : float
        The time of the first frame, in seconds (the earliest key).
    notes : list of str
        What was left out or changed (scale, channels outside the skeleton).
    """

    animation: int
    name: str | None
    fps: float
    roots: list[str]
    start: float
    notes: list[str] = field(default_factory=list)


def _pick_animation(
    anims: list[gltf.Animation], which: str | int | None, src: Any
) -> tuple[int, gltf.Animation]:
    if not anims:
        raise ValueError(f"{src}: the file has no animations")
    if which is None:
        return 0, anims[0]
    if isinstance(which, int) or which.lstrip("-").isdigit():
        i = int(which)
        if not 0 <= i < len(anims):
            raise ValueError(f"{src}: --animation {i}: the file has {len(anims)} animation(s)")
        return i, anims[i]
    for i, a in enumerate(anims):
        if a.name == which:
            return i, a
    names = ", ".join(repr(a.name) for a in anims)
    raise ValueError(f"{src}: no animation named {which!r} (the file has {names})")


def fps_from_keys(channels: list[gltf.Channel]) -> float:
    """The key rate of the densest channel (30 for single keys), at most ``MAX_AUTO_FPS``.

    Evenly spaced keys give exactly ``(K - 1) / (t_last - t_first)``, so that
    the frames fall on the keys (a BVH exported at 1 / 0.0083333 fps comes
    back at that rate, not at 120); uneven keys give the median key rate,
    rounded to a whole number when within 1%.

    Parameters
    ----------
    channels : list of quatbatch.io.gltf.Channel

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from quatbatch.io import gltf
    >>> from quatbatch.io.skeleton import fps_from_keys
    >>> ch = gltf.Channel(0, "a", "translation", "LINEAR", np.arange(7) / 24.0, np.zeros((7, 3)))
    >>> round(fps_from_keys([ch]), 9)
    24.0
    """
    best = 0.0
    for ch in channels:
        t = np.asarray(ch.times, dtype=np.float64)
        if t.shape[0] < 2:
            continue
        d = np.diff(t)
        if float(np.max(np.abs(d - d.mean()))) <= 1e-3 * float(d.mean()):
            rate = (t.shape[0] - 1) / float(t[-1] - t[0])
        else:
            rate = 1.0 / float(np.median(d))
            whole = round(rate)
            if whole >= 1 and abs(rate - whole) < 0.01 * rate:
                rate = float(whole)
        best = max(best, rate)
    if best == 0.0:
        return 30.0
    return min(best, MAX_AUTO_FPS)


def _bvh_name(name: str | None, index: int, taken: dict[str, int]) -> str:
    """A name BVH can hold (no braces or spaces), unique among ``taken`` (updated).

    ``taken`` maps each name given to the last suffix tried for it as a base,
    so that many nodes of one name cost linear time.
    """
    base = "_".join((name or "").replace("{", "_").replace("}", "_").split()) or f"node{index}"
    out, k = base, taken.get(base, 1)
    while out in taken:
        k += 1
        out = f"{base}_{k}"
    taken[base] = k
    taken.setdefault(out, 1)
    return out


def _trs(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = to_matrix(normalize(r)) * s
    m[:3, 3] = t
    return m


@dataclass
class _Joints:
    """The nodes of a file's :class:`~quatbatch.skeleton.Skeleton` chosen as BVH joints."""

    skeleton: Skeleton  # every node of the file
    order: list[int]  # file node index of each joint, depth first
    roots: list[int]  # file node indices of the BVH roots
    joint_set: set[int]
    children: list[list[int]]  # file node -> its children (the skeleton's, listed once)


def _joints(nodes: list[gltf.Node], animated: list[int]) -> _Joints:
    """The animated nodes and their ancestors up to the deepest common one per scene root.

    Linear in the number of nodes: each ancestor path is walked only up to a
    node already marked, and each scene root's common ancestor is found by
    descending while one marked child continues the path.
    """
    skeleton = Skeleton.from_nodes(nodes)
    parents = skeleton.parents.tolist()
    js = _Joints(skeleton, [], [], set(), skeleton.children())
    wanted = set(animated)
    marked: set[int] = set()  # the animated nodes and all their ancestors
    tops: list[int] = []  # the scene roots reached, in the order of `animated`
    for n in animated:
        while n not in marked:
            marked.add(n)
            if parents[n] == -1:
                tops.append(n)
                break
            n = parents[n]
    for top in tops:
        n = top
        while n not in wanted:
            below = [c for c in js.children[n] if c in marked]
            if len(below) != 1:
                break
            marked.discard(n)  # above the common ancestor: not a joint
            n = below[0]
        js.roots.append(n)
    js.joint_set = marked
    stack = sorted(js.roots, reverse=True)
    while stack:  # depth first, as BVH needs
        n = stack.pop()
        js.order.append(n)
        stack += [c for c in reversed(js.children[n]) if c in js.joint_set]
    return js


def _frame_times(used: list[gltf.Channel], fps: float | None) -> tuple[np.ndarray, float]:
    """The frame times covering every used key, and the frame rate."""
    rate = fps or fps_from_keys(used)
    t0 = min(float(ch.times[0]) for ch in used)
    t1 = max(float(ch.times[-1]) for ch in used)
    times = t0 + np.arange(frame_count(t1 - t0, rate, cover=True)) / rate
    first = np.asarray(used[0].times)
    if not fps and all(np.array_equal(ch.times, first) for ch in used):
        if first.shape == times.shape:  # evenly spaced shared keys: sample exactly at them
            times = first.astype(np.float64)
    return times, rate


def _end_sites(js: _Joints, nodes: list[gltf.Node]) -> tuple[list[int], list[np.ndarray]]:
    """Leaf nodes under the joints (no mesh, no camera) as BVH end sites."""
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    for k, n in enumerate(js.order):
        for c in js.children[n]:
            nd = nodes[c]
            if (
                c not in js.joint_set
                and not js.children[c]
                and nd.mesh is None
                and (nd.camera is None)
            ):
                assert nd.translation is not None  # (load_nodes sets every node's)
                parents.append(k)
                offsets.append(np.asarray(nd.translation))
    return parents, offsets


def _bake_ancestors(
    js: _Joints,
    nodes: list[gltf.Node],
    k: int,
    name: str,
    rot: np.ndarray,
    pos: np.ndarray,
    rest: np.ndarray,
) -> str | None:
    """Fold the rest transforms above root joint ``k`` into it (in place); a note on scale."""
    m = np.eye(4)
    for a in reversed(js.skeleton.ancestors(int(js.skeleton.parents[js.order[k]]))):
        nd = nodes[a]  # the file's own values: the skeleton's rotations are normalized
        assert nd.translation is not None and nd.rotation is not None and nd.scale is not None
        m = m @ _trs(np.asarray(nd.translation), np.asarray(nd.rotation), np.asarray(nd.scale))
    basis = m[:3, :3]
    s = np.linalg.norm(basis, axis=0)
    u, _, vt = np.linalg.svd(basis / s)
    ra = from_matrix(u @ vt)
    rot[:, k] = multiply(ra, rot[:, k])
    pos[:, k] = m[:3, 3] + rotate(ra, pos[:, k])
    rest[k] = m[:3, 3] + rotate(ra, rest[k])
    if np.max(np.abs(s - 1.0)) > 1e-4:
        return f"the scale {np.round(s, 6).tolist()} above root {name} is dropped"
    return None


def _bvh_channels(
    parents: list[int], pos: np.ndarray, rest: np.ndarray, seq: str
) -> tuple[np.ndarray, list[list[str]]]:
    """Offsets and channel lists: position channels on the roots and on joints that move."""
    offsets = pos[0].copy()  # a constant translation channel overrides the rest translation
    chans = []
    for k in range(len(parents)):
        moves = np.max(np.abs(pos[:, k] - offsets[k])) > 1e-6 * (1.0 + np.max(np.abs(offsets[k])))
        if parents[k] == -1 or moves:
            offsets[k] = rest[k]
        p = ["Xposition", "Yposition", "Zposition"] if parents[k] == -1 or moves else []
        chans.append(p + [f"{a}rotation" for a in seq])
    return offsets, chans


def scene_to_motion(
    path: str | os.PathLike[str],
    *,
    animation: str | int | None = None,
    fps: float | None = None,
    order: str | None = None,
    scale: float = 1.0,
    allow_outside_paths: bool = False,
) -> tuple[Motion, MotionInfo]:
    """A BVH motion from one animation of a glTF file's node hierarchy.

    The joints are the nodes with rotation or translation channels, the
    joints of any skin that holds one of them, and their ancestors up to the
    deepest common one (per scene root), in depth-first order; that one's own
    ancestors' rest transforms are baked into it (their scale is dropped,
    with a note). Every joint is sampled at a uniform frame rate from the
    earliest key to the latest (exactly at the keys when all channels share
    evenly spaced ones); leaf nodes under the joints become end sites. Roots
    and joints whose translation changes get position channels; every joint
    gets three rotation channels in ``order``.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.gltf`` or ``.glb`` file.
    animation : int or str, optional
        Which animation: an index, or a name (default: the first).
    fps : float, optional
        The frame rate (default: the keys' own, see :func:`fps_from_keys`).
    order : str, optional
        Intrinsic rotation order of the channels, such as ``"ZXY"`` (default
        ``"ZYX"``).
    scale : float, default 1.0
        Multiplies offsets and positions (100 for a glTF in m to a BVH in cm).
    allow_outside_paths : bool, default False
        Read buffer URIs that lead outside the file's folder.

    Returns
    -------
    motion : quatbatch.io.bvh.Motion
    info : MotionInfo
        The animation used, the frame rate, the roots, notes on what was left out.

    Raises
    ------
    ValueError
        A malformed file, no (such) animation, or one without rotation or
        translation channels; the message names the file.

    Examples
    --------
    >>> import numpy as np, os, tempfile, quatbatch as qb
    >>> from quatbatch.io import gltf
    >>> from quatbatch.io.skeleton import scene_to_motion
    >>> t = np.arange(5) / 10.0
    >>> q = qb.from_rotvec(np.outer(np.radians(10.0 * np.arange(5)), [0.0, 0.0, 1.0]))
    >>> nodes = [gltf.Node("Hips"), gltf.Node("Knee", 0, translation=[0, -1, 0])]
    >>> anim = gltf.Animation("kick", [gltf.Channel(1, "Knee", "rotation", "LINEAR", t, q)])
    >>> path = os.path.join(tempfile.mkdtemp(), "kick.glb")
    >>> _ = gltf.save_scene(path, nodes, [anim], bones=False)
    >>> motion, info = scene_to_motion(path, order="ZXY")
    >>> motion.names, motion.n_frames, info.fps, info.roots
    (['Knee'], 5, 10.0, ['Knee'])
    >>> motion.euler[:, 0, 0].round(4).tolist()            # Zrotation, degrees
    [0.0, 10.0, 20.0, 30.0, 40.0]
    """
    seq = "ZYX" if order is None else check_order(order)
    rate = None if fps is None else positive_number(fps, "fps")
    positive_number(scale, "scale")
    src = os.fspath(path)
    outside = bool(allow_outside_paths)
    index, anim = _pick_animation(
        gltf.load_animations(path, allow_outside_paths=outside), animation, src
    )
    nodes = gltf.load_nodes(path, allow_outside_paths=outside)
    by_node: dict[int, dict[str, Any]] = {}
    for ch in anim.channels:
        by_node.setdefault(ch.node, {})[ch.path] = ch
    moving = sorted(n for n, d in by_node.items() if "rotation" in d or "translation" in d)
    if not moving:
        paths = sorted({ch.path for ch in anim.channels})
        raise ValueError(
            f"{src}: animation {index} has no rotation or translation channels "
            f"(only {', '.join(paths)}): nothing a BVH file can hold"
        )
    skins = [set(nd.skin) for nd in nodes if nd.skin]
    js = _joints(nodes, sorted(set(moving).union(*[s for s in skins if s.intersection(moving)])))
    order_ = js.order
    pos_in = {n: k for k, n in enumerate(order_)}
    taken: dict[str, int] = {}
    names = [_bvh_name(js.skeleton.names[n], n, taken) for n in order_]
    root_nodes = set(js.roots)
    file_parents = js.skeleton.parents
    parents = [-1 if n in root_nodes else pos_in[int(file_parents[n])] for n in order_]

    used = [ch for n in order_ for ch in by_node.get(n, {}).values() if ch.path != "weights"]
    times, rate = _frame_times(used, rate)
    nf, nj = times.shape[0], len(order_)
    rot = np.empty((nf, nj, 4))
    pos = np.empty((nf, nj, 3))
    rest = js.skeleton.translation[order_]
    dropped_scale = []
    for k, n in enumerate(order_):
        d = by_node.get(n, {})
        nd = nodes[n]
        assert nd.rotation is not None  # (load_nodes sets every node's)
        rot[:, k] = d["rotation"].sample(times) if "rotation" in d else normalize(nd.rotation)
        pos[:, k] = d["translation"].sample(times) if "translation" in d else nd.translation
        s = d["scale"].sample(times) if "scale" in d else nd.scale
        if np.max(np.abs(np.asarray(s, dtype=np.float64) - 1.0)) > 1e-4:
            dropped_scale.append(names[k])
    es_parents, es_offsets = _end_sites(js, nodes)
    notes: list[str] = []
    for k, n in enumerate(order_):
        if parents[k] == -1 and file_parents[n] != -1:
            note = _bake_ancestors(js, nodes, k, names[k], rot, pos, rest)
            if note is not None:
                notes.append(note)
    pos *= scale
    rest *= scale
    offsets, chans = _bvh_channels(parents, pos, rest, seq)
    motion = Motion.from_rotations(
        names, parents, offsets, chans, 1.0 / rate, rot, pos,
        end_site_parents=np.array(es_parents, dtype=np.int64),
        end_site_offsets=scale * np.array(es_offsets, dtype=np.float64).reshape(-1, 3),
    )  # fmt: skip
    if dropped_scale:
        notes.append(
            f"scale animation dropped (BVH has none): {', '.join(dropped_scale[:5])}"
            + (" ..." if len(dropped_scale) > 5 else "")
        )
    others = sorted(
        {ch.path for ch in anim.channels if ch.node not in js.joint_set or ch.path == "weights"}
    )
    if others:
        notes.append(f"not converted (outside the skeleton or no BVH channel): {', '.join(others)}")
    roots = [names[k] for k in range(nj) if parents[k] == -1]
    return motion, MotionInfo(index, anim.name, rate, roots, float(times[0]), notes)
