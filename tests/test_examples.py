"""The example scripts run as a user runs them, and print what they claim.

Each script runs in a fresh interpreter (``python examples/NAME.py``) in a
temporary folder; the checks read the printed numbers and compare them with
closed forms or scipy, and look at the files written.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"


def run_example(name: str, *args: str, cwd: Path, extra_path: Path | None = None) -> str:
    paths = [str(p) for p in (extra_path, REPO) if p is not None]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["MPLBACKEND"] = "Agg"
    res = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    return res.stdout


def numbers(line: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+(?:e[-+]?\d+)?", line)]


# --------------------------------------------------------------------------- camera_orientation


def test_camera_orientation(tmp_path):
    out = run_example("camera_orientation.py", cwd=tmp_path)
    # Euler XYZ (30, 45, 60) as scipy's intrinsic XYZ, and its axis-angle for glRotate.
    ref = Rotation.from_euler("XYZ", [30, 45, 60], degrees=True)
    rv = ref.as_rotvec()
    angle = np.degrees(np.linalg.norm(rv))
    (gl,) = [ln for ln in out.splitlines() if ln.startswith("glRotate(")]
    got = numbers(gl)
    assert got[0] == pytest.approx(angle, abs=1e-4)
    np.testing.assert_allclose(got[1:], rv / np.linalg.norm(rv), atol=1e-6)
    (diff,) = [ln for ln in out.splitlines() if ln.startswith("max |three glRotatef")]
    assert float(diff.split("=")[1]) < 1e-12
    # Gimbal lock: the first and the third angle turn the camera about the same axis.
    axes = [ln.split("axis")[1] for ln in out.splitlines() if "+1 deg on Euler angle" in ln]
    assert len(axes) == 3 and axes[0] == axes[2] != axes[1]
    # Post-multiplied increments about the three local axes: three different world axes.
    inc = [ln.split("world axis")[1] for ln in out.splitlines() if "about local axis" in ln]
    assert len(set(inc)) == 3
    (last,) = [ln for ln in out.splitlines() if ln.startswith("after 3600")]
    assert abs(numbers(last)[1]) < 1e-5 and abs(float(last.split("= ")[-1])) < 1e-12


# --------------------------------------------------------------------------- euler_vs_slerp


def _euler_vs_slerp_checks(out: str) -> None:
    lines = out.splitlines()
    assert "'xyz', extrinsic" in lines[0]
    # The lecture's table: (0, 90, 0) -> (0.7, 0, 0.7, 0) and (90, 0, 90) -> (0.5, 0.5, 0.5, 0.5).
    quats = numbers(lines[1].replace("0. ", "0.0 ").replace("0.]", "0.0]"))
    np.testing.assert_allclose(quats, [0.7071, 0, 0.7071, 0, 0.5, 0.5, 0.5, 0.5], atol=1e-4)
    rows = [ln for ln in lines if re.match(r"\s+\d+\s+\d\.\d\d\s", ln)]
    assert len(rows) == 10
    t = np.linspace(0.0, 1.0, 11)
    angles = (1 - t)[:, None] * [0.0, 90.0, 0.0] + t[:, None] * [90.0, 0.0, 90.0]
    r = Rotation.from_euler("xyz", angles, degrees=True)  # scipy: extrinsic fixed angles
    euler_steps = np.degrees((r[1:] * r[:-1].inv()).magnitude())
    for row, expected in zip(rows, euler_steps, strict=True):
        step_euler, step_slerp = numbers(row.split("|")[1])[:2]
        assert step_euler == pytest.approx(expected, abs=5e-4)
        assert step_slerp == pytest.approx(9.0, abs=5e-4)  # 90 degrees in 10 equal steps
    summary = {ln.split(":")[0].strip(): numbers(ln) for ln in lines if "max/min" in ln}
    assert summary["slerp"][2] == pytest.approx(1.0)
    assert summary["Euler lerp"][2] > 1.5  # unequal steps
    assert summary["Euler lerp"][3] == pytest.approx(euler_steps.sum(), abs=1e-3)
    assert summary["slerp"][3] == pytest.approx(90.0, abs=1e-3)
    assert summary["Euler lerp"][4] > 10.0 and summary["slerp"][4] < 1e-6  # off the arc


def test_euler_vs_slerp_writes_the_plot(tmp_path):
    pytest.importorskip("matplotlib")
    out = run_example("euler_vs_slerp.py", "--out", "figure.png", cwd=tmp_path)
    _euler_vs_slerp_checks(out)
    png = tmp_path / "figure.png"
    assert "plot written to figure.png" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_euler_vs_slerp_without_matplotlib(tmp_path):
    blocker = tmp_path / "blocker" / "matplotlib"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text("raise ImportError('matplotlib hidden for the test')\n")
    out = run_example("euler_vs_slerp.py", cwd=tmp_path, extra_path=blocker.parent)
    _euler_vs_slerp_checks(out)
    assert "matplotlib is not installed: the plot was skipped" in out
    assert not (tmp_path / "euler_vs_slerp.png").exists()


# --------------------------------------------------------------------------- third_person_camera


def test_third_person_camera(tmp_path):
    out = run_example("third_person_camera.py", cwd=tmp_path)
    lines = out.splitlines()
    k, w = 5.0, 90.0
    rows = {
        ln[:34].strip(): numbers(ln[34:]) for ln in lines if ln.startswith(("1 - exp", "fixed"))
    }
    assert len(rows) == 8 and all(len(v) == 7 for v in rows.values())
    for fps in (30, 60, 144):
        (line,) = [ln for ln in lines if ln.strip().startswith(f"{fps} fps:")]
        exp_lag, exp_form, fixed_lag, fixed_form = numbers(line)
        dt = 1.0 / fps
        a = 1.0 - np.exp(-k * dt)
        assert exp_form == pytest.approx(w * dt * (1 - a) / a, abs=1e-3)  # steady ramp lag
        assert fixed_form == pytest.approx(w * dt * 0.9 / 0.1, abs=1e-3)
        assert exp_lag == pytest.approx(exp_form, abs=2e-3)
        assert fixed_lag == pytest.approx(fixed_form, abs=0.1)  # 30 fps: 60 frames to settle
    # Frame-rate independence: the exp rule's lags agree within the half-frame delay, the
    # fixed factor's differ by a factor of ~5 between 30 and 144 fps.
    exp30, exp144 = rows["1 - exp(-k dt), 30 fps"], rows["1 - exp(-k dt), 144 fps"]
    fix30, fix144 = rows["fixed alpha 0.1, 30 fps"], rows["fixed alpha 0.1, 144 fps"]
    at_2_5 = 3  # the checkpoint t = 2.5 s: steady while turning
    assert abs(exp30[at_2_5] - exp144[at_2_5]) < w * (1 / 30) / 2 + 0.05
    assert fix30[at_2_5] / fix144[at_2_5] > 4.0
    (ratio_line,) = [ln for ln in lines if "lag(3.5 s) / lag(3 s)" in ln]
    measured = numbers(ratio_line.split(" = ")[1].split("(")[0])
    closed = numbers(ratio_line.split(" = ")[2])
    assert len(measured) == 4 and closed[0] == pytest.approx(np.exp(-k * 0.5), abs=1e-6)
    for r in measured:  # toward a still target: exp(-k t) exactly, at every frame rate
        assert r == pytest.approx(np.exp(-k * 0.5), abs=2e-6)


# --------------------------------------------------------------------------- camera_playback


def test_camera_playback_plays_keys_read_from_a_gltf_file(tmp_path):
    pytest.importorskip("pygltflib")
    path = tmp_path / "camera.gltf"
    out = run_example("camera_playback.py", str(path), cwd=tmp_path)
    # the file is a real glTF with the authored keys: scipy's extrinsic xyz, as float32
    from gltf_reference import assert_file_holds

    from quatbatch.io.gltf import load_animations

    [anim] = load_animations(path)
    assert_file_holds(path, [anim])  # the independent readers decode the same keys
    [ch] = anim.channels
    angles = [[0, 0, 0], [0, 90, 0], [90, 0, 90], [30, -20, 150]]
    ref = Rotation.from_euler("xyz", angles, degrees=True).as_quat(scalar_first=True)
    signs = np.sign(np.sum(ch.values * ref, axis=1))[:, None]
    np.testing.assert_allclose(ch.values * signs, ref, atol=1e-7)
    assert (ch.path, ch.interpolation, ch.node_name) == ("rotation", "LINEAR", "camera")
    np.testing.assert_array_equal(ch.times, [0.0, 1.0, 2.0, 3.5])
    # the lecture's segment: slerp turns 90 deg in 60 equal steps of 1.5 deg at 60 fps; the
    # Euler lerp covers 116.4 deg with steps from 1.5 to 2.59 deg
    (seg,) = [ln for ln in out.splitlines() if ln.strip().startswith("[ 0 90  0]->[90  0 90]")]
    v = numbers(seg)
    assert v[0] == pytest.approx(1.5, abs=1e-3) and v[1] == pytest.approx(1.5, abs=1e-3)
    assert v[4] == pytest.approx(1.5, abs=1e-2) and v[5] > 2.5
    assert v[-2] == pytest.approx(90.0, abs=1e-2) and v[-1] > 110


# --------------------------------------------------------------------------- out_of_core


def test_out_of_core_small_store(tmp_path):
    pytest.importorskip("zarr")
    pytest.importorskip("dask.array")
    import json

    out = run_example(
        "out_of_core.py", "--rows", "2e5", "--chunk", "3e4", "--in-memory-rows", "1e5",
        "--threads", "2", "--dir", str(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    report = json.loads(out[out.index("{") :])
    assert report["rows"] == 200_000 and report["chunk"] == 30_000
    assert report["checked"].startswith("first and last chunk equal to the NumPy path")
    assert report["convert"]["rows_per_s"] > 0 and report["in_memory_numpy"]["rows_per_s"] > 0
    assert list(tmp_path.iterdir()) == []  # the temporary stores were removed


# --------------------------------------------------------------------------- the README


def test_readme_quick_start_runs_and_steps_are_equal():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    code = re.search(r"## Quick start\n\n```python\n(.*?)```", text, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md quick start", "exec"), scope)
    # (0, 90, 0) -> (90, 0, 90) extrinsic xyz is a 90-degree turn (scipy): four equal steps
    total = Rotation.from_euler("xyz", [[0, 90, 0], [90, 0, 90]], degrees=True)
    angle = (total[0].inv() * total[1]).magnitude()
    assert angle == pytest.approx(np.pi / 2)
    import quatbatch as qb

    np.testing.assert_allclose(qb.angle_between(scope["mid"][:-1], scope["mid"][1:]), angle / 4)
