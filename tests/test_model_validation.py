"""Bad input is a ValueError naming the problem, and the model is left exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest

from aara import AARA, Params
from model_helpers import PAPER_UNITS, assert_same_state, snapshot


@pytest.fixture
def model() -> AARA:
    m = AARA(390, PAPER_UNITS, seed=1)
    p = np.zeros(390)
    p[[124, 125, 136, 137]] = 0.6
    m.step(p, {"arm": -0.5})
    return m


GOOD = np.zeros(390)


@pytest.mark.parametrize(
    ("p", "nps", "message"),
    [
        (np.zeros(389), None, "length 390"),
        (np.zeros((2, 390)), None, "length 390"),
        (np.where(np.arange(390) == 7, np.nan, 0.0), None, "NaN"),
        (np.where(np.arange(390) == 7, np.inf, 0.0), None, "inf"),
        (np.where(np.arange(390) == 7, 1.5, 0.0), None, r"\[0, 1\]"),
        (np.where(np.arange(390) == 7, -0.1, 0.0), None, r"\[0, 1\]"),
        ("not numbers", None, "numbers|length"),
        (GOOD, {"leg": 0.5}, "unknown unit 'leg'"),
        (GOOD, {"arm": np.nan}, "not finite"),
        (GOOD, {"arm": np.inf}, "not finite"),
        (GOOD, {"arm": "bad"}, "must be a number"),
        (GOOD, {"hand": 0.5, "leg": 0.5}, "unknown unit"),  # a good NP is not applied either
    ],
)
def test_bad_input_leaves_model_unchanged(model: AARA, p, nps, message: str) -> None:
    before = snapshot(model)
    with pytest.raises(ValueError, match=message):
        model.step(p, nps)
    assert_same_state(before, snapshot(model))
    with pytest.raises(ValueError, match=message):
        model.step(p, nps, reference=True)
    assert_same_state(before, snapshot(model))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mu": -0.01}, "mu"),
        ({"lam": -1}, "lam"),
        ({"mu": float("nan")}, "mu"),
        ({"alpha": 1.5}, "alpha"),
        ({"k": 0}, "k"),
        ({"k": 2.5}, "k"),
        ({"k": True}, "k"),
        ({"rule": "hebbian"}, "rule"),
    ],
)
def test_params_are_validated(kwargs, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Params(**kwargs)


def test_params_paper_and_round_trip() -> None:
    p = Params.paper()
    assert (p.mu, p.lam, p.alpha, p.k, p.rule) == (0.01, 0.01, 0.3, 100, "threshold")
    assert Params.from_dict(p.to_dict()) == p
    with pytest.raises(ValueError, match="unknown"):
        Params.from_dict({"mu": 0.1, "gamma": 2})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_abstractions": 0}, "n_abstractions"),
        ({"units": {}}, "non-empty"),
        ({"units": {"arm": []}}, "at least one"),
        ({"units": {"arm": ["a", "a"]}}, "repeated"),
        ({"units": {"arm": "POS1"}}, "list"),
        ({"offsets": {"arm": [0, 0, 0, 0]}}, "missing"),
        ({"offsets": {"arm": [0, 0, 0], "hand": [0, 0]}}, "shape"),
        ({"offsets": {"arm": [0, 0, 0, np.nan], "hand": [0, 0]}}, "finite"),
        ({"offsets": {"arm": [0] * 4, "hand": [0] * 2, "leg": [0]}}, "unknown"),
        ({"seed": -1}, "seed"),
        ({"params": "paper"}, "Params"),
    ],
)
def test_construction_is_validated(kwargs, message: str) -> None:
    args = {"n_abstractions": 390, "units": PAPER_UNITS, **kwargs}
    with pytest.raises(ValueError, match=message):
        AARA(**args)


def test_unit_views_are_read_only(model: AARA) -> None:
    u = model.unit("arm")
    with pytest.raises(ValueError):
        u.weights[0, 0] = 1.0
    with pytest.raises(ValueError, match="unknown unit"):
        model.unit("leg")
    assert u.weights.shape == (390, 4) and u.offsets.shape == (4,) and u.activations.shape == (4,)
