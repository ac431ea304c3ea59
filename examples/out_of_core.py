"""Out of core: a Zarr store of Euler angles becomes a Zarr store of quaternions, chunk by chunk
=============================================================================================

quatbatch functions take Dask arrays and return lazy Dask arrays, so a data
set larger than memory is converted by the same call as an in-memory one:
``qb.from_euler(da.from_zarr(path), "ZYX")`` builds a graph, and
``da.to_zarr`` runs it one chunk per thread, each chunk read, converted and
written before the next one is taken, so memory stays bounded by a few chunks
whatever the number of rows.

Steps (each timed; peak resident memory from ``resource.getrusage``):

1. write ``--rows`` random Euler triples (float64) to a Zarr store, generated
   chunk by chunk by Dask (``--chunk`` rows each), never whole in memory;
2. convert the store to a quaternion store (``from_euler``, sequence "ZYX");
3. check two chunks of the result against the NumPy path, bit for bit;
4. for comparison, the in-memory NumPy path on ``--in-memory-rows`` rows
   (a size that fits), last, because it raises the peak memory.

The stores go in a temporary directory under ``--dir`` (default: the system
temporary directory), removed at the end unless ``--keep``. The stores are
uncompressed: random angles do not compress, and the codec would only add
CPU time (``--compress`` uses Zarr's default codec). The default 2e8 rows
write 4.8 GB of angles and 6.4 GB of quaternions.

Run: ``python examples/out_of_core.py [--rows 2e8] [--chunk 1e6] [--threads N]``
(needs ``pip install "quatbatch[dask,zarr]"``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import dask
import dask.array as da
import numpy as np
import zarr

import quatbatch as qb

SEQ = "ZYX"


def peak_rss_mib() -> float:
    """The peak resident memory of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def store_angles(path: Path, rows: int, chunk: int, codec: dict, seed: int = 0) -> None:
    """Random Euler triples in [-pi, pi), made by Dask one chunk at a time, written to Zarr."""
    angles = da.random.default_rng(seed).uniform(-np.pi, np.pi, size=(rows, 3), chunks=(chunk, 3))
    da.to_zarr(angles, str(path), **codec)


def convert(src: Path, dst: Path, codec: dict) -> None:
    """The whole conversion: one lazy quatbatch call, then Dask writes it chunk by chunk."""
    quaternions = qb.from_euler(da.from_zarr(str(src)), SEQ)
    da.to_zarr(quaternions, str(dst), **codec)


def check(src: Path, dst: Path, chunk: int) -> None:
    """The first and the last chunk of the quaternion store against the NumPy path."""
    angles, quaternions = zarr.open_array(str(src), mode="r"), zarr.open_array(str(dst), mode="r")
    rows = angles.shape[0]
    for start in {0, (rows - 1) // chunk * chunk}:
        stop = min(start + chunk, rows)
        expected = qb.from_euler(angles[start:stop], SEQ)
        assert np.array_equal(quaternions[start:stop], expected), (start, stop)


def timed(func, *args) -> tuple[float, float]:
    """Seconds taken by ``func(*args)``, and the peak RSS afterwards (MiB)."""
    t0 = time.perf_counter()
    func(*args)
    return time.perf_counter() - t0, peak_rss_mib()


def in_memory(rows: int, seed: int = 0) -> dict[str, float]:
    """The NumPy path on ``rows`` rows already in memory (best of 3; generation not timed)."""
    angles = np.random.default_rng(seed).uniform(-np.pi, np.pi, size=(rows, 3))
    qb.from_euler(angles[:100_000], SEQ)  # the prange twin, compiled or loaded outside the timing
    seconds = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        qb.from_euler(angles, SEQ)
        seconds = min(seconds, time.perf_counter() - t0)
    return {"rows": rows, "seconds": seconds, "rows_per_s": rows / seconds}


def main() -> None:
    # (sphinx-gallery runs the script with its docstring removed: __doc__ is "" there)
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n", 1)[0])
    parser.add_argument("--rows", type=float, default=2e8, help="rows of Euler angles (2e8)")
    parser.add_argument("--chunk", type=float, default=1e6, help="rows per chunk (1e6)")
    parser.add_argument("--in-memory-rows", type=float, default=2e7, help="NumPy comparison")
    parser.add_argument("--threads", type=int, default=os.cpu_count(), help="Dask threads")
    parser.add_argument("--dir", default=None, help="where the temporary stores go")
    parser.add_argument("--compress", action="store_true", help="Zarr's default codec")
    parser.add_argument("--keep", action="store_true", help="keep the stores")
    args = parser.parse_args()
    rows, chunk = int(args.rows), int(args.chunk)
    codec = {} if args.compress else {"compressors": None}
    need = rows * 7 * 8
    free = shutil.disk_usage(args.dir or tempfile.gettempdir()).free
    if need > 0.9 * free:
        raise SystemExit(f"{need / 1e9:.1f} GB needed but {free / 1e9:.1f} GB free: use --rows")

    qb.from_euler(np.zeros((1, 3)), SEQ)  # compile or load the kernel before the baseline
    baseline = peak_rss_mib()
    work = Path(tempfile.mkdtemp(prefix="quatbatch-out-of-core-", dir=args.dir))
    src, dst = work / "angles.zarr", work / "quaternions.zarr"
    report: dict = {"rows": rows, "chunk": chunk, "threads": args.threads}
    try:
        with dask.config.set(scheduler="threads", num_workers=args.threads):
            t_gen, rss_gen = timed(store_angles, src, rows, chunk, codec)
            t_conv, rss_conv = timed(convert, src, dst, codec)
        check(src, dst, chunk)
        report.update(
            baseline_rss_mib=baseline,
            generate={"seconds": t_gen, "rows_per_s": rows / t_gen, "peak_rss_mib": rss_gen},
            convert={
                "seconds": t_conv,
                "rows_per_s": rows / t_conv,
                "MB_per_s_read_and_written": rows * 7 * 8 / t_conv / 1e6,
                "peak_rss_mib": rss_conv,
            },
            store_gb={"angles": rows * 24 / 1e9, "quaternions": rows * 32 / 1e9},
            checked="first and last chunk equal to the NumPy path, bit for bit",
        )
    finally:
        if args.keep:
            report["stores"] = str(work)
        else:
            shutil.rmtree(work, ignore_errors=True)
    n_mem = min(int(args.in_memory_rows), rows)
    mem = in_memory(n_mem)
    mem["peak_rss_mib"] = peak_rss_mib()
    report["in_memory_numpy"] = mem
    report["out_of_core_over_in_memory_throughput"] = (
        report["convert"]["rows_per_s"] / mem["rows_per_s"]
    )
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
