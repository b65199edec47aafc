"""TAMER: learning a model of the tutor's reinforcement and acting greedily on it.

Source: W. B. Knox and P. Stone, "Interactively shaping agents via human reinforcement:
the TAMER framework", K-CAP 2009. TAMER learns Ĥ(s, a), a regression model of the human's
reinforcement, credits each (delayed) reinforcement to the recent time-steps with a
probability density over the human's delay, and acts greedily on Ĥ (a discount of 0).
It is the standard learner from a tutor's good/bad signals, and has no mechanism to keep
one task's adaptation apart from another's: its Ĥ is shared by all situations.

Our reading, one Ĥ per unit (a unit's NP is that unit's reinforcement):

* **Model.** ``Ĥ_i(p, a) = w_{i,a} · x`` with ``x = (p_1, ..., p_P, 1)``: the features are
  the abstractions plus a bias feature, a constant 1 as the last element (so that Ĥ can
  hold a reaction good or bad whatever is seen, like AARA's offset b; without it a unit
  seeing nothing could never be taught). w starts at 0.
* **Acting.** Every time-step, each unit takes ``argmax_a Ĥ_i(p, a)``. Ties (values
  within 1e-9 of the best, the rounding of the steps) are broken uniformly at random,
  drawn afresh each time-step from (seed, unit, t): the usual convention for greedy
  action selection (Sutton & Barto, *Reinforcement Learning*, §2.2), so that no reaction
  is preferred for its place in the list. The paper does not say how it breaks ties.
* **Credit assignment.** A reinforcement h arriving at time T credits the step whose
  reaction was on show from T − d·Δt to T − (d − 1)·Δt with
  ``c_d = ∫_{(d−1)Δt}^{dΔt} f(x) dx``, f the density of the human's delay and Δt = 0.1 s
  (one world time-step, ``aara.world.base.DT``). Default f: uniform on [0.2, 0.6] s,
  which we read as the density of the paper's Mountain Car experiments, whose time-steps
  (about 0.15 s) are closest to ours; the paper's Gamma(2.0, 0.28) density is available
  (``delay="gamma"``, truncated at ``gamma_cutoff`` = 2 s, the credit beyond it dropped,
  not renormalised). The later Deep TAMER (Warnell, Waytowich, Lawhern & Stone, AAAI
  2018) used a uniform [0.2, 4] s density for a slower game; we do not take it.
* **Learning.** The paper fits Ĥ by incremental gradient descent on the squared error; its
  step sizes belong to its own features and do not carry over to our 391 features in
  [0, 1]. We take, once, the normalised gradient step (normalised LMS) for each credited
  step d, all errors taken with the weights before the NP::

      w_{i,a_d} += η c_d (h − Ĥ_i(x_d, a_d)) x_d / (x_d · x_d),    η = 1,

  stable for 0 < η < 2; with η = 1 a reinforcement credited in full to one feature vector
  makes Ĥ there equal to h (the largest step that does not overshoot).

Timing in the loop: the NPs passed to step k were given at the start of step k, so
d = 1 is step k − 1 (the reaction the tutor judged, chosen from p(k − 1)), d = 2 is step
k − 2, and so on; step k's own p is not credited (its reaction is chosen after the NP),
and no step before the first one exists to be credited. **A tutor that judges at once**
(the scripted tutor) gives its NP one step after the reaction it judges; with the human
delay density d = 1 gets no credit and the NP is credited to the reactions of 0.2-0.6 s
before. ``delay_min=0, delay_max=DT`` credits exactly the step judged, and is what
``aara demo``, ``run`` and ``compare`` give TAMER under the scripted tutor: the density
models the tutor's delay, and this tutor's is known (docs/design.md §6). The defaults
below are Knox & Stone's human density, for a person teaching (``aara teach``).

:attr:`last_step` ``.acted[unit]``: the abstraction elements whose Ĥ weights the NP
changed (any of the unit's reactions). The bias weight is not an element: an NP credited
only to steps with p = 0 moves only the bias, and ``acted`` is then empty although Ĥ
moved. ``acted`` is empty, and nothing changed, when no step in the credit window has
credit (too early in a run, or all credited steps already predicted h). Activations are
Ĥ_i(p, ·) before and after the NP.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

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
    header_int,
    header_units_params,
    read_learner_file,
    segments,
    words32,
    write_learner_file,
)
from aara.model.report import StepReport

__all__ = ["DT", "TamerLearner", "TamerParams"]

KIND = "tamer"
DT = 0.1  # one world time-step, s (aara.world.base.DT; a learner imports no world)
DELAYS: tuple[str, ...] = ("uniform", "gamma")
MAX_WINDOW = 10_000
TIE = 1e-9  # Ĥ values this close to the best count as tied (rounding of the steps)
_TAG = 0x54414D45  # "TAME": this learner's random stream, apart from any other's


MAX_SECONDS = 3600.0


@dataclass(frozen=True)
class TamerParams:
    """Parameters of TAMER (see the module docstring for their sources).

    Parameters
    ----------
    learning_rate : float
        η of the normalised gradient step, in (0, 2). Default 1 (our choice, see above).
    delay : {"uniform", "gamma"}
        The density f of the tutor's delay.
    delay_min, delay_max : float
        The uniform density's support, s (default [0.2, 0.6], Knox & Stone 2009);
        0 <= delay_min < delay_max.
    gamma_shape : int
        k of the Gamma(k, θ) density (default 2, Knox & Stone 2009); an integer in [1, 50].
    gamma_scale : float
        θ, s (default 0.28, Knox & Stone 2009); > 0.
    gamma_cutoff : float
        The longest delay credited under the gamma density, s (default 2); > 0.
    dt : float
        One time-step, s (default 0.1 = ``aara.world.base.DT``); > 0.

    Examples
    --------
    >>> TamerParams().credits().round(3).tolist()
    [0.0, 0.0, 0.25, 0.25, 0.25, 0.25]
    >>> TamerParams(delay_min=0.6)
    Traceback (most recent call last):
    ...
    ValueError: delay_max must be > delay_min, got delay_min=0.6, delay_max=0.6
    """

    learning_rate: float = 1.0
    delay: Literal["uniform", "gamma"] = "uniform"
    delay_min: float = 0.2
    delay_max: float = 0.6
    gamma_shape: int = 2
    gamma_scale: float = 0.28
    gamma_cutoff: float = 2.0
    dt: float = DT

    def __post_init__(self) -> None:
        s = object.__setattr__
        lr = check_real("learning_rate", self.learning_rate, 0.0, 2.0, lo_open=True)
        if lr >= 2.0:
            raise ValueError(f"learning_rate must be a finite number in (0, 2), got {lr!r}")
        s(self, "learning_rate", lr)
        if self.delay not in DELAYS:
            raise ValueError(f"delay must be one of {DELAYS}, got {self.delay!r}")
        s(self, "delay_min", check_real("delay_min", self.delay_min, 0.0, MAX_SECONDS))
        s(self, "delay_max", check_real("delay_max", self.delay_max, 0.0, MAX_SECONDS))
        if not self.delay_max > self.delay_min:
            raise ValueError(
                f"delay_max must be > delay_min, got delay_min={self.delay_min!r}, "
                f"delay_max={self.delay_max!r}"
            )
        k = self.gamma_shape
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= 50:
            raise ValueError(f"gamma_shape must be an integer in [1, 50], got {k!r}")
        s(self, "gamma_shape", int(k))
        s(
            self,
            "gamma_scale",
            check_real("gamma_scale", self.gamma_scale, 0.0, MAX_SECONDS, lo_open=True),
        )
        s(
            self,
            "gamma_cutoff",
            check_real("gamma_cutoff", self.gamma_cutoff, 0.0, MAX_SECONDS, lo_open=True),
        )
        s(self, "dt", check_real("dt", self.dt, 0.0, MAX_SECONDS, lo_open=True))
        if self.window > MAX_WINDOW:
            raise ValueError(
                f"the credit window is {self.window} time-steps (longest delay / dt); "
                f"at most {MAX_WINDOW}"
            )

    @property
    def max_delay(self) -> float:
        """The longest delay credited, s."""
        return self.delay_max if self.delay == "uniform" else self.gamma_cutoff

    @property
    def window(self) -> int:
        """The number of past time-steps that can get credit."""
        return max(1, math.ceil(self.max_delay / self.dt - 1e-9))

    def cdf(self, x: float) -> float:
        """F(x), the delay density's cumulative distribution (truncated for the gamma)."""
        if self.delay == "uniform":
            lo, hi = self.delay_min, self.delay_max
            return min(1.0, max(0.0, (x - lo) / (hi - lo)))
        x = min(x, self.gamma_cutoff)
        if x <= 0.0:
            return 0.0
        y = x / self.gamma_scale
        term, total = 1.0, 1.0
        for i in range(1, self.gamma_shape):  # F = 1 − e^{−y} Σ_{i<k} y^i / i!
            term *= y / i
            total += term
        return 1.0 - math.exp(-y) * total

    def credits(self) -> np.ndarray:
        """``c[d − 1]``: the credit of the step d time-steps back, d = 1 .. window."""
        F = [self.cdf(d * self.dt) for d in range(self.window + 1)]
        return np.array([F[d] - F[d - 1] for d in range(1, self.window + 1)])

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (for JSON)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TamerParams:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}")
        return cls(**d)


class TamerLearner(BaselineFacts):
    """TAMER with one linear Ĥ per unit (see the module docstring).

    Parameters
    ----------
    n_abstractions : int
        P.
    units : mapping
        ``{unit: [reaction-state names]}``.
    params : TamerParams, optional
    seed : int, optional
        The seed of the tie-breaking draws; None draws a fresh one.

    Examples
    --------
    >>> import numpy as np
    >>> tm = TamerLearner(3, {"hand": ["open", "closed"]}, seed=0)
    >>> p = np.array([1.0, 0.0, 0.0])
    >>> [tm.step(p)["hand"] for _ in range(6)][-1]
    'open'
    >>> tm.step(p, {"hand": -0.5})["hand"]     # steps 3..6 back get credit 0.25 each
    'closed'
    """

    wants_context: ClassVar[bool] = False
    kind: ClassVar[str] = KIND

    def __init__(
        self,
        n_abstractions: int,
        units: Mapping[str, Any],
        params: TamerParams | None = None,
        seed: int | None = None,
    ) -> None:
        if params is None:
            params = TamerParams()
        elif not isinstance(params, TamerParams):
            raise ValueError(f"params must be a TamerParams, got {params!r}")
        self._setup(
            check_n_abstractions(n_abstractions), check_units(units), params, check_seed(seed)
        )
        self.last_step = StepReport(t=0, states=self.states)

    def _setup(
        self, P: int, units: dict[str, tuple[str, ...]], params: TamerParams, seed: int
    ) -> None:
        self._P = P
        self._units = units
        self._params = params
        self._seed = seed
        self._seg = segments(units)
        self._index = {u: i for i, u in enumerate(units)}
        R, N, W = self._seg[-1].stop, len(units), params.window
        self._Hw = np.zeros((R, P))  # Ĥ's weights on p, reaction-major
        self._Hb = np.zeros(R)  # and on the bias feature
        self._a = np.zeros(R)  # Ĥ(x, ·) at the last step
        self._c = np.zeros(N, dtype=np.int64)
        self._hist_p = np.zeros((W, P))  # p of the last W steps (a ring)
        self._hist_a = np.zeros((W, N), dtype=np.int64)  # the reactions chosen there
        self._hist_len = 0
        self._hist_pos = 0  # where the next step goes
        self._credit = params.credits()
        self._t = 0

    # ------------------------------------------------------------------ info

    def weights(self, unit: str) -> np.ndarray:
        """Ĥ's weights of one unit, a (|r|, P + 1) copy (last column: the bias's)."""
        seg = self._seg[self._unit(unit)]
        return np.hstack([self._Hw[seg], self._Hb[seg, None]])

    def predict(self, p: Any) -> dict[str, np.ndarray]:
        """``{unit: Ĥ(p, a) for each reaction a}`` (p validated; nothing changes)."""
        arr, _ = check_step_input(p, None, self._P, self._units)
        return self._per_unit(self._predict(arr))

    def _predict(self, arr: np.ndarray) -> np.ndarray:
        a = self._Hb + self._Hw @ arr
        a.flags.writeable = False  # handed out in last_step as views
        return a

    def _per_unit(self, a: np.ndarray) -> dict[str, np.ndarray]:
        """Read-only views of a (never written to again) per unit."""
        return {u: a[s] for u, s in zip(self._units, self._seg, strict=True)}

    # ------------------------------------------------------------------ stepping
    def step(self, p: Any, nps: Mapping[str, float] | None = None) -> dict[str, str]:
        """One logged time-step: credit the NPs to the past steps, then act greedily.

        Parameters
        ----------
        p : (P,) array_like
            The abstractions, values in [0, 1].
        nps : mapping, optional
            ``{unit: h}``, the tutor's reinforcement of each unit, credited to that unit's
            past steps.

        Returns
        -------
        dict
            ``{unit: reaction-state}`` after the step.

        Raises
        ------
        ValueError
            Bad p or NPs; the learner is then left exactly as it was.
        """
        arr, todo = check_step_input(p, nps, self._P, self._units)
        acted: dict[str, np.ndarray] = {}
        before = a = self._predict(arr)
        if todo:
            for name, h in todo:
                acted[name] = self._reinforce(self._index[name], h)
            a = self._predict(arr)
        self._a = a
        out = {}
        al = a.tolist()
        for i, (name, seg) in enumerate(zip(self._units, self._seg, strict=True)):
            vals = al[seg]
            top = max(vals)
            best = [k for k, v in enumerate(vals) if v >= top - TIE]
            c = best[0] if len(best) == 1 else best[self._tie_break(i, len(best))]
            self._c[i] = c
            out[name] = self._units[name][c]
        W = len(self._credit)
        self._hist_p[self._hist_pos] = arr
        self._hist_a[self._hist_pos] = self._c
        self._hist_pos = (self._hist_pos + 1) % W
        self._hist_len = min(self._hist_len + 1, W)
        self._t += 1
        self.last_step = StepReport(
            t=self._t,
            states=dict(out),
            acted=acted,
            activations_before=self._per_unit(before) if todo else None,
            activations_after=self._per_unit(a),
        )
        return out

    def _tie_break(self, i: int, n: int) -> int:
        """Which of n tied reactions unit i takes at this step: uniform, drawn from
        (seed, unit, t) alone, so that a saved and loaded learner draws the same."""
        words = [_TAG, *words32(self._seed, 2), i, *words32(self._t, 2)]
        return int(np.random.default_rng(np.random.SeedSequence(words)).integers(n))

    def _reinforce(self, i: int, h: float) -> np.ndarray:
        """Credit h to unit i's past steps; return the elements whose weights changed."""
        W = len(self._credit)
        seg = self._seg[i]
        rows, bias = self._Hw[seg], self._Hb[seg]  # views: updated in place
        old, old_bias = rows.copy(), bias.copy()
        eta = self._params.learning_rate
        updates = []
        for d in range(1, self._hist_len + 1):
            c = float(self._credit[d - 1])
            if c == 0.0:
                continue
            slot = (self._hist_pos - d) % W
            x = self._hist_p[slot]
            j = int(self._hist_a[slot, i])
            err = h - (float(old[j] @ x) + float(old_bias[j]))
            updates.append((j, eta * c * err / (float(x @ x) + 1.0), x))
        for j, g, x in updates:
            rows[j] += g * x
            bias[j] += g
        return np.flatnonzero(np.any(rows != old, axis=0))

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write the learned state (Ĥ and the credit window's history) atomically."""
        header = {
            "units": {u: list(s) for u, s in self._units.items()},
            "n_abstractions": self._P,
            "seed": self._seed,
            "t": self._t,
            "params": self._params.to_dict(),
            "history_len": self._hist_len,
            "history_pos": self._hist_pos,
        }
        arrays = {
            "weights": self._Hw,
            "bias": self._Hb,
            "activations": self._a,
            "state": self._c,
            "history_p": self._hist_p,
            "history_actions": self._hist_a,
        }
        return write_learner_file(path, KIND, header, arrays)

    @classmethod
    def load(cls, path: str | Path) -> TamerLearner:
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
            units, params = header_units_params(path, header, TamerParams)
            found.update(units=units, params=params)
            W, P = params.window, header["n_abstractions"]
            n = found["len"] = header_int(path, header, "history_len", 0, W)
            pos = found["pos"] = header_int(path, header, "history_pos", 0, W - 1)
            if n < W and pos != n:
                raise LearnerFileError(path, "history_pos", f"must be {n} while history_len < {W}")
            if n > header["t"]:
                raise LearnerFileError(path, "history_len", "is larger than t")
            R, N = sum(len(s) for s in units.values()), len(units)
            return {
                "weights": ("f8", (R, P)),
                "bias": ("f8", (R,)),
                "activations": ("f8", (R,)),
                "state": ("i8", (N,)),
                "history_p": ("f8", (W, P)),
                "history_actions": ("i8", (W, N)),
            }

        header, arrays = read_learner_file(path, KIND, layout)
        check_finite(path, arrays, "weights", "bias", "activations", "history_p")
        hp = arrays["history_p"]
        if np.any(hp < 0) or np.any(hp > 1):
            raise LearnerFileError(path, "history_p", "values outside [0, 1]")
        self = object.__new__(cls)
        self._setup(header["n_abstractions"], found["units"], found["params"], int(header["seed"]))
        sizes = np.array([s.stop - s.start for s in self._seg])
        for name, arr in (
            ("state", arrays["state"][None, :]),
            ("history_actions", arrays["history_actions"]),
        ):
            if np.any(arr < 0) or np.any(arr >= sizes[None, :]):
                raise LearnerFileError(path, name, "a reaction-state index is out of range")
        self._Hw = arrays["weights"].copy()
        self._Hb = arrays["bias"].copy()
        self._a = arrays["activations"].copy()
        self._c = arrays["state"].copy()
        self._hist_p = hp.copy()
        self._hist_a = arrays["history_actions"].copy()
        self._hist_len, self._hist_pos = found["len"], found["pos"]
        self._t = int(header["t"])
        self.last_step = StepReport(t=self._t, states=self.states)
        return self

    def copy(self) -> TamerLearner:
        """An independent copy."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        for name in ("_Hw", "_Hb", "_a", "_c", "_hist_p", "_hist_a", "_credit"):
            setattr(new, name, getattr(self, name).copy())
        new._units = dict(self._units)
        new._index = dict(self._index)
        return new

    def __repr__(self) -> str:
        states = ", ".join(f"{u}={s}" for u, s in self.states.items())
        return f"TamerLearner(P={self._P}, t={self._t}, {states}, {self._params})"
