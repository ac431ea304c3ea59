"""The argument parser of the ``quatbatch`` command."""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from typing import NoReturn

import numpy as np

from quatbatch.cli._common import PROG


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``quatbatch CMD: error: ... (see --help)``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def _order(text: str) -> str:
    s = text.upper()
    if len(s) != 3 or any(a not in "XYZ" for a in s) or s[0] == s[1] or s[1] == s[2]:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a rotation order (three of X, Y, Z, consecutive axes different, "
            "such as ZYX or ZXY)"
        )
    return s


def _number(*, positive: bool) -> Callable[[str], float]:
    """An argparse type: a finite number, positive or (``positive=False``) at least 0."""
    need = "a positive number" if positive else "a number >= 0"

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (np.isfinite(x) and (x > 0 if positive else x >= 0)):
            raise argparse.ArgumentTypeError(f"{text!r} is not {need}")
        return x

    return parse


_positive = _number(positive=True)
_nonnegative = _number(positive=False)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``quatbatch`` command (one sub-parser per command)."""
    from quatbatch import __version__
    from quatbatch.cli import demo

    # loaded by name: quatbatch.compile runs every command, so it sits above the CLI
    compile_command = importlib.import_module("quatbatch.compile")

    parser = _Parser(
        prog=PROG,
        description="Batch quaternion tools for animation files (glTF 2.0 and BVH).",
        formatter_class=_Formatter,
        epilog="examples:\n"
        "  quatbatch info walk.bvh scenes/\n"
        "  quatbatch resample walk.bvh --fps 30 -o walk30.bvh\n"
        "  quatbatch reduce anims/ --tolerance 0.5 -o reduced/ --jobs 2\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --scheduler tcp://10.0.0.5:8786\n"
        "  quatbatch convert walk.bvh walk.glb\n"
        "  quatbatch demo\n"
        "  quatbatch compile --jobs 2\n"
        "run 'quatbatch COMMAND --help' for the options of each command",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="print tracebacks on errors")
    batch = argparse.ArgumentParser(add_help=False, parents=[common])
    batch.add_argument(
        "--allow-outside-paths",
        action="store_true",
        help="glTF: read buffer and image URIs that lead outside the file's folder "
        "(refused by default; use only for trusted asset libraries)",
    )
    batch.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=None,
        metavar="N",
        help="spread the files over N processes (0: one per CPU; default 1)",
    )
    batch.add_argument(
        "--progress",
        action="store_true",
        help="draw the progress bar on stderr even when it is not a terminal",
    )
    writes = argparse.ArgumentParser(add_help=False, parents=[batch])
    writes.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="output file (one input file) or folder (several, or a folder); missing "
        "folders are created",
    )
    writes.add_argument(
        "--force",
        "-f",
        action="store_true",
        help="replace existing outputs (a replaced file keeps its permissions)",
    )
    cluster = argparse.ArgumentParser(add_help=False)
    where = cluster.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="spread the files over the workers of the running Dask cluster at ADDRESS "
        "(e.g. tcp://10.0.0.5:8786); the workers must see the files at the same absolute "
        "paths and have quatbatch installed; --jobs is ignored (with a note)",
    )
    where.add_argument(
        "--dask",
        action="store_true",
        help="spread the files over a local Dask cluster started for the run: --jobs "
        "worker processes (default 2) of one thread each, closed at the end",
    )
    gltf_out = argparse.ArgumentParser(add_help=False)
    gltf_out.add_argument(
        "--quantize",
        choices=["int16", "int8"],
        help="store glTF rotation keys as normalized integers",
    )
    scene = argparse.ArgumentParser(add_help=False)
    scene.add_argument(
        "--no-bones",
        dest="bones",
        action="store_false",
        help="BVH to glTF: no stick-figure bone meshes, only the nodes",
    )
    scene.add_argument("--scale", type=_positive, default=1.0, metavar="S",
                       help="multiply offsets and positions by S (e.g. 0.01 for a BVH in cm to "
                            "a glTF in m); default 1")  # fmt: skip

    def add(name: str, help: str, epilog: str, parents: list) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, epilog=epilog,
                              parents=parents, formatter_class=_Formatter)  # fmt: skip

    p = add("info", "Describe animation files: channels or joints, keys, duration, fps, orders.",
            "examples:\n  quatbatch info walk.bvh\n  quatbatch info scenes/ 'more/*.glb'",
            [batch])  # fmt: skip
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")

    p = add(
        "resample",
        "Bake every channel to a uniform frame rate.",
        "glTF: every channel is sampled at FPS (from its first key, with its last key kept),\n"
        "cubic splines sampled exactly, and becomes LINEAR (STEP channels stay STEP).\n"
        "BVH: rotations resampled by slerp, positions linearly, written with the new\n"
        "frame time (the clip ends at the last whole frame).\n\n"
        "examples:\n  quatbatch resample walk.bvh --fps 30 -o walk30.bvh\n"
        "  quatbatch resample scenes/ --fps 60 -o baked/ --jobs 2\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --dask --jobs 4\n"
        "  quatbatch resample mocap/ --fps 30 -o baked/ --scheduler tcp://10.0.0.5:8786",
        [writes, gltf_out, cluster],
    )
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")
    p.add_argument("--fps", type=_positive, required=True, help="frames per second")

    p = add(
        "reduce",
        "Keyframe reduction of rotation channels within an angle tolerance.",
        "glTF: each LINEAR rotation channel keeps the fewest keys (greedy) such that\n"
        "slerp through them stays within the tolerance at every original key; other\n"
        "channels are copied. BVH stores every frame at a fixed rate, so a reduced BVH is\n"
        "written as glTF (.glb by default; -o x.bvh is an error). The report gives the keys\n"
        "before and after and the max error measured by resampling the kept keys at\n"
        "every original key time.\n\n"
        "examples:\n  quatbatch reduce walk.glb --tolerance 0.5 -o walk-reduced.glb\n"
        "  quatbatch reduce walk.bvh --tolerance 0.25 -o walk.glb\n"
        "  quatbatch reduce mocap/ --tolerance 0.5 -o reduced/ --dask",
        [writes, gltf_out, scene, cluster],
    )
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")
    p.add_argument("--tolerance", "-t", type=_nonnegative, required=True, metavar="DEG",
                   help="largest rotation error allowed, in degrees")  # fmt: skip

    p = add(
        "convert",
        "Convert BVH to glTF/GLB, glTF to BVH, or BVH to BVH in another rotation order.",
        "BVH -> glTF: one node per joint (translation = OFFSET), a LINEAR rotation\n"
        "channel per joint and a translation channel for the root, bone meshes so any\n"
        "viewer shows the skeleton. glTF -> BVH: the animated nodes (with the joints of\n"
        "their skins) and their ancestors up to a common root, whose own ancestors'\n"
        "transforms are baked into it, sampled at a uniform rate (--fps, or the key rate\n"
        "of the file), rotation order --order (default ZYX). BVH -> BVH needs --order.\n\n"
        "examples:\n  quatbatch convert walk.bvh walk.glb\n"
        "  quatbatch convert CesiumMan.glb cesium.bvh --order ZXY\n"
        "  quatbatch convert walk.bvh walk_zxy.bvh --order ZXY\n"
        "  quatbatch convert mocap/ -o gltf/ --to glb --jobs 2\n"
        "  quatbatch convert mocap/ -o gltf/ --scheduler tcp://10.0.0.5:8786",
        [batch, gltf_out, scene, cluster],
    )
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="IN",
        help="input files (folders, globs); the last is OUT (file or folder, created when "
        "missing) unless -o is given",
    )
    p.add_argument("-o", "--output", metavar="OUT",
                   help="output file or folder; missing folders are created")  # fmt: skip
    p.add_argument(
        "--force",
        "-f",
        action="store_true",
        help="replace existing outputs (a replaced file keeps its permissions)",
    )
    p.add_argument("--to", choices=["glb", "gltf", "bvh"], help="output format for a folder")
    p.add_argument("--order", type=_order, help="BVH rotation order to write, e.g. ZXY")
    p.add_argument("--fps", type=_positive, help="glTF -> BVH: frame rate (default: the keys')")
    p.add_argument(
        "--animation",
        metavar="N|NAME",
        help="glTF -> BVH: which animation (index or name; default 0)",
    )

    p = add(
        "compress",
        "Compress every channel under an object-space error bound (ACL's shell metric).",
        "Keeps the fewest keys (rotation, translation, scale; morph weights within\n"
        "--weights-tolerance) such that virtual vertices at --shell distance from every\n"
        "bone move by at most --precision in object space, through the whole hierarchy;\n"
        "rotations as int16 (int8 where the bound holds), translations and scales as\n"
        "float32. The written file is read back and checked at every source frame; if\n"
        "the bound does not hold, no file is left and the exit status is 1. Lengths are\n"
        "in the file's units (BVH: after --scale). BVH input is written as glTF (.glb).\n\n"
        "examples:\n  quatbatch compress walk.bvh -o walk.glb --precision 0.01 --shell 3\n"
        "  quatbatch compress mocap/ -o small/ --precision 0.0018 --shell 0.54 --report",
        [writes, scene, cluster],
    )
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, folders or glob patterns")
    p.add_argument("--precision", type=_positive, required=True, metavar="P",
                   help="largest shell-vertex displacement allowed, in the file's units")
    p.add_argument("--shell", type=_positive, required=True, metavar="D",
                   help="distance of the virtual vertices from each bone (ACL: 3 cm)")
    p.add_argument("--weights-tolerance", type=_nonnegative, default=1e-3, metavar="W",
                   help="largest morph-weight error allowed (default 0.001)")
    p.add_argument("--report", action="store_true",
                   help="also write <output stem>.report.json per file")  # fmt: skip

    p = add("demo", "The main job: a procedural walk, converted, resampled, reduced, written.",
            "examples:\n  quatbatch demo\n  quatbatch demo --out /tmp/demo --minutes 0.5",
            [common])  # fmt: skip
    demo.add_arguments(p)

    p = add("compile", "Compile every kernel into Numba's cache now (for images and workers).",
            "Compiles every kernel for float32 and float64, serial and parallel, so that a\n"
            "new process calls them without compiling (a container build step, or a shared\n"
            "NUMBA_CACHE_DIR for Dask workers); prints where the cache is and its size.\n\n"
            "examples:\n  quatbatch compile\n  quatbatch compile --jobs 2\n"
            "  NUMBA_CACHE_DIR=/opt/numba-cache quatbatch compile",
            [common])  # fmt: skip
    compile_command.add_arguments(p)
    return parser
