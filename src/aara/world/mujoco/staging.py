"""Putting the simulated world into a state at once, and moving balls by hand.

:class:`Stagehand` does what no robot could: it puts the arm at a posture, the hand open
or closed, and the balls at their places in one go (for tests, the visibility survey and
pictures), and moves a ball as the tutor's hand does (put it at a place, into the open
hand, or take it off the table).
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco

from aara.world.base import ARM_POSTURES, BALLS, UNITS
from aara.world.mujoco.arm import Arm
from aara.world.mujoco.balls import Balls
from aara.world.mujoco.hand import Hand

#: Where a ball can start at a reset (``"hand"``: into the open hand at POS5).
START_PLACES = (None, "POS1", "POS3", "POS4", "POS6", "hand")
#: Where a ball can be staged.
STAGE_PLACES = (None, "POS1", "POS3", "POS4", "POS6", "hand")


def check_start(layout: Mapping[str, str | None] | None) -> dict[str, str | None]:
    """The balls' start places of a reset, checked (``ValueError`` if unknown)."""
    layout = dict(layout or {})
    for name, where in layout.items():
        if name not in BALLS:
            raise ValueError(f"unknown ball {name!r}; expected one of {BALLS}")
        if where not in START_PLACES:
            raise ValueError(
                f"a ball can start at POS1, POS3, POS4, POS6, 'hand' or None, not {where!r}"
            )
    return layout


def check_stage(
    arm: str, hand: str, balls: Mapping[str, str | None] | None, holding: str | None
) -> dict[str, str | None]:
    """The arguments of :meth:`Stagehand.stage`, checked; returns the balls' places."""
    balls = dict(balls or {})
    if arm not in ARM_POSTURES:
        raise ValueError(f"unknown posture {arm!r}; expected one of {ARM_POSTURES}")
    if hand not in UNITS["hand"]:
        raise ValueError(f"unknown hand state {hand!r}; expected 'open' or 'closed'")
    if holding is not None and (holding not in BALLS or hand != "closed"):
        raise ValueError("holding needs a ball name and hand='closed'")
    for b, where in balls.items():
        if b not in BALLS:
            raise ValueError(f"unknown ball {b!r}; expected one of {BALLS}")
        if where not in STAGE_PLACES:
            raise ValueError(f"unknown place {where!r} for the {b} ball")
        if where == "hand" and (arm != "POS5" or hand != "open"):
            raise ValueError("a ball rests in the hand only at POS5 with the hand open")
    placed = [w for b, w in balls.items() if w is not None and b != holding]
    if len(placed) != len(set(placed)):
        raise ValueError(f"two balls cannot be at the same place: {balls}")
    return balls


class Stagehand:
    """Sets the arm, the hand and the balls at once.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The scene and its state.
    arm, hand, balls : Arm, Hand, Balls
        The world's parts.
    """

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, arm: Arm, hand: Hand, balls: Balls
    ) -> None:
        self.model, self.data = model, data
        self.arm, self.hand, self.balls = arm, hand, balls

    def stage(
        self,
        arm: str = "POS5",
        hand: str = "open",
        balls: Mapping[str, str | None] | None = None,
        holding: str | None = None,
    ) -> None:
        """Restart the physics (time 0) with the arm settled at ``arm``, the hand
        ``hand`` (on ``holding``'s ball) and the balls at their places (see
        :meth:`aara.world.mujoco.tabletop.MujocoTabletop.stage`)."""
        places = check_stage(arm, hand, balls, holding)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.arm.settle_at(arm)
        self.hand.settle(hand, holding)
        self.hand.unweld_all()
        for b in BALLS:
            self.balls.free(b)
        mujoco.mj_kinematics(m, d)
        for b in BALLS:
            self.place(b, "held" if b == holding else places.get(b))
        mujoco.mj_forward(m, d)

    def place(self, ball: str, where: str | None) -> None:
        """Move a ball at once: to a place's rest point, into the open hand (``"hand"``),
        into the closed hand's grip (``"held"``) or off the table (None).

        A ball taken from the hand leaves it (a closed hand closes on what is left).
        """
        self.hand.lose(ball)
        self.hand.unweld(ball)
        self.balls.free(ball)
        if where is None:
            self.balls.park(ball)
        elif where in ("hand", "held"):  # at the grasp point, welded to the hand
            self.hand.take(ball, held=where == "held")
        else:
            self.balls.set_pose(ball, self.balls.rest[where])
