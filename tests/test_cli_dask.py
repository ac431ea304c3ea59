"""``quatbatch resample|reduce|convert ... --scheduler ADDRESS`` (or ``--dask``): Dask workers.

One real ``distributed.LocalCluster`` (2 worker processes, one thread each) serves
the module; ``cli.main`` runs in-process against its address. The reference for
every output is the ``--jobs 1`` run of the same command on the same inputs:
the files must be byte for byte those, the reports the same lines (timings
aside), and a bad file must be reported alone while the others are written.
The cluster's workers started in the repository and the commands run from a
temporary folder with relative paths, as with a remote cluster whose working
folder differs from the user's.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA

distributed = pytest.importorskip("distributed")
import dask  # noqa: E402 - after the skip: an optional extra

from quatbatch import cli  # noqa: E402
from quatbatch.cli import demo  # noqa: E402
from quatbatch.io import bvh  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
REAL = SHARED_DATA / "bvh" / "cmu_01_03.bvh"
#: Name of the malformed input: a hierarchy without its MOTION section.
BAD = "bad.bvh"


def walk(seconds: float, path: Path) -> Path:
    """A generated BVH: the demo's 30-joint walker at 120 fps, YXZ channels."""
    sk = demo.skeleton()
    _, euler, hips = demo.walk(seconds / 60.0)
    f, j = euler.shape[:2]
    positions = np.broadcast_to(sk["offsets"], (f, j, 3)).copy()
    positions[:, 0] = hips
    chans = [(["Xposition", "Yposition", "Zposition"] if p < 0 else [])
             + ["Yrotation", "Xrotation", "Zrotation"] for p in sk["parents"]]  # fmt: skip
    m = bvh.Motion(sk["names"], sk["parents"], sk["offsets"], chans, 1.0 / 120.0, euler,
                   positions, sk["end_site_parents"], sk["end_site_offsets"])  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    bvh.save(path, m)
    return path


@pytest.fixture(scope="module")
def cluster():
    """A real LocalCluster of 2 worker processes.

    One task at a time per worker (no queue on the workers) and no retry of a
    task whose worker died: the death of a worker fails exactly the file it ran.
    """
    config = {
        "distributed.scheduler.allowed-failures": 0,
        "distributed.scheduler.worker-saturation": 1.0,
    }
    with dask.config.set(config):
        lc = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
    client = distributed.Client(lc, set_as_default=False)
    try:
        yield lc, client
    finally:
        client.close()
        lc.close()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """A folder of BVH files: three generated walks (two in a subfolder), the real
    CMU file when the team's data is present, and one malformed file."""
    root = tmp_path_factory.mktemp("dask") / "in"
    walk(0.5, root / "a.bvh")
    walk(0.8, root / "sub" / "b.bvh")
    walk(1.0, root / "sub" / "c.bvh")
    if REAL.is_file():
        shutil.copyfile(REAL, root / "cmu.bvh")
    (root / "sub" / BAD).write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n")
    return root


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def untimed(text: str) -> list[str]:
    """The report lines without the per-file seconds (the only part that may differ)."""
    return [re.sub(r" \(\d+\.\d\d s\)", "", ln) for ln in text.splitlines()]


def tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def n_good(inputs: Path) -> int:
    return sum(1 for p in inputs.rglob("*.bvh") if p.name != BAD)


def assert_healthy(client) -> None:
    """Both workers up, answering, and nothing left behind on the scheduler."""
    client.wait_for_workers(2, timeout=30)
    assert len(client.scheduler_info()["workers"]) == 2
    assert len(set(client.run(os.getpid).values())) == 2
    assert client.submit(sum, [1, 2], pure=False).result(timeout=30) == 3
    deadline = time.monotonic() + 10
    left = -1
    while time.monotonic() < deadline:  # the CLI's futures are released when its client closes
        left = client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
        if left == 0:
            break
        time.sleep(0.1)
    assert left == 0


@pytest.fixture
def work(tmp_path, inputs, monkeypatch) -> Path:
    """A working folder (not the workers') holding a copy of the inputs as ``in/``."""
    shutil.copytree(inputs, tmp_path / "in")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize(
    ("command", "options", "suffix"),
    [
        ("resample", ["--fps", "30"], ".bvh"),
        ("convert", ["--to", "glb"], ".glb"),
        ("reduce", ["--tolerance", "0.5"], ".glb"),
    ],
)
def test_same_outputs_and_reports_as_jobs_1(capsys, cluster, work, command, options, suffix):
    lc, client = cluster
    code1, out1, err1 = run(capsys, command, "in", *options, "-o", "ref", "--jobs", "1")
    code, out, err = run(capsys, command, "in", *options, "-o", "out", "--scheduler",
                         lc.scheduler_address)  # fmt: skip
    good = n_good(work / "in")
    assert code == code1 == 1, err
    assert tree(work / "out") == tree(work / "ref")  # byte for byte, no temporary files left
    assert sorted(tree(work / "out")) == sorted(
        str(p.relative_to(work / "in").with_suffix(suffix))
        for p in (work / "in").rglob("*.bvh")
        if p.name != BAD
    )
    # the same lines, in input order, with the paths as given (the workers' folder differs)
    assert untimed(out) == untimed(out1.replace(" -> ref/", " -> out/"))
    assert len(out.splitlines()) == good and all(ln.startswith("in/") for ln in out.splitlines())
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert errors == [ln for ln in err1.splitlines() if ": error: " in ln]
    assert len(errors) == 1 and errors[0].startswith(f"quatbatch: error: in/sub/{BAD}")
    assert f"{good + 1} files: {good} done, 1 failed" in err and "Traceback" not in err
    assert_healthy(client)


def test_existing_outputs_are_kept_without_force(capsys, cluster, work):
    lc, client = cluster
    args = ["resample", "in", "--fps", "24", "-o", "out", "--scheduler", lc.scheduler_address]
    assert run(capsys, *args)[0] == 1
    before = tree(work / "out")
    for p in (work / "out").rglob("*.bvh"):
        p.write_text("old")
    code, out, err = run(capsys, *args)
    good = n_good(work / "in")
    assert code == 1 and out == ""
    assert err.count("exists (use --force to replace it)") == good
    assert all(v == b"old" for v in tree(work / "out").values())
    code, out, err = run(capsys, *args, "--force", "--progress")
    assert code == 1 and len(out.splitlines()) == good
    assert f"] {good + 1}/{good + 1} " in err  # the progress bar, forced off a terminal
    assert tree(work / "out") == before
    assert_healthy(client)


def test_a_worker_that_dies_fails_its_file_only(capsys, cluster, work):
    """A worker killed while running a file: that file is reported, the others are written.

    ``zdie.bvh`` comes last of 7 files, so the scheduler queues it (more tasks
    than twice the threads) and hands it to a worker only when that worker has
    nothing else to run: its death takes no other running file with it (the
    finished results it held are recomputed elsewhere).
    """
    lc, client = cluster
    for name in ("d1.bvh", "d2.bvh", "zdie.bvh"):
        shutil.copyfile(work / "in" / "a.bvh", work / "in" / name)
    if not (work / "in" / "cmu.bvh").exists():
        shutil.copyfile(work / "in" / "a.bvh", work / "in" / "d3.bvh")
    (work / "in" / "sub" / BAD).unlink()

    def patch() -> None:  # runs in the workers: dying on zdie.bvh
        import quatbatch.cli.resample as c  # a task names its per-file function: this one

        real = c.resample_file

        def resample_file(src, dst, opts):
            if src.name == "zdie.bvh":
                os._exit(1)
            return real(src, dst, opts)

        resample_file.real = real
        c.resample_file = resample_file

    def unpatch() -> None:
        import quatbatch.cli.resample as c

        c.resample_file = getattr(c.resample_file, "real", c.resample_file)

    client.run(patch)
    try:
        code, out, err = run(capsys, "resample", "in", "--fps", "30", "-o", "out",
                             "--scheduler", lc.scheduler_address)  # fmt: skip
    finally:
        client.wait_for_workers(2, timeout=30)
        client.run(unpatch)
    good = n_good(work / "in") - 1
    assert code == 1
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert errors == ["quatbatch: error: in/zdie.bvh: the Dask worker running it died "
                      "(see the workers' logs)"]  # fmt: skip
    assert f"{good + 1} files: {good} done, 1 failed" in err
    assert len(out.splitlines()) == good and "zdie.bvh" not in out
    written = sorted(p.name for p in (work / "out").rglob("*"))
    assert written == sorted([p.name for p in (work / "in").rglob("*.bvh") if p.name != "zdie.bvh"]
                             + ["sub"])  # fmt: skip
    assert_healthy(client)


def test_jobs_is_ignored_with_a_note(capsys, cluster, work):
    lc, _ = cluster
    code, out, err = run(capsys, "resample", "in/a.bvh", "--fps", "30", "-o", "a.bvh", "-j", "8",
                         "--scheduler", lc.scheduler_address)  # fmt: skip
    assert code == 0, err
    assert err.splitlines() == [
        "quatbatch: note: --jobs is ignored with --scheduler (the cluster's workers set the "
        "parallelism)"
    ]
    assert out.startswith("in/a.bvh -> a.bvh: 60 frames at 120 fps -> 15 frames at 30 fps")


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("nonsense", r"--scheduler nonsense: not a scheduler address \(missing port number"),
        ("foo://h:1", r"--scheduler foo://h:1: not a scheduler address \(unknown address scheme"),
    ],
)
def test_a_bad_scheduler_address_is_one_line_and_writes_nothing(capsys, work, address, message):
    code, out, err = run(capsys, "resample", "in", "--fps", "30", "-o", "out", "--scheduler",
                         address)  # fmt: skip
    assert code == 1 and out == ""
    assert len(err.splitlines()) == 1 and re.match(f"quatbatch: error: {message}", err), err
    assert not (work / "out").exists()


def test_an_unreachable_scheduler_is_one_line(capsys, work, monkeypatch):
    monkeypatch.setattr("quatbatch.cli._runner._CONNECT_TIMEOUT", 0.5)
    code, out, err = run(capsys, "resample", "in", "--fps", "30", "-o", "out", "--scheduler",
                         "tcp://127.0.0.1:1")  # fmt: skip
    assert code == 1 and out == "" and not (work / "out").exists()
    assert len(err.splitlines()) == 1
    assert err.startswith("quatbatch: error: --scheduler tcp://127.0.0.1:1: cannot connect (")


@pytest.mark.parametrize("option", [["--dask"], ["--scheduler", "tcp://127.0.0.1:8786"]])
def test_without_distributed_installed(capsys, work, monkeypatch, option):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    code, out, err = run(capsys, "convert", "in", "-o", "out", *option)
    assert code == 1 and out == "" and not (work / "out").exists()
    assert err == (
        f"quatbatch: error: {option[0]} needs Dask's distributed scheduler, which is not "
        'installed: install quatbatch[dask] (or pip install "dask[distributed]")\n'
    )


def test_scheduler_and_dask_are_exclusive_and_only_for_writing_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["resample", "x.bvh", "--fps", "30", "-o", "o", "--dask", "--scheduler", "a:1"])
    assert exc.value.code == 2
    assert "argument --scheduler: not allowed with argument --dask" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["info", "x.bvh", "--dask"])
    assert exc.value.code == 2 and "unrecognized arguments: --dask" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["resample", "reduce", "convert"])
def test_help_documents_the_options_with_an_example(capsys, command):
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--scheduler ADDRESS" in text and "--jobs is ignored (with a note)" in text
    assert "--dask spread the files over a local Dask cluster" in text
    assert re.search(rf"quatbatch {command} mocap/ .*--(scheduler tcp://|dask)", text)


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def test_importing_the_cli_does_not_import_dask():
    code = (
        "import sys, quatbatch.cli as c; c.build_parser(); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=subprocess_env(), timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("command", "options", "suffix"),
    [
        ("resample", ["--fps", "30"], ".bvh"),
        ("convert", ["--to", "glb"], ".glb"),
        ("reduce", ["--tolerance", "0.5"], ".glb"),
    ],
)
def test_dask_flag_starts_and_closes_a_local_cluster(tmp_path, inputs, command, options, suffix):
    """``python -m quatbatch CMD ... --dask --jobs 2``: the --jobs 1 files, a clean exit."""
    ref = tmp_path / "ref"
    assert cli.main([command, str(inputs), *options, "-o", str(ref)]) == 1
    res = subprocess.run(
        [sys.executable, "-m", "quatbatch", command, str(inputs), *options, "-o",
         str(tmp_path / "out"), "--dask", "--jobs", "2"],
        capture_output=True, text=True, env=subprocess_env(), timeout=180, cwd=tmp_path,
    )  # fmt: skip
    good = n_good(inputs)
    assert res.returncode == 1, res.stderr
    assert tree(tmp_path / "out") == tree(ref)
    assert len(tree(ref)) == good and all(k.endswith(suffix) for k in tree(ref))
    if suffix == ".glb":  # and the values: the independent readers on one written file
        from gltf_reference import assert_file_holds

        from quatbatch.io import gltf

        out = tmp_path / "out" / "sub" / "b.glb"
        assert_file_holds(out, gltf.load_animations(out))
        m = bvh.load(inputs / "sub" / "b.bvh")
        (anim,) = gltf.load_animations(out)
        (root,) = [c for c in anim.channels if c.path == "translation"]
        np.testing.assert_allclose(root.values, m.root_positions, rtol=1e-6, atol=1e-5)
    assert len(res.stdout.splitlines()) == good
    assert f"{good + 1} files: {good} done, 1 failed" in res.stderr
    assert "Traceback" not in res.stderr and " - ERROR - " not in res.stderr, res.stderr
    assert [ln for ln in res.stderr.splitlines() if ": error: " in ln] == [
        ln for ln in res.stderr.splitlines() if BAD in ln
    ]
