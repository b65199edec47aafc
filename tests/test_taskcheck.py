"""``aara tasks check``: task files staged on the (abstract) world, and their conflicts."""

from __future__ import annotations

import json
from itertools import combinations

import pytest

from aara.cli import main
from aara.survey import taskcheck as tc
from aara.survey import visibility as sv
from aara.tutor.taskfile import TASKS_DIR, load_tasks

E1_TEXT = (TASKS_DIR / "E1.toml").read_text(encoding="utf-8")
GRASP_AT_POS1 = 'react = { arm = "POS1", hand = { rule = "grasp", at = "POS1" } }'


@pytest.fixture(scope="module")
def shipped():
    return tc.check_tasks(load_tasks("E1,E2,E3"), world="abstract")


def _variant(tmp_path, name: str, react: str) -> str:
    """E1 renamed, wanting ``react`` when the green ball is at POS1 under the empty hand."""
    assert E1_TEXT.count(GRASP_AT_POS1) == 1
    text = E1_TEXT.replace('name = "E1"', f'name = "{name}"').replace(GRASP_AT_POS1, react)
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


# --------------------------------------------------------------------------- shipped
def test_the_shipped_tasks_are_not_in_conflict(shipped, capsys):
    assert shipped.ok
    assert not shipped.conflicts and not shipped.unteachable and not shipped.unseen
    # the abstract world holds every staged scene as asked, but for a ball lying where the
    # other one is held (at POS1 or POS6): knocked away, as on the simulated iCub
    assert shipped.not_held
    for st in shipped.not_held:
        held = st.scene.holding
        assert held and st.scene.arm in ("POS1", "POS6")
        assert dict(st.scene.balls)[tc.other(held)] == st.scene.arm
        assert st.seen.balls[tc.other(held)].where == "elsewhere"
    assert all(p.told_apart and p.differ > 0 for p in shipped.pairs)
    kinds = {p.kind for p in shipped.pairs}
    assert kinds == {"within", "across"}
    assert main(["tasks", "check", "E1", "E2", "E3", "--world", "abstract"]) == 0
    out = capsys.readouterr().out
    assert "ok: no conflict" in out and "CONFLICT" not in out


def test_what_is_staged_comes_from_the_situations(shipped):
    counts = {}
    for s in shipped.states:
        counts[s.situation] = counts.get(s.situation, 0) + 1
        assert s.staged.held
        # each staged state is classified by its task's table as the situation it is under
        assert shipped.tasks[s.task].classify(s.staged.seen).name == s.situation
    # a ball rolling cannot be staged at rest; off-task situations are reset by the tutor
    why = shipped.plan.not_staged
    assert "E1: green rolling" not in counts and set(why["E1"]["E1: green rolling"]) == {
        "in motion"
    }
    assert "E2: off the task" not in counts and set(why["E2"]["E2: off the task"]) == {
        "off the task"
    }
    # E1's own setup takes the blue ball away: no E1 state has it in play
    assert "the tutor's setup changes it" in why["E1"]["E1: green held"]
    e1 = [s for s in shipped.states if s.task == "E1"]
    assert e1 and all(dict(s.staged.scene.balls)["blue"] == "out" for s in e1)
    # every posture and hand state of "green at POS1, hand empty" (E1: blue out) is staged
    assert counts["E1: green at POS1, hand empty"] == 8
    # the ball rests in the open hand only at POS5: five layouts of the green ball
    assert counts["E2: blue in the open hand at POS5"] == 5


def _key(arm, hand, balls):
    return arm, hand, tuple(sorted(balls.items()))


def test_the_verdicts_agree_with_the_visibility_survey():
    """Stage the survey's recipes on the same world; for every state both stage, the same
    situation, reactions and active elements; and for every pair of them that wants
    different reactions of a unit, the same verdict (told apart or alike). At the paper's
    alpha (nothing alike) and at 0.8, where the abstract world's painted cells (0.7) drop
    out and many states look alike."""
    for alpha in (sv.default_alpha(), 0.8):
        report = tc.check_tasks(load_tasks("E1,E2,E3"), world="abstract", alpha=alpha)
        mine = {}
        for s in report.states:
            args = s.staged.scene.stage_args()
            balls = {b: w for b, w in args["balls"].items()}
            if args["holding"]:
                balls[args["holding"]] = "held"
            mine[(s.task, *_key(s.staged.scene.arm, s.staged.scene.hand, balls))] = s
        theirs = sv.survey(world=tc.StagedAbstract(), alpha=alpha)
        assert len(theirs) == 69
        pairs = []
        for v in theirs:
            balls = dict(v.recipe.balls)
            if v.recipe.holding:
                balls[v.recipe.holding] = "held"
            m = mine[(v.recipe.env, *_key(v.arm, v.hand, balls))]  # staged by both
            assert m.situation == v.situation.name and m.wants == v.wants
            assert m.staged.active == frozenset(v.active)
            pairs.append((v, m))
        alike_theirs = {
            (p.unit, p.first.label, p.second.label) for p in sv.check(theirs) if p.kind == "alike"
        }
        checked = alike = 0
        for (va, ma), (vb, mb) in combinations(pairs, 2):
            for unit in ("arm", "hand"):
                ra, rb = va.situation.appropriate(unit), vb.situation.appropriate(unit)
                if ra is None or rb is None or ra == rb:
                    continue
                checked += 1
                theirs_alike = (unit, va.label, vb.label) in alike_theirs or (
                    unit,
                    vb.label,
                    va.label,
                ) in alike_theirs
                differ, _ = tc.compare(ma.staged, mb.staged, alpha)
                assert theirs_alike == (differ == 0), (unit, va.label, vb.label)
                alike += theirs_alike
        assert checked > 500
        if alpha == 0.8:
            assert alike > 0 and not report.ok  # the comparison sees both verdicts
        else:
            assert alike == 0 and report.ok


# --------------------------------------------------------------------------- conflicts
def test_a_task_that_wants_another_arm_of_the_same_look_is_in_conflict(tmp_path, capsys):
    other = _variant(
        tmp_path, "E1b", 'react = { arm = "POS6", hand = { rule = "grasp", at = "POS1" } }'
    )
    assert main(["tasks", "check", "E1", other, "--world", "abstract", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert not data["ok"]
    conflicts = [p for p in data["pairs"] if p["verdict"] == "CONFLICT"]
    assert conflicts and {p["unit"] for p in conflicts} == {"arm"}
    named = {(p["first"], p["second"]) for p in conflicts}
    assert ("E1: green at POS1, hand empty", "E1b: green at POS1, hand empty") in named
    assert all(p["differ"] == 0 and p["margin"] is None for p in conflicts)
    assert data["conflicts"] and all("E1b: green at POS1" in c for c in data["conflicts"])
    assert not data["unteachable"]  # each task alone is fine
    # the readable table says so too
    assert main(["tasks", "check", "E1", other, "--world", "abstract"]) == 1
    out = capsys.readouterr().out
    assert "CONFLICT: the arm should do POS1 in [E1: green at POS1, hand empty" in out
    assert "and POS6 in [E1b: green at POS1, hand empty" in out


def test_a_task_that_wants_the_hand_open_is_in_conflict_for_the_hand_only(tmp_path):
    other = _variant(tmp_path, "E1h", 'react = { arm = "POS1", hand = "open" }')
    report = tc.check_tasks(load_tasks(["E1", other]), world="abstract")
    assert not report.ok and report.conflicts and not report.unteachable
    assert {p.unit for p in report.conflicts} == {"hand"}
    for p in report.conflicts:
        a, b = p.closest
        assert {a.task, b.task} == {"E1", "E1h"}
        # where E1 grasps: the arm at POS1, the hand open over the ball
        assert a.staged is b.staged and a.staged.scene.arm == "POS1"
        assert {a.want("hand"), b.want("hand")} == {"open", "closed"}


def test_tasks_that_do_not_conflict_pass(tmp_path, capsys):
    assert main(["tasks", "check", "E1,E2", "--world", "abstract", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] and data["tasks"] == ["E1", "E2"] and not data["conflicts"]
    assert any(p["kind"] == "across" for p in data["pairs"])
    # the same wants under another name are no conflict
    same = _variant(tmp_path, "E1c", GRASP_AT_POS1)
    assert main(["tasks", "check", "E1", same, "--world", "abstract"]) == 0


def test_a_higher_alpha_makes_what_e1_tells_apart_look_alike(capsys):
    # above the painted cells' 0.7 only the hand's closure is seen: E1 cannot be taught
    assert main(["tasks", "check", "E1", "--world", "abstract", "--alpha", "0.8"]) == 1
    out = capsys.readouterr().out
    assert "UNTEACHABLE" in out and "CONFLICT" not in out and "UNSEEN" in out


# --------------------------------------------------------------------------- bad input
def test_a_bad_task_file_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = E1_TEXT.replace(
        'when = { at = { green = "held" } }', 'when = { at = { green = "POS9" } }'
    )
    assert text != E1_TEXT
    bad.write_text(text, encoding="utf-8")
    line = text.splitlines().index('when = { at = { green = "POS9" } }') + 1
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["tasks", "check", "E1", str(bad), "--world", "abstract"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith(f"{bad}:{line}: ") and "POS9" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert main(["tasks", "check", "E9", "--world", "abstract", "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("E9: no such task")


def test_bad_options_are_refused():
    assert main(["tasks", "check", "E1", "--world", "moon"]) == 2
    assert main(["tasks", "check", "E1", "--alpha", "-1"]) == 2
    assert main(["tasks", "check"]) == 2
    with pytest.raises(ValueError, match="tables"):
        tc.check_tasks({}, world="abstract")
    with pytest.raises(ValueError, match="world"):
        tc.check_tasks(load_tasks("E1"), world="moon")


def test_the_abstract_stage_refuses_what_no_hand_could_hold():
    w = tc.StagedAbstract()
    with pytest.raises(ValueError, match="holding"):
        w.stage(arm="POS1", hand="open", holding="green")
    with pytest.raises(ValueError, match="POS5"):
        w.stage(arm="POS1", hand="open", balls={"blue": "hand"})
    with pytest.raises(ValueError, match="same place"):
        w.stage(balls={"green": "POS1", "blue": "POS1"})
    w.stage(arm="POS2", hand="closed", balls={"blue": "POS3"}, holding="green")
    scene = w.scene()
    assert scene.hand.holding == "green" and scene.balls["green"].where == "held"
    assert scene.hand.state == "closed" and scene.arm.settled and scene.arm.target == "POS2"
    assert scene.balls["blue"].where == "POS3"
