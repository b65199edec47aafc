"""The model's parameters (μ, λ, α, K and the update rule), validated."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

Rule = Literal["threshold", "multiplicative"]
RULES: tuple[str, ...] = ("threshold", "multiplicative")


@dataclass(frozen=True)
class Params:
    """Parameters of the AARA model Θ (SPEC §1), named as in the paper.

    Parameters
    ----------
    mu : float
        μ, the lability gain of Eq. 2 (paper: 0.01). Must be finite and >= 0.
    lam : float
        λ, the lability's linear decay of Eq. 2 (paper: 0.01). Must be finite and >= 0.
    alpha : float
        α, the association threshold of Eq. 4 (paper: 0.3): an NP changes the weight of
        element k only where p_k >= α. Must be in [0, 1]. Unused by the multiplicative rule.
    k : int
        K, model updates per logged time-step, with p held constant (paper preset: 100).
        This is our reading of the paper's clock (SPEC §1, "the model clock"). Must be >= 1.
    rule : {"threshold", "multiplicative"}
        Eq. 4 as printed (``"threshold"``: w += n where p_k >= α) or the paper's footnote 6
        (``"multiplicative"``: w += n · p_k for every k).

    Notes
    -----
    A unit switches unprompted only when the best reaction's activation beats the current
    one's by more than λ/μ (= 1 with the paper's values): the lability grows by
    μ·(a_m − a_z) − λ per update.

    Examples
    --------
    >>> Params.paper()
    Params(mu=0.01, lam=0.01, alpha=0.3, k=100, rule='threshold')
    >>> Params(mu=-1)
    Traceback (most recent call last):
    ...
    ValueError: mu (μ) must be a finite number >= 0, got -1
    """

    mu: float = 0.01
    lam: float = 0.01
    alpha: float = 0.3
    k: int = 100
    rule: Rule = "threshold"

    def __post_init__(self) -> None:
        for name, greek in (("mu", "μ"), ("lam", "λ")):
            v = getattr(self, name)
            if not _is_real(v) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} ({greek}) must be a finite number >= 0, got {v!r}")
        a = self.alpha
        if not _is_real(a) or not math.isfinite(a) or not 0.0 <= a <= 1.0:
            raise ValueError(f"alpha (α) must be a number in [0, 1], got {a!r}")
        k = self.k
        if isinstance(k, bool) or not isinstance(k, int | _np_integer()) or k < 1:
            raise ValueError(f"k (K, updates per time-step) must be an integer >= 1, got {k!r}")
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {self.rule!r}")
        # normalise numpy scalars to plain Python numbers (clean repr, JSON)
        object.__setattr__(self, "mu", float(self.mu))
        object.__setattr__(self, "lam", float(self.lam))
        object.__setattr__(self, "alpha", float(self.alpha))
        object.__setattr__(self, "k", int(self.k))

    @classmethod
    def paper(cls) -> Params:
        """The paper's values: μ = 0.01, λ = 0.01, α = 0.3, K = 100, threshold rule."""
        return cls(mu=0.01, lam=0.01, alpha=0.3, k=100, rule="threshold")

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (for JSON records)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Params:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        unknown = set(d) - {"mu", "lam", "alpha", "k", "rule"}
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}")
        return cls(**d)


def _is_real(v: object) -> bool:
    import numbers

    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _np_integer() -> type:
    import numpy as np

    return np.integer
