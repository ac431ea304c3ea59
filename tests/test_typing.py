"""The types hold: ``mypy --strict`` passes on the package and on a typed usage file.

pyproject.toml's ``[tool.mypy]`` is the configuration (strict, the package's
files, the kernels' and the untyped third-party modules' overrides, each with
its reason). ``tests/typing/usage.py`` uses the public API as a caller would
(the README's quick start, a glTF round trip, a Dask call), with
``assert_type`` on each result: a signature that stops giving the expected
type fails the check, not only an error inside the package.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("mypy") is None,
    reason="mypy is not installed (the [test] extra installs it)",
)


def _mypy(*targets: str) -> subprocess.CompletedProcess[str]:
    """``python -m mypy`` from the repository root (its pyproject.toml), on `targets`."""
    env = {k: v for k, v in os.environ.items() if k not in ("MYPYPATH", "PYTHONPATH")}
    return subprocess.run(
        [sys.executable, "-m", "mypy", *targets],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


def test_package_passes_mypy_strict():
    result = _mypy()  # the configured files: quatbatch/
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Success: no issues found" in result.stdout


def test_usage_file_types_hold():
    result = _mypy("tests/typing/usage.py")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Success: no issues found in 1 source file" in result.stdout


def test_a_wrong_expected_type_fails(tmp_path):
    """The check can fail: an assert_type of float32 where the signature says np.floating."""
    wrong = tmp_path / "wrong.py"
    wrong.write_text(
        "from typing import assert_type\n"
        "import numpy as np\n"
        "from numpy.typing import NDArray\n"
        "import quatbatch as qb\n"
        "assert_type(qb.to_matrix([1.0, 0.0, 0.0, 0.0]), NDArray[np.float32])\n"
    )
    result = _mypy(str(wrong))
    assert result.returncode == 1, result.stdout + result.stderr
    assert "[assert-type]" in result.stdout
