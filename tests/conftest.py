"""Shared fixtures: the edge-case sampler, random rotations, comparisons up to sign.

Also the count of real-data tests (those that read ``SHARED_DATA``) in the summary.
"""

from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import numpy as np
import pytest

EPS64 = np.finfo(np.float64).eps
EPS32 = np.finfo(np.float32).eps

#: The team's read-only folder of real files; absent in a user's clone.
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

EULER_AXES = [
    "".join(p) for p in itertools.product("xyz", repeat=3) if p[0] != p[1] and p[1] != p[2]
]
#: All 24 sequences: 12 extrinsic (lower case) and 12 intrinsic (upper case).
EULER_SEQS = EULER_AXES + [s.upper() for s in EULER_AXES]


def edge_quaternions() -> np.ndarray:
    """The fixed edge-case sampler, shape (M, 4), unit quaternions (w, x, y, z).

    Identity, +-basis quaternions, 180-degree turns about axes and diagonals,
    angles of 1e-10 and just short of 180 degrees about several axes, and both
    signs of each. Antipodal pairs are made from this set by negation.
    """
    rows = []
    basis = np.eye(4)
    rows += list(basis) + list(-basis)
    axes = [
        (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1),
        (1, 1, 1), (1, -1, 1), (-1, 2, 3), (3, -1, 0.5),
    ]  # fmt: skip
    for axis in axes:
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        for angle in (np.pi, 1e-10, np.pi - 1e-7, np.pi - 1e-12, 1e-5, np.pi / 2, 2.0):
            q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * a])
            rows += [q, -q]
    out = np.array(rows)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def random_quaternions(n: int, seed: int = 0) -> np.ndarray:
    """Uniform random unit quaternions from an independent generator (not quatbatch's)."""
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def gimbal_angles(seq: str) -> np.ndarray:
    """Euler angle triples (radians) at gimbal lock for ``seq``: middle angle at its limits."""
    symmetric = seq[0].lower() == seq[2].lower()
    middles = (0.0, np.pi) if symmetric else (np.pi / 2, -np.pi / 2)
    rows = []
    for mid in middles:
        for a, c in ((0.3, 0.0), (-1.2, 0.7), (2.5, -2.0), (0.0, 0.0)):
            rows.append((a, mid, c))
    return np.array(rows)


def sign_align(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``q`` with each row's sign chosen to be closest to ``ref`` (same rotation)."""
    s = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return q * s


def assert_finite_where_ref_is(got, ref, what="output"):
    """Fail, naming the rows, where ``got`` has a NaN/inf and ``ref`` is finite.

    NaN is an accepted answer only where the reference itself is not finite (NaN
    input, exact antipodes): Python's ``max`` and a finite-mask both drop NaN, so
    every comparison helper calls this first.
    """
    got = np.asarray(got, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    got, ref = np.broadcast_arrays(got, ref)
    if got.size == 0:
        return
    if got.ndim == 0:
        got, ref = got.reshape(1, 1), ref.reshape(1, 1)
    elif got.ndim == 1:
        got, ref = got[:, None], ref[:, None]
    g = np.isfinite(got).reshape(*got.shape[:-1], -1).all(axis=-1)
    r = np.isfinite(ref).reshape(*ref.shape[:-1], -1).all(axis=-1)
    bad = np.argwhere(~g & r)
    if bad.size:
        rows = [tuple(int(i) for i in b) for b in bad[:10]]
        first = tuple(bad[0])
        raise AssertionError(
            f"{what} is not finite where the array it is compared with is, at "
            f"{len(bad)} row(s), first {rows}: got {got[first]}, reference {ref[first]}"
        )


def assert_same_rotation(q, ref, atol):
    """Assert two quaternion arrays encode the same rotations, up to sign, componentwise.

    A NaN/inf row of ``q`` where ``ref`` is finite fails with its index, and so does a
    finite row where ``ref`` is NaN; rows NaN in both are accepted.
    """
    q = np.asarray(q, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    assert q.shape == ref.shape, (q.shape, ref.shape)
    assert_finite_where_ref_is(q, ref)
    assert_finite_where_ref_is(ref, q, what="the reference")
    err = np.abs(sign_align(q, ref) - ref)
    err = np.where(np.isfinite(ref), err, 0.0)
    worst = float(err.max()) if err.size else 0.0
    if worst > atol:
        row = np.unravel_index(int(np.argmax(err)), err.shape)[:-1]
        raise AssertionError(
            f"max component error {worst:.3e} > {atol:.3e} at row {tuple(map(int, row))}"
        )


def euler_jump_bound(step, mid, symmetric):
    """The largest change of an Euler angle between consecutive frames that the motion allows.

    ``step``: the rotation angle between the frames (degrees, (F - 1, ...)); ``mid``: the
    middle angle of every frame (degrees, (F, ...)). The Euler-angle rates satisfy
    ``|a'|, |c'| <= |w| / |cos b|`` (Tait-Bryan; ``/ |sin b|`` for symmetric sequences)
    and ``|b'| <= |w|``, so a continuous filter moves no angle by more than about
    ``step / |cos b|``, with ``b`` the nearer-to-lock of the two frames. The factor 1.1
    covers ``b`` changing within the step: on the CMU and Boxing_Toes files in every order
    the tests use, the largest measured ratio of jump to ``step / |cos b|`` is 1.01. The
    bound is capped at 90 degrees (a +-180 or 360 degree slip is a wrong filter anywhere).
    """
    m = np.radians(np.asarray(mid, dtype=np.float64))
    lever = np.abs(np.sin(m)) if symmetric else np.abs(np.cos(m))
    lever = np.minimum(lever[1:], lever[:-1])
    with np.errstate(divide="ignore"):
        return np.minimum(1.1 * np.asarray(step) / lever, 90.0)


def write_morph_gltf(path, times, weights) -> Path:
    """A minimal glTF written by hand: one triangle with ``T`` morph targets, animated by one
    LINEAR morph-weight channel with key times ``times`` (K,) and weights (K, T).

    JSON and one base64 data-URI buffer, built here (not by quatbatch's writers), so
    tests of morph weights need neither the shared data nor the code under test.
    """
    import base64
    import json

    times = np.asarray(times, dtype="<f4")
    weights = np.asarray(weights, dtype="<f4")
    n_targets = weights.shape[1]
    triangle = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    shifts = [np.roll(np.eye(3, dtype="<f4"), k, axis=0) * 0.1 for k in range(n_targets)]
    parts = [triangle, *shifts, times, weights.reshape(-1)]
    blob, views, accessors = b"", [], []
    for arr in parts:
        data = arr.tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        kind = "VEC3" if arr.ndim == 2 else "SCALAR"
        acc = {"bufferView": len(views) - 1, "componentType": 5126, "type": kind,
               "count": int(arr.shape[0])}  # fmt: skip
        if arr.ndim == 2 or arr is times:  # POSITION and animation inputs need bounds
            acc["min"] = np.atleast_1d(arr.min(axis=0)).tolist()
            acc["max"] = np.atleast_1d(arr.max(axis=0)).tolist()
        accessors.append(acc)
        blob += data
    primitive = {"attributes": {"POSITION": 0},
                 "targets": [{"POSITION": 1 + k} for k in range(n_targets)]}  # fmt: skip
    sampler = {"input": 1 + n_targets, "output": 2 + n_targets, "interpolation": "LINEAR"}
    channel = {"sampler": 0, "target": {"node": 0, "path": "weights"}}
    uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii")
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "blob", "mesh": 0}],
        "meshes": [{"primitives": [primitive], "weights": [0.0] * n_targets}],
        "animations": [{"name": "morph", "channels": [channel], "samplers": [sampler]}],
        "buffers": [{"byteLength": len(blob), "uri": uri}],
        "bufferViews": views,
        "accessors": accessors,
    }
    path = Path(path)
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(params=[np.float64, np.float32], ids=["f64", "f32"])
def dtype(request):
    return request.param


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def parallel_path(monkeypatch):
    """Force every kernel onto its prange twin, so the parallel code is tested too."""
    import quatbatch._jit as jit

    monkeypatch.setattr(jit, "PARALLEL_THRESHOLD", 0)


# --------------------------------------------------------------------------- real-data tests
#
# A real-data test is one that reads ../shared/data (SHARED_DATA): found by watching, with
# an audit hook, for the files and folders it opens, lists, globs, copies or hands to a
# subprocess, in its own setup, call and teardown or in a fixture it uses (a module-scoped
# fixture that read the data counts for every test that uses it). A test skipped with a
# reason that names the shared data is one that would have read it. The summary says how
# many ran; with QUATBATCH_REQUIRE_DATA=1 (CI: .ci/run sets it) a test skipped for the
# data's absence fails the session, while a clone without the data stays green.

_DATA_EVENTS = {"open", "os.listdir", "os.scandir", "glob.glob", "shutil.copyfile",
                "subprocess.Popen"}  # fmt: skip


class _RealData:
    def __init__(self) -> None:
        self.prefix = str(SHARED_DATA)
        self.watching = False
        self.reads = 0  # audited touches of the data while watching
        self.tests: set[str] = set()  # node ids that touched it themselves
        self.fixtures: set[int] = set()  # ids of fixture definitions whose setup touched it
        self.current: str | None = None
        self.ran: dict[str, str] = {}  # node id -> "passed" / "failed"
        self.skipped_without_data: set[str] = set()

    def names_data(self, value) -> bool:
        if isinstance(value, (list, tuple)):
            return any(self.names_data(v) for v in value)
        try:
            text = os.fsdecode(value)
        except TypeError:
            return False
        return self.prefix in text

    def audit(self, event: str, args: tuple) -> None:
        if self.watching and event in _DATA_EVENTS and self.names_data(args[:2]):
            self.reads += 1
            if self.current is not None:
                self.tests.add(self.current)

    def is_data_test(self, item) -> bool:
        if item.nodeid in self.tests:
            return True
        info = getattr(item, "_fixtureinfo", None)
        for defs in getattr(info, "name2fixturedefs", {}).values():
            if defs and id(defs[-1]) in self.fixtures:
                return True
        return False

    @staticmethod
    def skip_names_data(report) -> bool:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        return "shared/data" in reason or "shared data" in reason or str(SHARED_DATA) in reason


_REAL = _RealData()


def pytest_configure(config):
    sys.addaudithook(_REAL.audit)  # (an audit hook cannot be removed: it checks a flag first)
    _REAL.watching = True


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _REAL.current = item.nodeid
    yield
    _REAL.current = None


@pytest.hookimpl(hookwrapper=True)
def pytest_fixture_setup(fixturedef, request):
    before = _REAL.reads
    yield
    if _REAL.reads > before:
        _REAL.fixtures.add(id(fixturedef))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.skipped and _REAL.skip_names_data(report):
        _REAL.skipped_without_data.add(item.nodeid)
    elif report.when == "call" and _REAL.is_data_test(item):
        _REAL.ran[item.nodeid] = "failed" if report.failed else "passed"
    elif report.failed and _REAL.is_data_test(item):  # a setup or teardown error
        _REAL.ran[item.nodeid] = "failed"


def pytest_sessionfinish(session, exitstatus):
    if os.environ.get("QUATBATCH_REQUIRE_DATA") == "1" and _REAL.skipped_without_data:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    ran, skipped = _REAL.ran, _REAL.skipped_without_data - set(_REAL.ran)
    if not ran and not skipped:
        return
    failed = sum(v == "failed" for v in ran.values())
    where = SHARED_DATA if SHARED_DATA.is_dir() else f"{SHARED_DATA}, absent"
    line = f"real-data tests ({where}): {len(ran)} ran ({failed} failed), {len(skipped)} skipped"
    terminalreporter.write_sep("-", line)
    if skipped and os.environ.get("QUATBATCH_REQUIRE_DATA") == "1":
        terminalreporter.write_line(
            f"QUATBATCH_REQUIRE_DATA=1: {len(skipped)} real-data test(s) skipped because "
            f"the shared data is absent, e.g. {sorted(skipped)[0]}: the session fails"
        )


#: Arguments that make each command parse: its required options, every optional one left out
#: (tests/test_cli.py, tests/test_cli_defaults.py).
COMMAND_ARGS = {
    "info": ["x.bvh"],
    "resample": ["x.bvh", "-o", "y.bvh", "--fps", "30"],
    "reduce": ["x.bvh", "-o", "y.glb", "--tolerance", "1"],
    "convert": ["x.bvh", "y.glb"],
    "compress": ["x.bvh", "-o", "y.glb", "--precision", "1", "--shell", "1"],
    "demo": [],
    "compile": [],
}
