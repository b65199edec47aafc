"""What every learner shares with :class:`aara.AARA`: the :class:`Learner` interface.

A learner maps the abstractions p and the tutor's NPs to one reaction-state per unit, one
logged time-step at a time. The AARA model (:class:`aara.AARA`) and the baselines of this
package (:mod:`aara.learners.ultrastable`, :mod:`aara.learners.accumulator`,
:mod:`aara.learners.tamer`) all satisfy :class:`Learner`, so one experiment loop runs any
of them.

The environment label (the one privileged channel)
---------------------------------------------------
Ashby's accumulator of adaptations keeps its adaptations only because a gate Γ is told
which environment it is in (E1, E2, E3). AARA, the ultrastable system and TAMER are never
told. The label travels through one explicit channel, used by the accumulator alone:

* a learner class that wants it sets the class attribute ``wants_context = True`` and
  has a method ``set_context(label: str)``;
* the loop passes it with :func:`give_context`, which calls ``set_context`` only on such a
  learner and returns whether it did. A learner without ``wants_context`` never receives
  the label (it has no ``set_context`` at all).

The loop calls ``give_context(learner, env)`` before the first step of each environment
visit (and before reading ``learner.states`` for the first time: the accumulator has no
reaction until its gate is set).

What ``last_step.acted`` means
------------------------------
``acted[unit]`` holds the indices of the abstraction elements a unit's non-zero NP
changed; an empty array means the NP changed nothing. For AARA that is a fault of the
layout (no element >= α: the loop records it as *unteachable*; AARA's class flag
``nothing_acted_is_unteachable = True`` says so). For the ultrastable
system and the accumulator a **positive** NP always changes nothing, by design (Ashby has
no analogue of reward); their class attribute ``ignores_positive_nps = True`` says so, and
the loop must not count those NPs as unteachable (nor stop the tutor teaching that unit
there). A negative NP to them changes every element. For TAMER see
:mod:`aara.learners.tamer` (its bias weight is not an element).

``last_step`` is not saved: after :meth:`Learner.load` it reports the loaded ``t`` and
``states`` with nothing acted on.

Files
-----
The baselines save to a NumPy ``.npz`` archive (arrays only, read with
``allow_pickle=False``): a ``header`` array holding UTF-8 JSON (``{"format":
"aara-learner", "version": 1, "kind": ..., "units": ..., "n_abstractions": P, "seed":
..., "t": ..., "params": {...}, ...}``) and the learner's arrays. The header is validated
first, the shape and dtype of every array is checked against it before the array is read,
and any fault raises :class:`LearnerFileError` (a ``ValueError``) naming the field.
"""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from aara.atomic import atomic_write
from aara.model.batch import _check_unit_interval, _validate_units, fresh_seed
from aara.model.report import StepReport

__all__ = [
    "FORMAT",
    "VERSION",
    "BaselineFacts",
    "ContextError",
    "Learner",
    "LearnerFileError",
    "check_step_input",
    "give_context",
]

FORMAT = "aara-learner"
VERSION = 1

# Limits on what a file may ask us to allocate (far above any configuration we run).
MAX_ABSTRACTIONS = 1 << 24
MAX_UNITS = 1000
MAX_REACTIONS = 10_000
MAX_HEADER_BYTES = 1 << 20


@runtime_checkable
class Learner(Protocol):
    """A learner the experiment loop can run (:class:`aara.AARA` is one).

    Attributes
    ----------
    units : dict
        ``{unit name: (reaction-state names, ...)}``.
    n_abstractions : int
        P, the length of the perception vector p.
    t : int
        Logged time-steps done.
    seed : int
        The seed of the learner's randomness (recorded even where it draws nothing).
    states : dict
        ``{unit: current reaction-state name}``.
    last_step : StepReport
        What the last :meth:`step` did: ``acted[unit]`` holds the indices of the
        abstraction elements the unit's NP changed (empty: it changed nothing), and the
        activations before/after where the learner has them (else None).

    Notes
    -----
    A learner that needs the environment label sets ``wants_context = True`` and has
    ``set_context(label)``; see the module docstring and :func:`give_context`.
    """

    units: dict[str, tuple[str, ...]]
    n_abstractions: int
    t: int
    seed: int
    states: dict[str, str]
    last_step: StepReport

    def step(self, p: Any, nps: Mapping[str, float] | None = None) -> dict[str, str]:
        """One logged time-step; bad input raises ValueError and changes nothing."""
        ...

    def save(self, path: str | Path) -> Path:
        """Write the learned state atomically; return the path."""
        ...

    @classmethod
    def load(cls, path: str | Path) -> Learner:
        """Read a learner written by :meth:`save` (bit-exact)."""
        ...

    def copy(self) -> Learner:
        """An independent copy."""
        ...


def give_context(learner: object, label: str) -> bool:
    """Pass the environment label to ``learner`` if, and only if, it wants it.

    Parameters
    ----------
    learner : Learner
    label : str
        The environment's name (e.g. ``"E1"``); a non-empty string.

    Returns
    -------
    bool
        True if the label was given (the learner's class has ``wants_context = True``),
        False if the learner does not take it (it is then not touched).

    Raises
    ------
    ValueError
        ``label`` is not a non-empty string.
    """
    check_label(label)
    if getattr(type(learner), "wants_context", False) is not True:
        return False
    learner.set_context(label)  # type: ignore[attr-defined]
    return True


class BaselineFacts:
    """The read-only facts every baseline of this package keeps alike: its units, P, step
    count, seed and parameters (from ``_units``, ``_P``, ``_t``, ``_seed``, ``_params``),
    and, where it keeps one reaction index per unit in ``_c``, its states."""

    _units: dict[str, tuple[str, ...]]
    _index: dict[str, int]
    _P: int
    _t: int
    _seed: int
    _c: np.ndarray

    @property
    def units(self) -> dict[str, tuple[str, ...]]:
        """``{unit: reaction-state names}``."""
        return dict(self._units)

    @property
    def n_abstractions(self) -> int:
        """P, the length of p."""
        return self._P

    @property
    def t(self) -> int:
        """Logged time-steps done."""
        return self._t

    @property
    def seed(self) -> int:
        """The seed of the learner's draws."""
        return self._seed

    @property
    def params(self) -> Any:
        """The learner's parameters."""
        return self._params  # type: ignore[attr-defined]

    @property
    def states(self) -> dict[str, str]:
        """``{unit: current reaction-state}``."""
        return {u: s[int(c)] for (u, s), c in zip(self._units.items(), self._c, strict=True)}

    def _unit(self, unit: str) -> int:
        """The index of ``unit``; ValueError naming the units if there is none."""
        if not isinstance(unit, str) or unit not in self._index:
            raise ValueError(f"unknown unit {unit!r}; units are {list(self._units)}")
        return self._index[unit]


class ContextError(ValueError):
    """A learner that needs the environment label was used before it was given one."""


class LearnerFileError(ValueError):
    """A file that is not a readable learner (truncated, foreign, inconsistent, too new).

    Attributes
    ----------
    field : str
        The header field or array at fault (``"file"`` when the archive itself is bad).
    """

    def __init__(self, path: Path | str, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{path}: {field}: {message}")


# ---------------------------------------------------------------------- validation
def check_label(label: object) -> str:
    """A valid environment label: a non-empty string (at most 200 characters)."""
    if not isinstance(label, str) or not label or len(label) > 200:
        raise ValueError(
            f"label must be a non-empty string of at most 200 characters, got {label!r}"
        )
    return label


def check_seed(seed: object) -> int:
    """A seed: an int in [0, 2**64), or None for a fresh one (returned, to be recorded)."""
    if seed is None:
        return fresh_seed()
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an int >= 0 or None, got {seed!r}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed!r}")
    return int(seed)


def check_n_abstractions(n: object) -> int:
    """P: an integer >= 1."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n_abstractions must be an integer >= 1, got {n!r}")
    return int(n)


def check_units(units: object) -> dict[str, tuple[str, ...]]:
    """``{unit: (reaction-states, ...)}``, validated as :class:`aara.AARA` does."""
    return _validate_units(units)  # type: ignore[arg-type]


def check_step_input(
    p: Any, nps: Mapping[str, float] | None, n_abstractions: int, units: Mapping[str, Any]
) -> tuple[np.ndarray, list[tuple[str, float]]]:
    """Validate one step's input before anything changes, with AARA's rules and messages.

    Returns
    -------
    p : (P,) float64 array
    todo : list of (unit, n)
        The non-zero NPs, in the mapping's order.

    Raises
    ------
    ValueError
        p of the wrong length, not numbers, NaN, inf or outside [0, 1]; ``nps`` not a
        mapping; a key that is not a unit name (unknown, or not even a string, e.g. an
        unhashable list); an NP that is not a finite number.
    """
    try:
        arr = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("p must be an array of numbers") from None
    if arr.shape != (n_abstractions,):
        raise ValueError(f"p must be a vector of length {n_abstractions}, got shape {arr.shape}")
    _check_unit_interval(arr, "p")
    todo: list[tuple[str, float]] = []
    if nps is None:
        return arr, todo
    if not isinstance(nps, Mapping):
        raise ValueError("nps must be a mapping {unit name: n}")
    for name, value in nps.items():
        if not isinstance(name, str) or name not in units:
            raise ValueError(f"unknown unit {name!r}; units are {list(units)}")
        if isinstance(value, bool):
            raise ValueError(f"NP for unit {name!r} must be a number, got {value!r}")
        try:
            n = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"NP for unit {name!r} must be a number, got {value!r}") from None
        if not math.isfinite(n):
            raise ValueError(f"NP for unit {name!r} is not finite: {value!r}")
        if n != 0.0:
            todo.append((name, n))
    return arr, todo


def check_real(name: str, value: object, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """A finite real number in [lo, hi] (or (lo, hi] with ``lo_open``), as a float."""
    import numbers

    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not ok or not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
        span = f"({lo}, {hi}]" if lo_open else f"[{lo}, {hi}]"
        raise ValueError(f"{name} must be a finite number in {span}, got {value!r}")
    return v


def segments(units: Mapping[str, tuple[str, ...]]) -> list[slice]:
    """Each unit's slice of the concatenated reaction axis R."""
    out, start = [], 0
    for states in units.values():
        out.append(slice(start, start + len(states)))
        start += len(states)
    return out


# ---------------------------------------------------------------------- files
def write_learner_file(
    path: str | Path, kind: str, header: dict[str, Any], arrays: Mapping[str, np.ndarray]
) -> Path:
    """Write ``header`` (plus format, version, kind) and ``arrays`` atomically to ``path``."""
    from aara import __version__

    path = Path(path)
    full = {"format": FORMAT, "version": VERSION, "kind": kind, **header}
    full["aara_version"] = __version__
    data = {"header": np.frombuffer(json.dumps(full).encode("utf-8"), dtype=np.uint8)}
    data.update(arrays)
    with atomic_write(path, "wb") as f:
        np.savez(f, **data)
    return path


Layout = dict[str, tuple[str, tuple[int, ...]]]


def read_learner_file(
    path: str | Path, kind: str | None, layout: Callable[[dict[str, Any]], Layout] | None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read and validate a learner file.

    Parameters
    ----------
    path : path
    kind : str or None
        The learner kind the file must hold (None: any; only the header is then read).
    layout : callable or None
        ``layout(header) -> {array: (dtype, shape)}`` from the validated common header;
        it validates the kind's own header fields (raising :class:`LearnerFileError`).

    Returns
    -------
    header : dict
    arrays : dict
        Exactly the arrays of ``layout``, each of its dtype and shape, C-contiguous.

    Raises
    ------
    FileNotFoundError
    LearnerFileError
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no learner file at {path}")
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise LearnerFileError(path, "file", "is a single array, not a learner archive")
        with z:
            if "header" not in z.files:
                raise LearnerFileError(path, "header", "missing: not a learner file")
            raw = _read_member(z, path, "header", "u1", None)
            try:
                header = json.loads(bytes(raw).decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise LearnerFileError(path, "header", f"is not UTF-8 JSON: {exc}") from None
            _check_common_header(path, header, kind)
            if layout is None:
                return header, {}
            expected = layout(header)
            names = set(z.files) - {"header"}
            missing = [n for n in expected if n not in names]
            if missing:
                raise LearnerFileError(path, missing[0], f"array missing (lacks {missing})")
            extra = sorted(names - set(expected))
            if extra:
                raise LearnerFileError(path, extra[0], f"unexpected array(s) {extra}")
            arrays = {
                name: _read_member(z, path, name, dtype, shape)
                for name, (dtype, shape) in expected.items()
            }
    except LearnerFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise LearnerFileError(
            path, "file", f"cannot be read (truncated or not a learner file): {exc}"
        ) from None
    return header, arrays


def _read_member(
    z: Any, path: Path, name: str, dtype: str, shape: tuple[int, ...] | None
) -> np.ndarray:
    """Read one array after checking its NPY header (dtype, shape, stored size).

    ``shape`` None: any 1-D shape up to :data:`MAX_HEADER_BYTES` elements (the header).
    """
    member = f"{name}.npy"
    info = z.zip.getinfo(member)
    with z.zip.open(member) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            got_shape, _fortran, got_dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            got_shape, _fortran, got_dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise LearnerFileError(path, name, f"unsupported NPY version {version}")
        offset = f.tell()
    want = np.dtype(dtype)
    if got_dtype.kind != want.kind or got_dtype.itemsize != want.itemsize:
        raise LearnerFileError(path, name, f"has dtype {got_dtype}, expected {want}")
    if shape is None:
        if len(got_shape) != 1 or got_shape[0] > MAX_HEADER_BYTES:
            raise LearnerFileError(path, name, f"has shape {got_shape}, expected (n <= 1 MiB,)")
    elif tuple(got_shape) != tuple(shape):
        raise LearnerFileError(path, name, f"has shape {tuple(got_shape)}, expected {shape}")
    nbytes = int(np.prod(got_shape, dtype=np.int64)) * got_dtype.itemsize
    if info.file_size != offset + nbytes:
        raise LearnerFileError(path, name, "stored size does not match its shape (truncated)")
    arr = z[name]
    return np.ascontiguousarray(arr, dtype=want.newbyteorder("="))


def _check_common_header(path: Path, header: object, kind: str | None) -> None:
    def bad(field: str, msg: str) -> LearnerFileError:
        return LearnerFileError(path, field, msg)

    if not isinstance(header, dict):
        raise bad("header", "is not a JSON object")
    if header.get("format") != FORMAT:
        raise bad("format", f"is {header.get('format')!r}, not {FORMAT!r}: not a learner file")
    version = header.get("version")
    if not _is_int(version) or version < 1:
        raise bad("version", f"must be an integer >= 1, got {version!r}")
    if version > VERSION:
        raise bad(
            "version",
            f"is {version}, newer than this aara reads (<= {VERSION}); upgrade aara to read it",
        )
    if kind is not None and header.get("kind") != kind:
        raise bad("kind", f"the file holds a {header.get('kind')!r} learner, not {kind!r}")
    try:
        units = _validate_units(header.get("units"))  # type: ignore[arg-type]
    except ValueError as exc:
        raise bad("units", str(exc)) from None
    if len(units) > MAX_UNITS or any(len(s) > MAX_REACTIONS for s in units.values()):
        raise bad("units", "too many units or reaction-states")
    n = header.get("n_abstractions")
    if not _is_int(n) or not 1 <= n <= MAX_ABSTRACTIONS:
        raise bad("n_abstractions", f"must be an integer in [1, {MAX_ABSTRACTIONS}], got {n!r}")
    seed = header.get("seed")
    if not _is_int(seed) or not 0 <= seed < 2**64:
        raise bad("seed", f"must be an integer in [0, 2**64), got {seed!r}")
    t = header.get("t")
    if not _is_int(t) or t < 0:
        raise bad("t", f"must be an integer >= 0, got {t!r}")
    if not isinstance(header.get("params"), dict):
        raise bad("params", "must be a JSON object")


def words32(x: int, n: int) -> list[int]:
    """x as n little-endian 32-bit words (fixed width, so the learners' random streams,
    keyed by such words, never collide)."""
    return [(x >> (32 * i)) & 0xFFFFFFFF for i in range(n)]


def header_units_params(path: Path, header: Mapping[str, Any], params_cls: Any) -> tuple[Any, Any]:
    """A learner file's ``units`` and ``params`` (``params_cls.from_dict``), each refused
    with a :class:`LearnerFileError` naming it."""
    units = _validate_units(header["units"])
    try:
        params = params_cls.from_dict(header["params"])
    except (TypeError, ValueError) as exc:
        raise LearnerFileError(path, "params", str(exc)) from None
    return units, params


def header_int(path: Path, header: Mapping[str, Any], field: str, lo: int, hi: int) -> int:
    """An integer header field in [lo, hi], else a :class:`LearnerFileError` naming it."""
    v = header.get(field)
    if not _is_int(v) or not lo <= v <= hi:
        raise LearnerFileError(path, field, f"must be an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def check_finite(path: Path, arrays: Mapping[str, np.ndarray], *names: str) -> None:
    """Every element of the named float arrays is finite."""
    for name in names:
        if not np.all(np.isfinite(arrays[name])):
            raise LearnerFileError(path, name, "holds non-finite values")


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)
