"""``BENCHMARKS.md`` and ``benchmarks/bench.png`` rendered from the measured results; no timing.

What the benchmarks measured is kept as data in ``benchmarks/results/`` (committed):
``report.json`` (``python -m benchmarks.report``), ``small_calls.json``
(``python -m benchmarks.small_calls --write``), ``compression.json``
(``python -m benchmarks.compression --write``), ``fitting.json`` (``python -m
benchmarks.fitting --write``), ``compile_cost.json``
(``python -m benchmarks.compile_cost --before ... --write``), and ``written.md``,
the sections written by hand about a measurement (copied as they are). Each
measuring command saves its file and renders the report again; this module is
the one writer of the report.

``python -m benchmarks.render`` writes both files; ``--check`` writes nothing
and fails, naming the file, when either is not what the results render to
(``tests/test_benchmarks_rendered.py`` runs it in the test suite). The plot
records the digest of the ``report.json`` it was drawn from (a PNG text chunk),
so checking it needs no matplotlib and no pixel comparison.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import struct
import sys
from pathlib import Path
from typing import Any

from . import compile_cost, compression, fitting, report, small_calls
from .harness import REPO, REPORT, RESULTS

PLOT = REPO / "benchmarks" / "bench.png"
#: The PNG text key under which the plot records its data's digest.
DIGEST_KEY = "quatbatch-results-sha256"


def load(name: str, results: Path = RESULTS) -> dict[str, Any]:
    """One measuring command's results (``results/<name>.json``)."""
    return json.loads((results / f"{name}.json").read_text(encoding="utf-8"))


def document(results: Path = RESULTS) -> str:
    """The whole of ``BENCHMARKS.md``, from the results in `results`."""
    parts = [
        report.markdown(report.from_json(load("report", results))),
        small_calls.markdown(load("small_calls", results)),
        compression.markdown(load("compression", results)),
        fitting.markdown(load("fitting", results)),
        (results / "written.md").read_text(encoding="utf-8"),
        compile_cost.section(load("compile_cost", results)),
    ]
    return "\n".join(p.rstrip("\n") + "\n" for p in parts)


def digest(results: Path = RESULTS) -> str:
    """The sha256 of ``report.json``, the plot's data."""
    return hashlib.sha256((results / "report.json").read_bytes()).hexdigest()


def png_text(path: Path) -> dict[str, str]:
    """The ``tEXt`` chunks of a PNG file, key -> text (no image library needed)."""
    data = path.read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG file")
    found, at = {}, 8
    while at + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[at:at + 8])
        if kind == b"tEXt":
            key, _, text = data[at + 8:at + 8 + length].partition(b"\0")
            found[key.decode("latin-1")] = text.decode("latin-1")
        at += 12 + length
    return found


def stale(results: Path = RESULTS, doc: Path = REPORT, plot: Path = PLOT) -> list[str]:
    """What is not what `results` render to, one line each (empty: both are current)."""
    problems = []
    if not doc.exists() or doc.read_text(encoding="utf-8") != document(results):
        problems.append(f"{doc.name} is not what benchmarks/results/ renders to")
    if not plot.exists() or png_text(plot).get(DIGEST_KEY) != digest(results):
        problems.append(f"{plot.name} was not drawn from benchmarks/results/report.json")
    return problems


def write(results: Path = RESULTS, doc: Path = REPORT, plot: Path | None = PLOT) -> list[Path]:
    """Render ``BENCHMARKS.md`` (and, with `plot`, the plot); the files written."""
    doc.write_text(document(results), encoding="utf-8")
    written = [doc]
    if plot is not None:
        res = report.from_json(load("report", results))
        if report.plot(res, plot, metadata={DIGEST_KEY: digest(results)}):
            written.append(plot)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.render",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if either file is stale")  # fmt: skip
    parser.add_argument("--no-plot", action="store_true", help="only BENCHMARKS.md")
    args = parser.parse_args(argv)
    if args.check:
        problems = stale()
        for line in problems:
            print(f"stale: {line} (run python -m benchmarks.render)", file=sys.stderr)
        return 1 if problems else 0
    for path in write(plot=None if args.no_plot else PLOT):
        print(f"wrote {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
