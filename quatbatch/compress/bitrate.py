"""Per-channel bit rates for meshopt-compressed output: a storage level for each channel.

With EXT_meshopt_compression / KHR_meshopt_compression a key's stored size is
not its accessor's width: the byte codec packs the deltas of each byte column,
so a channel costs what its encoded bufferView costs, and fewer significant
bits cost fewer bytes. A :class:`Level` is one way to store a channel's values:

* rotations: the QUATERNION filter at ``bits`` (6-16; three components and
  the index of the fourth), plain normalized int16, the EXPONENTIAL filter on
  float32 (``bits`` 18-23), or plain float32;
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
imported on first use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..storage import as_stored

#: meshopt's bitstream versions: 0 for EXT_meshopt_compression, 1 for KHR (a v1 stream is
#: valid only under the KHR extension).
CODEC_VERSION = {"meshopt": 0, "meshopt-khr": 1}


def codec() -> Any:
    """The ``meshopt`` module, or an ImportError that names the extra to install."""
    try:
        import meshopt
    except ImportError:
        raise ImportError(
            "meshopt compression needs the meshopt package: pip install 'quatbatch[meshopt]'"
        ) from None
    return meshopt


@dataclass(frozen=True)
class Level:
    """One way to store a channel: ``kind`` ("quaternion", "int16", "exponential",
    "float32") and, for the filters, the ``bits`` kept."""

    kind: str
    bits: int = 0

    @property
    def filter(self) -> str:
        """The glTF bufferView filter name (``NONE`` for the plain storages)."""
        return {"quaternion": "QUATERNION", "exponential": "EXPONENTIAL"}.get(self.kind, "NONE")

    @property
    def storage(self) -> str:
        """The accessor's component storage: ``"int16"`` (normalized) or ``"float32"``."""
        return "int16" if self.kind in ("quaternion", "int16") else "float32"

    def filtered(self, values: NDArray[np.float64], path: str) -> NDArray:
        """The rows the bufferView holds before the byte codec (file order: x, y, z, w)."""
        mo = codec()
        rows = _file_order(values, path)
        if self.kind == "quaternion":
            return mo.encode_filter_quat(rows.astype(np.float32), 8, self.bits)
        if self.kind == "exponential":
            return mo.encode_filter_exp(rows.astype(np.float32), self.bits, "SharedComponent")
        if self.kind == "int16":
            return np.ascontiguousarray(as_stored(rows, "int16") * 32767.0).round().astype(np.int16)
        return np.ascontiguousarray(rows, dtype=np.float32)

    def encoded(self, values: NDArray[np.float64], path: str, version: int) -> bytes:
        """The bufferView's bytes: the filtered rows through meshopt's ATTRIBUTES codec."""
        rows = self.filtered(values, path)
        return codec().encode_gltf_buffer(rows.reshape(rows.shape[0], -1), "ATTRIBUTES", version)

    def cost(self, values: NDArray[np.float64], path: str, version: int) -> int:
        """Encoded bytes of `values` at this level."""
        return len(self.encoded(values, path, version))

    def stored(self, values: NDArray[np.float64], path: str) -> NDArray[np.float32]:
        """`values` as a reader decodes them at this level (scalar first), float32."""
        if self.kind in ("int16", "float32"):
            return as_stored(values, self.storage)
        rows = self.filtered(values, path)
        stride = rows.dtype.itemsize * (rows.size // rows.shape[0])
        mo = codec()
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


def _scalar_first(values: NDArray, path: str) -> NDArray:
    return values[:, [3, 0, 1, 2]] if path == "rotation" else values


#: The levels of each path, cheapest (fewest bits) first within a kind.
ROTATION_LEVELS = (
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
    """One channel's options: its levels, each one's encoded bytes and largest key distance."""

    plan: Any
    levels: list[Level]
    costs: list[int]
    distances: list[float]
    at: int = 0  # the index of the level in use

    def set(self, i: int) -> None:
        self.at = i
        self.plan.level = self.levels[i]

    @property
    def cost(self) -> int:
        return self.costs[self.at]

    def finer(self) -> int | None:
        """The cheapest level closer to the source than the one in use (None: none is)."""
        now = self.distances[self.at]
        better = [i for i, d in enumerate(self.distances) if d < now]
        return min(better, key=lambda i: self.costs[i]) if better else None


def _options(plan: Any, version: int, distance) -> _Choice:
    """Every level of `plan`'s path that is not dominated (a level both costlier and further
    from the source than another is never the best), cheapest first."""
    values = plan.values[plan.keep]
    found = []
    for lv in levels_of(plan.path):
        d = float(np.max(distance(plan.path, values, lv.stored(values, plan.path)), initial=0.0))
        found.append((lv.cost(values, plan.path, version), d, lv))
    found.sort(key=lambda x: (x[0], x[1]))
    kept, best = [], np.inf
    for cost, d, lv in found:
        if d < best:
            kept.append((cost, d, lv))
            best = d
    return _Choice(plan, [x[2] for x in kept], [x[0] for x in kept], [x[1] for x in kept])


def choose_levels(
    skeleton: Any,
    plans: list,
    frames: NDArray[np.float64],
    evaluator: Any,
    precision: float,
    version: int,
    *,
    errors_of: Any,
    distance: Any,
    max_rounds: int = 2000,
) -> NDArray[np.float64]:
    """Set ``plan.level`` on every keyed rotation, translation and scale plan: the fewest
    encoded bytes such that the shell error stays under `precision` at every frame.

    1. Each channel takes its cheapest level whose key values stay within the
       plan's own tolerance (its share of the budget, from the key search).
    2. While some joint is over the bound: on the worst joint's ancestor chain,
       the channel whose next finer level lowers that joint's error most per
       added byte moves to it.
    3. Each channel, costliest first, takes the cheapest level that keeps the
       bound (measured, every frame).

    `errors_of(plans)` is the (F, J) shell error of the plans as a reader
    decodes them; `distance(path, values, stored)` the per-key distance.
    Returns the final errors. A plan with no finer level left and the bound
    still missed keeps float32 (the caller's verification decides).
    """
    limit = precision * (1.0 - 1e-6)  # a hair under: a reader may round differently
    choices = [_options(p, version, distance) for p in plans
               if p.path in ("rotation", "translation", "scale") and p.source is None
               and p.keep.size]  # fmt: skip
    by_joint: dict[int, list[_Choice]] = {}
    for c in choices:
        fits = [i for i, d in enumerate(c.distances) if d <= c.plan.tolerance]
        c.set(min(fits, key=lambda i: c.costs[i]) if fits else len(c.levels) - 1)
        by_joint.setdefault(c.plan.node, []).append(c)
    errors = errors_of(plans)
    for _ in range(max_rounds):
        worst = errors.max(axis=0) if errors.size else np.zeros(0)
        if not worst.size or worst.max() <= limit:
            break
        j = int(np.argmax(worst))
        best = None
        for a in skeleton.ancestors(j):
            for c in by_joint.get(a, []):
                i = c.finer()
                if i is None:
                    continue
                was = c.at
                c.set(i)
                trial = errors_of(plans)
                c.set(was)
                gain = worst[j] - trial[:, j].max()
                rate = gain / max(c.costs[i] - c.cost, 1)
                if best is None or rate > best[0]:
                    best = (rate, c, i, trial)
        if best is None:
            break
        best[1].set(best[2])
        errors = best[3]
    if errors.size and errors.max() > limit:
        return errors
    for c in sorted(choices, key=lambda c: -c.cost):
        was = c.at
        for i in sorted(range(len(c.levels)), key=lambda i: c.costs[i]):
            if c.costs[i] >= c.costs[was]:
                break
            c.set(i)
            trial = errors_of(plans)
            if trial.max() <= limit:
                errors = trial
                break
            c.set(was)
    return errors
