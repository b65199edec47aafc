"""The right hand: one closure joint, the grasp, and the welds that hold a ball.

One closure joint, 0 open .. 1 closed, the full stroke in 1 s. Closing, when the fingers
reach ``CONTACT`` (0.55) with a ball in reach of the palm (its centre within ``REACH`` of
the grasp point), they stop there (they meet the ball) and a weld holds the ball to the
hand; with no ball in reach the hand closes fully (on nothing). Opening lets go of the
ball once the fingers have opened to ``RELEASE`` (0.35), about 0.25 s after the hand
starts opening; closing again before that keeps the grip.

Put down and picked up: a ball let go at POS1 or POS6 falls the few millimetres to the
table and rests there; closing there grasps it again (at POS6, where the posture holds a
ball 5 mm above the table, the fingers lift it into the grip).

A ball given into the open hand at POS5 rests in the palm, held there by the same weld
(the palm faces up). Closing the hand then holds it; moving the arm away with the hand
open drops it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from aara.world import mujoco_scene as ms
from aara.world.base import BALLS
from aara.world.mujoco.balls import Balls
from aara.world.mujoco.trajectory import Trajectory

#: Closure at which the fingers meet a ball in the hand.
CONTACT = 0.55
#: A ball is in reach of the closing hand when its centre is this close to the grasp point.
REACH = 0.025
#: Opening, the fingers let go of a held ball when the closure has come down to this
#: (about 0.25 s after the hand starts opening): a person sees the hand open while it
#: still holds the ball, and can say "no" in that context (docs/design.md §4).
RELEASE = 0.35
#: Time of the hand's full stroke (s), and the shortest hand motion.
HAND_STROKE = 1.0
HAND_MIN_DURATION = 0.25
#: The palm holds a ball given into it while it faces up (normal z above this) and its
#: grasp point stays within ``PALM_TOL`` (m) of where it is at POS5.
PALM_UP = 0.7
PALM_TOL = 0.01
#: A ball whose centre is this close (m) to POS6's rest point lies on the table at POS6
#: (the place's tolerance, :data:`aara.world.mujoco.reading.PLACE_TOL`).
POS6_TOL = 0.02


class Hand:
    """The hand's closure joint and path, what it holds, and its welds to the balls.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The scene and its state.
    balls : Balls
        The balls it can grasp (their modes change as it grasps and lets go).

    Attributes
    ----------
    target : str
        ``"open"`` or ``"closed"``: what the hand is doing, or has done.
    holding : str or None
        The ball the closed hand holds.
    path : Trajectory
        The closure path (normalised, shape (1,)) the servo follows.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, balls: Balls) -> None:
        self.model, self.data, self.balls = model, data, balls
        joints = [ms.HAND_JOINT, *ms.HAND_COUPLING]
        self.qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in joints])
        self.coef = np.array([1.0, *ms.HAND_COUPLING.values()])
        self.dof = model.jnt_dofadr[model.joint(ms.HAND_JOINT).id]
        self.actuator = model.actuator(ms.HAND_JOINT).id
        self.body = model.body("r_hand").id
        self.grasp_site = model.site("grasp").id
        self.welds = {b: model.equality(f"grasp_{b}").id for b in BALLS}
        self.target = "open"
        self.holding: str | None = None
        self.path = Trajectory(np.array([0.0]))
        self._grip_checked = False

    # ------------------------------------------------------------------ sensing
    def closure(self) -> float:
        """The closure now (0 open .. 1 closed on nothing)."""
        return float(self.data.qpos[self.qadr[0]] / ms.HAND_RANGE)

    def closure_speed(self) -> float:
        """The closure's rate of change now (1/s)."""
        return float(self.data.qvel[self.dof] / ms.HAND_RANGE)

    def grasp_point(self) -> np.ndarray:
        """Where a grasped ball's centre is (world, m; a view of ``data.site_xpos``)."""
        return self.data.site_xpos[self.grasp_site]

    def palm_at_pos5(self) -> bool:
        """The palm faces up where it is at POS5: a ball can lie in it."""
        d = self.data
        normal = -d.xmat[self.body].reshape(3, 3)[:, 1]
        near = np.linalg.norm(self.grasp_point() - self.balls.rest["POS5"]) <= PALM_TOL
        return bool(normal[2] >= PALM_UP and near)

    # ------------------------------------------------------------------ moving
    def settle(self, state: str, holding: str | None = None) -> None:
        """Put the hand at once ``"open"`` or ``"closed"`` (on ``holding``'s ball if
        given, which is placed by the caller), at rest, holding nothing yet (staging)."""
        closure = 0.0 if state == "open" else (CONTACT if holding else 1.0)
        d = self.data
        d.qpos[self.qadr] = closure * ms.HAND_RANGE * self.coef
        d.qvel[self.dof] = 0.0
        d.ctrl[self.actuator] = closure * ms.HAND_RANGE
        self.path = Trajectory(np.array([closure]))
        self.target = state
        self.holding = None
        self._grip_checked = state == "closed"

    def move_to(self, state: str, t: float) -> None:
        """Start opening or closing at time ``t`` (closing on the ball it holds, if any:
        the ball is let go once the fingers have opened to ``RELEASE``)."""
        self.target = state
        if state == "open":
            goal = 0.0
        else:
            goal = CONTACT if self.holding is not None else 1.0
        self._plan(t, goal)

    def drive(self, t: float) -> None:
        """Set the closure servo's set-point for time ``t`` (velocity fed forward)."""
        c, dc = self.path.sample(t)
        self.data.ctrl[self.actuator] = (c[0] + ms.HAND_KV / ms.HAND_KP * dc[0]) * ms.HAND_RANGE

    def _plan(self, t: float, goal: float) -> None:
        now, _ = self.path.sample(t)
        dur = max(HAND_MIN_DURATION, HAND_STROKE * abs(goal - float(now[0])))
        self.path.plan(t, [np.array([goal])], [dur])
        self._grip_checked = goal < CONTACT or float(now[0]) >= CONTACT

    # ------------------------------------------------------------------ grasp
    def grip(self) -> bool:
        """The closing fingers meet a ball in reach of the palm: they stop, it is held.

        Returns True when the hand has just taken hold of a ball.
        """
        if self.target != "closed" or self.holding is not None or self._grip_checked:
            return False
        if self.closure() < CONTACT:
            return False
        self._grip_checked = True
        ball = self.ball_in_reach()
        if ball is None:
            return False
        self.path.stop_at(np.array([CONTACT]))
        if self.balls.mode[ball] != "rest":
            if self._on_the_table_at_pos6(ball):
                # the POS6 posture holds a ball 5 mm above the table: the fingers lift it
                # into the grip, so that it is carried centred (welded where it lay, it
                # came down off centre at POS1: 3 mm off the 4 mm spot, then 5 mm)
                self.balls.set_pose(ball, self.grasp_point().copy())
                mujoco.mj_kinematics(self.model, self.data)
            self.weld(ball)
        self.balls.mode[ball] = "held"
        self.holding = ball
        return True

    def _on_the_table_at_pos6(self, ball: str) -> bool:
        pos = self.balls.position(ball)
        return bool(np.linalg.norm(pos - self.balls.rest["POS6"]) <= POS6_TOL)

    def let_go_when_open(self) -> None:
        """Opening, the fingers let go of the ball once they have opened to ``RELEASE``;
        it stays in the palm if the palm is up at POS5, else it falls."""
        if self.holding is None or self.target != "open" or self.closure() > RELEASE:
            return
        ball, self.holding = self.holding, None
        if self.palm_at_pos5():
            self.balls.mode[ball] = "rest"
        else:
            self.unweld(ball)
            self.balls.mode[ball] = "free"

    def drop_from_palm(self) -> None:
        """A ball lying in the open palm drops when the palm leaves POS5."""
        for b in BALLS:
            if self.balls.mode[b] == "rest" and not self.palm_at_pos5():
                self.unweld(b)
                self.balls.mode[b] = "free"

    def ball_in_reach(self) -> str | None:
        """The nearest ball not held or parked whose centre is within ``REACH`` of the
        grasp point."""
        grasp = self.grasp_point()
        best, dist = None, REACH
        for b in BALLS:
            if self.balls.mode[b] in ("free", "rest"):
                r = float(np.linalg.norm(self.balls.position(b) - grasp))
                if r <= dist:
                    best, dist = b, r
        return best

    def take(self, ball: str, held: bool) -> None:
        """Lay ``ball`` at the grasp point, welded there: held by the closed hand if
        ``held``, else resting in the open palm (staging, or the tutor's hand)."""
        mujoco.mj_kinematics(self.model, self.data)
        self.balls.set_pose(ball, self.grasp_point())
        mujoco.mj_kinematics(self.model, self.data)
        self.weld(ball)
        self.balls.mode[ball] = "held" if held else "rest"
        if held:
            self.holding = ball

    def lose(self, ball: str) -> None:
        """``ball`` is taken out of the hand: a closed hand closes on what is left."""
        if self.holding != ball:
            return
        self.holding = None
        if self.target == "closed":
            self._plan(self.data.time, 1.0)
            self._grip_checked = True

    # ------------------------------------------------------------------ welds
    def weld(self, ball: str) -> None:
        """Weld the ball to the hand where it is now, relative to the hand."""
        m, d = self.model, self.data
        h, b = self.body, self.balls.body[ball]
        rh = d.xmat[h].reshape(3, 3)
        rel_pos = rh.T @ (d.xpos[b] - d.xpos[h])
        qh_inv = np.zeros(4)
        mujoco.mju_negQuat(qh_inv, d.xquat[h])
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, qh_inv, d.xquat[b])
        e = self.welds[ball]
        # weld data: anchor (3, in body2), relative pose of body2 in body1 (3 + 4), scale
        m.eq_data[e, 0:3] = 0.0
        m.eq_data[e, 3:6] = rel_pos
        m.eq_data[e, 6:10] = rel_quat
        m.eq_data[e, 10] = 1.0
        d.eq_active[e] = 1

    def unweld(self, ball: str) -> None:
        """Release the ball's weld (it is free, or parked)."""
        self.data.eq_active[self.welds[ball]] = 0

    def unweld_all(self) -> None:
        """No weld active, now or after a reset of the data (staging)."""
        for e in self.welds.values():
            self.model.eq_active0[e] = 0
            self.data.eq_active[e] = 0
