"""Searches over keyframes: the interval search, the bucket index, the greedy key search.

The kernels of :mod:`.tracks` find each query's segment here. :func:`locate`
is the general search (hint, then bucket, then a binary search);
:func:`bucket_find` is the fixed-length search through the bucket index that
:func:`.tracks.linear_run` uses for linear sampling. Both give the same
``(k, u)`` whatever the hint or the index. :func:`greedy_segments` is the key
reduction's search, for rotations (:func:`.tracks.reduce_keys`) and for
componentwise channels (:func:`.tracks.reduce_vectors`) alike.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .._jit import inline, jit, serial_kernel


@intrinsic
def prefetch(typingctx, a, i):
    """Hint the cache to load ``a[i]`` (1-D array; ``llvm.prefetch``, never faults)."""
    if isinstance(a, types.Array) and a.ndim == 1 and isinstance(i, types.Integer):

        def codegen(context, builder, signature, args):
            ary = context.make_array(signature.args[0])(context, builder, args[0])
            ptr = cgutils.get_item_pointer(
                context, builder, signature.args[0], ary, [args[1]], wraparound=False
            )
            i8p = ir.IntType(8).as_pointer()
            i32 = ir.IntType(32)
            fn = builder.module.declare_intrinsic(
                "llvm.prefetch", [i8p], ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
            )
            read, keep, data = ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)
            builder.call(fn, [builder.bitcast(ptr, i8p), read, keep, data])
            return context.get_dummy_value()

        return types.none(a, i), codegen
    return None


@jit
def locate(times, lo, hi, tv, hint, buckets):
    """Segment ``(k, u)`` of ``tv`` among ``times[lo:hi]`` (strictly increasing, ``hi > lo``).

    ``times[k] <= tv < times[k + 1]`` and ``u = (tv - times[k]) / (times[k + 1] - times[k])``.
    Before the first key and from the last key on, ``u = 0`` at the end key (the
    glTF clamp); a query equal to a key time gives that key with ``u = 0``. NaN
    gives ``k = -1``. The segment ``hint`` and the one after it are tried first
    (a merged scan when queries are sorted); then, when ``buckets`` (see
    :func:`bucket_index`) is not empty, the search starts from the bucket of
    ``tv`` (one or two keys for evenly spread keys); then a branch-free binary
    search. The answer does not depend on the hint or the buckets.
    """
    if tv != tv:
        return -1, 0.0
    if tv <= times[lo]:
        return lo, 0.0
    last = hi - 1
    if tv >= times[last]:
        return last, 0.0
    # Here times[lo] < tv < times[last]: k is in [lo, last - 1].
    if hint >= lo and hint < last and times[hint] <= tv:
        if tv < times[hint + 1]:
            return hint, segment_u(times, hint, hint + 1, tv)
        if hint + 2 <= last and tv < times[hint + 2]:
            return hint + 1, segment_u(times, hint + 1, hint + 2, tv)
    a = lo  # invariant: times[a] <= tv < times[a + size]
    size = last - lo
    if buckets.shape[0] > 0:
        n = last - lo  # buckets of the group: as many as segments
        b = bucket_of(tv, times[lo], bucket_scale(times, lo, last), n)
        start = buckets[lo + b]
        stop = buckets[lo + b + 1] + 1 if b + 1 < n else last
        # rounding may put tv just outside its bucket's keys: then search the whole group
        if times[start] <= tv and (stop == last or tv < times[stop]):
            a = start
            size = stop - start
    while size > 1:
        half = size >> 1
        a = a + half if times[a + half] <= tv else a
        size -= half
    return a, segment_u(times, a, a + 1, tv)


@inline
def bucket_scale(times, lo, last):
    """Buckets per unit of time in a group of keys ``lo .. last``: ``last - lo`` over its span."""
    return (last - lo) / (times[last] - times[lo])


@inline
def bucket_of(tv, t0, scale, n):
    """The bucket of ``tv`` among ``n`` (``t0`` the group's first key time), in ``[0, n - 1]``.

    Monotone in ``tv`` (NaN gives 0); :func:`bucket_index` files the keys by
    this same expression, so a query's segment is always among its bucket's
    candidates.
    """
    x = (tv - t0) * scale
    x = x if x >= 0.0 else 0.0
    x = x if x <= n - 1.0 else n - 1.0
    return int(x)


@serial_kernel  # (one pass over the keys: microseconds, no threads needed)
def bucket_index(times, offsets, buckets):
    """``buckets[lo + b]``: the first candidate segment of bucket ``b`` of its group.

    A group with keys ``lo .. last`` gets ``last - lo`` equal buckets over
    ``[times[lo], times[last]]`` (:func:`bucket_of`), so for evenly spread keys
    a query's segment is found among its bucket's one or two candidates instead
    of by a binary search over all of them (random queries over many keys: most
    of the sampling time). The first candidate is the last key filed in an
    earlier bucket (``lo`` for bucket 0) and the last one is the next bucket's
    first (``last - 1`` for the last bucket): since :func:`bucket_of` is
    monotone, every query filed in bucket ``b`` has its segment in that range.
    ``buckets[last]``, which no bucket uses, holds the number of halvings that
    cover the largest bucket's candidates (0 for one candidate each): the fixed
    length of :func:`bucket_find`'s branch-free search.
    """
    for g in range(offsets.shape[0] - 1):
        lo = offsets[g]
        last = offsets[g + 1] - 1
        n = last - lo
        scale = bucket_scale(times, lo, last)
        k = lo
        for b in range(n):
            while k + 1 < last and bucket_of(times[k + 1], times[lo], scale, n) < b:
                k += 1
            buckets[lo + b] = k
        # buckets[last] (no bucket of its own): the halvings that cover the largest
        # bucket's candidate segments, buckets[lo + b] .. buckets[lo + b + 1]
        span = 1
        for b in range(n):
            stop = buckets[lo + b + 1] if b + 1 < n else last - 1
            span = max(span, stop - buckets[lo + b] + 1)
        steps = 0
        while (1 << steps) < span:
            steps += 1
        buckets[last] = steps


@jit
def segment_u(times, a, b, tv):
    """The normalized time of ``tv`` on the segment from key ``a`` to key ``b``."""
    return (tv - times[a]) / (times[b] - times[a])


@inline
def bucket_find(times, lo, last, buckets, steps, scale, tv):
    """:func:`locate` through the bucket index, a fixed sequence of selects; ``k = -2`` on a miss.

    ``steps`` is ``buckets[last]`` and ``scale`` the group's :func:`bucket_scale`.
    From the first candidate of ``tv``'s bucket, ``steps`` halvings; then the
    check ``times[k] <= tv < times[k + 1]`` (always true for an interior query,
    see :func:`bucket_index`; kept so that a wrong index would cost time, never
    a wrong segment) and the clamps at the ends and NaN. Same ``(k, u)`` as
    :func:`locate`. (LLVM's x86 backend turns the halvings' selects into
    branches; carrying the index as a float64 to keep them selects measured
    8% slower inside :func:`linear_run`, where the branches let the next loads
    start early.)
    """
    t0 = times[lo]
    tl = times[last]
    a = buckets[lo + bucket_of(tv, t0, scale, last - lo)]
    h = (1 << steps) >> 1
    for _ in range(steps):
        b = min(a + h, last)
        a = b if times[b] <= tv else a
        h >>= 1
    ta = times[a]
    tb = times[a + 1]
    u = (tv - ta) / (tb - ta)  # segment_u
    k = a if (ta <= tv) & (tv < tb) else -2
    k = lo if tv <= t0 else k
    k = last if tv >= tl else k
    k = -1 if tv != tv else k
    u = u if (tv > t0) & (tv < tl) else 0.0
    return k, u


@inline
def greedy_segments(fits, n, keep, data):
    """Greedy maximal segments over ``n`` keys: from each kept key, the farthest key that fits.

    ``fits(a, b, data)`` says whether one segment from key ``a`` to key ``b``
    may replace the keys between them (a jitted function; this search is
    inlined into each caller, so each gets its own copy for its ``fits``). The
    reach from key ``a`` is found by galloping (``a + 2, a + 4, a + 8, ...``)
    until a segment fails, then bisecting between the last fit and the first
    failure, so a segment of length ``L`` costs ``O(log L)`` checks. Every kept
    segment was checked to fit, so the bound holds even where the error is not
    monotone in the segment length (the search may then stop short of the true
    farthest key, never beyond a failing one). Key 0 and key ``n - 1`` are
    always kept. Writes the kept indices to ``keep`` and returns how many there
    are.
    """
    keep[0] = 0
    m = 1
    a = np.int64(0)  # not the literal 0: typed first, it would compile each `fits` twice
    while a < n - 1:
        good = a + 1
        bad = n
        step = 1
        while good < n - 1:
            b = min(a + 2 * step, n - 1)
            if fits(a, b, data):
                good = b
                step *= 2
            else:
                bad = b
                break
        while bad - good > 1:
            mid = (good + bad) >> 1
            if fits(a, mid, data):
                good = mid
            else:
                bad = mid
        keep[m] = good
        m += 1
        a = good
    return m
