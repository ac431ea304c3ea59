"""Key reduction of the shared BVH files, measured on the files as written.

For each file, tolerance (0.1, 0.5, 1 degree) and storage (float32, int16):
``quatbatch reduce`` writes a ``.glb``, which is read back; the kept keys are
sampled at every source frame and compared with the source rotations. Prints
one row per case: rotation keys kept (% of frames), the largest error
measured on the file, the longest kept segment (degrees) and whether any
kept segment's float32 dot product has the other sign than its float64 one.

``python -m benchmarks.reduction [--data DIR]`` (default ``../shared/data/bvh``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import quatbatch as qb
from quatbatch import cli
from quatbatch.io import bvh, gltf

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"


def measure(src: Path, dst: Path, tolerance: float, quantize: str | None) -> dict:
    args = ["reduce", str(src), "-t", str(tolerance), "-o", str(dst), "--no-bones"]
    if cli.main(args + (["--quantize", quantize] if quantize else [])) != 0:
        raise SystemExit(f"reduce failed on {src}")
    m = bvh.load(src)
    times = np.arange(m.n_frames) * m.frame_time
    [anim] = gltf.load_animations(dst)
    worst = longest = 0.0
    flips = kept = 0
    for ch in anim.channels:
        if ch.path != "rotation":
            continue
        kept += len(ch.times)
        back = qb.sample(ch.times, ch.values, times)
        worst = max(worst, float(np.degrees(qb.angle_between(back, m.rotations[:, ch.node]).max())))
        v = np.asarray(ch.values, dtype=np.float64)
        u = v / np.linalg.norm(v, axis=1, keepdims=True)
        dot64 = np.sum(u[:-1] * u[1:], axis=1)
        u32 = u.astype(np.float32)
        dot32 = np.sum(u32[:-1] * u32[1:], axis=1, dtype=np.float32)
        flips += int(np.sum(np.sign(dot32) != np.sign(dot64)))
        longest = max(longest, float(np.degrees(qb.angle_between(v[:-1], v[1:]).max())))
    return {
        "kept": 100.0 * kept / (m.n_frames * m.n_joints),
        "error": worst,
        "longest": longest,
        "flips": flips,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args()
    print(f"{'file':18} {'tol':>5} {'storage':8} {'kept %':>7} {'max error':>10} "
          f"{'longest':>8} {'sign flips':>10}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for src in sorted(args.data.glob("*.bvh")):
            for tolerance in (0.1, 0.5, 1.0):
                for quantize in (None, "int16"):
                    dst = Path(tmp) / f"{src.stem}-{tolerance}-{quantize}.glb"
                    r = measure(src, dst, tolerance, quantize)
                    print(f"{src.name:18} {tolerance:5} {quantize or 'float32':8} "
                          f"{r['kept']:7.2f} {r['error']:10.6f} {r['longest']:8.2f} "
                          f"{r['flips']:10d}")  # fmt: skip


if __name__ == "__main__":
    main()
