"""A batch of B models equals B separate models."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aara import AARA, Params
from aara.model.batch import BatchAARA
from model_helpers import PAPER_UNITS, lively_params, params, unit_specs


@st.composite
def batch_cases(draw: st.DrawFn):
    units = draw(unit_specs())
    n_abs = draw(st.integers(1, 10))
    B = draw(st.integers(1, 6))
    rule = draw(st.sampled_from(["threshold", "multiplicative"]))
    plist = [draw(params(rule=rule) | lively_params()) for _ in range(B)]
    plist = [Params(**{**q.to_dict(), "rule": rule}) for q in plist]
    seeds = draw(st.lists(st.integers(0, 2**32), min_size=B, max_size=B))
    n_steps = draw(st.integers(1, 25))
    ps = draw(
        st.lists(
            st.lists(
                st.lists(st.floats(0, 1), min_size=n_abs, max_size=n_abs), min_size=B, max_size=B
            ),
            min_size=n_steps,
            max_size=n_steps,
        )
    )
    nps = []
    for _ in range(n_steps):
        step = {}
        for u in draw(st.lists(st.sampled_from(sorted(units)), unique=True)):
            step[u] = np.array(
                draw(
                    st.lists(
                        st.sampled_from([-0.5, 0.0, 0.5]) | st.floats(-2, 2), min_size=B, max_size=B
                    )
                )
            )
        nps.append(step)
    return units, n_abs, plist, seeds, np.array(ps), nps


@settings(max_examples=200, deadline=None)
@given(batch_cases())
def test_batch_equals_separate_models(case) -> None:
    units, n_abs, plist, seeds, ps, nps = case
    B = len(seeds)
    batch = BatchAARA(B, n_abs, units, params=plist, seeds=seeds)
    singles = [AARA(n_abs, units, params=plist[i], seed=seeds[i]) for i in range(B)]
    for t in range(len(ps)):
        states = batch.step(ps[t], nps[t])
        for i, m in enumerate(singles):
            out = m.step(ps[t][i], {u: float(v[i]) for u, v in nps[t].items()})
            sb = m._batch
            np.testing.assert_array_equal(batch.W[i], sb.W[0])
            np.testing.assert_array_equal(batch.a[i], sb.a[0])
            np.testing.assert_array_equal(batch.l[i], sb.l[0])
            np.testing.assert_array_equal(batch.c[i], sb.c[0])
            np.testing.assert_array_equal(batch.switch_update[i], sb.switch_update[0])
            assert out == batch.state_names()[i]
            assert [int(x) for x in states[i]] == [m.unit(u).state_index for u in units]


def test_seed_of_batch_model_i_is_seed_plus_i() -> None:
    batch = BatchAARA(3, 390, PAPER_UNITS, seeds=7)
    for i in range(3):
        np.testing.assert_array_equal(
            batch.b[i],
            np.concatenate(
                [AARA(390, PAPER_UNITS, seed=7 + i).unit(u).offsets for u in PAPER_UNITS]
            ),
        )


def test_batch_rejects_mixed_rules_and_bad_shapes() -> None:
    with pytest.raises(ValueError, match="share one rule"):
        BatchAARA(2, 5, PAPER_UNITS, params=[Params(), Params(rule="multiplicative")])
    b = BatchAARA(2, 5, PAPER_UNITS, seeds=0)
    with pytest.raises(ValueError, match=r"shape \(2, 5\)"):
        b.step(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="shape"):
        b.step(np.zeros((2, 5)), {"arm": np.zeros(3)})
