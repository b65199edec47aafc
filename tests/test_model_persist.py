"""Save/load of a model's learned state: exact round trip, atomic write, clear errors."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from aara import AARA, Params
from aara.model.batch import BatchAARA
from aara.model.persist import ModelFileError
from model_helpers import PAPER_UNITS, assert_same_state, snapshot


def trained(seed: int = 0, steps: int = 60) -> AARA:
    rng = np.random.default_rng(seed)
    m = AARA(390, PAPER_UNITS, params=Params(mu=0.02, k=50), seed=seed)
    for t in range(steps):
        p = np.where(rng.random(390) < 0.05, rng.random(390), 0.0)
        m.step(p, {"arm": -0.5} if t % 5 == 0 else {"hand": 0.5} if t % 9 == 0 else None)
    return m


def test_round_trip_is_exact(tmp_path: Path) -> None:
    m = trained()
    path = m.save(tmp_path / "model.npz")
    m2 = AARA.load(path)
    assert_same_state(snapshot(m), snapshot(m2))
    assert m2.params == m.params and m2.seed == m.seed and m2.units == m.units and m2.t == m.t
    # and it goes on identically
    rng = np.random.default_rng(9)
    for _ in range(40):
        p = rng.random(390) * (rng.random(390) < 0.1)
        assert m.step(p, {"arm": 0.5}) == m2.step(p, {"arm": 0.5})
    assert_same_state(snapshot(m), snapshot(m2))


def test_batch_round_trip_with_per_model_params(tmp_path: Path) -> None:
    b = BatchAARA(3, 20, PAPER_UNITS, params=[Params(), Params(mu=0.05), Params(k=7)], seeds=4)
    b.step(np.full((3, 20), 0.5), {"arm": [-0.5, 0.0, 0.5]})
    b2 = BatchAARA.load(b.save(tmp_path / "b.npz"))
    assert_same_state(snapshot(b), snapshot(b2))
    assert [b2.params(i) for i in range(3)] == [b.params(i) for i in range(3)]
    with pytest.raises(ValueError, match="holds 3"):
        AARA.load(tmp_path / "b.npz")


def test_save_is_atomic_and_leaves_no_temporary(tmp_path: Path, monkeypatch) -> None:
    m = trained()
    path = m.save(tmp_path / "m.npz")
    good = path.read_bytes()
    m.step(np.zeros(390), {"arm": -0.5})

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="disk full"):
        m.save(path)
    assert path.read_bytes() == good  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]  # no temporary left


def test_truncated_file_is_a_clear_error(tmp_path: Path) -> None:
    path = trained().save(tmp_path / "m.npz")
    data = path.read_bytes()
    for cut in (10, len(data) // 2, len(data) - 30):
        bad = tmp_path / f"cut{cut}.npz"
        bad.write_bytes(data[:cut])
        with pytest.raises(ModelFileError, match=r"truncated|cannot be read|lacks"):
            AARA.load(bad)


def test_foreign_files_are_clear_errors(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(ModelFileError):
        AARA.load(text)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.arange(3))
    with pytest.raises(ModelFileError, match="not an AARA model"):
        AARA.load(other)
    with pytest.raises(FileNotFoundError):
        AARA.load(tmp_path / "missing.npz")


def _rewrite_header(src: Path, dst: Path, **changes) -> None:
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays["header"]))
    header.update(changes)
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(dst, **arrays)


def test_newer_version_is_refused(tmp_path: Path) -> None:
    path = trained().save(tmp_path / "m.npz")
    _rewrite_header(path, tmp_path / "new.npz", version=99)
    with pytest.raises(ModelFileError, match="newer"):
        AARA.load(tmp_path / "new.npz")


def test_inconsistent_file_is_refused(tmp_path: Path) -> None:
    path = trained().save(tmp_path / "m.npz")
    _rewrite_header(path, tmp_path / "bad.npz", units={"arm": ["POS1", "POS2"], "hand": ["open"]})
    with pytest.raises(ModelFileError, match="inconsistent"):
        AARA.load(tmp_path / "bad.npz")


def test_file_is_a_plain_npz(tmp_path: Path) -> None:
    """The documented format: a zip of .npy arrays with a JSON header."""
    path = trained().save(tmp_path / "m.npz")
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert {"header.npy", "weights.npy", "offsets.npy", "lability.npy", "state.npy"} <= names
    with np.load(path) as z:
        header = json.loads(bytes(z["header"]))
        assert header["format"] == "aara-model" and header["version"] == 1
        assert z["weights"].shape == (1, 6, 390)
