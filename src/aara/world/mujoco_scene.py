"""Build the MuJoCo model of the iCub at the table (docs/design.md §2).

The robot is the official iCub URDF (``iCubGazeboV2_5``) of the ``icub-models`` wheel,
loaded unmodified from the installed package (CC-BY-SA-4.0, © the iCub developers):
its ``package://iCub/`` mesh paths are pointed at the wheel's ``share`` directory when
the model is built. On top of it this module adds the table, the ramp, the two balls,
the right-eye camera, a hand that can close, the actuators and the grasp constraints.

What is changed in the robot, and why:

- Only the 7 right-arm joints are kept; every other joint is removed, so those links
  are rigid in their zero pose, except the neck, which is locked at ``NECK_DEG`` (the
  eye looks down at the workspace, as the real iCub's would).
- All robot geometry is visual only (no contacts): the arm cannot knock the balls, and
  the physics stays cheap. The arm links carry gravity compensation.
- The URDF's hand is one rigid mesh (an open hand, no finger joints). It is kept in
  the model but hidden (geom group 3), and drawn instead by a primitive hand of the same
  size with one closure joint ``r_hand_closure`` (0 open .. 1 closed, normalised): the
  finger rows and the thumb are coupled to it by joint equalities, so the eye sees a
  hand that opens and closes.
- The URDF has no eye link: the camera ``eye`` is fixed to the head at the measured pose
  of ``docs/design.md`` §2 (right eye, 320 x 240, fovy 60°).

Frame: the iCub's root frame (forward −x, right +y, up +z), metres.

Rendering is headless: ``MUJOCO_GL`` is set to ``egl`` (with ``os.environ.setdefault``,
so a value you set yourself wins) before :mod:`mujoco` is imported. MuJoCo reads it once,
at import: if your program imported ``mujoco`` before :mod:`aara.world`, set
``MUJOCO_GL=egl`` in the environment yourself.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # also done by aara.world's __init__

import mujoco  # after MUJOCO_GL is set
import numpy as np

#: The iCub model used (a robot name of ``icub_models.get_robot_names()``).
ICUB_ROBOT = "iCubGazeboV2_5"

#: The 7 right-arm joints, in encoder order (shoulder pitch, roll, yaw, elbow, wrist
#: prosup, pitch, yaw).
ARM_JOINTS: tuple[str, ...] = (
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_prosup",
    "r_wrist_pitch",
    "r_wrist_yaw",
)
#: The bodies that carry the arm joints (the links from the shoulder to the hand carry
#: gravity compensation, as the real arm's controller does).
ARM_BODIES: tuple[str, ...] = (
    "r_shoulder_1",
    "r_shoulder_2",
    "r_shoulder_3",
    "r_elbow_1",
    "r_forearm",
    "r_wrist_1",
    "r_hand",
)
#: Position servo gains (N·m/rad, N·m·s/rad) of the arm joints and of the hand closure.
ARM_KP, ARM_KV = 60.0, 6.0
HAND_KP, HAND_KV = 5.0, 0.2
#: The locked neck (degrees): the eye's fixed gaze down at the table, to the right.
NECK_DEG: dict[str, float] = {"neck_pitch": -35.0, "neck_roll": 0.0, "neck_yaw": -15.0}

#: The hand closure joint (hinge of the proximal finger row), its full range (rad).
HAND_JOINT = "r_hand_closure"
HAND_RANGE = np.radians(85.0)
#: Angles at full closure of the coupled joints, as multiples of the closure joint's.
HAND_COUPLING: dict[str, float] = {
    "r_finger_mid": 95.0 / 85.0,
    "r_finger_dist": 70.0 / 85.0,
    "r_thumb_base": 70.0 / 85.0,
    "r_thumb_tip": 60.0 / 85.0,
}

#: Palm point and palm normal in the ``r_hand`` frame (the normal points out of the
#: palm, toward a grasped ball; the fingers point along −x). Measured on the URDF mesh
#: and consistent with the postures of ``docs/design.md`` §2.
PALM_POINT = np.array([-0.065, 0.005, 0.030])
PALM_NORMAL = np.array([0.0, -1.0, 0.0])
#: A grasped ball's centre lies this far from the palm point along the palm normal.
GRASP_OFFSET = 0.038

BALL_COLOURS: dict[str, tuple[float, float, float, float]] = {
    "green": (0.10, 0.72, 0.16, 1.0),
    "blue": (0.10, 0.24, 0.90, 1.0),
}
#: Where a ball taken off the table waits: far away, above the floor (a plane collides
#: as a half-space: a ball below it would be thrown up), outside every view.
PARK: dict[str, tuple[float, float, float]] = {
    "green": (40.0, 0.0, 1.0),
    "blue": (40.0, 1.0, 1.0),
}


@dataclass(frozen=True)
class HandShape:
    """The primitive hand's finger and thumb sizes (m; ``docs/design.md`` §2).

    The default is the hand of every run so far. A variant may give longer fingers or a
    longer, wider thumb (:data:`SCENES`): the palm, the grasp point and the closure
    joints stay where they are, so the postures and the grasp are unchanged.
    """

    #: Lengths of the proximal, middle and distal finger rows.
    finger_lengths: tuple[float, float, float] = (0.025, 0.021, 0.017)
    #: Half-width of a finger segment.
    finger_radius: float = 0.0068
    #: Lengths of the thumb's base and tip segments.
    thumb_lengths: tuple[float, float] = (0.024, 0.022)
    #: Half-widths of the thumb's base and tip segments (their half-thickness is
    #: ``thumb_thickness``).
    thumb_widths: tuple[float, float] = (0.0078, 0.0078)
    thumb_thickness: float = 0.0075


DEFAULT_HAND = HandShape()


@dataclass(frozen=True)
class TableLayout:
    """The geometry of the table, the ramp, the balls and the eye (``docs/design.md`` §2).

    All lengths in metres, angles in degrees, in the iCub's root frame.
    """

    table_pos: tuple[float, float, float] = (-0.33, 0.0, -0.04)
    table_half: tuple[float, float, float] = (0.25, 0.45, 0.02)
    #: Centre of the ramp's high-end edge, on the rolling surface.
    ramp_high: tuple[float, float, float] = (-0.35, 0.20, 0.035)
    ramp_length: float = 0.22
    ramp_width: float = 0.075  # inner width of the channel, between the rails
    ramp_slope: float = 10.0  # downhill toward −y
    ramp_tilt: float = 3.0  # sideways, the robot-side (+x) rail lower
    ramp_thickness: float = 0.010
    rail_height: float = 0.020
    rail_thickness: float = 0.008
    stop_thickness: float = 0.010
    stop_height: float = 0.035
    ball_radius: float = 0.03
    ball_mass: float = 0.05
    #: POS1: the ball's centre on the table in front of the robot (the grasp spot).
    pos1_ball: tuple[float, float, float] = (-0.235, 0.060, 0.010)
    #: POS6: the ball's centre on the table to the robot's right.
    pos6_ball: tuple[float, float, float] = (-0.22, 0.26, 0.010)
    #: The right eye: world position and MuJoCo ``xyaxes`` (camera x right, y up; it
    #: looks along −z) at the locked neck, and the vertical field of view.
    eye_pos: tuple[float, float, float] = (-0.1068, 0.0512, 0.2880)
    eye_xyaxes: tuple[float, ...] = (0.2120, 0.9659, 0.1485, -0.7799, 0.0757, 0.6214)
    eye_fovy: float = 60.0
    eye_size: tuple[int, int] = (240, 320)  # height, width
    floor_z: float = -0.60
    #: The hand's finger and thumb sizes.
    hand: HandShape = DEFAULT_HAND
    neck_deg: dict[str, float] = field(default_factory=lambda: dict(NECK_DEG))

    def ramp_rotation(self) -> np.ndarray:
        """Rotation of the ramp frame (x across, y uphill, z the surface normal)."""
        return _rot_x(np.radians(self.ramp_slope)) @ _rot_y(np.radians(self.ramp_tilt))

    def ramp_point(self, local: tuple[float, float, float] | np.ndarray) -> np.ndarray:
        """World position of a point given in the ramp frame (origin at ``ramp_high``)."""
        return np.asarray(self.ramp_high) + self.ramp_rotation() @ np.asarray(local, float)


DEFAULT_LAYOUT = TableLayout()

#: The broader thumb of the ``"hidden-carry"`` scene (half-widths of its two segments, m).
BROAD_THUMB = HandShape(thumb_widths=(0.015, 0.015))

#: The named scenes of the MuJoCo world (``MujocoTabletop(scene=NAME)``, ``aara demo
#: --scene NAME``), each a complete layout:
#:
#: - ``"default"``: the scene of every run so far (:data:`DEFAULT_LAYOUT`).
#: - ``"hidden-carry"``: the same table, eye and postures, with a broader thumb (30 mm
#:   across instead of 15.6 mm). The paper's iCub hand "partially obscured the ball from
#:   vision"; our primitive hand shows the eye the carried ball through the gap between
#:   the thumb and the palm, and in the lift from POS1 the ball lights cells of the ball
#:   resting at POS1 (``g67`` at 0.70, ``g68`` at 0.43 on the default scene, against
#:   α = 0.3). With the broad thumb no such cell reaches 0.25 along the carries to POS2,
#:   POS5 and POS6. The fingers are not changed (out of the eye's view in the carry:
#:   longer ones changed nothing), nor the lift's path or the eye (every lift direction
#:   tried, and turning the palm toward the eye within the arm's reach, still showed the
#:   ball on the POS1 cells). The held ball at POS2 stays on its cells (``g99`` 0.89,
#:   ``g111`` 0.56), and ``aara situations`` passes. See ``docs/design.md`` §2.
SCENES: dict[str, TableLayout] = {
    "default": DEFAULT_LAYOUT,
    "hidden-carry": replace(DEFAULT_LAYOUT, hand=BROAD_THUMB),
}


def scene_layout(name: str) -> TableLayout:
    """The layout of a named scene of :data:`SCENES`.

    Raises
    ------
    ValueError
        ``name`` is not one of :data:`SCENES`.
    """
    if not isinstance(name, str) or name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; expected one of {tuple(SCENES)}")
    return SCENES[name]


def scene_name(layout: TableLayout) -> str | None:
    """The name of ``layout`` in :data:`SCENES`, None if it is none of them."""
    return next((k for k, v in SCENES.items() if v == layout), None)


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _mat2quat(mat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).ravel())
    return q


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, np.asarray(a, float), np.asarray(b, float))
    return q


def _axis_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), angle)
    return q


def icub_share_dir() -> Path:
    """The ``share`` directory of the installed ``icub-models`` (it holds ``iCub/meshes``)."""
    import icub_models

    urdf = Path(str(icub_models.get_model_file(ICUB_ROBOT)))
    # <share>/iCub/robots/<robot>/model.urdf
    return urdf.parents[3]


def icub_urdf_text() -> str:
    """The official URDF with ``package://iCub/`` pointed at the installed meshes."""
    import icub_models

    urdf = Path(str(icub_models.get_model_file(ICUB_ROBOT)))
    return urdf.read_text().replace("package://iCub/", f"{icub_share_dir()}/iCub/")


def _lock_joint(spec: mujoco.MjSpec, joint: mujoco.MjsJoint, angle: float) -> None:
    """Remove a hinge, leaving its body rigidly rotated by ``angle`` about the hinge."""
    body = joint.parent
    axis = np.asarray(joint.axis, float)
    pos = np.asarray(joint.pos, float)
    q_rot = _axis_quat(axis, angle)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, q_rot)
    bquat = np.asarray(body.quat, float)
    bmat = np.zeros(9)
    mujoco.mju_quat2Mat(bmat, bquat)
    # the body frame turns about the joint's point (given in the body frame)
    body.pos = np.asarray(body.pos, float) + bmat.reshape(3, 3) @ (pos - rot.reshape(3, 3) @ pos)
    body.quat = _quat_mul(bquat, q_rot)
    spec.delete(joint)


def _add_box(body: mujoco.MjsBody, name: str, pos, half, rgba, quat=None, collide=True):
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.pos = np.asarray(pos, float)
    g.size = np.asarray(half, float)
    if quat is not None:
        g.quat = np.asarray(quat, float)
    g.rgba = rgba
    if not collide:
        g.contype = 0
        g.conaffinity = 0
    return g


def _visual_segment(body: mujoco.MjsBody, a, b, half_w: float, half_h: float, rgba) -> None:
    """A finger segment from ``a`` to ``b`` (along x or z of the body), as a box.

    Boxes rather than capsules: software rendering draws a box several times faster.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    axis = int(np.argmax(np.abs(b - a)))
    half = np.full(3, half_w)
    half[axis] = abs(b[axis] - a[axis]) / 2 + half_w * 0.6
    half[1] = half_h
    g = body.add_geom()
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.pos = (a + b) / 2
    g.size = half
    g.rgba = rgba
    g.contype = 0
    g.conaffinity = 0
    g.density = 300.0


def _add_hand(spec: mujoco.MjSpec, shape: HandShape = DEFAULT_HAND) -> None:
    """The primitive hand on ``r_hand``: palm, 4 fingers of 3 rows, a thumb of 2."""
    hand = spec.body("r_hand")
    for g in hand.geoms:  # the official rigid hand mesh: kept, hidden (group 3)
        g.group = 3
        g.contype = 0
        g.conaffinity = 0
    skin = (0.82, 0.82, 0.80, 1.0)
    dark = (0.55, 0.55, 0.55, 1.0)
    _add_box(hand, "palm", (-0.046, 0.004, 0.025), (0.034, 0.010, 0.031), skin, collide=False)
    site = hand.add_site()
    site.name = "palm"
    site.pos = PALM_POINT
    site = hand.add_site()
    site.name = "grasp"
    site.pos = PALM_POINT + GRASP_OFFSET * PALM_NORMAL
    site.size = np.array([0.005, 0.0, 0.0])
    site.rgba = (1.0, 0.0, 1.0, 0.0)

    zs = (0.0015, 0.0170, 0.0325, 0.0480)
    lengths = shape.finger_lengths
    radius = shape.finger_radius
    knuckle = np.array([-0.080, 0.004, 0.0])
    parent = hand
    names = (HAND_JOINT, "r_finger_mid", "r_finger_dist")
    for row, (length, jname) in enumerate(zip(lengths, names, strict=True)):
        b = parent.add_body()
        b.name = f"r_finger_row{row + 1}"
        b.pos = knuckle if row == 0 else np.array([-lengths[row - 1], 0.0, 0.0])
        b.gravcomp = 1.0
        j = b.add_joint()
        j.name = jname
        j.type = mujoco.mjtJoint.mjJNT_HINGE
        j.axis = np.array([0.0, 0.0, 1.0])  # + curls the fingers toward the palm (−y)
        j.range = np.array([-0.05, HAND_RANGE * HAND_COUPLING.get(jname, 1.0) + 0.05])
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.armature = 0.002 if row == 0 else 0.0005
        for z in zs:
            _visual_segment(
                b, (0.0, 0.0, z), (-length, 0.0, z), radius, radius * 0.9, skin if row else dark
            )
        parent = b
    # thumb: at the palm's +z edge, sticking out along +z; it curls toward the palm (−y)
    parent = hand
    tlen = shape.thumb_lengths
    for k, jname in enumerate(("r_thumb_base", "r_thumb_tip")):
        b = parent.add_body()
        b.name = f"r_thumb{k + 1}"
        b.pos = np.array([-0.035, 0.0, 0.056]) if k == 0 else np.array([-0.006, 0.0, tlen[0]])
        b.gravcomp = 1.0
        j = b.add_joint()
        j.name = jname
        j.type = mujoco.mjtJoint.mjJNT_HINGE
        j.axis = np.array([1.0, 0.0, 0.0])  # + turns +z toward −y
        j.range = np.array([-0.05, HAND_RANGE * HAND_COUPLING[jname] + 0.05])
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.armature = 0.0005
        _visual_segment(
            b,
            (0.0, 0.0, 0.0),
            (0.0, 0.0, tlen[k]),
            shape.thumb_widths[k],
            shape.thumb_thickness,
            skin,
        )
        parent = b
    for jname, coef in HAND_COUPLING.items():
        e = spec.add_equality()
        e.name = f"couple_{jname}"
        e.type = mujoco.mjtEq.mjEQ_JOINT
        e.name1 = jname
        e.name2 = HAND_JOINT
        e.data = np.array([0.0, coef, *([0.0] * 10)])
        e.solref = np.array([0.005, 1.0])
    del dark


def _add_table_and_ramp(spec: mujoco.MjSpec, lay: TableLayout) -> None:
    world = spec.worldbody
    wood = (0.62, 0.46, 0.30, 1.0)
    ramp_col = (0.86, 0.84, 0.78, 1.0)
    rail_col = (0.70, 0.55, 0.40, 1.0)
    table = _add_box(world, "table", lay.table_pos, lay.table_half, wood)
    # some rolling resistance (a cloth on the table): a dropped ball stops on the table
    table.condim = 6
    table.priority = 2
    table.friction = np.array([0.9, 0.005, 0.005])
    # table legs (visual)
    tx, ty, tz = lay.table_pos
    hx, hy, hz = lay.table_half
    leg_h = (tz - hz - lay.floor_z) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            _add_box(
                world,
                "",
                (tx + sx * (hx - 0.03), ty + sy * (hy - 0.03), lay.floor_z + leg_h),
                (0.02, 0.02, leg_h),
                wood,
                collide=False,
            )
    floor = world.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = np.array([3.0, 3.0, 0.1])
    floor.pos = np.array([0.0, 0.0, lay.floor_z])
    floor.rgba = (0.42, 0.42, 0.44, 1.0)
    # a carpet: a ball that falls off the table stops rolling soon
    floor.condim = 6
    floor.priority = 2
    floor.friction = np.array([1.0, 0.02, 0.02])

    rot = lay.ramp_rotation()
    quat = _mat2quat(rot)
    L, W, t = lay.ramp_length, lay.ramp_width, lay.ramp_thickness
    rt, rh = lay.rail_thickness, lay.rail_height

    def put(name, local, half, rgba):
        _add_box(world, name, lay.ramp_point(local), half, rgba, quat=quat)

    put("ramp", (0.0, -L / 2, -t / 2), (W / 2 + rt, L / 2, t / 2), ramp_col)
    for side in (-1, 1):
        put(
            f"rail_{'robot' if side > 0 else 'far'}",
            (side * (W / 2 + rt / 2), -L / 2, rh / 2),
            (rt / 2, L / 2, rh / 2),
            rail_col,
        )
    st, sh = lay.stop_thickness, lay.stop_height
    put("end_stop", (0.0, -L - st / 2, sh / 2 - t), (W / 2 + rt, st / 2, sh / 2), rail_col)
    # a support block under the high end, down to the table top (looks held up)
    top = lay.table_pos[2] + lay.table_half[2]
    under = lay.ramp_point((0.0, -0.02, -t))
    h = (under[2] - top) / 2
    _add_box(
        world,
        "ramp_support",
        (under[0], under[1], top + h),
        (W / 2 + rt, 0.02, h),
        rail_col,
        collide=False,
    )


def _add_balls(spec: mujoco.MjSpec, lay: TableLayout) -> None:
    for name, rgba in BALL_COLOURS.items():
        mat = spec.add_material()
        mat.name = f"mat_{name}"
        mat.rgba = rgba
        mat.specular = 0.15
        mat.shininess = 0.2
        b = spec.worldbody.add_body()
        b.name = f"ball_{name}"
        b.pos = np.asarray(PARK[name], float)
        j = b.add_freejoint()
        j.name = f"ball_{name}"
        g = b.add_geom()
        g.name = f"ball_{name}"
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
        g.size = np.array([lay.ball_radius, 0.0, 0.0])
        g.mass = lay.ball_mass
        g.material = f"mat_{name}"
        g.condim = 6
        g.friction = np.array([0.8, 0.002, 0.0002])
        g.priority = 1
        # the grasp (and the rest in the open palm at POS5): a weld to the hand, off
        # until the world switches it on with the relative pose of the moment
        e = spec.add_equality()
        e.name = f"grasp_{name}"
        e.type = mujoco.mjtEq.mjEQ_WELD
        e.objtype = mujoco.mjtObj.mjOBJ_BODY
        e.name1 = "r_hand"
        e.name2 = f"ball_{name}"
        e.active = False
        e.solref = np.array([0.01, 1.0])


def _add_actuators(spec: mujoco.MjSpec) -> None:
    for j in ARM_JOINTS:
        a = spec.add_actuator()
        a.name = j
        a.target = j
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=ARM_KP, kv=ARM_KV)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    a = spec.add_actuator()
    a.name = HAND_JOINT
    a.target = HAND_JOINT
    a.trntype = mujoco.mjtTrn.mjTRN_JOINT
    a.set_to_position(kp=HAND_KP, kv=HAND_KV)


def _add_views(spec: mujoco.MjSpec, lay: TableLayout, head_pos, head_mat) -> None:
    # the eye on the head, at the measured world pose
    x = np.asarray(lay.eye_xyaxes[:3], float)
    y = np.asarray(lay.eye_xyaxes[3:], float)
    x /= np.linalg.norm(x)
    y -= x * (x @ y)
    y /= np.linalg.norm(y)
    cam_mat = np.column_stack([x, y, np.cross(x, y)])
    head = spec.body("head")
    cam = head.add_camera()
    cam.name = "eye"
    cam.pos = head_mat.T @ (np.asarray(lay.eye_pos, float) - head_pos)
    cam.quat = _mat2quat(head_mat.T @ cam_mat)
    cam.fovy = lay.eye_fovy
    # the view for people: from across the table, to the robot's left, above
    scene = spec.worldbody.add_camera()
    scene.name = "scene"
    eye = np.array([-0.98, -0.55, 0.58])
    target = np.array([-0.19, 0.07, 0.10])
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    scene.pos = eye
    scene.quat = _mat2quat(np.column_stack([right, up, -fwd]))
    scene.fovy = 42.0
    light = spec.worldbody.add_light()
    light.name = "sun"
    light.pos = np.array([-0.3, 0.2, 1.5])
    light.dir = np.array([0.1, -0.1, -1.0])
    light.castshadow = False
    light.diffuse = np.array([0.55, 0.55, 0.55])
    light.ambient = np.array([0.15, 0.15, 0.15])


def build_spec(layout: TableLayout = DEFAULT_LAYOUT) -> mujoco.MjSpec:
    """The complete scene as an :class:`mujoco.MjSpec` (not yet compiled).

    Parameters
    ----------
    layout : TableLayout
        The geometry of the table, ramp, balls and eye.

    Returns
    -------
    mujoco.MjSpec
        Robot (right arm and hand actuated, the rest locked), table, ramp, balls,
        cameras ``eye`` and ``scene``, actuators (one per arm joint, one for the hand)
        and the grasp welds ``grasp_green``/``grasp_blue`` (inactive).
    """
    spec = mujoco.MjSpec.from_string(icub_urdf_text())
    spec.modelname = "aara_icub_tabletop"
    # the robot becomes visual only below: keep its geoms (the URDF default drops them)
    spec.compiler.discardvisual = False
    keep = set(ARM_JOINTS)
    for j in list(spec.joints):
        if j.name in keep:
            j.armature = 0.05
            continue
        _lock_joint(spec, j, np.radians(layout.neck_deg.get(j.name, 0.0)))
    _gravcomp_subtree(spec.body(ARM_BODIES[0]))
    for g in spec.geoms:  # the robot is visual only
        g.contype = 0
        g.conaffinity = 0
    opt = spec.option
    opt.timestep = 0.002
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    # the scene's size for the viewers (near clip = 0.01 x extent): the table, not
    # the parked balls far away
    spec.stat.extent = 1.0
    spec.stat.center = np.array([-0.2, 0.05, 0.0])
    vis = spec.visual
    vis.quality.shadowsize = 0
    vis.quality.offsamples = 0
    vis.global_.offwidth = 640
    vis.global_.offheight = 480
    vis.headlight.ambient = np.array([0.35, 0.35, 0.35])
    vis.headlight.diffuse = np.array([0.45, 0.45, 0.45])
    vis.headlight.specular = np.array([0.1, 0.1, 0.1])
    _add_hand(spec, layout.hand)
    _add_table_and_ramp(spec, layout)
    _add_balls(spec, layout)
    _add_actuators(spec)
    head_pos, head_mat = _spec_world_pose(spec, "head")  # with the neck locked
    _add_views(spec, layout, head_pos, head_mat)
    return spec


def _gravcomp_subtree(body: mujoco.MjsBody) -> None:
    """Gravity compensation for a body and everything it carries (the arm's links)."""
    body.gravcomp = 1.0
    for child in body.bodies:
        _gravcomp_subtree(child)


def _spec_world_pose(spec: mujoco.MjSpec, name: str) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a jointless chain's body, from the spec's body frames."""
    chain = []
    body = spec.body(name)
    while body is not None and body.name != "world":
        chain.append(body)
        body = body.parent
    pos = np.zeros(3)
    mat = np.eye(3)
    for b in reversed(chain):
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, np.asarray(b.quat, float))
        pos = pos + mat @ np.asarray(b.pos, float)
        mat = mat @ r.reshape(3, 3)
    return pos, mat


def build_model(layout: TableLayout = DEFAULT_LAYOUT) -> mujoco.MjModel:
    """Compile the scene of :func:`build_spec` into an :class:`mujoco.MjModel`."""
    return build_spec(layout).compile()
