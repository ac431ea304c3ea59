"""The Dask wing: every core array function on ``dask.array.Array`` input, lazily.

Importing this package registers a Dask implementation for each public array
function of the core with :mod:`quatbatch._dispatch`; the dispatcher imports
it on the first Dask argument, so neither quatbatch nor a NumPy caller ever
imports Dask. Each implementation checks shapes and dtypes when the graph is
built (with the NumPy path's messages) and returns a lazy Dask array chunked
along the leading axes like its inputs (the component axis, 4, 3 or 3x3, is
always one chunk); each block is computed by the NumPy function itself, so
element-wise results are bit for bit those of the NumPy path. Errors that
depend on values (zero norms, negative weights) raise at compute, with the
index of the bad row in the whole array.

- :mod:`quatbatch.dask.rows`: the element-wise functions (``dask.array.apply_gufunc``).
- :mod:`quatbatch.dask.scans`: ``cumprod`` and ``unflip`` across chunk boundaries.
- :mod:`quatbatch.dask.mean`: ``mean`` as a reduction over chunks.
- :mod:`quatbatch.dask.blocks`: what they share (argument checks, block offsets in errors).

Inside a block every kernel runs its serial twin: Dask's threads (or workers)
are the parallelism, and the kernels' own row-block threads on top of them
would oversubscribe the cores. The kernels release the GIL, so the threaded
scheduler uses every core.
"""

from . import mean, rows, scans

__all__ = ["mean", "rows", "scans"]
