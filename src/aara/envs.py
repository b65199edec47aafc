"""The simulated iCub at the table as a Gymnasium environment: ``aara/ICubTabletop-v0``.

::

    import gymnasium as gym
    env = gym.make("aara.envs:aara/ICubTabletop-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0, options={"green": "POS1", "blue": None})
    obs, reward, terminated, truncated, info = env.step([0, 1])  # arm POS1, hand closed

(``import aara.envs`` registers the id too; then ``gym.make("aara/ICubTabletop-v0")``.)

- **Observation**, a ``Dict``: ``image`` the right eye (240 x 320 x 3, uint8);
  ``joints`` the 7 right-arm encoders (degrees, shoulder pitch ... wrist yaw) and the
  hand's closure (0 open .. 1 closed), float64; ``abstractions`` the elements of the
  perceptual system P (:mod:`aara.perception`), float64 in [0, 1]: 390 on the paper's
  grid of 16 x 12 cells per hue, ``6 + 2 * cols * rows`` on another
  (``gym.make(..., grid=(32, 24))``: 1542).
- **Action**: ``MultiDiscrete([4, 2])``, one reaction-state per unit in
  ``aara.world.base.UNITS`` order: arm (POS1, POS2, POS5, POS6), hand (open, closed).
  One step is 0.1 s of robot time.
- **Reward**: always 0 and ``terminated`` always False: the normative feedback of the
  paper is a tutor's, outside the world (:mod:`aara.tutor`); the episode is truncated
  after ``max_episode_steps`` (3000 = 5 minutes of robot time).
- ``reset(options=...)`` places the balls: ``{"green": "POS1", "blue": None}`` (the
  default), places ``"POS1"``, ``"POS3"``, ``"POS4"``, ``"hand"`` or ``None``.
- ``info``: ``time``; ``balls`` (each ball's ``position`` and ``where``, one of
  ``aara.world.base.WHERE``); ``arm`` (``nearest``, ``target``, ``settled``); ``hand``
  (``state``, ``target``, ``holding``) — what a person at the table sees.
- ``render_mode="rgb_array"``: :meth:`render` gives the scene view for people
  (480 x 640).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from aara.perception import Grid, Perception, perception_from
from aara.world.base import BALLS, UNITS, SceneState

ENV_ID = "aara/ICubTabletop-v0"
MAX_EPISODE_STEPS = 3000
DEFAULT_LAYOUT: dict[str, str | None] = {"green": "POS1", "blue": None}

#: Encoder bounds of the ``joints`` observation: the URDF joint limits (degrees) with a
#: margin (a joint may pass its limit a little), then the hand closure.
_JOINT_LO = np.array([-105.5, -10.0, -47.0, 5.0, -70.0, -90.0, -30.0, -0.1])
_JOINT_HI = np.array([20.0, 170.8, 90.0, 116.0, 70.0, 35.0, 35.0, 1.1])


class ICubTabletopEnv(gym.Env):
    """The iCub at the table (MuJoCo) with the perceptual system P, as a Gymnasium env.

    Parameters
    ----------
    render_mode : {"rgb_array", None}
        ``"rgb_array"``: :meth:`render` returns the scene view for people.
    world : aara.world.base.Embodiment or None
        The world to wrap (a new simulated iCub if None), e.g. a real iCub's
        (:class:`aara.world.yarp.embodiment.YarpTabletop`).
    perception : aara.perception.Perception or None
        The perceptual system (None: the world's own settings if it has them, as a real
        robot's configuration does, else the default one).
    grid : aara.perception.Grid or (int, int) or None
        The perceptual system's cells per hue, when ``perception`` is None (None: the
        paper's 16 x 12); it must divide the eye's frame (a real camera's too).

    Raises
    ------
    ValueError
        A bad ``render_mode``; ``grid`` with ``perception``; a grid that the eye's frame
        cannot be cut into, or that the world cannot be perceived with (the abstract
        world's painted 16 x 12 cells).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, world=None, perception=None, grid=None):
        if grid is not None and perception is not None:
            raise ValueError("grid: give the grid to the perception, or a grid, not both")
        cells = None if grid is None else Grid.of(grid)  # a bad grid: before a world is built
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} "
                f"or None, not {render_mode!r}"
            )
        self.render_mode = render_mode
        own = world is None
        if world is None:
            from aara.world.mujoco_world import MujocoTabletop

            world = MujocoTabletop()
        self.world = world
        try:
            if perception is None:  # a real robot's world says how to see (aara.world.yarp)
                settings = getattr(world, "perception_settings", None)
                kw = {} if cells is None else {"grid": cells}
                perception = perception_from({**settings(), **kw}) if settings else Perception(**kw)
            self.perception = perception
            # a real camera's size (aara.world.yarp), else the simulated eye's
            h, w = getattr(world, "eye_size", None) or world.layout.eye_size
            check = getattr(perception, "check_world", None)
            if callable(check):  # a grid the eye's frame or the world does not take
                check(world)
        except BaseException:
            if own:
                world.close()
            raise
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "joints": spaces.Box(_JOINT_LO, _JOINT_HI, dtype=np.float64),
                "abstractions": spaces.Box(0.0, 1.0, (perception.n_elements,), np.float64),
            }
        )
        self._units = list(UNITS)
        self.action_space = spaces.MultiDiscrete([len(UNITS[u]) for u in self._units])

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode; ``options`` places the balls (see the module docstring)."""
        super().reset(seed=seed)
        layout = dict(DEFAULT_LAYOUT if options is None else options)
        unknown = set(layout) - set(BALLS)
        if unknown:
            raise ValueError(
                f"unknown option(s) {sorted(unknown)}: the options are the balls "
                f"{BALLS} and where they start"
            )
        obs = self.world.reset(seed=seed, layout=layout)
        return self._obs(obs), self._info(self.world.scene())

    def step(self, action) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Set the arm's and the hand's reaction-states, run 0.1 s of robot time."""
        a = np.asarray(action).reshape(-1)
        if a.shape != (len(self._units),) or not self.action_space.contains(a.astype(np.int64)):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self.world.act({u: UNITS[u][int(i)] for u, i in zip(self._units, a, strict=True)})
        obs = self.world.advance()
        return self._obs(obs), 0.0, False, False, self._info(self.world.scene())

    def render(self) -> np.ndarray | None:
        """The scene view for people (``render_mode="rgb_array"``), else None."""
        if self.render_mode == "rgb_array":
            return self.world.render()
        return None

    def close(self) -> None:
        """Release the world's renderers."""
        self.world.close()

    def _obs(self, obs) -> dict[str, np.ndarray]:
        return {
            "image": obs.image,
            "joints": np.concatenate([obs.arm, np.mean(obs.hand, keepdims=True)]).astype(
                np.float64
            ),
            "abstractions": self.perception(obs),
        }

    @staticmethod
    def _info(scene: SceneState) -> dict[str, Any]:
        return {
            "time": scene.time,
            "balls": {
                b: {"position": s.position, "where": s.where} for b, s in scene.balls.items()
            },
            "arm": {
                "nearest": scene.arm.nearest,
                "target": scene.arm.target,
                "settled": scene.arm.settled,
            },
            "hand": {
                "state": scene.hand.state,
                "target": scene.hand.target,
                "holding": scene.hand.holding,
            },
        }


def register_envs() -> None:
    """Register ``aara/ICubTabletop-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID, entry_point="aara.envs:ICubTabletopEnv", max_episode_steps=MAX_EPISODE_STEPS
        )


register_envs()
