"""End to end on the simulated iCub: E1 alone, a small cap on trials, learned in CI time."""

from __future__ import annotations

from pathlib import Path

from aara import AARA
from aara.experiment.protocol import Protocol, VisitPlan
from aara.experiment.records import load_run
from aara.experiment.run import run_experiment


def test_e1_is_learned_on_the_simulated_icub(tmp_path: Path) -> None:
    out = tmp_path / "e1"
    summary = run_experiment(
        out, seed=0, world="mujoco", protocol=Protocol((VisitPlan("E1", max_trials=10),))
    )
    (visit,) = summary["visits"]
    assert visit["learned"], summary
    assert visit["np_free_trials"] >= 4
    assert summary["totals"]["unteachable"] == 0
    rec = load_run(out)
    assert rec.config["world"] == "mujoco" and rec.config["versions"]["mujoco"] == "4.0.1"
    assert len(rec.steps) == summary["totals"]["steps"]
    # the grasp happened: the green ball was held, then came to rest at POS3
    assert (rec.steps["green_where"] == "held").any()
    assert (rec.steps["green_where"] == "POS3").any()
    assert (out / "figure5.png").exists()
    assert AARA.load(out / "model.npz").t == summary["totals"]["steps"]
