"""Check task files before teaching: can the eye tell apart what the tasks want told apart?

``aara tasks check FILES`` (:func:`main`) reads task files (docs/design.md §4, "Writing a
task"), stages the situations of every task on the world, perceives each staged state,
and reports, for each unit and each pair of situations that want different reactions of
that unit (within a task and across tasks), whether the eye tells them apart: under the
threshold rule an NP changes only the weights of elements ``>= α`` (docs/design.md §1,
§3), so two states can be given different reactions only if some element is ``>= α`` in
one and ``< α`` in the other. A pair of situations is *told apart* when every staged state
of one is told apart from every staged state of the other that wants another reaction of
the unit; the report gives the closest pair of states and its margin. Two situations of
*different* tasks that want different reactions of states that look the same are in
**conflict** (the paper's destructive overlap, found before any NP is given); two of the
*same* task are **unteachable**. A staged state that wants a reaction and has no element
``>= α`` is **unseen**.

What is staged
--------------
The states come from the situations' own ``when`` conditions, not from recipes: every
scene of :func:`~aara.tutor.table.seen_scenes` (each combination of what a ``when``
reads) that the world can stage at rest, and that some task *presents* (below), is staged
once (:meth:`~aara.world.mujoco_world.MujocoTabletop.stage`, then ``settle`` s of
physics), perceived, and classified by each task's table from what the world then shows
(so the check and the tutor cannot disagree; a state the world did not hold as asked is
reported as *not held* and left out). A scene can be staged when

- every ball is at POS1, POS3, POS4 or POS6 on the table, resting in the open hand at
  POS5 (``"POS5"``), held by the closed hand (``"held"``), or off the table (``"out"``);
- the arm is settled at one of its postures and the hand is open or closed (on nothing,
  or on the held ball).

Scenes that **cannot** be staged, and why:

- *in motion*: a ball rolling, the hand opening or closing, the arm on its way. The world
  stages at rest; a situation seen only in motion (a ball rolling down the ramp) is
  listed with no staged state. Rules that read motion (the arm "at" a posture while still
  arriving) are checked at the postures themselves;
- *no place to rest*: a ball at POS2 (over the ramp's high end: only a held ball is
  there) or ``"elsewhere"`` (dropped, at no named place);
- *impossible*: a ball held by an open hand, a held ball that the hand does not hold (or
  the other way round), a ball in the open hand away from POS5 or with the hand closed,
  two balls at one place.
- *not held by the world*: staged, but after settling the world shows another scene. On
  the simulated iCub a ball alone at POS4 rolls on (it rests there only against the other
  ball at POS3), and a ball at POS1 or POS6 is knocked away by the other ball held in the
  hand at that posture.

A task presents a staged scene when the scene's situation is on the task (it has a phase:
not the ``reset`` situation, which the tutor lays out again) and the task's own
``[[setup]]`` (the tutor's actions "in every situation", such as E1's "the blue ball is
not in play") does nothing in it: there the tutor changes the scene at once, so the
robot's reaction to it is never taught. Otherwise the tables are read as written: a
situation covers every scene its ``when`` matches (E2's "blue held" with the green ball at
POS1 as well as at POS3); narrow the ``when`` of a situation that should not.

The abstract world has no ``stage`` of its own; :class:`StagedAbstract` adds one (it sets
the world's state at once, as ``MujocoTabletop.stage`` does, and, as there, a ball held at
POS1 or POS6 knocks away the other ball lying there: not held by the world).

Use::

    aara tasks check E1 E2 E3 --world abstract
    aara tasks check my-task.toml E1 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations_with_replacement
from typing import TYPE_CHECKING

import numpy as np

from aara.tutor.table import Table, seen_scenes
from aara.tutor.taskfile import TaskFileError, describe_scene, load_tasks
from aara.world.abstract import GRASP_CLOSURE, AbstractTabletop
from aara.world.base import ARM_POSTURES, BALLS, DT, HAND_STATES, Observation, SceneState

if TYPE_CHECKING:
    from aara.perception import Grid

__all__ = [
    "STAGE_WHERE",
    "WORLDS",
    "Pair",
    "Report",
    "Scene",
    "StagedAbstract",
    "StagedScene",
    "TaskState",
    "check_tasks",
    "main",
    "plan",
    "stage_all",
    "stageable",
]

#: Where a ball can be staged at rest, as a ``when`` names it (``"POS5"``: resting in the
#: open hand at POS5; ``"held"``: in the closed hand; ``"out"``: off the table).
STAGE_WHERE: tuple[str, ...] = ("POS1", "POS3", "POS4", "POS6", "POS5", "held", "out")
#: The worlds the check stages on.
WORLDS: tuple[str, ...] = ("mujoco", "abstract")
UNIT_NAMES: tuple[str, ...] = ("arm", "hand")
#: Why a scene a situation matches is not staged (:func:`plan`), in the report's order.
REASONS: tuple[str, ...] = (
    "in motion",
    "no place to rest",
    "impossible",
    "the tutor's setup changes it",
    "off the task",
    "not held by the world",
)

Wants = tuple[str | None, str | None]  # (arm, hand); None: the tutor does not care


# --------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class Scene:
    """A state to stage: the arm settled at a posture, the hand open or closed, and where
    each ball is (one of :data:`STAGE_WHERE`, for every ball)."""

    arm: str
    hand: str
    balls: tuple[tuple[str, str], ...]

    @property
    def holding(self) -> str | None:
        """The ball in the closed hand, if any."""
        return next((b for b, w in self.balls if w == "held"), None)

    def stage_args(self) -> dict:
        """The arguments of the worlds' ``stage``."""
        places = {
            b: ("hand" if w == "POS5" else w) for b, w in self.balls if w not in ("out", "held")
        }
        return {"arm": self.arm, "hand": self.hand, "balls": places, "holding": self.holding}

    @property
    def label(self) -> str:
        """The scene in words: ``green at POS1, arm POS1, hand open``."""
        parts = []
        for b, w in self.balls:
            if w == "held":
                parts.append(f"{b} held")
            elif w == "POS5":
                parts.append(f"{b} in the open hand")
            elif w != "out":
                parts.append(f"{b} at {w}")
        held = self.holding
        hand = f"closed on {held}" if held else self.hand
        return (
            ", ".join([*parts, f"arm {self.arm}", f"hand {hand}"])
            if parts
            else (f"no balls, arm {self.arm}, hand {hand}")
        )

    def signature(self) -> tuple:
        """What a ``when`` reads of the scene, at rest."""
        return (self.balls, self.holding, self.hand, self.arm, True)


def _signature(scene: SceneState) -> tuple:
    balls = tuple((b, scene.balls[b].where) for b in BALLS)
    return (balls, scene.hand.holding, scene.hand.state, scene.arm.target, scene.arm.settled)


def stageable(scene: SceneState) -> Scene | str:
    """The :class:`Scene` that stages ``scene`` (one of ``seen_scenes()``), or why it cannot
    be staged: ``"in motion"``, ``"no place to rest"`` or ``"impossible"``."""
    where = {b: scene.balls[b].where for b in BALLS}
    hand, held = scene.hand, scene.hand.holding
    if (
        any(w == "rolling" for w in where.values())
        or hand.state == "moving"
        or not scene.arm.settled
    ):
        return "in motion"
    if any(w not in STAGE_WHERE for w in where.values()):
        return "no place to rest"
    held_balls = [b for b, w in where.items() if w == "held"]
    if held_balls != ([held] if held else []) or (held and hand.state != "closed"):
        return "impossible"
    if any(w == "POS5" for w in where.values()) and (
        scene.arm.target != "POS5" or hand.state != "open"
    ):
        return "impossible"
    placed = [w for w in where.values() if w not in ("out", "held")]
    if len(placed) != len(set(placed)):
        return "impossible"
    return Scene(scene.arm.target, hand.state, tuple(where.items()))


@dataclass
class Plan:
    """What to stage for some tasks.

    Attributes
    ----------
    scenes : dict
        Per task, per situation (full name, ``"E1: green held"``): the scenes it presents.
    not_staged : dict
        Per task, per situation: ``{reason: number of scenes}`` for the scenes of
        ``seen_scenes()`` it matches that are not staged (see the module docstring);
        reasons: :data:`REASONS` (:func:`check_tasks` adds ``"not held by the world"``:
        staged, but the world did not hold it as asked).
    """

    scenes: dict[str, dict[str, list[Scene]]] = field(default_factory=dict)
    not_staged: dict[str, dict[str, dict[str, int]]] = field(default_factory=dict)

    def all_scenes(self) -> list[Scene]:
        """Every scene to stage, once, in a fixed order."""
        out: dict[Scene, None] = {}
        for by_situation in self.scenes.values():
            for scenes in by_situation.values():
                out.update(dict.fromkeys(scenes))
        return list(out)


def plan(tables: Mapping[str, Table]) -> Plan:
    """The scenes each task's situations present, and why the others are not staged."""
    scenes = list(seen_scenes())
    staging = [stageable(s) for s in scenes]
    out = Plan()
    for env, table in tables.items():
        by_sit: dict[str, list[Scene]] = {table.name_of(r): [] for r in table.rows}
        why: dict[str, dict[str, int]] = {table.name_of(r): {} for r in table.rows}
        for scene, st in zip(scenes, staging, strict=True):
            row = table.row(scene)
            name = table.name_of(row)
            if row.phase is None:
                reason = "off the task"
            elif isinstance(st, str):
                reason = st
            elif any(s.when.holds(scene) for s in table.setup):
                reason = "the tutor's setup changes it"
            else:
                if st not in by_sit[name]:
                    by_sit[name].append(st)
                continue
            why[name][reason] = why[name].get(reason, 0) + 1
        why = {k: {r: v[r] for r in REASONS if r in v} for k, v in why.items()}
        out.scenes[env], out.not_staged[env] = by_sit, why
    return out


# --------------------------------------------------------------------------- staging
def other(ball: str) -> str:
    """The other ball."""
    return next(b for b in BALLS if b != ball)


class StagedAbstract(AbstractTabletop):
    """The abstract world with a ``stage`` like :class:`MujocoTabletop`'s: it sets the
    arm settled at a posture, the hand open or closed (on nothing, or on a held ball at
    its grip) and the balls at their places, at once (time restarts at 0)."""

    def stage(
        self,
        arm: str = "POS5",
        hand: str = "open",
        balls: Mapping[str, str | None] | None = None,
        holding: str | None = None,
    ) -> Observation:
        """Put the world at once into a state (see :meth:`MujocoTabletop.stage`).

        Raises
        ------
        ValueError
            An unknown posture, hand state, ball or place, or a state no hand could
            hold (a held ball with the hand open; a ball in the hand away from POS5).
        """
        balls = dict(balls or {})
        if arm not in ARM_POSTURES:
            raise ValueError(f"arm: unknown posture {arm!r}; expected one of {ARM_POSTURES}")
        if hand not in HAND_STATES:
            raise ValueError(f"hand: unknown hand state {hand!r}; expected one of {HAND_STATES}")
        if holding is not None and (holding not in BALLS or hand != "closed"):
            raise ValueError("holding: needs a ball name and hand='closed'")
        for b, w in balls.items():
            if b not in BALLS:
                raise ValueError(f"balls: unknown ball {b!r}; expected one of {BALLS}")
            if w not in (None, "POS1", "POS3", "POS4", "POS6", "hand"):
                raise ValueError(f"balls: unknown place {w!r} for the {b} ball")
            if w == "hand" and (arm != "POS5" or hand != "open"):
                raise ValueError("balls: a ball rests in the hand only at POS5, the hand open")
        placed = [w for b, w in balls.items() if w is not None and b != holding]
        if len(placed) != len(set(placed)):
            raise ValueError(f"balls: two balls cannot be at the same place: {balls}")
        self.reset()
        self.arm_from = self.arm_to = arm
        self.arm_left = 0
        self.hand_target = hand
        self.hand_q = 0.0 if hand == "open" else (GRASP_CLOSURE if holding else 1.0)
        self.hand_v = 0.0
        self.holding = holding
        for b, w in balls.items():
            if w is not None and b != holding:
                self.balls[b].where = "POS5" if w == "hand" else w
        if holding is not None:
            self.balls[holding].where = "held"
            if arm in ("POS1", "POS6") and self.balls[other(holding)].where == arm:
                # the held ball is where the other one lies: it knocks it away, as on the
                # simulated iCub (the two would be painted in the same cells)
                self.balls[other(holding)].where = "elsewhere"
        return self.observe()


@dataclass(frozen=True, eq=False)
class StagedScene:
    """A scene staged and perceived.

    Attributes
    ----------
    scene : Scene
        What was asked.
    seen : SceneState
        What the world shows after settling (what the tables classify).
    values : numpy.ndarray
        The perception's elements (390 on the paper's grid).
    active : frozenset of int
        The elements ``>= α``.
    grid : aara.perception.Grid or None
        The grid it was perceived with (names the elements; None: the paper's).
    """

    scene: Scene
    seen: SceneState
    values: np.ndarray
    active: frozenset[int]
    grid: Grid | None = None

    @property
    def held(self) -> bool:
        """The world shows what was asked (a ``when`` reads the same)."""
        return _signature(self.seen) == self.scene.signature()

    @property
    def names(self) -> list[str]:
        """The active elements' names (``p1 g68 ...``)."""
        from aara.perception import PAPER_GRID, element_name

        return [element_name(i, self.grid or PAPER_GRID) for i in sorted(self.active)]


def make_world(name: str):
    """A world to stage on: ``"mujoco"`` (the simulated iCub) or ``"abstract"``."""
    if name == "mujoco":
        from aara.world.mujoco_world import MujocoTabletop

        return MujocoTabletop()
    if name == "abstract":
        return StagedAbstract()
    raise ValueError(f"world: unknown world {name!r}; expected one of {WORLDS}")


def stage_all(
    world, scenes: Iterable[Scene], alpha: float, perception=None, settle: float = 0.5
) -> dict[Scene, StagedScene]:
    """Stage each scene on ``world``, let it settle ``settle`` s, and perceive it."""
    from aara.perception import Perception

    perception = Perception() if perception is None else perception
    out = {}
    for sc in scenes:
        obs = world.stage(**sc.stage_args())
        for _ in range(round(settle / DT)):
            obs = world.advance()
        p = np.asarray(perception(obs), dtype=float)
        active = frozenset(int(i) for i in np.flatnonzero(p >= alpha))
        out[sc] = StagedScene(sc, world.scene(), p, active, getattr(perception, "grid", None))
    return out


# --------------------------------------------------------------------------- verdicts
@dataclass(frozen=True, eq=False)
class TaskState:
    """A staged scene as one task sees it: its situation and the reactions wanted."""

    task: str
    situation: str
    staged: StagedScene
    wants: Wants

    def want(self, unit: str) -> str | None:
        """The reaction wanted of ``unit`` (None: the tutor does not care)."""
        return self.wants[UNIT_NAMES.index(unit)]

    @property
    def label(self) -> str:
        return f"{self.situation} | {self.staged.scene.label}"


def compare(a: StagedScene, b: StagedScene, alpha: float) -> tuple[int, float | None]:
    """How far the eye tells ``a`` and ``b`` apart: the number of elements ``>= α`` in
    exactly one of them, and the margin of the best of those, the distance from α of its
    weaker side, ``min(high - α, α - low)`` (None when no element tells them apart)."""
    differ = a.active ^ b.active
    if not differ:
        return 0, None
    idx = np.fromiter(differ, dtype=int)
    hi = np.maximum(a.values[idx], b.values[idx])
    lo = np.minimum(a.values[idx], b.values[idx])
    return len(idx), float(np.max(np.minimum(hi - alpha, alpha - lo)))


@dataclass(frozen=True)
class Pair:
    """A pair of situations that want different reactions of a unit in some staged states.

    Attributes
    ----------
    unit : str
    first, second : str
        The situations (``"E1: green held"``); the same one when its own states want
        different reactions (a rule such as "grasp").
    kind : str
        ``"within"`` (one task) or ``"across"`` (two tasks).
    told_apart : bool
        Every staged state of one is told apart from every staged state of the other
        that wants another reaction of the unit.
    differ : int
        The closest pair of such states: how many elements tell them apart (0: none).
    margin : float or None
        The closest pair's margin (:func:`compare`); None when they look the same.
    closest : (TaskState, TaskState)
        The closest pair of states.
    """

    unit: str
    first: str
    second: str
    kind: str
    told_apart: bool
    differ: int
    margin: float | None
    closest: tuple[TaskState, TaskState]

    @property
    def verdict(self) -> str:
        """``"ok"``, ``"CONFLICT"`` (two tasks) or ``"UNTEACHABLE"`` (one task)."""
        if self.told_apart:
            return "ok"
        return "CONFLICT" if self.kind == "across" else "UNTEACHABLE"

    def __str__(self) -> str:
        a, b = self.closest
        head = f"{self.verdict}: the {self.unit} should do {a.want(self.unit)} in [{a.label}]"
        return f"{head} and {b.want(self.unit)} in [{b.label}]" + (
            f", which look the same ({' '.join(a.staged.names) or 'nothing >= alpha'})"
            if not self.told_apart
            else f": {self.differ} element(s) differ, margin {self.margin:.3f}"
        )


def pairs(states: Sequence[TaskState], alpha: float) -> list[Pair]:
    """Every pair of situations that want different reactions of a unit, with its verdict."""
    by_sit: dict[str, list[TaskState]] = {}
    for s in states:
        by_sit.setdefault(s.situation, []).append(s)
    names = list(by_sit)
    cache: dict[tuple[int, int], tuple[int, float | None]] = {}
    out = []
    for unit in UNIT_NAMES:
        for x, y in combinations_with_replacement(names, 2):
            best: tuple | None = None
            for i, a in enumerate(by_sit[x]):
                if a.want(unit) is None:
                    continue
                for j, b in enumerate(by_sit[y]):
                    if (x == y and j <= i) or b.want(unit) in (None, a.want(unit)):
                        continue
                    key = (id(a.staged), id(b.staged))
                    if key not in cache:
                        cache[key] = compare(a.staged, b.staged, alpha)
                    differ, margin = cache[key]
                    rank = (differ, -1.0 if margin is None else margin)
                    if best is None or rank < best[0]:
                        best = (rank, a, b)
            if best is None:
                continue
            (differ, _), a, b = best
            kind = "within" if a.task == b.task else "across"
            margin = cache[(id(a.staged), id(b.staged))][1]
            out.append(Pair(unit, x, y, kind, differ > 0, differ, margin, (a, b)))
    return out


@dataclass
class Report:
    """What :func:`check_tasks` found.

    Attributes
    ----------
    world : str
    alpha : float
    tasks : dict
        The tables checked, by name.
    plan : Plan
    staged : dict
        Scene -> StagedScene.
    states : list of TaskState
        Each staged scene as each task that presents it sees it.
    pairs : list of Pair
    not_held : list of StagedScene
        Scenes the world did not hold as asked (left out).
    seconds : float
        Wall time of the staging.
    """

    world: str
    alpha: float
    tasks: dict[str, Table]
    plan: Plan
    staged: dict[Scene, StagedScene]
    states: list[TaskState]
    pairs: list[Pair]
    not_held: list[StagedScene]
    seconds: float

    @property
    def conflicts(self) -> list[Pair]:
        """Pairs of situations of two tasks that want different reactions of what looks
        the same."""
        return [p for p in self.pairs if p.verdict == "CONFLICT"]

    @property
    def unteachable(self) -> list[Pair]:
        """The same within one task."""
        return [p for p in self.pairs if p.verdict == "UNTEACHABLE"]

    @property
    def unseen(self) -> list[TaskState]:
        """Staged states that want a reaction but have no element ``>= α``."""
        return [s for s in self.states if not s.staged.active and s.wants != (None, None)]

    @property
    def ok(self) -> bool:
        """No conflict, nothing unteachable, nothing unseen."""
        return not (self.conflicts or self.unteachable or self.unseen)


def check_tasks(
    tables: Mapping[str, Table],
    world: str | object = "abstract",
    alpha: float | None = None,
    settle: float = 0.5,
) -> Report:
    """Stage the situations of ``tables`` on ``world`` and check every pair of them.

    Parameters
    ----------
    tables : mapping
        Task name -> :class:`~aara.tutor.table.Table` (``load_tasks``).
    world : {"abstract", "mujoco"} or a world with ``stage``
        Where to stage (a world given is left in its last state; one named is closed).
    alpha : float or None
        The threshold (default: the paper's, :func:`~aara.survey.visibility.default_alpha`).
    settle : float
        Robot time (s) run after staging, so that everything is at rest.

    Returns
    -------
    Report
    """
    if not tables:
        raise ValueError("tables: no task given")
    from aara.survey.visibility import default_alpha  # reads the shipped tasks: not at import

    alpha = default_alpha() if alpha is None else float(alpha)
    if not alpha >= 0:
        raise ValueError(f"alpha: must be >= 0, got {alpha!r}")
    name = world if isinstance(world, str) else type(world).__name__
    own = isinstance(world, str)
    w = make_world(world) if own else world
    t0 = time.perf_counter()
    todo = plan(tables)
    try:
        staged = stage_all(w, todo.all_scenes(), alpha, settle=settle)
    finally:
        if own and hasattr(w, "close"):
            w.close()
    seconds = time.perf_counter() - t0
    states = []
    for env, table in tables.items():
        for name_s, scenes in todo.scenes[env].items():
            lost = sum(not staged[sc].held for sc in scenes)
            if lost:
                todo.not_staged[env][name_s]["not held by the world"] = lost
            for sc in scenes:
                st = staged[sc]
                if not st.held:
                    continue
                sit = table.classify(st.seen)
                if sit.phase < 0:
                    continue
                states.append(TaskState(env, sit.name, st, (sit.arm, sit.hand)))
    not_held = [s for s in staged.values() if not s.held]
    return Report(
        name, alpha, dict(tables), todo, staged, states, pairs(states, alpha), not_held, seconds
    )


# --------------------------------------------------------------------------- output
def _situations(report: Report) -> list[dict]:
    out = []
    counts: dict[str, int] = {}
    for s in report.states:
        counts[s.situation] = counts.get(s.situation, 0) + 1
    for env, table in report.tasks.items():
        for row in table.rows:
            name = table.name_of(row)
            out.append(
                {
                    "task": env,
                    "situation": name,
                    "staged": counts.get(name, 0),
                    "not_staged": report.plan.not_staged[env][name],
                }
            )
    return out


def _state_json(s: TaskState) -> dict:
    return {
        "task": s.task,
        "situation": s.situation,
        "scene": s.staged.scene.label,
        "wants": {"arm": s.wants[0], "hand": s.wants[1]},
        "active": s.staged.names,
    }


def to_json(report: Report) -> dict:
    """The report as plain data (``--json``)."""
    return {
        "world": report.world,
        "alpha": report.alpha,
        "tasks": list(report.tasks),
        "staged": len(report.staged),
        "situations": _situations(report),
        "pairs": [
            {
                "unit": p.unit,
                "first": p.first,
                "second": p.second,
                "kind": p.kind,
                "verdict": p.verdict,
                "told_apart": p.told_apart,
                "differ": p.differ,
                "margin": None if p.margin is None else round(p.margin, 4),
                "closest": [_state_json(p.closest[0]), _state_json(p.closest[1])],
            }
            for p in report.pairs
        ],
        "conflicts": [str(p) for p in report.conflicts],
        "unteachable": [str(p) for p in report.unteachable],
        "unseen": [s.label for s in report.unseen],
        "not_held": [
            {"asked": s.scene.label, "seen": describe_scene(s.seen)} for s in report.not_held
        ],
        "ok": report.ok,
    }


def print_report(report: Report, out=None) -> None:
    """The report as a readable table."""
    out = sys.stdout if out is None else out
    say = lambda text="": print(text, file=out)  # noqa: E731
    say(
        f"tasks {', '.join(report.tasks)} on the {report.world} world, alpha = {report.alpha}: "
        f"{len(report.staged)} scenes staged"
    )
    say()
    say("situations: staged states; the scenes it matches that are not staged, and why")
    rows = _situations(report)
    width = max(len(r["situation"]) for r in rows)
    for r in rows:
        why = ", ".join(r["not_staged"]) or "-"
        say(f"  {r['situation']:<{width}}  {r['staged']:>3}   {why}")
    for unit in UNIT_NAMES:
        mine = [p for p in report.pairs if p.unit == unit]
        say()
        say(f"the {unit}: {len(mine)} pair(s) of situations that want different reactions")
        for p in mine:
            a, b = p.closest
            margin = "" if p.margin is None else f", margin {p.margin:.3f}"
            say(f"  {p.verdict:<11} {p.first}  ~  {p.second}: differ {p.differ}{margin}")
            say(f"  {'':<11} closest [{a.staged.scene.label}] vs [{b.staged.scene.label}]")
    say()
    for s in report.not_held:
        say(f"NOT HELD: [{s.scene.label}] staged, the world shows {describe_scene(s.seen)}")
    for p in report.conflicts + report.unteachable:
        say(str(p))
    for s in report.unseen:
        say(f"UNSEEN: no element >= alpha in [{s.label}]")
    if report.ok:
        say(
            f"ok: no conflict; every pair of situations that want different reactions is "
            f"told apart ({len(report.pairs)} pairs, {len(report.states)} staged states)"
        )
    else:
        say(
            f"{len(report.conflicts)} conflict(s), {len(report.unteachable)} unteachable "
            f"pair(s), {len(report.unseen)} unseen state(s)"
        )


def _reaction_words(r) -> str:
    from aara.tutor.table import Rule

    return f"{r.name} at {r.at}" if isinstance(r, Rule) else str(r)


def conflicts_by_task(report: Report) -> dict[str, list[str]]:
    """For each task, the other tasks it is in conflict with (in the report's order)."""
    envs = list(report.tasks)
    out: dict[str, set[str]] = {env: set() for env in envs}
    for p in report.conflicts:
        a, b = p.closest[0].task, p.closest[1].task
        out[a].add(b)
        out[b].add(a)
    return {env: [e for e in envs if e in out[env]] for env in envs}


def markdown_table(report: Report, triggers: Mapping[str, str | None] | None = None) -> str:
    """The tasks as a Markdown table: task, trigger (``triggers``, e.g. the files'
    ``# trigger:`` lines, :func:`~aara.tutor.taskfile.trigger_of`), the reactions each
    situation wants (don't-care situations left out) and the tasks it conflicts with."""
    triggers = dict(triggers or {})
    conflicts = conflicts_by_task(report)
    lines = [
        f"| task | trigger | reactions | in conflict with (the {report.world} world) |",
        "|---|---|---|---|",
    ]
    for env, table in report.tasks.items():
        wants = []
        for row in table.rows:
            if row.react:
                parts = [f"{u} {_reaction_words(r)}" for u, r in row.react.items()]
                wants.append(f"{row.name}: {', '.join(parts)}")
        trig = triggers.get(env) or table.task
        others = ", ".join(conflicts[env]) or "none"
        lines.append(f"| {env} | {trig} | {'; '.join(wants)} | {others} |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- command
def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``aara tasks check``."""
    from aara.argtypes import float_in

    ap.add_argument(
        "files",
        nargs="+",
        metavar="FILE_OR_NAME",
        help="task files (.toml; docs/design.md §4, 'Writing a task') or shipped names "
        "(E1, E2, E3); commas also separate them",
    )
    ap.add_argument(
        "--world",
        choices=WORLDS,
        default="mujoco",
        help="where to stage: mujoco, the simulated iCub (default); abstract, the fast stand-in",
    )
    ap.add_argument(
        "--alpha",
        type=float_in(0),
        default=None,
        help="the threshold, >= 0 (default: the paper's)",
    )
    ap.add_argument("--json", action="store_true", help="print JSON")
    ap.add_argument(
        "--markdown",
        action="store_true",
        help="print the tasks as a Markdown table: task, trigger, reactions, conflicts",
    )


def run(args: argparse.Namespace) -> int:
    """Run the check for parsed options: 0 no conflict, 1 problems found, 2 a bad task
    file (one line ``file:line: reason`` on stderr, nothing on stdout)."""
    specs = [s.strip() for f in args.files for s in str(f).split(",") if s.strip()]
    try:
        tables = load_tasks(specs)
    except TaskFileError as exc:
        print(" ".join(str(exc).split()), file=sys.stderr)
        return 2
    report = check_tasks(tables, world=args.world, alpha=args.alpha)
    if args.markdown:
        from aara.tutor.taskfile import FAMILY, FAMILY_NAME, trigger_of

        # load_tasks keeps the order of the specs, "family" expanded
        paths = [x for spec in specs for x in (FAMILY if spec == FAMILY_NAME else (spec,))]
        by_env = dict(zip(tables, paths, strict=True))
        print(markdown_table(report, {env: trigger_of(spec) for env, spec in by_env.items()}))
    elif args.json:
        print(json.dumps(to_json(report), indent=1))
    else:
        print_report(report)
    return 0 if report.ok else 1


def main(argv: list[str] | None = None) -> int:
    """``aara tasks check``: see the module docstring."""
    ap = argparse.ArgumentParser(
        prog="aara tasks check",
        description="Stage every situation of the given tasks on the world and report, per "
        "unit and per pair of situations that want different reactions, whether the eye "
        "tells them apart (some element >= alpha in one and not the other). Two tasks that "
        "want different reactions to what looks the same are in conflict. Exit status: 0 "
        "no conflict, 1 conflicts (or unteachable or unseen states), 2 a bad task file.",
    )
    add_arguments(ap)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
