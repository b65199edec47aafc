"""A symbolic table-top: the scene of docs/design.md §2 without physics, for fast tests and studies.

:class:`AbstractTabletop` implements :class:`~aara.world.base.Embodiment` with the same
units, timing and tutor actions as the simulated iCub, but its "physics" is a handful of
rules and its eye paints, for each situation, the image cells that
``docs/design.md`` §2 lists as measured on the MuJoCo scene (a green or blue patch covering
70% of each cell). It runs thousands of steps per second, so the tutor and the protocol
can be tested and studied without MuJoCo. It is a stand-in, not the paper's embodiment:
results to report come from :class:`~aara.world.mujoco_world.MujocoTabletop`.

Timing (robot time): the arm moves between postures in ``arm_steps`` time-steps (1.5 s),
the hand opens or closes in ``hand_steps`` (1 s); a ball released over the ramp rolls for
``roll_steps`` (1.2 s) to POS3, or to POS4 if POS3 is taken.

Put down and picked up: a ball let go with the arm at POS1 or POS6 (heading there and
nearest to it) comes to rest on the table there in 2 steps, and the hand closing there
grasps it again, as it grasps a ball at POS1 or one lying in the open hand at POS5; let
go anywhere else away from the ramp, it is dropped (``"elsewhere"``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from aara.world.base import (
    ARM_POSTURES,
    BALLS,
    DT,
    HAND_STATES,
    ArmState,
    BallState,
    Embodiment,
    HandState,
    Observation,
    SceneState,
    TutorAction,
    WorldInfo,
)

# Cells (column-major index col*12 + row of the 16 x 12 grid) that docs/design.md §2 lists
# as measured.
BALL_CELLS: dict[str, tuple[int, ...]] = {
    "POS1": (67, 68, 69, 80, 81),  # on the table at POS1, the arm away
    "POS1_under_hand": (68, 69, 81),  # the hand over it hides part of it
    "POS3": (40, 41, 53),
    "POS4": (64, 65, 76, 77),
    "POS6": (160, 161, 172),  # not measured: a plausible spot on the table to the right
    "POS6_under_hand": (160, 172),  # not measured: the hand over it hides part of it
    "elsewhere": (100, 101),  # not measured: a ball dropped on the table
}
HELD_CELLS: dict[str, tuple[int, ...]] = {
    "POS1": (68, 69, 81),
    "POS2": (98, 99, 111),
    "POS5": (123, 134, 135, 136, 146, 147, 148),
    "POS6": (150, 151, 162),  # not measured
}
ROLLING_CELLS = (87, 88, 99)  # on the ramp between its high end and POS3 (not measured)

#: Nominal ball positions (m, iCub root frame) from docs/design.md §2, for SceneState.
POSITIONS: dict[str, tuple[float, float, float]] = {
    "POS1": (-0.235, 0.060, 0.010),
    "POS2": (-0.350, 0.200, 0.110),
    "POS3": (-0.3407, 0.0069, 0.0311),
    "POS4": (-0.3407, 0.0659, 0.0415),
    "POS5": (-0.280, 0.220, 0.150),
    "POS6": (-0.220, 0.260, 0.010),
    "elsewhere": (-0.300, -0.200, 0.010),
    "out": (0.0, 2.0, -1.0),
}

COLOURS = {"green": (40, 200, 40), "blue": (40, 40, 220)}
GRASP_CLOSURE = 0.55  # the fingers stop on a ball here (1.0: closed on nothing)
RELEASE_CLOSURE = 0.3  # opening, the fingers let go of the ball below this
CELL = 20
COVER = 0.7  # fraction of a cell a ball patch covers


@dataclass
class _Ball:
    where: str = "out"  # a WHERE value; "rolling" while moving
    rolling_to: str | None = None
    rolling_left: int = 0


class AbstractTabletop(Embodiment):
    """The table-top as a few rules and a painted eye image (see the module docstring).

    Parameters
    ----------
    arm_steps, hand_steps, roll_steps : int
        Durations, in time-steps of ``DT`` = 0.1 s, of an arm move, a hand closing or
        opening, and a ball's roll down the ramp.
    image_shape : (int, int)
        Height and width of the eye image (multiples of the 12 x 16 grid's cells).
    """

    #: The grids of cells, (cols, rows), this world's eye can be perceived with: it paints
    #: each ball as whole cells of the paper's 16 x 12 grid (a finer grid would only cut
    #: the painted cells into pieces; docs/design.md §3).
    perception_grids: tuple[tuple[int, int], ...] = ((16, 12),)

    def __init__(
        self,
        arm_steps: int = 15,
        hand_steps: int = 10,
        roll_steps: int = 12,
        image_shape: tuple[int, int] = (240, 320),
    ) -> None:
        if min(arm_steps, hand_steps, roll_steps) < 1:
            raise ValueError("durations must be at least one time-step")
        if image_shape[0] % 12 or image_shape[1] % 16:
            raise ValueError("image_shape must be multiples of (12, 16)")
        self.arm_steps, self.hand_steps, self.roll_steps = arm_steps, hand_steps, roll_steps
        self.image_shape = image_shape
        self.info = WorldInfo(name="abstract-tabletop", versions={})
        self.reset()

    # ------------------------------------------------------------------ Embodiment
    def reset(
        self, seed: int | None = None, layout: Mapping[str, str | None] | None = None
    ) -> Observation:
        """Arm settled at POS5, hand open, balls per ``layout`` (this world is deterministic;
        the seed is accepted for the interface)."""
        self.t = 0
        self.arm_from = self.arm_to = "POS5"
        self.arm_left = 0
        self.hand_q = 0.0
        self.hand_v = 0.0
        self.hand_target = "open"
        self.holding: str | None = None
        self.balls = {name: _Ball() for name in BALLS}
        for name, where in (layout or {}).items():
            if name not in BALLS:
                raise ValueError(f"unknown ball {name!r}; expected one of {BALLS}")
            if where is not None:
                self.tutor_act(TutorAction("put", name, where))
        return self.observe()

    def act(self, reactions: Mapping[str, str]) -> None:
        for unit, state in reactions.items():
            if unit == "arm":
                if state not in ARM_POSTURES:
                    raise ValueError(f"unknown arm posture {state!r}; expected {ARM_POSTURES}")
                if state != self.arm_to:
                    self.arm_from = self._arm_nearest()
                    self.arm_to = state
                    self.arm_left = self.arm_steps
            elif unit == "hand":
                if state not in HAND_STATES:
                    raise ValueError(f"unknown hand state {state!r}; expected {HAND_STATES}")
                if state != self.hand_target:
                    self.hand_target = state
            else:
                raise ValueError(f"unknown unit {unit!r}; expected 'arm' or 'hand'")

    def advance(self) -> Observation:
        self.t += 1
        if self.arm_left > 0:
            self.arm_left -= 1
        # a ball resting in the open hand falls once the arm has moved well away from POS5
        for b in self.balls.values():
            if b.where == "POS5" and self._arm_nearest() != "POS5":
                self._start_roll(b, "elsewhere", 5)
        q0 = self.hand_q
        step = 1.0 / self.hand_steps
        if self.hand_target == "closed":
            stop = 1.0
            if self.holding is None and q0 < GRASP_CLOSURE <= q0 + step:
                ball = self._graspable()
                if ball is not None:
                    self.holding = ball
                    self.balls[ball].where = "held"
            if self.holding is not None:
                stop = GRASP_CLOSURE
            self.hand_q = min(stop, q0 + step)
        else:
            self.hand_q = max(0.0, q0 - step)
            if self.holding is not None and self.hand_q < RELEASE_CLOSURE:
                self._release()  # the fingers have opened enough to let go
        self.hand_v = (self.hand_q - q0) / DT
        for b in self.balls.values():
            if b.where == "rolling":
                b.rolling_left -= 1
                if b.rolling_left <= 0:
                    b.where = b.rolling_to or "elsewhere"
                    b.rolling_to = None
        return self.observe()

    def observe(self) -> Observation:
        return Observation(
            time=self.t * DT,
            image=self._paint(),
            arm=np.zeros(7),
            hand=np.array([self.hand_q]),
            hand_velocity=np.array([self.hand_v]),
        )

    def _ball_states(self) -> dict[str, BallState]:
        """Each ball as a person sees it: a held one where the arm is nearest, the others
        at their place's nominal position."""
        balls = {}
        for name, b in self.balls.items():
            if b.where == "held":
                pos = POSITIONS[self._arm_nearest()]
            else:
                pos = POSITIONS.get(b.where, POSITIONS["POS2"])
            balls[name] = BallState(
                name=name, position=pos, where=b.where, speed=0.5 if b.where == "rolling" else 0.0
            )
        return balls

    def scene(self) -> SceneState:
        balls = self._ball_states()
        moving = self.hand_v != 0.0
        if moving:
            hand_state = "moving"
        else:
            hand_state = "open" if self.hand_q == 0.0 else "closed"
        return SceneState(
            time=self.t * DT,
            balls=balls,
            arm=ArmState(
                nearest=self._arm_nearest(), target=self.arm_to, settled=self.arm_left == 0
            ),
            hand=HandState(state=hand_state, target=self.hand_target, holding=self.holding),
        )

    def tutor_act(self, action: TutorAction) -> None:
        """Carry out a tutor's action; a refused one (ValueError) changes nothing."""
        b = self.balls[action.ball]
        where = action.where
        others = [o for n, o in self.balls.items() if n != action.ball]
        if where == "hand":
            if not self.scene().hand_ready_for_ball:
                raise ValueError(
                    "a ball can be put into the hand only when it is open at POS5 "
                    "(the arm settled there) and empty"
                )
            where = "POS5"
        elif where in ("POS1", "POS3", "POS6") and any(o.where == where for o in others):
            raise ValueError(f"{where} is taken by the other ball")
        if b.where == "held":  # taken out of the hand: the fingers close on nothing
            self.holding = None
            self.hand_q = 1.0 if self.hand_target == "closed" else self.hand_q
        b.where, b.rolling_to = ("out" if action.kind == "remove" else where), None

    def render(self) -> np.ndarray:
        """The eye image, enlarged (this world has no other view)."""
        return np.kron(self._paint(), np.ones((2, 2, 1), dtype=np.uint8))

    # ------------------------------------------------------------------ rules
    def _arm_nearest(self) -> str:
        if self.arm_left > self.arm_steps // 2:
            return self.arm_from
        return self.arm_to

    def _graspable(self) -> str | None:
        if self._arm_nearest() != self.arm_to:  # the hand is not yet over the spot
            return None
        for name, b in self.balls.items():
            if self.arm_to in ("POS1", "POS5", "POS6") and b.where == self.arm_to:
                return name  # on the table at POS1 or POS6, or in the open hand at POS5
        return None

    def _release(self) -> None:
        ball = self.balls[self.holding]  # type: ignore[index]
        self.holding = None
        at = self._arm_nearest() if self._arm_nearest() == self.arm_to else None
        if at == "POS2":
            taken = any(o.where == "POS3" or o.rolling_to == "POS3" for o in self.balls.values())
            self._start_roll(ball, "POS4" if taken else "POS3", self.roll_steps)
        elif at in ("POS1", "POS6"):
            self._start_roll(ball, at, 2)
        else:
            self._start_roll(ball, "elsewhere", 5)

    @staticmethod
    def _start_roll(ball: _Ball, to: str, steps: int) -> None:
        ball.where, ball.rolling_to, ball.rolling_left = "rolling", to, steps

    def _cells(self, b: _Ball) -> tuple[int, ...]:
        if b.where == "held":
            return HELD_CELLS[self._arm_nearest()]
        if b.where == "POS5":
            return HELD_CELLS["POS5"]
        if b.where in ("POS1", "POS6"):
            over = self._arm_nearest() == b.where
            return BALL_CELLS[f"{b.where}_under_hand" if over else b.where]
        if b.where == "rolling":
            return ROLLING_CELLS
        return BALL_CELLS.get(b.where, ())

    def _paint(self) -> np.ndarray:
        h, w = self.image_shape
        ch, cw = h // 12, w // 16
        img = np.full((h, w, 3), 90, dtype=np.uint8)  # a grey table
        rows_covered = round(COVER * ch)
        for name, b in self.balls.items():
            for idx in self._cells(b):
                col, row = divmod(idx, 12)
                img[row * ch : row * ch + rows_covered, col * cw : (col + 1) * cw] = COLOURS[name]
        return img
