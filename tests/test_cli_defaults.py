"""Every default the command line's help states is the default it uses, and the library's.

The help of every command is read as ``quatbatch COMMAND --help`` prints it; each
statement of a default there (an option's help, or a sentence of the command's
description or epilog) is looked up in the table below, which says what the
statement means and checks it three ways: the text states that value, the parser
gives it when the option is left out (or ``None``, which the code then resolves
to it), and the library function the command calls has it as its own default
(``inspect.signature``), or, where the default is a behaviour (the first
animation, the keys' frame rate, one process), the behaviour is observed. A new
default in a help text without an entry here fails the test. Then
``compress``'s ``--weights-tolerance``, whose default only shows on files with
morph weights, is run on one: the command without the option writes the same
bytes as the library with its defaults.
"""

from __future__ import annotations

import argparse
import inspect
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import COMMAND_ARGS, SHARED_DATA, write_morph_gltf

import quatbatch as qb
from quatbatch import cli
from quatbatch.cli import _runner, demo
from quatbatch.cli._parser import build_parser
from quatbatch.cli.compress import compress_file
from quatbatch.compile import compile_all
from quatbatch.compress import compress
from quatbatch.io import gltf
from quatbatch.io.skeleton import motion_to_scene, scene_to_motion


def _flat(text: str) -> str:
    return " ".join(text.split())


def subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    [sub] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def stated_defaults() -> list[tuple[str, str, str]]:
    """``(command, where, text)`` for each help text that states a default: ``where`` is the
    option (its long name) or ``"epilog"``/``"description"``, ``text`` the help (flattened)."""
    found = []
    for name, p in subparsers().items():
        for action in p._actions:
            if action.help and re.search(r"\bdefault", action.help):
                found.append((name, max(action.option_strings, key=len), _flat(action.help)))
        for where in ("description", "epilog"):
            for sentence in re.split(r"(?<=\.)\s", _flat(getattr(p, where) or "")):
                if re.search(r"\bdefault", sentence):
                    found.append((name, where, sentence))
    return found


def parsed_default(command: str, dest: str):
    args = build_parser().parse_args([command, *COMMAND_ARGS[command]])
    return getattr(args, dest)


def library_default(function, name):
    return inspect.signature(function).parameters[name].default


def stated_number(text: str) -> float:
    return float(re.search(r"\bdefault:? ([0-9.]+)", text).group(1))


# --------------------------------------------------------------------------- what each means


def _walk_bvh(folder: Path) -> Path:
    """A small BVH (the demo's walker, 0.1 s), written by quatbatch's BVH writer."""
    from quatbatch.io import bvh

    sk = demo.skeleton()
    _, euler, hips = demo.walk(0.1 / 60.0)
    f, j = euler.shape[:2]
    positions = np.broadcast_to(sk["offsets"], (f, j, 3)).copy()
    positions[:, 0] = hips
    chans = [(["Xposition", "Yposition", "Zposition"] if p < 0 else [])
             + ["Zrotation", "Xrotation", "Yrotation"] for p in sk["parents"]]  # fmt: skip
    m = bvh.Motion(sk["names"], sk["parents"], sk["offsets"], chans, 1.0 / 120.0, euler,
                   positions, sk["end_site_parents"], sk["end_site_offsets"])  # fmt: skip
    path = folder / "walk.bvh"
    bvh.save(path, m)
    return path


def _two_animations(folder: Path) -> Path:
    """A glTF with two animations of one knee: 'first' keyed at 10 fps, 'second' at 25."""
    nodes = [gltf.Node("Hips"), gltf.Node("Knee", 0, translation=[0.0, -1.0, 0.0])]
    anims = []
    for name, fps in (("first", 10.0), ("second", 25.0)):
        t = np.arange(6) / fps
        q = qb.from_axis_angle([1.0, 0.0, 0.0], 0.2 * np.arange(6))
        anims.append(gltf.Animation(name, [gltf.Channel(1, "Knee", "rotation", "LINEAR", t, q)]))
    return gltf.save_scene(folder / "two.glb", nodes, anims, bones=False)


def check_allow_outside_paths(command, text, parsed, tmp_path, monkeypatch):
    assert "refused by default" in text
    assert parsed is False
    readers = [gltf.load_animations, gltf.load_nodes, gltf.save_animations, compress,
               scene_to_motion]  # fmt: skip
    for function in readers:
        assert library_default(function, "allow_outside_paths") is False, function.__name__


def check_jobs(command, text, parsed, tmp_path, monkeypatch):
    stated = stated_number(text)
    assert stated == 1
    if command == "compile":
        assert parsed == stated == library_default(compile_all, "jobs")
        return
    assert parsed is None  # the runner reads None as one process (and --dask as its own)

    class NoPool:
        def __init__(self, *args, **kwargs):
            raise AssertionError("a process pool was started without --jobs")

    monkeypatch.setattr(_runner.concurrent.futures, "ProcessPoolExecutor", NoPool)
    files = [str(write_morph_gltf(tmp_path / f"{k}.gltf", [0.0, 1.0], [[0.0], [1.0]]))
             for k in range(2)]  # fmt: skip
    assert cli.main(["info", *files]) == 0


def check_dask_workers(command, text, parsed, tmp_path, monkeypatch):
    assert re.search(r"--jobs worker processes \(default 2\)", text)
    assert parsed is False and parsed_default(command, "jobs") is None
    assert _runner._DASK_WORKERS == 2  # what the runner starts when --jobs is left out


def check_scale(command, text, parsed, tmp_path, monkeypatch):
    assert stated_number(text) == 1 and parsed == 1.0
    users = {"reduce": [motion_to_scene], "convert": [motion_to_scene, scene_to_motion],
             "compress": [compress]}[command]  # fmt: skip
    for function in users:
        assert library_default(function, "scale") == 1.0, function.__name__


def check_weights_tolerance(command, text, parsed, tmp_path, monkeypatch):
    assert stated_number(text) == 0.001
    assert parsed == 0.001 == library_default(compress, "weights_tolerance")


def check_fps(command, text, parsed, tmp_path, monkeypatch):
    assert "(default: the keys')" in text
    assert parsed is None and library_default(scene_to_motion, "fps") is None
    _, info = scene_to_motion(_two_animations(tmp_path))
    assert info.fps == 10.0  # the first animation's keys are 0.1 s apart


def check_animation(command, text, parsed, tmp_path, monkeypatch):
    assert stated_number(text) == 0
    assert parsed is None and library_default(scene_to_motion, "animation") is None
    _, info = scene_to_motion(_two_animations(tmp_path))
    assert (info.animation, info.name) == (0, "first")


def check_order(command, text, parsed, tmp_path, monkeypatch):
    assert re.search(r"rotation order --order \(default ZYX\)", text)
    assert parsed_default(command, "order") is None
    assert library_default(scene_to_motion, "order") is None
    motion, _ = scene_to_motion(_two_animations(tmp_path))
    assert set(motion.orders) == {"ZYX"}
    out = tmp_path / "out.bvh"
    assert cli.main(["convert", str(tmp_path / "two.glb"), str(out)]) == 0
    channels = [ln.split()[2:] for ln in out.read_text().splitlines() if "CHANNELS" in ln]
    assert channels and all(c[-3:] == ["Zrotation", "Yrotation", "Xrotation"] for c in channels)


def check_reduce_output(command, text, parsed, tmp_path, monkeypatch):
    assert ".glb by default" in text
    src = _walk_bvh(tmp_path)
    out = tmp_path / "reduced"
    assert cli.main(["reduce", str(src), "-o", str(out), "--tolerance", "1"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["walk.glb"]


def check_demo_out(command, text, parsed, tmp_path, monkeypatch):
    assert "(default ./demo-out)" in text
    assert Path(parsed) == Path("./demo-out")


def check_demo_minutes(command, text, parsed, tmp_path, monkeypatch):
    assert re.search(r"\(default 3: 21,600 frames\)", text)
    assert parsed == 3.0 and 3.0 * 60.0 * demo.FPS == 21_600


def check_meshopt(command, text, parsed, tmp_path, monkeypatch):
    import json

    pytest.importorskip("meshopt", reason="the meshopt package (the [meshopt] extra)")
    assert "ext (default) as EXT_meshopt_compression" in text
    assert parsed is None  # left out: no compression, as the library's default
    for function in (gltf.save_animations, gltf.save_scene, compress):
        assert library_default(function, "compression") is None, function.__name__
    args = build_parser().parse_args([command, *COMMAND_ARGS[command], "--meshopt"])
    assert args.meshopt == "ext"  # given alone: EXT, the file the command writes says so
    src = _two_animations(tmp_path)
    out = tmp_path / "out.gltf"
    extra = {"resample": ["--fps", "10"], "reduce": ["--tolerance", "0.1"],
             "compress": ["--precision", "1e-3", "--shell", "0.1"]}.get(command, [])  # fmt: skip
    assert cli.main([command, str(src), "-o", str(out), *extra, "--meshopt"]) == 0
    assert json.loads(out.read_text())["extensionsRequired"] == ["EXT_meshopt_compression"]


def _batch(check):
    return {c: check for c in ("info", "resample", "reduce", "convert", "compress")}


#: (command, where) -> the check of what the help states there.
CHECKS = {
    **{(c, "--allow-outside-paths"): f for c, f in _batch(check_allow_outside_paths).items()},
    **{(c, "--jobs"): f for c, f in _batch(check_jobs).items()},
    ("compile", "--jobs"): check_jobs,
    **{(c, "--dask"): check_dask_workers for c in ("resample", "reduce", "convert", "compress")},
    **{(c, "--scale"): check_scale for c in ("reduce", "convert", "compress")},
    ("compress", "--weights-tolerance"): check_weights_tolerance,
    **{(c, "--meshopt"): check_meshopt for c in ("resample", "reduce", "convert", "compress")},
    ("convert", "--fps"): check_fps,
    ("convert", "--animation"): check_animation,
    ("convert", "epilog"): check_order,
    ("reduce", "epilog"): check_reduce_output,
    ("demo", "--out"): check_demo_out,
    ("demo", "--minutes"): check_demo_minutes,
}

STATED = stated_defaults()


def test_every_stated_default_has_a_check():
    found = {(command, where) for command, where, _ in STATED}
    assert found == set(CHECKS), (
        f"defaults stated in the help without a check here: {sorted(found - set(CHECKS))}; "
        f"checks whose statement is gone: {sorted(set(CHECKS) - found)}"
    )


def test_the_statements_are_what_help_prints(capsys):
    for command, _, text in STATED:
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        assert text in _flat(capsys.readouterr().out), (command, text)


@pytest.mark.parametrize(("command", "where", "text"), STATED,
                         ids=[f"{c}{w}" if w.startswith("-") else f"{c}-{w}"
                              for c, w, _ in STATED])  # fmt: skip
def test_stated_default_is_the_parsers_and_the_librarys(
    command, where, text, tmp_path, monkeypatch
):
    check = CHECKS.get((command, where))
    assert check is not None, f"no check for the default stated by {command} {where}: {text!r}"
    parser = subparsers()[command]
    dest = next((a.dest for a in parser._actions if where in a.option_strings), None)
    parsed = parsed_default(command, dest) if dest else None
    check(command, text, parsed, tmp_path, monkeypatch)


# --------------------------------------------------------------------------- --weights-tolerance


def _morph_source(tmp_path) -> Path:
    t = np.linspace(0.0, 2.0, 121)
    weights = np.stack([0.5 + 0.5 * np.sin(3.0 * t), 0.5 - 0.5 * np.cos(2.0 * t)], axis=1)
    return write_morph_gltf(tmp_path / "morph.gltf", t, weights)


MORPH_CUBE = SHARED_DATA / "gltf" / "AnimatedMorphCube" / "AnimatedMorphCube.gltf"


@pytest.mark.parametrize("source", ["hand-written", "AnimatedMorphCube"])
def test_compress_without_weights_tolerance_writes_what_the_library_defaults_write(
    tmp_path, source
):
    if source == "AnimatedMorphCube":
        if not MORPH_CUBE.is_file():
            pytest.skip(f"the shared glTF file {MORPH_CUBE} is absent")
        src = MORPH_CUBE
    else:
        src = _morph_source(tmp_path)
    lengths = {"precision": 1e-3, "shell": 0.1}
    command = tmp_path / "cli.glb"
    assert cli.main(["compress", str(src), "-o", str(command), "--precision", "0.001",
                     "--shell", "0.1"]) == 0  # fmt: skip
    library = tmp_path / "library.glb"
    compress(src, library, **lengths)
    per_file = tmp_path / "per_file.glb"
    compress_file(src, per_file, dict(lengths))  # the per-file step, without the option
    assert command.read_bytes() == library.read_bytes() == per_file.read_bytes()
    # and the default decides the output: other tolerances keep other weight keys
    keys = {}
    for w in (1e-2, 1e-3, 1e-4):
        keys[w] = compress(src, tmp_path / f"w{w}.glb", **lengths, weights_tolerance=w)
        keys[w] = keys[w]["keys_after"]["weights"]
    assert keys[1e-2] < keys[1e-3] < keys[1e-4]
    assert (tmp_path / "w0.001.glb").read_bytes() == library.read_bytes()
    # the weights as written are within the stated 0.001 of the source's, at every key time
    [before] = gltf.load_animations(src)
    [after] = gltf.load_animations(command)
    a, b = before.channels[0], after.channels[0]
    assert np.max(np.abs(b.sample(a.times) - a.values)) <= 1e-3 * (1 + 1e-6)
