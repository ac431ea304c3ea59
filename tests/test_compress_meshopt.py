"""``compress --meshopt``: a bit rate per channel, read back by quatbatch, three.js and the
Khronos validator, at the issue's ratios on the shared captures.

Edge cases: filtered storages (QUATERNION, EXPONENTIAL) in the writer only with meshopt
compression, only on LINEAR/STEP channels, QUATERNION only on rotations; the written
file's bound re-measured from the file by the public shell_error; three.js's own
MeshoptDecoder (a second implementation of the filters) decoding the same values as
quatbatch's reader; the validator on filtered files; EXT and KHR at ACL's defaults on
cmu_01_01 (the issue's targets: at least 14:1 and 15:1 against raw float32).
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from test_file_validity import needs_validator, problems, validate
from test_meshopt import (
    GLTF_DIR,
    NODE,
    ROOT,
    THREE,
    glb_json,
    needs_data,
    needs_meshopt,
    needs_three,
)

import quatbatch as qb
from quatbatch.io import bvh, gltf

BVH = GLTF_DIR.parent / "bvh" / "cmu_01_01.bvh"
CM = 5.6  # centimetres per CMU unit (benchmarks/compression.py)
ACL = {"precision": 0.01 / CM, "shell": 3.0 / CM}  # ACL's defaults, 0.01 cm and 3 cm


def _scene(tmp_path):
    nodes = [gltf.Node("a"), gltf.Node("b", 0, translation=[0, 1, 0])]
    return gltf.save_scene(tmp_path / "src.glb", nodes, [])


def _channels():
    t = np.linspace(0.0, 2.0, 41)
    q = qb.from_axis_angle(np.c_[np.sin(t), np.cos(t), t + 0.5], t)
    return [gltf.Channel(1, "b", "rotation", "LINEAR", t, q),
            gltf.Channel(1, "b", "translation", "STEP", t, np.c_[t, -t, 2 * t])]  # fmt: skip


@needs_meshopt
def test_filtered_storages_need_meshopt_and_a_channel_they_can_hold(tmp_path):
    from quatbatch.io.gltf.container import Document
    from quatbatch.io.gltf.write import write_document

    doc = Document(_scene(tmp_path))
    anims = [gltf.Animation("a", _channels())]
    with pytest.raises(ValueError, match="'quaternion12' is a meshopt filter: it needs"):
        write_document(doc, tmp_path / "x.glb", anims, [["quaternion12", "float32"]])
    with pytest.raises(ValueError, match="'quaternion12' is not for a STEP translation"):
        write_document(doc, tmp_path / "x.glb", anims, [["int16", "quaternion12"]],
                       compression="meshopt")  # fmt: skip
    assert not (tmp_path / "x.glb").exists()
    out = tmp_path / "ok.glb"
    write_document(doc, out, anims, [["quaternion12", "exponential16"]], compression="meshopt")
    views = glb_json(out)["bufferViews"]
    filters = sorted(v["extensions"]["EXT_meshopt_compression"].get("filter", "NONE")
                     for v in views if "extensions" in v)  # fmt: skip
    assert filters == ["EXPONENTIAL", "NONE", "NONE", "QUATERNION"]  # (two time accessors)
    [anim] = gltf.load_animations(out)
    rot, pos = anim.channels
    # 12 bits of the three smallest components (scaled by sqrt 2): about 3.5e-4 each
    assert np.max(qb.angle_between(rot.values, _channels()[0].values)) < 2e-3
    np.testing.assert_allclose(pos.values, _channels()[1].values, atol=4.0 * 2.0**-15)


@pytest.fixture(scope="module")
def compressed(tmp_path_factory):
    """cmu_01_01 at ACL's defaults, EXT and KHR: (report, path) by name."""
    pytest.importorskip("meshopt", reason="the meshopt package (the [meshopt] extra)")
    if not BVH.exists():
        pytest.skip(f"no shared data at {BVH}")
    from quatbatch.compress import compress

    out = tmp_path_factory.mktemp("meshopt-compress")
    found = {}
    for name in ("meshopt", "meshopt-khr"):
        path = out / f"{name}.glb"
        found[name] = (compress(BVH, path, compression=name, **ACL), path)
    return found


@needs_data
@needs_meshopt
@pytest.mark.parametrize(("name", "target"), [("meshopt", 14.0), ("meshopt-khr", 15.0)])
def test_acl_defaults_reach_the_issues_ratio_with_the_bound_on_the_file(compressed, name,
                                                                        target):  # fmt: skip
    from quatbatch.compress import Skeleton, shell_error
    from quatbatch.io.skeleton import motion_to_scene

    report, path = compressed[name]
    assert report["ratio_vs_raw"] >= target, report["ratio_vs_raw"]
    levels = report["rotation_storage"]
    assert any(k.startswith("quaternion") for k in levels), levels
    m = bvh.load(BVH)
    nodes, source, _ = motion_to_scene(m, "clip")
    [anim] = gltf.load_animations(path)
    frames = np.arange(m.n_frames) * m.frame_time
    err = shell_error(Skeleton.from_nodes(nodes), source.channels, anim.channels, frames,
                      shell=ACL["shell"])  # fmt: skip
    assert err.max <= ACL["precision"]
    assert err.max == pytest.approx(report["max_error"], rel=1e-9)


@needs_data
@needs_meshopt
@needs_three
@pytest.mark.parametrize("name", ["meshopt", "meshopt-khr"])
def test_three_js_decodes_the_filtered_file_as_quatbatch_does(compressed, name):
    """GLTFLoader with three.js's MeshoptDecoder, a second implementation of the codec and
    the filters (the spec allows one unit in the last place): the same values."""
    _, path = compressed[name]
    done = subprocess.run(
        [NODE, str(ROOT / "tests" / "node" / "three_tracks.mjs"), str(THREE), str(path)],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    [report] = [json.loads(line) for line in done.stdout.splitlines()]
    [anim] = gltf.load_animations(path)
    tracks = {t["name"]: t for t in report["animations"][0]["tracks"]}
    prop = {"rotation": "quaternion", "translation": "position"}
    for ch in anim.channels:
        track = tracks[f"{ch.node_name}.{prop[ch.path]}"]
        np.testing.assert_array_equal(np.float32(track["times"]), ch.times)
        want = qb.to_xyzw(ch.values) if ch.path == "rotation" else ch.values
        np.testing.assert_array_equal(np.float32(track["values"]), want.reshape(-1))


@needs_data
@needs_meshopt
@needs_validator
def test_the_validator_finds_nothing_in_the_filtered_files(compressed):
    """The validator checks the extension objects and the layout (not the streams)."""
    paths = [path for _, path in compressed.values()]
    reports = validate(paths)
    for path in paths:
        assert problems(reports[path]) == {}, (path.name, reports[path]["messages"])
