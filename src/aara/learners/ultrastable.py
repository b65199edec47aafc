"""Ashby's ultrastable system, one per unit: the baseline that must re-adapt every time.

Source: W. R. Ashby, *Design for a Brain*, 2nd ed., Chapman & Hall, 1960, ch. 7 ("The
ultrastable system", Fig. 7/5/1) and ch. 8 (the homeostat, whose uniselectors are the
step-functions). The paper (Larcombe, Morse & Cangelosi 2011, §I-B and Fig. 1 left) sets
AARA against it: the behaviour R is a fixed function of the environment parameterised by a
step-function S; S changes, at random, if and only if an essential variable goes beyond
its limits; so the system "would have to re-adapt to every change" of environment.

Our reading, one ultrastable system per unit:

* **Behaviour R.** Unit i's reaction is ``argmax_j (b_j + Σ_k p_k S_kj)`` over its
  reaction-states j (ties: the lowest index), with S a (P × |r_i|) matrix and b a
  per-reaction offset. The offset is there so that p = 0 (nothing seen) still gives a
  defined, random reaction rather than a tie that always picks the first state; it is part
  of the step-function's value and jumps with S.
* **Step-function values.** S and b are drawn from U(−h, h) with h = 0.5, the distribution
  of AARA's offsets (docs/design.md §1), so that neither system starts with an advantage.
* **Essential variable.** A negative NP is the essential variable out of bounds (the
  paper's footnote 4): it makes that unit's S (with b) jump at random to a new value, a
  fresh draw. A positive NP does nothing: Ashby has no analogue of "appropriateness over
  neutrality" (footnote 4). A zero NP does nothing.
* **No memory.** The new value does not depend on the old one or on anything seen: the
  k-th jump of unit i is drawn from ``numpy.random.SeedSequence`` of (a tag, the seed,
  i, k), so a run is repeatable and the draw sequence is independent of p.

:attr:`last_step` ``.acted[unit]``: for a negative NP, every abstraction element
(``arange(P)``: S changed entirely); for a positive NP, none (empty: it changed nothing).
Activations (b + pS) before and after are given.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from aara.learners.base import (
    BaselineFacts,
    LearnerFileError,
    check_finite,
    check_n_abstractions,
    check_real,
    check_seed,
    check_step_input,
    check_units,
    header_units_params,
    read_learner_file,
    segments,
    words32,
    write_learner_file,
)
from aara.model.report import StepReport

__all__ = ["UltrastableLearner", "UltrastableParams"]

KIND = "ultrastable"
_TAG = 0x756C7472  # "ultr": the draw streams of a plain ultrastable learner


@dataclass(frozen=True)
class UltrastableParams:
    """Parameters of the ultrastable system.

    Parameters
    ----------
    half_width : float
        h: S and the offsets b are drawn from U(−h, h). Default 0.5, the distribution of
        AARA's offsets (the paper's "random values between −0.5 and 0.5"). Finite, > 0.

    Examples
    --------
    >>> UltrastableParams()
    UltrastableParams(half_width=0.5)
    >>> UltrastableParams(half_width=0)
    Traceback (most recent call last):
    ...
    ValueError: half_width must be a finite number in (0.0, inf], got 0
    """

    half_width: float = 0.5

    def __post_init__(self) -> None:
        v = check_real("half_width", self.half_width, 0.0, math.inf, lo_open=True)
        object.__setattr__(self, "half_width", v)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (for JSON)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> UltrastableParams:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        unknown = set(d) - {"half_width"}
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}")
        return cls(**d)


class UltrastableLearner(BaselineFacts):
    """Ashby's ultrastable system, one step-function per unit (see the module docstring).

    Parameters
    ----------
    n_abstractions : int
        P.
    units : mapping
        ``{unit: [reaction-state names]}``.
    params : UltrastableParams, optional
    seed : int, optional
        Seed of every draw of S; None draws a fresh one (recorded in :attr:`seed`).

    Examples
    --------
    >>> import numpy as np
    >>> u = UltrastableLearner(390, {"arm": ["POS1", "POS2", "POS5", "POS6"]}, seed=0)
    >>> before = u.weights("arm").copy()
    >>> _ = u.step(np.zeros(390), {"arm": 0.5})    # a reward: nothing happens
    >>> bool((u.weights("arm") == before).all())
    True
    >>> _ = u.step(np.zeros(390), {"arm": -0.5})   # a punishment: S jumps
    >>> bool((u.weights("arm") == before).any())
    False
    """

    wants_context: ClassVar[bool] = False
    ignores_positive_nps: ClassVar[bool] = True  # a reward changes nothing (footnote 4)
    kind: ClassVar[str] = KIND

    def __init__(
        self,
        n_abstractions: int,
        units: Mapping[str, Any],
        params: UltrastableParams | None = None,
        seed: int | None = None,
        *,
        _stream: tuple[int, ...] | None = None,
    ) -> None:
        if params is None:
            params = UltrastableParams()
        elif not isinstance(params, UltrastableParams):
            raise ValueError(f"params must be an UltrastableParams, got {params!r}")
        seed = check_seed(seed)
        stream = (_TAG, *words32(seed, 2)) if _stream is None else tuple(_stream)
        self._setup(check_n_abstractions(n_abstractions), check_units(units), params, seed, stream)
        for i in range(len(self._units)):
            self._draw(i)
        self._a = self._b.copy()  # p = 0 before the first step
        self._c = np.array([int(np.argmax(self._b[s])) for s in self._seg], dtype=np.int64)
        self.last_step = StepReport(t=0, states=self.states)

    def _setup(
        self,
        P: int,
        units: dict[str, tuple[str, ...]],
        params: UltrastableParams,
        seed: int,
        stream: tuple[int, ...],
    ) -> None:
        self._P = P
        self._units = units
        self._params = params
        self._seed = seed
        self._stream = stream
        self._seg = segments(units)
        self._index = {u: i for i, u in enumerate(units)}
        R, N = self._seg[-1].stop, len(units)
        self._W = np.zeros((R, P))  # S of every unit, reaction-major (S_u = W[seg].T)
        self._b = np.zeros(R)
        self._a = np.zeros(R)
        self._c = np.zeros(N, dtype=np.int64)
        self._jumps = np.zeros(N, dtype=np.int64)
        self._t = 0

    def _draw(self, i: int) -> None:
        """Unit i's step-function value number ``jumps[i]``: b then S from U(−h, h)."""
        seg = self._seg[i]
        k = int(self._jumps[i])
        rng = np.random.default_rng(np.random.SeedSequence([*self._stream, i, *words32(k, 2)]))
        h = self._params.half_width
        n = seg.stop - seg.start
        self._b[seg] = rng.uniform(-h, h, size=n)
        self._W[seg, :] = rng.uniform(-h, h, size=(n, self._P))

    # ------------------------------------------------------------------ info

    @property
    def jumps(self) -> dict[str, int]:
        """``{unit: how many times its S has jumped}``."""
        return {u: int(k) for u, k in zip(self._units, self._jumps, strict=True)}

    def weights(self, unit: str) -> np.ndarray:
        """S of one unit, (P, |r|), read-only."""
        v = self._W[self._seg[self._unit(unit)]].T
        v.flags.writeable = False
        return v

    def offsets(self, unit: str) -> np.ndarray:
        """b of one unit, (|r|,), read-only."""
        v = self._b[self._seg[self._unit(unit)]].view()
        v.flags.writeable = False
        return v

    def activations(self, unit: str) -> np.ndarray:
        """b + pS of one unit at the last step's p, read-only."""
        v = self._a[self._seg[self._unit(unit)]].view()
        v.flags.writeable = False
        return v

    # ------------------------------------------------------------------ stepping
    def step(self, p: Any, nps: Mapping[str, float] | None = None) -> dict[str, str]:
        """One logged time-step.

        Parameters
        ----------
        p : (P,) array_like
            The abstractions, values in [0, 1].
        nps : mapping, optional
            ``{unit: n}``; n < 0 makes that unit's S jump before the reaction is chosen,
            n >= 0 changes nothing.

        Returns
        -------
        dict
            ``{unit: reaction-state}`` after the step.

        Raises
        ------
        ValueError
            Bad p or NPs (see :func:`aara.learners.base.check_step_input`); the learner
            is then left exactly as it was.
        """
        arr, todo = check_step_input(p, nps, self._P, self._units)
        acted: dict[str, np.ndarray] = {}
        before = a = self._b + self._W @ arr
        a.flags.writeable = False  # handed out in last_step as views
        jumped = False
        for name, n in todo:
            i = self._index[name]
            if n < 0:
                self._jumps[i] += 1
                self._draw(i)
                acted[name] = np.arange(self._P)
                jumped = True
            else:
                acted[name] = np.empty(0, dtype=np.int64)
        if jumped:
            a = self._b + self._W @ arr
            a.flags.writeable = False
        self._a = a
        out = {}
        al = a.tolist()
        for i, (name, seg) in enumerate(zip(self._units, self._seg, strict=True)):
            vals = al[seg]
            c = vals.index(max(vals))  # argmax, ties to the lowest index
            self._c[i] = c
            out[name] = self._units[name][c]
        self._t += 1
        self.last_step = StepReport(
            t=self._t,
            states=dict(out),
            acted=acted,
            activations_before=self._per_unit(before) if todo else None,
            activations_after=self._per_unit(a),
        )
        return out

    def _per_unit(self, a: np.ndarray) -> dict[str, np.ndarray]:
        """Read-only views of a (never written to again) per unit."""
        return {u: a[s] for u, s in zip(self._units, self._seg, strict=True)}

    # ------------------------------------------------------------------ persistence
    def _arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return {
            f"{prefix}weights": self._W,
            f"{prefix}offsets": self._b,
            f"{prefix}activations": self._a,
            f"{prefix}state": self._c,
            f"{prefix}jumps": self._jumps,
        }

    @staticmethod
    def _layout(
        P: int, units: dict[str, tuple[str, ...]], prefix: str = ""
    ) -> dict[str, tuple[str, tuple[int, ...]]]:
        R, N = sum(len(s) for s in units.values()), len(units)
        return {
            f"{prefix}weights": ("f8", (R, P)),
            f"{prefix}offsets": ("f8", (R,)),
            f"{prefix}activations": ("f8", (R,)),
            f"{prefix}state": ("i8", (N,)),
            f"{prefix}jumps": ("i8", (N,)),
        }

    def _restore(self, path: Path, arrays: Mapping[str, np.ndarray], prefix: str = "") -> None:
        """Set the arrays (validated) from a file's ``arrays``."""
        check_finite(path, arrays, f"{prefix}weights", f"{prefix}offsets", f"{prefix}activations")
        c, k = arrays[f"{prefix}state"], arrays[f"{prefix}jumps"]
        sizes = np.array([s.stop - s.start for s in self._seg])
        if np.any(c < 0) or np.any(c >= sizes):
            raise LearnerFileError(path, f"{prefix}state", "a reaction-state index is out of range")
        if np.any(k < 0):
            raise LearnerFileError(path, f"{prefix}jumps", "negative jump count")
        self._W = arrays[f"{prefix}weights"].copy()
        self._b = arrays[f"{prefix}offsets"].copy()
        self._a = arrays[f"{prefix}activations"].copy()
        self._c = c.astype(np.int64, copy=True)
        self._jumps = k.astype(np.int64, copy=True)

    def save(self, path: str | Path) -> Path:
        """Write the learned state to ``path`` atomically (see :mod:`aara.learners.base`)."""
        header = {
            "units": {u: list(s) for u, s in self._units.items()},
            "n_abstractions": self._P,
            "seed": self._seed,
            "t": self._t,
            "params": self._params.to_dict(),
        }
        return write_learner_file(path, KIND, header, self._arrays())

    @classmethod
    def load(cls, path: str | Path) -> UltrastableLearner:
        """Read a learner written by :meth:`save`; bit-exact.

        Raises
        ------
        FileNotFoundError
        LearnerFileError
            (a ValueError) naming the faulty field.
        """
        path = Path(path)
        found: dict[str, Any] = {}

        def layout(header: dict[str, Any]) -> dict[str, tuple[str, tuple[int, ...]]]:
            found["units"], found["params"] = header_units_params(path, header, UltrastableParams)
            return cls._layout(header["n_abstractions"], found["units"])

        header, arrays = read_learner_file(path, KIND, layout)
        self = object.__new__(cls)
        seed = int(header["seed"])
        self._setup(
            header["n_abstractions"],
            found["units"],
            found["params"],
            seed,
            (_TAG, *words32(seed, 2)),
        )
        self._restore(path, arrays)
        self._t = int(header["t"])
        self.last_step = StepReport(t=self._t, states=self.states)
        return self

    def copy(self) -> UltrastableLearner:
        """An independent copy."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        for name in ("_W", "_b", "_a", "_c", "_jumps"):
            setattr(new, name, getattr(self, name).copy())
        new._units = dict(self._units)
        new._index = dict(self._index)
        return new

    def __repr__(self) -> str:
        states = ", ".join(f"{u}={s}" for u, s in self.states.items())
        return f"UltrastableLearner(P={self._P}, t={self._t}, {states}, jumps={self.jumps})"
