"""A scaling study as a file: a TOML study file → a validated grid of runs (``aara sweep``).

The study asks the paper's open question (docs/design.md §5): as the number of tasks
grows, do accumulated reactions overlap constructively (a new task right at first sight,
or learned with fewer NPs) or destructively (an old task lost)? Each run teaches N tasks
*cumulatively* in one order t1..tN (:func:`cumulative_protocol`)::

    learn t1; learn t2, revisit t1; learn t3, revisit t1, t2; ... learn tN, revisit t1..tN-1

which is the paper's protocol for three tasks (E1; E2, E1; E3, E1, E2) without its E4.

The study file (docs/scaling.md, "Writing a study")::

    name = "default"                 # optional; default the file's stem
    description = "..."              # optional
    seed = 0                         # the study's seed: draws the random task orders
    world = "abstract"               # or a list: a world of aara.experiment.run.WORLDS
    calibration = "family"           # optional, the fast world's only: its table, a name of
                                     # aara.world.calibration.CALIBRATIONS or a file
                                     # (relative to the study file); default its own
    tasks = ["E1", "E2", "E3"]       # the pool: shipped names or task files (.toml,
                                     # relative to the study file)
    learners = ["aara", "tamer"]     # names of aara.learners.registry.NAMES
    rules = ["threshold", "multiplicative"]   # AARA's update rules (learner "aara")
    seeds = "0-4"                    # or a list of integers: every run's seed

    [orders]
    random = 4                       # distinct random orders of the whole pool
    list = [["E3", "E1", "E2"]]      # and/or orders given (distinct tasks of the pool)

    [protocol]
    n_tasks = 3                      # N (or a list); default the whole pool
    max_trials = 25                  # cap on trials per visit (or a list)
    leave_after = 4                  # NP-free trials in a row that end a visit (or a list)
    max_steps = 5000                 # optional cap on a run's time-steps (a run that
                                     # reaches it ends "max_steps"); default one no run
                                     # reaches while the tutor makes progress

The grid is every combination of world × max_trials × leave_after × n_tasks ×
learner (× rule, for AARA) × order × seed; runs that come out the same (two orders with
the same first N tasks) are made once. Each run's id (:attr:`RunSpec.run_id`) is derived
from everything that decides its results (:func:`aara.experiment.run.settings` and the
seed), so the same inputs always give the same id, on any machine; its run folder's
``config.json`` records those inputs whole. A calibration enters as its table's name (or
file name) and the digest of its contents: the same name with other contents is another
run; a study without one gives the ids it gave before the field existed.

A mistake in a study file is a :class:`StudyFileError` naming the file, the field and
the reason; task and world names are checked against what this installation has.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aara.experiment.protocol import Protocol, VisitPlan
from aara.tutor.scripted import TutorTiming
from aara.tutor.table import Table

__all__ = [
    "DEFAULT_STUDY",
    "RULES",
    "STUDIES",
    "RunSpec",
    "Study",
    "StudyFileError",
    "cumulative_protocol",
    "load_study",
    "parse_study",
    "study_path",
    "visit_roles",
]

#: AARA's update rules, and the learner name of each (:data:`aara.experiment.run.AARA_LEARNERS`).
RULES = {"threshold": "aara", "multiplicative": "aara-multiplicative"}
#: The shipped studies (``aara sweep NAME``; docs/scaling.md, "The shipped studies"):
#: ``default`` (AARA's two rules over the 12-task family on the fast world, family table),
#: ``paper-tasks`` (the same over E1-E3 on the abstract world) and ``baselines`` (the
#: family with Ashby's two and TAMER beside AARA).
STUDIES = ("default", "paper-tasks", "baselines")
#: The shipped default study (``aara sweep default``).
DEFAULT_STUDY = Path(__file__).with_name("studies") / "default.toml"


def study_path(study: str | Path) -> Path:
    """The file of a study: a name of :data:`STUDIES` that is not a file here is the
    shipped one; anything else the file itself."""
    path = Path(study)
    if str(study) in STUDIES and not path.exists():
        return DEFAULT_STUDY.with_name(f"{study}.toml")
    return path


#: The most runs one study may make (a typo like ``seeds = "0-99999"`` is refused).
MAX_RUNS = 100_000

_TOP = {
    "name",
    "description",
    "seed",
    "world",
    "calibration",
    "tasks",
    "learners",
    "rules",
    "seeds",
    "orders",
    "protocol",
}
_ORDERS = {"random", "list"}
_PROTOCOL = {"n_tasks", "max_trials", "leave_after", "max_steps"}


class StudyFileError(ValueError):
    """A study file that cannot be used: its ``file``, ``field`` (dotted, e.g.
    ``"orders.random"``; None: the file as a whole) and ``reason``; ``str()`` is
    ``"file: field: reason"``."""

    def __init__(self, file: str, field: str | None, reason: str) -> None:
        self.file, self.field, self.reason = str(file), field, reason
        super().__init__(f"{file}: {field}: {reason}" if field else f"{file}: {reason}")


# --------------------------------------------------------------------------- the protocol
def cumulative_protocol(
    order: Sequence[str],
    tasks: Sequence[Table] | Mapping[str, Table] | None = None,
    max_trials: int = 25,
    leave_after: int = 4,
) -> Protocol:
    """Teach ``order`` (t1..tN) cumulatively: learn t1; learn t2 then revisit t1; learn
    t3 then revisit t1, t2; ...; learn tN then revisit t1..tN-1 (N(N+1)/2 visits).

    Every visit is a main-phase visit of the paper's kind (:class:`VisitPlan`): left after
    ``leave_after`` NP-free trials in a row, or after ``max_trials`` (not learned; the run
    goes on). For ``("E1", "E2", "E3")`` it is the paper's main phase with the revisits
    in order: E1; E2, E1; E3, E1, E2.

    Raises
    ------
    ValueError
        An empty order, a task twice, a task not among ``tasks``, or bad trial counts.
    """
    order = list(order)
    if not order:
        raise ValueError("a cumulative protocol needs at least one task")
    if len(set(order)) != len(order):
        raise ValueError(f"a cumulative protocol teaches each task once: {order}")
    visits = []
    for k, env in enumerate(order):
        visits.append(VisitPlan(env, "main", leave_after, max_trials))
        visits.extend(VisitPlan(e, "main", leave_after, max_trials) for e in order[:k])
    return Protocol(tuple(visits), tasks)


@dataclass(frozen=True)
class VisitRole:
    """What one visit of a cumulative protocol is for.

    Attributes
    ----------
    round : int
        k: the visit belongs to the k-th round (learning t_k, then revisiting t1..t_{k-1}).
    env : str
        The task visited.
    position : int
        The task's place in the order (1 = t1).
    kind : str
        ``"new"`` (its first visit, in round ``position``) or ``"revisit"``.
    later_tasks : int
        How many tasks were taught after this one before this visit (``round - position``;
        0 for a new task).
    """

    round: int
    env: str
    position: int
    kind: str
    later_tasks: int


def visit_roles(order: Sequence[str]) -> list[VisitRole]:
    """The roles of the visits of :func:`cumulative_protocol` ``(order)``, in order."""
    out = []
    for k, env in enumerate(order, 1):
        out.append(VisitRole(k, env, k, "new", 0))
        out.extend(VisitRole(k, e, i, "revisit", k - i) for i, e in enumerate(order[: k - 1], 1))
    return out


def max_steps_for_tasks(protocol: Protocol, timing: TutorTiming | None = None) -> int:
    """The cap on a run's time-steps that no run of ``protocol`` reaches while the tutor
    makes progress: :func:`aara.experiment.compare.max_steps_for`'s rule (the sum over
    visits of ``max_trials`` x (the task's phases + 1) x the tutor's ``stuck`` time),
    with each task's phases read from the protocol's own tasks (task files too)."""
    timing = timing or TutorTiming()
    stuck = timing.steps(timing.stuck)
    return sum(
        v.max_trials * (len(protocol.task(v.env).phases) + 1) * stuck for v in protocol.visits
    )


# --------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class RunSpec:
    """One run of a study: everything that decides its results, and its id.

    Attributes
    ----------
    index : int
        Its place in the study's grid (the order of the table's rows).
    learner : str
        A name of :data:`aara.learners.registry.NAMES` (``"aara-multiplicative"`` is
        AARA with the multiplicative rule).
    rule : str
        AARA's update rule (``"threshold"`` or ``"multiplicative"``), ``""`` for a baseline.
    world : str
    order : tuple of str
        The N tasks taught, in order.
    seed : int
    max_trials, leave_after : int
    max_steps : int
        The run's cap on time-steps (:func:`max_steps_for_tasks`).
    tasks : dict
        The tasks' contents, name → task-file data (:func:`aara.tutor.taskfile.table_to_data`).
    settings : dict
        :func:`aara.experiment.run.settings` of the run, as it reads back from JSON
        (``aara sweep --resume`` checks a kept run's ``config.json`` against it).
    run_id : str
        ``<learner>-N<N>-s<seed>-<12 hex digits of the inputs' SHA-256>``.
    calibration : str or None
        The fast world's table (a name of :data:`aara.world.calibration.CALIBRATIONS`, or
        a file's absolute path: the workers must see it), None for the world's own; its
        record (name and digest) is ``settings["calibration"]``.
    """

    index: int
    learner: str
    rule: str
    world: str
    order: tuple[str, ...]
    seed: int
    max_trials: int
    leave_after: int
    max_steps: int
    tasks: dict[str, Any] = field(repr=False)
    settings: dict[str, Any] = field(repr=False)
    run_id: str = ""
    calibration: str | None = None

    @property
    def n_tasks(self) -> int:
        return len(self.order)

    def protocol(self) -> Protocol:
        """The run's :func:`cumulative_protocol`, with its tasks rebuilt from their data."""
        from aara.tutor.taskfile import table_from_data

        tables = [table_from_data(self.tasks[name], f"<{name}>") for name in self.order]
        return cumulative_protocol(self.order, tables, self.max_trials, self.leave_after)

    def inputs(self) -> dict[str, Any]:
        """What ``plan.json`` records of the run (its settings are in its ``config.json``)."""
        given = {"calibration": self.settings["calibration"]} if self.calibration else {}
        return {
            "run_id": self.run_id,
            "index": self.index,
            "learner": self.learner,
            "rule": self.rule,
            "world": self.world,
            "order": list(self.order),
            "n_tasks": self.n_tasks,
            "seed": self.seed,
            "max_trials": self.max_trials,
            "leave_after": self.leave_after,
            "max_steps": self.max_steps,
            **given,
        }


def run_id(learner: str, n_tasks: int, seed: int, settings: Mapping[str, Any]) -> str:
    """A run's id from everything that decides its results (``settings`` and ``seed``).

    A ``"calibration"`` of None (the fast world given no table) and the paper's
    ``"grid"`` ``[16, 12]`` are left out, so such a run keeps the id it had before runs
    recorded them."""
    if settings.get("calibration", 0) is None:
        settings = {k: v for k, v in settings.items() if k != "calibration"}
    if settings.get("grid") == [16, 12]:
        settings = {k: v for k, v in settings.items() if k != "grid"}
    blob = json.dumps({"seed": seed, "settings": settings}, sort_keys=True, ensure_ascii=True)
    digest = hashlib.sha256(blob.encode()).hexdigest()[:12]
    return f"{learner}-N{n_tasks}-s{seed}-{digest}"


@dataclass(frozen=True)
class Study:
    """A study file, read and checked (:func:`load_study`).

    Attributes
    ----------
    name, description : str
    file : str
        Where it was read from.
    text : str
        The file's text (``aara sweep`` copies it into its folder).
    seed : int
    worlds, learners, rules : tuple of str
    calibration : str or None
        The fast world's table: a name of :data:`aara.world.calibration.CALIBRATIONS`,
        or a file's absolute path; None: the world's own (every world is then ``"fast"``).
    tasks : dict of str to Table
        The pool, in the file's order.
    orders : tuple of tuple of str
        The listed orders, then the random ones.
    seeds : tuple of int
    n_tasks, max_trials, leave_after : tuple of int
    max_steps : int or None
        The cap on a run's time-steps (None: :func:`max_steps_for_tasks` of each run).
    """

    name: str
    description: str
    file: str
    text: str
    seed: int
    worlds: tuple[str, ...]
    learners: tuple[str, ...]
    rules: tuple[str, ...]
    tasks: dict[str, Table] = field(repr=False)
    orders: tuple[tuple[str, ...], ...] = ()
    seeds: tuple[int, ...] = ()
    n_tasks: tuple[int, ...] = ()
    max_trials: tuple[int, ...] = ()
    leave_after: tuple[int, ...] = ()
    max_steps: int | None = None
    calibration: str | None = None

    def learner_rules(self) -> list[tuple[str, str]]:
        """(learner name, rule) for every learner of the grid: ``"aara"`` once per rule."""
        out = []
        for name in self.learners:
            if name == "aara":
                out.extend((RULES[r], r) for r in self.rules)
            elif name == "aara-multiplicative":
                out.append((name, "multiplicative"))
            else:
                out.append((name, ""))
        return out

    def runs(self) -> list[RunSpec]:
        """The grid, in its order (world, max_trials, leave_after, n_tasks, learner,
        order, seed); runs with the same inputs once."""
        from aara.experiment.aggregate import _comparable
        from aara.experiment.run import settings
        from aara.tutor.taskfile import table_to_data

        data = {name: table_to_data(t) for name, t in self.tasks.items()}
        out: list[RunSpec] = []
        seen: set[str] = set()
        combos = itertools.product(
            self.worlds,
            self.max_trials,
            self.leave_after,
            self.n_tasks,
            self.learner_rules(),
            self.orders,
            self.seeds,
        )
        for world, trials, leave, n, (learner, rule), order, seed in combos:
            order = order[:n]
            protocol = cumulative_protocol(order, [self.tasks[e] for e in order], trials, leave)
            cap = self.max_steps or max_steps_for_tasks(protocol)
            shared = _comparable(
                settings(
                    world=world,
                    protocol=protocol,
                    max_steps=cap,
                    learner=learner,
                    calibration=self.calibration,
                )
            )
            rid = run_id(learner, n, seed, shared)
            if rid in seen:
                continue
            seen.add(rid)
            out.append(
                RunSpec(
                    index=len(out),
                    learner=learner,
                    rule=rule,
                    world=world,
                    order=tuple(order),
                    seed=seed,
                    max_trials=trials,
                    leave_after=leave,
                    max_steps=cap,
                    tasks={e: data[e] for e in order},
                    settings=shared,
                    run_id=rid,
                    calibration=self.calibration,
                )
            )
        return out


# --------------------------------------------------------------------------- reading
class _Checker:
    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, field: str | None, reason: str) -> StudyFileError:
        return StudyFileError(self.file, field, reason)

    def int_(self, value: Any, field: str, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self.fail(field, f"must be an integer in {lo}..{hi}, got {value!r}")
        return value

    def str_(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(field, f"must be a non-empty string, got {value!r}")
        return value

    def one_or_list(self, value: Any, field: str, each: Any) -> tuple[Any, ...]:
        """A value or a non-empty list of distinct values, each checked by ``each``."""
        items = value if isinstance(value, list) else [value]
        if not items:
            raise self.fail(field, "must not be an empty list")
        out = tuple(
            each(v, f"{field}[{i}]" if isinstance(value, list) else field)
            for i, v in enumerate(items)
        )
        if len(set(out)) != len(out):
            raise self.fail(field, f"names a value twice: {list(out)}")
        return out

    def keys(self, table: Any, allowed: set[str], where: str | None) -> None:
        if not isinstance(table, dict):
            raise self.fail(where, f"must be a table, got {table!r}")
        unknown = sorted(set(table) - allowed)
        if unknown:
            field = f"{where}.{unknown[0]}" if where else unknown[0]
            raise self.fail(field, f"unknown field; expected one of {', '.join(sorted(allowed))}")


def _seeds(c: _Checker, value: Any) -> tuple[int, ...]:
    from aara.experiment.aggregate import MAX_SEED, parse_seeds

    if isinstance(value, str):
        try:
            return tuple(parse_seeds(value))
        except ValueError as exc:
            raise c.fail("seeds", str(exc)) from None
    if not isinstance(value, list) or not value:
        raise c.fail("seeds", f"must be a non-empty list of integers or like '0-9', got {value!r}")
    out = tuple(c.int_(s, f"seeds[{i}]", 0, MAX_SEED) for i, s in enumerate(value))
    if len(set(out)) != len(out):
        raise c.fail("seeds", f"names a seed twice: {list(out)}")
    return out


def _tasks(c: _Checker, value: Any, base: Path) -> dict[str, Table]:
    from aara.tutor.taskfile import TaskFileError, _is_path, load_task

    if not isinstance(value, list) or not value:
        raise c.fail("tasks", f"must be a non-empty list of task names or files, got {value!r}")
    out: dict[str, Table] = {}
    for i, spec in enumerate(value):
        spec = c.str_(spec, f"tasks[{i}]")
        path = base / spec if _is_path(spec) and not Path(spec).is_absolute() else spec
        try:
            table = load_task(path)
        except TaskFileError as exc:
            raise c.fail(f"tasks[{i}]", str(exc)) from None
        if table.env in out:
            raise c.fail(f"tasks[{i}]", f"another task of the pool is named {table.env!r}")
        out[table.env] = table
    return out


def _calibration(c: _Checker, value: Any, worlds: Sequence[str], base: Path) -> str:
    """The study's ``calibration``: a shipped table's name, or a file (relative to
    ``base``) as an absolute path; only for studies on the fast world alone."""
    from aara.world.calibration import (
        CALIBRATIONS,
        Calibration,
        CalibrationError,
        resolve_calibration,
    )

    spec = c.str_(value, "calibration")
    other = [w for w in worlds if w != "fast"]
    if other:
        raise c.fail("calibration", f"is the fast world's table; world {other[0]!r} has none")
    if spec in CALIBRATIONS:
        return spec
    path = Path(spec) if Path(spec).is_absolute() else base / spec
    try:
        path = resolve_calibration(path).resolve()
    except CalibrationError:
        raise c.fail(
            "calibration",
            f"{spec!r} is neither a shipped table ({', '.join(CALIBRATIONS)}) nor a file",
        ) from None
    try:
        Calibration.load(path)  # every run would fail on a file that is not a table
    except CalibrationError as exc:
        raise c.fail("calibration", str(exc)) from None
    return str(path)


def _random_orders(pool: Sequence[str], count: int, seed: int) -> list[tuple[str, ...]]:
    """``count`` distinct random orders of ``pool`` from ``seed`` (every order is drawn
    with the same generator, so the first k of ``count`` are those of ``k``)."""
    rng = np.random.default_rng(seed)
    out: list[tuple[str, ...]] = []
    seen: set[tuple[str, ...]] = set()
    while len(out) < count:
        order = tuple(pool[i] for i in rng.permutation(len(pool)))
        if order not in seen:
            seen.add(order)
            out.append(order)
    return out


def parse_study(text: str, file: str = "<study>", base: str | Path | None = None) -> Study:
    """A study from the text of a study file (task files relative to ``base``, default the
    current folder).

    Raises
    ------
    StudyFileError
        Not TOML; an unknown or missing field; a value of the wrong kind or range; an
        unknown world, learner, rule or task; an order that is not of distinct tasks of
        the pool; more random orders than the pool has; N larger than an order; more
        than :data:`MAX_RUNS` runs.
    """
    from aara.experiment.run import WORLDS
    from aara.learners.registry import NAMES

    c = _Checker(file)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise c.fail(None, f"not TOML: {exc}") from None
    c.keys(data, _TOP, None)
    for key in ("world", "tasks", "seeds", "orders"):
        if key not in data:
            raise c.fail(key, "missing (docs/scaling.md, 'Writing a study')")
    name = c.str_(data.get("name", Path(file).stem), "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise c.fail("description", f"must be a string, got {description!r}")
    seed = c.int_(data.get("seed", 0), "seed", 0, 2**32 - 1)

    def world(v: Any, f: str) -> str:
        if v not in WORLDS:
            raise c.fail(f, f"unknown world {v!r}; this installation has {', '.join(WORLDS)}")
        return v

    worlds = c.one_or_list(data["world"], "world", world)
    base_dir = Path(base) if base is not None else Path(".")
    calibration = (
        _calibration(c, data["calibration"], worlds, base_dir) if "calibration" in data else None
    )

    def learner(v: Any, f: str) -> str:
        if v not in NAMES:
            raise c.fail(f, f"unknown learner {v!r}; learners are {', '.join(NAMES)}")
        return v

    learners = c.one_or_list(data.get("learners", ["aara"]), "learners", learner)

    def rule(v: Any, f: str) -> str:
        if v not in RULES:
            raise c.fail(f, f"unknown rule {v!r}; AARA's rules are {', '.join(RULES)}")
        return v

    if "rules" in data and "aara" not in learners:
        raise c.fail("rules", "are the rules of learner 'aara', which is not among learners")
    rules = c.one_or_list(data.get("rules", ["threshold"]), "rules", rule)
    if "aara-multiplicative" in learners and "aara" in learners and "multiplicative" in rules:
        raise c.fail(
            "learners",
            "'aara-multiplicative' is 'aara' with rule 'multiplicative', which rules has too",
        )
    seeds = _seeds(c, data["seeds"])
    tasks = _tasks(c, data["tasks"], base_dir)
    pool = tuple(tasks)

    orders_data = data["orders"]
    c.keys(orders_data, _ORDERS, "orders")
    if not orders_data:
        raise c.fail("orders", "give random = K (orders drawn from seed) and/or list = [[...]]")
    listed: list[tuple[str, ...]] = []
    if "list" in orders_data:
        lst = orders_data["list"]
        if not isinstance(lst, list) or not lst:
            raise c.fail("orders.list", f"must be a non-empty list of orders, got {lst!r}")
        for i, order in enumerate(lst):
            f = f"orders.list[{i}]"
            if not isinstance(order, list) or not order:
                raise c.fail(f, f"must be a non-empty list of task names, got {order!r}")
            for e in order:
                if e not in tasks:
                    raise c.fail(f, f"{e!r} is not a task of the pool ({', '.join(pool)})")
            if len(set(order)) != len(order):
                raise c.fail(f, f"names a task twice: {order}")
            if tuple(order) in listed:
                raise c.fail(f, f"the same order as orders.list[{listed.index(tuple(order))}]")
            listed.append(tuple(order))
    drawn: list[tuple[str, ...]] = []
    if "random" in orders_data:
        most = math.factorial(len(pool)) if len(pool) <= 12 else MAX_RUNS
        count = c.int_(orders_data["random"], "orders.random", 1, min(most, MAX_RUNS))
        drawn = [o for o in _random_orders(pool, count, seed) if o not in listed]
    orders = tuple(listed + drawn)

    proto = data.get("protocol", {})
    c.keys(proto, _PROTOCOL, "protocol")
    shortest = min(len(o) for o in orders)
    n_tasks = c.one_or_list(
        proto.get("n_tasks", shortest if listed else len(pool)),
        "protocol.n_tasks",
        lambda v, f: c.int_(v, f, 1, shortest),
    )
    max_trials = c.one_or_list(
        proto.get("max_trials", 25), "protocol.max_trials", lambda v, f: c.int_(v, f, 1, 10**6)
    )
    leave_after = c.one_or_list(
        proto.get("leave_after", 4),
        "protocol.leave_after",
        lambda v, f: c.int_(v, f, 1, min(max_trials)),
    )
    max_steps = proto.get("max_steps")
    if max_steps is not None:
        max_steps = c.int_(max_steps, "protocol.max_steps", 1, 10**9)
    study = Study(
        name=name,
        description=description,
        file=file,
        text=text,
        seed=seed,
        worlds=worlds,
        learners=learners,
        rules=rules,
        tasks=tasks,
        orders=orders,
        seeds=seeds,
        n_tasks=n_tasks,
        max_trials=max_trials,
        leave_after=leave_after,
        max_steps=max_steps,
        calibration=calibration,
    )
    size = (
        len(worlds)
        * len(max_trials)
        * len(leave_after)
        * len(n_tasks)
        * len(study.learner_rules())
        * len(orders)
        * len(seeds)
    )
    if size > MAX_RUNS:
        raise c.fail(None, f"{size} runs; a study makes at most {MAX_RUNS}")
    return study


def load_study(path: str | Path) -> Study:
    """Read and check the study file ``path`` (its task files are relative to its folder).

    Raises
    ------
    StudyFileError
        The file cannot be read, or :func:`parse_study` refuses it.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise StudyFileError(str(path), None, f"cannot read the study file: {reason}") from None
    return parse_study(text, str(path), base=path.parent)
