"""The tutor's table: situations, as a person at the table names them, and what is right.

This is docs/design.md §4's table ("appropriate reactions", Table I of the paper made
consistent), written as data: one :class:`~aara.tutor.table.Table` per environment
(:data:`TABLES`, read from the shipped task files ``tasks/E1.toml``, ``E2.toml`` and
``E3.toml`` by :mod:`aara.tutor.taskfile`), read by :func:`classify`, which takes the
environment and the :class:`~aara.world.base.SceneState` and returns a
:class:`Situation`: the appropriate reaction of each unit (``None``: the tutor does not
care), how far the trial has got, and what the tutor should do with the balls. The
vocabulary of the descriptions (rows,
conditions, the named rules "grasp" and "release") is :mod:`aara.tutor.table`.

The tutor never sees the model: only balls, arm and hand.
"""

from __future__ import annotations

from types import MappingProxyType

from aara.tutor.table import Situation, Table, arm_at
from aara.tutor.taskfile import shipped
from aara.world.base import SceneState

__all__ = [
    "ENVIRONMENTS",
    "PHASES",
    "TABLES",
    "TASKS",
    "Situation",
    "arm_at",
    "classify",
    "start_layout",
]

#: Each environment's table: the shipped task files (``aara/tutor/tasks/E1.toml`` ...).
TABLES: MappingProxyType[str, Table] = MappingProxyType(shipped())
E1, E2, E3 = (TABLES[env] for env in ("E1", "E2", "E3"))

ENVIRONMENTS: tuple[str, ...] = tuple(TABLES)

#: What each environment's trial is, and its goal (docs/design.md §4, paper Table I).
TASKS: dict[str, str] = {env: t.task for env, t in TABLES.items()}

#: Trial phases (progress) of each environment; the last is "done" once the ball is at rest.
PHASES: dict[str, tuple[str, ...]] = {env: t.phases for env, t in TABLES.items()}


def table(env: str) -> Table:
    """The table of environment ``env``.

    Raises
    ------
    ValueError
        An unknown environment.
    """
    try:
        return TABLES[env]
    except (KeyError, TypeError):
        raise ValueError(f"unknown environment {env!r}; expected one of {ENVIRONMENTS}") from None


def classify(env: str, scene: SceneState) -> Situation:
    """The situation of environment ``env`` that the tutor sees in ``scene``.

    Raises
    ------
    ValueError
        An unknown environment.
    """
    return table(env).classify(scene)


def start_layout(env: str) -> dict[str, str | None]:
    """The balls at the start of a trial of ``env`` (``reset(layout=...)`` form).

    Raises
    ------
    ValueError
        An unknown environment.
    """
    return dict(table(env).start)
