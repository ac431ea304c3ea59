"""The many-files command on Dask workers: ``quatbatch resample`` of N copies at 1 and 2 workers.

``python benchmarks/bench_cli_dask.py [--copies 8] [--fps 30] [--repeat 3] [--file F.bvh]``

Input: ``--copies`` copies of one BVH (default the team's real
``shared/data/bvh/cmu_01_03.bvh``; a generated 20 s walk when that is absent)
in a temporary folder, resampled to ``--fps`` into a fresh output folder at
every run. Every output is first checked byte for byte against the ``--jobs 1``
run. Three figures, each at 1 and at 2 workers (single-threaded worker
processes, as ``--dask`` starts them), with the ratio:

``warm``
    The file work alone: a LocalCluster started and warmed (every worker has
    run the command once, so the kernels are compiled or loaded from the
    cache) before timing ``cli.main([..., "--scheduler", address])`` in this
    process; best of ``--repeat``.
``cold``
    What a user waits for: ``python -m quatbatch resample ... --dask --jobs W``
    end to end (interpreter start, cluster start, the workers' imports, the
    work, the cluster closed); best of ``--repeat``.
``context``
    The same files without Dask: ``--jobs 1`` in this process (row blocks in threads on
    every core) and ``--jobs 2`` (a process pool), best of ``--repeat``.

Inside a Dask worker every kernel runs its serial twin, so one worker uses one
core, while ``--jobs 1`` lets Numba's threads use all of them. The machine's
core count and load average are printed with the figures: on a 2-core machine
2 workers can at best halve the time, and only if the cores are otherwise idle.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a plain script from anywhere
    sys.path.insert(0, str(REPO))

from benchmarks import harness  # noqa: E402
from quatbatch import cli  # noqa: E402

REAL = REPO.parent / "shared" / "data" / "bvh" / "cmu_01_03.bvh"


def _walk(path: Path, seconds: float = 20.0) -> Path:
    """A generated BVH (the demo's walker at 120 fps) when the real file is absent."""
    import numpy as np

    from quatbatch.cli import demo
    from quatbatch.io import bvh

    sk = demo.skeleton()
    _, euler, hips = demo.walk(seconds / 60.0)
    f, j = euler.shape[:2]
    positions = np.broadcast_to(sk["offsets"], (f, j, 3)).copy()
    positions[:, 0] = hips
    chans = [(["Xposition", "Yposition", "Zposition"] if p < 0 else [])
             + ["Yrotation", "Xrotation", "Zrotation"] for p in sk["parents"]]  # fmt: skip
    m = bvh.Motion(sk["names"], sk["parents"], sk["offsets"], chans, 1.0 / 120.0, euler,
                   positions, sk["end_site_parents"], sk["end_site_offsets"])  # fmt: skip
    bvh.save(path, m)
    return path


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _quiet_main(args: list[str]) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return cli.main(args)


def _best(run: Callable[[Path], None], scratch: Path, repeat: int) -> tuple[float, Path]:
    """Best wall time of ``run(out)`` over ``repeat`` runs, each into a new folder (the last one
    returned)."""
    outs: list[Path] = []

    def once() -> float:
        outs.append(scratch / f"run{time.monotonic_ns()}_{len(outs)}")
        return harness.per_call(lambda: run(outs[-1]))()

    return min(harness.interleaved({"run": once}, repeat, warm=False)["run"]), outs[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=8, help="input files (default 8)")
    parser.add_argument("--fps", type=float, default=30.0, help="target rate (default 30)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (default 3)")
    parser.add_argument("--file", type=Path, help="the BVH to copy (default cmu_01_03.bvh)")
    parser.add_argument("--no-cold", action="store_true", help="skip the end-to-end figure")
    args = parser.parse_args()
    import distributed

    fps = str(args.fps)
    with tempfile.TemporaryDirectory(prefix="bench_cli_dask_") as tmp:
        root = Path(tmp)
        src = root / "in"
        src.mkdir()
        source = args.file or (REAL if REAL.is_file() else _walk(root / "walk.bvh"))
        for i in range(args.copies):
            shutil.copyfile(source, src / f"copy{i:02d}.bvh")
        base = ["resample", str(src), "--fps", fps, "-o"]

        def local(jobs: int) -> Callable[[Path], None]:
            def run(out: Path) -> None:
                assert _quiet_main([*base, str(out), "--jobs", str(jobs)]) == 0

            return run

        assert _quiet_main([*base, str(root / "ref"), "--jobs", "1"]) == 0  # JIT warm-up
        reference = _tree(root / "ref")
        report: dict = {
            "file": str(source),
            "copies": args.copies,
            "fps": args.fps,
            "cpus": os.cpu_count(),
            "load_average_before": os.getloadavg(),
            "context": {},
            "warm": {},
            "cold": {},
        }
        for jobs in (1, 2):
            t, out = _best(local(jobs), root, args.repeat)
            assert _tree(out) == reference
            report["context"][f"jobs_{jobs}_s"] = t

        for workers in (1, 2):
            cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
            )
            try:

                def on_cluster(out: Path, address: str = cluster.scheduler_address) -> None:
                    assert _quiet_main([*base, str(out), "--scheduler", address]) == 0

                on_cluster(root / f"warm{workers}")  # every worker compiles / loads the kernels
                t, out = _best(on_cluster, root, args.repeat)
                assert _tree(out) == reference
                report["warm"][f"{workers}_workers_s"] = t
            finally:
                cluster.close()

        for workers in () if args.no_cold else (1, 2):

            def cold(out: Path, workers: int = workers) -> None:
                harness.run_python("-m", "quatbatch", *base, str(out), "--dask", "--jobs",
                                   str(workers), timeout=600)  # fmt: skip

            t, out = _best(cold, root, args.repeat)
            assert _tree(out) == reference
            report["cold"][f"{workers}_workers_s"] = t

        for part in ("warm", "cold"):
            fig = report[part]
            if fig:
                fig["ratio_1_over_2"] = fig["1_workers_s"] / fig["2_workers_s"]
        ctx = report["context"]
        ctx["ratio_jobs1_over_jobs2"] = ctx["jobs_1_s"] / ctx["jobs_2_s"]
        report["load_average_after"] = os.getloadavg()
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
