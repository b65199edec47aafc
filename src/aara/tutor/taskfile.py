"""Tasks as files: one environment's table (:class:`~aara.tutor.table.Table`) in TOML.

A task file says what a trial of one environment is (docs/design.md §4, "Writing a
task"): the layout at its start, the tutor's own hand actions on the balls, the
situations the tutor tells apart (each by what a person at the table sees) with the
appropriate reaction of each unit or ``"don't care"``, and which situations end a trial
(``done``: the task is complete; ``reset``: off the task, the tutor lays the trial out
again). The paper's environments are the shipped files ``tasks/E1.toml``, ``E2.toml``
and ``E3.toml`` (:func:`shipped`); the family beyond them is ``tasks/family/*.toml``
(:data:`FAMILY`: E1, E2, E3 and the family's own; ``"family"`` names them all in
:func:`load_tasks`); :func:`load_task` reads a shipped name or a path.

The file maps one-to-one onto :class:`~aara.tutor.table.Table`::

    name = "E1"                          # Table.env
    task = "..."                         # Table.task
    phases = ["...", ...]                # Table.phases
    [start]                              # Table.start; "out": off the table
    green = "POS1"
    blue = "out"
    [[setup]]                            # Table.setup: {put = BALL, at = PLACE} or
    remove = "blue"                      # {remove = BALL}, each with an optional when
    when = { not_at = { blue = "out" } }
    [[situation]]                        # a Row
    name = "..."
    when = { at = { green = "held" } }   # or otherwise = true (exactly one situation)
    react = { arm = "POS2", hand = { rule = "release", at = "POS2" } }
    phase = "..."                        # or reset = true (off the task)
    done = false                         # optional
    setup = [{ put = "green", at = "POS1" }]   # optional

Situations are not ordered: no two may match the same scene (checked over
:func:`~aara.tutor.table.seen_scenes`), and the one ``otherwise = true`` situation is the
scene that none of the others matches (it becomes the table's last row). A unit is
*judged* by a task if some situation gives it a reaction (not ``"don't care"``); every
situation must then give that unit a reaction or say ``"don't care"``. A unit no
situation judges may be left out everywhere.

A mistake is a :class:`TaskFileError` naming the file, the line and the reason.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from aara.tutor.table import (
    ALWAYS,
    PUT_PLACES,
    RULES,
    Row,
    Rule,
    Setup,
    Table,
    When,
    seen_scenes,
)
from aara.world.base import BALLS, UNITS, SceneState

__all__ = [
    "DONT_CARE",
    "FAMILY",
    "SHIPPED",
    "TaskFileError",
    "load_task",
    "load_tasks",
    "parse_task",
    "shipped",
    "table_from_data",
    "table_to_data",
    "task_path",
    "trigger_of",
]

#: The folder of the shipped task files.
TASKS_DIR = Path(__file__).with_name("tasks")
#: The shipped tasks, in the paper's order.
SHIPPED: tuple[str, ...] = ("E1", "E2", "E3")
#: The folder of the task family's own files (one task a file, named as the task).
FAMILY_DIR = TASKS_DIR / "family"
#: The task family: the paper's three, then the family's own files (by name).
FAMILY: tuple[str, ...] = (*SHIPPED, *sorted(p.stem for p in FAMILY_DIR.glob("*.toml")))
#: The name of the whole family in :func:`load_tasks` (``--tasks family``).
FAMILY_NAME = "family"
#: A unit's reaction that the tutor does not care about.
DONT_CARE = "don't care"
#: Where a ball is at a trial's start when it is off the table.
OFF_TABLE = "out"
#: A task's name: it names situations ("E1: ...") and the visits of ``--protocol``.
NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*")

_TOP = {"name", "task", "phases", "start", "setup", "situation"}
_TOP_REQUIRED = ("name", "task", "phases", "start", "situation")
_SITUATION = {"name", "when", "otherwise", "react", "phase", "reset", "done", "setup"}
_WHEN = {"at", "not_at", "hand_empty", "hand_state", "arm_settled_at", "condition"}
_SETUP = {"put", "remove", "at", "when"}
_RULE = {"rule", "at"}


class TaskFileError(ValueError):
    """A task file that cannot be read: its ``file``, ``line`` (1-based; None: the file
    as a whole) and ``reason``; ``str()`` is ``"file:line: reason"``."""

    def __init__(self, file: str, line: int | None, reason: str) -> None:
        self.file, self.line, self.reason = str(file), line, reason
        super().__init__(f"{file}:{line}: {reason}" if line else f"{file}: {reason}")


# --------------------------------------------------------------------------- lines
_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")


def _key_re(key: str) -> re.Pattern[str]:
    k = re.escape(key)
    return re.compile(rf"""(?:^|[\s{{,.])(?:{k}|"{k}"|'{k}')\s*(?:=|\.)""")


class _Lines:
    """Finds the line of a key path (``("situation", 2, "when", "at", "green")``) in the
    text: tomllib gives no positions for values. Best effort: the deepest part found."""

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()
        self.headers: list[tuple[int, bool, str]] = []  # (index, array?, dotted name)
        for i, line in enumerate(self.lines):
            m = _HEADER.match(line)
            if m:
                self.headers.append((i, m.group(1) == "[[", m.group(2).replace(" ", "")))

    def _section_end(self, start: int, name: str) -> int:
        for i, _, h in self.headers:
            if i > start and not h.startswith(name + "."):
                return i
        return len(self.lines)

    def find(self, path: tuple[Any, ...]) -> int | None:
        if not path or not self.lines:
            return None
        head, rest = path[0], list(path[1:])
        arrays = [i for i, arr, h in self.headers if arr and h == head]
        if arrays:
            n = rest.pop(0) if rest and isinstance(rest[0], int) else 0
            if n >= len(arrays):
                return None
            lo = arrays[n]
            hi = self._section_end(lo, head)
        else:
            tables = [i for i, arr, h in self.headers if not arr and h == head]
            if tables:
                lo = tables[0]
                hi = self._section_end(lo, head)
            else:
                first = self.headers[0][0] if self.headers else len(self.lines)
                pat = re.compile(rf"^\s*{re.escape(head)}\s*[=.]")
                found = [i for i in range(first) if pat.match(self.lines[i])]
                if not found:
                    return None
                lo, hi = found[0], first
        line = lo
        for part in rest:
            if isinstance(part, int):
                continue
            pat = _key_re(part)
            hit = next((i for i in range(line, hi) if pat.search(self.lines[i])), None)
            if hit is None:
                break
            line = hit
        return line + 1


def _where(path: tuple[Any, ...], data: Mapping[str, Any]) -> str:
    """A key path in words: ``situation 3 ("green held"), when.at.green``."""
    out, keys = [], list(path)
    if len(keys) >= 2 and keys[0] in ("situation", "setup") and isinstance(keys[1], int):
        n = keys[1]
        label = f"{keys[0]} {n + 1}"
        items = data.get(keys[0])
        if keys[0] == "situation" and isinstance(items, list) and n < len(items):
            name = items[n].get("name") if isinstance(items[n], dict) else None
            if isinstance(name, str):
                label += f" ({name!r})"
        out.append(label)
        keys = keys[2:]
    dotted = ""
    for k in keys:
        dotted += f"[{k + 1}]" if isinstance(k, int) else (f".{k}" if dotted else str(k))
    if dotted:
        out.append(dotted)
    return ", ".join(out)


_PY_PREFIX = re.compile(r"^(?:(?:table|row) [^:]*: )?(?:\w+\.\w+(?:\.\w+)?:\s*)?")


def _plain(exc: ValueError) -> str:
    """A vocabulary error without its Python names (``When.at: ``, ``row 'x': ``)."""
    return _PY_PREFIX.sub("", str(exc), count=1)


# --------------------------------------------------------------------------- reading
class _Reader:
    def __init__(self, data: Mapping[str, Any], file: str, lines: _Lines | None) -> None:
        self.data, self.file, self.lines = data, file, lines

    def fail(self, path: tuple[Any, ...], reason: str) -> TaskFileError:
        line = self.lines.find(path) if self.lines is not None else None
        where = _where(path, self.data)
        return TaskFileError(self.file, line, f"{where}: {reason}" if where else reason)

    def line(self, path: tuple[Any, ...]) -> int | None:
        return self.lines.find(path) if self.lines is not None else None

    # ---- shapes
    def table_at(self, value: Any, path: tuple[Any, ...], allowed: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"must be a table, got {value!r}")
        for key in value:
            if key not in allowed:
                raise self.fail(
                    (*path, key), f"unknown key {key!r}; expected one of {sorted(allowed)}"
                )
        return value

    def string(self, value: Any, path: tuple[Any, ...]) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"must be a non-empty string, got {value!r}")
        return value

    def boolean(self, value: Any, path: tuple[Any, ...]) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"must be true or false, got {value!r}")
        return value

    def array(self, value: Any, path: tuple[Any, ...]) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(path, f"must be an array, got {value!r}")
        return value

    # ---- parts
    def when(self, value: Any, path: tuple[Any, ...]) -> When:
        spec = self.table_at(value, path, _WHEN)
        kwargs: dict[str, Any] = {}
        for key, v in spec.items():
            if key in ("at", "not_at"):
                balls = self.table_at(v, (*path, key), set(BALLS))
                fixed = {}
                for ball, places in balls.items():
                    p = (*path, key, ball)
                    if isinstance(places, list):
                        places = [self.string(x, p) for x in places]
                    else:
                        places = self.string(places, p)
                    fixed[ball] = places
                    self.build(When, {key: {ball: places}}, p)
                kwargs[key] = fixed
            else:
                if key == "hand_empty":
                    v = self.boolean(v, (*path, key))
                else:
                    v = self.string(v, (*path, key))
                self.build(When, {key: v}, (*path, key))
                kwargs[key] = v
        return self.build(When, kwargs, path)

    def build(self, cls: type, kwargs: dict[str, Any], path: tuple[Any, ...]) -> Any:
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise self.fail(path, _plain(exc)) from None

    def setups(self, value: Any, path: tuple[Any, ...]) -> tuple[Setup, ...]:
        out = []
        for i, item in enumerate(self.array(value, path)):
            p = (*path, i)
            spec = self.table_at(item, p, _SETUP)
            kinds = [k for k in ("put", "remove") if k in spec]
            if len(kinds) != 1:
                raise self.fail(p, "needs one of put = BALL or remove = BALL")
            kind = kinds[0]
            ball = self.string(spec[kind], (*p, kind))
            if ball not in BALLS:
                raise self.fail((*p, kind), f"unknown ball {ball!r}; expected one of {BALLS}")
            where = None
            if kind == "put":
                if "at" not in spec:
                    raise self.fail(p, f"put needs at = one of {PUT_PLACES}")
                where = self.string(spec["at"], (*p, "at"))
                if where not in PUT_PLACES:
                    raise self.fail(
                        (*p, "at"),
                        f"unknown place {where!r} to put a ball; expected one of {PUT_PLACES}",
                    )
            elif "at" in spec:
                raise self.fail((*p, "at"), "remove takes no 'at'")
            when = self.when(spec["when"], (*p, "when")) if "when" in spec else ALWAYS
            out.append(
                self.build(Setup, {"kind": kind, "ball": ball, "where": where, "when": when}, p)
            )
        return tuple(out)

    def reaction(self, unit: str, value: Any, path: tuple[Any, ...]) -> str | Rule | None:
        if value == DONT_CARE:
            return None
        if isinstance(value, dict):
            spec = self.table_at(value, path, _RULE)
            if set(spec) != _RULE:
                raise self.fail(path, "a rule needs rule = NAME and at = POSTURE")
            name = self.string(spec["rule"], (*path, "rule"))
            if name not in RULES:
                raise self.fail(
                    (*path, "rule"), f"unknown rule {name!r}; expected one of {list(RULES)}"
                )
            rule = self.build(
                Rule, {"name": name, "at": self.string(spec["at"], (*path, "at"))}, (*path, "at")
            )
            if rule.unit != unit:
                raise self.fail(
                    path, f"rule {name!r} gives a reaction of the {rule.unit}, not of the {unit}"
                )
            return rule
        if not isinstance(value, str) or value not in UNITS[unit]:
            raise self.fail(
                path,
                f"unknown reaction {value!r} of the {unit}; expected one of {UNITS[unit]}, "
                f"{DONT_CARE!r} or a rule {{ rule = ..., at = ... }}",
            )
        return value

    def table(self) -> Table:
        data = self.table_at(self.data, (), _TOP)
        for key in _TOP_REQUIRED:
            if key not in data:
                raise TaskFileError(self.file, None, f"no {key!r} (a task needs {_TOP_REQUIRED})")
        name = self.string(data["name"], ("name",))
        if not NAME.fullmatch(name) or name in ("paper", FAMILY_NAME):
            raise self.fail(
                ("name",),
                f"{name!r} is not a task name (a letter, then letters, digits, '_' or '-'; "
                f"not 'paper' or {FAMILY_NAME!r})",
            )
        task = self.string(data["task"], ("task",))
        phases = tuple(self.string(p, ("phases",)) for p in self.array(data["phases"], ("phases",)))
        if not phases or len(set(phases)) != len(phases):
            raise self.fail(("phases",), f"must be distinct names, at least one, got {phases!r}")
        start_spec = self.table_at(data["start"], ("start",), set(BALLS))
        start: dict[str, str | None] = {}
        for ball in BALLS:
            if ball not in start_spec:
                raise self.fail(
                    ("start",), f"no place for the {ball} ball ({OFF_TABLE!r}: off the table)"
                )
            place = self.string(start_spec[ball], ("start", ball))
            if place != OFF_TABLE and place not in PUT_PLACES:
                raise self.fail(
                    ("start", ball),
                    f"unknown place {place!r} for the {ball} ball at the start; expected one "
                    f"of {(*PUT_PLACES, OFF_TABLE)}",
                )
            start[ball] = None if place == OFF_TABLE else place
        setup = self.setups(data["setup"], ("setup",)) if "setup" in data else ()
        items = self.array(data["situation"], ("situation",))
        if not items:
            raise self.fail(("situation",), "a task needs situations")
        rows, otherwise = [], []
        names: dict[str, int] = {}
        for n, item in enumerate(items):
            row, is_otherwise = self.situation(item, n, phases)
            if row.name in names:
                raise self.fail(
                    ("situation", n, "name"),
                    "another situation has this name "
                    f"(line {self.line(('situation', names[row.name]))})",
                )
            names[row.name] = n
            (otherwise if is_otherwise else rows).append((n, row))
        if len(otherwise) != 1:
            where = ("situation", otherwise[1][0]) if otherwise else ("situation",)
            raise self.fail(
                where,
                "a task needs exactly one 'otherwise = true' situation (the scenes "
                f"no other situation matches), got {len(otherwise)}",
            )
        if not any(row.done for _, row in (*rows, *otherwise)):
            raise self.fail(("situation",), "no situation is done: a trial could never end")
        self.judged(items, [*rows, *otherwise])
        self.exclusive(rows)
        return self.build(
            Table,
            {
                "env": name,
                "task": task,
                "start": start,
                "phases": phases,
                "rows": tuple(row for _, row in (*rows, *otherwise)),
                "setup": setup,
            },
            (),
        )

    def situation(self, item: Any, n: int, phases: tuple[str, ...]) -> tuple[Row, bool]:
        path: tuple[Any, ...] = ("situation", n)
        spec = self.table_at(item, path, _SITUATION)
        for key in ("name", "react"):
            if key not in spec:
                raise self.fail(path, f"no {key!r}")
        name = self.string(spec["name"], (*path, "name"))
        otherwise = self.boolean(spec.get("otherwise", False), (*path, "otherwise"))
        if otherwise == ("when" in spec):
            raise self.fail(
                path, "needs either when = {...} or otherwise = true (not both, not neither)"
            )
        when = ALWAYS
        if not otherwise:
            when = self.when(spec["when"], (*path, "when"))
            if when.always:
                raise self.fail((*path, "when"), "is empty (use otherwise = true)")
        reset = self.boolean(spec.get("reset", False), (*path, "reset"))
        if reset == ("phase" in spec):
            raise self.fail(
                path, "needs either phase = NAME or reset = true (off the task), not both"
            )
        phase = None
        if not reset:
            phase = self.string(spec["phase"], (*path, "phase"))
            if phase not in phases:
                raise self.fail(
                    (*path, "phase"), f"unknown phase {phase!r}; expected one of {phases}"
                )
        done = self.boolean(spec.get("done", False), (*path, "done"))
        if done and reset:
            raise self.fail((*path, "done"), "a situation that is done cannot be reset")
        react_spec = self.table_at(spec["react"], (*path, "react"), set(UNITS))
        react = {}
        for unit, value in react_spec.items():
            r = self.reaction(unit, value, (*path, "react", unit))
            if r is not None:
                react[unit] = r
        setup = self.setups(spec["setup"], (*path, "setup")) if "setup" in spec else ()
        row = self.build(
            Row,
            {
                "name": name,
                "when": when,
                "react": react,
                "phase": phase,
                "done": done,
                "setup": setup,
            },
            path,
        )
        return row, otherwise

    def judged(self, items: list[dict[str, Any]], rows: list[tuple[int, Row]]) -> None:
        by_unit: dict[str, int] = {}
        for n, row in rows:
            for unit in row.react:
                by_unit.setdefault(unit, n)
        for n, item in enumerate(items):
            for unit, first in sorted(by_unit.items(), key=lambda kv: list(UNITS).index(kv[0])):
                if unit not in item["react"]:
                    other = items[first]["name"]
                    raise self.fail(
                        ("situation", n, "react"),
                        f"no reaction for the {unit}, which the task judges (in {other!r}, "
                        f"line {self.line(('situation', first))}); write {unit} = "
                        f"{DONT_CARE!r} if the tutor does not care",
                    )

    def exclusive(self, rows: list[tuple[int, Row]]) -> None:
        matched: list[list[int]] = [[] for _ in rows]  # per row: scenes it matches
        scenes = list(seen_scenes())
        for k, (_, row) in enumerate(rows):
            matched[k] = [i for i, s in enumerate(scenes) if row.when.holds(s)]
            if not matched[k]:
                raise self.fail(
                    ("situation", rows[k][0], "when"), "matches no scene a person can see"
                )
        owner: dict[int, int] = {}
        for k, hits in enumerate(matched):
            for i in hits:
                if i in owner:
                    j = owner[i]
                    (na, a), nb = rows[j], rows[k][0]
                    raise self.fail(
                        ("situation", nb, "when"),
                        f"this situation and {a.name!r} (line {self.line(('situation', na))}) "
                        f"can both match the same scene ({describe_scene(scenes[i])}); "
                        "situations must exclude each other",
                    )
                owner[i] = k


def describe_scene(scene: SceneState) -> str:
    """A scene in a person's words: ``green held, blue out, hand closed holding green, arm
    settled at POS2``."""
    balls = ", ".join(f"{b} {scene.balls[b].where}" for b in BALLS)
    held = scene.hand.holding
    hand = f"hand {scene.hand.state} " + (f"holding {held}" if held else "empty")
    arm = ("arm settled at " if scene.arm.settled else "arm moving to ") + scene.arm.target
    return f"{balls}, {hand}, {arm}"


# --------------------------------------------------------------------------- public
def parse_task(text: str, file: str = "<task>") -> Table:
    """The table of a task file's ``text`` (``file`` names it in errors).

    Raises
    ------
    TaskFileError
        Any mistake, with its line and reason (see the module docstring).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line = int(m.group(1)) if m else None
        reason = msg[: m.start()].strip() if m else msg
        col = f" (column {m.group(2)})" if m else ""
        raise TaskFileError(file, line, f"not TOML: {reason}{col}") from None
    return _Reader(data, file, _Lines(text)).table()


def table_from_data(data: Mapping[str, Any], file: str = "<task>") -> Table:
    """The table of a task file's contents already read (``tomllib``'s dict, or
    :func:`table_to_data`'s); errors as :func:`parse_task`'s, without lines."""
    return _Reader(data, file, None).table()


def _is_path(spec: str | Path) -> bool:
    return isinstance(spec, Path) or "/" in spec or "\\" in spec or spec.endswith(".toml")


def load_task(path_or_name: str | Path) -> Table:
    """A task: a shipped name (``"E1"``, ``"green-to-POS6"``: :data:`FAMILY`) or a path to
    a ``.toml`` file (anything with a ``/`` or ending in ``.toml``).

    Raises
    ------
    TaskFileError
        An unknown name, a file that cannot be read, or a mistake in it.
    """
    if not isinstance(path_or_name, str | Path) or not str(path_or_name):
        raise TaskFileError(str(path_or_name), None, "expected a task name or a .toml file")
    if _is_path(path_or_name):
        path = Path(path_or_name)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise TaskFileError(str(path), None, f"cannot read the task file: {reason}") from None
        return parse_task(text, str(path))
    if path_or_name not in FAMILY:
        raise TaskFileError(
            path_or_name,
            None,
            f"no such task; the shipped tasks are {', '.join(FAMILY)} ({FAMILY_NAME!r}: all "
            "of them; a file: give its path, ending in .toml)",
        )
    folder = TASKS_DIR if path_or_name in SHIPPED else FAMILY_DIR
    path = folder / f"{path_or_name}.toml"
    table = parse_task(path.read_text(encoding="utf-8"), f"{path_or_name}.toml")
    if table.env != path_or_name:
        raise TaskFileError(str(path), None, f"the file names its task {table.env!r}")
    return table


def task_path(path_or_name: str | Path) -> Path:
    """The file of a task: a shipped name's (:data:`FAMILY`), or the path given.

    Raises
    ------
    TaskFileError
        An unknown name.
    """
    if _is_path(path_or_name):
        return Path(path_or_name)
    if path_or_name not in FAMILY:
        raise TaskFileError(str(path_or_name), None, "no such task")
    return (TASKS_DIR if path_or_name in SHIPPED else FAMILY_DIR) / f"{path_or_name}.toml"


def trigger_of(path_or_name: str | Path) -> str | None:
    """A task file's one-line description of its trigger: its ``# trigger: ...`` comment
    line (None if it has none or cannot be read)."""
    try:
        text = task_path(path_or_name).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError, TaskFileError):
        return None
    for line in text.splitlines():
        if line.startswith("# trigger:"):
            return line.removeprefix("# trigger:").strip()
    return None


def load_tasks(specs: str | Iterable[str | Path]) -> dict[str, Table]:
    """Several tasks (``"E1,E2,my-task.toml"`` or a list), by their names, in order;
    ``"family"`` stands for every task of :data:`FAMILY`.

    Raises
    ------
    TaskFileError
        As :func:`load_task`; two tasks with the same name.
    """
    items = [s.strip() for s in specs.split(",")] if isinstance(specs, str) else list(specs)
    items = [s for s in items if str(s)]
    items = [x for s in items for x in (FAMILY if s == FAMILY_NAME else (s,))]
    if not items:
        raise TaskFileError("--tasks", None, "no task given")
    out: dict[str, Table] = {}
    for spec in items:
        table = load_task(spec)
        if table.env in out:
            raise TaskFileError(str(spec), None, f"another task is named {table.env!r}")
        out[table.env] = table
    return out


_SHIPPED_CACHE: dict[str, Table] = {}


def shipped() -> dict[str, Table]:
    """The shipped tasks (the paper's E1, E2, E3), read once."""
    if not _SHIPPED_CACHE:
        _SHIPPED_CACHE.update(load_tasks(SHIPPED))
    return dict(_SHIPPED_CACHE)


# --------------------------------------------------------------------------- writing
def _when_data(when: When) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("at", "not_at"):
        given = getattr(when, key)
        if given:
            out[key] = {b: p[0] if len(p) == 1 else list(p) for b, p in given.items()}
    for key in ("hand_empty", "hand_state", "arm_settled_at", "condition"):
        if getattr(when, key) is not None:
            out[key] = getattr(when, key)
    return out


def _setup_data(setups: tuple[Setup, ...]) -> list[dict[str, Any]]:
    out = []
    for s in setups:
        d: dict[str, Any] = {s.kind: s.ball}
        if s.kind == "put":
            d["at"] = s.where
        if not s.when.always:
            d["when"] = _when_data(s.when)
        out.append(d)
    return out


def table_to_data(table: Table) -> dict[str, Any]:
    """A table as a task file's contents (what ``tomllib`` reads from it): the record of a
    task in ``config.json``; :func:`table_from_data` reads it back."""
    judged = [u for u in UNITS if any(u in row.react for row in table.rows)]
    situations = []
    for row in table.rows:
        d: dict[str, Any] = {"name": row.name}
        if row.when.always:
            d["otherwise"] = True
        else:
            d["when"] = _when_data(row.when)
        react: dict[str, Any] = {}
        for unit in judged:
            r = row.react.get(unit)
            if r is None:
                react[unit] = DONT_CARE
            else:
                react[unit] = {"rule": r.name, "at": r.at} if isinstance(r, Rule) else r
        d["react"] = react
        if row.phase is None:
            d["reset"] = True
        else:
            d["phase"] = row.phase
        if row.done:
            d["done"] = True
        if row.setup:
            d["setup"] = _setup_data(row.setup)
        situations.append(d)
    out: dict[str, Any] = {
        "name": table.env,
        "task": table.task,
        "phases": list(table.phases),
        "start": {b: OFF_TABLE if p is None else p for b, p in table.start.items()},
    }
    if table.setup:
        out["setup"] = _setup_data(table.setup)
    out["situation"] = situations
    return out
