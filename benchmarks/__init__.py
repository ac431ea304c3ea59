"""Benchmarks for quatbatch against its peers and against the memory-bandwidth floor.

* :mod:`benchmarks.peers` - the operations, their inputs, and an adapter per
  implementation (quatbatch, scipy's ``Rotation``, numpy-quaternion,
  quaternionic, plain vectorized NumPy).
* :mod:`benchmarks.harness` - agreement checks, the floor, the timer.
* :mod:`benchmarks.suite` - the report's run: configurations, results, timing plan.
* :mod:`benchmarks.targets` - the issue's targets, read from a run's results.
* :mod:`benchmarks.report` - ``python -m benchmarks.report [--full]`` writes
  ``BENCHMARKS.md`` and ``benchmarks/bench.png``.
* :mod:`benchmarks.startup` - import time, first-call and compile times,
  read-only installs.
* :mod:`benchmarks.threshold` - the serial-versus-threads crossover.
* :mod:`benchmarks.memory` - peak extra memory of a call.
* ``pytest benchmarks/`` - the same comparisons under pytest-benchmark
  (``bench_*.py`` files; not part of the default test run).
"""
