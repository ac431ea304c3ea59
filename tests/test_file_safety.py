"""Files on disk under faults: kills mid-write, FIFOs, huge and odd buffer files, temporaries.

* A writer SIGKILLed before each of its file system steps (tests/kill_steps.py
  makes the steps observable from outside the library and kills a forked
  child at each) leaves, for a ``.gltf`` with its ``.bin`` and images, the old
  set or the new one, each read back by quatbatch and by the independent
  struct decoder of tests/gltf_reference.py; the next run cleans up.
* Buffer and image files: only regular files are read (a FIFO never blocks),
  exactly ``byteLength`` bytes (a 6 GB sparse file behind a small buffer, a
  huge ``byteLength`` behind a small file, under an address-space limit), and
  every odd URI is a one-line ValueError naming the file and the entry.
* Hygiene: a replaced file keeps its permission bits; stale temporaries of
  dead writers are removed by the next write into their folder, nothing else.

The expected values are hand-written glTF bytes (json + struct here), the
reference decoders, or exact documented messages.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import signal
import socket
import stat
import struct
import subprocess
import sys
import textwrap
import types
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA
from gltf_reference import assert_file_holds, raw_json_and_bin, ref_animations

from quatbatch import cli
from quatbatch.io import _atomic, bvh, gltf

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
CESIUM = SHARED_DATA / "gltf" / "CesiumMan" / "CesiumMan.glb"
needs_data = pytest.mark.skipif(not CESIUM.is_file(), reason=f"no shared data at {SHARED_DATA}")
posix = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork, FIFOs and SIGKILL")
TEMPORARY = re.compile(r"\..+\.\d+-[0-9a-f]{8}-[0-9a-f]{12}\.tmp")

#: The one rotation channel of `hand_made`: key times and (x, y, z, w) values as stored.
TIMES = np.array([0.0, 1.0], np.float32)
XYZW = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.6, 0.0, 0.8]], np.float32)


def hand_made(folder: Path, name: str = "a.gltf", bin_name: str = "a.bin", **buffer) -> Path:
    """A .gltf with one node, one rotation channel, its 40 bytes in `bin_name` (json + struct)."""
    folder.mkdir(parents=True, exist_ok=True)
    data = struct.pack("<2f", *TIMES) + struct.pack("<8f", *XYZW.ravel())
    (folder / bin_name).write_bytes(data)
    doc = {
        "asset": {"version": "2.0"},
        "nodes": [{"name": "n"}],
        "buffers": [{"uri": bin_name, "byteLength": 40, **buffer}],
        "bufferViews": [{"buffer": 0, "byteLength": 8}, {"buffer": 0, "byteOffset": 8,
                                                         "byteLength": 32}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR",
             "min": [0.0], "max": [1.0]},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC4"},
        ],
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}}],
                        "samplers": [{"input": 0, "output": 1}]}],
    }  # fmt: skip
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def assert_hand_made(anims) -> None:
    [anim] = anims
    [ch] = anim.channels
    np.testing.assert_array_equal(ch.times, TIMES)
    np.testing.assert_array_equal(ch.values, XYZW[:, [3, 0, 1, 2]])  # w first


def edited(path: Path, change) -> Path:
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    return path


def one_line_error(exc: pytest.ExceptionInfo, path: Path) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg, msg
    return msg


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail with TimeoutError if the block blocks for `seconds` (SIGALRM interrupts a read)."""

    def fail(signum, frame):
        raise TimeoutError(f"blocked for {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def run_python(code: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(TESTS)])}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, env=env, timeout=timeout)  # fmt: skip


# --------------------------------------------------------------------------- kills mid-write


def _referenced(folder: Path, main: str) -> set[str]:
    """The relative paths of the files the .gltf `main` in `folder` names by URI."""
    doc = json.loads((folder / main).read_text())
    names = {main}
    for key in ("buffers", "images"):
        for obj in doc.get(key, []):
            uri = obj.get("uri", "")
            if uri and not uri.startswith("data:"):
                names.add(uri)
    return names


def _files(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def _decoded(folder: Path, main: str):
    """The animations of `main` as quatbatch reads them and as the struct decoder reads them."""
    ours = [
        (a.name, [(c.node, c.path, c.interpolation, c.times.tolist(), c.values.tolist())
                  for c in a.channels])
        for a in gltf.load_animations(folder / main)
    ]  # fmt: skip
    ref = [  # float64 there: quatbatch's numbers are the same rounded once to float32
        (name, [(c["node"], c["path"], c["interpolation"], np.float32(c["times"]).tolist(),
                 np.float32(c["values"]).tolist()) for c in chans])
        for name, chans in ref_animations(folder / main)
    ]  # fmt: skip
    return ours, ref


def _which(snapshot: Path, main: str, old: Path, new: Path, decoded: dict) -> str:
    """'old' or 'new': the set `snapshot` holds, complete and read back alike by both readers."""
    body = (snapshot / main).read_bytes()
    matches = [name for name, ref in (("old", old), ("new", new))
               if body == (ref / main).read_bytes()]  # fmt: skip
    assert len(matches) == 1, f"{snapshot.name}: {main} is neither the old nor the new file"
    ref = old if matches[0] == "old" else new
    for name in _referenced(ref, main):
        assert (snapshot / name).read_bytes() == (ref / name).read_bytes(), (snapshot.name, name)
    assert _decoded(snapshot, main) == decoded[matches[0]], snapshot.name
    return matches[0]


SCENARIOS = [
    pytest.param("glb_to_pair", marks=needs_data),
    pytest.param("gltf_copies", marks=needs_data),
    "compress_pair",
]


@posix
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_a_kill_at_every_step_of_a_pair_write_leaves_the_old_pair_or_the_new(tmp_path, scenario):
    out = tmp_path / scenario
    done = subprocess.run([sys.executable, str(TESTS / "kill_steps.py"), scenario, str(out)],
                          capture_output=True, text=True, timeout=900,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    info = json.loads((out / "steps.json").read_text())
    main, steps = info["main"], info["steps"]
    assert steps >= 4  # temporary and rename of a .bin, then of the .gltf, at least
    assert all(os.WIFSIGNALED(s) and os.WTERMSIG(s) == signal.SIGKILL for s in info["statuses"])
    old, new = out / "old", out / "new"
    decoded = {"old": _decoded(old, main), "new": _decoded(new, main)}
    assert decoded["old"][0] == decoded["old"][1] and decoded["new"][0] == decoded["new"][1]
    assert decoded["old"] != decoded["new"]
    if scenario != "compress_pair":  # both sets hold exactly what was written, by both readers
        expected = gltf.load_animations(CESIUM)
        slowed = [gltf.Animation(a.name, [gltf.Channel(c.node, c.node_name, c.path,
                  c.interpolation, 2.0 * c.times, c.values) for c in a.channels])
                  for a in expected]  # fmt: skip
        assert_file_holds(old / main, slowed)
        assert_file_holds(new / main, expected)
    # the complete write removes the old .gltf's own files, and only those
    if scenario == "gltf_copies":  # copies of the source's files: the user's names, kept
        assert _files(new) == _referenced(new, main) | _files(old)
        assert any("/" in name for name in _referenced(new, main))  # tex/ was created
    else:
        assert _files(new) == _referenced(new, main)
        assert (_referenced(old, main) - _referenced(new, main)).isdisjoint(_files(new))
    kinds = [_which(out / f"kill-{k}", main, old, new, decoded) for k in range(1, steps + 1)]
    commit = kinds.count("old")
    assert commit >= 1 and kinds == ["old"] * commit + ["new"] * (steps - commit), kinds
    for k in range(1, steps + 1):
        leftovers = _files(out / f"kill-{k}") - _files(old) - _files(new)
        assert all(TEMPORARY.fullmatch(Path(n).name) for n in leftovers), (k, leftovers)
        retry = out / f"retry-{k}"  # the next run: the new set, and no temporary left
        assert _which(retry, main, old, new, decoded) == "new"
        assert _files(retry) <= _files(old) | _files(new), k


def test_compress_checks_the_temporary_file_beside_its_output(tmp_path, monkeypatch):
    import quatbatch as qb
    from quatbatch.compress import api, compress

    t = np.linspace(0.0, 1.0, 21)
    src = gltf.save_scene(tmp_path / "src.glb", [gltf.Node("root"), gltf.Node("arm", 0)],
                          [gltf.Animation("a", [gltf.Channel(1, "arm", "rotation", "LINEAR", t,
                                                qb.from_axis_angle([0, 0, 1.0], t))])])  # fmt: skip
    real, seen = api._measure, []

    def measure(path, *args):
        seen.append((path.name, sorted(p.name for p in path.parent.iterdir())))
        return real(path, *args)

    monkeypatch.setattr(api, "_measure", measure)
    compress(src, tmp_path / "c.gltf", precision=1e-3, shell=0.1)
    [(name, listing)] = seen
    assert name.startswith(".c.gltf.") and TEMPORARY.fullmatch(name)
    assert not any((tmp_path / n).is_dir() for n in listing)  # no staging folder to strand
    [bin_name] = [n for n in listing if n.endswith(".bin")]
    assert sorted(listing) == sorted(["src.glb", name, bin_name])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["src.glb", "c.gltf", bin_name])


def test_a_failed_commit_removes_the_files_it_made_and_keeps_the_old_set(tmp_path):
    from quatbatch.io._atomic import commit_files

    main, shared, fresh = tmp_path / "m.txt", tmp_path / "s.bin", tmp_path / "f.bin"
    commit_files(main, b"old", {shared: b"shared"})

    def refuse(tmp):
        assert tmp.parent == tmp_path and fresh.read_bytes() == b"fresh"
        raise ValueError("bound exceeded")

    with pytest.raises(ValueError, match="bound exceeded"):
        commit_files(main, b"new", {shared: b"shared", fresh: b"fresh"}, remove=[shared],
                     check=refuse)  # fmt: skip
    assert main.read_bytes() == b"old" and shared.read_bytes() == b"shared"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.txt", "s.bin"]


def test_the_files_beside_a_gltf_are_named_by_content_and_uri_encoded(tmp_path):
    src = hand_made(tmp_path)
    glb = tmp_path / "x.glb"
    gltf.save_animations(src, glb, gltf.load_animations(src))
    dst = tmp_path / "a%20b c.gltf"  # a "%" and a space in the name: the URIs escape both
    gltf.save_animations(glb, dst, gltf.load_animations(glb))
    doc, _ = raw_json_and_bin(dst)
    [uri] = [b["uri"] for b in doc["buffers"]]
    [name] = [p.name for p in tmp_path.iterdir() if p.name.startswith("a%20b c.")
              and p.suffix == ".bin"]  # fmt: skip
    digest = hashlib.sha256((tmp_path / name).read_bytes()).hexdigest()[:16]
    assert name == f"a%20b c.{digest}.bin" and uri == f"a%2520b%20c.{digest}.bin"
    assert_hand_made(gltf.load_animations(dst))
    expected = gltf.Channel(0, "n", "rotation", "LINEAR", TIMES, XYZW[:, [3, 0, 1, 2]])
    assert_file_holds(dst, [gltf.Animation(None, [expected])])  # the reference readers unquote


# --------------------------------------------------------------------------- FIFOs and odd files


@posix
def test_a_fifo_named_as_a_buffer_is_refused_without_blocking(tmp_path, capsys):
    src = hand_made(tmp_path, bin_name="data.bin")
    os.mkfifo(tmp_path / "fifo.bin")
    edited(src, lambda d: d["buffers"][0].update(uri="fifo.bin"))
    with deadline(20), pytest.raises(ValueError) as exc:
        gltf.load_animations(src)
    msg = one_line_error(exc, src)
    assert re.search(r"buffers\[0\]: cannot read buffer file .*fifo\.bin \(a FIFO, not a "
                     r"regular file\)", msg)  # fmt: skip
    with deadline(20):
        code = cli.main(["info", str(src)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1 and "a FIFO, not a regular file" in err


@posix
def test_a_fifo_named_as_an_image_is_refused_without_blocking(tmp_path):
    src = edited(hand_made(tmp_path), lambda d: d.update(images=[{"uri": "fifo.png"}]))
    os.mkfifo(tmp_path / "fifo.png")
    with deadline(20), pytest.raises(ValueError) as exc:  # .glb: every image is embedded
        gltf.save_animations(src, tmp_path / "x.glb", gltf.load_animations(src))
    assert re.search(r"images\[0\]: cannot read image file .*fifo\.png \(a FIFO",
                     one_line_error(exc, src))  # fmt: skip
    with deadline(20), pytest.raises(ValueError, match=r"images\[0\].*a FIFO"):  # copied
        gltf.save_animations(src, tmp_path / "o" / "x.gltf", gltf.load_animations(src))
    assert not (tmp_path / "x.glb").exists() and not (tmp_path / "o").exists()


@posix
def test_a_fifo_swapped_in_after_the_name_check_is_refused_by_its_descriptor(tmp_path,
                                                                              monkeypatch):
    src = hand_made(tmp_path, bin_name="data.bin")
    os.mkfifo(tmp_path / "fifo.bin")
    edited(src, lambda d: d["buffers"][0].update(uri="fifo.bin"))
    regular = os.stat(tmp_path / "data.bin")
    lying = types.ModuleType("os")
    lying.__dict__.update(vars(os))
    lying.stat = lambda p, *a, **k: regular if Path(p).name == "fifo.bin" else os.stat(p, *a, **k)
    monkeypatch.setattr(_atomic, "os", lying)  # the name says "regular file" ...
    with deadline(20), pytest.raises(ValueError, match=r"fifo\.bin \(a FIFO, not a regular"):
        gltf.load_animations(src)  # ... the opened descriptor says FIFO, and open did not block


def test_a_folder_named_as_a_buffer_is_refused(tmp_path):
    src = edited(hand_made(tmp_path), lambda d: d["buffers"][0].update(uri="sub"))
    (tmp_path / "sub").mkdir()
    with pytest.raises(ValueError) as exc:
        gltf.load_animations(src)
    assert re.search(r"buffers\[0\]: cannot read buffer file .*sub \(a folder, not a regular",
                     one_line_error(exc, src))  # fmt: skip


def test_an_unreadable_buffer_file_is_a_one_line_error_naming_it(tmp_path, monkeypatch):
    src = hand_made(tmp_path)
    real_open = os.open

    def denied(path, flags, *args, **kwargs):
        if Path(path).name == "a.bin":
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)

    denying = types.ModuleType("os")
    denying.__dict__.update(vars(os))
    denying.open = denied
    monkeypatch.setattr(_atomic, "os", denying)
    with pytest.raises(ValueError) as exc:
        gltf.load_animations(src)
    assert re.search(r"buffers\[0\]: cannot read buffer file .*a\.bin \(Permission denied\)",
                     one_line_error(exc, src))  # fmt: skip


def _without_dac_override() -> None:
    """preexec_fn: drop CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH, so that root (CI) obeys modes.

    (Dropped from the bounding set, they are gone from the program the child then runs.)
    """
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux's prctl")
def test_a_buffer_file_without_read_permission_is_a_one_line_error(tmp_path):
    src = hand_made(tmp_path)
    (tmp_path / "a.bin").chmod(0)
    code = ("import sys\nfrom quatbatch.io import gltf\n"
            "try:\n    gltf.load_animations(sys.argv[1])\n"
            "except ValueError as exc:\n    print(exc)\n")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code, str(src)], capture_output=True, text=True,
                          timeout=300, preexec_fn=_without_dac_override)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    [line] = done.stdout.splitlines()
    assert line.startswith(f"{src}: buffers[0]: cannot read buffer file ")
    assert line.endswith("a.bin (Permission denied).")


@pytest.mark.parametrize(
    ("uri", "match"),
    [
        ("a%00.bin", r"buffers\[0\]: uri 'a%00\.bin' holds a NUL byte \(%00\)"),
        ("a%ff.bin", r"buffers\[0\]: uri 'a%ff\.bin' is not percent-encoded UTF-8"),
        ("x" * 300 + ".bin", r"buffers\[0\]: cannot read buffer file .*\.\.\..*x\.bin \(File "
                             r"name too long\)"),
    ],
    ids=["nul", "not-utf8", "name-too-long"],
)
def test_odd_buffer_uris_are_one_line_errors_naming_the_file(tmp_path, uri, match):
    src = edited(hand_made(tmp_path), lambda d: d["buffers"][0].update(uri=uri))
    for outside in (False, True):
        with pytest.raises(ValueError) as exc:
            gltf.load_animations(src, allow_outside_paths=outside)
        assert re.search(match, one_line_error(exc, src)), str(exc.value)


@pytest.mark.parametrize(
    ("uri", "match"),
    [("i%00.png", r"images\[0\]: uri 'i%00\.png' holds a NUL byte"),
     ("i%ff.png", r"images\[0\]: uri 'i%ff\.png' is not percent-encoded UTF-8")],
    ids=["nul", "not-utf8"],
)  # fmt: skip
def test_odd_image_uris_are_one_line_errors_naming_the_file(tmp_path, uri, match):
    src = edited(hand_made(tmp_path), lambda d: d.update(images=[{"uri": uri}]))
    for dst in (tmp_path / "x.glb", tmp_path / "o" / "x.gltf"):  # embedded; copied
        with pytest.raises(ValueError) as exc:
            gltf.save_animations(src, dst, gltf.load_animations(src))
        assert re.search(match, one_line_error(exc, src)), str(exc.value)


@posix
def test_a_symbolic_link_loop_as_a_buffer_is_a_one_line_error(tmp_path):
    src = edited(hand_made(tmp_path), lambda d: d["buffers"][0].update(uri="loop.bin"))
    (tmp_path / "loop.bin").symlink_to("loop.bin")
    for outside, match in ((False, r"cannot resolve uri 'loop\.bin'"),
                           (True, r"cannot read buffer file .*loop\.bin \(Too many levels")):
        with pytest.raises(ValueError) as exc:
            gltf.load_animations(src, allow_outside_paths=outside)
        assert re.search(r"buffers\[0\]: " + match, one_line_error(exc, src)), str(exc.value)


# --------------------------------------------------------------------------- sizes


def test_a_byte_length_beyond_the_file_is_refused_before_allocating_it(tmp_path):
    src = edited(hand_made(tmp_path), lambda d: d["buffers"][0].update(byteLength=2**40))
    with pytest.raises(ValueError) as exc:
        gltf.load_animations(src)
    assert re.search(r"buffers\[0\]: byteLength is 1099511627776 but its data has 40 bytes "
                     r"\(file .*a\.bin\)", one_line_error(exc, src))  # fmt: skip


@posix
def test_big_files_are_read_to_byte_length_or_refused_in_one_line_under_a_memory_limit(tmp_path):
    # a 6 GB sparse .bin behind a 40-byte buffer, a 1 TiB byteLength, a 6 GB .glb and .bvh:
    # in a child whose address space allows 1.5 GiB more than it uses after the imports
    src = hand_made(tmp_path / "a")
    with open(tmp_path / "a" / "a.bin", "r+b") as fh:
        fh.truncate(6 * 2**30)
    huge = edited(hand_made(tmp_path / "b"), lambda d: d["buffers"][0].update(byteLength=2**40))
    for name in ("big.glb", "big.bvh"):
        with open(tmp_path / name, "wb") as fh:
            fh.truncate(6 * 2**30)
    done = run_python(f"""
        import json, resource, sys
        from pathlib import Path
        from quatbatch import cli
        from quatbatch.io import gltf
        vm = [int(line.split()[1]) for line in open("/proc/self/status")
              if line.startswith("VmSize:")][0] * 1024
        resource.setrlimit(resource.RLIMIT_AS, (vm + 3 * 2**29, resource.RLIM_INFINITY))
        out = {{}}
        [anim] = gltf.load_animations({str(src)!r})
        out["times"] = anim.channels[0].times.tolist()
        out["values"] = anim.channels[0].values.tolist()
        for key, path in (("huge", {str(huge)!r}), ("glb", {str(tmp_path / "big.glb")!r})):
            try:
                gltf.load_animations(path)
            except ValueError as exc:
                out[key] = str(exc)
        print(json.dumps(out))
        sys.stdout.flush()
        cli.main(["info", {str(tmp_path / "big.glb")!r}, {str(tmp_path / "big.bvh")!r}])
    """)
    assert done.stdout, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[0])
    np.testing.assert_array_equal(out["times"], TIMES)
    np.testing.assert_array_equal(out["values"], XYZW[:, [3, 0, 1, 2]])
    assert out["huge"] == (f"{huge}: buffers[0]: byteLength is 1099511627776 but its data has "
                           f"40 bytes (file {huge.parent / 'a.bin'}).")  # fmt: skip
    assert out["glb"] == f"{tmp_path / 'big.glb'}: too large to load (6,442,450,944 bytes)."
    errors = [line for line in done.stderr.splitlines() if "error:" in line]
    assert errors == [
        f"quatbatch: error: {tmp_path / 'big.glb'}: too large to load (6,442,450,944 bytes).",
        f"quatbatch: error: {tmp_path / 'big.bvh'}: too large to load (out of memory)",
    ]
    assert "Traceback" not in done.stderr


def test_an_out_of_memory_error_is_one_line_naming_the_file():
    from quatbatch.cli._runner import one_line

    assert one_line(MemoryError(), "walk.bvh") == "walk.bvh: too large to load (out of memory)"


# --------------------------------------------------------------------------- hygiene


def _umask_default() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def test_a_replaced_output_keeps_its_permission_bits_and_a_new_one_gets_the_umask(tmp_path):
    src = hand_made(tmp_path)
    glb = tmp_path / "x.glb"
    gltf.save_animations(src, glb, gltf.load_animations(src))
    assert stat.S_IMODE(glb.stat().st_mode) == _umask_default()
    glb.chmod(0o600)
    assert cli.main(["convert", str(src), str(glb), "--force"]) == 0
    assert stat.S_IMODE(glb.stat().st_mode) == 0o600
    pair = tmp_path / "p.gltf"
    gltf.save_animations(glb, pair, gltf.load_animations(glb))
    pair.chmod(0o640)
    [a] = gltf.load_animations(glb)
    later = [gltf.Animation(a.name, [gltf.Channel(c.node, c.node_name, c.path, c.interpolation,
                                                  c.times + 1.0, c.values) for c in a.channels])]
    gltf.save_animations(glb, pair, later)  # other bytes: a new .bin beside the new .gltf
    assert stat.S_IMODE(pair.stat().st_mode) == 0o640
    [bin_uri] = [b["uri"] for b in raw_json_and_bin(pair)[0]["buffers"]]  # the set's new file
    assert stat.S_IMODE((tmp_path / bin_uri).stat().st_mode) == 0o640
    motion = bvh.loads("HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation "
                       "Yrotation\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\n"
                       "Frame Time: 0.1\n0 0 0\n")  # fmt: skip
    target = tmp_path / "w.bvh"
    bvh.save(target, motion)
    target.chmod(0o604)
    bvh.save(target, motion)
    assert stat.S_IMODE(target.stat().st_mode) == 0o604


def _dead_pid() -> int:
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout)  # fmt: skip


@posix
def test_stale_temporaries_of_dead_writers_are_removed_by_the_next_write(tmp_path):
    host = f"{zlib.crc32(socket.gethostname().encode('utf-8', 'replace')):08x}"
    other_host = f"{(int(host, 16) + 1) % 2**32:08x}"
    dead, alive = _dead_pid(), os.getppid()
    names = {
        f".out.glb.{dead}-{host}-0123456789ab.tmp": False,  # its writer was killed: removed
        f".other.bin.{dead}-{host}-0123456789ab.tmp": False,  # another target, same folder
        f".out.glb.{alive}-{host}-0123456789ab.tmp": True,  # a running writer's: kept
        f".out.glb.{dead}-{other_host}-0123456789ab.tmp": True,  # another host's: kept
        f".out.glb.{'9' * 30}-{host}-0123456789ab.tmp": True,  # no such process id: kept
        ".out.glb.0123456789ab.tmp": True,  # not our pattern: kept
        f"out.glb.{dead}-{host}-0123456789ab.tmp": True,  # no leading dot: kept
    }
    (tmp_path / "o").mkdir()
    for name in names:
        (tmp_path / "o" / name).write_bytes(b"partial")
    src = hand_made(tmp_path)
    assert cli.main(["convert", str(src), str(tmp_path / "o" / "out.glb")]) == 0
    kept = {p.name for p in (tmp_path / "o").iterdir()}
    assert kept == {"out.glb"} | {n for n, keep in names.items() if keep}
    assert_hand_made(gltf.load_animations(tmp_path / "o" / "out.glb"))


def test_a_missing_output_folder_names_the_output_not_the_temporary(tmp_path):
    from quatbatch.io._atomic import atomic_write

    target = tmp_path / "nope" / "x.bin"
    with pytest.raises(FileNotFoundError) as exc:
        atomic_write(target, b"x")
    assert exc.value.filename == str(target)


@pytest.mark.parametrize("command", ["convert", "resample", "reduce", "compress"])
def test_help_says_missing_output_folders_are_created(capsys, command):
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "missing folders are created" in text
