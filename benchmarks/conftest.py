"""pytest set-up for the benchmark suite (``pytest benchmarks/``; not in the default test run).

* Files named ``bench_*.py`` are collected as test modules (pyproject's
  ``testpaths`` are ``tests`` and ``quatbatch`` only, so a plain ``pytest``
  never runs them).
* ``--bench-full``: every size (N = 1, 1e3, 1e5, 1e6) in float64 and float32
  for ``bench_core.py``; without it, the quick subset (float64 at N = 1, 1e3,
  1e6; float32 at 1e6).
"""

from __future__ import annotations

from pathlib import Path

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("quatbatch benchmarks")
    group.addoption("--bench-full", action="store_true", default=False,
                    help="bench_core.py: all sizes and both dtypes (slow)")


def pytest_collect_file(parent: pytest.Collector, file_path: Path):
    # Paths named on the command line are collected by pytest itself.
    if (file_path.suffix == ".py" and file_path.name.startswith("bench_")
            and not parent.session.isinitpath(file_path)):
        return pytest.Module.from_parent(parent, path=file_path)
    return None


@pytest.fixture(scope="session")
def bench_full(request: pytest.FixtureRequest) -> bool:
    """Whether ``--bench-full`` was given."""
    return bool(request.config.getoption("--bench-full"))
