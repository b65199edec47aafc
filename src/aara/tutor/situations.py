"""The tutor's table: situations, as a person at the table names them, and what is right.

This is SPEC §4's table ("appropriate reactions", Table I of the paper made consistent),
written as one function of what the tutor sees: :func:`classify` takes the environment
and the :class:`~aara.world.base.SceneState` and returns a :class:`Situation`, which says
the appropriate reaction of each unit (``None``: the tutor does not care), how far the
trial has got, and what the tutor should do with the balls.

The tutor never sees the model: only balls, arm and hand.
"""

from __future__ import annotations

from dataclasses import dataclass

from aara.world.base import SceneState, TutorAction

ENVIRONMENTS = ("E1", "E2", "E3")

#: What each environment's trial is, and its goal (SPEC §4, paper Table I).
TASKS = {
    "E1": "move the green ball from POS1 to POS3",
    "E2": "take the blue ball given at POS5 to POS4",
    "E3": "move the arm over POS1 with the hand open; grasp the green ball put there; "
    "take it to POS4",
}

#: Trial phases (progress) of each environment; the last is "done" once the ball is at rest.
PHASES = {
    "E1": ("green at POS1", "green held", "green down"),
    "E2": ("green at POS3", "blue in the open hand", "blue held", "blue down"),
    "E3": ("blue at POS3", "green at POS1 under the hand", "green held", "green down"),
}


@dataclass(frozen=True)
class Situation:
    """A situation of the tutor's table.

    Attributes
    ----------
    env : str
    name : str
        e.g. ``"E1: green at POS1, hand empty"``; the key of records and of ``aara explain``.
    arm, hand : str or None
        The appropriate reaction of each unit; None where the tutor does not care.
    phase : int
        Progress in the trial (index in ``PHASES[env]``); -1 for an off-script situation
        (a dropped ball) that the tutor resets.
    done : bool
        The trial's task is complete (the ball is at rest at its goal).
    setup : tuple of TutorAction
        What the tutor does with the balls in this situation (when the scene is at rest).
    """

    env: str
    name: str
    arm: str | None
    hand: str | None
    phase: int
    done: bool = False
    setup: tuple[TutorAction, ...] = ()

    def appropriate(self, unit: str) -> str | None:
        """The appropriate reaction of ``unit`` (``"arm"`` or ``"hand"``), None: don't care."""
        if unit == "arm":
            return self.arm
        if unit == "hand":
            return self.hand
        raise ValueError(f"unknown unit {unit!r}")


def arm_at(scene: SceneState, posture: str) -> bool:
    """The arm is at ``posture`` as a person judges it: heading there and nearest to it.

    The SPEC §4 table's "settled at POS1" / "at POS2" read this way: the hand over the
    ball, or the ball over the ramp, is what matters to the outcome (a hand closing as
    the arm arrives grasps; a ball let go as the arm arrives over the ramp rolls to POS3).
    Requiring the arm to be fully settled made the tutor punish the right reaction a few
    steps early, when the robot sees already what it will see once settled.
    """
    return scene.arm.target == posture and scene.arm.nearest == posture


def _hand_over_ball(scene: SceneState, posture: str) -> str:
    """The hand's appropriate reaction with a ball to grasp at ``posture`` (SPEC §4).

    Open, except closed once the arm is at ``posture`` with the hand open (or closing
    there); a hand closed on nothing opens again.
    """
    hand = scene.hand
    at_posture = arm_at(scene, posture)
    if hand.state == "closed" or (hand.state == "moving" and hand.target == "open"):
        return "open"  # closed on nothing, or opening from it
    return "closed" if at_posture else "open"


def _carry(scene: SceneState) -> tuple[str, str]:
    """A held ball: arm to POS2; hand closed until the arm is at POS2, then open."""
    return "POS2", "open" if arm_at(scene, "POS2") else "closed"


def classify(env: str, scene: SceneState) -> Situation:
    """The situation of environment ``env`` that the tutor sees in ``scene``.

    Raises
    ------
    ValueError
        An unknown environment.
    """
    if env not in ENVIRONMENTS:
        raise ValueError(f"unknown environment {env!r}; expected one of {ENVIRONMENTS}")
    green, blue = scene.balls["green"].where, scene.balls["blue"].where
    empty = scene.hand.holding is None
    if env == "E1":
        setup = (TutorAction("remove", "blue"),) if blue != "out" else ()
        if green == "held":
            arm, hand = _carry(scene)
            return Situation(env, "E1: green held", arm, hand, 1, setup=setup)
        if green == "rolling":
            return Situation(env, "E1: green rolling", None, None, 2, setup=setup)
        if green in ("POS3", "POS4"):
            return Situation(
                env,
                "E1: green at POS3",
                None,
                None,
                2,
                done=True,
                setup=(*setup, TutorAction("put", "green", "POS1")),
            )
        if green == "POS1" and empty:
            return Situation(
                env,
                "E1: green at POS1, hand empty",
                "POS1",
                _hand_over_ball(scene, "POS1"),
                0,
                setup=setup,
            )
        return Situation(
            env,
            "E1: green off the task",
            None,
            None,
            -1,
            setup=(*setup, TutorAction("put", "green", "POS1")),
        )

    if env == "E2":
        keep_green = green in ("POS3", "held", "rolling")
        keep = () if keep_green else (TutorAction("put", "green", "POS3"),)
        if blue == "held":
            arm, hand = _carry(scene)
            return Situation(env, "E2: blue held", arm, hand, 2)
        if blue == "rolling":
            return Situation(env, "E2: blue rolling", None, None, 3)
        if blue in ("POS4", "POS3") and green == "POS3":
            return Situation(
                env,
                "E2: blue at POS4",
                None,
                None,
                3,
                done=True,
                setup=(TutorAction("remove", "blue"),),
            )
        if blue == "POS5" and empty:
            return Situation(env, "E2: blue in the open hand at POS5", "POS5", "closed", 1)
        if blue == "out" and green == "POS3" and empty:
            ready = scene.arm.settled and scene.arm.target == "POS5" and scene.hand.state == "open"
            return Situation(
                env,
                "E2: green at POS3, blue not in play, hand empty",
                "POS5",
                "open",
                0,
                setup=(TutorAction("put", "blue", "hand"),) if ready else (),
            )
        return Situation(
            env,
            "E2: off the task",
            None,
            None,
            -1,
            setup=(TutorAction("remove", "blue"), *keep),
        )

    # E3
    keep = () if blue in ("POS3", "rolling") else (TutorAction("put", "blue", "POS3"),)
    if green == "held":
        arm, hand = _carry(scene)
        return Situation(env, "E3: green held", arm, hand, 2)
    if green == "rolling":
        return Situation(env, "E3: green rolling", None, None, 3)
    if green in ("POS4", "POS3") and blue == "POS3":
        return Situation(
            env,
            "E3: green at POS4",
            None,
            None,
            3,
            done=True,
            setup=(TutorAction("remove", "green"),),
        )
    if green == "POS1" and empty and blue == "POS3":
        return Situation(
            env, "E3: green at POS1 under the hand", "POS1", _hand_over_ball(scene, "POS1"), 1
        )
    if green == "out" and blue == "POS3" and empty:
        ready = scene.arm.settled and scene.arm.target == "POS1" and scene.hand.state == "open"
        return Situation(
            env,
            "E3: blue at POS3, green not in play, hand empty",
            "POS1",
            "open",
            0,
            setup=(TutorAction("put", "green", "POS1"),) if ready else (),
        )
    return Situation(
        env,
        "E3: off the task",
        None,
        None,
        -1,
        setup=(TutorAction("remove", "green"), *keep),
    )


def start_layout(env: str) -> dict[str, str | None]:
    """The balls at the start of a trial of ``env`` (``reset(layout=...)`` form)."""
    return {
        "E1": {"green": "POS1", "blue": None},
        "E2": {"green": "POS3", "blue": None},
        "E3": {"green": None, "blue": "POS3"},
    }[env]
