"""The vocabulary of the tutor's table: one environment's situations, as data.

A :class:`Table` describes one environment (docs/design.md §4): its task, the start
layout of the balls, the phases of a trial, and its situations (:class:`Row`, in order:
the first that holds is the one the tutor sees; the last holds always). A row says

- **when** it holds (:class:`When`): what a person at the table sees, where each ball
  is, whether the hand holds a ball, and conditions such as "the arm settled at POS1
  with the hand open";
- the appropriate reaction of each unit (``react``): a fixed reaction, a named
  :class:`Rule` (a reaction that depends on the scene, such as "grasp the ball under the
  hand"), or nothing (the tutor does not care);
- its phase (progress in the trial; none: off the task, the tutor resets the trial), and
  whether the trial's task is done;
- the tutor's own hand actions on the balls (:class:`Setup`, each with its condition).

Everything a description names is checked when it is built (an unknown ball, place,
unit, reaction, rule or phase is a ``ValueError``), and the vocabulary is small and
named (:data:`RULES`, :data:`CONDITIONS`), so that a description can be written as plain
data (a task file) rather than code.

:meth:`Table.classify` reads a description: it returns the :class:`Situation` the tutor
sees in a :class:`~aara.world.base.SceneState`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from itertools import product
from types import MappingProxyType
from typing import NamedTuple

from aara.world.base import (
    ARM_POSTURES,
    BALLS,
    UNITS,
    WHERE,
    ArmState,
    BallState,
    HandState,
    SceneState,
    TutorAction,
)
from aara.world.base import PUT_PLACES as BASE_PUT_PLACES

#: Where the tutor can put a ball, and where a ball can be at a trial's start
#: (``"hand"``: into the open hand at POS5); the world's :data:`~aara.world.base.PUT_PLACES`.
PUT_PLACES: tuple[str, ...] = BASE_PUT_PLACES
#: The hand as a person sees it.
HAND_LOOKS: tuple[str, ...] = ("open", "closed", "moving")


def _rebuild(cls: type, kwargs: dict) -> object:
    return cls(**kwargs)


class _Picklable:
    """Pickled as the constructor's arguments (read-only mappings as plain dicts), so that
    a description goes to another process (``aara run`` runs seeds in processes)."""

    def __reduce__(self) -> tuple:
        kwargs = {
            f.name: dict(v) if isinstance(v := getattr(self, f.name), MappingProxyType) else v
            for f in fields(self)  # type: ignore[arg-type]
        }
        return (_rebuild, (type(self), kwargs))


# --------------------------------------------------------------------------- the result
@dataclass(frozen=True)
class Situation:
    """A situation of the tutor's table, as :meth:`Table.classify` finds it in a scene.

    Attributes
    ----------
    env : str
    name : str
        e.g. ``"E1: green at POS1, hand empty"``; the key of records and of ``aara explain``.
    arm, hand : str or None
        The appropriate reaction of each unit; None where the tutor does not care.
    phase : int
        Progress in the trial (index in the table's phases); -1 for an off-script
        situation (a dropped ball) that the tutor resets.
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


# --------------------------------------------------------------------------- the rules
def arm_at(scene: SceneState, posture: str) -> bool:
    """The arm is at ``posture`` as a person judges it: heading there and nearest to it.

    The table's "settled at POS1" / "at POS2" read this way: the hand over the ball, or
    the ball over the ramp, is what matters to the outcome (a hand closing as the arm
    arrives grasps; a ball let go as the arm arrives over the ramp rolls to POS3).
    Requiring the arm to be fully settled made the tutor punish the right reaction a few
    steps early, when the robot sees already what it will see once settled.
    """
    return scene.arm.target == posture and scene.arm.nearest == posture


def _grasp(scene: SceneState, at: str) -> str:
    # open, except closed once the arm is at `at` with the hand open (or closing there);
    # a hand closed on nothing opens again
    hand = scene.hand
    if hand.state == "closed" or (hand.state == "moving" and hand.target == "open"):
        return "open"  # closed on nothing, or opening from it
    return "closed" if arm_at(scene, at) else "open"


def _release(scene: SceneState, at: str) -> str:
    # a held ball: closed until the arm is at `at`, then open
    return "open" if arm_at(scene, at) else "closed"


class RuleKind(NamedTuple):
    """One entry of :data:`RULES`: the unit it is a reaction of, and the reaction."""

    unit: str
    reaction: Callable[[SceneState, str], str]
    doc: str


#: The named reaction rules a row may use (``Rule(name, at)``).
RULES: Mapping[str, RuleKind] = MappingProxyType(
    {
        "grasp": RuleKind(
            "hand",
            _grasp,
            "a ball to grasp at `at`: open; closed once the arm is at `at` with the hand open "
            "(or closing there); a hand closed on nothing opens again",
        ),
        "release": RuleKind(
            "hand", _release, "a held ball: closed until the arm is at `at`, then open"
        ),
    }
)

#: The named scene conditions a :class:`When` may use.
CONDITIONS: Mapping[str, Callable[[SceneState], bool]] = MappingProxyType(
    {"hand_ready_for_ball": lambda scene: scene.hand_ready_for_ball}
)


@dataclass(frozen=True)
class Rule:
    """A reaction that depends on the scene: a rule of :data:`RULES`, at a posture.

    Parameters
    ----------
    name : str
        ``"grasp"`` (the hand with a ball to grasp at ``at``) or ``"release"`` (the hand
        with a held ball to let go at ``at``).
    at : str
        The arm posture (``ARM_POSTURES``) the rule is about.
    """

    name: str
    at: str

    def __post_init__(self) -> None:
        if self.name not in RULES:
            raise ValueError(
                f"Rule.name: unknown rule {self.name!r}; expected one of {list(RULES)}"
            )
        if self.at not in ARM_POSTURES:
            raise ValueError(
                f"Rule.at: unknown posture {self.at!r} for rule {self.name!r}; "
                f"expected one of {ARM_POSTURES}"
            )

    @property
    def unit(self) -> str:
        """The unit whose reaction the rule gives."""
        return RULES[self.name].unit

    def reaction(self, scene: SceneState) -> str:
        """The appropriate reaction in ``scene``."""
        return RULES[self.name].reaction(scene, self.at)


# --------------------------------------------------------------------------- conditions
def _places(arg: str, ball: str, places: str | Iterable[str]) -> tuple[str, ...]:
    if ball not in BALLS:
        raise ValueError(f"When.{arg}: unknown ball {ball!r}; expected one of {BALLS}")
    out = (places,) if isinstance(places, str) else tuple(places)
    if not out:
        raise ValueError(f"When.{arg}: no place given for the {ball} ball")
    for p in out:
        if p not in WHERE:
            raise ValueError(
                f"When.{arg}: unknown place {p!r} for the {ball} ball; expected one of {WHERE}"
            )
    return out


@dataclass(frozen=True, kw_only=True)
class When(_Picklable):
    """What a person at the table sees, as conditions that must all hold (none: always).

    Parameters
    ----------
    at : mapping
        ``{ball: place or places}``: each ball is at one of these (``WHERE``).
    not_at : mapping
        ``{ball: place or places}``: each ball is at none of these.
    hand_empty : bool or None
        The hand holds no ball (True) or holds one (False).
    hand_state : str or None
        The hand is ``"open"``, ``"closed"`` or ``"moving"``.
    arm_settled_at : str or None
        The arm is settled at this posture (at its target, no longer moving).
    condition : str or None
        A named condition (:data:`CONDITIONS`), e.g. ``"hand_ready_for_ball"``.
    """

    at: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    not_at: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    hand_empty: bool | None = None
    hand_state: str | None = None
    arm_settled_at: str | None = None
    condition: str | None = None

    def __post_init__(self) -> None:
        for arg in ("at", "not_at"):
            given = getattr(self, arg)
            if not isinstance(given, Mapping):
                raise ValueError(f"When.{arg} must be a mapping ball -> places, got {given!r}")
            fixed = {ball: _places(arg, ball, places) for ball, places in given.items()}
            object.__setattr__(self, arg, MappingProxyType(fixed))
        if self.hand_empty not in (None, True, False):
            raise ValueError(
                f"When.hand_empty must be True, False or None, got {self.hand_empty!r}"
            )
        if self.hand_state is not None and self.hand_state not in HAND_LOOKS:
            raise ValueError(
                f"When.hand_state: unknown hand state {self.hand_state!r}; "
                f"expected one of {HAND_LOOKS}"
            )
        if self.arm_settled_at is not None and self.arm_settled_at not in ARM_POSTURES:
            raise ValueError(
                f"When.arm_settled_at: unknown posture {self.arm_settled_at!r}; "
                f"expected one of {ARM_POSTURES}"
            )
        if self.condition is not None and self.condition not in CONDITIONS:
            raise ValueError(
                f"When.condition: unknown condition {self.condition!r}; "
                f"expected one of {list(CONDITIONS)}"
            )

    @property
    def always(self) -> bool:
        """No condition: it holds in every scene."""
        return not (
            self.at
            or self.not_at
            or self.hand_empty is not None
            or self.hand_state is not None
            or self.arm_settled_at is not None
            or self.condition is not None
        )

    def holds(self, scene: SceneState) -> bool:
        """All the conditions hold in ``scene``."""
        for ball, places in self.at.items():
            if scene.balls[ball].where not in places:
                return False
        for ball, places in self.not_at.items():
            if scene.balls[ball].where in places:
                return False
        if self.hand_empty is not None and (scene.hand.holding is None) != self.hand_empty:
            return False
        if self.hand_state is not None and scene.hand.state != self.hand_state:
            return False
        if self.arm_settled_at is not None and not (
            scene.arm.settled and scene.arm.target == self.arm_settled_at
        ):
            return False
        return self.condition is None or CONDITIONS[self.condition](scene)


ALWAYS = When()


def seen_scenes() -> Iterator[SceneState]:
    """One scene for each combination of what a :class:`When` reads: where each ball is
    (``WHERE``), which ball the hand holds (or none), the hand open, closed or moving, and
    the arm settled at each posture or moving towards it (a named condition of
    :data:`CONDITIONS` reads no more than these; one that does must extend them).

    Two conditions can both hold in some scene exactly when both hold in one of these, and
    a condition holds in some scene exactly when it holds in one of these: the task files'
    checks (:mod:`aara.tutor.taskfile`) read them.
    """
    hands = [
        HandState(state=state, target="open" if state == "moving" else state, holding=held)
        for state in HAND_LOOKS
        for held in (None, *BALLS)
    ]
    arms = [
        ArmState(nearest=posture, target=posture, settled=settled)
        for posture in ARM_POSTURES
        for settled in (True, False)
    ]
    for places in product(WHERE, repeat=len(BALLS)):
        balls = {
            b: BallState(b, (0.0, 0.0, 0.0), w, 0.4 if w == "rolling" else 0.0)
            for b, w in zip(BALLS, places, strict=True)
        }
        for hand, arm in product(hands, arms):
            yield SceneState(time=0.0, balls=balls, arm=arm, hand=hand)


@dataclass(frozen=True)
class Setup:
    """One of the tutor's hand actions on the balls, done when ``when`` holds.

    Parameters
    ----------
    kind : str
        ``"put"`` or ``"remove"`` (:class:`~aara.world.base.TutorAction`).
    ball : str
    where : str or None
        For ``"put"``: ``"POS1"``, ``"POS3"`` or ``"hand"``.
    when : When
        Its condition (default: always).
    """

    kind: str
    ball: str
    where: str | None = None
    when: When = ALWAYS

    def __post_init__(self) -> None:
        if not isinstance(self.when, When):
            raise ValueError(f"Setup.when must be a When, got {self.when!r}")
        self.action  # noqa: B018 - validates kind, ball and place (TutorAction's checks)

    @property
    def action(self) -> TutorAction:
        """The action itself."""
        return TutorAction(self.kind, self.ball, self.where)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- rows, tables
Reaction = str | Rule  # a fixed reaction of the unit, or a named rule


@dataclass(frozen=True, kw_only=True)
class Row(_Picklable):
    """One situation of an environment's table.

    Parameters
    ----------
    name : str
        What the tutor sees (the situation's name is ``"<env>: <name>"``).
    when : When
        When the row holds (rows are tried in order; the first that holds is the one).
    react : mapping
        ``{unit: reaction or Rule}``, the appropriate reaction of each unit; a unit left
        out: the tutor does not care.
    phase : str or None
        The trial's phase (one of the table's phases); None: off the task (the tutor
        resets the trial).
    done : bool
        The trial's task is complete.
    setup : tuple of Setup
        The tutor's hand actions in this situation (after the table's own).
    """

    name: str
    when: When = ALWAYS
    react: Mapping[str, Reaction] = field(default_factory=dict)
    phase: str | None
    done: bool = False
    setup: tuple[Setup, ...] = ()

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"Row.name must be a non-empty string, got {self.name!r}")
        where = f"row {self.name!r}"
        if not isinstance(self.when, When):
            raise ValueError(f"{where}: Row.when must be a When, got {self.when!r}")
        if not isinstance(self.react, Mapping):
            raise ValueError(f"{where}: Row.react must be a mapping unit -> reaction")
        for unit, reaction in self.react.items():
            if unit not in UNITS:
                raise ValueError(
                    f"{where}: Row.react: unknown unit {unit!r}; expected one of {list(UNITS)}"
                )
            if isinstance(reaction, Rule):
                if reaction.unit != unit:
                    raise ValueError(
                        f"{where}: Row.react: rule {reaction.name!r} gives a reaction of the "
                        f"{reaction.unit}, not of the {unit}"
                    )
            elif reaction not in UNITS[unit]:
                raise ValueError(
                    f"{where}: Row.react: unknown reaction {reaction!r} of the {unit}; "
                    f"expected one of {UNITS[unit]} or a Rule"
                )
        object.__setattr__(self, "react", MappingProxyType(dict(self.react)))
        if self.phase is not None and not isinstance(self.phase, str):
            raise ValueError(f"{where}: Row.phase must be a phase name or None")
        if self.done not in (True, False):
            raise ValueError(f"{where}: Row.done must be True or False, got {self.done!r}")
        if self.done and self.phase is None:
            raise ValueError(f"{where}: a row that is done must have a phase")
        object.__setattr__(self, "setup", _setups(where, self.setup))

    def reaction(self, unit: str, scene: SceneState) -> str | None:
        """The appropriate reaction of ``unit`` in ``scene`` (None: don't care)."""
        r = self.react.get(unit)
        return r.reaction(scene) if isinstance(r, Rule) else r


def _setups(where: str, setups: Iterable[Setup]) -> tuple[Setup, ...]:
    out = tuple(setups)
    for s in out:
        if not isinstance(s, Setup):
            raise ValueError(f"{where}: setup must be Setup actions, got {s!r}")
    return out


@dataclass(frozen=True, kw_only=True)
class Table(_Picklable):
    """One environment's table: its task, start layout, phases and situations.

    Parameters
    ----------
    env : str
        The environment's name (``"E1"``).
    task : str
        What a trial is, and its goal, in words.
    start : mapping
        ``{ball: place or None}`` for every ball: the balls at the start of a trial
        (``"POS1"``, ``"POS3"``, ``"hand"``; None: off the table).
    phases : tuple of str
        The trial's phases (progress), in order.
    rows : tuple of Row
        The situations, tried in order; the last must hold in every scene (``When()``).
    setup : tuple of Setup
        The tutor's hand actions in every situation, before the row's own.

    Raises
    ------
    ValueError
        Anything unknown or inconsistent (see the checks in the code).
    """

    env: str
    task: str
    start: Mapping[str, str | None]
    phases: tuple[str, ...]
    rows: tuple[Row, ...]
    setup: tuple[Setup, ...] = ()

    def __post_init__(self) -> None:
        if not (isinstance(self.env, str) and self.env):
            raise ValueError(f"Table.env must be a non-empty string, got {self.env!r}")
        where = f"table {self.env}"
        if not (isinstance(self.task, str) and self.task):
            raise ValueError(f"{where}: Table.task must be a non-empty string")
        start = dict(self.start)
        if set(start) != set(BALLS):
            raise ValueError(
                f"{where}: Table.start must give every ball {BALLS} (None: off the table), "
                f"got {sorted(start)}"
            )
        for ball, place in start.items():
            if place is not None and place not in PUT_PLACES:
                raise ValueError(
                    f"{where}: Table.start: unknown place {place!r} for the {ball} ball; "
                    f"expected one of {PUT_PLACES} or None"
                )
        object.__setattr__(self, "start", MappingProxyType({b: start[b] for b in BALLS}))
        phases = tuple(self.phases)
        if not phases or len(set(phases)) != len(phases):
            raise ValueError(f"{where}: Table.phases must be distinct names, got {phases!r}")
        object.__setattr__(self, "phases", phases)
        rows = tuple(self.rows)
        if not rows:
            raise ValueError(f"{where}: Table.rows is empty")
        for row in rows:
            if not isinstance(row, Row):
                raise ValueError(f"{where}: Table.rows must be Rows, got {row!r}")
            if row.phase is not None and row.phase not in phases:
                raise ValueError(
                    f"{where}, row {row.name!r}: unknown phase {row.phase!r}; "
                    f"expected one of {phases} or None"
                )
        names = [row.name for row in rows]
        if len(set(names)) != len(names):
            raise ValueError(f"{where}: two rows have the same name: {names}")
        if not rows[-1].when.always:
            raise ValueError(
                f"{where}: the last row ({rows[-1].name!r}) must hold in every scene "
                "(when=When()), so that every scene is a situation"
            )
        for row in rows[:-1]:
            if row.when.always:
                raise ValueError(
                    f"{where}: row {row.name!r} holds in every scene: the rows after it would "
                    "never be reached"
                )
        if not any(row.done for row in rows):
            raise ValueError(f"{where}: no row is done: a trial could never end")
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "setup", _setups(where, self.setup))

    @property
    def names(self) -> tuple[str, ...]:
        """The names of its situations (``"<env>: <row name>"``), in the rows' order."""
        return tuple(self.name_of(row) for row in self.rows)

    def name_of(self, row: Row) -> str:
        """The situation name of ``row``."""
        return f"{self.env}: {row.name}"

    def row(self, scene: SceneState) -> Row:
        """The first row that holds in ``scene``."""
        return next(row for row in self.rows if row.when.holds(scene))

    def classify(self, scene: SceneState) -> Situation:
        """The situation the tutor sees in ``scene``."""
        row = self.row(scene)
        setup = tuple(s.action for s in (*self.setup, *row.setup) if s.when.holds(scene))
        return Situation(
            env=self.env,
            name=self.name_of(row),
            arm=row.reaction("arm", scene),
            hand=row.reaction("hand", scene),
            phase=-1 if row.phase is None else self.phases.index(row.phase),
            done=row.done,
            setup=setup,
        )
