"""Animation compression: quatbatch ``compress`` against gltfpack, glTF-Transform and ACL.

Every output is measured the same way, by quatbatch's shell evaluator (ACL's
metric: three vertices at the shell distance along each joint's axes, in
object space): both files are read with quatbatch's glTF reader (meshopt
streams decoded by it), each through its own node hierarchy (the tools may add
or reorder nodes), joints matched by name (or by skin joint order where the
nodes have no names), at every source frame. Animation bytes are the accessor
bytes the animations refer to, each counted once, a meshopt-compressed
bufferView as its stream (:func:`quatbatch.compress.write.animation_bytes`).

Sources: the shared CMU clips and Boxing_Toes as the ``.glb`` that ``convert``
writes (float32 keys at every frame), and CesiumMan. Lengths: CMU units are
about 5.6 cm (thigh + shin of subject 01, LeftUpLeg to LeftFoot, is 14.65
units; an adult's is about 82 cm), Boxing_Toes is in cm (knee to ankle 43.4),
CesiumMan in m. ACL's defaults, shell 3 cm and precision 0.01 cm, in those
units.

Rows: quatbatch at ACL's defaults (core glTF, ``--meshopt`` EXT and KHR); each
tool variant; then, for each tool output and for ACL 2.1's figures (C++, its
defaults, measured outside this repository: :data:`ACL`), quatbatch ``--meshopt
khr`` again with its precision set to that error, so that the sizes compare at
equal measured error ("at X's error").

The node tools are optional (``make node-tools``); without them only
quatbatch's rows are measured, with a note. ``python -m benchmarks.compression
[--data DIR] [--out DIR] [--write]``; ``--write`` keeps the rows in
``benchmarks/results/compression.json`` for the report's compression section.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from quatbatch.compress import Skeleton, compress, local_pose, world_transforms
from quatbatch.compress.api import _frames
from quatbatch.compress.write import animation_bytes
from quatbatch.io import bvh, gltf
from quatbatch.io.gltf.container import Document

from . import harness

DATA = harness.REPO.parent / "shared" / "data"
BIN = harness.REPO / ".node" / "node_modules" / ".bin"
#: (name, source path under the data folder, centimetres per unit)
FILES = [
    ("cmu_01_01", "bvh/cmu_01_01.bvh", 5.6),
    ("cmu_01_03", "bvh/cmu_01_03.bvh", 5.6),
    ("Boxing_Toes", "bvh/Boxing_Toes.bvh", 1.0),
    ("CesiumMan", "gltf/CesiumMan/CesiumMan.glb", 100.0),
]
#: ACL 2.1 (C++, its defaults) on the same clips, measured outside this repository with
#: the same metric (issue 20): animation bytes and max shell error in cm.
ACL = {"cmu_01_01": (267_824, 0.0136), "cmu_01_03": (449_924, 0.0134),
       "Boxing_Toes": (283_288, 0.0317)}  # fmt: skip
#: The tool variants: (label, tool, arguments between input and output).
GLTFPACK = [("gltfpack", []), ("gltfpack -af 0", ["-af", "0"]), ("gltfpack -c", ["-c"]),
            ("gltfpack -cc -af 0 -ar 16", ["-cc", "-af", "0", "-ar", "16"]),
            ("gltfpack -cc -af 0 -ar 16 -ce khr", ["-cc", "-af", "0", "-ar", "16", "-ce", "khr"]),
            ("gltfpack -cz -af 0 -ar 16", ["-cz", "-af", "0", "-ar", "16"])]  # fmt: skip
OURS = [("quatbatch compress", None), ("quatbatch compress --meshopt", "meshopt"),
        ("quatbatch compress --meshopt khr", "meshopt-khr")]  # fmt: skip


def bvh_as_glb(src: Path, dst: Path) -> Path:
    """The BVH as ``convert`` writes it: joints and end sites, float32 keys at every frame."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = bvh.load(src)
    nodes = [gltf.Node(m.names[j], int(m.parents[j]), translation=m.offsets[j])
             for j in range(m.n_joints)]  # fmt: skip
    for p, off in zip(m.end_site_parents.tolist(), m.end_site_offsets, strict=True):
        nodes.append(gltf.Node(f"{m.names[p]}_End", p, translation=off))
    t = np.arange(m.n_frames) * m.frame_time
    chans = [gltf.Channel(j, m.names[j], "rotation", "LINEAR", t, m.rotations[:, j])
             for j in range(m.n_joints)]  # fmt: skip
    for j, chs in enumerate(m.channels):
        if any(c.endswith("position") for c in chs):
            chans.append(gltf.Channel(j, m.names[j], "translation", "LINEAR", t, m.positions[:, j]))
    return gltf.save_scene(dst, nodes, [gltf.Animation(src.stem, chans)])


def _pose(path: Path, frames: np.ndarray):
    nodes = gltf.load_nodes(path)
    sk = Skeleton.from_nodes(nodes)
    [anim] = gltf.load_animations(path)[:1]
    return nodes, world_transforms(sk, local_pose(sk, anim.channels, frames))


def _matches(a: list, b: list) -> list[tuple[int, int]]:
    """(index in a, index in b) of the same joints: by name, else by skin joint order."""
    by_name = {n.name: i for i, n in enumerate(b) if n.name}
    pairs = [(i, by_name[n.name]) for i, n in enumerate(a) if n.name in by_name]
    if pairs:
        return pairs
    ska = next(n.skin for n in a if n.skin)
    skb = next(n.skin for n in b if n.skin)
    return list(zip(ska, skb, strict=True))


def shell_errors(src: Path, out: Path, shell: float) -> tuple[float, float]:
    """Max and p99 shell error of `out` against `src` at `src`'s frames (own hierarchies)."""
    [anim] = gltf.load_animations(src)[:1]
    frames, _ = _frames(anim.channels)
    na, wa = _pose(src, frames)
    nb, wb = _pose(out, frames)
    ia, ib = map(list, zip(*_matches(na, nb), strict=True))
    verts = np.concatenate([shell * np.eye(3), np.ones((1, 3))])
    pa, pb = wa[:, ia] @ verts, wb[:, ib] @ verts
    err = np.linalg.norm(pa - pb, axis=-2).max(axis=-1)
    return float(err.max()), float(np.percentile(err, 99.0))


def tools(src: Path, work: Path) -> list[tuple[str, Path, float]]:
    """(label, output, seconds) of every tool variant available."""
    out = []
    gp, gt = BIN / "gltfpack", BIN / "gltf-transform"
    if gp.exists():
        for label, extra in GLTFPACK:
            f = work / f"{src.stem}_gp{len(out)}.glb"
            out.append((label, f, harness.run_process([str(gp), "-i", str(src), "-o", str(f),
                                                       "-kn", *extra]).seconds))  # fmt: skip
    if gt.exists():
        for tol in (1e-4, 1e-3, 1e-2):
            f = work / f"{src.stem}_gt{tol:g}.glb"
            sec = harness.run_process([str(gt), "resample", str(src), str(f), "--tolerance",
                                       str(tol)]).seconds  # fmt: skip
            out.append((f"glTF-Transform resample {tol:g}", f, sec))
        f = work / f"{src.stem}_gt_mo.glb"
        out.append(("glTF-Transform meshopt", f,
                    harness.run_process([str(gt), "meshopt", str(src), str(f)]).seconds))
        r = work / f"{src.stem}_gt_r.glb"
        sec = harness.run_process([str(gt), "resample", str(src), str(r)]).seconds
        f = work / f"{src.stem}_gt_rmo.glb"
        sec += harness.run_process([str(gt), "meshopt", str(r), str(f)]).seconds
        out.append(("glTF-Transform resample + meshopt", f, sec))
    return out


def measure(name: str, src: Path, cm: float, work: Path) -> list[dict[str, Any]]:
    """Every row of one file, errors in cm."""
    precision, shell = 0.01 / cm, 3.0 / cm
    [anim] = gltf.load_animations(src)[:1]
    count = _frames(anim.channels)[1]
    joints = len({c.node for c in anim.channels if c.path != "weights"})
    raw = 40 * joints * count
    rows: list[dict[str, Any]] = []

    def row(label: str, path: Path, sec: float) -> float:
        b = animation_bytes(Document(path).json)
        mx, p99 = shell_errors(src, path, shell)
        rows.append({"file": name, "method": label, "bytes": b, "ratio": raw / b,
                     "max_cm": mx * cm, "p99_cm": p99 * cm, "seconds": sec})  # fmt: skip
        return mx

    def ours(label: str, compression: str | None, bound: float) -> None:
        path = work / f"{name}_qb{len(rows)}.glb"
        t = time.perf_counter()
        try:
            compress(src, path, precision=bound, shell=shell, compression=compression)
        except ValueError as exc:  # a bound under what the keys can hold
            print(f"note: {name}: {label}: {exc}")
            return
        row(label, path, time.perf_counter() - t)

    for label, compression in OURS:
        ours(f"{label} (ACL defaults)", compression, precision)
    for label, path, sec in tools(src, work):
        mx = row(label, path, sec)
        ours(f"quatbatch --meshopt khr at {label}'s error", "meshopt-khr", mx)
    if name in ACL:
        b, err = ACL[name]
        rows.append({"file": name, "method": "ACL 2.1 (its defaults; measured elsewhere)",
                     "bytes": b, "ratio": raw / b, "max_cm": err, "p99_cm": None,
                     "seconds": None})  # fmt: skip
        ours("quatbatch --meshopt khr at ACL's error", "meshopt-khr", err / cm)
    print(f"{name}: {count} frames x {joints} joints, raw float32 {raw:,} bytes, shell "
          f"{shell:g} units, {cm:g} cm per unit", flush=True)  # fmt: skip
    return rows


def markdown(raw: dict[str, Any]) -> str:
    """The report's compression section, from ``--write``'s results."""
    lines = ["## Animation compression (`python -m benchmarks.compression --write`)", "",
             raw["about"], "",
             "| file | method | animation bytes | ratio vs raw | max error (cm) | p99 (cm) | s |",
             "|---|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in raw["rows"]:
        p99 = "–" if r["p99_cm"] is None else f"{r['p99_cm']:.4g}"
        sec = "–" if r["seconds"] is None else f"{r['seconds']:.2f}"
        lines.append(f"| {r['file']} | {r['method']} | {r['bytes']:,} | {r['ratio']:.2f} | "
                     f"{r['max_cm']:.4g} | {p99} | {sec} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--out", type=Path, default=None, help="keep the outputs in this folder")
    ap.add_argument("--write", action="store_true",
                    help="keep the rows in benchmarks/results/, render the report")  # fmt: skip
    opts = ap.parse_args(argv)
    missing = [t for t in ("gltfpack", "gltf-transform") if not (BIN / t).exists()]
    if missing:
        print(f"note: {', '.join(missing)} not found in .node/ (make node-tools): left out")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = opts.out or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name, rel, cm in FILES:
            path = opts.data / rel
            if not path.exists():
                print(f"note: {path} not found, skipped")
                continue
            src = bvh_as_glb(path, work / f"{name}_src.glb") if path.suffix == ".bvh" else path
            rows += measure(name, src, cm, work)
    raw = {"about": "Every output measured by quatbatch's shell evaluator at every source frame "
           "(ACL's metric, shell 3 cm), bytes as stored (meshopt streams as their byteLength); "
           "raw = 40 bytes per animated joint per source frame. ACL 2.1's row is its figure "
           f"measured outside this repository. Missing tools: {missing or 'none'}.",
           "rows": rows}  # fmt: skip
    print(markdown(raw))
    if opts.write:
        harness.save_results("compression", raw)


if __name__ == "__main__":
    main()
