"""The simulated iCub at the table: the parts put together as an embodiment.

:class:`MujocoTabletop` implements :class:`aara.world.base.Embodiment` on the MuJoCo
scene of :mod:`aara.world.mujoco_scene`. One :meth:`~MujocoTabletop.advance` runs ``DT``
= 0.1 s of physics (50 steps of 2 ms, the controllers at 100 Hz) and renders the right
eye (320 x 240). The parts, one module each: the arm's paths (:mod:`.arm`), the hand and
its grasp (:mod:`.hand`), the balls (:mod:`.balls`), the eye (:mod:`.eye`), what a person
sees (:mod:`.reading`) and the staging (:mod:`.staging`).

The robot's own geometry has no contacts (it is visual): the arm passes through balls it
does not hold, as a simulation simplification.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Mapping

import mujoco
import numpy as np

from aara.world import mujoco_scene as ms
from aara.world.base import (
    BALLS,
    DT,
    UNITS,
    Embodiment,
    Observation,
    SceneState,
    TutorAction,
    WorldInfo,
)
from aara.world.mujoco.arm import Arm
from aara.world.mujoco.balls import Balls, rest_points
from aara.world.mujoco.eye import Eye, SceneView
from aara.world.mujoco.hand import Hand
from aara.world.mujoco.reading import read_scene
from aara.world.mujoco.staging import Stagehand, check_start

#: Controller period (s): trajectories are sampled and the grasp is checked at 100 Hz.
CONTROL_DT = 0.01


class MujocoTabletop(Embodiment):
    """The iCub at the table in MuJoCo: the default embodiment of demos, tests, benchmarks.

    Parameters
    ----------
    layout : aara.world.mujoco_scene.TableLayout
        Geometry of the table, ramp, balls, hand and eye.
    scene : str or None
        A named scene of :data:`aara.world.mujoco_scene.SCENES` (``"default"``,
        ``"hidden-carry"``), instead of ``layout``; a ``ValueError`` if unknown.
    scene_size : tuple of int
        (height, width) of :meth:`render`'s view for people.
    cull : bool
        Skip robot meshes the eye cannot see (outside its view or behind the table); the
        image is the same (tested), the rendering 3-5 times faster.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The compiled scene and its state.
    arm : aara.world.mujoco.arm.Arm
    hand : aara.world.mujoco.hand.Hand
    balls : aara.world.mujoco.balls.Balls
    eye : aara.world.mujoco.eye.Eye
        The world's parts.

    Notes
    -----
    Robot time, not wall-clock time: nothing here sleeps. Physics is deterministic
    (same seed and same calls give bit-identical observations on one machine).
    """

    def __init__(
        self,
        layout: ms.TableLayout = ms.DEFAULT_LAYOUT,
        *,
        scene: str | None = None,
        scene_size: tuple[int, int] = (480, 640),
        cull: bool = True,
    ):
        if scene is not None:
            if layout is not ms.DEFAULT_LAYOUT:
                raise ValueError("give a layout or a scene, not both")
            layout = ms.scene_layout(scene)
        #: The scene's name in ``SCENES`` (None: a layout of your own).
        self.scene_name = ms.scene_name(layout)
        self.layout = layout
        self.model = m = ms.build_model(layout)
        self.data = d = mujoco.MjData(m)
        self.info = WorldInfo(
            name="mujoco-icub-tabletop",
            versions={
                "mujoco": mujoco.__version__,
                "icub-models": importlib.metadata.version("icub-models"),
                "icub-robot": ms.ICUB_ROBOT,
            },
        )
        self._substeps = round(CONTROL_DT / m.opt.timestep)
        self._ticks = round(DT / CONTROL_DT)
        self.arm = Arm(m, d, layout)
        rest = rest_points(m, layout, self.arm.qadr, self.arm.postures["POS5"])
        self.balls = Balls(m, d, rest)
        self.hand = Hand(m, d, self.balls)
        self.stagehand = Stagehand(m, d, self.arm, self.hand, self.balls)
        self.eye = Eye(m, d, layout.eye_size, self.balls.qadr, cull=cull)
        self.view = SceneView(m, d, scene_size)
        self._obs: Observation | None = None
        self.reset()

    @property
    def rest_points(self) -> dict[str, np.ndarray]:
        """The rest point of a ball at each place (POS2: a held ball there)."""
        return {k: v.copy() for k, v in self.balls.rest.items()}

    # ------------------------------------------------------------------ interface
    def reset(
        self, seed: int | None = None, layout: Mapping[str, str | None] | None = None
    ) -> Observation:
        """Start afresh: arm at POS5, hand open, balls placed per ``layout``.

        Parameters
        ----------
        seed : int or None
            Seeds :attr:`rng` (this world draws nothing from it: the physics is
            deterministic; it is kept for embodiments with noise).
        layout : mapping or None
            Ball name -> ``"POS1"``, ``"POS3"``, ``"POS4"``, ``"hand"`` (into the open
            hand at POS5) or ``None`` (off the table). Missing balls are off the table.
        """
        layout = check_start(layout)
        self.rng = np.random.default_rng(seed)
        return self.stage(arm="POS5", hand="open", balls=layout)

    def act(self, reactions: Mapping[str, str]) -> None:
        """Set the reaction-state of some units, e.g. ``{"arm": "POS2", "hand": "open"}``."""
        _check_reactions(reactions)
        t = self.data.time
        if "arm" in reactions and reactions["arm"] != self.arm.target:
            self.arm.target = reactions["arm"]
            self._plan_arm(t)
        if "hand" in reactions and reactions["hand"] != self.hand.target:
            self.hand.move_to(reactions["hand"], t)

    def advance(self) -> Observation:
        """Run ``DT`` of robot time (physics and controllers) and return the observation."""
        for _ in range(self._ticks):
            self._control()
            mujoco.mj_step(self.model, self.data, nstep=self._substeps)
        self._grasp_and_release()
        self._obs = None
        return self.observe()

    def observe(self) -> Observation:
        """The current observation (the eye is rendered once per state)."""
        if self._obs is None:
            self._obs = Observation(
                time=float(self.data.time),
                image=self.eye_image(),
                arm=np.degrees(self.arm.angles()),
                hand=np.array([self.hand.closure()]),
                hand_velocity=np.array([self.hand.closure_speed()]),
            )
        return self._obs

    def scene(self) -> SceneState:
        """What a person at the table sees now (balls, arm, hand)."""
        return read_scene(self.data.time, self.arm, self.hand, self.balls)

    def tutor_act(self, action: TutorAction) -> None:
        """Carry out one of the tutor's hand actions on the balls.

        ``put`` at ``"POS1"`` or ``"POS3"`` puts the ball there at rest (a ``ValueError``
        if the other ball is there); ``put`` into ``"hand"`` needs the hand ready for a
        ball (:attr:`SceneState.hand_ready_for_ball`: settled at POS5, open and empty; a
        ``ValueError`` otherwise) and lays the ball in the palm; ``remove`` takes it off
        the table. A ball taken from the hand leaves it. A refused action changes nothing.
        """
        if not isinstance(action, TutorAction):
            raise ValueError(f"expected a TutorAction, not {action!r}")
        if action.kind == "remove":
            self.stagehand.place(action.ball, None)
        elif action.where == "hand":
            self._check_hand_ready()
            self.stagehand.place(action.ball, "hand")
        else:
            self._check_place_free(action.ball, action.where)
            self.stagehand.place(action.ball, action.where)
        mujoco.mj_forward(self.model, self.data)
        self._obs = None

    def render(self) -> np.ndarray:
        """The scene for people: robot, table, ramp and balls (RGB uint8, 480 x 640)."""
        return self.view.image()

    def close(self) -> None:
        """Release the renderers."""
        self.eye.close()
        self.view.close()

    def stage(
        self,
        arm: str = "POS5",
        hand: str = "open",
        balls: Mapping[str, str | None] | None = None,
        holding: str | None = None,
    ) -> Observation:
        """Put the world at once into a state (tests, the situations command, pictures).

        Unlike :meth:`reset` this can set any posture and hand state; a real robot could
        not do it (it teleports). Time restarts at 0.

        Parameters
        ----------
        arm : str
            A posture (``ARM_POSTURES``), settled there.
        hand : str
            ``"open"`` or ``"closed"`` (on nothing, unless ``holding``).
        balls : mapping or None
            Ball -> ``"POS1"``, ``"POS3"``, ``"POS4"``, ``"POS6"``, ``"hand"`` (resting in
            the open hand; needs ``arm="POS5"``) or ``None``. Missing balls are off.
        holding : str or None
            A ball held in the closed hand (at the grasp point), whatever ``balls`` says.
        """
        self.stagehand.stage(arm=arm, hand=hand, balls=balls, holding=holding)
        self._obs = None
        return self.observe()

    def eye_image(self) -> np.ndarray:
        """Render the right eye now (RGB uint8, 240 x 320)."""
        return self.eye.image()

    # ------------------------------------------------------------------ control
    def _control(self) -> None:
        """One controller tick: the servos' set-points, then the grasp."""
        t = self.data.time
        self.arm.drive(t)
        self.hand.drive(t)
        self._grasp_and_release()

    def _grasp_and_release(self) -> None:
        if self.hand.grip() and not self.arm.path.done(self.data.time):
            self._plan_arm(self.data.time)  # a carry under way now needs its lift
        self.hand.let_go_when_open()
        self.hand.drop_from_palm()

    def _plan_arm(self, t: float) -> None:
        held_z = None if self.hand.holding is None else float(self.hand.grasp_point()[2])
        self.arm.plan(t, held_ball_z=held_z)

    # ------------------------------------------------------------------ tutor's checks
    def _check_hand_ready(self) -> None:
        # The rule is the scene's (what a person sees); the palm check is the physics' own:
        # the weld that keeps a ball in the palm lets it go when the palm is not up at POS5.
        if not (self.scene().hand_ready_for_ball and self.hand.palm_at_pos5()):
            raise ValueError(
                "a ball can be put into the hand only while the arm is settled at POS5 "
                "with the hand open and empty"
            )

    def _check_place_free(self, ball: str, where: str) -> None:
        other = next(b for b in BALLS if b != ball)
        there = self.balls.position(other)
        if np.linalg.norm(there - self.balls.rest[where]) < 2 * self.layout.ball_radius:
            raise ValueError(f"{where} is taken by the {other} ball")


def _check_reactions(reactions: Mapping[str, str]) -> None:
    for unit, state in reactions.items():
        if unit not in UNITS:
            raise ValueError(f"unknown unit {unit!r}; expected one of {tuple(UNITS)}")
        if state not in UNITS[unit]:
            raise ValueError(
                f"unknown state {state!r} of unit {unit!r}; expected one of {tuple(UNITS[unit])}"
            )
