"""The simulated iCub at the table: the embedded default embodiment (SPEC §2).

:class:`MujocoTabletop` implements :class:`aara.world.base.Embodiment` on the MuJoCo
scene of :mod:`aara.world.mujoco_scene`. One :meth:`~MujocoTabletop.advance` runs
``DT`` = 0.1 s of physics (50 steps of 2 ms, the controllers at 100 Hz) and renders the
right eye (320 x 240).

How the parts behave:

- **Arm.** A reaction-state is a posture (:mod:`aara.world.postures`). On a new one the
  controller plans a smooth (quintic) joint path from where the set-point is, at the
  speed it has, to the posture, in 0.9-1.5 s depending on the distance; position
  servos (kp 60, kv 6, with the path's velocity fed forward) follow it, so the arm
  arrives and settles in 1-1.5 s (always within 2 s). While the hand holds a ball, a
  path that leaves or reaches the table (POS1, POS6) passes through the lift point
  above it (``LIFT1``, ``LIFT6``, without stopping), so the ball is not dragged along
  the table or under the ramp: the carry from POS1 to POS2 takes 1.4 s.
- **Hand.** One closure joint, 0 open .. 1 closed, the full stroke in 1 s. Closing,
  when the fingers reach ``CONTACT`` (0.55) with a ball in reach of the palm (its centre
  within ``REACH`` of the grasp point), they stop there (they meet the ball) and a weld
  holds the ball to the hand; with no ball in reach the hand closes fully (on nothing).
  Opening lets go of the ball once the fingers have opened to ``RELEASE`` (0.35), about
  0.25 s after the hand starts opening; closing again before that keeps the grip.
- **A ball given into the open hand at POS5** rests in the palm (held there by the same
  weld: the palm faces up; its ``where`` is ``"POS5"``). Closing the hand then holds it;
  moving the arm away with the hand open drops it.
- **A ball taken away** (``"out"``) is parked 40 m away, out of every view, with
  gravity compensated so it stays still (it costs no contacts; not below the floor,
  whose plane collides as a half-space).

The eye's rendering skips the robot meshes it cannot see (outside its view, or behind the
table: see ``MujocoTabletop._prepare_cull``); the image is bit-identical (tested) and
rendering takes about 2-5 ms instead of 15 ms on the CPU.

The robot's own geometry has no contacts (it is visual): the arm passes through balls it
does not hold, as a simulation simplification.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from aara.world import mujoco_scene as ms
from aara.world.base import (
    ARM_POSTURES,
    BALLS,
    DT,
    UNITS,
    ArmState,
    BallState,
    Embodiment,
    HandState,
    Observation,
    SceneState,
    TutorAction,
    WorldInfo,
)
from aara.world.postures import LIFT_OF, TARGETS, posture_goals

mujoco = ms.mujoco

#: Controller period (s): trajectories are sampled and the grasp is checked at 100 Hz.
CONTROL_DT = 0.01
#: Closure at which the fingers meet a ball in the hand.
CONTACT = 0.55
#: A ball is in reach of the closing hand when its centre is this close to the grasp point.
REACH = 0.025
#: Opening, the fingers let go of a held ball when the closure has come down to this
#: (about 0.25 s after the hand starts opening): a person sees the hand open while it
#: still holds the ball, and can say "no" in that context (SPEC §4).
RELEASE = 0.35
#: Average joint speed of a posture change (deg/s) and the bounds of its duration (s).
ARM_SPEED = 70.0
ARM_DURATION = (0.9, 1.5)
#: The shortest segment of a path through a via point (s).
VIA_MIN_DURATION = 0.4
#: Time of the hand's full stroke (s), and the shortest hand motion.
HAND_STROKE = 1.0
HAND_MIN_DURATION = 0.25
#: The arm is settled when within this many degrees of its posture and slower than
#: ``SETTLED_SPEED`` deg/s on every joint.
SETTLED_DEG = 1.0
SETTLED_SPEED = 2.0
#: The hand is still when its closure changes slower than this (1/s).
HAND_STILL = 0.05
#: A ball slower than this (m/s) is at rest; a ball at rest within ``PLACE_TOL[place]``
#: (m) of a place's rest point is at that place. POS1 is a marked spot: a ball more than
#: 4 mm off it (dropped there from a lift, say) is "elsewhere", and a tutor puts it back
#: on the spot. What the eye sees of the hand over the ball, the cue to close, changes
#: with a few millimetres (a run whose ball drifted 1-2 cm around POS1, still called
#: "POS1", never converged). The ramp puts balls at POS3 and POS4 within 2 mm.
REST_SPEED = 0.01
PLACE_TOL: dict[str, float] = {"POS1": 0.004, "POS3": 0.02, "POS4": 0.02, "POS6": 0.02}
#: The palm holds a ball given into it while it faces up (normal z above this) and its
#: grasp point stays within ``PALM_TOL`` (m) of where it is at POS5.
PALM_UP = 0.7
PALM_TOL = 0.01


@dataclass
class _Segment:
    """A quintic from (q0, v0) to (q1, v1), zero acceleration at both ends."""

    q0: np.ndarray
    v0: np.ndarray
    q1: np.ndarray
    v1: np.ndarray
    t0: float
    duration: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        s2, s3 = s * s, s * s * s
        hp = s3 * (10 - 15 * s + 6 * s2)
        dhp = 30 * s2 * (1 - s) ** 2
        h0 = s - 6 * s3 + 8 * s3 * s - 3 * s3 * s2
        dh0 = 1 - 18 * s2 + 32 * s3 - 15 * s3 * s
        h1 = -4 * s3 + 7 * s3 * s - 3 * s3 * s2
        dh1 = -12 * s2 + 28 * s3 - 15 * s3 * s
        T = self.duration
        q = self.q0 + (self.q1 - self.q0) * hp + T * (self.v0 * h0 + self.v1 * h1)
        v = (self.q1 - self.q0) * dhp / T + self.v0 * dh0 + self.v1 * dh1
        return q, v

    @property
    def t1(self) -> float:
        return self.t0 + self.duration


class _Trajectory:
    """A chain of quintic segments through way-points, at rest at the last one.

    At an intermediate way-point each joint keeps moving at the mean of the two
    segments' average speeds when they have the same sign (else it stops there).
    """

    def __init__(self, q: np.ndarray):
        self.segments: list[_Segment] = []
        self.hold = np.array(q, float)

    def plan(self, t: float, waypoints: list[np.ndarray], durations: list[float]) -> None:
        q, v = self.sample(t)
        pts = [q, *(np.array(w, float) for w in waypoints)]
        avg = [(pts[k + 1] - pts[k]) / durations[k] for k in range(len(durations))]
        vias = []
        for k in range(len(durations) - 1):
            a, b = avg[k], avg[k + 1]
            vias.append(np.where(a * b > 0, (a + b) / 2, 0.0))
        speeds = [v, *vias, np.zeros_like(v)]
        self.segments = []
        t0 = t
        for k, dur in enumerate(durations):
            self.segments.append(_Segment(pts[k], speeds[k], pts[k + 1], speeds[k + 1], t0, dur))
            t0 += dur
        self.hold = pts[-1]

    def stop_at(self, q: np.ndarray) -> None:
        self.segments = []
        self.hold = np.array(q, float)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        for seg in self.segments:
            if t < seg.t1:
                return seg.sample(t)
        return self.hold.copy(), np.zeros_like(self.hold)

    def done(self, t: float) -> bool:
        return not self.segments or t >= self.segments[-1].t1


class MujocoTabletop(Embodiment):
    """The iCub at the table in MuJoCo: the default embodiment of demos, tests, benchmarks.

    Parameters
    ----------
    layout : aara.world.mujoco_scene.TableLayout
        Geometry of the table, ramp, balls and eye.
    scene_size : tuple of int
        (height, width) of :meth:`render`'s view for people.
    cull : bool
        Skip robot meshes the eye cannot see (outside its view or behind the table); the
        image is the same (tested), the rendering 3-5 times faster.

    Notes
    -----
    Robot time, not wall-clock time: nothing here sleeps. Physics is deterministic
    (same seed and same calls give bit-identical observations on one machine).
    """

    def __init__(
        self,
        layout: ms.TableLayout = ms.DEFAULT_LAYOUT,
        *,
        scene_size: tuple[int, int] = (480, 640),
        cull: bool = True,
    ):
        self.layout = layout
        self.model = ms.build_model(layout)
        self.data = mujoco.MjData(self.model)
        m = self.model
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
        self._qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in ms.ARM_JOINTS])
        self._dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in ms.ARM_JOINTS])
        self._arm_act = np.array([m.actuator(j).id for j in ms.ARM_JOINTS])
        self._hand_act = m.actuator(ms.HAND_JOINT).id
        hand_joints = [ms.HAND_JOINT, *ms._COUPLED]
        self._hand_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in hand_joints])
        self._hand_coef = np.array([1.0, *ms._COUPLED.values()])
        self._hand_dof = m.jnt_dofadr[m.joint(ms.HAND_JOINT).id]
        self._hand_body = m.body("r_hand").id
        self._grasp_site = m.site("grasp").id
        self._ball_body = {b: m.body(f"ball_{b}").id for b in BALLS}
        self._ball_qadr = {b: m.jnt_qposadr[m.joint(f"ball_{b}").id] for b in BALLS}
        self._ball_dadr = {b: m.jnt_dofadr[m.joint(f"ball_{b}").id] for b in BALLS}
        self._weld = {b: m.equality(f"grasp_{b}").id for b in BALLS}
        self._postures = {k: np.radians(v) for k, v in TARGETS.items()}
        self._rest = self._rest_points()
        self._scene_size = scene_size
        self._eye = None
        self._view = None
        self._cull = cull
        self._cull_ready = False
        self._obs: Observation | None = None
        self.reset()

    # ------------------------------------------------------------------ geometry
    def _rest_points(self) -> dict[str, np.ndarray]:
        """Where a ball rests at each named place (world, m)."""
        lay = self.layout
        r, w, length = lay.ball_radius, lay.ramp_width, lay.ramp_length
        goals = posture_goals(lay)
        kin = mujoco.MjData(self.model)
        kin.qpos[self._qadr] = self._postures["POS5"]
        mujoco.mj_kinematics(self.model, kin)
        return {
            "POS1": np.asarray(lay.pos1_ball, float),
            "POS2": np.asarray(goals["POS2"].position, float),
            "POS3": lay.ramp_point((w / 2 - r, -length + r, r)),
            "POS4": lay.ramp_point((w / 2 - r, -length + 3 * r, r)),
            "POS5": kin.site_xpos[self._grasp_site].copy(),
            "POS6": np.asarray(lay.pos6_ball, float),
        }

    @property
    def rest_points(self) -> dict[str, np.ndarray]:
        """The rest point of a ball at each place (POS2: a held ball there)."""
        return {k: v.copy() for k, v in self._rest.items()}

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
        layout = dict(layout or {})
        for name, where in layout.items():
            if name not in BALLS:
                raise ValueError(f"unknown ball {name!r}; expected one of {BALLS}")
            if where not in (None, "POS1", "POS3", "POS4", "hand"):
                raise ValueError(f"a ball can start at POS1, POS3, POS4, 'hand' or None, "
                                 f"not {where!r}")
        self.rng = np.random.default_rng(seed)
        self.stage(arm="POS5", hand="open", balls=layout)
        return self.observe()

    def act(self, reactions: Mapping[str, str]) -> None:
        """Set the reaction-state of some units, e.g. ``{"arm": "POS2", "hand": "open"}``."""
        for unit, state in reactions.items():
            if unit not in UNITS:
                raise ValueError(f"unknown unit {unit!r}; expected one of {tuple(UNITS)}")
            if state not in UNITS[unit]:
                raise ValueError(f"unknown state {state!r} of unit {unit!r}; "
                                 f"expected one of {tuple(UNITS[unit])}")
        t = self.data.time
        if "arm" in reactions and reactions["arm"] != self._arm_target:
            self._arm_target = reactions["arm"]
            self._plan_arm(t)
        if "hand" in reactions and reactions["hand"] != self._hand_target:
            self._hand_target = reactions["hand"]
            if self._hand_target == "open":
                goal = 0.0  # the ball is let go once the fingers have opened to RELEASE
            else:
                goal = CONTACT if self._holding is not None else 1.0  # closing on it again
            self._plan_hand(t, goal)

    def advance(self) -> Observation:
        """Run ``DT`` of robot time (physics and controllers) and return the observation."""
        m, d = self.model, self.data
        for _ in range(self._ticks):
            self._control()
            mujoco.mj_step(m, d, nstep=self._substeps)
        self._control_hand_and_balls()
        self._obs = None
        return self.observe()

    def observe(self) -> Observation:
        """The current observation (the eye is rendered once per state)."""
        if self._obs is None:
            d = self.data
            closure = d.qpos[self._hand_qadr[0]] / ms.HAND_RANGE
            self._obs = Observation(
                time=float(d.time),
                image=self.eye_image(),
                arm=np.degrees(d.qpos[self._qadr]),
                hand=np.array([closure]),
                hand_velocity=np.array([d.qvel[self._hand_dof] / ms.HAND_RANGE]),
            )
        return self._obs

    def scene(self) -> SceneState:
        """What a person at the table sees now (balls, arm, hand)."""
        d = self.data
        balls = {}
        for b in BALLS:
            pos = d.xpos[self._ball_body[b]]
            speed = float(np.linalg.norm(d.qvel[self._ball_dadr[b]:self._ball_dadr[b] + 3]))
            balls[b] = BallState(
                name=b, position=(float(pos[0]), float(pos[1]), float(pos[2])),
                where=self._where(b, pos, speed),
                speed=0.0 if self._mode[b] == "out" else speed,
            )
        return SceneState(time=float(d.time), balls=balls, arm=self._arm_state(),
                          hand=self._hand_state())

    def tutor_act(self, action: TutorAction) -> None:
        """Carry out one of the tutor's hand actions on the balls.

        ``put`` at ``"POS1"`` or ``"POS3"`` puts the ball there at rest (a ``ValueError``
        if the other ball is there); ``put`` into ``"hand"`` needs the arm at POS5 with
        the hand open (a ``ValueError`` otherwise) and lays the ball in the palm;
        ``remove`` takes it off the table. A ball taken from the hand leaves it.
        """
        if not isinstance(action, TutorAction):
            raise ValueError(f"expected a TutorAction, not {action!r}")
        ball = action.ball
        if action.kind == "remove":
            self._place(ball, None)
        elif action.where == "hand":
            if not self._hand_open_at_pos5():
                raise ValueError("a ball can be put into the hand only while the arm is at "
                                 "POS5 with the hand open")
            self._place(ball, "hand")
        else:
            other = next(b for b in BALLS if b != ball)
            there = self.data.xpos[self._ball_body[other]]
            if np.linalg.norm(there - self._rest[action.where]) < 2 * self.layout.ball_radius:
                raise ValueError(f"{action.where} is taken by the {other} ball")
            self._place(ball, action.where)
        mujoco.mj_forward(self.model, self.data)
        self._obs = None

    def render(self) -> np.ndarray:
        """The scene for people: robot, table, ramp and balls (RGB uint8, 480 x 640)."""
        if self._view is None:
            h, w = self._scene_size
            self._view = mujoco.Renderer(self.model, h, w)
            self._view_opt = mujoco.MjvOption()
            self._view_opt.geomgroup[5] = 1  # the robot meshes the eye cannot see
            _quiet(self._view, shadows=False)
        self._view.update_scene(self.data, "scene", self._view_opt)
        return self._view.render()

    def close(self) -> None:
        """Release the renderers."""
        for r in (self._eye, self._view):
            if r is not None:
                r.close()
        self._eye = self._view = None

    # ------------------------------------------------------------------ staging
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
            if where not in (None, "POS1", "POS3", "POS4", "POS6", "hand"):
                raise ValueError(f"unknown place {where!r} for the {b} ball")
            if where == "hand" and (arm != "POS5" or hand != "open"):
                raise ValueError("a ball rests in the hand only at POS5 with the hand open")
        placed = [w for b, w in balls.items() if w is not None and b != holding]
        if len(placed) != len(set(placed)):
            raise ValueError(f"two balls cannot be at the same place: {balls}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = self._postures[arm]
        d.qpos[self._qadr] = q
        d.ctrl[self._arm_act] = q
        self._arm = _Trajectory(q)
        self._arm_target = arm
        closure = 0.0 if hand == "open" else (CONTACT if holding else 1.0)
        self._set_hand(closure)
        self._hand = _Trajectory(np.array([closure]))
        self._hand_target = hand
        self._holding: str | None = None
        self._grip_checked = hand == "closed"
        self._mode = dict.fromkeys(BALLS, "free")
        for b in BALLS:
            m.eq_active0[self._weld[b]] = 0
            d.eq_active[self._weld[b]] = 0
            m.body_gravcomp[self._ball_body[b]] = 0.0
        mujoco.mj_kinematics(m, d)
        for b in BALLS:
            self._place(b, "held" if b == holding else balls.get(b))
        mujoco.mj_forward(m, d)
        self._obs = None
        return self.observe()

    # ------------------------------------------------------------------ eye
    def eye_image(self) -> np.ndarray:
        """Render the right eye now (RGB uint8, 240 x 320)."""
        if self._eye is None:
            h, w = self.layout.eye_size
            self._eye = mujoco.Renderer(self.model, h, w)
            _quiet(self._eye, shadows=False)
            self._eye_opt = mujoco.MjvOption()
        if self._cull:
            self._cull_arm()
        self._eye.update_scene(self.data, "eye", self._eye_opt)
        return self._eye.render()

    def _prepare_cull(self) -> None:
        """Find the robot meshes the eye can never see, and bound the arm's meshes.

        A static mesh (the locked torso, head, legs, left arm) that has no pixel in an
        eye image of the static scene alone is hidden by the table or out of view in
        every image (the moving parts can only hide more): it goes to geom group 5,
        drawn by :meth:`render` only. The arm's meshes get bounding boxes, tested
        against the eye's view frustum at each image.
        """
        m = self.model
        mesh = m.geom_type == mujoco.mjtGeom.mjGEOM_MESH
        self._group0 = m.geom_group.copy()
        moving = np.array([m.body_rootid[m.geom_bodyid[g]] != 0 for g in range(m.ngeom)])
        static_mesh = np.flatnonzero(mesh & ~moving & (m.geom_group < 3))
        arm_mesh = np.flatnonzero(mesh & moving & (m.geom_group < 3))
        # the static scene alone
        d = mujoco.MjData(m)
        d.qpos[:] = self.data.qpos
        for b in BALLS:
            a = self._ball_qadr[b]
            d.qpos[a:a + 3] = ms.PARK[b]
        mujoco.mj_kinematics(m, d)
        m.geom_group[arm_mesh] = 5
        h, w = self.layout.eye_size
        seg = mujoco.Renderer(m, h, w)
        seg.enable_segmentation_rendering()
        opt = mujoco.MjvOption()
        for g in np.flatnonzero(moving):
            m.geom_group[g] = 5
        seg.update_scene(d, "eye", opt)
        ids = seg.render()
        seg.close()
        seen = set(np.unique(ids[..., 0][ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]).tolist())
        m.geom_group[:] = self._group0
        hidden = [g for g in static_mesh if g not in seen]
        m.geom_group[hidden] = 5
        self._static_hidden = np.array(hidden, int)
        # bounding boxes of the arm's meshes, in their geom frames (8 corners each)
        corners = []
        for g in arm_mesh:
            mid = m.geom_dataid[g]
            v = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            lo, hi = v.min(0), v.max(0)
            corners.append([[(hi if k >> i & 1 else lo)[i] for i in range(3)] for k in range(8)])
        self._arm_mesh = arm_mesh
        self._arm_corners = np.array(corners)  # (n, 8, 3)
        cam = m.camera("eye").id
        mujoco.mj_forward(m, d)  # camera poses come from mj_camlight
        self._cam_pos = d.cam_xpos[cam].copy()
        self._cam_mat = d.cam_xmat[cam].reshape(3, 3).copy()
        tv = np.tan(np.radians(m.cam_fovy[cam]) / 2)
        th = tv * w / h
        # inward frustum planes through the camera, in camera coordinates (it looks -z)
        planes = np.array([[-1, 0, -th], [1, 0, -th], [0, -1, -tv], [0, 1, -tv], [0, 0, -1.0]])
        self._planes = planes / np.linalg.norm(planes, axis=1, keepdims=True)
        self._cull_ready = True

    def _cull_arm(self) -> None:
        """Hide the arm's meshes whose bounding box is wholly outside the eye's view."""
        if not self._cull_ready:
            self._prepare_cull()
        m, d = self.model, self.data
        g = self._arm_mesh
        mats = d.geom_xmat[g].reshape(-1, 3, 3)
        world = d.geom_xpos[g][:, None, :] + np.einsum("nij,nkj->nki", mats, self._arm_corners)
        dist = ((world - self._cam_pos) @ self._cam_mat) @ self._planes.T  # (n, 8, planes)
        outside = (dist < 0).all(axis=1).any(axis=1)
        m.geom_group[g] = np.where(outside, 5, self._group0[g])

    # ------------------------------------------------------------------ control
    def _control(self) -> None:
        # the servos are PD on position with damping on velocity (kp, kv): a set-point
        # of q + (kv/kp) v makes them track the path's velocity too (no lag)
        t = self.data.time
        q, v = self._arm.sample(t)
        self.data.ctrl[self._arm_act] = q + ms.ARM_KV / ms.ARM_KP * v
        c, dc = self._hand.sample(t)
        self.data.ctrl[self._hand_act] = (c[0] + ms.HAND_KV / ms.HAND_KP * dc[0]) * ms.HAND_RANGE
        self._control_hand_and_balls()

    def _closure(self) -> float:
        return float(self.data.qpos[self._hand_qadr[0]] / ms.HAND_RANGE)

    def _control_hand_and_balls(self) -> None:
        d = self.data
        # the closing fingers meet a ball in reach of the palm: they stop, it is held
        if self._hand_target == "closed" and self._holding is None and not self._grip_checked:
            if self._closure() >= CONTACT:
                self._grip_checked = True
                ball = self._ball_in_reach()
                if ball is not None:
                    self._hand.stop_at(np.array([CONTACT]))
                    if self._mode[ball] != "rest":
                        self._weld_on(ball)
                    self._mode[ball] = "held"
                    self._holding = ball
                    if not self._arm.done(d.time):
                        self._plan_arm(d.time)  # a carry under way now needs its lift
        # opening: the fingers let go of the ball once they have opened to RELEASE
        if (self._holding is not None and self._hand_target == "open"
                and self._closure() <= RELEASE):
            self._let_go()
        # a ball lying in the open palm drops when the palm leaves POS5
        for b in BALLS:
            if self._mode[b] == "rest" and not self._palm_holds_rest():
                self._weld_off(b)
                self._mode[b] = "free"

    def _ball_in_reach(self) -> str | None:
        grasp = self.data.site_xpos[self._grasp_site]
        best, dist = None, REACH
        for b in BALLS:
            if self._mode[b] in ("free", "rest"):
                r = float(np.linalg.norm(self.data.xpos[self._ball_body[b]] - grasp))
                if r <= dist:
                    best, dist = b, r
        return best

    def _palm_holds_rest(self) -> bool:
        d = self.data
        normal = -d.xmat[self._hand_body].reshape(3, 3)[:, 1]
        near = np.linalg.norm(d.site_xpos[self._grasp_site] - self._rest["POS5"]) <= PALM_TOL
        return bool(normal[2] >= PALM_UP and near)

    def _hand_open_at_pos5(self) -> bool:
        return (self._hand_target == "open" and self._closure() < 0.05
                and self._holding is None and self._palm_holds_rest())

    def _let_go(self) -> None:
        ball = self._holding
        if ball is None:
            return
        self._holding = None
        if self._palm_holds_rest():
            self._mode[ball] = "rest"
        else:
            self._weld_off(ball)
            self._mode[ball] = "free"

    def _plan_hand(self, t: float, goal: float) -> None:
        now, _ = self._hand.sample(t)
        dur = max(HAND_MIN_DURATION, HAND_STROKE * abs(goal - float(now[0])))
        self._hand.plan(t, [np.array([goal])], [dur])
        self._grip_checked = goal < CONTACT or float(now[0]) >= CONTACT

    def _plan_arm(self, t: float) -> None:
        goal = self._arm_target
        waypoints = []
        if self._holding is not None:
            ball_z = float(self.data.site_xpos[self._grasp_site][2])
            low = self.layout.pos1_ball[2] + 0.03
            q_now, _ = self._arm.sample(t)
            if ball_z < low:
                near = min(LIFT_OF, key=lambda k: np.abs(q_now - self._postures[k]).max())
                waypoints.append(LIFT_OF[near])
            if goal in LIFT_OF and LIFT_OF[goal] not in waypoints[-1:]:
                waypoints.append(LIFT_OF[goal])
        waypoints.append(goal)
        qs = [self._postures[w] for w in waypoints]
        q, _ = self._arm.sample(t)
        durations = []
        lo = ARM_DURATION[0] if len(qs) == 1 else VIA_MIN_DURATION
        for qw in qs:
            span = float(np.degrees(np.abs(qw - q).max()))
            durations.append(float(np.clip(span / ARM_SPEED, lo, ARM_DURATION[1])))
            q = qw
        self._arm.plan(t, qs, durations)

    # ------------------------------------------------------------------ balls
    def _set_ball(self, ball: str, pos) -> None:
        a, v = self._ball_qadr[ball], self._ball_dadr[ball]
        self.data.qpos[a:a + 3] = pos
        self.data.qpos[a + 3:a + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[v:v + 6] = 0.0

    def _weld_on(self, ball: str) -> None:
        """Weld the ball to the hand where it is now, relative to the hand."""
        m, d = self.model, self.data
        h, b = self._hand_body, self._ball_body[ball]
        rh = d.xmat[h].reshape(3, 3)
        rel_pos = rh.T @ (d.xpos[b] - d.xpos[h])
        qh_inv = np.zeros(4)
        mujoco.mju_negQuat(qh_inv, d.xquat[h])
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, qh_inv, d.xquat[b])
        e = self._weld[ball]
        # weld data: anchor (3, in body2), relative pose of body2 in body1 (3 + 4), scale
        m.eq_data[e, 0:3] = 0.0
        m.eq_data[e, 3:6] = rel_pos
        m.eq_data[e, 6:10] = rel_quat
        m.eq_data[e, 10] = 1.0
        d.eq_active[e] = 1

    def _weld_off(self, ball: str) -> None:
        self.data.eq_active[self._weld[ball]] = 0

    def _place(self, ball: str, where: str | None) -> None:
        """Move a ball (a hand action of the tutor, or staging)."""
        if self._holding == ball:
            self._holding = None
            if self._hand_target == "closed":  # the fingers close on what is left
                self._plan_hand(self.data.time, 1.0)
                self._grip_checked = True
        self._weld_off(ball)
        self.model.body_gravcomp[self._ball_body[ball]] = 0.0
        self._mode[ball] = "free"
        if where is None:
            self._set_ball(ball, ms.PARK[ball])
            self.model.body_gravcomp[self._ball_body[ball]] = 1.0
            self._mode[ball] = "out"
        elif where in ("hand", "held"):  # at the grasp point, welded to the hand
            mujoco.mj_kinematics(self.model, self.data)
            self._set_ball(ball, self.data.site_xpos[self._grasp_site])
            mujoco.mj_kinematics(self.model, self.data)
            self._weld_on(ball)
            self._mode[ball] = "rest" if where == "hand" else "held"
            if where == "held":
                self._holding = ball
        else:
            self._set_ball(ball, self._rest[where])

    def _where(self, ball: str, pos: np.ndarray, speed: float) -> str:
        mode = self._mode[ball]
        if mode == "out":
            return "out"
        if mode == "held":
            return "held"
        if mode == "rest":
            return "POS5"
        if speed > REST_SPEED:
            return "rolling"
        for place, tol in PLACE_TOL.items():
            if np.linalg.norm(pos - self._rest[place]) <= tol:
                return place
        return "elsewhere"

    # ------------------------------------------------------------------ parts
    def _set_hand(self, closure: float) -> None:
        d = self.data
        d.qpos[self._hand_qadr] = closure * ms.HAND_RANGE * self._hand_coef
        d.qvel[self._hand_dof] = 0.0
        d.ctrl[self._hand_act] = closure * ms.HAND_RANGE

    def _arm_state(self) -> ArmState:
        d, t = self.data, self.data.time
        q = d.qpos[self._qadr]
        nearest = min(ARM_POSTURES, key=lambda k: float(np.linalg.norm(q - self._postures[k])))
        err = np.degrees(np.abs(q - self._postures[self._arm_target])).max()
        speed = np.degrees(np.abs(d.qvel[self._dadr])).max()
        settled = bool(self._arm.done(t) and err <= SETTLED_DEG and speed <= SETTLED_SPEED)
        return ArmState(nearest=nearest, target=self._arm_target, settled=settled)

    def _hand_state(self) -> HandState:
        t = self.data.time
        speed = abs(float(self.data.qvel[self._hand_dof] / ms.HAND_RANGE))
        if not self._hand.done(t) or speed > HAND_STILL:
            state = "moving"
        else:
            state = "closed" if self._closure() > 0.3 else "open"
        return HandState(state=state, target=self._hand_target, holding=self._holding)


def _quiet(renderer, shadows: bool) -> None:
    """Switch off the costly effects the views do not need (shadows, reflections, sky)."""
    flags = renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
    flags[mujoco.mjtRndFlag.mjRND_FOG] = 0
    flags[mujoco.mjtRndFlag.mjRND_HAZE] = 0
