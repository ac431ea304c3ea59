"""``quatbatch convert``: BVH to glTF/GLB, glTF to BVH, BVH to BVH in another order."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from quatbatch.cli._common import (
    CliError,
    _fmt_int,
    _fmt_num,
    _kind,
    _max_angle_deg,
    _reduced,
)
from quatbatch.tracks import frame_count

#: Largest frame rate picked from the keys of a glTF file for a BVH (``--fps`` overrides).
_MAX_AUTO_FPS = 240.0


# --------------------------------------------------------------------------- BVH <-> glTF


def _motion_to_scene(
    motion: Any,
    name: str,
    *,
    scale: float = 1.0,
    tolerance: float | None = None,
    quantize: str | None = None,
):
    """glTF nodes and one animation for a BVH motion; with ``tolerance``, reduced rotation keys.

    Returns (nodes, animation, stats) where stats has the key counts and the
    error of the reduction (degrees) measured on the keys as stored
    (float32, or ``quantize``).
    """
    from quatbatch.io import gltf

    nj = motion.n_joints
    nodes = [
        gltf.Node(motion.names[j], int(motion.parents[j]), translation=scale * motion.offsets[j])
        for j in range(nj)
    ]
    for p, off in zip(motion.end_site_parents.tolist(), motion.end_site_offsets, strict=True):
        nodes.append(
            gltf.Node(
                f"{motion.names[p]}_End", p, translation=scale * off, extras={"bvh": "End Site"}
            )
        )
    times = np.arange(motion.n_frames) * motion.frame_time
    rotations = motion.rotations
    channels = []
    before = after = 0
    error = 0.0
    for j in range(nj):
        rot = rotations[:, j]
        keep = slice(None)
        if tolerance is not None and motion.n_frames > 1:
            keep, err = _reduced(times, rot, tolerance, quantize)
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
    stats = {
        "rotation_channels": nj,
        "translation_channels": len(moving),
        "keys_before": before,
        "keys_after": after,
        "error": error,
    }
    return nodes, gltf.Animation(name, channels), stats


def _trs(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    import quatbatch as qb

    m = np.eye(4)
    m[:3, :3] = qb.to_matrix(qb.normalize(r)) * s
    m[:3, 3] = t
    return m


def _bvh_name(name: str | None, index: int, taken: set[str]) -> str:
    base = "_".join((name or "").replace("{", "_").replace("}", "_").split()) or f"node{index}"
    out, k = base, 1
    while out in taken:
        k += 1
        out = f"{base}_{k}"
    taken.add(out)
    return out


def _pick_animation(anims: list, which: str | None, src: Path) -> tuple[int, Any]:
    if not anims:
        raise CliError(f"{src}: the file has no animations")
    if which is None:
        return 0, anims[0]
    if which.lstrip("-").isdigit():
        i = int(which)
        if not 0 <= i < len(anims):
            raise CliError(f"{src}: --animation {i}: the file has {len(anims)} animation(s)")
        return i, anims[i]
    for i, a in enumerate(anims):
        if a.name == which:
            return i, a
    names = ", ".join(repr(a.name) for a in anims)
    raise CliError(f"{src}: no animation named {which!r} (the file has {names})")


def _fps_from_keys(channels: list) -> float:
    """The key rate of the densest channel (30 for single keys), at most ``_MAX_AUTO_FPS``.

    Evenly spaced keys give exactly ``(K - 1) / (t_last - t_first)``, so that the
    frames fall on the keys (a BVH exported at 1 / 0.0083333 fps comes back at
    that rate, not at 120); uneven keys give the median key rate, rounded to a
    whole number when within 1%.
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
    return min(best, _MAX_AUTO_FPS)


def _gltf_to_motion(src: Path, opts: dict, notes: list[str]):
    """A BVH Motion from one animation of a glTF file's node hierarchy."""
    import quatbatch as qb
    from quatbatch.io import bvh, gltf

    outside = bool(opts.get("allow_outside_paths"))
    index, anim = _pick_animation(gltf.load_animations(src, allow_outside_paths=outside),
                                  opts.get("animation"), src)  # fmt: skip
    nodes = gltf.load_nodes(src, allow_outside_paths=outside)
    by_node: dict[int, dict[str, Any]] = {}
    for ch in anim.channels:
        by_node.setdefault(ch.node, {})[ch.path] = ch
    moving = sorted(n for n, d in by_node.items() if "rotation" in d or "translation" in d)
    skins = [set(nd.skin) for nd in nodes if nd.skin]
    animated = sorted(set(moving).union(*[sk for sk in skins if sk.intersection(moving)]))
    if not moving:
        paths = sorted({ch.path for ch in anim.channels})
        raise CliError(
            f"{src}: animation {index} has no rotation or translation channels "
            f"(only {', '.join(paths)}): nothing a BVH file can hold"
        )

    def chain(n: int) -> list[int]:  # root first
        out = [n]
        while nodes[out[-1]].parent != -1:
            out.append(nodes[out[-1]].parent)
        return out[::-1]

    groups: dict[int, list[list[int]]] = {}
    for n in animated:
        c = chain(n)
        groups.setdefault(c[0], []).append(c)
    joint_set: set[int] = set()
    roots = []
    for chains in groups.values():
        depth = 0
        while all(len(c) > depth + 1 for c in chains) and len({c[depth + 1] for c in chains}) == 1:
            depth += 1
        roots.append(chains[0][depth])
        for c in chains:
            joint_set.update(c[depth:])
    children: dict[int, list[int]] = {}
    for i, nd in enumerate(nodes):
        children.setdefault(nd.parent, []).append(i)
    order: list[int] = []
    stack = sorted(roots, reverse=True)
    while stack:  # depth first, as BVH needs
        n = stack.pop()
        order.append(n)
        stack += [c for c in reversed(children.get(n, [])) if c in joint_set]
    pos_in = {n: k for k, n in enumerate(order)}
    taken: set[str] = set()
    names = [_bvh_name(nodes[n].name, n, taken) for n in order]
    parents = [-1 if n in roots else pos_in[nodes[n].parent] for n in order]

    used = [ch for n in order for ch in by_node.get(n, {}).values() if ch.path != "weights"]
    fps = opts.get("fps") or _fps_from_keys(used)
    t0 = min(float(ch.times[0]) for ch in used)
    t1 = max(float(ch.times[-1]) for ch in used)
    times = t0 + np.arange(frame_count(t1 - t0, fps, cover=True)) / fps
    first = np.asarray(used[0].times)
    if not opts.get("fps") and all(np.array_equal(ch.times, first) for ch in used):
        if first.shape == times.shape:  # evenly spaced shared keys: sample exactly at them
            times = first.astype(np.float64)
    nf, nj = times.shape[0], len(order)
    scale = float(opts.get("scale") or 1.0)
    rot = np.empty((nf, nj, 4))
    pos = np.empty((nf, nj, 3))
    rest_offsets = np.array([nodes[n].translation for n in order], dtype=np.float64)
    dropped_scale = []
    for k, n in enumerate(order):
        d = by_node.get(n, {})
        rest = nodes[n]
        r = d["rotation"].sample(times) if "rotation" in d else qb.normalize(rest.rotation)
        rot[:, k] = r
        pos[:, k] = d["translation"].sample(times) if "translation" in d else rest.translation
        s = d["scale"].sample(times) if "scale" in d else rest.scale
        if np.max(np.abs(np.asarray(s, dtype=np.float64) - 1.0)) > 1e-4:
            dropped_scale.append(names[k])
    es_parents: list[int] = []
    es_offsets: list[np.ndarray] = []
    for k, n in enumerate(order):
        for c in children.get(n, []):
            nd = nodes[c]
            if c not in joint_set and not children.get(c) and nd.mesh is None and nd.camera is None:
                es_parents.append(k)
                es_offsets.append(nd.translation)
    for k, n in enumerate(order):
        if parents[k] != -1 or nodes[n].parent == -1:
            continue
        m = np.eye(4)  # bake the ancestors' rest transforms into the root
        for a in chain(nodes[n].parent):
            nd = nodes[a]
            m = m @ _trs(nd.translation, nd.rotation, nd.scale)
        basis = m[:3, :3]
        s = np.linalg.norm(basis, axis=0)
        u, _, vt = np.linalg.svd(basis / s)
        ra = qb.from_matrix(u @ vt)
        if np.max(np.abs(s - 1.0)) > 1e-4:
            notes.append(f"the scale {np.round(s, 6).tolist()} above root {names[k]} is dropped")
        rot[:, k] = qb.multiply(ra, rot[:, k])
        pos[:, k] = m[:3, 3] + qb.rotate(ra, pos[:, k])
        rest_offsets[k] = m[:3, 3] + qb.rotate(ra, rest_offsets[k])
    pos *= scale
    rest_offsets *= scale
    offsets = pos[0].copy()  # a constant translation channel overrides the rest translation
    seq = opts.get("order") or "ZYX"
    chans = []
    for k in range(nj):
        moves = np.max(np.abs(pos[:, k] - offsets[k])) > 1e-6 * (1.0 + np.max(np.abs(offsets[k])))
        if parents[k] == -1 or moves:
            offsets[k] = rest_offsets[k]
        p = ["Xposition", "Yposition", "Zposition"] if parents[k] == -1 or moves else []
        chans.append(p + [f"{a}rotation" for a in seq])
    motion = bvh.Motion.from_rotations(
        names,
        parents,
        offsets,
        chans,
        1.0 / fps,
        rot,
        pos,
        end_site_parents=np.array(es_parents, dtype=np.int64),
        end_site_offsets=scale * np.array(es_offsets, dtype=np.float64).reshape(-1, 3),
    )
    if dropped_scale:
        notes.append(
            f"scale animation dropped (BVH has none): {', '.join(dropped_scale[:5])}"
            + (" ..." if len(dropped_scale) > 5 else "")
        )
    others = sorted(
        {ch.path for ch in anim.channels if ch.node not in joint_set or ch.path == "weights"}
    )
    if others:
        notes.append(f"not converted (outside the skeleton or no BVH channel): {', '.join(others)}")
    info = {
        "animation": index,
        "name": anim.name,
        "fps": fps,
        "root": ", ".join(names[k] for k in range(nj) if parents[k] == -1),
        "start": t0,
    }
    return motion, info


def _convert(src: Path, dst: Path, opts: dict) -> list[str]:
    from quatbatch.io import bvh, gltf

    a, b = _kind(src), _kind(dst)
    order = opts.get("order")
    outside = bool(opts.get("allow_outside_paths"))
    if a == "bvh" and b == "gltf":
        m = bvh.load(src)
        nodes, anim, st = _motion_to_scene(m, src.stem, scale=opts.get("scale") or 1.0)
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True),
                        quantize=opts.get("quantize"))  # fmt: skip
        return [
            f"{src} -> {dst}: {m.n_joints} joints (+{len(m.end_site_parents)} end sites), "
            f"{_fmt_int(m.n_frames)} frames at {_fmt_num(m.fps)} fps -> {st['rotation_channels']} "
            f"rotation + {st['translation_channels']} translation LINEAR channels"
        ]
    if a == "gltf" and b == "bvh":
        notes: list[str] = []
        motion, info = _gltf_to_motion(src, opts, notes)
        bvh.save(dst, motion)
        label = f' "{info["name"]}"' if info["name"] is not None else ""
        return [
            f"{src} -> {dst}: animation {info['animation']}{label}, {motion.n_joints} joints "
            f"under {info['root']} (+{len(motion.end_site_parents)} end sites), "
            f"{_fmt_int(motion.n_frames)} frames at {_fmt_num(info['fps'])} fps from "
            f"t = {info['start']:.4g} s, rotation order {motion.orders[0]}"
        ] + [f"  note: {n}" for n in notes]
    if a == "bvh" and b == "bvh":
        m = bvh.load(src)
        bvh.save(dst, m, order=order)
        back = bvh.load(dst)
        err = _max_angle_deg(back.rotations, m.rotations) if m.n_frames else 0.0
        olds = ", ".join(sorted(set(m.orders)))
        change = f"rotation order {olds} -> {order}" if order else f"rotation orders {olds} kept"
        return [
            f"{src} -> {dst}: {change}, {m.n_joints} joints x "
            f"{_fmt_int(m.n_frames)} frames; max rotation change {err:.2g} deg"
        ]
    anims = gltf.load_animations(src, allow_outside_paths=outside)
    gltf.save_animations(src, dst, anims, quantize=opts.get("quantize"),
                         allow_outside_paths=outside)  # fmt: skip
    n_ch = sum(len(x.channels) for x in anims)
    return [
        f"{src} -> {dst}: {_container(src)} -> {_container(dst)}, {len(anims)} animation(s), "
        f"{n_ch} channels" + (f", rotations as {opts['quantize']}" if opts.get("quantize") else "")
    ]


def _container(path: Path) -> str:
    return "GLB" if path.suffix.lower() == ".glb" else "glTF (JSON)"
