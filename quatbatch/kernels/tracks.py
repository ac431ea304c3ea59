"""Batch loops for keyframe tracks: glTF sampling, squad, key reduction (search: :mod:`.search`).

Layout shared by every kernel: key times ``times`` (float64, all tracks
concatenated), ``offsets`` (int64, ``offsets[g]:offsets[g + 1]`` are the keys
of track group ``g``), key quaternions ``keys`` of shape ``(keys, J, 4)`` (``J``
tracks that share the key times of their group). :func:`sample` with one group
of ``J`` tracks is ``quatbatch.sample``; with ``T`` groups of one track each it
is ``quatbatch.sample_tracks``.

STEP, CUBIC and SQUAD queries go through :func:`evaluate` in :func:`sample`;
LINEAR, the hot path, has its own kernel, :func:`sample_linear`: the per-segment part of slerp (unit
keys, the glTF sign rule, the angle and its sine) is computed once per
segment by :func:`linear_segments`, in float64, and the evaluation runs
vectorized over blocks of gathered segments (:func:`linear_run`); key reduction checks its
candidate segments with the same two halves
(``scalar.slerp_setup`` then ``scalar.slerp_eval``), so a reduced track sampled
by ``quatbatch.sample`` reproduces bit for bit the error that
:func:`reduce_keys` measured. Its componentwise twin, :func:`reduce_vectors`
(translations, scales and morph weights for ``quatbatch.compress``), checks
its segments as :func:`sample_components` interpolates.
"""

from __future__ import annotations

from math import atan2, sqrt

import numpy as np

from .._jit import jit, row_twins, serial_kernel
from . import scalar
from .search import (
    bucket_find,
    bucket_of,
    bucket_scale,
    greedy_segments,
    locate,
    prefetch,
    segment_u,
)
from .search import bucket_index as bucket_index  # re-exported: the callers' k.bucket_index

STEP = 0
LINEAR = 1
CUBIC = 2
SQUAD = 3


#: Rows per task of the parallel loop; within a task the previous segment is the
#: search hint, so sorted queries (playback) cost O(1) each instead of O(log K).
CHUNK = 2048
#: (row, track) pairs per block of :func:`linear_run`: the gathered set-up of
#: ``BLOCK`` pairs (10 x BLOCK float64) and their results stay in L1.
BLOCK = 256
#: Rows ahead whose bucket, key times and set-up :func:`linear_run` prefetches
#: while queries are not sorted (measured: 12 beat 6 and 24).
AHEAD = 12


@jit
def load(a, k, j):
    """Row ``a[k, j]`` as four float64 scalars (float32 keys are computed in float64)."""
    f = np.float64  # (the builtin float() keeps float32 as float32 inside Numba)
    return f(a[k, j, 0]), f(a[k, j, 1]), f(a[k, j, 2]), f(a[k, j, 3])


@jit
def hermite(u, d):
    """glTF CUBICSPLINE weights of ``(v_k, b_k, v_k1, a_k1)`` at ``u`` on an interval ``d`` long.

    The cubic Hermite basis of the spec's Appendix C, with the tangents' weights
    times the interval: the one formula behind rotation and componentwise cubic
    sampling.
    """
    u2 = u * u
    u3 = u2 * u
    return 2.0 * u3 - 3.0 * u2 + 1.0, (u3 - 2.0 * u2 + u) * d, 3.0 * u2 - 2.0 * u3, (u3 - u2) * d


@jit
def evaluate(mode, times, keys, into, out_of, k, k1, j, u):
    """Track ``j`` at normalized time ``u`` of the segment from key ``k`` to key ``k1``.

    Returns ``(w, x, y, z, zero)``: a unit quaternion, and 1 where a cubic blend
    came out exactly zero (the quaternion is then NaN). ``u == 0`` returns key
    ``k`` normalized, for every mode. ``into``/``out_of`` are each key's
    incoming and outgoing control: the in/out tangents (CUBIC) or squad's
    control points (SQUAD); unused by STEP. LINEAR is not handled here (see
    :func:`sample` and :func:`linear_segments`).
    """
    if u == 0.0 or mode == STEP:
        w, x, y, z = load(keys, k, j)
        w, x, y, z = scalar.unit(w, x, y, z)
        return w, x, y, z, 0
    aw, ax, ay, az = load(keys, k, j)
    bw, bx, by, bz = load(keys, k1, j)
    ow, ox, oy, oz = load(out_of, k, j)
    iw, ix, iy, iz = load(into, k1, j)
    if mode == CUBIC:
        # glTF CUBICSPLINE: Hermite on the stored components, then normalized
        h00, h10, h01, h11 = hermite(u, times[k1] - times[k])
        w = h00 * aw + h10 * ow + h01 * bw + h11 * iw
        x = h00 * ax + h10 * ox + h01 * bx + h11 * ix
        y = h00 * ay + h10 * oy + h01 * by + h11 * iy
        z = h00 * az + h10 * oz + h01 * bz + h11 * iz
        zero = 1 if scalar.norm2(w, x, y, z) == 0.0 else 0
        # tangent terms scale with the interval: over a huge one the squared norm of a
        # finite blend may overflow, so the blend is scaled down first (rare, exact)
        big = max(abs(w), abs(x), abs(y), abs(z))
        if big > 1e150:
            w, x, y, z = w / big, x / big, y / big, z / big
        w, x, y, z = scalar.unit(w, x, y, z)
        return w, x, y, z, zero
    # SQUAD on sign-continuous unit keys: slerp(slerp(q_k, q_k1), slerp(a_k, b_k1), 2u(1-u)).
    pw, px, py, pz = scalar.slerp(aw, ax, ay, az, bw, bx, by, bz, u, False)
    sw, sx, sy, sz = scalar.slerp(ow, ox, oy, oz, iw, ix, iy, iz, u, False)
    w, x, y, z = scalar.slerp(pw, px, py, pz, sw, sx, sy, sz, 2.0 * u * (1.0 - u), False)
    return w, x, y, z, 0


@jit
def nan_row(out, i, g):
    """Query ``i`` of group ``g`` is NaN: every track's quaternion is NaN."""
    for j in range(out.shape[2]):
        for c in range(4):
            out[i, g, j, c] = np.nan


@jit
def linear_run(times, lo, hi, buckets, hint, t, i0, cnt, g, segments, ks, blk, uu, res, out):
    """``out[i0:i0 + cnt, g]``: the rows of one group, in SoA blocks of (row, track) pairs.

    A block is ``blk.shape[1] // J`` rows times the ``J`` tracks. Per row: the
    segment (the previous one if it holds the query, else :func:`bucket_find`;
    without a bucket index, or for a group of one key, :func:`locate` with the
    previous segment as its ``hint``), then a gather of its tracks' set-up
    into ``blk`` (10 x pairs; one row's tracks are contiguous in
    ``segments``). Then :func:`scalar.slerp_eval` over the block's pairs into
    ``res`` (contiguous loads, no branch: LLVM vectorizes it, 4 pairs per
    instruction), then the stores (NaN rows for NaN queries). Returns the last
    segment found, the next run's hint.
    """
    tracks = segments.shape[1]
    per = blk.shape[1] // tracks
    last = hi - 1
    fast = buckets.shape[0] > 0 and last > lo
    steps = buckets[last] if fast else 0
    scale = bucket_scale(times, lo, last)
    flat = segments.reshape(segments.size)
    width = 10 * tracks
    seq = False  # whether the last query was in the previous one's segment
    for b0 in range(0, cnt, per):
        bn = min(per, cnt - b0)
        for m in range(bn):
            tv = t[i0 + b0 + m]
            if fast and not seq:
                # the bucket, key times and set-up (first and last line) of the query
                # AHEAD rows on: with keys spread evenly its segment is near lo + bucket
                ahead = min(i0 + b0 + m + AHEAD, t.shape[0] - 1)
                e = lo + bucket_of(t[ahead], times[lo], scale, last - lo)
                prefetch(buckets, e)
                prefetch(times, e)
                prefetch(flat, e * width)
                prefetch(flat, e * width + width - 1)
            k = -2
            u = 0.0
            if fast:
                # the previous segment first, one branch (bitwise &) that both sorted
                # queries (mostly taken) and random ones (mostly not) predict
                h = min(max(hint, lo), last - 1)
                seq = (times[h] <= tv) & (tv < times[h + 1])
                if seq:
                    k, u = h, segment_u(times, h, h + 1, tv)
                else:
                    k, u = bucket_find(times, lo, last, buckets, steps, scale, tv)
            if k == -2:  # no bucket index (or a miss, which the index rules out)
                k, u = locate(times, lo, hi, tv, hint, buckets)
            hint = k if k >= 0 else hint
            ks[m] = k
            k = max(k, 0)  # NaN rows: any segment, overwritten below
            for j in range(tracks):
                p = m * tracks + j
                uu[p] = u
                for c in range(10):
                    blk[c, p] = segments[k, j, c]
        for p in range(bn * tracks):
            res[0, p], res[1, p], res[2, p], res[3, p] = scalar.slerp_eval(
                blk[0, p], blk[1, p], blk[2, p], blk[3, p], blk[4, p],
                blk[5, p], blk[6, p], blk[7, p], blk[8, p], blk[9, p], uu[p],
            )  # fmt: skip
        for m in range(bn):
            nan = ks[m] < 0
            for j in range(tracks):
                p = m * tracks + j
                for c in range(4):
                    out[i0 + b0 + m, g, j, c] = np.nan if nan else res[c, p]
    return hint


@row_twins(split=(3, 5), count=5)  # row blocks of queries: t and out
def sample_linear(times, offsets, buckets, t, segments, out):
    """``out[i, g, j]`` = track ``j`` of group ``g`` at time ``t[i]``, glTF LINEAR (slerp).

    ``segments`` is the per-segment slerp set-up of :func:`linear_segments`.
    Rows run group by group (all queries of one group's keys, then the next), in
    tasks of ``CHUNK`` rows; one interval search per (query, group), shared by
    the ``J`` tracks of the group; each task's runs of one group's rows go to
    :func:`linear_run` (search and gather per row, slerp vectorized over
    blocks), with its scratch allocated once per task. NaN queries give NaN
    rows. A kernel of its own (not a branch of :func:`sample`), so that linear
    sampling, the common case, compiles none of the other modes' code.
    """
    n = t.shape[0]
    groups = offsets.shape[0] - 1
    tracks = segments.shape[1]
    rows = n * groups
    pairs = max(BLOCK, tracks)  # (row, track) pairs per evaluation block
    for c in range((rows + CHUNK - 1) // CHUNK):
        r = c * CHUNK
        stop = min(rows, r + CHUNK)
        ks = np.empty(pairs, np.int64)
        blk = np.empty((10, pairs))
        uu = np.empty(pairs)
        res = np.empty((4, pairs))
        hint = np.int64(-1)  # not the literal -1: that would compile linear_run twice
        while r < stop:
            g = r // n
            i0 = r - g * n
            cnt = min(stop - r, n - i0)
            hint = linear_run(
                times, offsets[g], offsets[g + 1], buckets, hint, t, i0, cnt, g,
                segments, ks, blk, uu, res, out,
            )  # fmt: skip
            r += cnt


@row_twins(split=(3, 8), count=8)  # row blocks of queries: t and out
def sample(times, offsets, buckets, t, mode, keys, into, out_of, out):
    """As :func:`sample_linear` for STEP, CUBIC and SQUAD (through :func:`evaluate`).

    ``into``/``out_of`` are :func:`evaluate`'s controls (any array of the keys'
    type for STEP). Returns the number of cubic blends that came out zero.
    """
    n = t.shape[0]
    groups = offsets.shape[0] - 1
    tracks = keys.shape[1]
    rows = n * groups
    zeros = 0
    for c in range((rows + CHUNK - 1) // CHUNK):
        hint = np.int64(-1)  # (not a literal: one compiled locate for both call sites)
        found = 0
        for r in range(c * CHUNK, min(rows, (c + 1) * CHUNK)):
            g = r // n
            i = r - g * n
            k, u = locate(times, offsets[g], offsets[g + 1], t[i], hint, buckets)
            if k < 0:
                nan_row(out, i, g)
                continue
            hint = k
            for j in range(tracks):
                w, x, y, z, zero = evaluate(mode, times, keys, into, out_of, k, k + 1, j, u)
                found += zero
                out[i, g, j, 0] = w
                out[i, g, j, 1] = x
                out[i, g, j, 2] = y
                out[i, g, j, 3] = z
        zeros += found
    return zeros


@row_twins(split=(1, 6), count=6)  # row blocks of queries: t and out
def sample_components(times, t, mode, values, into, out_of, out):
    """``out[i]`` = the componentwise glTF interpolant of ``values`` (K, C) at ``t[i]``.

    STEP, LINEAR (``(1 - u) v_k + u v_k1``) or CUBIC (:func:`hermite`, with
    ``into``/``out_of`` the in/out tangents), computed in float64 and stored in
    the dtype of ``out``; clamped to the end keys; NaN times give NaN rows.
    For translations, scales and morph weights (no normalization).
    """
    n = t.shape[0]
    width = values.shape[1]
    no_buckets = np.empty(0, np.int64)
    no_hint = np.int64(-1)
    first = np.int64(0)  # not the literal 0: that would compile locate (and segment_u) twice
    f = np.float64
    for i in range(n):
        k, u = locate(times, first, times.shape[0], t[i], no_hint, no_buckets)
        if k < 0:
            for c in range(width):
                out[i, c] = np.nan
        elif u == 0.0 or mode == STEP:
            for c in range(width):
                out[i, c] = values[k, c]
        elif mode == LINEAR:
            for c in range(width):
                out[i, c] = (1.0 - u) * f(values[k, c]) + u * f(values[k + 1, c])
        else:
            h00, h10, h01, h11 = hermite(u, times[k + 1] - times[k])
            for c in range(width):
                out[i, c] = (
                    h00 * f(values[k, c]) + h10 * f(out_of[k, c])
                    + h01 * f(values[k + 1, c]) + h11 * f(into[k + 1, c])
                )  # fmt: skip


@jit
def _log_step(pw, px, py, pz, qw, qx, qy, qz):
    """Rotation vector of ``p^-1 q`` for unit ``p``, ``q`` (twice the quaternion log)."""
    w, x, y, z = scalar.mul(pw, -px, -py, -pz, qw, qx, qy, qz)
    return scalar.to_rotvec(w, x, y, z)


@jit
def _offset_by(qw, qx, qy, qz, rx, ry, rz):
    """``q exp(r / 2)``: ``q`` moved by the body-frame rotation vector ``r``."""
    ew, ex, ey, ez = scalar.from_rotvec(rx, ry, rz)
    return scalar.mul(qw, qx, qy, qz, ew, ex, ey, ez)


@serial_kernel  # (a set-up pass: prange gained 9% at 1e5 segments, 2 busy cores)
def linear_segments(offsets, values, seg):
    """``seg[k, j]`` = ``scalar.slerp_setup`` of track ``j`` from key ``k`` to key ``k + 1``.

    glTF LINEAR: the sign of the stored keys' dot product picks the short arc.
    Kept in float64 whatever the keys' dtype, so sampling a segment is exactly
    what :func:`_fits` computed for it. The last key of each group has no
    segment (its row is the key with itself, never read past ``u = 0``).
    """
    groups = offsets.shape[0] - 1
    tracks = values.shape[1]
    for r in range(groups * tracks):
        g = r // tracks
        j = r - g * tracks
        last = offsets[g + 1] - 1
        for k in range(offsets[g], last + 1):
            aw, ax, ay, az = load(values, k, j)
            bw, bx, by, bz = load(values, min(k + 1, last), j)
            (
                seg[k, j, 0], seg[k, j, 1], seg[k, j, 2], seg[k, j, 3],
                seg[k, j, 4], seg[k, j, 5], seg[k, j, 6], seg[k, j, 7],
                seg[k, j, 8], seg[k, j, 9],
            ) = scalar.slerp_setup(aw, ax, ay, az, bw, bx, by, bz, True)  # fmt: skip


@serial_kernel  # (a set-up pass: prange gained 11% at 1e5 keys, 2 busy cores)
def squad_controls(times, offsets, values, keys, into, out_of):
    """Sign-continuous unit keys and squad's in/out control points, per track.

    ``keys[k]`` is ``values[k]`` normalized, negated where its dot product with
    the previous (already continuous) key is negative. With ``R_p``, ``R_n`` the
    rotation vectors of ``q_{k-1}^-1 q_k`` and ``q_k^-1 q_{k+1}`` and ``d_p``,
    ``d_n`` the key intervals, the control points are (time-weighted Shoemake,
    as in numpy-quaternion's ``squad``)::

        out_of[k] = q_k exp((R_p d_n / d_p - R_n) / 8)
        into[k]   = q_k exp((R_p - R_n d_p / d_n) / 8)

    which gives key ``k`` the angular velocity ``(R_p / d_p + R_n / d_n) / 2``
    from both sides (C1 in time, also for uneven key spacing). End keys are
    their own control points.
    """
    groups = offsets.shape[0] - 1
    tracks = values.shape[1]
    for r in range(groups * tracks):
        g = r // tracks
        j = r - g * tracks
        lo = offsets[g]
        hi = offsets[g + 1]
        pw, px, py, pz = 0.0, 0.0, 0.0, 0.0
        for k in range(lo, hi):
            w, x, y, z = load(values, k, j)
            w, x, y, z = scalar.unit(w, x, y, z)
            if k > lo and pw * w + px * x + py * y + pz * z < 0.0:
                w, x, y, z = -w, -x, -y, -z
            keys[k, j, 0] = w
            keys[k, j, 1] = x
            keys[k, j, 2] = y
            keys[k, j, 3] = z
            pw, px, py, pz = w, x, y, z
        for k in range(lo, hi):
            qw, qx, qy, qz = load(keys, k, j)
            if k == lo or k == hi - 1:
                aw, ax, ay, az = qw, qx, qy, qz
                bw, bx, by, bz = qw, qx, qy, qz
            else:
                mw, mx, my, mz = load(keys, k - 1, j)
                nw, nx, ny, nz = load(keys, k + 1, j)
                px_, py_, pz_ = _log_step(mw, mx, my, mz, qw, qx, qy, qz)
                nx_, ny_, nz_ = _log_step(qw, qx, qy, qz, nw, nx, ny, nz)
                dp = times[k] - times[k - 1]
                dn = times[k + 1] - times[k]
                fo = dn / dp
                fi = dp / dn
                aw, ax, ay, az = _offset_by(
                    qw, qx, qy, qz,
                    (px_ * fo - nx_) * 0.25, (py_ * fo - ny_) * 0.25, (pz_ * fo - nz_) * 0.25,
                )  # fmt: skip
                bw, bx, by, bz = _offset_by(
                    qw, qx, qy, qz,
                    (px_ - nx_ * fi) * 0.25, (py_ - ny_ * fi) * 0.25, (pz_ - nz_ * fi) * 0.25,
                )  # fmt: skip
            out_of[k, j, 0] = aw
            out_of[k, j, 1] = ax
            out_of[k, j, 2] = ay
            out_of[k, j, 3] = az
            into[k, j, 0] = bw
            into[k, j, 1] = bx
            into[k, j, 2] = by
            into[k, j, 3] = bz


@jit
def _angle(pw, px, py, pz, qw, qx, qy, qz):
    """Rotation angle between unit ``p`` and ``q`` on the short arc: ``4 atan2(|p - q|, |p + q|)``.

    Equal to ``2 acos|p.q|`` and accurate at every angle (``q`` is sign-aligned
    with ``p`` first).
    """
    if pw * qw + px * qx + py * qy + pz * qz < 0.0:
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    dw, dx, dy, dz = pw - qw, px - qx, py - qy, pz - qz
    sw, sx, sy, sz = pw + qw, px + qx, py + qy, pz + qz
    return 4.0 * atan2(
        sqrt(dw * dw + dx * dx + dy * dy + dz * dz), sqrt(sw * sw + sx * sx + sy * sy + sz * sz)
    )


@jit
def _fits(a, b, data):
    """Whether slerp from key ``a`` to key ``b`` stays within ``tol`` rad of every key between.

    ``data`` is ``(times, seg_times, ref, keys, tol, limit, scratch)``.

    ``keys`` are the key values as a reader decodes them from the file and
    ``seg_times`` the key times as stored; ``ref`` and ``times`` are the
    original values and times the error is measured against. The interpolant
    is computed exactly as ``sample`` does from ``keys`` and rounded to their
    dtype (through ``scratch``) before the rotation angle to the unit ``ref``
    key is taken. A new segment (``b > a + 1``) whose own angle is ``limit`` or
    more never fits: near 180 degrees the direction of slerp is decided by
    rounding, and a reader computing in float32 may spin the other way.
    NaN never fits.
    """
    times, seg_times, ref, keys, tol, limit, scratch = data
    tracks = keys.shape[1]
    f = np.float64
    if b > a + 1:
        for j in range(tracks):
            aw, ax, ay, az = load(keys, a, j)
            bw, bx, by, bz = load(keys, b, j)
            aw, ax, ay, az = scalar.unit(aw, ax, ay, az)
            bw, bx, by, bz = scalar.unit(bw, bx, by, bz)
            if not _angle(aw, ax, ay, az, bw, bx, by, bz) < limit:
                return False
    for m in range(a + 1, b):
        u = segment_u(seg_times, a, b, times[m])
        for j in range(tracks):
            aw, ax, ay, az = load(keys, a, j)
            bw, bx, by, bz = load(keys, b, j)
            # exactly what sample computes once a and b are neighbours: linear_segments'
            # setup of the segment (in float64), then the evaluation at u
            sa = scalar.slerp_setup(aw, ax, ay, az, bw, bx, by, bz, True)
            w, x, y, z = scalar.slerp_eval(
                sa[0], sa[1], sa[2], sa[3], sa[4], sa[5], sa[6], sa[7], sa[8], sa[9], u
            )
            scratch[0] = w
            scratch[1] = x
            scratch[2] = y
            scratch[3] = z
            pw, px, py, pz = scalar.unit(f(scratch[0]), f(scratch[1]), f(scratch[2]), f(scratch[3]))
            qw, qx, qy, qz = load(ref, m, j)
            qw, qx, qy, qz = scalar.unit(qw, qx, qy, qz)
            if not _angle(pw, px, py, pz, qw, qx, qy, qz) <= tol:
                return False
    return True


@jit
def reduce_keys(times, seg_times, ref, keys, tol, limit, scratch, keep):
    """Greedy maximal segments of rotation keys (:func:`.search.greedy_segments`), each
    checked by :func:`_fits`: slerp within ``tol`` of every key it skips, no new
    segment of ``limit`` or more. Writes the kept indices to ``keep`` and returns
    how many there are.
    """
    data = (times, seg_times, ref, keys, tol, limit, scratch)
    return greedy_segments(_fits, times.shape[0], keep, data)


@jit
def _vector_fits(a, b, data):
    """Whether the line from key ``a`` to ``b`` stays within ``tol`` of every key between.

    ``data`` is ``(times, seg_times, ref, keys, tol, inf_norm)``. The
    interpolant is computed as ``sample_components`` does it (float64 from the
    stored keys, rounded to their dtype); the error is the Euclidean norm of the
    difference, or its largest component with ``inf_norm``.
    """
    times, seg_times, ref, keys, tol, inf_norm = data
    width = ref.shape[1]
    ta = seg_times[a]
    tb = seg_times[b]
    for m in range(a + 1, b):
        u = (times[m] - ta) / (tb - ta)
        e = 0.0
        for c in range(width):
            v = (1.0 - u) * np.float64(keys[a, c]) + u * np.float64(keys[b, c])
            d = np.float64(np.float32(v)) - ref[m, c]
            if inf_norm:
                e = max(e, abs(d))
            else:
                e += d * d
        if not inf_norm:
            e = np.sqrt(e)
        if not e <= tol:
            return False
    return True


@jit
def reduce_vectors(times, seg_times, ref, keys, tol, inf_norm, keep):
    """Greedy maximal segments of componentwise keys, as :func:`reduce_keys` for rotations.

    ``ref`` ``(F, C)`` float64 the values at ``times``, ``keys`` the same as
    stored (float32), ``seg_times`` the key times as stored; each segment is
    checked by :func:`_vector_fits` (the Euclidean norm of the error, or its
    largest component with ``inf_norm``, within ``tol``). Writes the kept
    indices to ``keep`` and returns how many there are.
    """
    data = (times, seg_times, ref, keys, tol, inf_norm)
    return greedy_segments(_vector_fits, times.shape[0], keep, data)
