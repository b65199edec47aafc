"""What the eye sees in each situation of the tutor's table, and whether it is enough.

Under the threshold rule an NP changes only the weights of elements ``>= α``
(docs/design.md §1, §3). So:

1. **seen**: every situation, with the arm at any of its postures, must have at least
   one element ``>= α`` (a ball in view, or a hand-closure element), or nothing can be
   taught there;
2. **told apart**: wherever the table asks a unit for different reactions, the
   situations must differ in at least one element ``>= α``, or no weights can give them
   different reactions.

:data:`RECIPES` says only what to stage (the balls, what the hand holds, which hand
states and arm postures); what each staged state *is* comes from the tutor's own table:
its situation and the reactions the tutor wants are
:func:`~aara.tutor.situations.classify` of the staged scene, so the survey and the tutor
cannot disagree. :func:`survey` stages each recipe in the simulated world (at once, then
0.5 s of physics so that everything is at rest), perceives it, and lists the active
elements; :func:`check` tests both properties, and that every staged state is a
situation the tutor teaches; :func:`unstaged` lists the situations of the table that no
recipe stages. ``main`` is the ``aara situations`` command::

    python -m aara.survey.visibility            # the table, exit code 1 if violated
    python -m aara.survey.visibility --posture POS2 --values   # with the fractions
    python -m aara.survey.visibility --json

"Rolling" balls cannot be staged at rest: the table does not care about the robot's
reactions while a ball rolls, and the ball at rest at the end (POS3, POS4) is staged.
Off-task situations (a dropped ball) are not staged either: the tutor resets them.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aara.tutor.situations import TABLES, Situation, classify
from aara.world.base import ARM_POSTURES, BALLS, HAND_STATES, SceneState

if TYPE_CHECKING:
    from aara.perception import Grid

Reaction = tuple[str | None, str | None]  # (arm, hand); None: the tutor does not care

#: Where a ball can be staged at rest, as the tutor's table names it (``"POS5"``: resting
#: in the open hand, staged as ``"hand"``; ``"out"``: not placed).
STAGEABLE = ("POS1", "POS3", "POS4", "POS6", "POS5", "held", "out")


@dataclass(frozen=True)
class Recipe:
    """How to stage some states of the table: the balls, the hand, the arm postures.

    Attributes
    ----------
    env : str
        The environment whose table names what is staged (E1, E2, E3).
    balls : mapping
        Where the balls are (``MujocoTabletop.stage`` places); missing: off the table.
        Kept as ``((ball, place), ...)``.
    holding : str or None
        The ball held in the closed hand.
    hands : tuple of str
        The hand states to stage: ``"open"``, ``"closed"`` (on nothing, or on the held
        ball).
    postures : tuple of str
        The arm postures to stage.
    """

    env: str
    balls: Mapping[str, str] | tuple[tuple[str, str], ...] = ()
    holding: str | None = None
    hands: tuple[str, ...] = HAND_STATES
    postures: tuple[str, ...] = ARM_POSTURES

    def __post_init__(self) -> None:
        if self.env not in TABLES:
            raise ValueError(f"Recipe.env: unknown environment {self.env!r}")
        balls = tuple(dict(self.balls).items())
        object.__setattr__(self, "balls", balls)
        for b, _ in balls:
            if b not in BALLS:
                raise ValueError(f"Recipe.balls: unknown ball {b!r}; expected one of {BALLS}")
        for h in self.hands:
            if h not in HAND_STATES:
                raise ValueError(f"Recipe.hands: unknown hand state {h!r}")
        for p in self.postures:
            if p not in ARM_POSTURES:
                raise ValueError(f"Recipe.postures: unknown posture {p!r}")
        if self.holding is not None and self.hands != ("closed",):
            raise ValueError("Recipe: a held ball needs hands=('closed',)")

    @property
    def label(self) -> str:
        """The recipe in words (for errors)."""
        balls = ", ".join(f"{b} {w}" for b, w in self.balls) or "no balls"
        held = f", holding {self.holding}" if self.holding else ""
        return f"{self.env} with {balls}{held}"


_CLOSED = ("closed",)

#: The staging recipes: every situation of the tutor's tables that can be staged at rest.
RECIPES: tuple[Recipe, ...] = (
    Recipe("E1", {"green": "POS1"}),
    Recipe("E1", {}, "green", _CLOSED),
    Recipe("E1", {"green": "POS3"}),
    Recipe("E2", {"green": "POS3"}),
    Recipe("E2", {"green": "POS3", "blue": "hand"}, hands=("open",), postures=("POS5",)),
    Recipe("E2", {"green": "POS3"}, "blue", _CLOSED),
    Recipe("E2", {"green": "POS3", "blue": "POS4"}),
    Recipe("E3", {"blue": "POS3"}),
    Recipe("E3", {"green": "POS1", "blue": "POS3"}),
    Recipe("E3", {"blue": "POS3"}, "green", _CLOSED),
    Recipe("E3", {"blue": "POS3", "green": "POS4"}),
)


@dataclass(frozen=True)
class Staged:
    """One recipe staged with the arm at one posture and the hand in one state.

    Attributes
    ----------
    recipe : Recipe
    arm, hand : str
        The staged posture and hand state.
    situation : Situation
        What the tutor's table sees in the staged scene (``classify``).
    active : tuple of int
        Elements ``>= α``, 0-based.
    values : tuple of float
        Their values.
    grid : aara.perception.Grid
        The grid they were perceived with (names the elements; default the paper's).
    """

    recipe: Recipe
    arm: str
    hand: str
    situation: Situation
    active: tuple[int, ...]
    values: tuple[float, ...]
    grid: Grid | None = None  # None: the paper's 16 x 12

    @property
    def wants(self) -> Reaction:
        """(arm, hand): the reactions the tutor wants here (None: any)."""
        return self.situation.arm, self.situation.hand

    @property
    def label(self) -> str:
        holding = self.recipe.holding
        hand = f"closed on {holding}" if holding else self.hand
        return f"{self.situation.name} | arm {self.arm}, hand {hand}"

    @property
    def names(self) -> list[str]:
        from aara.perception import PAPER_GRID, element_name

        return [element_name(i, self.grid or PAPER_GRID) for i in self.active]


def default_alpha() -> float:
    """α of the paper's parameters (``aara.model.Params.paper().alpha``)."""
    from aara.model import Params

    return float(Params.paper().alpha)


def stage(world, recipe: Recipe, arm: str, hand: str, settle: float = 0.5):
    """Stage ``recipe`` with the arm at ``arm`` and the hand ``hand``; let it come to rest.

    Returns
    -------
    (Observation, SceneState)
        What the robot senses and what a person sees, after ``settle`` s of physics.
    """
    from aara.world.base import DT

    world.stage(arm=arm, hand=hand, balls=dict(recipe.balls), holding=recipe.holding)
    obs = world.observe()
    for _ in range(round(settle / DT)):
        obs = world.advance()
    scene: SceneState = world.scene()
    return obs, scene


def survey(
    world=None,
    perception=None,
    alpha: float | None = None,
    postures: Sequence[str] = ARM_POSTURES,
    recipes: Sequence[Recipe] = RECIPES,
    settle: float = 0.5,
) -> list[Staged]:
    """Stage every recipe at every posture and hand state, classify and perceive it.

    Parameters
    ----------
    world : MujocoTabletop or None
        The world to stage in (a new one if None; it is left in the last state).
    perception : aara.perception.Perception or None
        The perceptual system (the default one if None).
    alpha : float or None
        The threshold (default: :func:`default_alpha`).
    postures : sequence of str
        Restrict the arm postures.
    recipes : sequence of Recipe
        What to stage (default: :data:`RECIPES`).
    settle : float
        Robot time (s) run after staging, so that balls and parts are at rest.

    Returns
    -------
    list of Staged
    """
    from aara.perception import Perception
    from aara.world.mujoco_world import MujocoTabletop

    for p in postures:
        if p not in ARM_POSTURES:
            raise ValueError(f"unknown posture {p!r}; expected one of {ARM_POSTURES}")
    alpha = default_alpha() if alpha is None else float(alpha)
    own = world is None
    world = MujocoTabletop() if own else world
    perception = Perception() if perception is None else perception
    out = []
    try:
        for r in recipes:
            for arm in r.postures:
                if arm not in postures:
                    continue
                for hand in r.hands:
                    obs, scene = stage(world, r, arm, hand, settle)
                    p = perception(obs)
                    idx = tuple(int(i) for i in np.flatnonzero(p >= alpha))
                    values = tuple(float(p[i]) for i in idx)
                    sit = classify(r.env, scene)
                    grid = getattr(perception, "grid", None)
                    out.append(Staged(r, arm, hand, sit, idx, values, grid))
    finally:
        if own:
            world.close()
    return out


@dataclass(frozen=True)
class Problem:
    """A violation: unseen, alike, or staged off the task."""

    kind: str  # "unseen", "alike" or "off-task"
    unit: str | None
    first: Staged
    second: Staged | None = None

    def __str__(self) -> str:
        if self.kind == "unseen":
            return f"UNSEEN: no element >= alpha in [{self.first.label}]"
        if self.kind == "off-task":
            return (
                f"OFF-TASK: [{self.first.label}] staged from [{self.first.recipe.label}] is "
                "no situation the tutor teaches"
            )
        assert self.second is not None
        return (
            f"ALIKE: [{self.first.label}] and [{self.second.label}] look the same "
            f"({' '.join(self.first.names)}) but the {self.unit} should do "
            f"{self.first.situation.appropriate(self.unit)} vs "
            f"{self.second.situation.appropriate(self.unit)}"
        )


def check(staged: Sequence[Staged]) -> list[Problem]:
    """The violations among staged states: unseen ones, alike ones that need different
    reactions, and states that are no situation the tutor teaches (off the task)."""
    problems = [Problem("unseen", None, s) for s in staged if not s.active]
    problems += [Problem("off-task", None, s) for s in staged if s.situation.phase < 0]
    for unit in ("arm", "hand"):
        by_look: dict[tuple[int, ...], list[Staged]] = {}
        for s in staged:
            if s.situation.appropriate(unit) is not None:
                by_look.setdefault(s.active, []).append(s)
        for group in by_look.values():
            for i, a in enumerate(group):
                for b in group[i + 1 :]:
                    if a.situation.appropriate(unit) != b.situation.appropriate(unit):
                        problems.append(Problem("alike", unit, a, b))
    return problems


def stageable(env: str) -> tuple[str, ...]:
    """The situations of ``env``'s table that can be staged at rest: not off the task
    (the tutor resets those), and not needing a rolling ball."""
    t = TABLES[env]
    return tuple(
        t.name_of(row)
        for row in t.rows
        if row.phase is not None
        and all(any(p in STAGEABLE for p in places) for places in row.when.at.values())
    )


def unstaged(staged: Sequence[Staged]) -> list[str]:
    """The stageable situations of the tutor's tables that no staged state is in."""
    seen = {s.situation.name for s in staged}
    return [name for env in TABLES for name in stageable(env) if name not in seen]


def margins(staged: Sequence[Staged]) -> dict[str, tuple[int, Staged, Staged] | None]:
    """For each unit, the pair that must differ but differs in the fewest active elements."""
    out: dict[str, tuple[int, Staged, Staged] | None] = {}
    for unit in ("arm", "hand"):
        best = None
        rel = [s for s in staged if s.situation.appropriate(unit) is not None]
        for i, a in enumerate(rel):
            for b in rel[i + 1 :]:
                if a.situation.appropriate(unit) != b.situation.appropriate(unit):
                    n = len(set(a.active) ^ set(b.active))
                    if best is None or n < best[0]:
                        best = (n, a, b)
        out[unit] = best
    return out


def _json(alpha, staged, problems, missing, marg) -> str:
    return json.dumps(
        {
            "alpha": alpha,
            "staged": [
                {
                    "env": s.recipe.env,
                    "situation": s.situation.name,
                    "arm": s.arm,
                    "hand": s.hand,
                    "holding": s.recipe.holding,
                    "active": list(s.active),
                    "names": s.names,
                    "values": [round(v, 3) for v in s.values],
                    "wants": {"arm": s.wants[0], "hand": s.wants[1]},
                }
                for s in staged
            ],
            "problems": [str(p) for p in problems],
            "unstaged": missing,
            "margins": {
                u: None if m is None else {"differ": m[0], "a": m[1].label, "b": m[2].label}
                for u, m in marg.items()
            },
            "ok": not problems and not missing,
        },
        indent=1,
    )


def _print_table(alpha: float, staged: Sequence[Staged], values: bool) -> None:
    print(f"elements >= alpha = {alpha} (p: hand, g/b: green/blue cell = col*12 + row)")
    width = max(len(s.situation.name) for s in staged)
    last = None
    for s in staged:
        name = s.situation.name
        head = f"{name:<{width}}" if name != last else " " * width
        last = name
        hand = f"closed on {s.recipe.holding}" if s.recipe.holding else s.hand
        want = f"arm->{s.wants[0] or '-'} hand->{s.wants[1] or '-'}"
        seen = [f"{n}:{v:.2f}" if values else n for n, v in zip(s.names, s.values, strict=True)]
        print(f"{head}  arm {s.arm}  hand {hand:<15} {want:<24} {' '.join(seen) or '(none)'}")


def main(argv: list[str] | None = None) -> int:
    """Print what the robot sees in each situation of the tutor's table, and check it."""
    ap = argparse.ArgumentParser(
        prog="aara situations",
        description="Stage each situation of the tutor's table with the arm at each posture, "
        "print the elements >= alpha (p: proprioceptive, g/b: green/blue cells, 0-based, "
        "cell = col*12 + row) and check that every situation is seen and that situations "
        "needing different reactions look different.",
    )
    ap.add_argument(
        "--posture",
        action="append",
        choices=ARM_POSTURES,
        help="only this arm posture (repeatable)",
    )
    from aara.argtypes import float_in

    ap.add_argument(
        "--alpha",
        type=float_in(0),
        default=None,
        help="threshold >= 0; above 1 nothing is seen (default: paper's)",
    )
    ap.add_argument(
        "--values",
        action="store_true",
        help="print each active element's value (how far above alpha)",
    )
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    alpha = default_alpha() if args.alpha is None else args.alpha
    postures = args.posture or ARM_POSTURES
    staged = survey(alpha=alpha, postures=postures)
    problems = check(staged)
    # with some postures left out, some situations are not staged on purpose
    missing = unstaged(staged) if set(postures) == set(ARM_POSTURES) else []
    marg = margins(staged)
    if args.json:
        print(_json(alpha, staged, problems, missing, marg))
        return 1 if problems or missing else 0
    _print_table(alpha, staged, args.values)
    for unit, m in marg.items():
        if m is not None:
            print(
                f"closest pair for the {unit}: {m[0]} element(s) differ: "
                f"[{m[1].label}] vs [{m[2].label}]"
            )
    if problems or missing:
        print(f"{len(problems) + len(missing)} problem(s):", file=sys.stderr)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
        for name in missing:
            print(f"  UNSTAGED: no recipe stages [{name}]", file=sys.stderr)
        return 1
    print(
        f"ok: all {len(staged)} staged situations are seen, and those that need different "
        "reactions look different"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
