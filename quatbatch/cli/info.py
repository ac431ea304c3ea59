"""``quatbatch info``: a table per file (animations and channels, or joints)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from quatbatch.cli import _options
from quatbatch.cli._batch import describe_each
from quatbatch.cli._common import fmt_int, fmt_num, fmt_seconds, kind, table

HELP = "Describe animation files: channels or joints, keys, duration, fps, orders."
EPILOG = "examples:\n  quatbatch info walk.bvh\n  quatbatch info scenes/ 'more/*.glb'"
OPTIONS = (_options.batch,)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``quatbatch info`` besides :data:`OPTIONS`."""
    parser.add_argument("inputs", nargs="+", metavar="FILE", help=_options.INPUTS_HELP)


def run(args: argparse.Namespace) -> int:
    """Describe every input; the exit status."""
    return describe_each(args, describe_file)


def describe_file(src: Path, dst: Path | None, opts: dict[str, Any]) -> list[str]:
    """The report lines for one file (``dst`` is unused: info writes nothing)."""
    if kind(src) == "bvh":
        return _info_bvh(src)
    return _info_gltf(src, bool(opts.get("allow_outside_paths")))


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
        f"{fmt_int(m.n_frames)} frames at {fmt_num(m.fps)} fps (frame time "
        f"{fmt_num(m.frame_time)} s), duration {fmt_seconds(duration)}",
        f"  rotation orders: {orders} (intrinsic; channels {sum(map(len, m.channels))} per frame)",
    ]
    rows = []
    for j in range(m.n_joints):
        p = int(m.parents[j])
        chans = " ".join(c[0] + ("pos" if c.endswith("position") else "rot") for c in m.channels[j])
        rows.append([j, m.names[j], m.names[p] if p >= 0 else "-", len(m.channels[j]),
                     m.orders[j], chans or "-"])  # fmt: skip
    return lines + table(["#", "joint", "parent", "channels", "order", "channel list"], rows)


def _info_gltf(src: Path, outside: bool = False) -> list[str]:
    from quatbatch.io import gltf

    anims = gltf.load_animations(src, allow_outside_paths=outside)
    nodes = gltf.load_nodes(src, allow_outside_paths=outside)
    container = "GLB (binary glTF)" if src.read_bytes()[:4] == b"glTF" else "glTF (JSON)"
    n_ch = sum(len(a.channels) for a in anims)
    lines = [f"{src}: {container}, {len(nodes)} nodes, {len(anims)} animation(s), {n_ch} channels"]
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
            f"{fmt_int(sum(len(c.times) for c in anim.channels))} keys, {t0:.4g} to {t1:.4g} s "
            f"(duration {fmt_seconds(t1 - t0)}), "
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
        lines += table(
            ["node", "name", "path", "interpolation", "keys", "start", "end", "keys/s"],
            rows,
            indent="    ",
        )
    return lines
