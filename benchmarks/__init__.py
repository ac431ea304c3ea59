"""Benchmarks for quatbatch against its peers and against the memory-bandwidth floor.

* :mod:`benchmarks.peers` - the operations, their inputs, and an adapter per
  implementation (quatbatch, scipy's ``Rotation``, numpy-quaternion,
  quaternionic, plain vectorized NumPy).
* :mod:`benchmarks.harness` - what every benchmark shares: the timing loops
  (``time_call``, ``interleaved``), the process runner (``run_python``,
  ``child_env``), ``save_results`` (a measuring command's results, kept in
  ``benchmarks/results/``).
* :mod:`benchmarks.cases` - the report's cases: agreement checks, the floor,
  the kernel rows.
* :mod:`benchmarks.suite` - the report's run: configurations, results, timing plan.
* :mod:`benchmarks.targets` - the issue's targets, read from a run's results.
* :mod:`benchmarks.report` - ``python -m benchmarks.report [--full]`` measures
  the report run (``results/report.json``).
* :mod:`benchmarks.render` - ``python -m benchmarks.render [--check]``, the one
  writer of ``BENCHMARKS.md`` and ``benchmarks/bench.png``: both rendered from
  ``benchmarks/results/`` (no timing); the test suite fails when they are stale.
* :mod:`benchmarks.startup` - every start-up figure (fresh processes): import
  time, first-call and compile times, read-only installs, and the small-call
  section's paired first calls, compile table and demo.
* :mod:`benchmarks.small_calls` - one-rotation calls side by side; ``--write``
  keeps them (with :mod:`benchmarks.startup`'s figures) for the small-call section.
* :mod:`benchmarks.compile_cost` - what a fresh process compiles, kernel by kernel.
* :mod:`benchmarks.threshold` - the serial-versus-threads crossover.
* :mod:`benchmarks.memory` - peak extra memory of a call.
* :mod:`benchmarks.fitting` - the fitting functions' targets in one run (timings
  against scipy's loop and the NumPy formulas, float32, accuracy); ``--write``
  writes its section of ``BENCHMARKS.md``.
* ``pytest benchmarks/`` - the same comparisons under pytest-benchmark
  (``bench_*.py`` files; not part of the default test run).
"""
