"""Kill a writer at every step of a multi-file write: ``python kill_steps.py SCENARIO OUT``.

For the tests of tests/test_file_safety.py. The steps are the writer's file
system mutations, observed from outside the library: every call that
creates, opens for writing, renames, links, chmods or removes a file or a
folder (``os.open`` with a creating or writing flag, ``open()`` in a writing
mode, ``os.replace``, ``os.rename``, ``os.link``, ``os.unlink``,
``os.mkdir``, ``os.rmdir``, ...). A forked child runs the write of SCENARIO
into ``OUT/work`` and SIGKILLs itself just before its k-th step, for every k;
each time the folder starts as the old state (``OUT/old``) and is copied
after the kill to ``OUT/kill-<k>``; then the same write runs again to the end
(the next run after a crash) and the folder is copied to ``OUT/retry-<k>``.
``OUT/new`` is the complete write from the old state; ``OUT/steps.json`` the
number of steps, the wait status of each killed child and the scenario's
main file name. Every write runs in a forked child of this process, which
itself never writes into ``OUT/work``.

Scenarios (glTF written beside the main file, so the set of files matters):

``glb_to_pair``: ``quatbatch convert CesiumMan.glb pair.gltf --force`` (the
CLI, in-process) over a ``pair.gltf`` that ``save_animations`` wrote from the
same file with every key time doubled: a ``.bin`` and a JPEG beside it.

``gltf_copies``: ``save_animations(src/man.gltf, work/out.gltf)``, where
``man.gltf`` is a CesiumMan pair whose image lies in ``src/tex/``: the buffer
and image files are copied into ``work`` (``work/tex/`` created), over an
``out.gltf`` written from another pair (times doubled) with its own copies.

``compress_pair``: ``compress(src.glb, work/c.gltf)`` at a tight precision
over a ``c.gltf`` that compress wrote at a loose one.
"""

from __future__ import annotations

import builtins
import io
import json
import os
import shutil
import signal
import sys
from pathlib import Path

import numpy as np

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CESIUM = SHARED_DATA / "gltf" / "CesiumMan" / "CesiumMan.glb"
MAIN = {"glb_to_pair": "pair.gltf", "gltf_copies": "out.gltf", "compress_pair": "c.gltf"}

_WRITE_FLAGS = os.O_CREAT | os.O_TRUNC | os.O_WRONLY | os.O_RDWR | os.O_APPEND


def slowed(anims):
    """The animations with every key time doubled (other bytes, same structure)."""
    from quatbatch.io.gltf import Animation, Channel

    return [
        Animation(a.name, [Channel(c.node, c.node_name, c.path, c.interpolation, 2.0 * c.times,
                                   c.values, c.in_tangents, c.out_tangents)
                           for c in a.channels])
        for a in anims
    ]  # fmt: skip


def count_steps(work: Path, kill_at: int | None) -> list[int]:
    """Patch every call that mutates something under `work` to count it.

    The process SIGKILLs itself just before step `kill_at`. Calls on other
    paths (Numba's cache, the sources) are not steps.
    """
    count = [0]
    root = os.path.abspath(work) + os.sep

    def inside(*paths) -> bool:
        return any(isinstance(p, (str, os.PathLike)) and
                   os.path.abspath(os.fspath(p)).startswith(root) for p in paths)  # fmt: skip

    def wrap(fn, mutates=lambda *a, **k: inside(*a[:2])):
        def patched(*args, **kwargs):
            if mutates(*args, **kwargs):
                count[0] += 1
                if count[0] == kill_at:
                    os.kill(os.getpid(), signal.SIGKILL)
            return fn(*args, **kwargs)

        return patched

    for name in ("replace", "rename", "renames", "link", "symlink", "unlink", "remove",
                 "rmdir", "removedirs", "mkdir", "makedirs", "chmod", "truncate"):  # fmt: skip
        if hasattr(os, name):
            setattr(os, name, wrap(getattr(os, name)))
    os.open = wrap(
        os.open, lambda path, flags, *a, **k: bool(flags & _WRITE_FLAGS) and inside(path)
    )

    def writing(file, mode="r", *a, **k):
        return inside(file) and any(c in mode for c in "wax+")

    builtins.open = io.open = wrap(io.open, writing)
    return count


def scenario_write(name: str, src_dir: Path, work: Path, new: bool) -> None:
    """The write of scenario `name` into `work`: the old one (``new=False``) or the new one."""
    from quatbatch import cli
    from quatbatch.compress import compress
    from quatbatch.io.gltf import load_animations, save_animations

    if name == "glb_to_pair":
        if new:
            code = cli.main(["convert", str(CESIUM), str(work / "pair.gltf"), "--force"])
            if code:
                raise SystemExit(f"convert failed: {code}")
        else:
            save_animations(CESIUM, work / "pair.gltf", slowed(load_animations(CESIUM)))
    elif name == "gltf_copies":
        src = src_dir / ("new" if new else "old") / "man.gltf"
        save_animations(src, work / "out.gltf", load_animations(src))
    else:
        compress(src_dir / "src.glb", work / "c.gltf", precision=1e-4 if new else 1e-2, shell=0.1)


def prepare_sources(name: str, src_dir: Path) -> None:
    """The scenario's source files (in their own folders, never `work`)."""
    from quatbatch.io.gltf import load_animations, save_animations

    if name == "gltf_copies":
        anims = load_animations(CESIUM)
        for which, keys in (("new", anims), ("old", slowed(anims))):
            folder = src_dir / which
            folder.mkdir(parents=True)
            save_animations(CESIUM, folder / "man.gltf", keys)
            if which == "new":  # its image in a subfolder: the copy makes work/tex/
                doc = json.loads((folder / "man.gltf").read_text())
                (folder / "tex").mkdir()
                for image in doc["images"]:
                    os.replace(folder / image["uri"], folder / "tex" / image["uri"])
                    image["uri"] = "tex/" + image["uri"]
                (folder / "man.gltf").write_text(json.dumps(doc))
    elif name == "compress_pair":
        import quatbatch as qb
        from quatbatch.io.gltf import Animation, Channel, Node, save_scene

        src_dir.mkdir(parents=True)
        t = np.linspace(0.0, 2.0, 61)
        bend = qb.from_axis_angle([0.0, 0.0, 1.0], np.sin(3.0 * t))
        twist = qb.from_axis_angle([1.0, 0.0, 0.0], 0.5 * t * t)
        nodes = [Node("root"), Node("arm", 0, translation=[1.0, 0.0, 0.0]),
                 Node("hand", 1, translation=[1.0, 0.0, 0.0])]  # fmt: skip
        save_scene(src_dir / "src.glb", nodes, [Animation("a", [
            Channel(1, "arm", "rotation", "LINEAR", t, bend),
            Channel(2, "hand", "rotation", "LINEAR", t, twist)])])  # fmt: skip


def in_child(fn, work: Path, kill_at: int | None = None, counting: bool = False) -> tuple[int, int]:
    """Run `fn` in a forked child; (its wait status, the steps it counted when `counting`)."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        code = 0
        try:
            os.close(read)
            count = count_steps(work, kill_at) if counting or kill_at else [0]
            fn()
            os.write(write, str(count[0]).encode())
        except BaseException as exc:  # reported to the parent by the exit code
            print(f"child failed: {exc!r}", file=sys.stderr, flush=True)
            code = 3
        finally:
            os._exit(code)
    os.close(write)
    with os.fdopen(read) as fh:
        text = fh.read()
    _, status = os.waitpid(pid, 0)
    return status, int(text) if text else -1


def ok(status: int) -> None:
    if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
        raise SystemExit(f"a write failed (wait status {status})")


def main(name: str, out: Path) -> None:
    src_dir, work = out / "src", out / "work"
    work.mkdir(parents=True)

    def write(new: bool):
        return lambda: scenario_write(name, src_dir, work, new)

    ok(in_child(lambda: prepare_sources(name, src_dir), work)[0])
    ok(in_child(write(False), work)[0])
    shutil.copytree(work, out / "old")
    status, steps = in_child(write(True), work, counting=True)
    ok(status)
    shutil.copytree(work, out / "new")
    statuses = []
    for k in range(1, steps + 1):
        shutil.rmtree(work)
        shutil.copytree(out / "old", work)
        status, _ = in_child(write(True), work, kill_at=k)
        statuses.append(status)
        shutil.copytree(work, out / f"kill-{k}")
        ok(in_child(write(True), work)[0])
        shutil.copytree(work, out / f"retry-{k}")
    (out / "steps.json").write_text(
        json.dumps({"steps": steps, "statuses": statuses, "main": MAIN[name]})
    )


if __name__ == "__main__":
    main(sys.argv[1], Path(sys.argv[2]))
