"""The scripted tutor's rules, on made-up scenes (docs/design.md §4)."""

from __future__ import annotations

import pytest

from aara.tutor.scripted import ScriptedTutor, TutorTiming
from aara.tutor.situations import classify
from aara.world.base import ArmState, BallState, HandState, SceneState


def scene(
    t: int,
    *,
    green="POS1",
    blue="out",
    arm="POS5",
    arm_target=None,
    settled=True,
    hand="open",
    hand_target=None,
    holding=None,
) -> SceneState:
    """A scene at time-step t as a person would describe it."""
    balls = {
        name: BallState(name, (0.0, 0.0, 0.0), where, 0.0 if where != "rolling" else 0.4)
        for name, where in (("green", green), ("blue", blue))
    }
    return SceneState(
        time=t * 0.1,
        balls=balls,
        arm=ArmState(nearest=arm, target=arm_target or arm, settled=settled),
        hand=HandState(
            state=hand,
            target=hand_target or ("closed" if hand == "closed" else "open"),
            holding=holding,
        ),
    )


def start(env: str = "E1", timing: TutorTiming | None = None, **kw) -> ScriptedTutor:
    tutor = ScriptedTutor(timing or TutorTiming())
    tutor.begin_visit(env, scene(0, **kw))
    return tutor


def nps_over(tutor: ScriptedTutor, scenes) -> list[tuple[int, dict]]:
    out = []
    for s in scenes:
        fb = tutor.watch(s)
        if fb.nps:
            out.append((round(s.time * 10), fb.nps))
    return out


def test_settled_wrong_reaction_punished_after_patience_not_before() -> None:
    """E1, green at POS1: the arm settled at POS5 is wrong; judged after 1 s of stillness."""
    tutor = start()
    got = nps_over(tutor, [scene(t) for t in range(1, 25)])
    assert got[0] == (10, {"arm": -0.5})  # patience: 10 steps of stillness (1 s)
    assert all(t >= 10 for t, _ in got)
    # it then waits for the robot to react: the next NP comes a patience time later
    assert got[1][0] >= 20


def test_patience_counted_afresh_after_anything_moves() -> None:
    tutor = start()
    scenes = [scene(t) for t in range(1, 8)]
    scenes += [scene(8, blue="rolling")]  # something moved
    scenes += [scene(t) for t in range(9, 20)]
    got = nps_over(tutor, scenes)
    assert got and got[0][0] == 18  # 10 still steps after t = 8


def test_wrong_reaction_punished_as_it_starts() -> None:
    """The arm at POS1 (right) starts moving to POS6: −0.5 at once."""
    tutor = start(arm="POS1")
    got = nps_over(
        tutor, [scene(1, arm="POS1"), scene(2, arm="POS1", arm_target="POS6", settled=False)]
    )
    assert got == [(2, {"arm": -0.5})]


def test_reaction_judged_in_the_situation_as_it_started() -> None:
    """A hand opening mid-carry is punished as it opens, while the ball is still held."""
    held = dict(
        green="held", holding="green", hand="closed", arm="POS1", arm_target="POS2", settled=False
    )
    tutor = start(**held)
    got = nps_over(
        tutor,
        [
            scene(1, **held),
            scene(2, **{**held, "hand": "moving", "hand_target": "open"}),
        ],
    )
    assert got == [(2, {"hand": -0.5})]


def test_corrected_unit_rewarded_once_as_it_starts_the_right_reaction() -> None:
    tutor = start()
    scenes = [scene(t) for t in range(1, 11)]  # punished at t = 10 (arm at POS5)
    scenes += [scene(t) for t in range(11, 14)]
    scenes += [scene(14, arm="POS5", arm_target="POS1", settled=False)]  # starts the right one
    scenes += [scene(t, arm="POS2", arm_target="POS1", settled=False) for t in range(15, 20)]
    scenes += [scene(t, arm="POS1", settled=True) for t in range(20, 40)]
    got = nps_over(tutor, scenes)
    assert got[0] == (10, {"arm": -0.5})
    assert got[1] == (14, {"arm": 0.5})
    assert [n for _, n in got].count({"arm": 0.5}) == 1


def test_reward_earned_within_the_refractory_time_comes_when_it_ends() -> None:
    """A learner that reacts on the very next step (TAMER, Ashby's systems) is rewarded
    too: the reward waits out the refractory time (0.2 s = 2 steps), then comes once."""
    tutor = start()
    scenes = [scene(t) for t in range(1, 11)]  # punished at t = 10 (arm at POS5)
    scenes += [scene(11, arm="POS5", arm_target="POS1", settled=False)]  # at once: t = 11
    scenes += [scene(t, arm="POS2", arm_target="POS1", settled=False) for t in range(12, 20)]
    got = nps_over(tutor, scenes)
    assert got == [(10, {"arm": -0.5}), (12, {"arm": 0.5})]


def test_owed_reward_dropped_if_the_unit_moves_on_meanwhile() -> None:
    tutor = start()
    scenes = [scene(t) for t in range(1, 11)]  # punished at t = 10
    scenes += [scene(11, arm="POS5", arm_target="POS1", settled=False)]  # the right one...
    scenes += [scene(12, arm="POS5", arm_target="POS2", settled=False)]  # ...given up at once
    got = nps_over(tutor, scenes)
    assert {"arm": 0.5} not in [n for _, n in got]


def test_right_reaction_without_correction_gets_nothing() -> None:
    tutor = start()
    scenes = [scene(1), scene(2, arm="POS5", arm_target="POS1", settled=False)]
    scenes += [scene(t, arm="POS1") for t in range(3, 8)]
    assert nps_over(tutor, scenes) == []


def test_flailing_unit_punished() -> None:
    """The arm changes its mind back and forth without settling: −0.5."""
    tutor = start(arm="POS1")
    targets = ["POS1", "POS6", "POS1", "POS6", "POS1", "POS6"]
    scenes = [scene(t + 1, arm="POS1", arm_target=x, settled=False) for t, x in enumerate(targets)]
    got = nps_over(tutor, scenes)
    reasons = [t for t, n in got]
    assert got, "flailing went unpunished"
    # the first start of POS6 is punished as it starts; flailing is punished later, unprompted
    assert len(got) >= 2 and got[-1][1] == {"arm": -0.5} and reasons[-1] > reasons[0]


def test_nothing_within_the_refractory_time() -> None:
    timing = TutorTiming(refractory=0.5)
    tutor = start(timing=timing, arm="POS1")
    got = nps_over(
        tutor,
        [
            scene(1, arm="POS1", arm_target="POS6", settled=False),  # wrong start: −0.5
            scene(2, arm="POS1", arm_target="POS5", settled=False),  # wrong again, 1 step later
            scene(3, arm="POS1", arm_target="POS6", settled=False),
        ],
    )
    assert got == [(1, {"arm": -0.5})]


def test_nothing_where_the_tutor_does_not_care() -> None:
    """E1, green rolling: any reaction is fine."""
    tutor = start(green="rolling")
    scenes = [
        scene(
            t,
            green="rolling",
            arm="POS5",
            arm_target="POS6",
            settled=False,
            hand="moving",
            hand_target="closed",
        )
        for t in range(1, 30)
    ]
    assert nps_over(tutor, scenes) == []


def test_trial_done_and_next_laid_out() -> None:
    tutor = start(green="POS1")
    events, actions = [], []
    green = "POS3"
    for t in range(1, 30):
        fb = tutor.watch(scene(t, green=green, arm="POS2"))
        events += fb.events
        actions += fb.actions
        if fb.actions:
            green = "POS1"  # the world carries the tutor's action out
    ends = [e for e in events if e["kind"] == "trial_end"]
    assert len(ends) == 1 and ends[0]["outcome"] == "done"
    assert any(a.kind == "put" and a.ball == "green" and a.where == "POS1" for a in actions)


def test_stuck_trial_is_reset_and_not_np_free() -> None:
    timing = TutorTiming(stuck=3.0)
    tutor = start(timing=timing, green="POS1")
    events = []
    for t in range(1, 60):  # the arm is at POS1 with the hand open, hand keeps being wrong
        fb = tutor.watch(scene(t, arm="POS1"))
        events += fb.events
    ends = [e for e in events if e["kind"] == "trial_end"]
    assert ends and ends[0]["outcome"] == "reset" and not ends[0]["np_free"]


def test_unteachable_unit_is_left_alone_in_that_situation() -> None:
    tutor = start()
    got = []
    for t in range(1, 60):
        fb = tutor.watch(scene(t))
        if fb.nps:
            got.append(t)
            tutor.unteachable("arm", [])
    assert got == [10]


@pytest.mark.parametrize(
    ("kw", "arm", "hand"),
    [
        ({}, "POS1", "open"),
        ({"arm": "POS1"}, "POS1", "closed"),  # over the ball, open: close
        ({"arm": "POS1", "hand": "closed"}, "POS1", "open"),  # closed on nothing: open
        ({"green": "held", "holding": "green", "hand": "closed", "arm": "POS1"}, "POS2", "closed"),
        ({"green": "held", "holding": "green", "hand": "closed", "arm": "POS2"}, "POS2", "open"),
        ({"green": "POS3", "arm": "POS2"}, None, None),
    ],
)
def test_e1_table(kw, arm, hand) -> None:
    sit = classify("E1", scene(0, **kw))
    assert (sit.arm, sit.hand) == (arm, hand)


def test_e2_e3_tables() -> None:
    s = classify("E2", scene(0, green="POS3", blue="out", arm="POS5"))
    assert (s.arm, s.hand) == ("POS5", "open") and s.setup  # puts blue into the hand
    s = classify("E2", scene(0, green="POS3", blue="POS5", arm="POS5"))
    assert (s.arm, s.hand) == ("POS5", "closed")
    s = classify("E3", scene(0, green="out", blue="POS3", arm="POS1"))
    assert (s.arm, s.hand) == ("POS1", "open") and s.setup[0].where == "POS1"
    s = classify("E3", scene(0, green="POS4", blue="POS3", arm="POS2"))
    assert s.done and s.setup[0].kind == "remove"
    with pytest.raises(ValueError, match="unknown environment"):
        classify("E9", scene(0))


def test_a_ball_knocked_away_after_a_trial_ended_does_not_stall_the_tutor() -> None:
    """wait-for-green ended (green on the ramp, blue at POS1), then blue was knocked away
    before the tutor took green off: "off the task", where the tutor lays nothing out.
    After ``stuck`` the tutor lays out the start again (before, it waited for ever: seen
    in a family sweep, a run stalled until its cap on time-steps)."""
    from aara.tutor.taskfile import load_tasks

    timing = TutorTiming(stuck=3.0)
    tutor = ScriptedTutor(timing, tables=load_tasks(["wait-for-green"]))
    tutor.begin_visit("wait-for-green", scene(0, green="out", blue="POS1"))
    events, actions, blue, ended = [], [], "POS1", None
    for t in range(1, 200):
        fb = tutor.watch(scene(t, green="POS3", blue=blue, arm="POS2"))
        events += fb.events
        actions += fb.actions
        if ended is None and any(e["kind"] == "trial_end" for e in fb.events):
            blue, ended = "elsewhere", t  # knocked away before the tutor acted
        elif fb.actions:
            break
    assert fb.situation == "wait-for-green: off the task"
    ends = [e for e in events if e["kind"] == "trial_end"]
    assert len(ends) == 1 and ends[0]["outcome"] == "done"
    assert t - ended >= timing.steps(timing.stuck)  # not before the tutor's patience ran out
    assert {(a.kind, a.ball, a.where) for a in actions} >= {("put", "blue", "POS1")}
