"""The task family (``tasks/family/*.toml``) and the world support it needs: a ball put
down on the table at POS1 or POS6 rests there and is picked up again, on both worlds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aara.cli import main
from aara.experiment.compare import max_steps_for
from aara.experiment.protocol import Protocol
from aara.survey import taskcheck as tc
from aara.tutor.taskfile import (
    FAMILY,
    FAMILY_DIR,
    SHIPPED,
    TaskFileError,
    load_task,
    load_tasks,
    table_from_data,
    table_to_data,
    trigger_of,
)
from aara.world.abstract import AbstractTabletop
from aara.world.base import TutorAction

#: The tasks that ship as examples, not in the family (tasks/examples/*.toml).
EXAMPLES_DIR = FAMILY_DIR.with_name("examples")


# --------------------------------------------------------------------------- the family
def test_the_family_loads_and_passes_validation() -> None:
    tables = load_tasks("family")
    assert list(tables) == list(FAMILY)
    assert len(tables) >= 12 and FAMILY[:3] == SHIPPED
    assert sorted(p.stem for p in FAMILY_DIR.glob("*.toml")) == sorted(FAMILY[3:])
    for name, table in tables.items():
        assert table.env == name
        assert table_from_data(table_to_data(table)) == table
        trigger = trigger_of(name)
        assert trigger and len(trigger) > 20, name  # each file says its trigger in a line
    # the family's own tasks are selectable by name, beside files and the shipped ones
    assert load_task("green-to-POS6").start == {"green": "POS1", "blue": None}
    assert list(load_tasks("E1,blue-to-POS6")) == ["E1", "blue-to-POS6"]
    with pytest.raises(TaskFileError, match="no such task"):
        load_task("green-to-POS9")


def test_the_tasks_starting_at_pos6_are_examples_not_in_the_family() -> None:
    # unteachable on the simulated iCub (a ball lying at POS6 is seen only with the arm at
    # POS1): they ship as files in tasks/examples/, loadable by path, not by name
    paths = sorted(EXAMPLES_DIR.glob("*.toml"))
    names = [p.stem for p in paths]
    assert names == ["blue-POS6-to-ramp", "green-POS6-to-POS1", "green-POS6-to-ramp"]
    assert not set(names) & set(FAMILY)
    tables = load_tasks(",".join(str(p) for p in paths))
    assert [t.start[t.env.split("-")[0]] for t in tables.values()] == ["POS6"] * 3
    for p in paths:
        assert "unteachable on the simulated iCub" in p.read_text(encoding="utf-8")
    with pytest.raises(TaskFileError, match="no such task"):
        load_task("blue-POS6-to-ramp")


def test_a_task_may_not_be_named_family(tmp_path: Path) -> None:
    text = (FAMILY_DIR / "green-to-POS6.toml").read_text(encoding="utf-8")
    path = tmp_path / "mine.toml"
    path.write_text(text.replace('name = "green-to-POS6"', 'name = "family"'), encoding="utf-8")
    with pytest.raises(TaskFileError, match="not a task name"):
        load_task(str(path))


# --------------------------------------------------------------------------- worlds
def _run(world, reactions: dict, steps: int):
    world.act(reactions)
    for _ in range(steps):
        world.advance()
    return world.scene()


def _put_down_and_pick_up(world) -> None:
    """Green from POS1 to POS6 and back to POS1, put down and picked up at each end."""
    world.reset(layout={"green": "POS1", "blue": None})
    _run(world, {"arm": "POS1"}, 20)
    assert _run(world, {"hand": "closed"}, 15).balls["green"].where == "held"
    for there in ("POS6", "POS1"):
        s = _run(world, {"arm": there}, 20)
        assert s.arm.settled and s.balls["green"].where == "held"
        s = _run(world, {"hand": "open"}, 15)
        assert s.balls["green"].where == there and s.hand.holding is None
        s = _run(world, {"hand": "closed"}, 15)
        assert s.balls["green"].where == "held" and s.hand.holding == "green"
    s = _run(world, {"hand": "open"}, 15)
    assert s.balls["green"].where == "POS1"
    # and from the hand at POS5, put down at POS6
    world.reset(layout={"green": "hand", "blue": None})
    _run(world, {"hand": "closed"}, 15)
    _run(world, {"arm": "POS6"}, 20)
    assert _run(world, {"hand": "open"}, 15).balls["green"].where == "POS6"


def _tutor_puts_at_pos6(world) -> None:
    world.reset(layout={"green": "POS6", "blue": None})
    assert world.scene().balls["green"].where == "POS6"
    with pytest.raises(ValueError, match="taken"):
        world.tutor_act(TutorAction("put", "blue", "POS6"))
    assert world.scene().balls["blue"].where == "out"  # a refused action changes nothing
    world.tutor_act(TutorAction("put", "blue", "POS1"))
    world.tutor_act(TutorAction("put", "green", "POS3"))
    world.tutor_act(TutorAction("put", "blue", "POS6"))
    assert world.scene().balls["blue"].where == "POS6"


def test_put_down_at_pos1_and_pos6_and_picked_up_again_abstract() -> None:
    world = AbstractTabletop()
    _put_down_and_pick_up(world)
    _tutor_puts_at_pos6(world)
    with pytest.raises(ValueError, match="POS6"):
        TutorAction("put", "green", "POS2")


@pytest.mark.slow
def test_put_down_at_pos1_and_pos6_and_picked_up_again_mujoco() -> None:
    from aara.world.mujoco_world import MujocoTabletop

    world = MujocoTabletop()
    try:
        _put_down_and_pick_up(world)
        # picked up at POS6, the ball is carried centred: put down at POS1 within 1 mm
        world.reset(layout={"green": "POS6", "blue": None})
        _run(world, {"arm": "POS6"}, 20)
        _run(world, {"hand": "closed"}, 15)
        _run(world, {"arm": "POS1"}, 20)
        s = _run(world, {"hand": "open"}, 15)
        assert s.balls["green"].where == "POS1"
        off = np.linalg.norm(np.array(s.balls["green"].position) - world.rest_points["POS1"])
        assert off < 0.001
        _tutor_puts_at_pos6(world)
    finally:
        world.close()


def test_a_person_puts_a_ball_at_pos6_in_aara_teach(tmp_path: Path) -> None:
    pytest.importorskip("fastapi")
    from aara.teach import CommandError, TeachSession
    from aara.teach.commands import PUT_PLACES

    assert PUT_PLACES == ("POS1", "POS3", "POS6", "hand")
    import aara.teach

    html = (Path(aara.teach.__file__).parent / "static" / "index.html").read_text("utf-8")
    for ball in ("green", "blue"):
        assert f'id="btn-put-{ball}-POS6"' in html
    with TeachSession(tmp_path / "run", world=AbstractTabletop) as session:
        session.paused = True
        session.execute({"cmd": "put", "ball": "green", "where": "POS6"})
        assert session.state()["scene"]["balls"]["green"]["where"] == "POS6"
        with pytest.raises(CommandError, match="POS6 is taken by the green ball"):
            session.execute({"cmd": "put", "ball": "blue", "where": "POS6"})
        assert session.state()["scene"]["balls"]["blue"]["where"] != "POS6"


# --------------------------------------------------------------------------- the check
def test_a_pair_designed_to_conflict_is_found_and_a_compatible_one_is_not() -> None:
    # green-to-POS6 wants the held green ball taken to POS6, E1 to the ramp: same view
    report = tc.check_tasks(load_tasks("E1,green-to-POS6"), world="abstract")
    found = {(p.unit, p.first, p.second) for p in report.conflicts}
    assert ("arm", "E1: green held", "green-to-POS6: green held") in found
    assert ("hand", "E1: green held", "green-to-POS6: green held") in found
    assert all(p.first.endswith("green held") for p in report.conflicts)
    assert tc.conflicts_by_task(report) == {"E1": ["green-to-POS6"], "green-to-POS6": ["E1"]}
    # the same trigger (blue at POS1, green out) wanting POS1 in one and POS5 in the other
    report = tc.check_tasks(load_tasks("blue-to-ramp,wait-for-green"), world="abstract")
    assert {p.first for p in report.conflicts} == {"blue-to-ramp: blue at POS1, hand empty"}
    # compatible by design: the green ball on the ramp tells the two triggers apart, and
    # E1 is E1 with the other ball
    for pair in ("blue-to-ramp-beside-green,wait-for-green", "E1,E2,E3,blue-to-ramp"):
        report = tc.check_tasks(load_tasks(pair), world="abstract")
        assert report.ok, [str(p) for p in report.conflicts]
        assert any(p.kind == "across" and p.told_apart for p in report.pairs)


def test_the_family_table_comes_from_the_check(capsys) -> None:
    assert main(["tasks", "check", "family", "--world", "abstract", "--markdown"]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("| task | trigger | reactions | in conflict with")
    rows = {line.split(" | ")[0].strip("| "): line for line in out[2:]}
    assert list(rows) == list(FAMILY)
    assert rows["blue-to-ramp-beside-green"].endswith(
        "| blue-POS5-to-POS1, blue-POS5-to-POS6, blue-to-POS6 |"
    )
    # the context (the blue ball on the ramp) keeps it from E1 and green-to-POS6
    assert rows["green-to-POS6-beside-blue"].endswith("| E3, green-given-to-ramp, wait-for-green |")
    assert trigger_of("green-to-POS6") in rows["green-to-POS6"]


def _every_situation_staged_and_seen(report: tc.Report, tables: dict) -> None:
    """No unseen state, nothing unteachable, and every situation that wants a reaction
    of some unit has staged states (so the first two are not vacuous)."""
    assert not report.unseen, [s.label for s in report.unseen]
    assert not report.unteachable, [str(p) for p in report.unteachable]
    staged = {(s.task, s.situation) for s in report.states if s.wants != (None, None)}
    for name, table in tables.items():
        judged = [row.name for row in table.rows if row.phase is not None and row.react]
        assert judged, name
        for row in judged:
            assert (name, f"{name}: {row}") in staged, (name, row)
    # and the designed conflicts are found
    by_task = tc.conflicts_by_task(report)
    assert "green-to-POS6" in by_task["E1"] and "blue-POS5-to-POS1" in by_task["E2"]
    assert "green-to-POS6-beside-blue" in by_task["E3"]
    assert "E1" not in by_task["green-to-POS6-beside-blue"]
    assert "green-to-POS6" not in by_task["green-to-POS6-beside-blue"]


def test_every_situation_of_the_family_is_seen_abstract() -> None:
    tables = load_tasks("family")
    _every_situation_staged_and_seen(tc.check_tasks(tables, world="abstract"), tables)


@pytest.mark.slow
def test_every_situation_of_the_family_is_seen_mujoco() -> None:
    tables = load_tasks("family")
    _every_situation_staged_and_seen(tc.check_tasks(tables, world="mujoco"), tables)


@pytest.mark.slow
def test_a_pair_designed_to_conflict_on_the_simulated_icub() -> None:
    report = tc.check_tasks(load_tasks("E2,blue-POS5-to-POS6"), world="mujoco")
    assert {(p.first, p.second) for p in report.conflicts} == {
        ("E2: blue held", "blue-POS5-to-POS6: blue held")
    }
    assert not report.unseen and not report.unteachable


# --------------------------------------------------------------------------- learned
def test_a_put_down_task_is_learned_end_to_end_abstract(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    argv = ["demo", "--world", "abstract", "--seed", "0", "--tasks", "green-to-POS6"]
    argv += ["--protocol", "green-to-POS6,green-to-POS6", "--max-trials", "10"]
    assert main([*argv, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    first, later = summary["visits"]
    assert first["env"] == "green-to-POS6" and first["learned"]
    assert first["np_positive"] + first["np_negative"] > 0
    assert later["learned"] and later["np_positive"] + later["np_negative"] == 0
    steps = pd.concat(pd.read_parquet(p) for p in sorted((out / "steps").glob("*.parquet")))
    assert (steps["green_where"] == "POS6").any()  # it was put down there
    assert set(steps["green_where"]) <= {"POS1", "held", "rolling", "POS6"}


@pytest.mark.slow
def test_a_put_down_task_is_learned_end_to_end_mujoco(tmp_path: Path) -> None:
    """On the simulated iCub (seed 0 learns it in 6 trials, 26 NPs, about 530 steps): the
    arm carries green from POS1 to POS6 and the hand lets go there, and it rests there."""
    out = tmp_path / "run"
    argv = ["demo", "--world", "mujoco", "--seed", "0", "--tasks", "green-to-POS6"]
    argv += ["--protocol", "green-to-POS6", "--max-trials", "12"]
    assert main([*argv, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (visit,) = summary["visits"]
    assert visit["env"] == "green-to-POS6" and visit["learned"]
    assert visit["np_positive"] + visit["np_negative"] > 0
    steps = pd.concat(pd.read_parquet(p) for p in sorted((out / "steps").glob("*.parquet")))
    assert (steps["green_where"] == "POS6").sum() >= 4 * 5  # put down there in 4 trials


def test_compare_takes_the_tasks(tmp_path: Path) -> None:
    tasks = load_tasks("E1,green-to-POS6")
    protocol = Protocol.parse("green-to-POS6", max_trials=3, leave_after=3, tasks=tasks)
    assert max_steps_for(protocol) == 3 * (3 + 1) * 600
    out = tmp_path / "cmp"
    argv = ["compare", "--world", "abstract", "--tasks", "E1,green-to-POS6"]
    argv += ["--protocol", "green-to-POS6", "--max-trials", "4", "--learners", "aara"]
    assert main([*argv, "--seeds", "0", "--out", str(out), "--jobs", "1"]) == 0
    result = json.loads((out / "compare.json").read_text())
    assert result["tasks"] == ["green-to-POS6"]
    assert main([*argv[:-2], "--protocol", "E9", "--seeds", "0", "--out", str(out)]) == 2
