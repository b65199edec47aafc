"""The embodiment interface: what any world (simulator or real iCub) offers.

The world knows nothing of the model: it takes one reaction-state per unit and gives
observations (the right eye's image and the joint encoders). It also offers what a
person at the table sees (:class:`SceneState`) and the tutor's own hand actions on the
balls (:class:`TutorAction`). See ``docs/design.md`` §2 and §4.

One world time-step is ``DT`` = 0.1 s of robot time (docs/design.md §1, "the model clock").

A minimal loop::

    world.reset(seed=0, layout={"green": "POS1", "blue": None})
    while ...:
        obs = world.observe()
        reactions = model.step(perception(obs.image, obs.hand), nps)
        world.act(reactions)
        world.advance()
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

#: Robot time of one world time-step, in seconds (docs/design.md §1).
DT = 0.1

#: The arm's reaction-states: postures that put the hand at these positions (docs/design.md §2).
ARM_POSTURES: tuple[str, ...] = ("POS1", "POS2", "POS5", "POS6")
#: The hand's reaction-states.
HAND_STATES: tuple[str, ...] = ("open", "closed")
#: The units of the paper's demonstration instance ΘD, in the model's order.
UNITS: dict[str, list[str]] = {"arm": list(ARM_POSTURES), "hand": list(HAND_STATES)}

BALLS: tuple[str, ...] = ("green", "blue")
#: Named places on the table (docs/design.md §2).
PLACES: tuple[str, ...] = ("POS1", "POS2", "POS3", "POS4", "POS5", "POS6")
#: Where a ball can be, as a person at the table would say it.
#: ``"POS5"`` is a ball resting in the open hand at POS5 (given by the tutor);
#: ``"held"`` is a ball grasped by the closed hand; ``"rolling"`` a ball in motion that
#: is not held; ``"out"`` a ball taken off the table by the tutor; ``"elsewhere"`` a
#: ball at rest somewhere that is none of the named places (dropped on the table).
WHERE: tuple[str, ...] = (*PLACES, "held", "rolling", "out", "elsewhere")
#: Where the tutor can put a ball (:class:`TutorAction`): on the table at POS1, on the ramp
#: at POS3, on the table at POS6, or into the open hand at POS5 (``"hand"``).
PUT_PLACES: tuple[str, ...] = ("POS1", "POS3", "POS6", "hand")
#: Where a ball is when the world cannot tell: a real table reports no ball positions
#: (:mod:`aara.world.yarp`; its balls have this ``where`` and NaN position and speed).
#: Not one of ``WHERE``: the scripted tutor, which reads the balls, cannot teach there.
UNKNOWN = "unknown"

Where = str
BallName = Literal["green", "blue"]


@dataclass(frozen=True)
class Observation:
    """What the robot's sensors give at one instant.

    Attributes
    ----------
    time : float
        Robot time in seconds since reset.
    image : numpy.ndarray
        Right-eye RGB image, shape (240, 320, 3), dtype uint8 (a real camera may give
        another size; perception accepts any HxWx3 uint8 frame).
    arm : numpy.ndarray
        The 7 right-arm joint encoders in degrees (shoulder pitch, roll, yaw, elbow,
        wrist prosup, pitch, yaw).
    hand : numpy.ndarray
        The hand's closure encoders, each normalised to [0, 1] (0 open, 1 fully closed
        on nothing). The simulator has one; a real iCub hand has several.
    hand_velocity : numpy.ndarray
        Time derivative of ``hand`` (1/s), same shape; perception uses it to tell a hand
        that has *finished* closing from one still moving (docs/design.md §3).
    """

    time: float
    image: np.ndarray
    arm: np.ndarray
    hand: np.ndarray
    hand_velocity: np.ndarray


@dataclass(frozen=True)
class BallState:
    """One ball as a person at the table sees it."""

    name: str
    position: tuple[float, float, float]  # metres, world frame
    where: Where  # one of WHERE
    speed: float  # m/s


@dataclass(frozen=True)
class ArmState:
    """The arm as a person sees it: where it is, where it is heading, whether it is still."""

    nearest: str  # the posture (ARM_POSTURES) nearest to the arm now
    target: str  # the posture the arm is moving to (visible from its motion)
    settled: bool  # at its target and no longer moving


@dataclass(frozen=True)
class HandState:
    """The hand as a person sees it."""

    state: Literal["open", "closed", "moving"]
    target: str  # "open" or "closed": what the hand is doing / has done
    holding: str | None  # the ball it holds, if any


@dataclass(frozen=True)
class SceneState:
    """The observable state of the table: what a person at the table sees.

    It never contains anything of the model (weights, activations, lability).
    """

    time: float
    balls: Mapping[str, BallState]
    arm: ArmState
    hand: HandState

    def target(self, unit: str) -> str:
        """The reaction ``unit`` is making, as a person sees it: where the arm is heading,
        or what the hand is doing (``"open"``/``"closed"``).

        Raises
        ------
        ValueError
            An unknown unit.
        """
        if unit == "arm":
            return self.arm.target
        if unit == "hand":
            return self.hand.target
        raise ValueError(f"unknown unit {unit!r}; expected one of {list(UNITS)}")

    def settled(self, unit: str) -> bool:
        """``unit`` has finished its reaction: the arm still at its target, the hand not
        moving."""
        if unit == "arm":
            return self.arm.settled
        if unit == "hand":
            return self.hand.state != "moving"
        raise ValueError(f"unknown unit {unit!r}; expected one of {list(UNITS)}")

    @property
    def hand_ready_for_ball(self) -> bool:
        """A ball can be put into the hand: the arm settled at POS5, the hand open and
        empty, and no ball already resting in it (the one place this rule is written)."""
        return (
            self.arm.target == "POS5"
            and self.arm.settled
            and self.hand.state == "open"
            and self.hand.holding is None
            and all(b.where != "POS5" for b in self.balls.values())
        )

    @property
    def still(self) -> bool:
        """True when nothing moves: the arm settled, the hand not moving, no ball rolling."""
        return (
            self.arm.settled
            and self.hand.state != "moving"
            and all(b.where != "rolling" for b in self.balls.values())
        )


@dataclass(frozen=True)
class TutorAction:
    """One of the tutor's hand actions on the balls.

    ``kind`` is ``"put"`` (with ``where`` one of ``"POS1"``, ``"POS3"``, ``"POS6"``,
    ``"hand"``: into the open hand at POS5) or ``"remove"`` (take the ball off the table).
    """

    kind: Literal["put", "remove"]
    ball: str
    where: str | None = None

    def __post_init__(self) -> None:
        if self.ball not in BALLS:
            raise ValueError(f"unknown ball {self.ball!r}; expected one of {BALLS}")
        if self.kind == "put":
            if self.where not in PUT_PLACES:
                raise ValueError(
                    f"a ball can be put at 'POS1', 'POS3', 'POS6' or 'hand', not {self.where!r}"
                )
        elif self.kind == "remove":
            if self.where is not None:
                raise ValueError("'remove' takes no place")
        else:
            raise ValueError(f"unknown tutor action {self.kind!r}; expected 'put' or 'remove'")


@dataclass
class WorldInfo:
    """Static facts about a world, for records and for checks."""

    name: str
    units: dict[str, list[str]] = field(
        default_factory=lambda: {k: list(v) for k, v in UNITS.items()}
    )
    dt: float = DT
    versions: dict[str, str] = field(default_factory=dict)


class Embodiment(ABC):
    """A world the AARA model acts in: the simulated iCub, an abstract table, or a real robot.

    Implementations keep the model out: reactions in, observations out.
    """

    info: WorldInfo

    @abstractmethod
    def reset(
        self, seed: int | None = None, layout: Mapping[str, str | None] | None = None
    ) -> Observation:
        """Start afresh: arm and hand at their rest states, balls placed per ``layout``.

        ``layout`` maps a ball name to ``"POS1"``, ``"POS3"``, ``"POS6"``, ``"hand"`` or ``None``
        (off the table). Missing balls are off the table. The arm starts at POS5 with the
        hand open, as in the paper's run.
        """

    @abstractmethod
    def act(self, reactions: Mapping[str, str]) -> None:
        """Set the reaction-state of some units (e.g. ``{"arm": "POS2", "hand": "open"}``).

        A reaction modulates, it does not teleport: the part moves there over the next
        time-steps. Unknown units or states are a ``ValueError``.
        """

    @abstractmethod
    def advance(self) -> Observation:
        """Run one time-step (``DT`` of robot time) and return the new observation."""

    @abstractmethod
    def observe(self) -> Observation:
        """The current observation, without advancing time."""

    @abstractmethod
    def scene(self) -> SceneState:
        """What a person at the table sees now."""

    @abstractmethod
    def tutor_act(self, action: TutorAction) -> None:
        """Carry out one of the tutor's hand actions on the balls."""

    def render(self) -> np.ndarray:
        """A view of the scene for people (RGB uint8); optional."""
        raise NotImplementedError(f"{type(self).__name__} has no scene view")

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (renderers, connections)."""

    def __enter__(self) -> Embodiment:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
