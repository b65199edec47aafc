"""The worlds the model acts in: the embodiment interface and its implementations.

- :mod:`aara.world.base`: the interface (:class:`~aara.world.base.Embodiment`) any
  world implements, simulator or real robot, and what it exchanges.
- :mod:`aara.world.mujoco_world`: the simulated iCub at the table (MuJoCo, the official
  iCub model): :class:`~aara.world.mujoco_world.MujocoTabletop`, the default world.
- :mod:`aara.world.abstract`: a fast stand-in table without physics or images.
- :mod:`aara.world.postures`: the arm's postures, solved by inverse kinematics.

What the eye sees in each situation of the tutor's table, and the README's pictures,
are tools over the world and the perceptual system: :mod:`aara.survey`.

Importing this package does not import MuJoCo. It sets ``MUJOCO_GL=egl`` (headless
rendering, with :func:`os.environ.setdefault`, so a value you set wins) because MuJoCo
chooses its OpenGL back end once, when it is first imported: import :mod:`aara.world`
before anything imports ``mujoco``, or set ``MUJOCO_GL`` yourself.
"""

from __future__ import annotations

import os
import sys
import warnings

if "mujoco" in sys.modules and "MUJOCO_GL" not in os.environ:
    warnings.warn(
        "mujoco was imported before aara.world could set MUJOCO_GL=egl: headless rendering "
        "may fail ('an OpenGL platform library has not been loaded'). Import aara.world "
        "first, or set MUJOCO_GL=egl in the environment.",
        RuntimeWarning,
        stacklevel=2,
    )
os.environ.setdefault("MUJOCO_GL", "egl")

from aara.world.base import (
    ARM_POSTURES,
    BALLS,
    DT,
    HAND_STATES,
    PLACES,
    UNITS,
    WHERE,
    ArmState,
    BallState,
    Embodiment,
    HandState,
    Observation,
    SceneState,
    TutorAction,
    WorldInfo,
)

__all__ = [
    "ARM_POSTURES",
    "BALLS",
    "DT",
    "HAND_STATES",
    "PLACES",
    "REAL_WORLDS",
    "UNITS",
    "WHERE",
    "WORLDS",
    "ArmState",
    "BallState",
    "Embodiment",
    "HandState",
    "MujocoTabletop",
    "Observation",
    "SceneState",
    "TutorAction",
    "WorldInfo",
    "make_world",
]

#: The embedded worlds by name, for every command and page that offers a choice.
WORLDS: tuple[str, ...] = ("mujoco", "abstract", "fast")
#: The real robot over YARP (:mod:`aara.world.yarp`): only a person can teach it (its
#: table does not report the balls), so it is not one of ``WORLDS``.
REAL_WORLDS: tuple[str, ...] = ("yarp",)


def make_world(name: str, **mujoco_options: object) -> Embodiment:
    """An embedded world by name: ``"mujoco"`` (the simulated iCub; default),
    ``"abstract"`` (the fast symbolic stand-in of the same table) or ``"yarp"`` (the iCub
    or iCub_SIM over YARP, :class:`~aara.world.yarp.embodiment.YarpTabletop`).

    ``mujoco_options`` go to :class:`~aara.world.mujoco.tabletop.MujocoTabletop` (e.g.
    ``scene_size``), or to :class:`~aara.world.yarp.embodiment.YarpTabletop` (``robot``,
    ``config``, ``dry_run``, ``confirm``; ``scene_size`` is ignored there).

    Raises
    ------
    ValueError
        An unknown name.
    """
    if name == "mujoco":
        from aara.world.mujoco_world import MujocoTabletop

        return MujocoTabletop(**mujoco_options)  # type: ignore[arg-type]
    if name == "abstract":
        from aara.world.abstract import AbstractTabletop

        return AbstractTabletop()
    if name == "fast":  # the abstract table's rules with MuJoCo's eye and timings
        from aara.world.fast import FastTabletop

        return FastTabletop()
    if name == "yarp":  # imports yarp only now
        from aara.world.yarp.embodiment import YarpTabletop

        options = {k: v for k, v in mujoco_options.items() if k != "scene_size"}
        return YarpTabletop(**options)  # type: ignore[arg-type]
    raise ValueError(f"unknown world {name!r}; expected one of {WORLDS + REAL_WORLDS}")


def __getattr__(name: str):
    if name == "MujocoTabletop":  # imported on first use: it loads MuJoCo
        from aara.world.mujoco_world import MujocoTabletop

        return MujocoTabletop
    raise AttributeError(f"module 'aara.world' has no attribute {name!r}")
