"""The baselines of aara.learners and the Learner interface they share with AARA.

Each learner's defining property (the ultrastable S jumps on a negative NP and only then;
the accumulator's mechanisms are independent per label and the label reaches no other
learner; TAMER's Ĥ moves toward the reinforcement with exactly its density's credit), and
one interface test over all five names (bad input refused with the state unchanged,
bit-exact save/load, same seed same run, malformed files refused).
"""

from __future__ import annotations

import functools
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aara import AARA
from aara.learners import (
    NAMES,
    AccumulatorLearner,
    ContextError,
    Learner,
    LearnerFileError,
    TamerLearner,
    TamerParams,
    UltrastableLearner,
    UltrastableParams,
    give_context,
    load_learner,
    make_learner,
)
from aara.model.report import StepReport
from model_helpers import PAPER_UNITS

P = 390
OURS = ("ultrastable", "accumulator", "tamer")  # the kinds whose files this package writes


# ---------------------------------------------------------------------- helpers
def build(name: str, n_abstractions: int = P, seed: int = 0, **params) -> Learner:
    """A learner by name, given the label E1 if (and only if) it takes labels."""
    learner = make_learner(name, n_abstractions, PAPER_UNITS, seed, **params)
    give_context(learner, "E1")
    return learner


def sparse_p(rng: np.random.Generator, n: int = P, k: int = 20) -> np.ndarray:
    p = np.zeros(n)
    idx = rng.choice(n, size=min(k, n), replace=False)
    p[idx] = rng.uniform(0.0, 1.0, size=len(idx))
    return p


def random_nps(rng: np.random.Generator) -> dict[str, float] | None:
    r = rng.random()
    if r < 0.6:
        return None
    unit = "arm" if rng.random() < 0.5 else "hand"
    return {unit: float(rng.choice([-0.5, 0.5, 0.0]))}


def read_file(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """A saved file's header (without the version of aara) and arrays."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays.pop("header")).decode("utf-8"))
    header.pop("aara_version", None)
    return header, arrays


def fingerprint(learner: Learner, folder: Path, name: str = "fp.npz") -> tuple[dict, dict]:
    return read_file(learner.save(folder / name))


def assert_same(a: tuple[dict, dict], b: tuple[dict, dict]) -> None:
    assert a[0] == b[0]
    assert a[1].keys() == b[1].keys()
    for k in a[1]:
        assert a[1][k].dtype == b[1][k].dtype, k
        np.testing.assert_array_equal(a[1][k], b[1][k], err_msg=k)


def need_last_step(learner: object) -> None:
    assert hasattr(learner, "last_step"), f"{type(learner).__name__} has no last_step"


@pytest.fixture(autouse=True)
def _no_fsync(monkeypatch: pytest.MonkeyPatch) -> None:
    """Saves here are compared, not crash-tested: skip fsync (~10 ms a save on this disk).

    The atomic write itself is tested in :func:`test_save_is_atomic`.
    """
    monkeypatch.setattr(os, "fsync", lambda fd: None)


@pytest.fixture
def folder() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


def warm(learner: Learner, steps: int = 40, seed: int = 3, n: int = P) -> Learner:
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        learner.step(sparse_p(rng, n), random_nps(rng))
    return learner


@functools.cache
def warmed(name: str) -> Learner:
    """One learner per name after a few steps (tests take a copy)."""
    return warm(build(name), 12)


# ---------------------------------------------------------------------- the interface
def test_registry_names() -> None:
    assert NAMES == ("aara", "aara-multiplicative", "ultrastable", "accumulator", "tamer")
    assert isinstance(make_learner("aara", P, PAPER_UNITS, 0), AARA)
    assert make_learner("aara", P, PAPER_UNITS, 0).params.rule == "threshold"
    m = make_learner("aara-multiplicative", P, PAPER_UNITS, 0, mu=0.02)
    assert (m.params.rule, m.params.mu, m.params.k) == ("multiplicative", 0.02, 100)
    assert isinstance(make_learner("ultrastable", P, PAPER_UNITS, 0), UltrastableLearner)
    assert isinstance(make_learner("accumulator", P, PAPER_UNITS, 0), AccumulatorLearner)
    tm = make_learner("tamer", P, PAPER_UNITS, 0, delay="gamma")
    assert isinstance(tm, TamerLearner) and tm.params.delay == "gamma"


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("hebbian", {}, "unknown learner 'hebbian'"),
        ("aara", {"rule": "multiplicative"}, "rule is set by the learner's name"),
        ("aara", {"gamma": 1}, "unknown parameter"),
        ("aara", {"mu": -1}, "mu"),
        ("ultrastable", {"half_width": -0.5}, "half_width"),
        ("accumulator", {"lr": 1}, "unknown parameter"),
        ("tamer", {"learning_rate": 2.0}, "learning_rate"),
        ("tamer", {"delay": "exponential"}, "delay"),
        ("tamer", {"delay_min": 0.7}, "delay_max must be > delay_min"),
        ("tamer", {"gamma_shape": 2.5}, "gamma_shape"),
        ("tamer", {"dt": 0}, "dt"),
    ],
)
def test_registry_refuses_bad_names_and_params(name: str, params: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_learner(name, P, PAPER_UNITS, 0, **params)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((0, PAPER_UNITS, 0), "n_abstractions"),
        ((P, {}, 0), "units"),
        ((P, {"arm": ["a", "a"]}, 0), "repeated"),
        ((P, PAPER_UNITS, -1), "seed"),
    ],
)
def test_construction_is_validated(name: str, args: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_learner(name, *args)


@pytest.mark.parametrize("name", NAMES)
def test_interface_members(name: str, folder: Path) -> None:
    learner = build(name, seed=5)
    assert learner.units == {u: tuple(s) for u, s in PAPER_UNITS.items()}
    assert (learner.n_abstractions, learner.t, learner.seed) == (P, 0, 5)
    assert set(learner.states) == set(PAPER_UNITS)
    assert all(learner.states[u] in PAPER_UNITS[u] for u in PAPER_UNITS)
    rng = np.random.default_rng(0)
    out = learner.step(sparse_p(rng), {"arm": -0.5})
    assert out == learner.states and learner.t == 1
    twin = learner.copy()
    assert type(twin) is type(learner) and twin.t == 1 and twin.states == learner.states
    before = fingerprint(learner, folder)
    warm(twin, 20)  # the copy is independent
    assert_same(before, fingerprint(learner, folder))
    path = learner.save(folder / "x.npz")
    assert isinstance(path, Path) and path.exists()
    again = type(learner).load(path)
    assert type(again) is type(learner) and again.t == 1 and again.states == learner.states
    assert type(load_learner(path)) is type(learner)


@pytest.mark.parametrize("name", NAMES)
def test_is_a_learner(name: str) -> None:
    learner = build(name)
    need_last_step(learner)
    assert isinstance(learner, Learner)


@pytest.mark.parametrize("name", NAMES)
def test_last_step_report(name: str) -> None:
    learner = build(name)
    need_last_step(learner)
    rng = np.random.default_rng(1)
    for _ in range(8):
        learner.step(sparse_p(rng))
    out = learner.step(sparse_p(rng), {"arm": -0.5, "hand": 0.0})
    r = learner.last_step
    assert isinstance(r, StepReport)
    assert (r.t, r.states) == (learner.t, out)
    assert set(r.acted) == {"arm"}  # a zero NP is no NP
    e = r.acted["arm"]
    assert e.dtype.kind == "i" and np.all((e >= 0) & (e < P)) and np.all(np.diff(e) > 0)
    if r.activations_after is not None:
        assert {u: len(a) for u, a in r.activations_after.items()} == {"arm": 4, "hand": 2}
    learner.step(sparse_p(rng))
    assert learner.last_step.acted == {} and learner.last_step.activations_before is None


class PairMapping(Mapping):
    """A mapping whose keys need not be hashable (so a list can reach step())."""

    def __init__(self, pairs: list) -> None:
        self._pairs = pairs

    def __getitem__(self, key):
        for k, v in self._pairs:
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self):
        return iter(k for k, _ in self._pairs)

    def __len__(self) -> int:
        return len(self._pairs)


GOOD = np.zeros(P)
BAD_INPUT = [
    ("short p", np.zeros(P - 1), None, "length 390"),
    ("2-D p", np.zeros((2, P)), None, "length 390"),
    ("NaN in p", np.where(np.arange(P) == 7, np.nan, 0.0), None, "NaN"),
    ("inf in p", np.where(np.arange(P) == 7, np.inf, 0.0), None, "inf"),
    ("p > 1", np.where(np.arange(P) == 7, 1.5, 0.0), None, r"\[0, 1\]"),
    ("p < 0", np.where(np.arange(P) == 7, -0.1, 0.0), None, r"\[0, 1\]"),
    ("p not numbers", "not numbers", None, "numbers|length"),
    ("unknown unit", GOOD, {"leg": 0.5}, "unknown unit 'leg'"),
    ("one unknown unit", GOOD, {"arm": -0.5, "leg": 0.5}, "unknown unit"),
    ("NaN NP", GOOD, {"arm": np.nan}, "not finite"),
    ("inf NP", GOOD, {"arm": -np.inf}, "not finite"),
    ("NP not a number", GOOD, {"arm": "bad"}, "must be a number"),
    ("nps not a mapping", GOOD, [("arm", 0.5)], "mapping"),
    ("unhashable unit key", GOOD, PairMapping([(["arm"], -0.5)]), "unknown unit"),
]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(("case", "p", "nps", "message"), BAD_INPUT, ids=[c[0] for c in BAD_INPUT])
def test_bad_input_refused_and_nothing_changes(
    name: str, case: str, p, nps, message: str, folder: Path
) -> None:
    learner = warmed(name).copy()
    before = fingerprint(learner, folder)
    states, t = learner.states, learner.t
    with pytest.raises((ValueError, TypeError)) as err:
        learner.step(p, nps)
    assert_same(before, fingerprint(learner, folder))
    assert (learner.states, learner.t) == (states, t)
    assert issubclass(err.type, ValueError), f"{case}: {err.type.__name__}: {err.value}"
    assert err.match(message)


@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    name=st.sampled_from(NAMES),
    run=st.integers(0, 2**32 - 1),
    n_steps=st.integers(0, 40),
    seed=st.integers(0, 2**63),
)
def test_save_load_is_bit_exact(name: str, run: int, n_steps: int, seed: int) -> None:
    n = 24
    rng = np.random.default_rng(run)
    learner = build(name, n, seed)
    labels = ["E1", "E2", "E3"]
    for _ in range(n_steps):
        if rng.random() < 0.1:
            give_context(learner, labels[int(rng.integers(3))])
        learner.step(sparse_p(rng, n, 5), random_nps(rng))
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        path = learner.save(folder / "a.npz")
        loaded = type(learner).load(path)
        assert_same(read_file(path), fingerprint(loaded, folder, "b.npz"))
        assert (loaded.t, loaded.seed, loaded.states) == (learner.t, learner.seed, learner.states)
        for _ in range(15):  # and it goes on identically
            if rng.random() < 0.2:
                label = labels[int(rng.integers(3))]
                assert give_context(learner, label) == give_context(loaded, label)
            p, nps = sparse_p(rng, n, 5), random_nps(rng)
            assert learner.step(p, nps) == loaded.step(p, nps)
        assert_same(fingerprint(learner, folder, "c.npz"), fingerprint(loaded, folder, "d.npz"))


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_run(name: str, folder: Path) -> None:
    a, b, other = build(name, seed=11), build(name, seed=11), build(name, seed=12)
    rng = np.random.default_rng(4)
    for i in range(150):
        if i % 50 == 49:
            for x in (a, b, other):
                give_context(x, ("E2", "E3", "E1")[i // 50])
        p, nps = sparse_p(rng), random_nps(rng)
        assert a.step(p, nps) == b.step(p, nps)
        other.step(p, nps)
    assert_same(fingerprint(a, folder, "a.npz"), fingerprint(b, folder, "b.npz"))
    _, aa = fingerprint(a, folder, "a.npz")
    _, ao = fingerprint(other, folder, "o.npz")
    assert (a.seed, other.seed) == (11, 12)
    assert any(not np.array_equal(aa[k], ao[k]) for k in aa), (
        "a different seed must give different draws"
    )


# ---------------------------------------------------------------------- files
def rewrite(path: Path, header: dict, arrays: dict[str, np.ndarray]) -> None:
    data = {"header": np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)}
    np.savez(path, **data, **arrays)


def saved(name: str, folder: Path) -> tuple[Path, dict, dict]:
    learner = build(name)
    give_context(learner, "E2")
    warm(learner, 30)
    path = learner.save(folder / "good.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays.pop("header")).decode("utf-8"))
    return path, header, arrays


@pytest.mark.parametrize("name", NAMES)
def test_malformed_files_are_refused(name: str, folder: Path) -> None:
    path, header, arrays = saved(name, folder)
    cls = type(load_learner(path))
    bad = folder / "bad.npz"
    ours = name in OURS

    def refused(field: str | None = None) -> ValueError:
        with pytest.raises(ValueError) as err:
            cls.load(bad)
        if ours:
            assert isinstance(err.value, LearnerFileError), err.value
            if field is not None:
                assert err.value.field == field, err.value
                assert field in str(err.value)
        return err.value

    raw = path.read_bytes()
    for cut in (10, len(raw) // 2, len(raw) - 10):
        bad.write_bytes(raw[:cut])
        refused()
    bad.write_bytes(b"not a learner at all" * 10)
    refused()
    with pytest.raises(FileNotFoundError):
        cls.load(folder / "absent.npz")

    for key in arrays:
        rewrite(bad, header, {k: v for k, v in arrays.items() if k != key})
        assert key in str(refused(key))
        shorter = (
            arrays[key][:-1] if arrays[key].ndim and len(arrays[key]) > 1 else arrays[key][None]
        )
        rewrite(bad, header, {**arrays, key: shorter})
        refused(key if ours else None)
        if arrays[key].dtype.kind == "f":
            broken = arrays[key].copy()
            broken.flat[0] = np.nan
            rewrite(bad, header, {**arrays, key: broken})
            refused(key if ours else None)
        elif ours:
            broken = arrays[key].copy()
            broken.flat[0] = -1
            rewrite(bad, header, {**arrays, key: broken})
            refused(key)
    if not ours:
        return
    rewrite(bad, header, {**arrays, "extra": np.zeros(2)})
    refused("extra")
    rewrite(
        bad, header, {**arrays, next(iter(arrays)): arrays[next(iter(arrays))].astype(np.float32)}
    )
    refused(next(iter(arrays)))
    for field, value in [
        ("format", "aara-model"),
        ("version", 99),
        ("version", "1"),
        ("kind", "homeostat"),
        ("units", {}),
        ("units", {"arm": "POS1"}),
        ("n_abstractions", 0),
        ("n_abstractions", 10**12),
        ("seed", -3),
        ("seed", True),
        ("t", -1),
        ("params", {"bogus": 1}),
        ("params", []),
    ]:
        rewrite(bad, {**header, field: value}, arrays)
        refused(field)
    rewrite(bad, {**header, "n_abstractions": P + 1}, arrays)
    refused()  # every array then has the wrong shape
    data = {"header": np.frombuffer(b"{not json", dtype=np.uint8), **arrays}
    np.savez(bad, **data)
    refused("header")
    other = "tamer" if name != "tamer" else "ultrastable"
    wrong = build(other).save(folder / "other.npz")
    with pytest.raises(LearnerFileError, match="kind") as err:
        cls.load(wrong)
    assert err.value.field == "kind"
    aara_file = build("aara").save(folder / "aara.npz")
    with pytest.raises(LearnerFileError) as err:
        cls.load(aara_file)
    assert err.value.field == "format"


@pytest.mark.parametrize("name", OURS)
def test_save_is_atomic(name: str, folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    learner = warmed(name).copy()
    path = learner.save(folder / "m.npz")
    good = path.read_bytes()
    learner.step(np.zeros(P), {"arm": -0.5})

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="disk full"):
        learner.save(path)
    assert path.read_bytes() == good  # the old file is intact
    assert [f.name for f in folder.iterdir()] == ["m.npz"]  # and no temporary is left


@pytest.mark.parametrize("name", NAMES)
def test_a_single_array_file_is_refused(name: str, folder: Path) -> None:
    path, _, _ = saved(name, folder)
    cls = type(load_learner(path))
    np.save(folder / "single.npy", np.zeros(3))
    with pytest.raises((ValueError, TypeError)) as err:
        cls.load(folder / "single.npy")
    assert issubclass(err.type, LearnerFileError if name in OURS else ValueError), err.value


@pytest.mark.parametrize(
    ("name", "field", "value"),
    [
        ("accumulator", "labels", ["E1", "E1"]),
        ("accumulator", "labels", [""]),
        ("accumulator", "context", "E9"),
        ("accumulator", "mechanism_steps", [1]),
        ("accumulator", "mechanism_steps", [10**9, 0]),
        ("tamer", "history_len", 99),
        ("tamer", "history_pos", -1),
        ("tamer", "history_pos", 6),
    ],
)
def test_malformed_kind_fields_are_refused(name: str, field: str, value, folder: Path) -> None:
    path, header, arrays = saved(name, folder)
    rewrite(folder / "bad.npz", {**header, field: value}, arrays)
    with pytest.raises(LearnerFileError) as err:
        type(load_learner(path)).load(folder / "bad.npz")
    assert err.value.field == field, err.value


def test_learners_import_nothing_of_the_rest() -> None:
    code = (
        "import sys, aara.learners\n"
        "bad = [m for m in sys.modules if m.split('.')[:2] in "
        "(['aara', 'world'], ['aara', 'perception'], ['aara', 'tutor'], "
        "['aara', 'experiment'], ['aara', 'teach'])]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


# ---------------------------------------------------------------------- the label
def test_label_reaches_only_the_accumulator(folder: Path) -> None:
    for name in NAMES:
        learner = make_learner(name, P, PAPER_UNITS, 0)
        if name == "accumulator":
            assert type(learner).wants_context is True
            assert give_context(learner, "E3") is True and learner.context == "E3"
            continue
        warm(learner, 10)
        assert getattr(type(learner), "wants_context", False) is not True
        assert not hasattr(learner, "set_context"), f"{name} must have no way to get the label"
        before = fingerprint(learner, folder)
        assert give_context(learner, "E3") is False
        assert_same(before, fingerprint(learner, folder))
    with pytest.raises(ValueError, match="label"):
        give_context(make_learner("accumulator", P, PAPER_UNITS, 0), "")
    with pytest.raises(ValueError, match="label"):
        give_context(make_learner("tamer", P, PAPER_UNITS, 0), 3)


# ---------------------------------------------------------------------- ultrastable
def unit_state(learner: UltrastableLearner, unit: str) -> tuple[np.ndarray, np.ndarray]:
    return learner.weights(unit).copy(), learner.offsets(unit).copy()


def test_ultrastable_jumps_on_a_negative_np_and_only_then() -> None:
    u = UltrastableLearner(P, PAPER_UNITS, seed=2)
    rng = np.random.default_rng(5)
    jumps = 0
    for _ in range(300):
        nps = {un: float(rng.choice([-0.5, 0.5, 0.0])) for un in PAPER_UNITS if rng.random() < 0.3}
        before = {un: unit_state(u, un) for un in PAPER_UNITS}
        counts = u.jumps
        p = sparse_p(rng)
        u.step(p, nps)
        for un in PAPER_UNITS:
            (S0, b0), (S1, b1) = before[un], unit_state(u, un)
            n = nps.get(un, 0.0)
            if n < 0:
                jumps += 1
                assert np.all(S1 != S0) and np.all(b1 != b0), "S changes entirely"
                assert u.jumps[un] == counts[un] + 1
                np.testing.assert_array_equal(u.last_step.acted[un], np.arange(P))
            else:
                np.testing.assert_array_equal(S1, S0)
                np.testing.assert_array_equal(b1, b0)
                assert u.jumps[un] == counts[un]
                if un in u.last_step.acted:
                    assert n > 0 and len(u.last_step.acted[un]) == 0
            # the reaction is argmax(b + pS), ties to the lowest index
            a = b1 + p @ S1
            assert u.states[un] == PAPER_UNITS[un][int(np.argmax(a))]
            np.testing.assert_allclose(u.last_step.activations_after[un], a, rtol=0, atol=1e-12)
    assert jumps > 30  # the test saw many jumps


def test_ultrastable_positive_np_changes_nothing(folder: Path) -> None:
    rewarded, plain = (
        UltrastableLearner(P, PAPER_UNITS, seed=3),
        UltrastableLearner(P, PAPER_UNITS, seed=3),
    )
    rng = np.random.default_rng(6)
    for i in range(200):
        p = sparse_p(rng)
        nps = {"arm": -0.5} if i % 37 == 0 else {"arm": 0.5, "hand": 0.5}
        assert rewarded.step(p, nps) == plain.step(p, {"arm": -0.5} if i % 37 == 0 else None)
    assert_same(fingerprint(rewarded, folder, "a.npz"), fingerprint(plain, folder, "b.npz"))
    # and the loop is told so (a reward to them is not "unteachable")
    for name in NAMES:
        says = getattr(type(warmed(name)), "ignores_positive_nps", False) is True
        assert says == (name in ("ultrastable", "accumulator")), name


def test_ultrastable_draws_are_fresh_uniform_and_memoryless() -> None:
    a = UltrastableLearner(P, PAPER_UNITS, seed=8)
    b = UltrastableLearner(P, PAPER_UNITS, seed=8)
    S0, b0 = unit_state(a, "arm")
    for x in (S0, b0):
        assert x.min() >= -0.5 and x.max() < 0.5
    assert abs(S0.mean()) < 0.05 and abs(S0.std() - 1 / math.sqrt(12)) < 0.02
    half = UltrastableLearner(P, PAPER_UNITS, params=UltrastableParams(half_width=0.1), seed=8)
    assert abs(half.weights("arm")).max() < 0.1
    # Two systems that saw different things: their first jump lands on the same value
    # (it depends on the seed, the unit and the jump count only, not on history).
    rng = np.random.default_rng(7)
    for _ in range(30):
        a.step(sparse_p(rng))
    b.step(np.ones(P))
    a.step(sparse_p(rng), {"arm": -0.5})
    b.step(np.zeros(P), {"arm": -0.5})
    S1, b1 = unit_state(a, "arm")
    np.testing.assert_array_equal(S1, b.weights("arm"))
    np.testing.assert_array_equal(b1, b.offsets("arm"))
    assert not np.array_equal(S1, S0)
    np.testing.assert_array_equal(a.weights("hand"), b.weights("hand"))  # hand never jumped
    assert abs(np.corrcoef(S0.ravel(), S1.ravel())[0, 1]) < 0.1


# ---------------------------------------------------------------------- accumulator
def mech_state(m: UltrastableLearner) -> list:
    out: list = [m.t, m.states, m.jumps]
    for un in PAPER_UNITS:
        out += [m.weights(un).copy(), m.offsets(un).copy(), m.activations(un).copy()]
    return out


def assert_same_mech(x: list, y: list) -> None:
    assert x[:3] == y[:3]
    for a, b in zip(x[3:], y[3:], strict=True):
        np.testing.assert_array_equal(a, b)


def test_accumulator_needs_a_label() -> None:
    acc = AccumulatorLearner(P, PAPER_UNITS, seed=0)
    with pytest.raises(ContextError, match="set_context"):
        acc.step(np.zeros(P))
    with pytest.raises(ValueError, match="set_context"):
        _ = acc.states
    assert (acc.t, acc.labels, acc.context) == (0, (), None)
    with pytest.raises(ValueError, match="label"):
        acc.set_context("")
    acc.set_context("E1")
    assert acc.step(np.zeros(P)) == acc.states and acc.t == 1


def test_accumulator_mechanisms_are_independent_per_label() -> None:
    acc = AccumulatorLearner(P, PAPER_UNITS, seed=4)
    plain = UltrastableLearner(P, PAPER_UNITS, seed=4)
    rng = np.random.default_rng(8)
    acc.set_context("E2")
    for i in range(50):
        p, nps = sparse_p(rng), ({"arm": -0.5} if i % 10 == 0 else None)
        acc.step(p, nps)
        plain.step(p, nps)
    e2 = mech_state(acc.mechanism("E2"))
    e2_states, plain_arm = acc.states, plain.weights("arm").copy()
    acc.set_context("E1")  # teaching under E1 ...
    for i in range(200):
        p, nps = sparse_p(rng), {"arm": -0.5, "hand": -0.5} if i % 5 == 0 else None
        acc.step(p, nps)
        plain.step(p, nps)
    assert acc.mechanism("E1").jumps == {"arm": 40, "hand": 40}
    assert_same_mech(e2, mech_state(acc.mechanism("E2")))  # ... leaves E2 bit-identical
    acc.set_context("E2")
    assert acc.states == e2_states and acc.t == 250
    assert not np.array_equal(plain.weights("arm"), plain_arm)  # one S for all: E2's is lost


def test_accumulator_new_label_is_seeded_by_seed_and_label() -> None:
    a, b, c = (AccumulatorLearner(P, PAPER_UNITS, seed=s) for s in (1, 1, 2))
    a.set_context("E1")
    a.step(np.full(P, 0.3), {"arm": -0.5})
    a.set_context("E2")
    b.set_context("E3")
    b.set_context("E2")
    c.set_context("E2")
    assert_same_mech(mech_state(a.mechanism("E2")), mech_state(b.mechanism("E2")))
    assert not np.array_equal(a.mechanism("E2").weights("arm"), c.mechanism("E2").weights("arm"))
    assert not np.array_equal(b.mechanism("E2").weights("arm"), b.mechanism("E3").weights("arm"))
    plain = UltrastableLearner(P, PAPER_UNITS, seed=1)
    assert not np.array_equal(plain.weights("arm"), a.mechanism("E2").weights("arm"))
    with pytest.raises(ValueError, match="no mechanism"):
        a.mechanism("E9")


# ---------------------------------------------------------------------- TAMER
def test_tamer_time_step_is_the_worlds() -> None:
    from aara.learners import tamer
    from aara.world.base import DT

    assert tamer.DT == DT and TamerParams().dt == DT


def density_integral(prm: TamerParams, lo: float, hi: float) -> float:
    """∫_lo^hi f, computed independently of the learner's CDF."""
    if prm.delay == "uniform":  # the overlap of [lo, hi] with the support, over its width
        overlap = max(0.0, min(hi, prm.delay_max) - max(lo, prm.delay_min))
        return overlap / (prm.delay_max - prm.delay_min)
    hi = min(hi, prm.gamma_cutoff)
    if hi <= lo:
        return 0.0
    x = np.linspace(lo, hi, 4001)  # composite Simpson on the gamma pdf
    k, th = prm.gamma_shape, prm.gamma_scale
    f = x ** (k - 1) * np.exp(-x / th) / (math.factorial(k - 1) * th**k)
    h = (hi - lo) / 4000
    return float(h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


@pytest.mark.parametrize(
    "prm",
    [
        TamerParams(),
        TamerParams(delay_min=0.25, delay_max=0.55, learning_rate=0.7),
        TamerParams(delay_min=0.0, delay_max=0.1),
        TamerParams(delay="gamma"),
    ],
    ids=["paper-uniform", "off-grid-uniform", "immediate", "paper-gamma"],
)
def test_tamer_credit_follows_the_delay_density(prm: TamerParams) -> None:
    units = {"u": ["a", "b", "c"], "v": ["x", "y"]}
    n = 6
    tm = TamerLearner(n, units, params=prm, seed=0)
    rng = np.random.default_rng(9)
    ps: list[np.ndarray] = []
    acts: list[int] = []
    checked = 0
    for i in range(80):
        p = sparse_p(rng, n, 3)
        h = float(rng.choice([-0.5, 0.5])) if i % 4 == 3 else None
        w0 = tm.weights("u").copy()
        v0 = tm.weights("v").copy()
        tm.step(p, None if h is None else {"u": h})
        if h is not None:
            expect = np.zeros_like(w0)
            for d in range(1, len(ps) + 1):
                c = density_integral(prm, (d - 1) * prm.dt, d * prm.dt)
                if d > prm.window:
                    assert c < 1e-2  # the window leaves out almost nothing
                    continue
                x, a = np.append(ps[-d], 1.0), acts[-d]
                err = h - w0[a] @ x
                expect[a] += prm.learning_rate * c * err * x / (x @ x)
            np.testing.assert_allclose(tm.weights("u") - w0, expect, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(tm.weights("v"), v0)  # only u's NP, only u's Ĥ
            checked += 1
        ps.append(p)
        acts.append(units["u"].index(tm.states["u"]))
        # greedy on Ĥ (ties at random)
        hv = tm.predict(p)["u"]
        assert hv[acts[-1]] >= hv.max() - 1e-9
    assert checked == 20


def test_tamer_moves_toward_the_reinforcement() -> None:
    # the scripted tutor's window: the NP credits exactly the step it judged (d = 1)
    tm = TamerLearner(P, PAPER_UNITS, TamerParams(delay_min=0.0, delay_max=0.1), seed=0)
    p = sparse_p(np.random.default_rng(1))
    shown = tm.step(p)["arm"]
    after = tm.step(p, {"arm": -0.5})["arm"]
    arm = PAPER_UNITS["arm"]
    # the reaction judged was punished to exactly h (η = 1, credit 1); the rest stay at 0
    h = tm.predict(p)["arm"]
    assert h[arm.index(shown)] == pytest.approx(-0.5, abs=1e-12)
    assert after != shown and h[arm.index(after)] == 0.0
    np.testing.assert_array_equal(tm.last_step.acted["arm"], np.flatnonzero(p))
    tm.step(p, {"arm": 0.5})  # rewards the reaction after the punishment
    h = tm.predict(p)["arm"]
    assert h[arm.index(after)] == pytest.approx(0.5, abs=1e-12)
    assert all(tm.step(p)["arm"] == after for _ in range(20))  # now strictly best: kept


def test_tamer_breaks_ties_at_random_by_seed() -> None:
    """Ĥ = 0 everywhere: every step is a tie among all reactions, drawn uniformly from
    (seed, unit, t); another seed draws differently, a reloaded learner the same."""
    p = np.zeros(P)
    arm = PAPER_UNITS["arm"]
    runs = {}
    for seed in (0, 1):
        tm = TamerLearner(P, PAPER_UNITS, seed=seed)
        runs[seed] = [tm.step(p)["arm"] for _ in range(400)]
    counts = [runs[0].count(a) for a in arm]
    assert min(counts) > 60  # 100 expected each; all four are drawn
    assert runs[0] != runs[1]


def test_tamer_tie_break_survives_save_and_load(tmp_path: Path) -> None:
    p = np.zeros(P)
    a = TamerLearner(P, PAPER_UNITS, seed=5)
    for _ in range(7):
        a.step(p)
    a.save(tmp_path / "t.npz")
    b = TamerLearner.load(tmp_path / "t.npz")
    assert [a.step(p) for _ in range(30)] == [b.step(p) for _ in range(30)]


def test_tamer_credits_nothing_without_history() -> None:
    tm = TamerLearner(P, PAPER_UNITS, seed=0)
    p = np.full(P, 0.5)
    tm.step(p, {"arm": -0.5})  # no earlier step exists
    tm.step(p, {"arm": -0.5})  # step 1 is d = 1: no credit under the 0.2-0.6 s density
    assert len(tm.last_step.acted["arm"]) == 0
    np.testing.assert_array_equal(tm.weights("arm"), 0.0)
    tm.step(p)
    tm.step(p, {"arm": -0.5})  # step 1 is now d = 3: credit 0.25
    assert len(tm.last_step.acted["arm"]) == P and tm.weights("arm")[:, -1].min() < 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"learning_rate": 0}, "learning_rate"),
        ({"learning_rate": math.nan}, "learning_rate"),
        ({"delay_min": -0.1}, "delay_min"),
        ({"delay_max": math.inf}, "delay_max"),
        ({"gamma_shape": 0}, "gamma_shape"),
        ({"gamma_shape": True}, "gamma_shape"),
        ({"gamma_scale": -1}, "gamma_scale"),
        ({"delay": "gamma", "gamma_cutoff": 2000.0}, "credit window"),
    ],
)
def test_tamer_params_are_validated(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TamerParams(**kwargs)
    assert TamerParams.from_dict(TamerParams().to_dict()) == TamerParams()
