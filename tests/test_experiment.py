"""The experiment loop, its records, Figure 5 and explain, on the fast abstract world."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aara import AARA, Params
from aara.experiment.explain import explain, format_report
from aara.experiment.figures import figure5
from aara.experiment.loop import Experiment
from aara.experiment.protocol import Protocol, VisitPlan
from aara.experiment.records import RunWriter, load_run
from aara.experiment.run import run_experiment
from aara.perception import Perception
from aara.tutor.scripted import ScriptedTutor
from aara.world.abstract import AbstractTabletop
from aara.world.base import UNITS

E1_ONLY = Protocol((VisitPlan("E1", max_trials=12),))


@pytest.fixture(scope="module")
def e1_run(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("runs") / "e1"
    summary = run_experiment(out, seed=0, world="abstract", protocol=E1_ONLY)
    return out, summary


def test_e1_is_learned(e1_run) -> None:
    _, summary = e1_run
    (visit,) = summary["visits"]
    assert visit["learned"] is True
    assert visit["np_free_trials"] >= 4 and visit["np_negative"] > 0
    assert summary["status"] == "complete"
    assert summary["totals"]["unteachable"] == 0


def test_record_holds_every_step_and_np(e1_run) -> None:
    out, summary = e1_run
    rec = load_run(out)
    assert len(rec.steps) == summary["totals"]["steps"]
    assert rec.steps["t"].tolist() == list(range(len(rec.steps)))
    n_applied = int((rec.steps["n_arm"] != 0).sum() + (rec.steps["n_hand"] != 0).sum())
    assert n_applied == summary["totals"]["np_total"] == len(rec.nps())
    for e in rec.nps():  # each NP is in the time series where the event says
        assert rec.steps.loc[e["t"], f"n_{e['unit']}"] == e["n"]
        assert e["elements"] and all(rec.abstractions([e["t"]])[0, k] >= 0.3 for k in e["elements"])
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["params"] == Params.paper().to_dict() and cfg["seed"] == 0
    assert "mujoco" in cfg["versions"] and "numpy" in cfg["versions"]
    model = AARA.load(out / "model.npz")
    assert model.t == summary["totals"]["steps"]


def test_abstractions_are_stored_exactly(e1_run, tmp_path) -> None:
    """Replaying the recorded p and NPs through a fresh model gives the recorded states."""
    out, _ = e1_run
    rec = load_run(out)
    model = AARA(390, UNITS, seed=rec.config["model_seed"])
    p = rec.abstractions()
    for i, row in enumerate(rec.steps.itertuples()):
        nps = {u: getattr(row, f"n_{u}") for u in UNITS if getattr(row, f"n_{u}") != 0}
        states = model.step(p[i], nps)
        assert states == {u: getattr(row, f"c_{u}") for u in UNITS}
        assert model.unit("arm").lability == row.l_arm


def test_figure5_is_drawn_from_the_record(e1_run, tmp_path) -> None:
    out, _ = e1_run
    assert (out / "figure5.png").stat().st_size > 20_000
    fig = figure5(out)
    assert len(fig.axes) == 3 + 2  # arm, hand, elements; two lability twin axes
    redrawn = tmp_path / "f.png"
    figure5(load_run(out), redrawn)
    assert redrawn.stat().st_size > 20_000


def test_explain_names_situations_and_margins(e1_run) -> None:
    out, summary = e1_run
    report = explain(out)
    names = {s["name"] for s in report["situations"]}
    assert "E1: green at POS1, hand empty" in names and "E1: green held" in names
    assert (
        sum(s["nps"][u]["+"] + s["nps"][u]["-"] for s in report["situations"] for u in UNITS)
        == summary["totals"]["np_total"]
    )
    assert all("margin_before" in e and "margin_after" in e for e in report["nps"])
    text = format_report(report)
    assert "Destructive overlaps" in text and "Constructive overlaps" in text


def test_same_seed_same_run(tmp_path) -> None:
    a = run_experiment(tmp_path / "a", seed=4, world="abstract", protocol=E1_ONLY, figure=False)
    b = run_experiment(tmp_path / "b", seed=4, world="abstract", protocol=E1_ONLY, figure=False)
    a.pop("totals")["wall_time_s"], b.pop("totals")["wall_time_s"]
    assert a == b
    sa, sb = load_run(tmp_path / "a").steps, load_run(tmp_path / "b").steps
    assert sa.drop(columns=["p_idx", "p_val"]).equals(sb.drop(columns=["p_idx", "p_val"]))


class _Crashing(AbstractTabletop):
    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def advance(self):
        if self.t + 1 >= self.at:
            raise RuntimeError("the robot fell over")
        return super().advance()


def test_a_crash_leaves_a_readable_record(tmp_path) -> None:
    writer = RunWriter(
        tmp_path / "c",
        {"units": UNITS, "n_abstractions": 390, "params": Params.paper().to_dict()},
        flush_every=50,
    )
    exp = Experiment(
        _Crashing(at=137), Perception(), AARA(390, UNITS, seed=0), ScriptedTutor(), E1_ONLY, writer
    )
    with pytest.raises(RuntimeError, match="fell over"):
        exp.run()
    rec = load_run(tmp_path / "c")
    assert len(rec.steps) == 136
    assert rec.summary["status"].startswith("crashed")
    # the model had made the step the world failed in
    assert AARA.load(tmp_path / "c" / "model.npz").t == 137


def test_a_killed_run_keeps_its_flushed_parts(tmp_path) -> None:
    """Without any clean-up (a kill -9): finished parts and every event survive."""
    w = RunWriter(tmp_path / "k", {"units": UNITS, "n_abstractions": 3}, flush_every=100)
    for t in range(250):
        w.step({"t": t, "p_idx": [0], "p_val": [0.5]})
        if t % 60 == 0:
            w.event({"kind": "visit_start", "t": t})
    with open(tmp_path / "k" / "events.jsonl", "a") as f:
        f.write('{"kind": "visit_start", "t": 2')  # a line cut mid-write
    rec = load_run(tmp_path / "k")
    assert len(rec.steps) == 200 and len(rec.events) == 5
    assert rec.problems == [
        "events.jsonl line 6: cut short (the run stopped while writing it); skipped"
    ]
    assert np.all(rec.abstractions()[:, 0] == 0.5)
    w.release()  # what the end of the process does
    assert load_run(tmp_path / "k").describe() == "interrupted at t = 199"


def test_run_folder_is_not_overwritten_by_accident(e1_run) -> None:
    out, _ = e1_run
    with pytest.raises(FileExistsError, match="already holds a run"):
        run_experiment(out, seed=1, world="abstract", protocol=E1_ONLY)


def test_protocol_paper_and_validation() -> None:
    p = Protocol.paper()
    assert [v.env for v in p.visits[:8]] == ["E1", "E2", "E1", "E2", "E3", "E1", "E2", "E3"]
    assert [v.env for v in p.visits[8:]] == ["E1", "E2", "E3"] * 3
    assert all(v.max_trials == 1 for v in p.visits[8:])
    with pytest.raises(ValueError, match="unknown environment"):
        Protocol((VisitPlan("E7"),))
    assert [v.env for v in Protocol.parse("E1,E3").visits] == ["E1", "E3"]


def test_abstract_world_refused_action_changes_nothing() -> None:
    from aara.world.base import TutorAction

    w = AbstractTabletop()
    w.reset(layout={"green": "POS1", "blue": "POS3"})
    before = w.scene()
    with pytest.raises(ValueError, match="taken"):
        w.tutor_act(TutorAction("put", "green", "POS3"))
    with pytest.raises(ValueError, match="open at POS5"):
        w.act({"hand": "closed"})
        w.advance()
        w.tutor_act(TutorAction("put", "blue", "hand"))
    assert w.scene().balls == before.balls
