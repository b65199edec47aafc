"""Saving and loading a model's learned state.

Format (version 1): a NumPy ``.npz`` archive (a zip of ``.npy`` arrays, readable from any
language with a zip and NPY reader), holding

==============  ============  ===========================================================
array           dtype/shape   content
==============  ============  ===========================================================
``header``      uint8 (n,)    UTF-8 JSON: ``{"format": "aara-model", "version": 1,
                              "units": {name: [states]}, "rule": ..., "steps": t,
                              "seeds": [...], "aara_version": ...}``
``weights``     f8 (B, R, P)  W, reaction-major (units' states concatenated in R)
``offsets``     f8 (B, R)     b
``activations`` f8 (B, R)     a after the last step
``lability``    f8 (B, N)     l
``state``       i8 (B, N)     c, index within each unit
``switch``      i8 (B, N)     update of the last step's switch (0: none)
``mu``, ``lam``, ``alpha``    f8 (B,) the parameters of each model
``k``           i8 (B,)       K of each model
==============  ============  ===========================================================

B = 1 for a single :class:`aara.AARA`. The file is written to a temporary file in the
same folder, flushed to disk, then renamed over ``path``, so a crash never leaves a half
written model under that name. The round trip is exact (bit for bit).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from aara.atomic import atomic_write

if TYPE_CHECKING:
    from aara.model.batch import BatchAARA

FORMAT = "aara-model"
VERSION = 1

_ARRAYS = (
    "weights",
    "offsets",
    "activations",
    "lability",
    "state",
    "switch",
    "mu",
    "lam",
    "alpha",
    "k",
)


class ModelFileError(ValueError):
    """A file that is not a readable AARA model (truncated, foreign or too new)."""


def save_batch(batch: BatchAARA, path: str | Path) -> Path:
    """Write ``batch``'s learned state to ``path`` atomically. Returns the path."""
    from aara import __version__

    path = Path(path)
    header = {
        "format": FORMAT,
        "version": VERSION,
        "units": {name: list(states) for name, states in batch.units.items()},
        "rule": batch.rule,
        "steps": batch.t,
        "seeds": batch.seeds,
        "n_models": batch.n_models,
        "n_abstractions": batch.n_abstractions,
        "aara_version": __version__,
    }
    arrays = {
        "header": np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8),
        "weights": batch.W,
        "offsets": batch.b,
        "activations": batch.a,
        "lability": batch.l,
        "state": batch.c,
        "switch": batch.switch_update,
        "mu": batch.mu,
        "lam": batch.lam,
        "alpha": batch.alpha,
        "k": batch.k,
    }
    with atomic_write(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def load_batch(path: str | Path) -> BatchAARA:
    """Read a model state written by :func:`save_batch`.

    Raises
    ------
    FileNotFoundError
        No such file.
    ModelFileError
        (a ValueError) The file is truncated, not an AARA model, of a newer format
        version, or inconsistent.
    """
    from aara.model import equations as eq
    from aara.model.batch import BatchAARA, _validate_units

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no model file at {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if "header" not in names:
                raise ModelFileError(f"{path} is not an AARA model file (no header)")
            header = json.loads(bytes(z["header"]).decode("utf-8"))
            if not isinstance(header, dict) or header.get("format") != FORMAT:
                raise ModelFileError(f"{path} is not an AARA model file")
            version = header.get("version")
            if not isinstance(version, int) or version > VERSION:
                raise ModelFileError(
                    f"{path} has model format version {version!r}, newer than this aara "
                    f"reads (<= {VERSION}); upgrade aara to read it"
                )
            missing = [a for a in _ARRAYS if a not in names]
            if missing:
                raise ModelFileError(f"{path} lacks array(s) {missing}: truncated or damaged")
            arr = {a: z[a] for a in _ARRAYS}
    except ModelFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, UnicodeDecodeError) as exc:
        raise ModelFileError(
            f"{path} cannot be read as an AARA model (truncated or not one): {exc}"
        ) from None

    try:
        units = _validate_units(header["units"])
        B, R, P = arr["weights"].shape
        N = len(units)
        seeds = [int(s) for s in header["seeds"]]
        steps = int(header["steps"])
        rule = header["rule"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: inconsistent header: {exc}") from None
    sizes = [len(s) for s in units.values()]
    expect = {
        "offsets": (B, R),
        "activations": (B, R),
        "lability": (B, N),
        "state": (B, N),
        "switch": (B, N),
        "mu": (B,),
        "lam": (B,),
        "alpha": (B,),
        "k": (B,),
    }
    problems = [
        f"{k} has shape {arr[k].shape}, expected {v}"
        for k, v in expect.items()
        if arr[k].shape != v
    ]
    if sum(sizes) != R:
        problems.append(f"units have {sum(sizes)} reaction-states but weights have {R}")
    if len(seeds) != B:
        problems.append(f"{len(seeds)} seeds for {B} models")
    if problems:
        raise ModelFileError(f"{path} is inconsistent: " + "; ".join(problems))
    for k in ("weights", "offsets", "activations", "lability", "mu", "lam", "alpha"):
        if not np.all(np.isfinite(arr[k])):
            raise ModelFileError(f"{path}: {k} holds non-finite values")
    if np.any(arr["lability"] < 0):
        raise ModelFileError(f"{path}: negative lability")
    if np.any(arr["state"] < 0) or np.any(arr["state"] >= np.array(sizes)[None, :]):
        raise ModelFileError(f"{path}: a reaction-state index is out of range")

    from aara.model.params import Params

    try:
        plist = [
            Params(
                mu=float(arr["mu"][i]),
                lam=float(arr["lam"][i]),
                alpha=float(arr["alpha"][i]),
                k=int(arr["k"][i]),
                rule=rule,
            )
            for i in range(B)
        ]
    except ValueError as exc:
        raise ModelFileError(f"{path}: invalid parameters: {exc}") from None

    batch = BatchAARA(B, P, units, params=plist, seeds=seeds, offsets=_split(arr["offsets"], units))
    batch.W = np.ascontiguousarray(arr["weights"], dtype=np.float64)
    batch.b = np.ascontiguousarray(arr["offsets"], dtype=np.float64)
    batch.a = np.ascontiguousarray(arr["activations"], dtype=np.float64)
    batch.l = np.ascontiguousarray(arr["lability"], dtype=np.float64)
    batch.c = np.ascontiguousarray(arr["state"], dtype=np.int64)
    batch.switch_update = np.ascontiguousarray(arr["switch"], dtype=np.int64)
    batch.t = steps
    assert batch.segments == [eq.Segment(sum(sizes[:i]), s) for i, s in enumerate(sizes)]
    return batch


def _split(offsets: np.ndarray, units: dict[str, tuple[str, ...]]) -> dict[str, np.ndarray]:
    out, start = {}, 0
    for name, states in units.items():
        out[name] = offsets[:, start : start + len(states)]
        start += len(states)
    return out
