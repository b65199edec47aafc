"""The paper's protocol (docs/design.md §5): which environment, for how long.

E1 → E2 → E1 → E2 → E3 → E1 → E2 → E3, each visit left after ``leave_after`` (4)
consecutive NP-free trials, or after ``max_trials`` (then recorded as not learned, and
the run goes on); then E4: E1, E2, E3 three times, one trial each.

A protocol visits tasks by name: its ``tasks`` (default the shipped E1, E2, E3; any
task files, :mod:`aara.tutor.taskfile`) are what the tutor teaches, and a run records
them whole (:meth:`Protocol.tasks_record`, ``config.json``'s ``"tasks"``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from aara.tutor.table import Table
from aara.tutor.taskfile import shipped, table_to_data

#: The tasks the paper's protocol visits.
PAPER_TASKS = ("E1", "E2", "E3")

PAPER_SEQUENCE = ("E1", "E2", "E1", "E2", "E3", "E1", "E2", "E3")

#: The paper's results to set ours against (docs/design.md §5).
PAPER = {
    "np_total": 27,
    "np_positive": 7,
    "np_negative": 20,
    "steps": 5070,
    "associated_elements": 27,
    "revisit_nps": 0,
}


@dataclass(frozen=True)
class VisitPlan:
    """One visit to an environment.

    ``leave_after`` consecutive NP-free trials end it (learned); ``max_trials`` trials end
    it too (not learned, unless the last ``leave_after`` were NP-free). A visit of the E4
    phase has ``leave_after = 1`` and ``max_trials = 1``: one trial, learned if NP-free.
    """

    env: str
    phase: str = "main"  # "main" or "E4"
    leave_after: int = 4
    max_trials: int = 25

    def __post_init__(self) -> None:
        if not (isinstance(self.env, str) and self.env):
            raise ValueError(f"VisitPlan.env must be a task name, got {self.env!r}")
        if self.leave_after < 1 or self.max_trials < self.leave_after:
            raise ValueError("need 1 <= leave_after <= max_trials")


def _tasks(tasks: Iterable[Table] | Mapping[str, Table] | None) -> tuple[Table, ...]:
    if tasks is None:
        return tuple(shipped().values())
    if isinstance(tasks, Mapping):
        for name, t in tasks.items():
            if not isinstance(t, Table) or t.env != name:
                raise ValueError(f"Protocol.tasks[{name!r}] must be the Table of {name!r}")
        tasks = tasks.values()
    out = tuple(tasks)
    if not out or not all(isinstance(t, Table) for t in out):
        raise ValueError("Protocol.tasks must be Tables (aara.tutor.table), at least one")
    names = [t.env for t in out]
    if len(set(names)) != len(names):
        raise ValueError(f"Protocol.tasks: two tasks have the same name: {names}")
    return out


@dataclass(frozen=True)
class Protocol:
    """A sequence of visits to tasks, and the tasks (by name).

    Parameters
    ----------
    visits : tuple of VisitPlan
    tasks : tuple of Table, optional
        The tasks the visits name (:class:`~aara.tutor.table.Table`, e.g. from
        :func:`aara.tutor.taskfile.load_tasks`; a mapping name -> Table is taken too);
        default the shipped E1, E2, E3.

    Raises
    ------
    ValueError
        No visit; a visit to a task that is not among ``tasks``; two tasks of one name.
    """

    visits: tuple[VisitPlan, ...]
    tasks: tuple[Table, ...] = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "tasks", _tasks(self.tasks))
        object.__setattr__(self, "visits", tuple(self.visits))
        if not self.visits:
            raise ValueError("a protocol needs at least one visit")
        names = self.names
        for v in self.visits:
            if v.env not in names:
                raise ValueError(f"unknown environment {v.env!r}; expected one of {names}")

    @property
    def names(self) -> tuple[str, ...]:
        """The names of its tasks."""
        return tuple(t.env for t in self.tasks)

    def task(self, env: str) -> Table:
        """The task (table) named ``env``.

        Raises
        ------
        ValueError
            No task of that name.
        """
        for t in self.tasks:
            if t.env == env:
                return t
        raise ValueError(f"unknown environment {env!r}; expected one of {self.names}")

    @property
    def tables(self) -> dict[str, Table]:
        """Its tasks by name (what the scripted tutor is given)."""
        return {t.env: t for t in self.tasks}

    @classmethod
    def paper(
        cls,
        max_trials: int = 25,
        leave_after: int = 4,
        e4_cycles: int = 3,
        tasks: Iterable[Table] | Mapping[str, Table] | None = None,
    ) -> Protocol:
        """The paper's run: the eight visits, then E4 (E1, E2, E3 × ``e4_cycles``).

        Raises
        ------
        ValueError
            ``tasks`` without E1, E2 and E3.
        """
        tasks = _tasks(tasks)
        missing = [e for e in PAPER_TASKS if e not in {t.env for t in tasks}]
        if missing:
            raise ValueError(
                f"the paper protocol visits {', '.join(PAPER_TASKS)}; no task "
                f"{', '.join(missing)} among {', '.join(t.env for t in tasks)}"
            )
        main = tuple(VisitPlan(e, "main", leave_after, max_trials) for e in PAPER_SEQUENCE)
        e4 = tuple(VisitPlan(e, "E4", 1, 1) for _ in range(e4_cycles) for e in PAPER_TASKS)
        return cls(main + e4, tasks)

    @classmethod
    def parse(
        cls,
        text: str,
        max_trials: int = 25,
        leave_after: int = 4,
        tasks: Iterable[Table] | Mapping[str, Table] | None = None,
    ) -> Protocol:
        """From a string like ``"E1,E2,E1"`` (names of ``tasks``) or ``"paper"``."""
        if text == "paper":
            return cls.paper(max_trials, leave_after, tasks=tasks)
        envs = [e.strip() for e in text.split(",") if e.strip()]
        return cls(tuple(VisitPlan(e, "main", leave_after, max_trials) for e in envs), tasks)

    def to_dict(self) -> dict[str, Any]:
        """The visits (``config.json``'s ``"protocol"``)."""
        return {"visits": [asdict(v) for v in self.visits]}

    def tasks_record(self) -> dict[str, Any]:
        """The tasks it visits, whole, as task-file contents (``config.json``'s ``"tasks"``;
        :func:`aara.tutor.taskfile.table_to_data`), in the order of :attr:`tasks`."""
        visited = {v.env for v in self.visits}
        return {t.env: table_to_data(t) for t in self.tasks if t.env in visited}


@dataclass
class VisitRecord:
    """What happened in one visit (one row of ``summary.json``'s ``visits``)."""

    env: str
    occurrence: int
    phase: str
    start: int
    steps: int = 0
    trials: int = 0
    np_free_trials: int = 0
    trials_reset: int = 0
    np_positive: int = 0
    np_negative: int = 0
    unteachable: int = 0
    learned: bool | None = None  # None while running
    streak: int = field(default=0, repr=False)

    def end_trial(self, plan: VisitPlan, np_free: bool, reset: bool) -> bool:
        """Count a finished trial; True when the visit is over."""
        self.trials += 1
        if reset:
            self.trials_reset += 1
        if np_free:
            self.np_free_trials += 1
            self.streak += 1
        else:
            self.streak = 0
        if self.streak >= plan.leave_after:
            self.learned = True
            return True
        if self.trials >= plan.max_trials:
            self.learned = False
            return True
        return False

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("streak")
        return d
