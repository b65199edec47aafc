"""The scripted tutor's reward presets (docs/design.md §4, "Reward presets"): each
choice on made-up scenes, the registry's refusals, and the presets in the records of
``aara demo``, ``run`` and ``compare`` (abstract world, short protocols)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from aara.cli import main
from aara.tutor.policy import (
    DEFAULT_PRESET,
    TUTOR_PRESETS,
    RewardPolicy,
    TutorPreset,
    tutor_preset,
)
from aara.tutor.scripted import ARRIVED, ENDED, REWARD, UNPROMPTED, ScriptedTutor
from aara.world.base import ArmState, BallState, HandState, SceneState

OVER_BALL = "E1: green at POS1, hand empty"


def scene(
    t: int,
    *,
    green="POS1",
    arm="POS5",
    arm_target=None,
    settled=True,
    hand="open",
    hand_target=None,
    holding=None,
) -> SceneState:
    """A scene of E1 at time-step t (blue off the table)."""
    balls = {
        name: BallState(name, (0.0, 0.0, 0.0), where, 0.0 if where != "rolling" else 0.4)
        for name, where in (("green", green), ("blue", "out"))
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


def tutor_of(preset: str | TutorPreset, first: SceneState | None = None) -> ScriptedTutor:
    tutor = ScriptedTutor(preset=preset)
    tutor.begin_visit("E1", first or scene(0))
    return tutor


def nps(tutor: ScriptedTutor, scenes) -> list[tuple[int, str, float, str, str]]:
    """(t, unit, n, reason, situation) of every NP over ``scenes``."""
    out = []
    for s in scenes:
        for ev in tutor.watch(s).events:
            if ev["kind"] == "np":
                out.append((round(s.time * 10), ev["unit"], ev["n"], ev["reason"], ev["situation"]))
    return out


def rewards(got, unit: str) -> list[tuple[int, str, float, str, str]]:
    return [g for g in got if g[1] == unit and g[2] > 0]


def arm_corrected_then_goes_to_pos1() -> list[SceneState]:
    """E1: the arm settled at POS5 (wrong) is punished at t = 10; it starts for POS1 at
    t = 14, travels, and settles there at t = 20 (over the ball)."""
    scenes = [scene(t) for t in range(1, 14)]
    scenes += [scene(14, arm="POS5", arm_target="POS1", settled=False)]
    scenes += [scene(t, arm="POS2", arm_target="POS1", settled=False) for t in range(15, 20)]
    scenes += [scene(t, arm="POS1") for t in range(20, 26)]
    return scenes


OVER = scene(0, arm="POS1")  # the first scene of hand_corrected_then_grasps


def hand_corrected_then_grasps(settles_first: bool) -> list[SceneState]:
    """E1, the arm over the ball: the open hand (wrong) is punished at t = 10; it starts
    closing at t = 12; at t = 14 it holds the ball ("green held": the situation it was
    corrected in has ended), still moving unless ``settles_first`` (then it stopped at
    t = 13, before the situation changed)."""
    over = dict(arm="POS1")
    scenes = [scene(t, **over) for t in range(1, 12)]
    scenes += [scene(12, **over, hand="moving", hand_target="closed")]
    scenes += [
        scene(13, **over, hand="closed" if settles_first else "moving", hand_target="closed")
    ]
    held = dict(green="held", holding="green", arm="POS1", hand_target="closed")
    scenes += [scene(14, **held, hand="closed" if settles_first else "moving")]
    scenes += [scene(15, **held, hand="closed")]
    return scenes


# --------------------------------------------------------------------------- rewards
def test_at_start_rewards_the_corrected_arm_as_it_starts() -> None:
    got = nps(tutor_of("at-start"), arm_corrected_then_goes_to_pos1())
    assert got[0][:3] == (10, "arm", -0.5)
    assert rewards(got, "arm") == [(14, "arm", 0.5, REWARD, OVER_BALL)]


def test_on_arrival_rewards_the_corrected_arm_once_it_has_settled() -> None:
    got = nps(tutor_of("on-arrival"), arm_corrected_then_goes_to_pos1())
    assert got[0][:3] == (10, "arm", -0.5)
    assert rewards(got, "arm") == [(20, "arm", 0.5, ARRIVED, OVER_BALL)]


def test_on_arrival_rewards_when_the_situation_ends_first_in_its_own_context() -> None:
    """The closing hand turns "over the ball" into "held" before it has stopped: the
    reward comes then, in the situation it was earned in."""
    got = nps(tutor_of("on-arrival", OVER), hand_corrected_then_grasps(settles_first=False))
    assert got[0][:3] == (10, "hand", -0.5)
    assert rewards(got, "hand") == [(14, "hand", 0.5, ENDED, OVER_BALL)]


def test_on_arrival_rewards_a_hand_that_stops_before_the_situation_ends() -> None:
    got = nps(tutor_of("on-arrival", OVER), hand_corrected_then_grasps(settles_first=True))
    assert rewards(got, "hand") == [(13, "hand", 0.5, ARRIVED, OVER_BALL)]


def test_at_start_rewards_the_grasping_hand_as_it_starts_closing() -> None:
    got = nps(tutor_of("at-start", OVER), hand_corrected_then_grasps(settles_first=False))
    assert rewards(got, "hand") == [(12, "hand", 0.5, REWARD, OVER_BALL)]


def test_on_arrival_drops_a_reward_given_up_before_arrival() -> None:
    scenes = arm_corrected_then_goes_to_pos1()[:15]  # punished at 10, starts for POS1 at 14
    scenes += [scene(t, arm="POS2", arm_target="POS6", settled=False) for t in range(15, 30)]
    got = nps(tutor_of("on-arrival"), scenes)
    assert rewards(got, "arm") == []
    assert (15, "arm", -0.5) in [g[:3] for g in got]  # the wrong start, punished


def right_at_once() -> list[SceneState]:
    """Punished at t = 10, the arm starts the right reaction at t = 11, inside the
    refractory time (0.2 s = 2 steps), and keeps it."""
    scenes = [scene(t) for t in range(1, 11)]
    scenes += [scene(11, arm="POS5", arm_target="POS1", settled=False)]
    scenes += [scene(t, arm="POS2", arm_target="POS1", settled=False) for t in range(12, 20)]
    return scenes


def test_a_reward_within_the_refractory_time_paid_when_it_ends() -> None:
    got = nps(tutor_of("at-start"), right_at_once())
    assert [g[:3] for g in got] == [(10, "arm", -0.5), (12, "arm", 0.5)]


def test_a_reward_within_the_refractory_time_dropped_by_at_start_drop() -> None:
    got = nps(tutor_of("at-start-drop"), right_at_once())
    assert [g[:3] for g in got] == [(10, "arm", -0.5)]


def test_paper_rewards_the_arm_on_arrival_and_never_the_corrected_hand() -> None:
    got = nps(tutor_of("paper"), arm_corrected_then_goes_to_pos1())
    assert rewards(got, "arm") == [(20, "arm", 0.5, ARRIVED, OVER_BALL)]
    for settles_first in (False, True):
        got = nps(tutor_of("paper", OVER), hand_corrected_then_grasps(settles_first))
        assert got[1][:3] == (10, "hand", -0.5)
        assert [g for g in rewards(got, "hand") if g[3] != UNPROMPTED] == []


# --------------------------------------------------------------------------- unprompted
def test_paper_rewards_a_unit_already_right_at_the_first_visits_start() -> None:
    """The paper's time-step 8: the open hand, already right over a ball at POS1, is
    rewarded unprompted; the arm at POS5, wrong, is not (it is punished later)."""
    got = nps(tutor_of("paper"), [scene(t) for t in range(1, 12)])
    assert got[0] == (1, "hand", 0.5, UNPROMPTED, OVER_BALL)
    assert rewards(got, "arm") == [] and (10, "arm", -0.5) in [g[:3] for g in got]
    for name in ("at-start", "at-start-drop", "on-arrival"):
        assert rewards(nps(tutor_of(name), [scene(t) for t in range(1, 12)]), "hand") == []


def test_unprompted_waits_for_the_unit_to_settle_and_ends_with_the_first_phase() -> None:
    tutor = tutor_of("paper", scene(0, hand="moving", hand_target="open"))
    got = nps(tutor, [scene(1, hand="moving", hand_target="open"), scene(2)])
    assert got == [(2, "hand", 0.5, UNPROMPTED, OVER_BALL)]
    # the trial's task has progressed before the hand was right: no reward after that
    held = dict(green="held", holding="green", hand="closed", arm="POS2")
    tutor = tutor_of("paper", scene(0, **held))
    got = nps(tutor, [scene(1, **held), scene(2), scene(3)])
    assert rewards(got, "hand") == []


def two_trials(tutor: ScriptedTutor) -> list[tuple[int, str, float, str, str]]:
    """Trial 1 starts right for the hand; the ball is then taken to POS3 (the trial is
    done and green put back at POS1); trial 2 starts right for the hand too."""
    got = nps(tutor, [scene(t) for t in range(1, 4)])
    green, t = "POS3", 4
    while green == "POS3":  # done after 1 s at rest; the tutor lays out the next trial
        fb = tutor.watch(scene(t, green=green, arm="POS2"))
        if any(a.kind == "put" for a in fb.actions):
            green = "POS1"
        t += 1
    assert tutor._trial == 2
    return got + nps(tutor, [scene(t + i) for i in range(3)])


def test_unprompted_first_visit_only_in_its_first_trial_and_every_trial_in_each() -> None:
    first = [g for g in two_trials(tutor_of("paper")) if g[3] == UNPROMPTED]
    assert [g[:2] for g in first] == [(1, "hand")]
    every = TutorPreset("every", "x", RewardPolicy(unprompted="every-trial"))
    again = [g for g in two_trials(tutor_of(every)) if g[3] == UNPROMPTED]
    assert len(again) == 2 and again[0][:2] == (1, "hand") and again[1][1] == "hand"


def test_unprompted_first_visit_not_on_a_later_visit() -> None:
    tutor = tutor_of("paper")
    assert nps(tutor, [scene(1)])[0][3] == UNPROMPTED
    tutor.begin_visit("E1", scene(100))  # E1 again
    assert rewards(nps(tutor, [scene(t) for t in range(101, 109)]), "hand") == []


# --------------------------------------------------------------------------- the registry
def test_the_registry() -> None:
    assert list(TUTOR_PRESETS) == ["at-start", "at-start-drop", "on-arrival", "paper"]
    assert DEFAULT_PRESET == "at-start" and TUTOR_PRESETS["at-start"].policy == RewardPolicy()
    paper = TUTOR_PRESETS["paper"]
    assert paper.policy == RewardPolicy(
        reward_when="arrived", rewarded=("arm",), unprompted="first-visit"
    )
    assert set(paper.sources) == set(RewardPolicy.__dataclass_fields__)
    assert "time-step 107" in paper.sources["reward_when"]
    for p in TUTOR_PRESETS.values():
        assert tutor_preset(p.name) is p
        assert RewardPolicy.from_dict(json.loads(json.dumps(p.record()["policy"]))) == p.policy


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"reward_when": "later"}, "reward_when"),
        ({"in_refractory": "keep"}, "in_refractory"),
        ({"unprompted": True}, "unprompted"),
        ({"rewarded": ("leg",)}, "rewarded"),
        ({"rewarded": "arm"}, "rewarded"),
        ({"rewarded": ("arm", "arm")}, "rewarded"),
    ],
)
def test_a_bad_choice_is_refused_naming_the_field(kw, field) -> None:
    with pytest.raises(ValueError, match=f"RewardPolicy.{field}"):
        RewardPolicy(**kw)


def test_bad_names_are_refused() -> None:
    with pytest.raises(ValueError, match="presets are at-start, at-start-drop, on-arrival"):
        tutor_preset("nope")
    with pytest.raises(ValueError, match="unknown tutor preset"):
        ScriptedTutor(preset="nope")
    with pytest.raises(ValueError, match="no field 'when'"):
        RewardPolicy.from_dict({"when": "start"})
    assert RewardPolicy(rewarded=("hand", "arm")).rewarded == ("arm", "hand")


# --------------------------------------------------------------------------- records
ARGS = ["--world", "abstract", "--protocol", "E1", "--max-trials", "4"]


def events(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "events.jsonl").read_text().splitlines() if x]


def test_demo_records_the_preset_and_teaches_by_it(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    assert main(["demo", *ARGS, "--tutor", "on-arrival", "--out", str(out)]) == 0
    assert "tutor on-arrival" in capsys.readouterr().out
    tutor = json.loads((out / "config.json").read_text())["tutor"]
    assert tutor["preset"] == "on-arrival"
    assert tutor["policy"] == TUTOR_PRESETS["on-arrival"].policy.to_dict()
    reasons = {e["reason"] for e in events(out) if e["kind"] == "np" and e["n"] > 0}
    assert reasons and reasons <= {ARRIVED, ENDED, ARRIVED + " (after the refractory time)"}


def test_a_bad_preset_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    for cmd in (["demo"], ["run", "--seeds", "0"], ["compare"]):
        assert main([*cmd, *ARGS, "--tutor", "nope", "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "presets are at-start, at-start-drop, on-arrival, paper" in err
    assert main(["compare", *ARGS, "--tutors", "paper,paper", "--out", str(tmp_path / "x")]) == 2
    assert "named twice" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_resume_refuses_another_preset_and_reads_an_old_record_as_the_default(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "seeds"
    run = ["run", *ARGS, "--seeds", "0", "--jobs", "1", "--out", str(out)]
    assert main([*run, "--tutor", "paper"]) == 0
    config = json.loads((out / "seed-0" / "config.json").read_text())
    assert config["tutor"]["preset"] == "paper"
    capsys.readouterr()
    assert main([*run, "--resume"]) == 2  # the default preset: not the run's
    assert "another 'tutor'" in capsys.readouterr().err
    assert main([*run, "--resume", "--tutor", "paper"]) == 0
    assert "seed 0: finished before, kept" in capsys.readouterr().out
    # a record made before presets: no "preset" or "policy"; it ran the default
    old = json.loads((out / "seed-0" / "config.json").read_text())
    old["tutor"] = {"kind": "scripted", "timing": old["tutor"]["timing"]}
    (out / "seed-0" / "config.json").write_text(json.dumps(old))
    assert main([*run, "--resume", "--tutor", "paper"]) == 2
    assert "another 'tutor'" in capsys.readouterr().err
    assert main([*run, "--resume"]) == 0
    assert "seed 0: finished before, kept" in capsys.readouterr().out


def test_compare_with_two_presets(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", *ARGS, "--learners", "aara", "--seeds", "0", "--out", str(out)]
    assert main([*argv, "--tutors", "at-start,paper", "--jobs", "2"]) == 0
    for preset in ("at-start", "paper"):
        config = json.loads((out / "aara" / preset / "seed0" / "config.json").read_text())
        assert config["tutor"]["preset"] == preset
    assert not (out / "aara" / "seed0").exists()
    df = pd.read_parquet(out / "compare.parquet")
    assert df["tutor"].tolist() == ["at-start", "paper"] and set(df["learner"]) == {"aara"}
    result = json.loads((out / "compare.json").read_text())
    assert list(result["learners"]) == ["aara/at-start", "aara/paper"]
    assert result["axes"] == ["learner", "tutor"] and result["tutors"] == ["at-start", "paper"]
    for label, agg in result["learners"].items():
        assert f"{agg['learner']}/{agg['tutor']}" == label and agg["runs"] == 1
    for preset, row in zip(("at-start", "paper"), df.itertuples(), strict=True):
        nps_ = [e for e in events(out / "aara" / preset / "seed0") if e["kind"] == "np"]
        assert row.np_total == len(nps_)
        assert any(e["reason"] == UNPROMPTED for e in nps_) == (preset == "paper")
    assert "aara/paper" in capsys.readouterr().out  # the table's line
    # resumed: both kept; another list of presets keeps what it shares
    assert main([*argv, "--tutors", "at-start,paper", "--resume"]) == 0
    assert capsys.readouterr().out.count("finished before, kept") == 2
