"""The ``quatbatch`` command line: every command on real and generated files, errors, batches.

Most cases call ``cli.main([...])`` in-process (no interpreter start-up, the
JIT cache warm); a few run ``python -m quatbatch`` as a user would. Expected
values come from outside the code under test: scipy's ``Rotation``/``Slerp``,
the glTF spec's cubic-spline formula and a scene-graph evaluation written
here in NumPy, and the facts about the real files in shared/data/SOURCES.md.
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import COMMAND_ARGS, SHARED_DATA, assert_same_rotation
from gltf_reference import assert_file_holds, raw_json_and_bin, ref_animations
from scipy.spatial.transform import Rotation, Slerp

from quatbatch import cli
from quatbatch.cli import demo
from quatbatch.io import bvh, gltf

REPO = Path(__file__).resolve().parents[1]
BVH_DIR = SHARED_DATA / "bvh"
GLTF_DIR = SHARED_DATA / "gltf"
needs_data = pytest.mark.skipif(
    not SHARED_DATA.is_dir(), reason="the team's shared/data folder of real files is absent"
)


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``python -m quatbatch ARGS`` in a fresh interpreter (works before installation)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run(
        [sys.executable, "-m", "quatbatch", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=300,
    )


def main(capsys, *args: str) -> tuple[int, str, str]:
    """``cli.main(args)`` in-process: (exit status, stdout, stderr)."""
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str) -> str:
    """The stderr of a failed run: exactly one error line, no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ": error: " in ln]
    assert "Traceback" not in err, err
    assert len(errors) == 1, err
    return errors[0]


def rot_from_scipy(euler_deg: np.ndarray, seq: str) -> np.ndarray:
    shape = euler_deg.shape[:-1]
    r = Rotation.from_euler(seq, euler_deg.reshape(-1, 3), degrees=True)
    return r.as_quat(scalar_first=True).reshape((*shape, 4))


@pytest.fixture(scope="module")
def walk_bvh(tmp_path_factory) -> Path:
    """A small generated BVH: the demo's 30-joint walker, 0.5 s at 120 fps, YXZ channels."""
    sk = demo.skeleton()
    _, euler, hips = demo.walk(0.5 / 60.0)
    f, j = euler.shape[:2]
    positions = np.broadcast_to(sk["offsets"], (f, j, 3)).copy()
    positions[:, 0] = hips
    chans = [(["Xposition", "Yposition", "Zposition"] if p < 0 else [])
             + ["Yrotation", "Xrotation", "Zrotation"] for p in sk["parents"]]  # fmt: skip
    m = bvh.Motion(sk["names"], sk["parents"], sk["offsets"], chans, 1.0 / 120.0, euler,
                   positions, sk["end_site_parents"], sk["end_site_offsets"])  # fmt: skip
    path = tmp_path_factory.mktemp("walk") / "walk.bvh"
    bvh.save(path, m)
    return path


# --------------------------------------------------------------------------- help and usage


@pytest.mark.parametrize("command", ["info", "resample", "reduce", "convert", "demo"])
def test_help_on_every_command_has_an_example(capsys, command):
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"quatbatch {command}" in out and "example" in out
    assert f"quatbatch {command} " in out.split("example", 1)[1]  # the example runs the command


def test_top_level_help_and_version_through_the_entry_point():
    res = run_cli("--help")
    assert res.returncode == 0, res.stderr
    for command in ("info", "resample", "reduce", "convert", "demo"):
        assert command in res.stdout
    assert "examples:" in res.stdout
    res = run_cli("--version")
    assert res.returncode == 0 and res.stdout.startswith("quatbatch ")


def test_no_command_prints_help(capsys):
    code, out, _ = main(capsys)
    assert code == 2 and "COMMAND" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["resample", "x.bvh", "-o", "y.bvh"], "required: --fps"),
        (["resample", "x.bvh", "--fps", "0", "-o", "y.bvh"], "'0' is not a positive number"),
        (["reduce", "x.bvh", "-t", "-1", "-o", "y.glb"], "'-1' is not a number >= 0"),
        (["convert", "x.bvh", "y.bvh", "--order", "XXY"], "'XXY' is not a rotation order"),
        (["info", "x.bvh", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_usage_errors_are_one_line(capsys, args, message):
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err and "--help" in err


def test_convert_needs_an_output(capsys):
    code, _, err = main(capsys, "convert", "only.bvh")
    assert code == 1 and "needs an output" in one_error_line(err)


# --------------------------------------------------------------------------- info


@needs_data
def test_info_bvh_real_file(capsys):
    code, out, err = main(capsys, "info", str(BVH_DIR / "cmu_01_01.bvh"))
    assert code == 0, err
    head = out.splitlines()[0]
    # SOURCES.md: 31 joints, 120 fps, ZYX channel order, 2,752 frames.
    assert "31 joints" in head and "2,752 frames" in head and "at 120 fps" in head
    assert "ZYX x31" in out
    assert "22.92 s" in head  # 2751 frames of 0.0083333 s
    assert len(out.splitlines()) == 2 + 1 + 31  # header, orders, table head, a row per joint


@needs_data
def test_info_bvh_warns_about_the_frame_count(capsys):
    code, out, err = main(capsys, "info", str(BVH_DIR / "Boxing_Toes.bvh"))
    assert code == 0
    assert "21 joints" in out and "3,070 frames" in out and "100 fps" in out and "ZXY x21" in out
    assert "warning" in err and "3069" in err


@needs_data
def test_info_gltf_real_files(capsys):
    files = [GLTF_DIR / "CesiumMan" / "CesiumMan.glb",
             GLTF_DIR / "InterpolationTest" / "InterpolationTest.gltf"]  # fmt: skip
    code, out, err = main(capsys, "info", *map(str, files))
    assert code == 0, err
    assert "GLB (binary glTF)" in out and "57 channels" in out and "LINEAR x57" in out
    assert "2,793 keys" in out  # 57 channels x 49 keys
    assert "glTF (JSON)" in out and "9 animation(s)" in out
    for interp in ("STEP", "LINEAR", "CUBICSPLINE"):
        assert f"{interp} x1" in out
    assert "2 files: 2 done, 0 failed" in err


@needs_data
def test_info_directory_recursive_with_jobs(capsys):
    files = sorted(p for p in GLTF_DIR.rglob("*") if p.suffix in (".gltf", ".glb"))
    code, out, err = main(capsys, "info", str(GLTF_DIR), "--jobs", "2")
    assert code == 0, err
    heads = [ln for ln in out.splitlines() if not ln.startswith(" ")]
    assert [h.split(":")[0] for h in heads] == [str(f) for f in files]  # input order kept
    assert f"{len(files)} files: {len(files)} done, 0 failed" in err


def test_info_glob_and_progress(capsys, walk_bvh, tmp_path):
    other = tmp_path / "b.bvh"
    other.write_bytes(walk_bvh.read_bytes())
    (tmp_path / "a.bvh").write_bytes(walk_bvh.read_bytes())
    code, out, err = main(capsys, "info", str(tmp_path / "*.bvh"), "--progress")
    assert code == 0
    assert out.count("30 joints") == 2 and out.index("a.bvh") < out.index("b.bvh")
    assert "quatbatch [" in err and "2/2" in err  # the bar, forced although stderr is no TTY


def test_progress_bar_only_on_a_tty():
    class Stream:
        def __init__(self, tty):
            self.tty, self.text = tty, ""

        def isatty(self):
            return self.tty

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    quiet, tty = Stream(False), Stream(True)
    for stream in (quiet, tty):
        bar = cli.Progress(4, stream=stream)
        bar.start -= 1.0  # as if the work had taken more than a moment
        bar.update(2, "x.bvh")
        bar.close()
    assert quiet.text == ""
    assert "[############------------] 2/4 x.bvh" in tty.text and tty.text.endswith("\r\x1b[K")


# --------------------------------------------------------------------------- bad input


def test_missing_file_is_one_line(capsys, tmp_path):
    code, out, err = main(capsys, "info", str(tmp_path / "nope.bvh"))
    assert code == 1 and out == ""
    assert "nope.bvh: no such file or folder" in one_error_line(err)


def test_malformed_files_one_line_and_traceback_with_debug(capsys, tmp_path, walk_bvh):
    bad = tmp_path / "cut.bvh"
    bad.write_text(walk_bvh.read_text()[:-200])  # a truncated last row
    broken = tmp_path / "broken.gltf"
    broken.write_text('{"asset": {"version": "2.0"}, "animations": [')
    code, out, err = main(capsys, "info", str(bad), str(broken), str(walk_bvh))
    assert code == 1
    assert "30 joints" in out  # the good file still ran
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert len(errors) == 2 and "Traceback" not in err
    assert "cut.bvh, line" in errors[0] and "a truncated row?" in errors[0]
    assert "broken.gltf: invalid JSON" in errors[1]
    assert "3 files: 1 done, 2 failed" in err
    code, _, err = main(capsys, "info", "--debug", str(bad))
    assert code == 1 and "Traceback (most recent call last)" in err and "ValueError" in err


def test_malformed_file_through_the_entry_point(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    res = run_cli("convert", str(bad), str(tmp_path / "out.glb"))
    assert res.returncode == 1 and res.stdout == ""
    assert "bad.bvh, line 4: expected 3 numbers after OFFSET" in one_error_line(res.stderr)
    assert not (tmp_path / "out.glb").exists()
    res = run_cli("convert", "--debug", str(bad), str(tmp_path / "out.glb"))
    assert res.returncode == 1 and "Traceback" in res.stderr


def test_unknown_format(capsys, tmp_path):
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    code, _, err = main(capsys, "info", str(txt))
    assert code == 1 and "unknown format '.txt'" in one_error_line(err)


@needs_data
def test_gltf_without_skeleton_to_bvh_is_a_clear_error(capsys, tmp_path):
    src = GLTF_DIR / "AnimatedMorphCube" / "AnimatedMorphCube.gltf"
    code, _, err = main(capsys, "convert", str(src), str(tmp_path / "m.bvh"))
    assert code == 1
    assert "no rotation or translation channels (only weights)" in one_error_line(err)
    assert not (tmp_path / "m.bvh").exists()


def test_glb_to_gltf_and_back_changes_only_the_container(capsys, walk_bvh, tmp_path):
    glb = tmp_path / "w.glb"
    assert main(capsys, "convert", str(walk_bvh), str(glb))[0] == 0
    code, out, _ = main(capsys, "convert", str(glb), str(tmp_path / "w2.gltf"))
    assert code == 0 and "GLB -> glTF (JSON)" in out
    [bin_uri] = [b["uri"] for b in raw_json_and_bin(tmp_path / "w2.gltf")[0]["buffers"]]
    assert (tmp_path / bin_uri).is_file() and bin_uri.startswith("w2.")  # the BIN chunk, beside
    code, out, _ = main(capsys, "convert", str(tmp_path / "w2.gltf"), str(tmp_path / "w3.glb"))
    assert code == 0 and "glTF (JSON) -> GLB" in out
    [a] = gltf.load_animations(glb)
    for path in (tmp_path / "w2.gltf", tmp_path / "w3.glb"):
        [b] = gltf.load_animations(path)
        assert len(a.channels) == len(b.channels)
        for x, y in zip(a.channels, b.channels):
            assert (x.node, x.path) == (y.node, y.path)
            np.testing.assert_array_equal(x.times, y.times)
            np.testing.assert_array_equal(x.values, y.values)


MIXED_ORDERS_BVH = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0 -4 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 -4 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 10 20 30 -40 50 60
1.5 2 3 11 -21 31 41 52 -63
"""


def test_bvh_to_bvh_without_order_keeps_every_joints_order(capsys, tmp_path):
    src = tmp_path / "mixed.bvh"
    src.write_text(MIXED_ORDERS_BVH)
    code, out, _ = main(capsys, "convert", str(src), str(tmp_path / "copy.bvh"))
    assert code == 0 and "rotation orders" in out and "kept" in out
    text = (tmp_path / "copy.bvh").read_text()
    channels = [line.split() for line in text.splitlines() if "CHANNELS" in line]
    source = MIXED_ORDERS_BVH.splitlines()
    assert channels == [line.split() for line in source if "CHANNELS" in line]
    motion = text.split("Frame Time:")[1].splitlines()[1:]
    written = np.array([[float(x) for x in line.split()] for line in motion if line.strip()])
    source = np.array([[1, 2, 3, 10, 20, 30, -40, 50, 60], [1.5, 2, 3, 11, -21, 31, 41, 52, -63]])
    np.testing.assert_allclose(written, source, atol=1e-9)  # the numbers of the source file


# --------------------------------------------------------------------------- outputs


def test_existing_output_needs_force(capsys, walk_bvh, tmp_path):
    out = tmp_path / "w30.bvh"
    out.write_text("precious")
    code, _, err = main(capsys, "resample", str(walk_bvh), "--fps", "30", "-o", str(out))
    assert code == 1 and "exists (use --force to replace it)" in one_error_line(err)
    assert out.read_text() == "precious"
    code, _, err = main(capsys, "resample", str(walk_bvh), "--fps", "30", "-o", str(out),
                               "--force")  # fmt: skip
    assert code == 0, err
    assert bvh.load(out).fps == pytest.approx(30.0)


def test_output_may_not_be_the_input(capsys, walk_bvh):
    code, _, err = main(capsys, "resample", str(walk_bvh), "--fps", "30", "-o", str(walk_bvh),
                        "--force")  # fmt: skip
    assert code == 1 and "the output is the input file itself" in one_error_line(err)


@pytest.mark.parametrize("target", ["walk.glb", "walk.bvh"])
def test_interrupted_write_leaves_no_file(capsys, monkeypatch, walk_bvh, tmp_path, target):
    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    out = tmp_path / "out" / target
    args = ["convert", str(walk_bvh), str(out)] + (["--order", "ZXY"] if target.endswith("bvh")
                                                     else [])  # fmt: skip
    code, _, err = main(capsys, *args)
    assert code == 1 and "No space left on device" in one_error_line(err)
    assert list(out.parent.iterdir()) == []  # neither the file nor a temporary one


def test_failure_mid_write_keeps_the_old_file(capsys, monkeypatch, walk_bvh, tmp_path):
    out = tmp_path / "w30.bvh"
    out.write_text("old contents")
    calls = []
    real = bvh.writer._format_rows

    def failing(block):
        calls.append(sorted(p.name for p in tmp_path.iterdir()))
        if len(calls) == 3:
            raise OSError("the disk went away")
        return real(block)

    monkeypatch.setattr(bvh.writer, "_CHUNK_FRAMES", 4)
    monkeypatch.setattr(bvh.writer, "_format_rows", failing)
    code, _, err = main(capsys, "resample", str(walk_bvh), "--fps", "30", "-o", str(out),
                        "--force")  # fmt: skip
    assert code == 1 and "the disk went away" in one_error_line(err)
    assert any(name.startswith(".w30.bvh.") for name in calls[2])  # it was writing
    assert out.read_text() == "old contents" and list(tmp_path.iterdir()) == [out]


def test_many_files_with_jobs_and_a_bad_one(capsys, walk_bvh, tmp_path):
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    for name in ("a.bvh", "sub/b.bvh", "sub/c.bvh"):
        (src / name).write_bytes(walk_bvh.read_bytes())
    (src / "sub" / "bad.bvh").write_text("HIERARCHY\n")
    out = tmp_path / "out"
    code, text, err = main(capsys, "convert", str(src), "-o", str(out), "--jobs", "2")
    assert code == 1
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*.glb")) == [
        "a.glb", "sub/b.glb", "sub/c.glb"
    ]  # fmt: skip
    assert "bad.bvh" in one_error_line(err) and "4 files: 3 done, 1 failed" in err
    assert len(text.splitlines()) == 3 and all(" -> " in ln for ln in text.splitlines())
    for p in out.rglob("*.glb"):
        assert len(gltf.load_animations(p)[0].channels) == 31  # 30 rotations + the hips' path


def test_several_inputs_need_an_output_folder(capsys, walk_bvh, tmp_path):
    code, _, err = main(capsys, "resample", str(walk_bvh), str(walk_bvh), "--fps", "30", "-o",
                        str(tmp_path / "x.bvh"))  # fmt: skip
    # the same file twice is one input: -o may be a file
    assert code == 0, err
    other = tmp_path / "other.bvh"
    other.write_bytes(walk_bvh.read_bytes())
    code, _, err = main(capsys, "resample", str(walk_bvh), str(other), "--fps", "30", "-o",
                        str(tmp_path / "y.bvh"))  # fmt: skip
    assert code == 1 and "-o must be a folder" in one_error_line(err)


# --------------------------------------------------------------------------- resample


def test_resample_bvh_against_scipy(capsys, walk_bvh, tmp_path):
    out = tmp_path / "w30.bvh"
    code, text, err = main(capsys, "resample", str(walk_bvh), "--fps", "30", "-o", str(out))
    assert code == 0, err
    m, r = bvh.load(walk_bvh), bvh.load(out)
    assert "60 frames at 120 fps -> 15 frames at 30 fps" in text
    assert r.frame_time == pytest.approx(1 / 30) and r.n_frames == 15  # (59 / 120) s * 30 + 1
    old_t = np.arange(m.n_frames) / 120.0
    new_t = np.arange(r.n_frames) / 30.0
    for j in range(m.n_joints):
        ref = Slerp(old_t, Rotation.from_quat(rot_from_scipy(m.euler[:, j], "YXZ"),
                                              scalar_first=True))(new_t)  # fmt: skip
        got = rot_from_scipy(r.euler[:, j], r.orders[j])
        assert_same_rotation(got, ref.as_quat(scalar_first=True), 1e-9)
    for c in range(3):
        ref = np.interp(new_t, old_t, m.root_positions[:, c])
        np.testing.assert_allclose(r.root_positions[:, c], ref, atol=1e-12)
    assert r.channels == m.channels and r.names == m.names


@needs_data
def test_resample_gltf_linear_against_scipy(capsys, tmp_path):
    src = GLTF_DIR / "CesiumMan" / "CesiumMan.glb"
    out = tmp_path / "cesium60.glb"
    code, text, err = main(capsys, "resample", str(src), "--fps", "60", "-o", str(out))
    assert code == 0, err
    assert_file_holds(out, gltf.load_animations(out))  # the bytes say what our reader says
    before, after = gltf.load_animations(src)[0], gltf.load_animations(out)[0]
    assert len(after.channels) == 57 and "keys 2,793 -> 6,897" in text  # 57 x (2 s x 60 + 1)
    for a, b in zip(before.channels, after.channels, strict=True):
        assert (a.node, a.path) == (b.node, b.path) and b.interpolation == "LINEAR"
        t = np.asarray(b.times, dtype=np.float64)
        np.testing.assert_allclose(t, np.arange(121) / 60.0, atol=1e-6)
        if a.path == "rotation":
            keys = Rotation.from_quat(np.asarray(a.values, dtype=np.float64)[:, [1, 2, 3, 0]])
            ref = Slerp(np.asarray(a.times, dtype=np.float64), keys)(np.clip(t, 0, 2))
            assert_same_rotation(b.values, ref.as_quat(scalar_first=True), 2e-6)
        else:
            for c in range(3):
                np.testing.assert_allclose(b.values[:, c], np.interp(t, a.times, a.values[:, c]),
                                           rtol=1e-5, atol=1e-6)  # fmt: skip


@needs_data
def test_resample_gltf_cubic_spline_sampled_properly(capsys, tmp_path):
    src = GLTF_DIR / "blender-roundtrip" / "01_cs_rotate" / "01_cs_rotate.gltf"
    out = tmp_path / "baked.gltf"
    code, text, err = main(capsys, "resample", str(src), "--fps", "24", "-o", str(out))
    assert code == 0, err
    assert "1 CUBICSPLINE sampled and now LINEAR" in text
    assert_file_holds(out, gltf.load_animations(out))  # the bytes say what our reader says
    (a,) = gltf.load_animations(src)[0].channels
    (b,) = gltf.load_animations(out)[0].channels
    assert a.interpolation == "CUBICSPLINE" and b.interpolation == "LINEAR"
    # The spec's Appendix C: p(t) = (2u^3-3u^2+1) v_k + d(u^3-2u^2+u) b_k + (-2u^3+3u^2) v_k+1
    # + d(u^3-u^2) a_k+1, then normalized; evaluated here in float64.
    x = a.times.astype(np.float64)
    v, ai, bo = (np.asarray(z, dtype=np.float64) for z in (a.values, a.in_tangents, a.out_tangents))
    t = b.times.astype(np.float64)
    k = np.clip(np.searchsorted(x, t, side="right") - 1, 0, len(x) - 2)
    d = (x[k + 1] - x[k])[:, None]
    u = np.clip((t[:, None] - x[k][:, None]) / d, 0, 1)
    p = ((2 * u**3 - 3 * u**2 + 1) * v[k] + d * (u**3 - 2 * u**2 + u) * bo[k]
         + (-2 * u**3 + 3 * u**2) * v[k + 1] + d * (u**3 - u**2) * ai[k + 1])  # fmt: skip
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    assert_same_rotation(b.values, p, 1e-6)
    assert len(t) == 49  # 2 s at 24 fps


# --------------------------------------------------------------------------- reduce


@needs_data
def test_reduce_gltf_bound_checked_with_scipy(capsys, tmp_path):
    src = GLTF_DIR / "CesiumMan" / "CesiumMan.glb"
    out = tmp_path / "reduced.glb"
    code, text, err = main(capsys, "reduce", str(src), "--tolerance", "0.5", "-o", str(out))
    assert code == 0, err
    assert "rotation keys 931 -> " in text  # 19 rotation channels x 49 keys
    assert "19 translation" in text and "19 scale" in text
    printed = float(text.split("measured max error ")[1].split(" deg")[0])
    assert printed <= 0.5
    assert_file_holds(out, gltf.load_animations(out))  # the bytes say what our reader says
    before, after = gltf.load_animations(src)[0], gltf.load_animations(out)[0]
    kept = 0
    worst = 0.0
    for a, b in zip(before.channels, after.channels, strict=True):
        if a.path != "rotation":
            np.testing.assert_array_equal(a.values, b.values)
            continue
        kept += len(b.times)
        assert b.times[0] == a.times[0] and b.times[-1] == a.times[-1]
        keys = Rotation.from_quat(np.asarray(b.values, dtype=np.float64)[:, [1, 2, 3, 0]])
        back = Slerp(b.times.astype(np.float64), keys)(a.times.astype(np.float64))
        orig = Rotation.from_quat(np.asarray(a.values, dtype=np.float64)[:, [1, 2, 3, 0]])
        worst = max(worst, float(np.degrees((back * orig.inv()).magnitude().max())))
    assert worst <= 0.5 + 1e-4 and abs(worst - printed) < 1e-3
    assert f"rotation keys 931 -> {kept:,}" in text and kept < 931


def test_reduce_bvh_writes_gltf(capsys, walk_bvh, tmp_path):
    out = tmp_path / "walk.glb"
    code, text, err = main(capsys, "reduce", str(walk_bvh), "-t", "0.5", "-o", str(out))
    assert code == 0, err
    assert "rotation keys 1,800 -> " in text  # 30 joints x 60 frames
    assert_file_holds(out, gltf.load_animations(out))  # the bytes say what our reader says
    m = bvh.load(walk_bvh)
    (anim,) = gltf.load_animations(out)
    t = np.arange(m.n_frames) / 120.0
    worst = 0.0
    for ch in anim.channels[:30]:
        assert ch.path == "rotation" and len(ch.times) < m.n_frames
        keys = Rotation.from_quat(np.asarray(ch.values, dtype=np.float64)[:, [1, 2, 3, 0]])
        back = Slerp(ch.times.astype(np.float64), keys)(np.clip(t, 0, ch.times[-1]))
        orig = Rotation.from_euler("YXZ", m.euler[:, ch.node], degrees=True)
        worst = max(worst, float(np.degrees((back * orig.inv()).magnitude().max())))
    assert worst <= 0.5 + 1e-4
    printed = float(text.split("measured max error ")[1].split(" deg")[0])
    assert abs(worst - printed) < 1e-3


def test_reduce_bvh_to_bvh_is_refused(capsys, walk_bvh, tmp_path):
    code, _, err = main(capsys, "reduce", str(walk_bvh), "-t", "0.5", "-o", str(tmp_path / "x.bvh"))
    assert code == 1 and "fixed rate" in one_error_line(err) and ".glb" in err
    assert not (tmp_path / "x.bvh").exists()


# --------------------------------------------------------------------------- convert


def _assert_bvh_glb_round_trip(m: bvh.Motion, glb: Path) -> None:
    (anim,) = gltf.load_animations(glb)
    nodes = gltf.load_nodes(glb)
    rot = {ch.node: ch for ch in anim.channels if ch.path == "rotation"}
    assert sorted(rot) == list(range(m.n_joints))
    ref = Rotation.from_quat  # scipy from the BVH angles, not quatbatch's own conversion
    for j in range(m.n_joints):
        expected = ref(rot_from_scipy(m.euler[:, j], m.orders[j]), scalar_first=True)
        assert_same_rotation(rot[j].values, expected.as_quat(scalar_first=True), 1e-6)
        np.testing.assert_allclose(rot[j].times, np.arange(m.n_frames) * m.frame_time, rtol=1e-6)
        assert nodes[j].name == m.names[j] and nodes[j].parent == m.parents[j]
        np.testing.assert_allclose(nodes[j].translation, m.offsets[j], rtol=1e-6, atol=1e-6)
    (root,) = [ch for ch in anim.channels if ch.path == "translation"]
    np.testing.assert_allclose(root.values, m.root_positions, rtol=1e-6, atol=1e-5)
    ends = nodes[m.n_joints :]
    assert [n.parent for n in ends] == m.end_site_parents.tolist()
    np.testing.assert_allclose([n.translation for n in ends], m.end_site_offsets, atol=1e-6)


def test_convert_bvh_to_glb_round_trip(capsys, walk_bvh, tmp_path):
    out = tmp_path / "walk.glb"
    code, text, err = main(capsys, "convert", str(walk_bvh), str(out))
    assert code == 0, err
    assert "30 joints (+11 end sites), 60 frames at 120 fps -> 30 rotation + 1 translation" in text
    _assert_bvh_glb_round_trip(bvh.load(walk_bvh), out)
    assert_file_holds(out, gltf.load_animations(out))  # the bytes say what our reader says
    doc = _gltf_json(out)
    assert doc["scenes"][0]["nodes"] == [0]  # the hips
    # every joint has children (joints or end sites): each carries its bone mesh
    assert len(doc["meshes"]) == 30 and all("mesh" in n for n in doc["nodes"][:30])


@needs_data
def test_convert_real_bvh_to_glb_and_back_to_bvh(tmp_path):
    src = BVH_DIR / "cmu_01_01.bvh"
    glb = tmp_path / "cmu.glb"
    res = run_cli("convert", str(src), str(glb))
    assert res.returncode == 0, res.stderr
    m = bvh.load(src)
    _assert_bvh_glb_round_trip(m, glb)
    assert_file_holds(glb, gltf.load_animations(glb))
    back = tmp_path / "cmu.bvh"
    res = run_cli("convert", str(glb), str(back))
    assert res.returncode == 0, res.stderr
    b = bvh.load(back)
    assert b.names == m.names and b.n_frames == m.n_frames
    assert b.frame_time == pytest.approx(m.frame_time, rel=1e-6)
    np.testing.assert_array_equal(b.parents, m.parents)
    np.testing.assert_allclose(b.offsets, m.offsets, atol=1e-5)
    np.testing.assert_allclose(b.end_site_offsets, m.end_site_offsets, atol=1e-5)
    ref = rot_from_scipy(m.euler, "ZYX")
    got = rot_from_scipy(b.euler, "ZYX")
    assert_same_rotation(got.reshape(-1, 4), ref.reshape(-1, 4), 1e-6)


def test_convert_bvh_order(capsys, walk_bvh, tmp_path):
    out = tmp_path / "zxy.bvh"
    code, text, err = main(capsys, "convert", str(walk_bvh), str(out), "--order", "zxy")
    assert code == 0, err
    assert "rotation order YXZ -> ZXY" in text
    m, r = bvh.load(walk_bvh), bvh.load(out)
    assert set(r.orders) == {"ZXY"}
    assert_same_rotation(rot_from_scipy(r.euler, "ZXY").reshape(-1, 4),
                         rot_from_scipy(m.euler, "YXZ").reshape(-1, 4), 1e-12)  # fmt: skip


def _gltf_json(path: Path) -> dict:
    data = path.read_bytes()
    if data[:4] == b"glTF":
        (n,) = struct.unpack_from("<I", data, 12)
        return json.loads(data[20 : 20 + n])
    return json.loads(data)


def _world_positions(path: Path, joints: list[int], times_index: int) -> np.ndarray:
    """Joint world positions at a key, from the raw JSON and the keys (a scene graph in NumPy)."""
    doc = _gltf_json(path)
    (anim,) = gltf.load_animations(path)
    anim_at = {(ch.node, ch.path): np.asarray(ch.values[times_index], dtype=np.float64)
               for ch in anim.channels}  # fmt: skip
    parent = {c: i for i, n in enumerate(doc["nodes"]) for c in n.get("children", [])}

    def local(i: int) -> np.ndarray:
        n = doc["nodes"][i]
        if "matrix" in n:
            return np.array(n["matrix"], dtype=np.float64).reshape(4, 4).T
        t = anim_at.get((i, "translation"), n.get("translation", [0, 0, 0]))
        wxyz = anim_at.get((i, "rotation"))
        xyzw = n.get("rotation", [0, 0, 0, 1]) if wxyz is None else np.roll(wxyz, -1)
        s = anim_at.get((i, "scale"), n.get("scale", [1, 1, 1]))
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(xyzw).as_matrix() * np.asarray(s)
        m[:3, 3] = t
        return m

    def world(i: int) -> np.ndarray:
        return local(i) if i not in parent else world(parent[i]) @ local(i)

    return np.array([world(i)[:3, 3] for i in joints])


@needs_data
@pytest.mark.parametrize(
    "name, n_joints, n_frames",
    [("CesiumMan/CesiumMan.glb", 19, 49), ("RiggedSimple/RiggedSimple.gltf", 2, 50)],
)
def test_convert_skeletal_gltf_to_bvh(capsys, tmp_path, name, n_joints, n_frames):
    src = GLTF_DIR / name
    out = tmp_path / "skeleton.bvh"
    code, _, err = main(capsys, "convert", str(src), str(out))
    assert code == 0, err
    m = bvh.load(out)
    doc = _gltf_json(src)
    (skin,) = doc["skins"]
    assert m.n_joints == n_joints == len(skin["joints"])  # the skin's joints, all of them
    assert m.n_frames == n_frames and m.fps == pytest.approx(24.0, rel=1e-5)
    names = [n.get("name") for n in doc["nodes"]]
    order = [names.index(nm) if nm in names else int(nm.removeprefix("node")) for nm in m.names]
    assert sorted(order) == sorted(skin["joints"])
    got = m.global_positions()
    for frame in (0, n_frames // 2, n_frames - 1):
        want = _world_positions(src, order, frame)
        np.testing.assert_allclose(got[frame], want, atol=2e-5)


@needs_data
def test_convert_gltf_to_bvh_fps_and_animation_options(capsys, tmp_path):
    src = GLTF_DIR / "CesiumMan" / "CesiumMan.glb"
    out = tmp_path / "c.bvh"
    code, _, err = main(capsys, "convert", str(src), str(out), "--fps", "30", "--order", "ZXY",
                           "--animation", "0")  # fmt: skip
    assert code == 0, err
    m = bvh.load(out)
    assert m.n_frames == 61 and m.fps == pytest.approx(30.0) and set(m.orders) == {"ZXY"}
    code, _, err = main(capsys, "convert", str(src), str(tmp_path / "d.bvh"), "--animation", "3")
    assert code == 1 and "the file has 1 animation(s)" in one_error_line(err)


# --------------------------------------------------------------------------- demo


def test_demo_writes_both_files(capsys, tmp_path):
    out = tmp_path / "demo"
    code, text, err = main(capsys, "demo", "--out", str(out), "--minutes", "0.05")
    assert code == 0, err
    m = bvh.load(out / "walk.bvh")
    assert m.n_joints == 30 and m.fps == pytest.approx(30.0) and m.n_frames == 90  # 3 s
    (anim,) = gltf.load_animations(out / "walk.glb")
    assert len(anim.channels) == 33
    assert_file_holds(out / "walk.glb", [anim])
    for step in ("Euler YXZ -> quaternion", "resample to 30 fps", "reduce keys at 0.5 deg",
                 "forward kinematics", "write walk.bvh", "write walk.glb"):  # fmt: skip
        assert step in text
    assert "scipy" in text.splitlines()[2]  # the side-by-side column
    errors = [float(x.split(" deg")[0]) for x in text.split("max rotation error read back ")[1:]]
    assert errors[0] < 1e-9 and errors[1] <= 0.5  # BVH exact, GLB within the reduction's bound
    # the reduction's own figure is the bound it guarantees: the kept keys as the file stores
    # them (float32), sampled at every frame; it matches what the file reads back
    measured = float(text.split("measured max error ")[1].split(" deg")[0])
    assert measured <= 0.5 and abs(measured - errors[1]) < 1e-3


def test_demo_alias_without_scipy_column(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run(
        [sys.executable, "-m", "quatbatch", "demo", "--out", str(tmp_path), "--minutes", "0.02",
         "--no-scipy"],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "scipy column is skipped" in res.stdout
    assert (tmp_path / "walk.glb").is_file() and (tmp_path / "walk.bvh").is_file()


def test_demo_steps_run_on_their_own(tmp_path):
    # A step is a function of the shared state: build the walk, then run the Euler step alone.
    import scipy.spatial.transform

    d = demo.Demo(tmp_path, 0.01, scipy.spatial.transform)
    built = demo.BUILD.func(d)
    assert (d.frames, d.joints) == (72, 30) and built.items == 72 * 30
    [euler_step] = [s for s in demo.STEPS if s.name == "euler"]
    row = euler_step.func(d)
    ref = np.stack([rot_from_scipy(d.euler[:, k], "YXZ") for k in range(30)], axis=1)
    assert_same_rotation(d.rot, ref, atol=1e-15)
    assert row.items == 72 * 30 and row.first >= row.best > 0 and row.diff < 1e-15
    assert len({s.name for s in demo.STEPS}) == len(demo.STEPS)
    assert not list(tmp_path.iterdir())  # no step that writes a file has run


def test_demo_without_the_gltf_extra_writes_the_bvh_and_says_why(capsys, tmp_path, monkeypatch):
    def no_pygltflib(*args, **kwargs):
        raise ImportError("Saving glTF needs pygltflib: pip install 'quatbatch[gltf]'.")

    monkeypatch.setattr(gltf, "save_scene", no_pygltflib)
    code, text, err = main(capsys, "demo", "--out", str(tmp_path), "--minutes", "0.01",
                           "--no-scipy")  # fmt: skip
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.bvh"]
    assert "write walk.bvh" in text and "write walk.glb" not in text
    assert "walk.glb skipped: Saving glTF needs pygltflib" in text


# --------------------------------------------------------------------------- io helpers for the CLI


def test_save_scene_and_load_nodes_round_trip(tmp_path):
    q = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat(scalar_first=True)
    nodes = [
        gltf.Node("root", translation=[1.0, 2.0, 3.0], rotation=2.0 * q, extras={"k": 1}),
        gltf.Node("child", 0, translation=[0.0, 1.0, 0.0], scale=[2.0, 2.0, 2.0]),
        gltf.Node("cam", -1, camera={"type": "perspective", "perspective": {"yfov": 0.7,
                                                                            "znear": 0.1}}),
    ]  # fmt: skip
    for name in ("s.gltf", "s.glb"):
        path = gltf.save_scene(tmp_path / name, nodes)
        back = gltf.load_nodes(path)
        assert [(n.name, n.parent) for n in back] == [("root", -1), ("child", 0), ("cam", -1)]
        assert_same_rotation(back[0].rotation, q, 1e-7)  # stored normalized
        np.testing.assert_allclose(back[0].translation, [1, 2, 3])
        np.testing.assert_allclose(back[1].scale, [2, 2, 2])
        assert back[0].extras == {"k": 1} and back[2].camera["perspective"]["yfov"] == 0.7
        assert back[0].mesh == 0 and back[1].mesh is None and back[2].mesh is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.glb", "s.gltf"]  # single files
    gltf.save_scene(tmp_path / "bare.glb", nodes, bones=False)
    assert "buffers" not in _gltf_json(tmp_path / "bare.glb")


@pytest.mark.parametrize(
    "nodes, error, match",
    [
        ([gltf.Node("a", 0)], ValueError, r"`nodes\[0\]\.parent` must be in \[-1, -1\]"),
        ([gltf.Node("a"), gltf.Node("b", 2)], ValueError, r"`nodes\[1\]\.parent`"),
        ([gltf.Node("a", translation=[1, 2])], ValueError, r"`nodes\[0\]\.translation` must be 3"),
        ([gltf.Node("a", camera="persp")], TypeError, r"`nodes\[0\]\.camera` must be a dict"),
        (["a"], TypeError, r"`nodes\[0\]` must be a Node"),
    ],
)
def test_save_scene_errors(tmp_path, nodes, error, match):
    with pytest.raises(error, match=match):
        gltf.save_scene(tmp_path / "x.glb", nodes)
    assert list(tmp_path.iterdir()) == []


@needs_data
def test_load_nodes_decomposes_matrices():
    path = GLTF_DIR / "RiggedSimple" / "RiggedSimple.gltf"
    doc = _gltf_json(path)
    nodes = gltf.load_nodes(path)
    for i, raw in enumerate(doc["nodes"]):
        if "matrix" not in raw:
            continue
        m = np.array(raw["matrix"]).reshape(4, 4).T
        ref = Rotation.from_matrix(m[:3, :3]).as_quat(scalar_first=True)
        assert_same_rotation(nodes[i].rotation, ref, 1e-7)
        np.testing.assert_allclose(nodes[i].translation, m[:3, 3])
    assert nodes[2].skin == doc["skins"][0]["joints"]


@pytest.mark.parametrize(
    "children, match",
    [
        ([[1], [5]], r"nodes\[1\]\.children has 5"),
        ([[1], [], [1]], r"nodes\[1\] is a child of nodes\[0\] and nodes\[2\]"),
        ([[1], [0]], r"form a cycle"),
    ],
)
def test_load_nodes_errors(tmp_path, children, match):
    path = tmp_path / "bad.gltf"
    nodes = [{"children": c} if c else {} for c in children]
    path.write_text(json.dumps({"asset": {"version": "2.0"}, "nodes": nodes}))
    with pytest.raises(ValueError, match=match):
        gltf.load_nodes(path)


def test_motion_from_rotations_pads_missing_axes_and_unwraps():
    yaw = np.radians([30.0, 170.0, 190.0, 350.0, 370.0])
    about_z = Rotation.from_rotvec(np.outer(yaw, [0, 0, 1])).as_quat(scalar_first=True)
    tilt = Rotation.from_euler("ZXY", np.c_[np.degrees(yaw), [5, 10, 15, 20, 25], 0 * yaw],
                               degrees=True).as_quat(scalar_first=True)  # fmt: skip
    rot = np.stack([about_z, tilt], axis=1)
    m = bvh.Motion.from_rotations(["a", "b"], [-1, 0], np.zeros((2, 3)),
                                  [["Zrotation"], ["Zrotation"]], 0.1, rot,
                                  np.zeros((5, 2, 3)))  # fmt: skip
    assert m.channels == [["Zrotation"], ["Zrotation", "Xrotation", "Yrotation"]]
    np.testing.assert_allclose(m.euler[:, 0, 0], [30, 170, 190, 350, 370], atol=1e-9)
    np.testing.assert_allclose(m.euler[:, 1], np.c_[[30, 170, 190, 350, 370], [5, 10, 15, 20, 25],
                                                    np.zeros(5)], atol=1e-9)  # fmt: skip
    with pytest.raises(ValueError, match=r"`rotations` to have shape \(F, 2, 4\)"):
        bvh.Motion.from_rotations(["a", "b"], [-1, 0], np.zeros((2, 3)), [[], []], 0.1,
                                  rot[:, :1], np.zeros((5, 2, 3)))  # fmt: skip


def test_atomic_open_removes_the_temporary_file(tmp_path):
    from quatbatch.io._atomic import atomic_open, atomic_write

    target = tmp_path / "f.bin"
    atomic_write(target, b"old")
    with pytest.raises(RuntimeError, match="boom"), atomic_open(target) as fh:
        fh.write(b"half")
        raise RuntimeError("boom")
    assert target.read_bytes() == b"old" and list(tmp_path.iterdir()) == [target]
    with pytest.raises(ValueError, match="`mode`"), atomic_open(target, "a"):
        pass


# ------------------------------------------------------------------ every flag, by its values
# The expected numbers come from the source files' own text (BVH) or bytes (glTF, read by the
# independent readers of tests/gltf_reference.py), never from the output of the code under test.


def bvh_text(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[list[str]]]:
    """(joint OFFSETs, End Site OFFSETs, MOTION rows, channels per joint) from the text."""
    joints, ends, channels = [], [], []
    lines = [ln.split() for ln in path.read_text().splitlines()]
    start = next(i for i, w in enumerate(lines) if w[:1] == ["MOTION"])
    end_site = False
    for w in lines[:start]:
        if w[:1] in (["ROOT"], ["JOINT"]):
            end_site = False
        elif w[:2] == ["End", "Site"]:
            end_site = True
        elif w[:1] == ["OFFSET"]:
            (ends if end_site else joints).append([float(x) for x in w[1:4]])
        elif w[:1] == ["CHANNELS"]:
            channels.append(w[2:])
    rows = np.array([[float(x) for x in w] for w in lines[start + 3 :] if w])
    return np.array(joints), np.array(ends), rows, channels


def root_positions(path: Path) -> np.ndarray:
    """The root's X/Y/Z position columns of a BVH file's MOTION rows, from the text."""
    _, _, rows, channels = bvh_text(path)
    return rows[:, [channels[0].index(f"{a}position") for a in "XYZ"]]


@pytest.fixture(scope="module")
def walk_glb(walk_bvh, tmp_path_factory) -> Path:
    """walk_bvh converted to .glb (floats, bones): the reference for the flag variants."""
    out = tmp_path_factory.mktemp("walk_glb") / "walk.glb"
    assert cli.main(["convert", str(walk_bvh), str(out)]) == 0
    return out


def _json_and_anims(path: Path):
    doc, _ = raw_json_and_bin(path)
    return doc, ref_animations(path)


def _translation(anims, node: int) -> np.ndarray:
    ((_, chans),) = anims
    (ch,) = [c for c in chans if c["node"] == node and c["path"] == "translation"]
    return ch["values"]


@pytest.mark.parametrize("scale", [0.01, 2.5])
def test_convert_bvh_to_glb_scale_scales_offsets_and_positions(capsys, walk_bvh, tmp_path, scale):
    out = tmp_path / "scaled.glb"
    code, _, err = main(capsys, "convert", str(walk_bvh), str(out), "--scale", str(scale))
    assert code == 0, err
    joints, ends, _, _ = bvh_text(walk_bvh)
    doc, anims = _json_and_anims(out)
    nodes = doc["nodes"]
    got = np.array([n.get("translation", [0, 0, 0]) for n in nodes])
    np.testing.assert_allclose(got[: len(joints)], joints * scale, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(got[len(joints) :], ends * scale, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(_translation(anims, 0), root_positions(walk_bvh) * scale,
                               rtol=1e-6, atol=1e-7 * scale)  # fmt: skip
    # rotations are not scaled: the same keys as the unscaled file
    plain = tmp_path / "plain.glb"
    assert main(capsys, "convert", str(walk_bvh), str(plain))[0] == 0
    ((_, a),), ((_, b),) = ref_animations(plain), ref_animations(out)
    for ca, cb in zip(a, b, strict=True):
        if ca["path"] == "rotation":
            np.testing.assert_array_equal(ca["values"], cb["values"])


def test_convert_glb_to_bvh_scale(capsys, walk_glb, tmp_path):
    out = tmp_path / "back.bvh"
    code, _, err = main(capsys, "convert", str(walk_glb), str(out), "--scale", "0.5")
    assert code == 0, err
    doc, anims = _json_and_anims(walk_glb)
    joints, ends, _, _ = bvh_text(out)
    names = [n.get("name") for n in doc["nodes"]]
    m = bvh.load(out)
    order = [names.index(nm) for nm in m.names]
    src = np.array([doc["nodes"][i].get("translation", [0, 0, 0]) for i in order])
    # the root's OFFSET is its rest translation; every other joint's is its node translation
    np.testing.assert_allclose(joints[1:], 0.5 * src[1:], rtol=1e-5, atol=1e-6)
    n_j = len(order)
    src_ends = np.array([n["translation"] for n in doc["nodes"][n_j:]])
    np.testing.assert_allclose(ends, 0.5 * src_ends, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(root_positions(out), 0.5 * _translation(anims, order[0]),
                               rtol=1e-5, atol=1e-6)  # fmt: skip


def test_reduce_scale_scales_offsets_and_positions(capsys, walk_bvh, tmp_path):
    out = tmp_path / "r.glb"
    code, _, err = main(capsys, "reduce", str(walk_bvh), "-t", "0.5", "--scale", "0.01", "-o",
                        str(out))  # fmt: skip
    assert code == 0, err
    joints, ends, _, _ = bvh_text(walk_bvh)
    doc, anims = _json_and_anims(out)
    got = np.array([n.get("translation", [0, 0, 0]) for n in doc["nodes"]])
    np.testing.assert_allclose(got[: len(joints)], joints * 0.01, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(got[len(joints) :], ends * 0.01, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(_translation(anims, 0), root_positions(walk_bvh) * 0.01,
                               rtol=1e-6, atol=1e-9)  # fmt: skip


def _float_and_quantized(capsys, tmp_path, args, quantize):
    """Run `args` -o float.glb and -o q.glb --quantize; return both paths."""
    a, b = tmp_path / "float.glb", tmp_path / f"{quantize}.glb"
    assert main(capsys, *args, "-o", str(a))[0] == 0
    code, _, err = main(capsys, *args, "-o", str(b), "--quantize", quantize)
    assert code == 0, err
    return a, b


@pytest.mark.parametrize("quantize", ["int16", "int8"])
@pytest.mark.parametrize("command", ["resample", "reduce", "convert"])
def test_quantize_values_within_half_a_step(capsys, walk_bvh, walk_glb, tmp_path, command,
                                            quantize):  # fmt: skip
    """Rotation keys decoded by the spec's divisor lie within half a step of the float run."""
    args = {
        "resample": ["resample", str(walk_glb), "--fps", "30"],
        # int8 keys are up to 0.69 degrees off here: reduce refuses a 0.5 degree bound
        "reduce": ["reduce", str(walk_bvh), "-t", "0.5" if quantize == "int16" else "1.5"],
        "convert": ["convert", str(walk_bvh)],
    }[command]
    a, b = _float_and_quantized(capsys, tmp_path, args, quantize)
    assert_file_holds(a, gltf.load_animations(a))
    want = gltf.load_animations(a)
    if command == "reduce":
        # the bound is checked on the stored integers, so other keys may be kept: compare
        # with the float keys of every frame at the times the quantized file kept
        full = tmp_path / "full.glb"
        assert main(capsys, "convert", str(walk_bvh), str(full))[0] == 0
        [every] = gltf.load_animations(full)
        [kept] = gltf.load_animations(b)
        channels = []
        for f, q in zip(every.channels, kept.channels, strict=True):
            at = np.searchsorted(f.times, q.times)
            np.testing.assert_array_equal(f.times[at], q.times)
            channels.append(gltf.Channel(f.node, f.node_name, f.path, f.interpolation,
                                         f.times[at], f.values[at]))  # fmt: skip
        want = [gltf.Animation(every.name, channels)]
    assert_file_holds(b, want, quantize)  # 5122 or 5120, normalized


def test_no_bones_writes_nodes_and_animation_only(capsys, walk_bvh, walk_glb, tmp_path):
    out = tmp_path / "bare.glb"
    code, _, err = main(capsys, "convert", str(walk_bvh), str(out), "--no-bones")
    assert code == 0, err
    doc, _ = raw_json_and_bin(out)
    with_bones, _ = raw_json_and_bin(walk_glb)
    assert "meshes" not in doc and not any("mesh" in n for n in doc["nodes"])
    assert len(with_bones["meshes"]) == 30  # the fixture does have them
    strip = [{k: v for k, v in n.items() if k != "mesh"} for n in with_bones["nodes"]]
    assert doc["nodes"] == strip  # the same hierarchy and rest transforms
    assert_file_holds(out, gltf.load_animations(walk_glb))  # the same keys
    code, _, err = main(capsys, "reduce", str(walk_bvh), "-t", "0.5", "--no-bones", "-o",
                        str(tmp_path / "r.glb"))  # fmt: skip
    assert code == 0 and "meshes" not in raw_json_and_bin(tmp_path / "r.glb")[0], err


def test_convert_folder_to_gltf_and_to_bvh(capsys, walk_bvh, walk_glb, tmp_path):
    (tmp_path / "in" / "sub").mkdir(parents=True)
    (tmp_path / "in" / "sub" / "walk.bvh").write_bytes(walk_bvh.read_bytes())
    code, _, err = main(capsys, "convert", str(tmp_path / "in"), "-o", str(tmp_path / "g"),
                        "--to", "gltf")  # fmt: skip
    assert code == 0, err
    out = tmp_path / "g" / "sub" / "walk.gltf"
    assert sorted(p.name for p in (tmp_path / "g").rglob("*") if p.is_file()) == ["walk.gltf"]
    assert raw_json_and_bin(out)[1] is None  # JSON, not GLB
    _assert_bvh_glb_round_trip(bvh.load(walk_bvh), out)  # scipy from the BVH angles
    assert_file_holds(out, gltf.load_animations(walk_glb))  # the same keys as the .glb
    code, _, err = main(capsys, "convert", str(tmp_path / "g"), "-o", str(tmp_path / "b"),
                        "--to", "bvh")  # fmt: skip
    assert code == 0, err
    back = tmp_path / "b" / "sub" / "walk.bvh"
    m, b = bvh.load(walk_bvh), bvh.load(back)
    assert b.names == m.names and b.n_frames == m.n_frames
    np.testing.assert_allclose(bvh_text(back)[0][1:], bvh_text(walk_bvh)[0][1:], atol=1e-5)
    np.testing.assert_allclose(root_positions(back), root_positions(walk_bvh), atol=1e-5)
    assert_same_rotation(rot_from_scipy(b.euler, "ZYX").reshape(-1, 4),
                         rot_from_scipy(m.euler, "YXZ").reshape(-1, 4), 1e-6)  # fmt: skip


@pytest.fixture
def two_animations(tmp_path) -> Path:
    """A 3-node chain with two named animations: 'wave' (about z) and 'nod' (about x)."""
    nodes = [gltf.Node("root"), gltf.Node("arm", 0, translation=[0.0, 1.0, 0.0]),
             gltf.Node("hand", 1, translation=[0.0, 0.5, 0.0])]  # fmt: skip
    times = np.arange(5) / 10.0
    angles = np.radians([0.0, 20, 40, 30, 10])

    def about(axis):
        rv = np.outer(angles, axis)
        return Rotation.from_rotvec(rv).as_quat(scalar_first=True)

    wave = gltf.Animation("wave", [gltf.Channel(1, "arm", "rotation", "LINEAR", times,
                                                about([0, 0, 1]))])  # fmt: skip
    nod = gltf.Animation("nod", [gltf.Channel(1, "arm", "rotation", "LINEAR", times,
                                              about([1, 0, 0]))])  # fmt: skip
    path = gltf.save_scene(tmp_path / "two.glb", nodes, [wave, nod])
    assert_file_holds(path, [wave, nod])
    return path


def test_convert_animation_by_name(capsys, two_animations, tmp_path):
    for name, axis in (("nod", 0), ("wave", 2)):
        out = tmp_path / f"{name}.bvh"
        code, _, err = main(capsys, "convert", str(two_animations), str(out), "--animation",
                            name, "--order", "XYZ")  # fmt: skip
        assert code == 0, err
        m = bvh.load(out)
        j = m.names.index("arm")
        want = np.degrees(np.radians([0.0, 20, 40, 30, 10]))
        np.testing.assert_allclose(m.euler[:, j, axis], want, atol=1e-4)
        np.testing.assert_allclose(np.delete(m.euler[:, j], axis, axis=1), 0, atol=1e-4)
    code, _, err = main(capsys, "convert", str(two_animations), str(tmp_path / "x.bvh"),
                        "--animation", "shake")  # fmt: skip
    assert code == 1 and "no animation named 'shake'" in one_error_line(err)
    assert "nod" in err and "wave" in err


def test_jobs_0_gives_the_same_files_as_jobs_1(capsys, walk_bvh, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    for i in range(3):
        (src / f"w{i}.bvh").write_bytes(walk_bvh.read_bytes())
    for jobs in ("1", "0"):
        code, _, err = main(capsys, "resample", str(src), "--fps", "30", "-o",
                            str(tmp_path / f"j{jobs}"), "--jobs", jobs)  # fmt: skip
        assert code == 0, err
    one = {p.name: p.read_bytes() for p in (tmp_path / "j1").iterdir()}
    zero = {p.name: p.read_bytes() for p in (tmp_path / "j0").iterdir()}
    assert one == zero and sorted(one) == ["w0.bvh", "w1.bvh", "w2.bvh"]
    # and the values are the resampled ones: 15 frames at 30 fps (59 / 120 s x 30 + 1)
    assert len(bvh_text(tmp_path / "j0" / "w1.bvh")[2]) == 15


def test_short_force_flag_replaces_outputs(capsys, walk_bvh, tmp_path):
    out = tmp_path / "w.glb"
    out.write_bytes(b"precious")
    code, _, err = main(capsys, "convert", str(walk_bvh), str(out))
    assert code == 1 and "--force" in one_error_line(err) and out.read_bytes() == b"precious"
    assert main(capsys, "convert", str(walk_bvh), str(out), "-f")[0] == 0
    _assert_bvh_glb_round_trip(bvh.load(walk_bvh), out)
    out = tmp_path / "r.bvh"
    out.write_text("precious")
    assert main(capsys, "resample", str(walk_bvh), "--fps", "30", "-o", str(out), "-f")[0] == 0
    assert len(bvh_text(out)[2]) == 15


def test_save_scene_with_animations_and_quantize(tmp_path):
    """The library call without the CLI: nodes, two channels, float and int16 / int8 keys."""
    nodes = [gltf.Node("a"), gltf.Node("b", 0, translation=[0.0, 2.0, 0.0])]
    q = Rotation.from_euler("xyz", [[0, 0, 0], [30, 10, -20], [90, 45, 0], [170, -80, 5]],
                            degrees=True).as_quat(scalar_first=True)  # fmt: skip
    times = np.array([0.0, 0.4, 0.8, 1.6])
    anims = [gltf.Animation("move", [
        gltf.Channel(1, "b", "rotation", "LINEAR", times, q),
        gltf.Channel(0, "a", "translation", "STEP", times[:2], np.array([[0, 0, 0], [1, 2, 3.0]])),
    ])]  # fmt: skip
    for quantize in (None, "int16", "int8"):
        for name in ("s.glb", "s.gltf"):
            path = gltf.save_scene(tmp_path / f"{quantize}{name}", nodes, anims,
                                   quantize=quantize)  # fmt: skip
            assert_file_holds(path, anims, quantize)
            doc, _ = raw_json_and_bin(path)
            assert [n.get("name") for n in doc["nodes"]] == ["a", "b"]
            assert doc["nodes"][1]["translation"] == [0.0, 2.0, 0.0]


# --------------------------------------------------------------------------- the table of commands



def listed_commands(help_text: str) -> list[tuple[str, str]]:
    """``(name, help line)`` of each command that ``quatbatch --help`` lists under COMMAND
    (a help line argparse wrapped is joined again)."""
    section = help_text.split("\n  COMMAND\n", 1)[1].split("\n\n", 1)[0]
    listed: list[list[str]] = []
    for line in section.splitlines():
        if line.startswith("    ") and not line.startswith("     "):
            listed.append(line.split(None, 1))
        else:
            listed[-1][-1] += " " + line.strip()
    return [(name, " ".join(text.split())) for name, text in listed]


def test_the_parser_the_help_and_the_dispatcher_read_the_one_table(capsys, monkeypatch):
    from quatbatch.cli._commands import COMMANDS

    assert set(COMMANDS) == set(COMMAND_ARGS)  # the commands this file knows how to call
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert listed_commands(capsys.readouterr().out) == [(n, m.HELP) for n, m in COMMANDS.items()]
    parser = cli.build_parser()
    [sub] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert list(sub.choices) == list(COMMANDS)
    for name, module in COMMANDS.items():
        assert "\n" not in module.HELP and sub.choices[name].description == module.HELP
        assert sub.choices[name].epilog == module.EPILOG
        calls = []

        def run(args, name=name, calls=calls):
            calls.append(args.command)
            return 7

        monkeypatch.setattr(module, "run", run)
        assert cli.main([name, *COMMAND_ARGS[name]]) == 7 and calls == [name]  # the entry's own run


def test_a_command_is_one_module_and_one_table_line(capsys, monkeypatch):
    """A module with the five declarations and its line: listed, parsed, dispatched."""
    import types

    from quatbatch.cli import _options
    from quatbatch.cli._commands import COMMANDS

    seen = []
    echo = types.ModuleType("echo")
    echo.HELP = "Print the files named."
    echo.EPILOG = "examples:\n  quatbatch echo a.bvh"
    echo.OPTIONS = (_options.common,)
    echo.add_arguments = lambda p: p.add_argument("inputs", nargs="+")
    echo.run = lambda args: seen.append((args.inputs, args.debug)) or 3
    monkeypatch.setitem(COMMANDS, "echo", echo)
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert listed_commands(capsys.readouterr().out)[-1] == ("echo", echo.HELP)
    with pytest.raises(SystemExit):
        cli.main(["echo", "--help"])
    out = capsys.readouterr().out
    assert echo.HELP in out and "quatbatch echo a.bvh" in out and "--debug" in out
    assert cli.main(["echo", "a.bvh", "b.bvh", "--debug"]) == 3
    assert seen == [(["a.bvh", "b.bvh"], True)]


# --------------------------------------------------------------------------- one rule per option


@pytest.mark.parametrize("option", ["--precision", "--shell"])
@pytest.mark.parametrize(
    "text, message",
    [("0", "is not a positive number"), ("-1", "is not a positive number"),
     ("-0", "is not a positive number"), ("nan", "is not a positive number"),
     ("inf", "is not a positive number"), ("1e400", "is not a positive number"),
     ("abc", "is not a number"), ("", "is not a number")],
)  # fmt: skip
def test_compress_lengths_refused_in_one_line_as_the_library_refuses_them(
    capsys, tmp_path, option, text, message
):
    from quatbatch.compress import compress

    values = {"--precision": "1", "--shell": "1", option: text}
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        cli.main(["compress", "x.bvh", "-o", str(out), "--precision", values["--precision"],
                  "--shell", values["--shell"]])  # fmt: skip
    assert exc.value.code == 2 and not out.exists()
    assert capsys.readouterr().err == (
        f"quatbatch compress: error: argument {option}: {text!r} {message} "
        "(see quatbatch compress --help)\n"
    )
    if message == "is not a positive number":  # the library's own refusal of the same number
        lengths = {"precision": 1.0, "shell": 1.0, option[2:]: float(text)}
        with pytest.raises(ValueError, match=f"Expected `{option[2:]}` to be finite and > 0"):
            compress(tmp_path / "x.bvh", tmp_path / "y.glb", **lengths)


def test_compress_lengths_are_read_with_the_librarys_rule(capsys, monkeypatch):
    """The command line has no rule of its own for --precision and --shell: a stricter
    library rule is the command's at once."""
    from quatbatch import _validate

    real = _validate.positive_number

    def strict(x, name):
        if name == "shell" and x > 10:
            raise ValueError(f"Expected `{name}` to be at most 10, got {x!r}.")
        return real(x, name)

    monkeypatch.setattr(_validate, "positive_number", strict)
    args = cli.build_parser().parse_args(["compress", "x.bvh", "-o", "y", "--precision", "20",
                                          "--shell", "1e-300"])  # fmt: skip
    assert (args.precision, args.shell) == (20.0, 1e-300)
    with pytest.raises(SystemExit) as exc:
        cli.main(["compress", "x.bvh", "-o", "y", "--precision", "1", "--shell", "20"])
    assert exc.value.code == 2
    assert "argument --shell: '20' is not a positive number" in capsys.readouterr().err


def test_compile_jobs_refused_in_one_line_by_compile_alls_rule(capsys, monkeypatch):
    import quatbatch.compile as compile_module

    def never(**kwargs):
        raise AssertionError("compile_all ran")

    real_compile_all = compile_module.compile_all
    monkeypatch.setattr(compile_module, "compile_all", never)
    assert cli.main(["compile", "--jobs", "-1"]) == 2
    assert capsys.readouterr().err == "quatbatch compile: --jobs must be >= 0, got -1\n"
    refused = []

    def strict(jobs):
        refused.append(jobs)
        raise ValueError("`jobs` must be odd")

    monkeypatch.setattr(compile_module, "check_jobs", strict)
    assert cli.main(["compile", "--jobs", "2"]) == 2 and refused == [2]
    assert capsys.readouterr().err == "quatbatch compile: --jobs must be >= 0, got 2\n"
    with pytest.raises(ValueError, match="must be odd"):  # the library's call, the same rule
        real_compile_all(jobs=2)
    assert refused == [2, 2]


@pytest.mark.parametrize(("jobs", "processes"), [(None, None), ("1", None), ("2", 2),
                                                 ("0", 3), ("-2", 3), ("5", 3)])  # fmt: skip
def test_batch_jobs_is_read_once_processes_or_one_per_cpu(
    capsys, tmp_path, monkeypatch, jobs, processes
):
    """--jobs N: N processes (no more than the files), 0 (or less) one per CPU, left out one."""
    import concurrent.futures

    from conftest import write_morph_gltf

    from quatbatch.cli import _runner

    started = []

    def pool(n, mp_context=None):
        started.append(n)
        return concurrent.futures.ThreadPoolExecutor(n)

    monkeypatch.setattr(_runner.os, "cpu_count", lambda: 3)
    monkeypatch.setattr(_runner.concurrent.futures, "ProcessPoolExecutor", pool)
    files = [str(write_morph_gltf(tmp_path / f"{k}.gltf", [0.0, 1.0], [[0.0], [1.0]]))
             for k in range(3)]  # fmt: skip
    code, out, err = main(capsys, "info", *files, *(["--jobs", jobs] if jobs else []))
    assert code == 0, err
    assert started == ([] if processes is None else [processes])
    assert [ln.split(":")[0] for ln in out.splitlines() if ln.endswith("channels")] == files


@pytest.mark.parametrize(
    ("argv", "option", "name", "text"),
    [(["resample", "x.bvh", "-o", "y.bvh", "--fps"], "--fps", "fps", "0.5"),
     (["convert", "x.glb", "y.bvh", "--fps"], "--fps", "fps", "0.5"),
     (["reduce", "x.bvh", "-o", "y.glb", "--tolerance"], "--tolerance/-t", "tolerance", "0.5"),
     (["compress", "x.bvh", "-o", "y", "--precision", "1", "--shell", "1",
       "--weights-tolerance"], "--weights-tolerance", "weights_tolerance", "0.5"),
     (["convert", "x.bvh", "y.glb", "--scale"], "--scale", "scale", "0.5")],
)  # fmt: skip
def test_every_number_option_is_read_with_the_librarys_one_rule(
    capsys, monkeypatch, argv, option, name, text
):
    """--fps, --tolerance, --scale, --weights-tolerance have no rule of their own in the
    command line: a stricter rule in quatbatch._validate is the command's at once."""
    from quatbatch import _validate

    rules = ("positive_number", "nonnegative_number")
    for rule in rules:
        real = getattr(_validate, rule)

        def strict(x, n, real=real):
            if n == name and x < 1:
                raise ValueError(f"Expected `{n}` to be at least 1, got {x!r}.")
            return real(x, n)

        monkeypatch.setattr(_validate, rule, strict)
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, text])
    assert exc.value.code == 2
    need = "a number >= 0" if "tolerance" in name else "a positive number"
    assert f"argument {option}: '{text}' is not {need}" in capsys.readouterr().err


def test_pipelines_refuse_a_bad_rate_tolerance_or_scale_before_any_work():
    """The library functions the options feed check them themselves, also when no channel
    would have used the value (an empty list, a one-frame motion)."""
    from quatbatch.io import animation, skeleton
    from quatbatch.io.bvh import Motion

    one = Motion(["Hips"], [-1], [[0, 0, 0]], [["Zrotation"]], 0.5, np.zeros((1, 1, 3)),
                 np.zeros((1, 1, 3)))  # fmt: skip
    for bad in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="`fps` to be finite and > 0"):
            animation.resample_animations([], bad)
        with pytest.raises(ValueError, match="`fps` to be finite and > 0"):
            animation.resample_motion(one, bad)
        with pytest.raises(ValueError, match="`scale` to be finite and > 0"):
            skeleton.motion_to_scene(one, "a", scale=bad)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="`tolerance` to be finite and >= 0"):
            animation.reduce_animations([], bad)
        with pytest.raises(ValueError, match="`tolerance` to be finite and >= 0"):
            skeleton.motion_to_scene(one, "a", tolerance=bad)
    with pytest.raises(TypeError, match="`fps` to be a real number, got str"):
        animation.resample_animations([], "30")
    assert animation.resample_animations([], 30)[0] == []
    assert animation.reduce_animations([], 0)[0] == []
