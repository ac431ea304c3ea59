"""BENCHMARKS.md and benchmarks/bench.png are what benchmarks/results/ renders to.

The measured figures are data (``benchmarks/results/*.json`` and the hand-written
``written.md``); ``python -m benchmarks.render`` is the one writer of the report and
the plot. A results file changed without rendering again, or a report edited by
hand, fails here (the plot by the digest of its data that it records).
"""

from __future__ import annotations

import json
import shutil
import sys
import zlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

render = pytest.importorskip("benchmarks.render", reason="the benchmarks need scipy")


def test_the_committed_report_and_plot_are_rendered_from_the_results():
    assert render.stale() == [], "run python -m benchmarks.render and commit both files"


def png_with_text(path: Path, text: dict[str, str]) -> None:
    """A 1x1 grey PNG with ``tEXt`` chunks, written by hand (the PNG spec's layout)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return len(data).to_bytes(4, "big") + kind + data + crc.to_bytes(4, "big")

    ihdr = (1).to_bytes(4, "big") * 2 + bytes([8, 0, 0, 0, 0])
    body = b"".join(chunk(b"tEXt", k.encode() + b"\0" + v.encode()) for k, v in text.items())
    idat = chunk(b"IDAT", zlib.compress(b"\x00\x80"))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + body + idat
                     + chunk(b"IEND", b""))  # fmt: skip


def test_png_text_reads_the_chunks_the_spec_lays_out(tmp_path):
    png_with_text(tmp_path / "a.png", {"Software": "x", render.DIGEST_KEY: "ab12"})
    assert render.png_text(tmp_path / "a.png") == {"Software": "x", render.DIGEST_KEY: "ab12"}
    (tmp_path / "b.png").write_bytes(b"GIF89a")
    with pytest.raises(ValueError, match="not a PNG file"):
        render.png_text(tmp_path / "b.png")


def test_a_changed_result_or_a_hand_edit_is_stale(tmp_path):
    results = tmp_path / "results"
    shutil.copytree(render.RESULTS, results)
    doc, plot = tmp_path / "B.md", tmp_path / "bench.png"
    doc.write_text(render.document(results), encoding="utf-8")
    png_with_text(plot, {render.DIGEST_KEY: render.digest(results)})
    assert render.stale(results, doc, plot) == []
    doc.write_text(doc.read_text(encoding="utf-8").replace("| multiply |", "| multiply! |", 1))
    assert render.stale(results, doc, plot) == [f"{doc.name} is not what benchmarks/results/ "
                                                "renders to"]  # fmt: skip
    doc.write_text(render.document(results), encoding="utf-8")
    raw = json.loads((results / "report.json").read_text())
    raw["seconds"] += 1.0  # the header states the run's seconds
    (results / "report.json").write_text(json.dumps(raw))
    assert render.stale(results, doc, plot) == [
        f"{doc.name} is not what benchmarks/results/ renders to",
        f"{plot.name} was not drawn from benchmarks/results/report.json",
    ]
