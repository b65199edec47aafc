"""Many independent AARA models advanced in one numpy pass (for sweeps and many seeds).

:class:`BatchAARA` holds B models with the same units and number of abstractions; each
may have its own seed (offsets) and its own μ, λ, α and K (one update rule for all).
Model i of a batch behaves exactly as ``AARA(seed=seeds[i], params=params[i])`` fed the
same inputs (tested in ``tests/test_model_batch.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aara.model import equations as eq
from aara.model.params import Params

UnitSpec = Mapping[str, Sequence[str]]


def _validate_units(units: UnitSpec) -> dict[str, tuple[str, ...]]:
    if not isinstance(units, Mapping) or len(units) == 0:
        raise ValueError("units must be a non-empty mapping {unit name: [reaction-state names]}")
    out: dict[str, tuple[str, ...]] = {}
    for name, states in units.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"unit names must be non-empty strings, got {name!r}")
        if isinstance(states, str) or not isinstance(states, Sequence):
            raise ValueError(f"unit {name!r}: reaction-states must be a list of names")
        states = tuple(states)
        if len(states) < 1:
            raise ValueError(f"unit {name!r} needs at least one reaction-state")
        if not all(isinstance(s, str) and s for s in states):
            raise ValueError(f"unit {name!r}: reaction-state names must be non-empty strings")
        if len(set(states)) != len(states):
            raise ValueError(f"unit {name!r} has repeated reaction-state names {states}")
        out[name] = states
    return out


def draw_offsets(seed: int, n_reactions: int) -> np.ndarray:
    """The fixed offsets b of one model, drawn once from U(−0.5, 0.5) (SPEC §1).

    The units' offsets are drawn in the units' order from ``numpy.random.default_rng(seed)``.
    """
    return np.random.default_rng(seed).uniform(-0.5, 0.5, size=n_reactions)


def fresh_seed() -> int:
    """A new random seed (recorded, so that the run can be repeated)."""
    return int(np.random.SeedSequence().entropy % (2**63))


class BatchAARA:
    """B independent AARA models sharing units and the number of abstractions P.

    Parameters
    ----------
    n_models : int
        B, the number of models.
    n_abstractions : int
        P, the length of the perception vector p.
    units : mapping
        ``{unit name: [reaction-state names]}``, e.g. ``{"arm": ["POS1", ...], "hand":
        ["open", "closed"]}``. The order of units and states is kept.
    params : Params or sequence of Params
        One for all models, or one per model (they must share ``rule``).
    seeds : int, sequence of int or None
        Seeds of the offsets b. An int s gives model i the seed s + i; None draws fresh
        seeds (recorded in :attr:`seeds`).
    offsets : mapping, optional
        ``{unit: array (B, |r_i|) or (|r_i|,)}`` sets b explicitly instead of drawing it.
    """

    def __init__(
        self,
        n_models: int,
        n_abstractions: int,
        units: UnitSpec,
        params: Params | Sequence[Params] | None = None,
        seeds: int | Sequence[int] | None = None,
        offsets: Mapping[str, Any] | None = None,
    ) -> None:
        if isinstance(n_models, bool) or not isinstance(n_models, int | np.integer) or n_models < 1:
            raise ValueError(f"n_models must be an integer >= 1, got {n_models!r}")
        if (
            isinstance(n_abstractions, bool)
            or not isinstance(n_abstractions, int | np.integer)
            or n_abstractions < 1
        ):
            raise ValueError(f"n_abstractions must be an integer >= 1, got {n_abstractions!r}")
        B, P = int(n_models), int(n_abstractions)
        self.units: dict[str, tuple[str, ...]] = _validate_units(units)
        self.segments: list[eq.Segment] = []
        start = 0
        for states in self.units.values():
            self.segments.append(eq.Segment(start, len(states)))
            start += len(states)
        R, N = start, len(self.units)
        self._unit_index = {name: i for i, name in enumerate(self.units)}

        plist = _params_list(params, B)
        self.rule: str = plist[0].rule
        self._multiplicative = self.rule == "multiplicative"
        self.mu = np.array([q.mu for q in plist])
        self.lam = np.array([q.lam for q in plist])
        self.alpha = np.array([q.alpha for q in plist])
        self.k = np.array([q.k for q in plist], dtype=np.int64)
        for arr in (self.mu, self.lam, self.alpha, self.k):
            arr.flags.writeable = False

        self.seeds: list[int] = _seeds_list(seeds, B)
        if offsets is None:
            b = np.stack([draw_offsets(s, R) for s in self.seeds])
        else:
            b = self._offsets_array(offsets, B)

        self.W = np.zeros((B, R, P))  # weights start at 0 (SPEC §1)
        self.b = b
        self.l = np.zeros((B, N))
        self.c = eq.initial_states(b, self.segments)  # Eq. 1 at t = 0
        self.a = b.copy()  # activations at t = 0 (W = 0)
        self.switch_update = np.zeros((B, N), dtype=np.int64)
        self.t = 0  # logged time-steps done

    # ------------------------------------------------------------------ properties
    @property
    def n_models(self) -> int:
        """B."""
        return self.W.shape[0]

    @property
    def n_abstractions(self) -> int:
        """P."""
        return self.W.shape[2]

    def params(self, i: int = 0) -> Params:
        """The parameters of model i."""
        return Params(
            mu=float(self.mu[i]),
            lam=float(self.lam[i]),
            alpha=float(self.alpha[i]),
            k=int(self.k[i]),
            rule=self.rule,  # type: ignore[arg-type]
        )

    def unit_index(self, name: str) -> int:
        """Position of a unit; a clear error for an unknown one."""
        try:
            return self._unit_index[name]
        except KeyError:
            raise ValueError(f"unknown unit {name!r}; units are {list(self.units)}") from None

    def states(self) -> dict[str, np.ndarray]:
        """Current reaction-state index of every unit, ``{unit: (B,) int}``."""
        return {name: self.c[:, i].copy() for i, name in enumerate(self.units)}

    def state_names(self) -> list[dict[str, str]]:
        """Current reaction-state names, one dict per model."""
        names = [self.units[u] for u in self.units]
        return [
            {u: names[i][int(self.c[bi, i])] for i, u in enumerate(self.units)}
            for bi in range(self.n_models)
        ]

    # ------------------------------------------------------------------ stepping
    def step(
        self, p: np.ndarray, nps: Mapping[str, Any] | None = None, *, reference: bool = False
    ) -> np.ndarray:
        """Advance every model by one logged time-step (K model updates, p held constant).

        Parameters
        ----------
        p : (B, P) array_like
            The abstractions of each model, values in [0, 1].
        nps : mapping, optional
            ``{unit: n}`` normativity perturbations, n a number (all models) or a (B,)
            array; applied once, at the first of the K updates, to the reaction in force.
        reference : bool
            Use the plain loop of K updates instead of the closed form (slow; for checks).

        Returns
        -------
        (B, N) int array
            The reaction-state index of every unit after the step.

        Raises
        ------
        ValueError
            p of the wrong shape, non-finite or outside [0, 1]; an unknown unit; a
            non-finite NP. The models are then left exactly as they were.
        """
        p = self._check_p(p)
        n = self._check_nps(nps)
        fn = eq.reference_updates if reference else eq.closed_form_updates
        res = fn(
            self.W,
            self.b,
            self.l,
            self.c,
            p,
            n,
            self.segments,
            self.mu,
            self.lam,
            self.alpha,
            self.k,
            self._multiplicative,
        )
        self.a = res.a
        self.switch_update = res.switch_update
        self.t += 1
        return self.c.copy()

    def _check_p(self, p: Any) -> np.ndarray:
        B, P = self.n_models, self.n_abstractions
        try:
            arr = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("p must be an array of numbers") from None
        if arr.shape != (B, P):
            raise ValueError(f"p must have shape {(B, P)}, got {arr.shape}")
        _check_unit_interval(arr, "p")
        return arr

    def _check_nps(self, nps: Mapping[str, Any] | None) -> np.ndarray:
        B, N = self.n_models, len(self.units)
        n = np.zeros((B, N))
        if not nps:
            return n
        if not isinstance(nps, Mapping):
            raise ValueError("nps must be a mapping {unit name: n}")
        for name, value in nps.items():
            i = self.unit_index(name)
            try:
                v = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"NP for unit {name!r} must be a number, got {value!r}") from None
            if v.shape not in ((), (B,)):
                raise ValueError(f"NP for unit {name!r} must be a number or shape ({B},)")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"NP for unit {name!r} is not finite: {value!r}")
            n[:, i] = v
        return n

    def _offsets_array(self, offsets: Mapping[str, Any], B: int) -> np.ndarray:
        if not isinstance(offsets, Mapping):
            raise ValueError("offsets must be a mapping {unit: array of offsets}")
        unknown = set(offsets) - set(self.units)
        if unknown:
            raise ValueError(f"offsets for unknown unit(s) {sorted(unknown)}")
        missing = set(self.units) - set(offsets)
        if missing:
            raise ValueError(f"offsets missing for unit(s) {sorted(missing)}")
        parts = []
        for name, states in self.units.items():
            o = np.asarray(offsets[name], dtype=np.float64)
            if o.shape == (len(states),):
                o = np.broadcast_to(o, (B, len(states)))
            if o.shape != (B, len(states)):
                raise ValueError(
                    f"offsets of unit {name!r} must have shape ({len(states)},) or "
                    f"({B}, {len(states)}), got {o.shape}"
                )
            if not np.all(np.isfinite(o)):
                raise ValueError(f"offsets of unit {name!r} must be finite")
            parts.append(o)
        return np.concatenate(parts, axis=1).copy()

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write the learned state to ``path`` atomically (see :mod:`aara.model.persist`)."""
        from aara.model.persist import save_batch

        return save_batch(self, path)

    @classmethod
    def load(cls, path: str | Path) -> BatchAARA:
        """Read a state written by :meth:`save` (or by :meth:`aara.AARA.save`)."""
        from aara.model.persist import load_batch

        return load_batch(path)

    def copy(self) -> BatchAARA:
        """An independent copy."""
        new = object.__new__(type(self))
        for key, value in self.__dict__.items():
            if isinstance(value, np.ndarray):
                value = value.copy()
                if key in ("mu", "lam", "alpha", "k"):
                    value.flags.writeable = False
            elif isinstance(value, list | dict):
                value = type(value)(value)
            new.__dict__[key] = value
        return new


def _check_unit_interval(arr: np.ndarray, what: str) -> None:
    """Raise a ValueError naming the fault if arr has NaN, inf or values outside [0, 1]."""
    lo, hi = arr.min(), arr.max()
    if 0.0 <= lo and hi <= 1.0:  # also False for NaN
        return
    if np.isnan(arr).any():
        raise ValueError(f"{what} contains NaN at {np.argwhere(np.isnan(arr))[0].tolist()}")
    if np.isinf(arr).any():
        raise ValueError(f"{what} contains inf at {np.argwhere(np.isinf(arr))[0].tolist()}")
    bad = np.argwhere((arr < 0) | (arr > 1))[0]
    raise ValueError(f"{what} must be in [0, 1]; element {bad.tolist()} is {arr[tuple(bad)]!r}")


def _params_list(params: Params | Sequence[Params] | None, B: int) -> list[Params]:
    if params is None:
        return [Params.paper()] * B
    if isinstance(params, Params):
        return [params] * B
    if isinstance(params, Sequence) and not isinstance(params, str):
        plist = list(params)
        if len(plist) != B:
            raise ValueError(f"got {len(plist)} Params for {B} models")
        if not all(isinstance(q, Params) for q in plist):
            raise ValueError("params must be Params instances")
        rules = {q.rule for q in plist}
        if len(rules) > 1:
            raise ValueError(f"all models of a batch must share one rule, got {sorted(rules)}")
        return plist
    raise ValueError(f"params must be a Params or a sequence of Params, got {params!r}")


def _seeds_list(seeds: int | Sequence[int] | None, B: int) -> list[int]:
    if seeds is None:
        base = fresh_seed()
        return [base + i for i in range(B)]
    if isinstance(seeds, int | np.integer) and not isinstance(seeds, bool):
        if seeds < 0:
            raise ValueError(f"seed must be >= 0, got {seeds}")
        return [int(seeds) + i for i in range(B)]
    if isinstance(seeds, Sequence):
        out = [int(s) for s in seeds]
        if len(out) != B:
            raise ValueError(f"got {len(out)} seeds for {B} models")
        if any(s < 0 for s in out):
            raise ValueError("seeds must be >= 0")
        return out
    raise ValueError(f"seed must be an int, a sequence of ints or None, got {seeds!r}")
