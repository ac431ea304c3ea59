"""Choosing keys per channel so that the object-space error stays under a precision.

The search in three steps, all on the values as a reader decodes them:

1. **A budget per channel from the hierarchy.** A local rotation error of
   ``theta`` at joint ``a`` moves a vertex of ``a``'s subtree by at most
   ``theta * R_a``, ``R_a`` the largest distance from ``a`` to any shell vertex
   below it over the clip; a translation error ``delta`` moves them by at most
   ``|delta| * S``, ``S`` the parent's largest world scale; a scale error by
   ``|delta| * S * R_a / s_a``. Each joint gets a share of the precision (split
   between its animated kinds) and each channel is reduced to that local
   tolerance: rotations by :func:`quatbatch.reduce_keys` (which never makes a
   new segment of 120 degrees or more), translations, scales and morph weights
   by a componentwise twin of it (:func:`quatbatch.kernels.tracks.reduce_vectors`).
2. **Repair.** The shell error of the whole candidate is measured at every
   frame (:class:`~quatbatch.compress.ShellEvaluator`); at each frame where a
   joint exceeds the precision, that frame becomes a key of every channel of
   the joint and its ancestors (errors add down the hierarchy), until no frame
   exceeds it. Where a key is already there and the error stays, the storage
   of those channels gets finer (int8 -> int16 -> float32).
3. **Constant channels** keep one key, or none when the rest value fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io.gltf import Channel
from ..kernels.tracks import reduce_vectors
from ..reduction import reduce_keys, sign_aligned_angle
from ..skeleton import Pose, Skeleton
from ..storage import as_stored
from .error import ShellEvaluator

__all__ = ["Plan", "candidate_pose", "plan_channels", "repair"]

#: Bytes of one stored key value, by path and storage.
VALUE_BYTES = {"int8": 4, "int16": 8, "float32": 16}
#: Storages of rotations, coarsest first.
ROTATION_STORAGE = ("int8", "int16", "float32")
#: A new rotation segment must stay under this angle (radians): reduce_keys' rule.
SEGMENT_LIMIT = 2.0 * np.pi / 3.0


@dataclass(eq=False)
class Plan:
    """The keys chosen for one channel: indices into the clip's frames.

    ``values`` are the source values at every frame (float64, rotations unit),
    ``keep`` the kept frame indices (empty: the channel is dropped, the node's
    rest value holds), ``storage`` how the values are written.
    """

    node: int
    path: str
    interpolation: str  # "LINEAR" or "STEP"
    values: NDArray[np.float64]
    keep: NDArray[np.intp]
    storage: str = "float32"
    tolerance: float = 0.0
    cache: tuple[Any, ...] | None = None
    reach: float = 0.0
    source: Channel | None = None  # written unchanged (see keep_cheaper_sources)
    level: Any = None  # a meshopt storage level (bitrate.Level), set by choose_levels

    @property
    def n_keys(self) -> int:
        return len(self.source.times) if self.source is not None else int(self.keep.size)

    def channel(self, frames: NDArray[np.float64]) -> Channel | None:
        """The channel as a reader decodes it from the file (float32 times), None if dropped."""
        if self.source is not None:
            return self.source
        if self.keep.size == 0:
            return None
        kept = self.values[self.keep]
        if self.level is not None:
            values = self.level.stored(kept, self.path)
        else:
            values = as_stored(kept, self.storage)
        times = frames[self.keep].astype(np.float32)
        return Channel(self.node, None, self.path, self.interpolation, times, values)


def _distance(path: str, values: np.ndarray, stored: np.ndarray) -> np.ndarray:
    """Per-frame distance between source values and a stored value (angle for rotations)."""
    if path == "rotation":
        return sign_aligned_angle(values, np.broadcast_to(stored, values.shape))
    diff = values - np.asarray(stored, dtype=np.float64)
    if path == "weights":
        largest: np.ndarray = np.max(np.abs(diff), axis=-1)
        return largest
    length: np.ndarray = np.linalg.norm(diff, axis=-1)
    return length


def _reduce_step(plan: Plan, storage: str) -> np.ndarray:
    """STEP keys: a key wherever the value has moved more than the tolerance from the last kept."""
    keep = [0]
    for i in range(1, plan.values.shape[0]):
        stored = as_stored(plan.values[keep[-1]], storage)
        if _distance(plan.path, plan.values[i : i + 1], stored)[0] > plan.tolerance:
            keep.append(i)
    return np.asarray(keep, dtype=np.intp)


def _reduce(plan: Plan, frames: np.ndarray, storage: str) -> np.ndarray:
    if plan.interpolation == "STEP":
        return _reduce_step(plan, storage)
    n = frames.shape[0]
    if n == 1:
        return np.zeros(1, dtype=np.intp)
    if plan.path == "rotation":
        return reduce_keys(frames, plan.values, plan.tolerance, storage=storage)
    seg = frames.astype(np.float32).astype(np.float64)
    keys = as_stored(plan.values, storage)
    keep = np.empty(n, dtype=np.intp)
    tol = plan.tolerance * (1.0 - 1e-9)
    count = reduce_vectors(frames, seg, plan.values, keys, tol, plan.path == "weights", keep)
    return keep[:count].copy()


def _collapse(plan: Plan, rest: np.ndarray | None) -> None:
    """One key for a constant channel; none if the rest value fits."""
    if rest is not None and np.all(_distance(plan.path, plan.values, rest) <= plan.tolerance):
        plan.keep = np.zeros(0, dtype=np.intp)
        return
    first = as_stored(plan.values[0], plan.storage)
    if plan.keep.size > 1 and np.all(_distance(plan.path, plan.values, first) <= plan.tolerance):
        plan.keep = np.zeros(1, dtype=np.intp)


def _reach(
    skeleton: Skeleton, world: np.ndarray, shell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: the largest distance to a shell vertex of its subtree, and world scales."""
    lin = world[..., :3]  # (F, J, 3, 3)
    pos = world[..., 3]
    colnorm = np.linalg.norm(lin, axis=-2).max(axis=-1)  # (F, J) largest axis length
    sigma = None
    if lin.size and np.max(np.abs(colnorm - 1.0)) > 1e-6:  # scaled: Frobenius bounds the norm
        sigma = np.sqrt(np.sum(lin * lin, axis=(-2, -1))).max(axis=0)
    n = skeleton.n_joints
    reach = np.zeros(n)
    children: list[list[int]] = [[] for _ in range(n)]
    for j in range(n):
        if skeleton.parents[j] >= 0:
            children[skeleton.parents[j]].append(j)
    for a in range(n):
        stack, sub = [a], []
        while stack:
            c = stack.pop()
            sub.append(c)
            stack += children[c]
        d = np.linalg.norm(pos[:, sub] - pos[:, a : a + 1], axis=-1) + shell * colnorm[:, sub]
        reach[a] = float(d.max()) if d.size else shell
    parent_scale = np.ones(n)
    if sigma is not None:
        for j in range(n):
            if skeleton.parents[j] >= 0:
                parent_scale[j] = sigma[skeleton.parents[j]]
    return reach, parent_scale


def plan_channels(
    skeleton: Skeleton,
    channels: list[Channel],
    frames: NDArray[np.float64],
    source: Pose,
    evaluator: ShellEvaluator,
    precision: float,
    weights_tolerance: float,
    share: float = 0.5,
) -> list[Plan]:
    """The first key choice for every channel, from the per-joint budgets (step 1 and 3)."""
    world = evaluator.world.reshape(*evaluator.world.shape[:2], 3, 4)
    reach, parent_scale = _reach(skeleton, world, evaluator.shell)
    kinds: dict[int, int] = {}
    for ch in channels:
        if ch.path != "weights":
            kinds[ch.node] = kinds.get(ch.node, 0) + 1
    plans = []
    for ch in channels:
        j = ch.node
        interp = "STEP" if ch.interpolation == "STEP" else "LINEAR"
        if ch.path == "weights":
            values = ch.sample(frames).astype(np.float64)
            plan = Plan(j, "weights", interp, values, np.zeros(0, np.intp), "float32")
            plan.tolerance = weights_tolerance
            rest = None
        else:
            values = {"rotation": source.r, "translation": source.t, "scale": source.s}[ch.path]
            values = values[:, j].copy()
            budget = share * precision / kinds[j]
            if ch.path == "rotation":
                tol = budget / reach[j]
            elif ch.path == "translation":
                tol = budget / parent_scale[j]
            else:
                smallest = max(float(np.min(np.abs(source.s[:, j]))), 1e-12)
                tol = budget * smallest / (parent_scale[j] * reach[j])
            plan = Plan(j, ch.path, interp, values, np.zeros(0, np.intp), "float32", tol)
            rest = {"rotation": skeleton.rotation, "translation": skeleton.translation,
                    "scale": skeleton.scale}[ch.path][j]  # fmt: skip
        plan.reach = float(reach[j])
        if plan.path == "rotation":
            # int16 at every frame where its rounding alone exceeds the local tolerance:
            # the tolerance is a worst-case share, and the repair step makes the
            # storage finer only where the measured error asks for it
            best = (0, np.arange(frames.shape[0], dtype=np.intp), "int16")
            for storage in ROTATION_STORAGE[:2]:
                try:
                    keep = _reduce(plan, frames, storage)
                except ValueError:  # the storage alone exceeds the tolerance
                    continue
                cost = keep.size * (VALUE_BYTES[storage] + 4)
                if best[0] == 0 or cost < best[0]:
                    best = (cost, keep, storage)
            plan.keep, plan.storage = best[1], best[2]
        else:
            plan.keep = _reduce(plan, frames, "float32")
        _collapse(plan, rest)
        plans.append(plan)
    return plans


def candidate_pose(skeleton: Skeleton, plans: list[Plan], frames: np.ndarray) -> Pose:
    """The local pose a reader computes at `frames` from the planned keys.

    Each plan's samples are cached until its keys or storage change (the
    repair rounds touch few channels).
    """
    n = skeleton.n_joints
    nf = frames.shape[0]
    t = np.broadcast_to(skeleton.translation, (nf, n, 3)).copy()
    r = np.broadcast_to(skeleton.rotation, (nf, n, 4)).copy()
    s = np.broadcast_to(skeleton.scale, (nf, n, 3)).copy()
    target = {"translation": t, "rotation": r, "scale": s}
    for p in plans:
        if p.path == "weights" or p.n_keys == 0:
            continue
        key = ("source",) if p.source is not None else (p.storage, p.level, p.keep.tobytes())
        if p.cache is None or p.cache[0] != key:
            channel = p.channel(frames)
            assert channel is not None  # (n_keys > 0: a channel with keys)
            p.cache = (key, channel.sample(frames))
        target[p.path][:, p.node] = p.cache[1]
    return Pose(t, r, s)


def value_bytes(plan: Plan) -> int:
    """Bytes of one stored key value of `plan`."""
    if plan.path == "rotation":
        return VALUE_BYTES[plan.storage]
    return 4 * int(plan.values.shape[1])


def densify(plans: list[Plan], n_frames: int) -> bool:
    """Key every frame of the channels for which that is smaller, sharing one time accessor.

    A channel with its own key times costs ``k (v + 4)`` bytes; keyed at every
    frame it costs ``F v`` plus its share of the one time accessor of all
    dense channels. More keys never leave a frame further from its source
    value than quantization, so the bound is kept (the caller checks again).
    """
    changed = False
    for p in plans:
        v = value_bytes(p)
        if 1 < p.keep.size < n_frames and n_frames * v < p.keep.size * (v + 4):
            p.keep = np.arange(n_frames, dtype=np.intp)
            changed = True
    return changed


def source_bytes(ch: Channel) -> int:
    """Bytes of a channel written as it is: float32 values (and tangents), float32 times."""
    per_key = 3 if ch.interpolation == "CUBICSPLINE" else 1
    return len(ch.times) * (4 * int(np.shape(ch.values)[1]) * per_key + 4)


def keep_cheaper_sources(plans: list[Plan], sources: list[Channel]) -> list[Plan]:
    """Mark the plans whose source channel, written unchanged, is smaller (a cubic curve, say).

    A source channel reproduces itself exactly, so the bound only gets easier;
    returns the plans that changed (the caller measures again).
    """
    changed = []
    for p, ch in zip(plans, sources, strict=True):
        own = p.keep.size * (value_bytes(p) + 4)
        if p.source is None and p.keep.size and source_bytes(ch) < own:
            src_t = np.asarray(ch.times)
            if src_t.dtype == np.float32:  # a glTF channel: exactly what was read
                p.source = ch
                changed.append(p)
    return changed


def _can_refine(plan: Plan) -> bool:
    return plan.path == "rotation" and plan.storage != "float32"


def _finer(plan: Plan) -> bool:
    if plan.path != "rotation" or plan.storage == "float32":
        return False
    plan.storage = ROTATION_STORAGE[ROTATION_STORAGE.index(plan.storage) + 1]
    return True


def repair(
    skeleton: Skeleton,
    plans: list[Plan],
    frames: np.ndarray,
    evaluator: ShellEvaluator,
    precision: float,
    max_rounds: int = 200,
) -> np.ndarray:
    """Add keys (and finer storage) until the shell error is under `precision` at every frame.

    Returns the final (F, J) error array. Also enforces the segment rule on
    the final rotation keys (a split can in principle lengthen an arc).
    """
    by_joint: dict[int, list[Plan]] = {}
    for p in plans:
        if p.path != "weights":
            by_joint.setdefault(p.node, []).append(p)
    chains = [skeleton.ancestors(j) for j in range(skeleton.n_joints)]
    limit = precision * (1.0 - 1e-6)  # a hair under: a reader may round differently
    errors = evaluator.errors(candidate_pose(skeleton, plans, frames))
    for _ in range(max_rounds):
        bad = errors > limit
        if not bad.any():
            break
        touched: dict[int, set[int]] = {}
        for j in np.flatnonzero(bad.any(axis=0)):
            rows = np.flatnonzero(bad[:, j])
            for a in chains[j]:
                for p in by_joint.get(a, []):
                    touched.setdefault(id(p), set()).update(rows.tolist())
        stuck = True
        for p in plans:
            touched_rows = touched.get(id(p))
            if not touched_rows:
                continue
            new = np.union1d(p.keep, np.fromiter(touched_rows, dtype=np.intp))
            if new.size > p.keep.size:
                stuck = False
            p.keep = new.astype(np.intp)
        if stuck:  # every key is there and the error stays: finer storage, nearest the root
            coarse = [p for p in plans if id(p) in touched and _can_refine(p)]
            if not coarse:
                break
            _finer(max(coarse, key=lambda p: p.reach))
        errors = evaluator.errors(candidate_pose(skeleton, plans, frames))
    for p in plans:
        if p.path == "rotation" and p.interpolation == "LINEAR":
            p.keep = split_long_segments(p.values, p.keep, p.storage)
    return evaluator.errors(candidate_pose(skeleton, plans, frames))


def split_long_segments(values: np.ndarray, keep: np.ndarray, storage: str) -> np.ndarray:
    """`keep` with keys added until every new segment (skipping frames) stays under 120 degrees."""
    keep = np.asarray(keep, dtype=np.intp)
    while keep.size > 1:
        a, b = keep[:-1], keep[1:]
        stored = as_stored(values[keep], storage)
        angle = sign_aligned_angle(stored[:-1].astype(np.float64), stored[1:])
        long = (b > a + 1) & ~(angle < SEGMENT_LIMIT)
        if not long.any():
            break
        keep = np.union1d(keep, (a[long] + b[long]) // 2).astype(np.intp)
    return keep
