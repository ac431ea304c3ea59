"""Per-channel bit rates for meshopt-compressed output: a storage level for each channel.

With EXT_meshopt_compression / KHR_meshopt_compression a key's stored size is
not its accessor's width: the byte codec packs the deltas of each byte column,
so a channel costs what its encoded bufferView costs, and fewer significant
bits cost fewer bytes. A :class:`Level` is one way to store a channel's values:

* rotations: plain normalized int8, the QUATERNION filter at ``bits`` (6-16;
  three components and the index of the fourth), plain normalized int16, the
  EXPONENTIAL filter on float32 (``bits`` 18-23), or plain float32;
* translations and scales: the EXPONENTIAL filter at ``bits`` (6-23, one
  exponent per component across the channel), or plain float32.

:meth:`Level.stored` gives the values exactly as a reader decodes them (the
filter run forward and then backward by meshoptimizer itself), so the shell
error of a choice is measured, never estimated; :meth:`Level.cost` is the
encoded size of the channel's values (microseconds). :func:`choose_levels`
is the search (:mod:`quatbatch.compress.api` calls it after the keys are
chosen): each channel starts at its cheapest level within its share of the
budget, bits are added where the worst joint's ancestor chain gains most
error per byte, then levels are lowered greedily while the bound holds.

The codec is the ``meshopt`` package (``pip install quatbatch[meshopt]``),
imported on first use (:func:`quatbatch.io.gltf.compression.load_meshopt`);
the filters' encoders are the glTF writer's (:func:`~quatbatch.io.gltf.compression.encode_filter`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io.gltf.compression import encode_filter, load_meshopt
from ..storage import as_stored
from .search import Plan, _distance, candidate_pose

#: The (F, J) shell errors of a list of plans as a reader decodes them.
ErrorsOf = Callable[[list[Plan]], NDArray[np.float64]]

#: meshopt's bitstream versions: 0 for EXT_meshopt_compression, 1 for KHR (a v1 stream is
#: valid only under the KHR extension).
CODEC_VERSION = {"meshopt": 0, "meshopt-khr": 1}


@dataclass(frozen=True)
class Level:
    """One way to store a channel: ``kind`` ("int8", "quaternion", "int16",
    "exponential", "float32") and, for the filters, the ``bits`` kept."""

    kind: str
    bits: int = 0

    @property
    def name(self) -> str:
        """The storage name the glTF writer takes (``"int16"``, ``"quaternion12"``, ...)."""
        return f"{self.kind}{self.bits}" if self.kind in ("quaternion", "exponential") \
            else self.kind  # fmt: skip

    @property
    def filter(self) -> str:
        """The glTF bufferView filter name (``NONE`` for the plain storages)."""
        return {"quaternion": "QUATERNION", "exponential": "EXPONENTIAL"}.get(self.kind, "NONE")

    @property
    def storage(self) -> str:
        """The accessor's component storage: ``"int8"``, ``"int16"`` (normalized) or
        ``"float32"``."""
        if self.kind == "int8":
            return "int8"
        return "int16" if self.kind in ("quaternion", "int16") else "float32"

    def filtered(self, values: NDArray[np.float64], path: str) -> np.ndarray:
        """The rows the bufferView holds before the byte codec (file order: x, y, z, w)."""
        rows = _file_order(values, path)
        if self.kind in ("quaternion", "exponential"):
            return encode_filter(self.kind, self.bits, rows)
        if self.kind in ("int16", "int8"):
            scale, kind = (32767.0, np.int16) if self.kind == "int16" else (127.0, np.int8)
            return np.ascontiguousarray(as_stored(rows, self.kind) * scale).round().astype(kind)
        return np.ascontiguousarray(rows, dtype=np.float32)

    def encoded(self, values: NDArray[np.float64], path: str, version: int) -> bytes:
        """The bufferView's bytes: the filtered rows through meshopt's ATTRIBUTES codec."""
        rows = self.filtered(values, path)
        encoded: bytes = load_meshopt().encode_gltf_buffer(
            rows.reshape(rows.shape[0], -1), "ATTRIBUTES", version
        )
        return encoded

    def cost(self, values: NDArray[np.float64], path: str, version: int) -> int:
        """Encoded bytes of `values` at this level."""
        return len(self.encoded(values, path, version))

    def stored(self, values: NDArray[np.float64], path: str) -> NDArray[np.float32]:
        """`values` as a reader decodes them at this level (scalar first), float32."""
        if self.kind in ("int8", "int16", "float32"):
            return as_stored(values, self.storage)
        rows = self.filtered(values, path)
        stride = rows.dtype.itemsize * (rows.size // rows.shape[0])
        mo = load_meshopt()
        data = mo.encode_gltf_buffer(rows.reshape(rows.shape[0], -1), "ATTRIBUTES", 0)
        raw = mo.decode_gltf_buffer(data, rows.shape[0], stride, "ATTRIBUTES", self.filter)
        raw = np.ascontiguousarray(raw).tobytes()
        if self.kind == "quaternion":  # normalized int16, decoded as a glTF reader does
            ints = np.frombuffer(raw, dtype=np.int16).reshape(-1, 4)
            back = np.maximum(ints.astype(np.float64) / 32767.0, -1.0).astype(np.float32)
        else:
            back = np.frombuffer(raw, dtype=np.float32).reshape(rows.shape[0], -1).copy()
        return _scalar_first(back, path)


def _file_order(values: NDArray[np.float64], path: str) -> NDArray[np.float64]:
    v = np.asarray(values, dtype=np.float64)
    return v[:, [1, 2, 3, 0]] if path == "rotation" else v


def _scalar_first(values: NDArray[np.floating], path: str) -> NDArray[np.floating]:
    return values[:, [3, 0, 1, 2]] if path == "rotation" else values


#: The levels of each path, cheapest (fewest bits) first within a kind.
ROTATION_LEVELS = (
    Level("int8"),
    *(Level("quaternion", b) for b in range(6, 17)),
    Level("int16"),
    *(Level("exponential", b) for b in range(18, 24)),
    Level("float32"),
)
VECTOR_LEVELS = (*(Level("exponential", b) for b in range(6, 24)), Level("float32"))


def levels_of(path: str) -> tuple[Level, ...]:
    """The storage levels a channel of `path` may take (weights stay float32)."""
    if path == "rotation":
        return ROTATION_LEVELS
    if path in ("translation", "scale"):
        return VECTOR_LEVELS
    return (Level("float32"),)


# --------------------------------------------------------------------------- the search


@dataclass
class _Choice:
    """One channel's options, cheapest first, each closer to the source than the one before:
    the levels, their encoded bytes and their largest key distance; ``at`` is the one in use."""

    plan: Any
    levels: list[Level]
    costs: list[int]
    distances: list[float]
    at: int = 0

    def set(self, i: int) -> None:
        self.at = i
        self.plan.level = self.levels[i]

    @property
    def cost(self) -> int:
        return self.costs[self.at]


def _own_level(plan: Any) -> Level:
    """The level that stores `plan` as the key search assumed (its storage)."""
    return Level(plan.storage if plan.path == "rotation" else "float32")


def _options(plan: Any, version: int, distance: Any) -> _Choice:
    """The levels of `plan`'s path that no other level beats on both bytes and distance
    (and the plan's own storage, which the key search made meet the bound), cheapest first."""
    values = plan.values[plan.keep]
    own = _own_level(plan)
    found = []
    for lv in levels_of(plan.path):
        d = float(np.max(distance(plan.path, values, lv.stored(values, plan.path)), initial=0.0))
        found.append((lv.cost(values, plan.path, version), d, lv))
    found.sort(key=lambda x: (x[0], x[1]))
    kept: list[tuple[int, float, Level]] = []
    for cost, d, lv in found:
        if not kept or d < kept[-1][1] or lv == own:
            kept.append((cost, d, lv))
    return _Choice(plan, [x[2] for x in kept], [x[0] for x in kept], [x[1] for x in kept])


def choose_levels(
    skeleton: Any,
    plans: list[Plan],
    precision: float,
    version: int,
    *,
    errors_of: ErrorsOf,
    distance: Any,
) -> NDArray[np.float64]:
    """Set ``plan.level`` on every keyed rotation, translation and scale plan: few encoded
    bytes such that the shell error stays under `precision` at every frame.

    1. Each channel takes its cheapest level whose key values stay within the
       plan's tolerance (its share of the budget, from the key search).
    2. While some joint is over the bound: on the worst joint's ancestor
       chain, the channel whose next finer level lowers that joint's error
       most per added byte moves to it. If this cannot reach the bound (the
       keys, not the bits, make the error), every channel goes back to its own
       storage, which the key search made meet it.
    3. Each channel, costliest first, takes the cheapest level that keeps the
       bound (measured each time; a second pass lowered nothing on the shared
       captures and a bisection over the levels found costlier ones: the error
       is not monotone in the bits once other channels round too).

    `errors_of(plans)` is the (F, J) shell error of the plans as a reader
    decodes them; `distance(path, values, stored)` the per-key distance.
    Returns the final errors: within the bound whenever the plans met it with
    their own storage.
    """
    limit = precision * (1.0 - 1e-6)  # a hair under: a reader may round differently
    choices = [_options(p, version, distance) for p in plans
               if p.path in ("rotation", "translation", "scale") and p.source is None
               and p.keep.size]  # fmt: skip
    own = [c.levels.index(_own_level(c.plan)) for c in choices]
    for c in choices:
        fits = [i for i, d in enumerate(c.distances) if d <= c.plan.tolerance]
        c.set(fits[0] if fits else len(c.levels) - 1)
    errors = _climb(skeleton, choices, plans, limit, errors_of)
    if errors.size and np.max(errors) > limit:
        for c, i in zip(choices, own, strict=True):
            c.set(i)
        errors = errors_of(plans)
    for c in sorted(choices, key=lambda c: -c.cost):
        was = c.at
        for i in range(was):  # cheapest first: the first that keeps the bound
            c.set(i)
            trial = errors_of(plans)
            if np.max(trial) <= limit:
                errors = trial
                break
        else:
            c.set(was)
    return errors


def _climb(
    skeleton: Any, choices: list[_Choice], plans: list[Plan], limit: float, errors_of: ErrorsOf
) -> NDArray[np.float64]:
    """Step 2 of :func:`choose_levels`: finer levels on the worst chain until the bound holds
    (or no finer level is left there); the errors."""
    by_joint: dict[int, list[_Choice]] = {}
    for c in choices:
        by_joint.setdefault(c.plan.node, []).append(c)
    errors = errors_of(plans)
    for _ in range(4 * sum(len(c.levels) for c in choices)):
        worst = errors.max(axis=0) if errors.size else np.zeros(0)
        if not worst.size or np.max(worst) <= limit:
            break
        j = int(np.argmax(worst))
        best = None
        for a in skeleton.ancestors(j):
            for c in by_joint.get(a, []):
                if c.at + 1 == len(c.levels):
                    continue
                was = c.at
                c.set(was + 1)
                trial = errors_of(plans)
                c.set(was)
                rate = (worst[j] - np.max(trial[:, j])) / max(c.costs[was + 1] - c.costs[was], 1)
                if best is None or rate > best[0]:
                    best = (rate, c, trial)
        if best is None or best[0] <= 0.0:
            break
        best[1].set(best[1].at + 1)
        errors = best[2]
    return errors


# --------------------------------------------------------------------------- shared key times


def time_cost(times: NDArray[np.float64], version: int) -> int:
    """Encoded bytes of a float32 time accessor holding `times`."""
    rows = np.ascontiguousarray(times, dtype=np.float32).reshape(-1, 1)
    return len(load_meshopt().encode_gltf_buffer(rows, "ATTRIBUTES", version))


def _group_cost(
    members: list[Plan], keys: NDArray[np.intp], frames: NDArray[np.float64], version: int
) -> int:
    """Bytes of `members` keyed at `keys` (each at its level) and their one time accessor."""
    values = sum(p.level.cost(p.values[keys], p.path, version) for p in members)
    return values + time_cost(frames[keys], version)


def share_key_times(plans: list[Plan], frames: NDArray[np.float64], version: int, precision: float,
                    *, errors_of: ErrorsOf) -> int:
    """Merge channels' key sets where one shared time accessor makes the file smaller.

    Channels with the same keys share a time accessor already; a group whose
    keys, joined with another group's, cost fewer encoded bytes (both groups'
    values at the union, each at its level, one accessor instead of two) is
    merged into the one that saves most, if the shell error measured with the
    merged keys stays under `precision` (a key more is a value rounded more at
    a frame that was interpolated before: the bound is not given), until no
    merge saves bytes. Returns the number of merges.
    """
    limit = precision * (1.0 - 1e-6)
    groups: dict[bytes, list[Plan]] = {}
    for p in plans:
        if p.level is not None and p.keep.size > 1:
            groups.setdefault(p.keep.tobytes(), []).append(p)
    sets = [(members[0].keep, members) for members in groups.values()]
    cost = [_group_cost(m, k, frames, version) for k, m in sets]
    refused: set[tuple[bytes, bytes]] = set()
    merges = 0
    while len(sets) > 1:
        best = None
        for i in range(len(sets)):
            for j in range(i + 1, len(sets)):
                pair = (sets[i][0].tobytes(), sets[j][0].tobytes())
                if pair in refused:
                    continue
                keys = np.union1d(sets[i][0], sets[j][0]).astype(np.intp)
                new = _group_cost(sets[i][1] + sets[j][1], keys, frames, version)
                saved = cost[i] + cost[j] - new
                if saved > 0 and (best is None or saved > best[0]):
                    best = (saved, i, j, keys, new, pair)
        if best is None:
            break
        _, i, j, keys, new, pair = best
        members = sets[i][1] + sets[j][1]
        old = [p.keep for p in members]
        for p in members:
            p.keep = keys
        if np.max(errors_of(plans)) > limit:
            for p, k in zip(members, old, strict=True):
                p.keep = k
            refused.add(pair)
            continue
        sets[j] = (keys, members)
        cost[j] = new
        del sets[i], cost[i]
        merges += 1
    return merges


def choose_storage(skeleton: Any, plans: list[Plan], frames: NDArray[np.float64], evaluator: Any,
                   precision: float, compression: str) -> NDArray[np.float64]:
    """Levels for every keyed channel, then shared key times, for a ``compression`` of
    :data:`CODEC_VERSION`; the final (F, J) shell errors (within `precision`)."""
    version = CODEC_VERSION[compression]

    def errors_of(pl: list[Plan]) -> NDArray[np.float64]:
        errors: NDArray[np.float64] = evaluator.errors(candidate_pose(skeleton, pl, frames))
        return errors

    choose_levels(skeleton, plans, precision, version, errors_of=errors_of, distance=_distance)
    share_key_times(plans, frames, version, precision, errors_of=errors_of)
    return errors_of(plans)
