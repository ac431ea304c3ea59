"""The ``quatbatch`` command: inspect, resample, reduce and convert glTF and BVH animations.

Commands (``quatbatch COMMAND --help`` explains each, with an example):

* ``info FILE...``: a table per file (animations and channels, or joints),
  key counts, duration, frame rate, interpolation, rotation orders.
* ``resample FILE... --fps F -o OUT``: bake every channel to F frames per second.
* ``reduce FILE... --tolerance DEG -o OUT``: keyframe reduction of the rotation
  channels with an error bound, and the error measured afterwards.
* ``convert IN OUT``: BVH to glTF/GLB, glTF to BVH, BVH to BVH in another
  rotation order.
* ``bench``: the benchmark report (in a source checkout).
* ``demo``: the main job, on built-in data (see :mod:`quatbatch.demo`).

Inputs may be files, folders (searched recursively for ``*.gltf``, ``*.glb``,
``*.bvh``) and glob patterns. ``-o`` is a file for a single input file, a folder
otherwise (created when missing; files found in an input folder keep their
relative path under it). A file that fails is reported on stderr in one line
(``--debug`` adds the traceback) and the others go on; the exit status is 0
when every file succeeded, 1 when any failed, 2 for a usage error. Outputs are
written to a temporary name and renamed into place, so a failure never leaves
a partial file, and an existing output is only replaced with ``--force``.
``--jobs N`` spreads the files over N processes; a progress bar is drawn on
stderr for work that takes more than a moment when stderr is a terminal (or
always, with ``--progress``).

``resample``, ``reduce`` and ``convert`` can also spread the files over the
workers of a Dask cluster: ``--scheduler ADDRESS`` connects to a running one
(its workers must see the same files, by the same absolute paths, and have
quatbatch installed; ``--jobs`` is then ignored, with a note), ``--dask``
starts a local one for the run (``--jobs`` worker processes, default 2, one
thread each) and closes it at the end. Each file is one task running the same
per-file function as ``--jobs`` (inside a worker, every kernel runs its serial
twin: the workers are the parallelism), with the same outputs, progress,
reports and exit status. Dask's ``distributed`` package is an optional extra,
imported only when one of these options is given.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import glob
import multiprocessing
import os
import subprocess
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn, TextIO

import numpy as np

PROG = "quatbatch"
SUFFIXES = (".bvh", ".glb", ".gltf")
GLTF_SUFFIXES = (".glb", ".gltf")
#: Keys closer than this (in frames) to a whole number of frames count as whole.
_FRAME_SLACK = 1e-6
#: Largest frame rate picked from the keys of a glTF file for a BVH (``--fps`` overrides).
_MAX_AUTO_FPS = 240.0
#: Worker processes of the ``--dask`` cluster when ``--jobs`` is not given.
_DASK_WORKERS = 2
#: Seconds to wait for the ``--scheduler`` to answer.
_CONNECT_TIMEOUT = 10


class CliError(Exception):
    """A problem with the user's input or files, reported as one line (no traceback)."""


# --------------------------------------------------------------------------- small helpers


def _fmt_int(n: int) -> str:
    return f"{n:,}"


def _fmt_num(x: float, digits: int = 6) -> str:
    return f"{x:.{digits}g}"


def _fmt_seconds(x: float) -> str:
    return f"{x:.4g} s"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], indent: str = "  ") -> list[str]:
    """Plain text columns: text left-aligned, numbers right-aligned."""
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    numeric = [
        all(isinstance(r[i], (int, float, np.integer, np.floating)) for r in rows) and bool(rows)
        for i in range(len(header))
    ]
    out = []
    for r in cells:
        parts = [c.rjust(w) if num else c.ljust(w) for c, w, num in zip(r, widths, numeric)]
        out.append((indent + "  ".join(parts)).rstrip())
    return out


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix in GLTF_SUFFIXES:
        return "gltf"
    raise CliError(
        f"{path}: unknown format {suffix or '(no suffix)'!r} (expected .gltf, .glb or .bvh)"
    )


def _frames(t0: float, t1: float, fps: float) -> np.ndarray:
    """Key times at ``fps`` from ``t0``, the last one at ``t1`` (as :func:`quatbatch.resample`)."""
    count = int(np.floor((t1 - t0) * fps + _FRAME_SLACK)) + 1
    times = t0 + np.arange(count) / fps
    if (t1 - times[-1]) * fps < _FRAME_SLACK:
        times[-1] = t1
    else:
        times = np.append(times, t1)
    return times


def _uniform_frames(t0: float, t1: float, fps: float) -> np.ndarray:
    """Uniform frame times ``t0 + i / fps`` covering ``[t0, t1]`` (the last one may pass t1)."""
    count = int(np.ceil((t1 - t0) * fps - _FRAME_SLACK)) + 1
    return t0 + np.arange(max(count, 1)) / fps


def _max_angle_deg(p: np.ndarray, q: np.ndarray) -> float:
    import quatbatch as qb

    if p.size == 0:
        return 0.0
    return float(np.degrees(np.max(qb.angle_between(p, q))))


def _check_fps(fps: Any) -> float:
    if fps is None:
        raise CliError("--fps is required")
    if not (np.isfinite(fps) and fps > 0):
        raise CliError(f"--fps must be a positive number, got {fps}")
    return float(fps)


# --------------------------------------------------------------------------- BVH <-> glTF


def _motion_to_scene(motion: Any, name: str, *, scale: float = 1.0, tolerance: float | None = None):
    """glTF nodes and one animation for a BVH motion; with ``tolerance``, reduced rotation keys.

    Returns (nodes, animation, stats) where stats has the key counts and the
    measured error of the reduction (degrees).
    """
    import quatbatch as qb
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
            keep = qb.reduce_keys(times, rot, tolerance, degrees=True)
            back = qb.sample(times[keep], rot[keep], times)
            error = max(error, _max_angle_deg(back, rot))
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

    index, anim = _pick_animation(gltf.load_animations(src), opts.get("animation"), src)
    nodes = gltf.load_nodes(src)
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
    times = _uniform_frames(t0, t1, fps)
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


# --------------------------------------------------------------------------- the commands


def _info(src: Path, opts: dict) -> list[str]:
    if _kind(src) == "bvh":
        return _info_bvh(src)
    return _info_gltf(src)


def _info_bvh(src: Path) -> list[str]:
    from quatbatch.io import bvh

    m = bvh.load(src)
    counts: dict[str, int] = {}
    for o in m.orders:
        counts[o] = counts.get(o, 0) + 1
    orders = ", ".join(f"{o} x{c}" for o, c in counts.items())
    duration = (m.n_frames - 1) * m.frame_time if m.n_frames else 0.0
    lines = [
        f"{src}: BVH, {m.n_joints} joints, {len(m.end_site_parents)} end sites, "
        f"{_fmt_int(m.n_frames)} frames at {_fmt_num(m.fps)} fps (frame time "
        f"{_fmt_num(m.frame_time)} s), duration {_fmt_seconds(duration)}",
        f"  rotation orders: {orders} (intrinsic; channels {sum(map(len, m.channels))} per frame)",
    ]
    rows = []
    for j in range(m.n_joints):
        p = int(m.parents[j])
        chans = " ".join(c[0] + ("pos" if c.endswith("position") else "rot") for c in m.channels[j])
        rows.append([j, m.names[j], m.names[p] if p >= 0 else "-", len(m.channels[j]),
                     m.orders[j], chans or "-"])  # fmt: skip
    return lines + _table(["#", "joint", "parent", "channels", "order", "channel list"], rows)


def _info_gltf(src: Path) -> list[str]:
    from quatbatch.io import gltf

    anims = gltf.load_animations(src)
    nodes = gltf.load_nodes(src)
    kind = "GLB (binary glTF)" if src.read_bytes()[:4] == b"glTF" else "glTF (JSON)"
    n_ch = sum(len(a.channels) for a in anims)
    lines = [f"{src}: {kind}, {len(nodes)} nodes, {len(anims)} animation(s), {n_ch} channels"]
    for a, anim in enumerate(anims):
        if not anim.channels:
            lines.append(f"  animation {a} {anim.name or ''}: no channels")
            continue
        t0 = min(float(c.times[0]) for c in anim.channels)
        t1 = max(float(c.times[-1]) for c in anim.channels)
        kinds: dict[str, int] = {}
        for c in anim.channels:
            kinds[c.interpolation] = kinds.get(c.interpolation, 0) + 1
        title = f'"{anim.name}"' if anim.name is not None else "(unnamed)"
        lines.append(
            f"  animation {a} {title}: {len(anim.channels)} channels, "
            f"{_fmt_int(sum(len(c.times) for c in anim.channels))} keys, {t0:.4g} to {t1:.4g} s "
            f"(duration {_fmt_seconds(t1 - t0)}), "
            + ", ".join(f"{k} x{v}" for k, v in kinds.items())
        )
        rows = []
        for c in anim.channels:
            t = np.asarray(c.times, dtype=np.float64)
            if t.shape[0] > 1:
                d = np.diff(t)
                rate = 1.0 / float(np.mean(d))
                uniform = float(np.max(np.abs(d - d.mean()))) <= 1e-3 * float(d.mean())
                fps = f"{rate:.4g}" if uniform else f"~{rate:.3g} (uneven)"
            else:
                fps = "-"
            name = c.node_name if c.node_name is not None else "-"
            rows.append([c.node, name, c.path, c.interpolation, len(t),
                         f"{t[0]:.4g}", f"{t[-1]:.4g}", fps])  # fmt: skip
        lines += _table(
            ["node", "name", "path", "interpolation", "keys", "start", "end", "keys/s"],
            rows,
            indent="    ",
        )
    return lines


def _resample(src: Path, dst: Path, opts: dict) -> list[str]:
    fps = _check_fps(opts.get("fps"))
    if _kind(src) == "bvh":
        return _resample_bvh(src, dst, fps)
    from quatbatch.io import gltf

    anims = gltf.load_animations(src)
    if not anims:
        raise CliError(f"{src}: the file has no animations to resample")
    before = after = 0
    changed: dict[str, int] = {}
    out = []
    for anim in anims:
        channels = []
        for ch in anim.channels:
            before += len(ch.times)
            t = np.asarray(ch.times, dtype=np.float64)
            if t.shape[0] < 2:
                channels.append(ch)
                after += 1
                continue
            new_t = _frames(float(t[0]), float(t[-1]), fps)
            interp = "STEP" if ch.interpolation == "STEP" else "LINEAR"
            if ch.interpolation != interp:
                changed[ch.interpolation] = changed.get(ch.interpolation, 0) + 1
            channels.append(
                gltf.Channel(ch.node, ch.node_name, ch.path, interp, new_t, ch.sample(new_t))
            )
            after += len(new_t)
        out.append(gltf.Animation(anim.name, channels))
    gltf.save_animations(src, dst, out, quantize=opts.get("quantize"))
    n_ch = sum(len(a.channels) for a in out)
    note = "".join(f", {v} {k} sampled and now LINEAR" for k, v in changed.items())
    return [
        f"{src} -> {dst}: resampled to {_fmt_num(fps)} fps: {len(out)} animation(s), {n_ch} "
        f"channels, keys {_fmt_int(before)} -> {_fmt_int(after)}{note}"
    ]


def _resample_bvh(src: Path, dst: Path, fps: float) -> list[str]:
    import quatbatch as qb
    from quatbatch.io import bvh

    m = bvh.load(src)
    if m.n_frames < 2:
        raise CliError(f"{src}: {m.n_frames} frame(s): nothing to resample")
    old_t = np.arange(m.n_frames) * m.frame_time
    duration = float(old_t[-1])
    count = int(np.floor(duration * fps + _FRAME_SLACK)) + 1
    new_t = np.arange(count) / fps
    rot = qb.sample(old_t, m.rotations, new_t)  # slerp per segment
    u = np.clip(new_t / m.frame_time, 0.0, m.n_frames - 1)
    i = np.minimum(np.floor(u).astype(np.intp), m.n_frames - 2)
    w = (u - i)[:, None, None]
    pos = (1.0 - w) * m.positions[i] + w * m.positions[i + 1]
    out = bvh.Motion.from_rotations(
        m.names, m.parents, m.offsets, m.channels, 1.0 / fps, rot, pos,
        m.end_site_parents, m.end_site_offsets,
    )  # fmt: skip
    bvh.save(dst, out)
    return [
        f"{src} -> {dst}: {_fmt_int(m.n_frames)} frames at {_fmt_num(m.fps)} fps -> "
        f"{_fmt_int(out.n_frames)} frames at {_fmt_num(fps)} fps (rotations by slerp, positions "
        f"linearly), {_fmt_seconds(float(new_t[-1]))} of {_fmt_seconds(duration)}"
    ]


def _reduce(src: Path, dst: Path, opts: dict) -> list[str]:
    import quatbatch as qb
    from quatbatch.io import bvh, gltf

    tol = opts["tolerance"]
    if not (np.isfinite(tol) and tol >= 0):
        raise CliError(f"--tolerance must be a number of degrees >= 0, got {tol}")
    if _kind(src) == "bvh":
        m = bvh.load(src)
        nodes, anim, st = _motion_to_scene(m, src.stem, scale=opts.get("scale") or 1.0,
                                           tolerance=tol)  # fmt: skip
        gltf.save_scene(dst, nodes, [anim], bones=opts.get("bones", True),
                        quantize=opts.get("quantize"))  # fmt: skip
        return [
            f"{src} -> {dst}: BVH {m.n_joints} joints x {_fmt_int(m.n_frames)} frames -> glTF; "
            f"rotation keys {_fmt_int(st['keys_before'])} -> {_fmt_int(st['keys_after'])} "
            f"({100.0 * st['keys_after'] / max(st['keys_before'], 1):.1f}%) in "
            f"{st['rotation_channels']} LINEAR channels at {_fmt_num(tol)} deg; measured max "
            f"error {st['error']:.4g} deg (the kept keys resampled at every frame); "
            f"{st['translation_channels']} translation channel(s) keep every frame"
        ]
    anims = gltf.load_animations(src)
    if not anims:
        raise CliError(f"{src}: the file has no animations")
    before = after = reduced = 0
    error = 0.0
    kept: dict[str, int] = {}
    out = []
    for anim in anims:
        channels = []
        for ch in anim.channels:
            if ch.path != "rotation" or ch.interpolation != "LINEAR" or len(ch.times) < 3:
                label = ch.path if ch.path != "rotation" else f"{ch.interpolation} rotation"
                if ch.path == "rotation" and ch.interpolation == "LINEAR":
                    label = "short rotation"
                kept[label] = kept.get(label, 0) + 1
                channels.append(ch)
                continue
            t = np.asarray(ch.times, dtype=np.float64)
            v = np.asarray(ch.values, dtype=np.float64)
            idx = qb.reduce_keys(ch.times, ch.values, tol, degrees=True)
            back = qb.sample(t[idx], v[idx], t)
            error = max(error, _max_angle_deg(back, qb.normalize(v)))
            before += len(t)
            after += len(idx)
            reduced += 1
            channels.append(gltf.Channel(ch.node, ch.node_name, ch.path, "LINEAR",
                                         ch.times[idx], ch.values[idx]))  # fmt: skip
        out.append(gltf.Animation(anim.name, channels))
    gltf.save_animations(src, dst, out, quantize=opts.get("quantize"))
    left = ", ".join(f"{v} {k}" for k, v in kept.items())
    return [
        f"{src} -> {dst}: rotation keys {_fmt_int(before)} -> {_fmt_int(after)}"
        + (f" ({100.0 * after / before:.1f}%)" if before else "")
        + f" in {reduced} LINEAR rotation channel(s) at {_fmt_num(tol)} deg; measured max error "
        f"{error:.4g} deg (the kept keys resampled at every original key time)"
        + (f"; unchanged: {left} channel(s)" if left else "")
    ]


def _convert(src: Path, dst: Path, opts: dict) -> list[str]:
    from quatbatch.io import bvh, gltf

    a, b = _kind(src), _kind(dst)
    order = opts.get("order")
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
        if order is None:
            raise CliError(f"{src} -> {dst}: BVH to BVH changes the rotation order: give --order")
        m = bvh.load(src)
        bvh.save(dst, m, order=order)
        back = bvh.load(dst)
        err = _max_angle_deg(back.rotations, m.rotations) if m.n_frames else 0.0
        olds = ", ".join(sorted(set(m.orders)))
        return [
            f"{src} -> {dst}: rotation order {olds} -> {order}, {m.n_joints} joints x "
            f"{_fmt_int(m.n_frames)} frames; max rotation change {err:.2g} deg"
        ]
    raise CliError(f"{src} -> {dst}: glTF to glTF is not a conversion (use resample or reduce)")


_COMMANDS: dict[str, Callable[..., list[str]]] = {
    "resample": _resample,
    "reduce": _reduce,
    "convert": _convert,
}


# --------------------------------------------------------------------------- running tasks


@dataclass
class Task:
    command: str
    src: str
    dst: str | None
    options: dict


@dataclass
class Result:
    src: str
    lines: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    trace: str | None = None


def _one_line(exc: BaseException, src: str) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        name = exc.filename if exc.filename is not None else src
        msg = f"{name}: {exc.strerror}" if name else exc.strerror
    elif isinstance(exc, ImportError):
        msg = str(exc)
    else:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        if not isinstance(exc, (CliError, ValueError, TypeError)):
            msg = f"{type(exc).__name__}: {msg}"
    if src not in msg:
        msg = f"{src}: {msg}"
    return msg


def _execute(task: Task) -> Result:
    """Run one task; never raises (for the process pool): failures go into the result."""
    res = Result(task.src)
    src = Path(task.src)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if task.command == "info":
                res.lines = _info(src, task.options)
            else:
                t0 = time.perf_counter()
                res.lines = _COMMANDS[task.command](src, Path(str(task.dst)), task.options)
                if res.lines:
                    res.lines[0] += f" ({time.perf_counter() - t0:.2f} s)"
        res.warnings = [" ".join(str(w.message).split()) for w in caught]
    except Exception as exc:
        res.error = _one_line(exc, task.src)
        res.trace = traceback.format_exc()
    return res


def _execute_on_worker(task: Task) -> Result:
    """:func:`_execute` in a Dask worker: serial kernel twins (the workers are the parallelism).

    A worker may run several tasks at once in threads, and Numba's ``prange``
    threads on top of them would oversubscribe the cores (and the
    ``workqueue`` threading layer does not allow parallel kernels launched
    from several threads at once). The twins compute each row alike.
    """
    from quatbatch import _jit

    with _jit.serial_only():
        return _execute(task)


def _distributed(option: str) -> Any:
    """The ``distributed`` module, or a one-line CliError saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise CliError(
            f"{option} needs Dask's distributed scheduler, which is not installed: "
            'install quatbatch[dask] (or pip install "dask[distributed]")'
        ) from None
    return distributed


def _check_address(address: str) -> None:
    """A CliError for an address no scheduler can have (a Client built on one hangs at exit)."""
    from distributed.comm import parse_address, registry

    try:
        scheme, loc = parse_address(address)
        backend = registry.get_backend(scheme)
        with contextlib.suppress(NotImplementedError):  # inproc:// has no host and port
            backend.get_address_host_port(loc)
    except ValueError as exc:
        raise CliError(
            f"--scheduler {address}: not a scheduler address ({' '.join(str(exc).split())}; "
            "expected e.g. tcp://HOST:8786)"
        ) from None


@contextlib.contextmanager
def _dask_client(args: argparse.Namespace) -> Iterator[Callable[[int], Any] | None]:
    """For ``--scheduler`` / ``--dask``: ``client(n_files)`` gives a ``distributed.Client``.

    None without these options. ``--scheduler`` connects at once (a bad address
    fails before any output folder is made). ``--dask`` starts its LocalCluster
    on the first call, with ``--jobs`` (default 2) single-threaded worker
    processes but no more than the files; the cluster is closed when the block
    ends, on success, error or interrupt alike.
    """
    scheduler = getattr(args, "scheduler", None)
    if scheduler is None and not getattr(args, "dask", False):
        yield None
        return
    distributed = _distributed("--scheduler" if scheduler is not None else "--dask")
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            _check_address(scheduler)
            try:
                client = distributed.Client(
                    scheduler, timeout=_CONNECT_TIMEOUT, set_as_default=False
                )
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                why = " ".join(str(exc).split()) or type(exc).__name__
                raise CliError(f"--scheduler {scheduler}: cannot connect ({why})") from None
            stack.enter_context(client)
            if not client.scheduler_info().get("workers"):
                print(
                    f"{PROG}: note: the scheduler at {scheduler} has no workers yet: "
                    "the files wait for some",
                    file=sys.stderr,
                )
            yield lambda n_files: client
            return
        started: list[Any] = []

        def local(n_files: int) -> Any:
            if not started:
                jobs = _DASK_WORKERS if args.jobs is None else args.jobs
                n = min(jobs if jobs > 0 else (os.cpu_count() or 1), max(n_files, 1))
                cluster = stack.enter_context(
                    distributed.LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0"
                    )
                )
                started.append(
                    stack.enter_context(distributed.Client(cluster, set_as_default=False))
                )
            return started[0]

        yield local


def _absolute(task: Task, cwd: str) -> tuple[Task, list[tuple[str, str]]]:
    """The task with absolute paths (a worker's working folder may differ), and the way back."""
    back = []
    paths = []
    for p in (task.src, task.dst):
        if p is None or os.path.isabs(p):
            paths.append(p)
            continue
        full = str(Path(cwd, p))
        back.append((full, p))
        paths.append(full)
    back.sort(key=lambda pair: -len(pair[0]))  # a path that contains another goes first
    return Task(task.command, paths[0], paths[1], task.options), back


def _relabel(res: Result, src: str, back: list[tuple[str, str]]) -> Result:
    """The result with the paths as the user gave them (as :func:`_execute` here prints them)."""

    def text(s: str) -> str:
        for full, given in back:
            s = s.replace(full, given)
        return s

    return Result(
        src,
        lines=[text(x) for x in res.lines],
        warnings=[text(x) for x in res.warnings],
        error=None if res.error is None else text(res.error),
        trace=None if res.trace is None else text(res.trace),
    )


def _run_dask(
    client: Any,
    tasks: list[tuple[int, Task]],
    items: list[Task | Result],
    results: dict[int, Result],
    flush: Callable[[], None],
) -> None:
    """One Dask task per file; each result goes through ``flush`` as it completes."""
    import distributed

    cwd = os.getcwd()
    token = os.urandom(4).hex()
    futures = {}
    for i, t in tasks:
        job, back = _absolute(t, cwd)
        fut = client.submit(
            _execute_on_worker, job, key=f"quatbatch-{t.command}-{i}-{token}", pure=False
        )
        futures[fut] = (i, back)
    try:
        for fut in distributed.as_completed(list(futures), loop=client.loop):
            i, back = futures[fut]
            try:
                res = fut.result()
            except distributed.KilledWorker:
                error = f"{items[i].src}: the Dask worker running it died (see the workers' logs)"
                res = Result(items[i].src, error=error, trace=traceback.format_exc())
            except Exception as exc:  # the task could not run (a worker without quatbatch...)
                res = Result(items[i].src, error=_one_line(exc, items[i].src))
            results[i] = _relabel(res, items[i].src, back)
            flush()
    except BaseException:  # an interrupt: nothing left queued on a shared cluster
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        raise


class Progress:
    """A one-line progress bar on a stream (stderr), shown after half a second or when forced."""

    def __init__(self, total: int, force: bool = False, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total = total
        self.force = force
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = (force or self.tty) and total > 0
        self.start = time.monotonic()
        self.shown = False
        self.done = 0

    def update(self, done: int, label: str = "") -> None:
        self.done = done
        if not self.enabled:
            return
        if not self.force and time.monotonic() - self.start < 0.5:
            return
        width = 24
        filled = int(width * done / self.total)
        bar = "#" * filled + "-" * (width - filled)
        text = f"\r{PROG} [{bar}] {done}/{self.total} {label[-40:]}"
        self.stream.write(text + ("\x1b[K" if self.tty else ""))
        self.stream.flush()
        self.shown = True

    def clear(self) -> None:
        if self.shown and self.tty:
            self.stream.write("\r\x1b[K")
            self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\r\x1b[K" if self.tty else "\n")
            self.stream.flush()
            self.shown = False


def _run(
    items: list[Task | Result],
    args: argparse.Namespace,
    dask: Callable[[int], Any] | None = None,
) -> int:
    """Run the tasks (in processes with --jobs; on Dask workers with ``dask``, see _dask_client).

    The results are printed in input order; returns the exit status.
    """
    jobs = 1 if args.jobs is None else args.jobs
    jobs = jobs if jobs > 0 else (os.cpu_count() or 1)
    tasks = [(i, it) for i, it in enumerate(items) if isinstance(it, Task)]
    results: dict[int, Result] = {i: it for i, it in enumerate(items) if isinstance(it, Result)}
    progress = Progress(len(items), force=args.progress)
    printed = 0
    failed = 0

    def flush() -> None:
        nonlocal printed, failed
        while printed in results:
            res = results[printed]
            progress.clear()
            for line in res.lines:
                print(line, flush=True)
            for w in res.warnings:
                print(f"{PROG}: warning: {w}", file=sys.stderr)
            if res.error is not None:
                failed += 1
                if args.debug and res.trace:
                    sys.stderr.write(res.trace)
                print(f"{PROG}: error: {res.error}", file=sys.stderr, flush=True)
            printed += 1
        progress.update(len(results), items[printed - 1].src if printed else "")

    flush()
    if dask is not None and tasks:
        _run_dask(dask(len(tasks)), tasks, items, results, flush)
    elif jobs > 1 and len(tasks) > 1:
        ctx = multiprocessing.get_context("spawn")  # fork is unsafe after threads/JIT
        with concurrent.futures.ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=ctx) as pool:
            futures = {pool.submit(_execute, t): i for i, t in tasks}
            for fut in concurrent.futures.as_completed(futures):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except Exception as exc:  # a worker died
                    results[i] = Result(items[i].src, error=_one_line(exc, items[i].src))
                flush()
    else:
        for i, t in tasks:
            progress.update(len(results), t.src)
            results[i] = _execute(t)
            flush()
    progress.close()
    if len(items) > 1:
        ok = len(items) - failed
        print(f"{PROG}: {len(items)} files: {ok} done, {failed} failed", file=sys.stderr)
    return 1 if failed else 0


# --------------------------------------------------------------------------- inputs and outputs


def _expand(patterns: Sequence[str]) -> list[tuple[Path, Path | None] | Result]:
    """Files from paths, folders (recursive) and globs; a Result for each pattern that fails.

    Each file comes with the folder it was found in (None for a file named
    directly), so that outputs can keep the relative layout.
    """
    out: list[tuple[Path, Path | None] | Result] = []
    seen: set[Path] = set()

    def add(f: Path, base: Path | None) -> None:
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            out.append((f, base))

    def folder(d: Path) -> int:
        files = sorted(f for f in d.rglob("*") if f.suffix.lower() in SUFFIXES and f.is_file())
        for f in files:
            add(f, d)
        return len(files)

    for pat in patterns:
        p = Path(pat)
        if p.is_dir():
            if not folder(p):
                out.append(Result(pat, error=f"{pat}: no .gltf, .glb or .bvh file in this folder"))
        elif p.exists():
            add(p, None)
        elif glob.has_magic(pat):
            matches = sorted(glob.glob(pat, recursive=True))
            found = 0
            for m in matches:
                mp = Path(m)
                if mp.is_dir():
                    found += folder(mp)
                elif mp.suffix.lower() in SUFFIXES:
                    add(mp, None)
                    found += 1
            if not found:
                out.append(Result(pat, error=f"{pat}: no .gltf, .glb or .bvh file matches"))
        else:
            out.append(Result(pat, error=f"{pat}: no such file or folder"))
    return out


def _plan(
    command: str,
    inputs: list[tuple[Path, Path | None] | Result],
    output: str,
    suffix_for: Callable[[Path, str | None], str],
    options: dict,
    force: bool,
) -> list[Task | Result]:
    """Pair each input with its output path; per-file problems become failed Results."""
    files = [x for x in inputs if not isinstance(x, Result)]
    out = Path(output)
    if not files:  # nothing to write: only the failures to report
        return list(inputs)
    single = len(inputs) == 1 and files[0][1] is None
    to_file = single and not out.is_dir() and out.suffix.lower() in SUFFIXES
    if not to_file and out.exists() and not out.is_dir():
        raise CliError(f"-o {output}: not a folder (several inputs need an output folder)")
    if not to_file and out.suffix.lower() in SUFFIXES and not out.exists():
        raise CliError(
            f"-o {output}: with several inputs (or a folder) -o must be a folder, not a "
            f"{out.suffix} file"
        )
    items: list[Task | Result] = []
    targets: dict[Path, str] = {}
    for x in inputs:
        if isinstance(x, Result):
            items.append(x)
            continue
        src, base = x
        try:
            if to_file:
                suffix = suffix_for(src, out.suffix.lower())
                dst = out
            else:
                suffix = suffix_for(src, None)
                rel = src.relative_to(base) if base is not None else Path(src.name)
                dst = out / rel.with_suffix(suffix)
            key = dst.resolve()
            if key == src.resolve():
                raise CliError(f"{src}: the output is the input file itself")
            if key in targets:
                raise CliError(f"{src}: the output {dst} is also that of {targets[key]}")
            if dst.exists() and not force:
                raise CliError(f"{dst} exists (use --force to replace it)")
            targets[key] = str(src)
            dst.parent.mkdir(parents=True, exist_ok=True)
            items.append(Task(command, str(src), str(dst), options))
        except CliError as exc:
            items.append(Result(str(src), error=str(exc)))
        except OSError as exc:
            items.append(Result(str(src), error=_one_line(exc, str(src))))
    return items


def _suffix_same(src: Path, requested: str | None) -> str:
    kind = _kind(src)
    suffix = src.suffix.lower()
    if requested is not None and _kind(Path("x" + requested)) != kind:
        raise CliError(f"{src}: resample keeps the format ({suffix}); use convert to change it")
    if requested is not None and kind == "gltf" and requested != suffix:
        raise CliError(f"{src}: a {suffix} file resamples to a {suffix} file, not {requested}")
    return suffix


def _suffix_reduce(src: Path, requested: str | None) -> str:
    kind = _kind(src)
    if kind == "gltf":
        return _suffix_same(src, requested)
    if requested == ".bvh":
        raise CliError(
            f"{src}: a BVH file stores every frame at one fixed rate, so reduced keys cannot "
            "be written as BVH; give -o a .glb or .gltf file (or a folder: .glb)"
        )
    return requested or ".glb"


def _suffix_convert(to: str | None, order: str | None) -> Callable[[Path, str | None], str]:
    def suffix(src: Path, requested: str | None) -> str:
        kind = _kind(src)
        want = requested or (f".{to}" if to else None)
        if want is None:
            want = ".bvh" if kind == "gltf" or order else ".glb"
        if kind == "gltf" and want != ".bvh":
            raise CliError(f"{src}: a glTF file converts to .bvh, not {want}")
        return want

    return suffix


# --------------------------------------------------------------------------- argument parsing


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``quatbatch CMD: error: ... (see --help)``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def _order(text: str) -> str:
    s = text.upper()
    if len(s) != 3 or any(a not in "XYZ" for a in s) or s[0] == s[1] or s[1] == s[2]:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a rotation order (three of X, Y, Z, consecutive axes different, "
            "such as ZYX or ZXY)"
        )
    return s


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (np.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return x


def _nonnegative(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (np.isfinite(x) and x >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number >= 0")
    return x


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``quatbatch`` command (one sub-parser per command)."""
    from quatbatch import __version__, demo

    parser = _Parser(
        prog=PROG,
        description="Batch quaternion tools for animation files (glTF 2.0 and BVH).",
        formatter_class=_Formatter,
        epilog="examples:\n"
        "  quatbatch info walk.bvh scenes/\n"
        "  quatbatch resample walk.bvh --fps 30 -o walk30.bvh\n"
        "  quatbatch reduce anims/ --tolerance 0.5 -o reduced/ --jobs 2\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --scheduler tcp://10.0.0.5:8786\n"
        "  quatbatch convert walk.bvh walk.glb\n"
        "  quatbatch demo\n"
        "run 'quatbatch COMMAND --help' for the options of each command",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="print tracebacks on errors")
    batch = argparse.ArgumentParser(add_help=False, parents=[common])
    batch.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=None,
        metavar="N",
        help="spread the files over N processes (0: one per CPU; default 1)",
    )
    batch.add_argument(
        "--progress",
        action="store_true",
        help="draw the progress bar on stderr even when it is not a terminal",
    )
    writes = argparse.ArgumentParser(add_help=False, parents=[batch])
    writes.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="output file (one input file) or folder (several, or a folder)",
    )
    writes.add_argument("--force", "-f", action="store_true", help="replace existing outputs")
    cluster = argparse.ArgumentParser(add_help=False)
    where = cluster.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="spread the files over the workers of the running Dask cluster at ADDRESS "
        "(e.g. tcp://10.0.0.5:8786); the workers must see the files at the same absolute "
        "paths and have quatbatch installed; --jobs is ignored (with a note)",
    )
    where.add_argument(
        "--dask",
        action="store_true",
        help="spread the files over a local Dask cluster started for the run: --jobs "
        "worker processes (default 2) of one thread each, closed at the end",
    )
    gltf_out = argparse.ArgumentParser(add_help=False)
    gltf_out.add_argument(
        "--quantize",
        choices=["int16", "int8"],
        help="store glTF rotation keys as normalized integers",
    )
    scene = argparse.ArgumentParser(add_help=False)
    scene.add_argument(
        "--no-bones",
        dest="bones",
        action="store_false",
        help="BVH to glTF: no stick-figure bone meshes, only the nodes",
    )
    scene.add_argument("--scale", type=_positive, default=1.0, metavar="S",
                       help="multiply offsets and positions by S (e.g. 0.01 for a BVH in cm to "
                            "a glTF in m); default 1")  # fmt: skip

    def add(name: str, help: str, epilog: str, parents: list) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, epilog=epilog,
                              parents=parents, formatter_class=_Formatter)  # fmt: skip

    p = add("info", "Describe animation files: channels or joints, keys, duration, fps, orders.",
            "examples:\n  quatbatch info walk.bvh\n  quatbatch info scenes/ 'more/*.glb'",
            [batch])  # fmt: skip
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")

    p = add(
        "resample",
        "Bake every channel to a uniform frame rate.",
        "glTF: every channel is sampled at FPS (from its first key, with its last key kept),\n"
        "cubic splines sampled exactly, and becomes LINEAR (STEP channels stay STEP).\n"
        "BVH: rotations resampled by slerp, positions linearly, written with the new\n"
        "frame time (the clip ends at the last whole frame).\n\n"
        "examples:\n  quatbatch resample walk.bvh --fps 30 -o walk30.bvh\n"
        "  quatbatch resample scenes/ --fps 60 -o baked/ --jobs 2\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --dask --jobs 4\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --scheduler tcp://10.0.0.5:8786",
        [writes, gltf_out, cluster],
    )
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")
    p.add_argument("--fps", type=_positive, required=True, help="frames per second")

    p = add(
        "reduce",
        "Keyframe reduction of rotation channels within an angle tolerance.",
        "glTF: each LINEAR rotation channel keeps the fewest keys (greedy) such that\n"
        "slerp through them stays within the tolerance at every original key; other\n"
        "channels are copied. BVH stores every frame at a fixed rate, so a reduced BVH is\n"
        "written as glTF (.glb by default; -o x.bvh is an error). The report gives the keys\n"
        "before and after and the max error measured by resampling the kept keys at\n"
        "every original key time.\n\n"
        "examples:\n  quatbatch reduce walk.glb --tolerance 0.5 -o walk-reduced.glb\n"
        "  quatbatch reduce walk.bvh --tolerance 0.25 -o walk.glb\n"
        "  quatbatch reduce mocap/ --tolerance 0.5 -o reduced/ --dask",
        [writes, gltf_out, scene, cluster],
    )
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")
    p.add_argument("--tolerance", "-t", type=_nonnegative, required=True, metavar="DEG",
                   help="largest rotation error allowed, in degrees")  # fmt: skip

    p = add(
        "convert",
        "Convert BVH to glTF/GLB, glTF to BVH, or BVH to BVH in another rotation order.",
        "BVH -> glTF: one node per joint (translation = OFFSET), a LINEAR rotation\n"
        "channel per joint and a translation channel for the root, bone meshes so any\n"
        "viewer shows the skeleton. glTF -> BVH: the animated nodes (with the joints of\n"
        "their skins) and their ancestors up to a common root, whose own ancestors'\n"
        "transforms are baked into it, sampled at a uniform rate (--fps, or the key rate\n"
        "of the file), rotation order --order (default ZYX). BVH -> BVH needs --order.\n\n"
        "examples:\n  quatbatch convert walk.bvh walk.glb\n"
        "  quatbatch convert CesiumMan.glb cesium.bvh --order ZXY\n"
        "  quatbatch convert walk.bvh walk_zxy.bvh --order ZXY\n"
        "  quatbatch convert mocap/ -o gltf/ --to glb --jobs 2\n"
        "  quatbatch convert mocap/ -o gltf/ --scheduler tcp://10.0.0.5:8786",
        [batch, gltf_out, scene, cluster],
    )
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="IN",
        help="input files (folders, globs); the last is OUT unless -o is given",
    )
    p.add_argument("-o", "--output", metavar="OUT", help="output file or folder")
    p.add_argument("--force", "-f", action="store_true", help="replace existing outputs")
    p.add_argument("--to", choices=["glb", "gltf", "bvh"], help="output format for a folder")
    p.add_argument("--order", type=_order, help="BVH rotation order to write, e.g. ZXY")
    p.add_argument("--fps", type=_positive, help="glTF -> BVH: frame rate (default: the keys')")
    p.add_argument(
        "--animation",
        metavar="N|NAME",
        help="glTF -> BVH: which animation (index or name; default 0)",
    )

    p = add("bench", "Run the benchmark report (a source checkout's benchmarks/).",
            "Arguments after 'bench' go to python -m benchmarks.report.\n\n"
            "examples:\n  quatbatch bench\n  quatbatch bench --full\n  quatbatch bench -- --help",
            [common])  # fmt: skip

    p = add("demo", "The main job: a procedural walk, converted, resampled, reduced, written.",
            "examples:\n  quatbatch demo\n  quatbatch demo --out /tmp/demo --minutes 0.5",
            [common])  # fmt: skip
    demo.add_arguments(p)
    return parser


def _benchmarks_root() -> Path | None:
    """The source checkout holding ``benchmarks/report.py`` next to the package, if any."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "benchmarks" / "report.py").is_file() else None


def _bench(extra: list[str]) -> int:
    root = _benchmarks_root()
    if root is None:
        raise CliError(
            "the benchmarks are not installed with the package: they live in benchmarks/ of "
            "a source checkout (git clone, then run 'quatbatch bench' or "
            "'python -m benchmarks.report' there)"
        )
    if extra[:1] == ["--"]:
        extra = extra[1:]
    return subprocess.call([sys.executable, "-m", "benchmarks.report", *extra], cwd=root)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 1 a file failed, 2 usage)."""
    parser = build_parser()
    args, extra = parser.parse_known_args(list(sys.argv[1:] if argv is None else argv))
    if args.command is None:
        parser.print_help()
        return 2
    if extra and args.command != "bench":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        if args.command == "bench":
            return _bench(extra)
        if args.command == "demo":
            from quatbatch import demo

            return demo.run(args)
        if args.command == "info":
            items: list[Task | Result] = [
                x if isinstance(x, Result) else Task("info", str(x[0]), None, {})
                for x in _expand(args.inputs)
            ]
            return _run(items, args)
        inputs = list(args.inputs)
        output = args.output
        if args.command == "convert" and output is None:
            if len(inputs) < 2:
                raise CliError("convert needs an output: convert IN OUT (or -o OUT)")
            output = inputs.pop()
        if args.scheduler is not None and args.jobs is not None:
            print(
                f"{PROG}: note: --jobs is ignored with --scheduler (the cluster's workers "
                "set the parallelism)",
                file=sys.stderr,
            )
        options: dict[str, Any] = {
            k: getattr(args, k, None)
            for k in ("fps", "tolerance", "order", "animation", "quantize", "scale", "bones")
        }
        if args.command == "resample":
            suffix = _suffix_same
        elif args.command == "reduce":
            suffix = _suffix_reduce
        else:
            suffix = _suffix_convert(args.to, args.order)
        with _dask_client(args) as dask:
            items = _plan(args.command, _expand(inputs), output, suffix, options, args.force)
            return _run(items, args, dask)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:
        if getattr(args, "debug", False):
            traceback.print_exc()
        print(f"{PROG}: error: {_one_line(exc, '')}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
