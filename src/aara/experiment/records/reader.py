"""Reading a run back, damaged or not: :func:`load_run`, :func:`run_state`.

Part of :mod:`aara.experiment.records` (the layout of a run folder is in its docstring).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow.parquet as pq

#: The lock file a live writer holds.
from aara.experiment.records.base import (
    _MAX_LISTED,
    _PART,
    FINISHED,
    RunRecordError,
)
from aara.experiment.records.folders import (
    _holder_text,
    _listing,
)
from aara.experiment.records.lock import (
    lock_holder,
)

if TYPE_CHECKING:
    from aara.perception import Grid


@dataclass(frozen=True)
class RunState:
    """How far a run got, as a reader can tell.

    Attributes
    ----------
    status : str
        ``"complete"``, ``"max_steps"``, ``"crashed: ..."``, ``"interrupted"`` (also a run
        whose summary still says ``"running"`` but that no live process writes),
        ``"running"`` (a live process writes it), or what the writer wrote (e.g. a taught
        session's ``"stopped"``).
    recorded : str or None
        The status in ``summary.json`` (None: no summary yet).
    last_step : int or None
        The last time-step recorded in ``steps/`` (None: none).
    writer : dict or None
        The live writer's stamp (``pid``, ``host``, ``started``), if any.
    """

    status: str
    recorded: str | None
    last_step: int | None
    writer: dict[str, Any] | None = None

    @property
    def finished(self) -> bool:
        """The run ended on its own (``complete`` or ``max_steps``)."""
        return self.status in FINISHED

    def describe(self) -> str:
        """One line: e.g. ``"complete"``, ``"interrupted at t = 812"``."""
        at = "before its first time-step was recorded" if self.last_step is None else None
        t = f"t = {self.last_step}"
        if self.status == "complete":
            return "complete"
        if self.status == "interrupted":
            return f"interrupted {at or 'at ' + t}"
        if self.status == "running":
            who = _holder_text(self.writer or {})
            maybe = (
                " (cannot tell whether it still runs)"
                if (self.writer or {}).get("uncertain")
                else ""
            )
            return f"still running ({who}{maybe}), {at or 'at ' + t + ' so far'}"
        if self.status == "max_steps":
            return f"stopped at the cap on time-steps ({at or t})"
        return f"{self.status} ({at or 'at ' + t})"


def _last_step(folder: Path) -> int | None:
    """The largest ``t`` in the readable Parquet parts (None: none)."""
    parts = sorted(
        (
            (int(m.group(1)), p)
            for p in (folder / "steps").glob("part-*.parquet")
            if (m := _PART.fullmatch(p.name))
        ),
        reverse=True,
    )
    for _, p in parts:
        try:
            t = pq.read_table(p, columns=["t"]).column("t").to_numpy()
        except Exception:  # an unreadable part: try the one before
            continue
        if len(t):
            return int(np.max(t))
    return None


def _effective_status(folder: Path, recorded: str | None, last_step: int | None) -> RunState:
    holder = lock_holder(folder)
    if recorded is None or recorded == "running":
        status = "running" if holder is not None else "interrupted"
    else:
        status = recorded
    return RunState(status, recorded, last_step, holder if status == "running" else None)


def _read_summary(folder: Path, problems: list[str]) -> dict[str, Any]:
    path = folder / "summary.json"
    if not path.exists():
        return {}
    try:
        summary = json.loads(path.read_bytes())
    except (ValueError, RecursionError) as exc:
        problems.append(f"summary.json is not valid JSON ({exc}); the run's totals are unknown")
        return {}
    if not isinstance(summary, dict):
        problems.append(
            f"summary.json holds a {type(summary).__name__}, not an object; "
            "the run's totals are unknown"
        )
        return {}
    if "totals" in summary and not isinstance(summary["totals"], dict):
        problems.append("summary.json: 'totals' is not an object; the run's totals are unknown")
        summary = {k: v for k, v in summary.items() if k != "totals"}
    if "status" in summary and not isinstance(summary["status"], str):
        problems.append(f"summary.json: 'status' is not a string ({summary['status']!r})")
        summary = {k: v for k, v in summary.items() if k != "status"}
    return summary


def run_state(folder: str | Path) -> RunState:
    """How far the run in ``folder`` got (see :class:`RunState`), read cheaply (the summary,
    the lock and the last part's ``t``)."""
    folder = Path(folder)
    summary = _read_summary(folder, [])
    return _effective_status(folder, summary.get("status"), _last_step(folder))


@dataclass
class RunRecord:
    """A run folder read back.

    Attributes
    ----------
    folder : Path
    config : dict
        ``config.json`` (checked: ``units`` and ``n_abstractions`` are of the right shape).
    steps : pandas.DataFrame
        Every time-step that could be read, in order of ``t``.
    events : list of dict
        Every line of ``events.jsonl`` that could be read.
    summary : dict
        ``summary.json`` (empty if missing or unreadable).
    problems : list of str
        What is damaged, exactly (which line, which time-steps are missing); empty for an
        intact record.
    state : RunState
        How far the run got (complete, interrupted at t = N, still running, ...).
    """

    folder: Path
    config: dict[str, Any]
    steps: Any  # pandas.DataFrame
    events: list[dict[str, Any]]
    summary: dict[str, Any]
    problems: list[str] = field(default_factory=list)
    state: RunState = field(default_factory=lambda: RunState("complete", "complete", None))

    @property
    def units(self) -> dict[str, list[str]]:
        return self.config["units"]

    @property
    def n_abstractions(self) -> int:
        return int(self.config["n_abstractions"])

    @property
    def grid(self) -> Grid:
        """The perceptual system's grid (:class:`aara.perception.Grid`): ``config.json``'s
        ``"grid"``; a record made before the grid was a choice perceived with the paper's
        16 x 12."""
        from aara.perception import PAPER_GRID, Grid

        grid = self.config.get("grid")
        return PAPER_GRID if grid is None else Grid.of(grid)

    def element_name(self, index: int) -> str:
        """The name of element ``index`` on the run's grid (``g68``, ``b0``, ``p1``)."""
        return self.grid.element_name(index)

    @property
    def status(self) -> str:
        """The run's status as a reader tells it (see :class:`RunState`)."""
        return self.state.status

    def param(self, name: str) -> float:
        """A model parameter from ``config.json`` (``alpha``, ``lam``, ``mu``, ...).

        Raises
        ------
        RunRecordError
            ``config.json`` has no such number under ``params``.
        """
        params = self.config.get("params")
        value = params.get(name) if isinstance(params, dict) else None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise RunRecordError(
                f"{self.folder / 'config.json'}: 'params.{name}' must be a number, got {value!r}"
            )
        return float(value)

    def require_columns(self, columns: Iterable[str], purpose: str) -> None:
        """Raise :class:`RunRecordError` naming the columns the steps lack for ``purpose``."""
        missing = [c for c in columns if c not in self.steps.columns]
        if missing:
            raise RunRecordError(
                f"{self.folder / 'steps'} lacks the column(s) {', '.join(missing)}: "
                f"cannot {purpose}"
            )

    def abstractions(self, rows: Any = None) -> np.ndarray:
        """The dense (T, P) abstractions of all (or the selected) time-steps.

        Raises
        ------
        RunRecordError
            A time-step whose ``p_idx``/``p_val`` do not fit (lengths differ, an index out
            of range).
        """
        self.require_columns(("p_idx", "p_val"), "rebuild the abstractions")
        df = self.steps if rows is None else self.steps.loc[rows]
        n = self.n_abstractions
        out = np.zeros((len(df), n))
        ts = df["t"].tolist() if "t" in df.columns else list(range(len(df)))
        for i, (idx, val) in enumerate(zip(df["p_idx"], df["p_val"], strict=True)):
            try:
                idx = np.asarray(idx, dtype=np.int64)
                val = np.asarray(val, dtype=np.float64)
                if idx.shape != val.shape or idx.ndim != 1:
                    raise ValueError("p_idx and p_val differ in length")
                if idx.size and (idx.min() < 0 or idx.max() >= n):
                    raise ValueError(f"an index outside 0..{n - 1}")
                out[i, idx] = val
            except (TypeError, ValueError) as exc:
                raise RunRecordError(
                    f"{self.folder / 'steps'}: time-step {ts[i]} has bad abstractions ({exc})"
                ) from None
        return out

    def nps(self) -> list[dict[str, Any]]:
        """The NP events (those of the shape an NP event has; others are in
        :attr:`problems`)."""
        return [e for e in self.events if e.get("kind") == "np" and _np_event_ok(e)]

    def describe(self) -> str:
        """The run's status in one line (e.g. ``"interrupted at t = 812"``)."""
        return self.state.describe()

    def warnings(self) -> list[str]:
        """What a reader of this record should be told: its status unless complete, and
        every problem."""
        out = [] if self.state.status == "complete" else [self.describe()]
        return out + list(self.problems)


#: Fields an NP event must have, and their types.
_NP_FIELDS: dict[str, type | tuple[type, ...]] = {
    "t": int,
    "unit": str,
    "n": (int, float),
    "situation": str,
    "visit": int,
    "trial": int,
    "state": str,
}


def _np_event_ok(e: dict[str, Any]) -> bool:
    return not _np_event_problem(e)


def _np_event_problem(e: dict[str, Any]) -> str:
    for key, kind in _NP_FIELDS.items():
        v = e.get(key)
        if v is None:
            return f"an NP event without {key!r}"
        if isinstance(v, bool) or not isinstance(v, kind):
            return f"an NP event whose {key!r} is {v!r}"
    els = e.get("elements", [])
    if not isinstance(els, list) or not all(
        isinstance(k, int) and not isinstance(k, bool) for k in els
    ):
        return "an NP event whose 'elements' is not a list of integers"
    return ""


def _read_config(folder: Path) -> dict[str, Any]:
    path = folder / "config.json"
    try:
        config = json.loads(path.read_bytes())
    except (ValueError, RecursionError) as exc:
        raise RunRecordError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(config, dict):
        raise RunRecordError(f"{path} must hold a JSON object, got a {type(config).__name__}")
    units = config.get("units")
    if units is None:
        raise RunRecordError(f"{path} lacks the field 'units'")
    if (
        not isinstance(units, dict)
        or not units
        or not all(
            isinstance(k, str) and isinstance(v, list) and v and all(isinstance(s, str) for s in v)
            for k, v in units.items()
        )
    ):
        raise RunRecordError(
            f"{path}: the field 'units' must map each unit's name to its list of reactions, "
            f"got {_short(units)}"
        )
    n = config.get("n_abstractions")
    if n is None:
        raise RunRecordError(f"{path} lacks the field 'n_abstractions'")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise RunRecordError(
            f"{path}: the field 'n_abstractions' must be an integer >= 1, got {_short(n)}"
        )
    if "grid" in config:
        _check_grid(path, config["grid"], n)
    if "params" in config and not isinstance(config["params"], dict):
        raise RunRecordError(
            f"{path}: the field 'params' must be an object, got {_short(config['params'])}"
        )
    return config


def _check_grid(path: Path, grid: Any, n: int) -> None:
    """``config.json``'s ``"grid"``: ``[cols, rows]``, whose P is ``n_abstractions``."""
    from aara.perception import Grid

    try:
        if not isinstance(grid, list):
            raise ValueError("not a list")
        g = Grid.of(grid)
    except ValueError:
        raise RunRecordError(
            f"{path}: the field 'grid' must be [cols, rows], got {_short(grid)}"
        ) from None
    if g.n_elements != n:
        raise RunRecordError(
            f"{path}: the grid {g} gives {g.n_elements} abstractions, but 'n_abstractions' is {n}"
        )


def _short(v: Any, n: int = 60) -> str:
    text = repr(v)
    return text if len(text) <= n else text[: n - 3] + "..."


def _preview(line: bytes, n: int = 40) -> str:
    """The start of a line, as text if it is UTF-8, else as bytes."""
    try:
        return _short(line.decode("utf-8"), n)
    except UnicodeDecodeError:
        return _short(line, n)


def _read_events(folder: Path, problems: list[str]) -> list[dict[str, Any]]:
    path = folder / "events.jsonl"
    if not path.exists():
        return []
    raw = path.read_bytes()
    lines = raw.split(b"\n")
    events: list[dict[str, Any]] = []
    bad: list[str] = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        last = i == len(lines)  # no newline after it: the writer may have been cut
        try:
            obj = json.loads(line)
        except (ValueError, RecursionError):
            what = (
                "cut short (the run stopped while writing it)"
                if last
                else f"not valid JSON ({_preview(line)})"
            )
            bad.append(f"events.jsonl line {i}: {what}; skipped")
            continue
        if not isinstance(obj, dict):
            bad.append(f"events.jsonl line {i}: a {type(obj).__name__}, not an object; skipped")
            continue
        if obj.get("kind") == "np" and (why := _np_event_problem(obj)):
            bad.append(f"events.jsonl line {i}: {why}; kept, but left out of the NPs")
        events.append(obj)
    problems.extend(bad[:_MAX_LISTED])
    if len(bad) > _MAX_LISTED:
        problems.append(f"events.jsonl: {len(bad) - _MAX_LISTED} more damaged lines")
    return events


def _ranges(ts: Iterable[int]) -> list[tuple[int, int]]:
    """Sorted integers → maximal runs ``(first, last)``."""
    out: list[tuple[int, int]] = []
    for t in ts:
        if out and t == out[-1][1] + 1:
            out[-1] = (out[-1][0], t)
        else:
            out.append((t, t))
    return out


def _subtract(gap: tuple[int, int], covered: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The parts of the interval ``gap`` outside every interval of ``covered``."""
    pieces = [gap]
    for c0, c1 in covered:
        nxt = []
        for a, b in pieces:
            if c1 < a or c0 > b:
                nxt.append((a, b))
                continue
            if a < c0:
                nxt.append((a, c0 - 1))
            if b > c1:
                nxt.append((c1 + 1, b))
        pieces = nxt
    return pieces


def _span(a: int, b: int, verb: str = "") -> str:
    """``time-step 5`` or ``time-steps 5–9``, with ``verb`` ("are" / "is") agreeing."""
    if verb:
        verb = " " + ({"are": "is"}.get(verb, verb) if a == b else verb)
    return (f"time-step {a}" if a == b else f"time-steps {a}–{b}") + verb


def _part(k: int) -> str:
    return f"steps/part-{k:05d}.parquet"


def _read_steps(
    folder: Path, summary: dict[str, Any], problems: list[str], columns: list[str] | None = None
) -> Any:
    import pandas as pd

    steps_dir = folder / "steps"
    numbered: dict[int, Path] = {}
    for p in sorted(steps_dir.glob("part-*.parquet")) if steps_dir.is_dir() else []:
        m = _PART.fullmatch(p.name)
        if m is None:
            problems.append(f"steps/{p.name}: not a part's name; ignored")
        else:
            numbered[int(m.group(1))] = p
    frames: dict[int, Any] = {}
    lost: dict[int, str] = {}
    for k, p in sorted(numbered.items()):
        try:
            frames[k] = pq.read_table(p, columns=columns).to_pandas()
        except Exception as exc:  # any damage: say it, go on
            lost[k] = f"cannot be read ({type(exc).__name__}: {_short(str(exc), 80)})"
    top = max(numbered, default=-1)
    lost.update({k: "is missing" for k in range(top + 1) if k not in numbered})
    counted = (summary.get("totals") or {}).get("steps")
    if isinstance(counted, bool) or not isinstance(counted, int) or counted < 0:
        counted = None

    if frames:
        columns = list(next(iter(frames.values())).columns)
        for k, f in frames.items():
            if list(f.columns) != columns:
                diff = sorted(set(columns) ^ set(f.columns))
                problems.append(
                    f"{_part(k)} has other columns than the first part ({_listing(diff)})"
                )
        steps = pd.concat(list(frames.values()), ignore_index=True)
    else:
        steps = pd.DataFrame()
    t = None
    if "t" in steps.columns:
        t = pd.to_numeric(steps["t"], errors="coerce").to_numpy()
        if len(t) and not (np.all(np.isfinite(t)) and np.all(t == np.round(t)) and t.min() >= 0):
            problems.append("steps/: the column 't' holds values that are not time-steps")
            t = None
        else:
            t = t.astype(np.int64)
    elif len(steps):
        problems.append("steps/ have no column 't': the time-steps cannot be placed")
    if t is None:
        problems.extend(f"{_part(k)} {why}" for k, why in sorted(lost.items()))
        return steps

    # which time-steps a lost part held: between its readable neighbours
    starts = {k: (int(f["t"].min()), int(f["t"].max())) for k, f in frames.items() if len(f)}
    covered: list[tuple[int, int]] = []
    for g0, g1 in _ranges(sorted(lost)):
        names = ", ".join(f"{_part(k)} {lost[k]}" for k in range(g0, g1 + 1))
        before = [starts[k][1] for k in starts if k < g0]
        after = [starts[k][0] for k in starts if k > g1]
        lo = max(before) + 1 if before else 0
        hi = min(after) - 1 if after else (counted - 1 if counted is not None else None)
        if hi is None:
            problems.append(f"{names}: the time-steps from {lo} on are not recorded")
        elif hi >= lo:
            problems.append(f"{names}: {_span(lo, hi, 'are')} not recorded")
            covered.append((lo, hi))
        else:
            problems.append(names)

    if len(t) and not np.all(np.diff(t) > 0):
        order = np.argsort(t, kind="stable")
        st = t[order]
        dup = np.unique(st[1:][np.diff(st) == 0])
        if len(dup):
            spans = ", ".join(_span(a, b) for a, b in _ranges(dup.tolist())[:5])
            problems.append(f"steps/: {spans} recorded more than once")
        if np.any(np.diff(t) < 0):
            problems.append("steps/: the time-steps are not in order; sorted by t")
            steps = steps.iloc[order].reset_index(drop=True)
    u = np.unique(t)
    gaps: list[tuple[int, int]] = []
    end = int(u[-1]) if len(u) else -1
    if len(u) and u[0] > 0:
        gaps.append((0, int(u[0]) - 1))
    for i in np.flatnonzero(np.diff(u) > 1):
        gaps.append((int(u[i]) + 1, int(u[i + 1]) - 1))
    if counted is not None and counted - 1 > end:
        gaps.append((end + 1, counted - 1))
    for gap in gaps:
        for a, b in _subtract(gap, covered):
            why = f" (summary.json counts {counted} time-steps)" if b > end else ""
            problems.append(f"steps/: {_span(a, b, 'are')} missing{why}")
    return steps


def record_problems(folder: str | Path) -> list[str]:
    """What is damaged in the run folder ``folder``, as :attr:`RunRecord.problems` lists it,
    read cheaply: of the time-steps only the column ``t`` is read (every part opened, every
    time-step placed), so a record of a million time-steps is checked in about a second.
    Damage inside another column of a part that opens is not seen; :func:`load_run`
    reads everything."""
    folder = Path(folder)
    problems: list[str] = []
    summary = _read_summary(folder, problems)
    _read_steps(folder, summary, problems, columns=["t"])
    _read_events(folder, problems)
    return problems


def load_run(folder: str | Path) -> RunRecord:
    """Read a run folder (complete, interrupted or damaged).

    What can be read is read; what is damaged is listed in :attr:`RunRecord.problems`,
    and how far the run got is in :attr:`RunRecord.state`.

    Raises
    ------
    FileNotFoundError
        Not a run folder (no ``config.json``).
    RunRecordError
        ``config.json`` is not JSON, or not of the shape of a run's configuration (the
        message names the field).
    """
    folder = Path(folder)
    if not (folder / "config.json").is_file():
        raise FileNotFoundError(f"{folder} is not a run folder (no config.json)")
    config = _read_config(folder)
    problems: list[str] = []
    summary = _read_summary(folder, problems)
    steps = _read_steps(folder, summary, problems)
    events = _read_events(folder, problems)
    last = int(steps["t"].max()) if "t" in steps.columns and len(steps) else None
    state = _effective_status(folder, summary.get("status"), last)
    return RunRecord(
        folder=folder,
        config=config,
        steps=steps,
        events=events,
        summary=summary,
        problems=problems,
        state=state,
    )
