"""Ashby's accumulator of adaptations: one ultrastable step-mechanism per environment.

Source: W. R. Ashby, *Design for a Brain*, 2nd ed., 1960, S. 10/9 and Fig. 10/9/1 ("the
recurrent situation"), the figure the paper reproduces as Fig. 1 (right): an organism
that has adapted to P1 and then to P2 is adapted at once when P1 returns only if its
step-mechanisms are divided into non-overlapping sets, one per value of the environment's
parameter P, with a gating mechanism Γ, controlled by P, that decides which set is on the
feedback circuit while "the remainder [are] left in functional isolation". The paper
(§I-B) presents it as the system that retains adaptations where the ultrastable system
"would have to re-adapt to every change".

Our reading:

* **Step-mechanisms.** One :class:`~aara.learners.ultrastable.UltrastableLearner` per
  environment label (with all the units), exactly as the plain ultrastable baseline. A new
  label gets a fresh mechanism whose draws are seeded from the learner's seed and the
  label (SHA-256 of its UTF-8 text), so the mechanism of "E2" is the same whatever labels
  came before it.
* **The gate Γ.** Ashby's Γ is controlled by P itself; here P's value is the environment
  label, privileged information AARA never gets. It is given through the one channel of
  :mod:`aara.learners.base` (``wants_context = True``, :meth:`set_context`); only the
  mechanism of the current label steps, the others are untouched (bit for bit).
* Stepping, or reading :attr:`states`, before any label was set is a :class:`ContextError`
  (a ValueError): the gate is on no mechanism yet. (On Python 3.11 even
  ``isinstance(acc, Learner)``, which reads every member, raises it then.)

:attr:`last_step` is the active mechanism's: ``acted[unit]`` is every element for a
negative NP (that mechanism's S jumped) and none for a positive one.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from aara.learners.base import (
    BaselineFacts,
    ContextError,
    LearnerFileError,
    check_label,
    check_n_abstractions,
    check_seed,
    check_units,
    header_units_params,
    read_learner_file,
    words32,
    write_learner_file,
)
from aara.learners.ultrastable import UltrastableLearner, UltrastableParams
from aara.model.report import StepReport

__all__ = ["AccumulatorLearner"]

KIND = "accumulator"
_TAG = 0x61636375  # "accu": the draw streams of an accumulator's mechanisms
MAX_LABELS = 10_000


def _label_words(label: str) -> list[int]:
    digest = hashlib.sha256(label.encode("utf-8")).digest()[:16]
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]


class AccumulatorLearner(BaselineFacts):
    """Ashby's accumulator of adaptations (see the module docstring).

    Parameters
    ----------
    n_abstractions : int
        P.
    units : mapping
        ``{unit: [reaction-state names]}``.
    params : UltrastableParams, optional
        The parameters of every step-mechanism.
    seed : int, optional
        Seed of every mechanism's draws (with its label); None draws a fresh one.

    Examples
    --------
    >>> import numpy as np
    >>> acc = AccumulatorLearner(390, {"arm": ["POS1", "POS2", "POS5", "POS6"]}, seed=0)
    >>> acc.set_context("E1")
    >>> _ = acc.step(np.zeros(390), {"arm": -0.5})
    >>> acc.set_context("E2")                       # E1's mechanism is kept as it is
    >>> sorted(acc.labels)
    ['E1', 'E2']
    """

    wants_context: ClassVar[bool] = True
    ignores_positive_nps: ClassVar[bool] = True  # a reward changes nothing (footnote 4)
    kind: ClassVar[str] = KIND

    def __init__(
        self,
        n_abstractions: int,
        units: Mapping[str, Any],
        params: UltrastableParams | None = None,
        seed: int | None = None,
    ) -> None:
        if params is None:
            params = UltrastableParams()
        elif not isinstance(params, UltrastableParams):
            raise ValueError(f"params must be an UltrastableParams, got {params!r}")
        self._P = check_n_abstractions(n_abstractions)
        self._units = check_units(units)
        self._params = params
        self._seed = check_seed(seed)
        self._mechanisms: dict[str, UltrastableLearner] = {}
        self._label: str | None = None
        self._t = 0
        self.last_step = StepReport(t=0, states={})

    # ------------------------------------------------------------------ the gate
    def set_context(self, label: str) -> None:
        """Set the gate Γ to the mechanism of environment ``label`` (new label: new one).

        Changes nothing else: no step is taken and no mechanism is altered.

        Raises
        ------
        ValueError
            ``label`` is not a non-empty string (at most 200 characters).
        """
        check_label(label)
        if label not in self._mechanisms:
            if len(self._mechanisms) >= MAX_LABELS:
                raise ValueError(f"at most {MAX_LABELS} environment labels")
            self._mechanisms[label] = self._new_mechanism(label)
        self._label = label

    def _new_mechanism(self, label: str) -> UltrastableLearner:
        stream = (_TAG, *words32(self._seed, 2), *_label_words(label))
        return UltrastableLearner(self._P, self._units, self._params, self._seed, _stream=stream)

    @property
    def context(self) -> str | None:
        """The label the gate is on (None before :meth:`set_context`)."""
        return self._label

    @property
    def labels(self) -> tuple[str, ...]:
        """The labels seen so far, in the order first seen."""
        return tuple(self._mechanisms)

    def mechanism(self, label: str) -> UltrastableLearner:
        """The step-mechanism of ``label`` (live; for inspection, do not step it)."""
        try:
            return self._mechanisms[label]
        except (KeyError, TypeError):
            raise ValueError(
                f"no mechanism for label {label!r}; labels are {self.labels}"
            ) from None

    def _active(self) -> UltrastableLearner:
        if self._label is None:
            raise ContextError(
                "the accumulator has no environment label: call set_context(label) "
                "(or aara.learners.give_context) before stepping it or reading its states"
            )
        return self._mechanisms[self._label]

    # ------------------------------------------------------------------ info

    @property
    def states(self) -> dict[str, str]:
        """The active mechanism's reaction-states (ContextError before a label is set)."""
        return self._active().states

    # ------------------------------------------------------------------ stepping
    def step(self, p: Any, nps: Mapping[str, float] | None = None) -> dict[str, str]:
        """One logged time-step of the mechanism the gate is on.

        Raises
        ------
        ContextError
            (a ValueError) No label was set.
        ValueError
            Bad p or NPs; the learner is then left exactly as it was.
        """
        mech = self._active()
        out = mech.step(p, nps)
        self._t += 1
        r = mech.last_step
        self.last_step = StepReport(
            t=self._t,
            states=dict(out),
            acted=r.acted,
            activations_before=r.activations_before,
            activations_after=r.activations_after,
        )
        return out

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write every mechanism and the gate's position to ``path`` atomically."""
        labels = list(self._mechanisms)
        header = {
            "units": {u: list(s) for u, s in self._units.items()},
            "n_abstractions": self._P,
            "seed": self._seed,
            "t": self._t,
            "params": self._params.to_dict(),
            "labels": labels,
            "context": self._label,
            "mechanism_steps": [m.t for m in self._mechanisms.values()],
        }
        arrays: dict[str, np.ndarray] = {}
        for i, m in enumerate(self._mechanisms.values()):
            arrays.update(m._arrays(prefix=f"m{i}_"))
        return write_learner_file(path, KIND, header, arrays)

    @classmethod
    def load(cls, path: str | Path) -> AccumulatorLearner:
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
            units, found["params"] = header_units_params(path, header, UltrastableParams)
            found["units"] = units
            labels = header.get("labels")
            if (
                not isinstance(labels, list)
                or len(labels) > MAX_LABELS
                or len(set(labels)) != len(labels)
            ):
                raise LearnerFileError(path, "labels", "must be a list of distinct labels")
            for lab in labels:
                try:
                    check_label(lab)
                except ValueError as exc:
                    raise LearnerFileError(path, "labels", str(exc)) from None
            context = header.get("context")
            if context is not None and context not in labels:
                raise LearnerFileError(path, "context", f"{context!r} is not one of the labels")
            steps = header.get("mechanism_steps")
            if (
                not isinstance(steps, list)
                or len(steps) != len(labels)
                or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in steps)
                or sum(steps) > header["t"]
            ):
                raise LearnerFileError(
                    path, "mechanism_steps", "must be one step count >= 0 per label, summing <= t"
                )
            found.update(labels=labels, context=context, steps=steps)
            out: dict[str, tuple[str, tuple[int, ...]]] = {}
            for i in range(len(labels)):
                out.update(UltrastableLearner._layout(header["n_abstractions"], units, f"m{i}_"))
            return out

        header, arrays = read_learner_file(path, KIND, layout)
        self = cls(header["n_abstractions"], found["units"], found["params"], int(header["seed"]))
        for i, (label, steps) in enumerate(zip(found["labels"], found["steps"], strict=True)):
            m = self._new_mechanism(label)
            m._restore(path, arrays, prefix=f"m{i}_")
            m._t = steps
            m.last_step = StepReport(t=steps, states=m.states)
            self._mechanisms[label] = m
        self._label = found["context"]
        self._t = int(header["t"])
        states = {} if self._label is None else self.states
        self.last_step = StepReport(t=self._t, states=states)
        return self

    def copy(self) -> AccumulatorLearner:
        """An independent copy (every mechanism copied)."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._units = dict(self._units)
        new._mechanisms = {k: m.copy() for k, m in self._mechanisms.items()}
        return new

    def __repr__(self) -> str:
        return (
            f"AccumulatorLearner(P={self._P}, t={self._t}, context={self._label!r}, "
            f"labels={list(self._mechanisms)})"
        )
