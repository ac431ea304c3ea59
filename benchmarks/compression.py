"""Animation compression: quatbatch ``compress`` against gltfpack and glTF-Transform.

Every output is measured the same way, by quatbatch's shell evaluator (ACL's
metric: three vertices at the shell distance along each joint's axes, in
object space): both files are read with quatbatch's glTF reader, each
through its own node hierarchy (the tools may add or reorder nodes), joints
matched by name (or by skin joint order where the nodes have no names), at
every source frame. Animation bytes are the accessor bytes the animations
refer to, each counted once (for EXT_meshopt_compression, the compressed
bufferView bytes; the error is measured on the file decoded by
``gltf-transform copy``).

Sources: the shared CMU clips and Boxing_Toes as the ``.glb`` that ``convert``
writes (float32 keys at every frame), and CesiumMan. Lengths: CMU units are
about 5.6 cm (thigh + shin of subject 01, LeftUpLeg to LeftFoot, is 14.65
units; an adult's is about 82 cm), Boxing_Toes is in cm (knee to ankle 43.4),
CesiumMan in m. ACL's defaults, shell 3 cm and precision 0.01 cm, in those
units.

For each tool output quatbatch is run again with its precision set to the
error the tool reached, so that the sizes compare at equal measured error.

The node tools are optional: ``npm install --prefix .node gltfpack
@gltf-transform/cli`` (the repo's ignored ``.node/``); without them only
quatbatch's rows are printed, with a note.

``python -m benchmarks.compression [--data DIR] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from quatbatch.compress import Skeleton, compress, local_pose, world_transforms
from quatbatch.compress.api import _frames
from quatbatch.io import bvh, gltf
from quatbatch.io.gltf.container import Document

from . import harness

REPO = harness.REPO
DATA = REPO.parent / "shared" / "data"
BIN = REPO / ".node" / "node_modules" / ".bin"
#: (name, source path under the data folder, centimetres per unit)
FILES = [
    ("cmu_01_01", "bvh/cmu_01_01.bvh", 5.6),
    ("cmu_01_03", "bvh/cmu_01_03.bvh", 5.6),
    ("Boxing_Toes", "bvh/Boxing_Toes.bvh", 1.0),
    ("CesiumMan", "gltf/CesiumMan/CesiumMan.glb", 100.0),
]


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


def anim_bytes(path: Path) -> int:
    """Accessor bytes of the animations (compressed bytes for meshopt bufferViews)."""
    doc = Document(path).json
    acc, views = doc.get("accessors", []), doc.get("bufferViews", [])
    used = {i for a in doc.get("animations", []) for s in a["samplers"]
            for i in (s["input"], s["output"])}  # fmt: skip
    sizes = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}
    comp = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
    total, seen = 0, set()
    for i in used:
        a = acc[i]
        ext = views[a["bufferView"]].get("extensions", {}).get("EXT_meshopt_compression")
        if ext is not None:
            if a["bufferView"] not in seen:
                seen.add(a["bufferView"])
                total += int(ext["byteLength"])
        else:
            total += a["count"] * sizes[a["type"]] * comp[a["componentType"]]
    return total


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


def _run(args: list[str]) -> float:
    return harness.run_process(args).seconds


def tools(src: Path, work: Path) -> list[tuple[str, Path, Path, float]]:
    """(label, file for bytes, file for error, seconds) of every tool variant available."""
    out = []
    gp, gt = BIN / "gltfpack", BIN / "gltf-transform"
    if gp.exists():
        for label, extra in (("gltfpack", []), ("gltfpack -af 0", ["-af", "0"]),
                             ("gltfpack -c", ["-c"])):  # fmt: skip
            f = work / f"gp{len(out)}.glb"
            sec = _run([str(gp), "-i", str(src), "-o", str(f), "-kn", *extra])
            out.append((label, f, f, sec))
    if gt.exists():
        for tol in (1e-4, 1e-3, 1e-2):
            f = work / f"gt{tol:g}.glb"
            sec = _run([str(gt), "resample", str(src), str(f), "--tolerance", str(tol)])
            out.append((f"glTF-Transform resample {tol:g}", f, f, sec))
        f, g = work / "gt_mo.glb", work / "gt_mo_decoded.glb"
        sec = _run([str(gt), "resample", str(src), str(work / "gt_r.glb")])
        sec += _run([str(gt), "meshopt", str(work / "gt_r.glb"), str(f)])
        out.append(("glTF-Transform resample + meshopt", f, f, sec))
    decoded = []
    for label, f, _, sec in out:
        if "meshopt" in label or label.endswith("-c"):
            g = f.with_name(f.stem + "_decoded.glb")
            _run([str(gt if gt.exists() else gp), "copy", str(f), str(g)])
            decoded.append((label, f, g, sec))
        else:
            decoded.append((label, f, f, sec))
    return decoded


def _row(rows: list, case: tuple, label: str, f_bytes: Path, f_err: Path, sec: float) -> float:
    """Measure one output, append its row; return its max error (file units)."""
    name, src, shell, raw, cm = case
    b = anim_bytes(f_bytes)
    mx, p99 = shell_errors(src, f_err, shell)
    rows.append((name, label, b, raw / b, mx * cm, p99 * cm, sec))
    return mx


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--out", type=Path, default=None)
    opts = ap.parse_args(argv)
    if not (BIN / "gltfpack").exists() or not (BIN / "gltf-transform").exists():
        print(
            "note: gltfpack / gltf-transform not found in .node/ (npm install --prefix .node "
            "gltfpack @gltf-transform/cli): their rows are left out"
        )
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
            precision, shell = 0.01 / cm, 3.0 / cm
            [anim] = gltf.load_animations(src)[:1]
            count = _frames(anim.channels)[1]
            joints = len({c.node for c in anim.channels if c.path != "weights"})
            raw = 40 * joints * count
            case = (name, src, shell, raw, cm)
            ours = work / f"{name}_qb.glb"
            t = time.perf_counter()
            compress(src, ours, precision=precision, shell=shell)
            _row(
                rows, case, "quatbatch compress (ACL defaults)", ours, ours, time.perf_counter() - t
            )
            for label, fb, fe, sec in tools(src, work):
                mx = _row(rows, case, label, fb, fe, sec)
                at = work / f"{name}_qb_at_{len(rows)}.glb"
                t = time.perf_counter()
                try:
                    compress(src, at, precision=mx, shell=shell)
                except ValueError as exc:  # a bound under what int16/float32 keys can hold
                    print(f"note: {name}: quatbatch at {label}'s error: {exc}")
                    continue
                _row(rows, case, f"quatbatch at {label}'s error", at, at, time.perf_counter() - t)
            print(f"{name}: {count} frames x {joints} joints, raw float32 {raw:,} bytes, "
                  f"shell {shell:g} units, {cm:g} cm per unit", flush=True)  # fmt: skip
    print()
    print("| file | method | animation bytes | ratio vs raw | max error (cm) | p99 (cm) | s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, label, b, ratio, mx, p99, sec in rows:
        print(f"| {name} | {label} | {b:,} | {ratio:.2f} | {mx:.4g} | {p99:.4g} | {sec:.2f} |")
    if opts.out:
        (opts.out / "compression.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
