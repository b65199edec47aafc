"""Many seeds: run them in parallel processes and aggregate their figures (``aara run``).

The folder of a multi-seed run holds ``seed-N/`` (one run folder per seed),
``aggregate.json`` and ``seeds.csv`` (written at the end, also when the run is cut short:
they then name the seeds not finished, e.g. "interrupted at t = 812") and ``writer.lock``
(held while ``aara run`` works on it). ``aara run --resume`` keeps the seeds whose runs
finished with the same settings and runs the others again from scratch; ``--overwrite``
removes the old runs as a whole first. A folder holding anything else is never touched.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import re
import signal
import time
from collections.abc import Callable
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import numpy as np

from aara.experiment.loop import PAPER
from aara.experiment.records.base import (
    LOCK_NAME,
    NotARunFolderError,
    RunExistsError,
    RunFolderError,
    RunInUseError,
    _json_default,
    write_json_atomic,
)
from aara.experiment.records.folders import (
    _holder_text,
    _is_temp,
    _listing,
    check_run_folder,
    claim_folder,
    foreign_entries,
    remove_run,
)
from aara.experiment.records.lock import (
    lock_holder,
)
from aara.experiment.records.reader import (
    _read_summary,
    _short,
    record_problems,
    run_state,
)

#: The arguments of :func:`~aara.experiment.run.settings` among ``run_seeds``' kwargs.
SETTINGS = (
    "world",
    "params",
    "timing",
    "protocol",
    "max_steps",
    "learner",
    "learner_params",
    "scene",
    "tutor",
    "calibration",
    "grid",
)


def _shipped_tasks_of(config: dict[str, Any]) -> Any:
    """The ``"tasks"`` of a record made before tasks were files: the shipped E1, E2, E3
    (today's files give exactly the situations the code gave then) that it visited."""
    from aara.experiment.protocol import Protocol, VisitPlan

    try:
        visits = tuple(VisitPlan(**v) for v in config["protocol"]["visits"])
        return _comparable(Protocol(visits).tasks_record())
    except (KeyError, TypeError, ValueError):
        return None


#: What a ``config.json`` that lacks a setting held (records made before it existed); a
#: callable gives it from the rest of the record.
RECORDED_DEFAULTS: dict[str, Any] = {
    "learner": "aara",
    "tasks": _shipped_tasks_of,
    "scene": "default",
    "grid": [16, 12],  # records made before the grid was a choice: the paper's
}


def _tutor_of(tutor: Any) -> Any:
    """A recorded ``"tutor"`` whose ``"preset"`` and ``"policy"`` are missing (records
    made before tutor presets): it ran the default preset, ``at-start``."""
    from aara.tutor.policy import DEFAULT_PRESET, tutor_preset

    if isinstance(tutor, dict) and tutor.get("kind") == "scripted" and "preset" not in tutor:
        preset = tutor_preset(DEFAULT_PRESET).record()
        return _comparable({"kind": "scripted", **preset, **tutor})
    return tutor


#: What a recorded setting that lacks a part held (records made before the part
#: existed): a callable of the recorded value.
RECORDED_PARTS: dict[str, Callable[[Any], Any]] = {"tutor": _tutor_of}

#: The figures compared across seeds, as (key in summary["totals"], label).
METRICS = (
    ("steps", "time-steps"),
    ("np_total", "NPs"),
    ("np_positive", "NPs +"),
    ("np_negative", "NPs -"),
    ("revisit_nps", "NPs on later visits"),
    ("associated_elements", "associated elements"),
    ("unteachable", "unteachable NPs"),
    ("trials_reset", "trials reset"),
    ("wall_time_s", "wall time per seed (s)"),
)


#: The largest seed (seeds are unsigned 32-bit numbers, as every generator takes them).
MAX_SEED = 2**32 - 1
#: The most seeds one ``aara run`` takes.
MAX_SEEDS = 10_000
#: What a folder of seed runs holds besides its ``seed-N`` run folders.
SEEDS_FILES = frozenset({"aggregate.json", "seeds.csv", LOCK_NAME})
_SEED_DIR = re.compile(r"seed-(\d+)")


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"3"``, ``"0,2,5-7"`` → a sorted list of distinct seeds.

    Raises
    ------
    ValueError
        Not of that form; a seed outside 0..``MAX_SEED``; more than ``MAX_SEEDS`` seeds.
    """
    spans: list[tuple[int, int]] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                spans.append((lo, hi))
            elif part:
                spans.append((int(part), int(part)))
    except ValueError:
        raise ValueError(f"seeds must look like 0-9 or 0,2,5-7, got {text!r}") from None
    if not spans:
        raise ValueError(f"seeds must look like 0-9 or 0,2,5-7, got {text!r}")
    if min(lo for lo, _ in spans) < 0 or max(hi for _, hi in spans) > MAX_SEED:
        raise ValueError(f"seeds must be integers in 0..{MAX_SEED}, got {text!r}")
    merged: list[list[int]] = []
    for lo, hi in sorted(spans):
        if merged and lo <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    if sum(hi - lo + 1 for lo, hi in merged) > MAX_SEEDS:
        raise ValueError(f"at most {MAX_SEEDS} seeds at once, got {text!r}")
    out = [s for lo, hi in merged for s in range(lo, hi + 1)]
    return out


class SeedNotRun(Exception):
    """A queued seed that a worker did not start, because Ctrl-C came first."""


_RUNNING = False  # in a worker: a run is going on
_INTERRUPTED = False  # in a worker: Ctrl-C came


def _worker_init() -> None:
    signal.signal(signal.SIGINT, _on_sigint)


def _on_sigint(signum: int, frame: Any) -> None:
    """Ctrl-C in a worker: interrupt the run going on (it records where), and start no
    other; a worker between runs must not die of it (that would break the pool and kill
    the other workers before they record their interruption)."""
    global _INTERRUPTED
    _INTERRUPTED = True
    if _RUNNING:
        raise KeyboardInterrupt


def _one(kwargs: dict[str, Any]) -> dict[str, Any]:
    global _RUNNING
    from aara.experiment.run import run_experiment

    if _INTERRUPTED:
        raise SeedNotRun("not started: interrupted")
    _RUNNING = True
    try:
        return run_experiment(**kwargs)
    finally:
        _RUNNING = False


def _comparable(obj: Any) -> Any:
    """``obj`` as it reads back from JSON (tuples become lists, ...)."""
    return json.loads(json.dumps(obj, default=_json_default))


def _seed_folders(out: Path) -> tuple[dict[int, Path], list[str]]:
    """The ``seed-N`` run folders in ``out``, and every entry that does not belong there."""
    seeds: dict[int, Path] = {}
    foreign: list[str] = []
    for entry in sorted(out.iterdir()):
        m = _SEED_DIR.fullmatch(entry.name)
        if m and entry.is_dir() and not entry.is_symlink():
            seeds[int(m.group(1))] = entry
            foreign.extend(f"{entry.name}/{x}" for x in foreign_entries(entry))
        elif not (
            (entry.name in SEEDS_FILES or _is_temp(entry.name))
            and entry.is_file()
            and not entry.is_symlink()
        ):
            foreign.append(entry.name + ("/" if entry.is_dir() else ""))
    return seeds, foreign


def plan_seeds(
    out: str | Path,
    seeds: list[int],
    shared: dict[str, Any],
    overwrite: bool = False,
    resume: bool = False,
    note: Callable[[str], None] | None = None,
) -> tuple[list[int], list[int]]:
    """Check, without touching anything, that ``seeds`` can be run into ``out``; returns
    the seeds to run and those kept (``resume``: finished runs with the same settings and
    intact records; ``note`` is told of a finished run whose records are damaged, which
    is run again).

    Raises
    ------
    RunExistsError
        ``out`` holds runs, and neither ``overwrite`` nor ``resume`` is given.
    NotARunFolderError
        ``out`` is a file, or holds anything but seed runs and their aggregate.
    RunInUseError
        A live process writes ``out`` or one of its runs.
    RunFolderError
        ``resume``: a finished run was made with other settings (names the field).
    """
    return plan_runs(
        out,
        list(seeds),
        _seed_folders,
        lambda seed: shared,
        folder_kind="a folder of seed runs",
        exists=(
            "already holds runs ({what}); pass --resume to finish them or "
            "--overwrite to replace them"
        ),
        hint="or pass --overwrite",
        overwrite=overwrite,
        resume=resume,
        note=note,
    )


def plan_runs(
    out: str | Path,
    wanted: list[Any],
    entries: Callable[[Path], tuple[dict[Any, Path], list[str]]],
    settings: Callable[[Any], dict[str, Any]],
    *,
    folder_kind: str,
    exists: str,
    hint: str,
    overwrite: bool = False,
    resume: bool = False,
    note: Callable[[str], None] | None = None,
) -> tuple[list[Any], list[Any]]:
    """Check, without touching anything, that the runs ``wanted`` (keys: seeds, or
    (learner, seed)) can be made in ``out``; returns the keys to run and those kept.

    A run is kept only if it finished with the settings wanted and its records read back
    whole (:func:`~aara.experiment.records.reader.record_problems` finds no problem: no
    damaged line, no missing time-step); a finished run with damaged records is run again, and
    ``note`` (if given) is told which and why.

    ``entries(out)`` gives the run folders present by key and every entry that does not
    belong; ``settings(key)`` the settings a kept run must have been made with;
    ``folder_kind`` and ``exists`` (with ``{what}``) word the refusals, ``hint`` ends a
    refusal of a run made with other settings. Raises as :func:`plan_seeds` says.
    """
    out = Path(out)
    if not out.exists():
        check_run_folder(out)  # a parent that is a file
        return list(wanted), []
    if not out.is_dir():
        raise NotARunFolderError(f"{out} is a file, not a folder of runs")
    present, foreign = entries(out)
    if foreign:
        raise NotARunFolderError(
            f"{out} is not {folder_kind} (it holds {_listing(foreign)}); "
            "refusing to write into it or remove it"
        )
    for folder in [out, *present.values()]:
        holder = lock_holder(folder)
        if holder is not None:
            raise RunInUseError(f"{folder} is being written by {_holder_text(holder)}")
    if not any(e.name != LOCK_NAME for e in out.iterdir()):
        return list(wanted), []
    if not (overwrite or resume):
        what = _listing(sorted(e.name for e in out.iterdir() if e.name != LOCK_NAME))
        raise RunExistsError(f"{out} " + exists.format(what=what))
    if overwrite:
        return list(wanted), []
    keep, run = [], []
    for key in wanted:
        folder = present.get(key)
        if folder is None or not run_state(folder).finished:
            run.append(key)
            continue
        try:
            config = json.loads((folder / "config.json").read_bytes())
        except (OSError, ValueError):
            run.append(key)
            continue
        check_settings(folder, config, settings(key), hint)
        problems = record_problems(folder)
        if problems:
            if note is not None:
                more = f" and {len(problems) - 1} more" if len(problems) > 1 else ""
                note(
                    f"{folder}: finished, but its records are damaged ({problems[0]}{more}); "
                    "it is run again"
                )
            run.append(key)
            continue
        keep.append(key)
    return run, keep


def _recorded(config: dict[str, Any], key: str) -> Any:
    if key in config:
        fill = RECORDED_PARTS.get(key)
        return fill(config[key]) if fill else config[key]
    default = RECORDED_DEFAULTS.get(key)
    return default(config) if callable(default) else default


def check_settings(folder: Path, config: Any, shared: dict[str, Any], hint: str) -> None:
    """Raise :class:`RunFolderError` naming the first setting of ``shared`` that the run in
    ``folder`` (its ``config.json``: ``config``) was not made with; ``hint`` ends the
    message (what else the user may do)."""
    for key, want in shared.items():
        got = _recorded(config, key) if isinstance(config, dict) else None
        if got != want:
            raise RunFolderError(
                f"{folder} was run with another {key!r} ({_short(got)}, not "
                f"{_short(want)}); resume with the options it was run with, {hint}"
            )


def clear_runs(
    out: Path,
    entries: Callable[[Path], tuple[dict[Any, Path], list[str]]],
    files: frozenset[str],
    folder_kind: str,
) -> None:
    """Remove the runs (``entries(out)``, as for :func:`plan_runs`) and the ``files`` of a
    folder of runs; a folder holding anything else is refused, and nothing is removed."""
    runs, foreign = entries(out)
    if foreign:
        raise NotARunFolderError(
            f"{out} is not {folder_kind} (it holds {_listing(foreign)}); refusing to remove it"
        )
    for folder in runs.values():
        remove_run(folder)
    for name in files - {LOCK_NAME}:
        (out / name).unlink(missing_ok=True)


def _clear_seeds_folder(out: Path) -> None:
    clear_runs(out, _seed_folders, SEEDS_FILES, "a folder of seed runs")


#: Errors of a seed's process that say the run was cut, not that it failed.
_CUT = (BrokenProcessPool, CancelledError, KeyboardInterrupt, SeedNotRun)


def run_seeds(
    out: str | Path,
    seeds: list[int],
    jobs: int = 2,
    echo: Callable[[str], None] = print,
    overwrite: bool = False,
    resume: bool = False,
    **kwargs: Any,
) -> dict[str, Any]:
    """Run ``seeds`` (each in ``out/seed-N``) in ``jobs`` processes; aggregate; return it.

    ``out`` must be new or empty, unless ``overwrite`` (the runs in it are removed as a
    whole first) or ``resume`` (the seeds whose runs finished with the same settings are
    kept; the others are removed and run again from scratch). Everything is checked
    before anything is touched (:func:`plan_seeds`). ``aggregate.json`` and ``seeds.csv``
    are written at the end, also when the run is cut short (Ctrl-C, a seed's process
    killed): they then list the seeds not finished, e.g. "interrupted at t = 812".
    ``kwargs`` go to :func:`~aara.experiment.run.run_experiment`.
    """
    from aara.experiment.run import settings

    if overwrite and resume:
        raise ValueError("overwrite and resume exclude each other")
    out = Path(out)
    shared = _comparable(settings(**{k: kwargs[k] for k in SETTINGS if k in kwargs}))
    to_run, kept = plan_seeds(out, seeds, shared, overwrite=overwrite, resume=resume, note=echo)

    def prepare(folder: Path) -> None:
        if overwrite:
            _clear_seeds_folder(folder)
        else:
            for s in to_run:
                remove_run(folder / f"seed-{s}")

    lock = claim_folder(out, overwrite=overwrite or resume, clear=prepare)
    t0 = time.perf_counter()
    errors: dict[int, BaseException] = {}
    try:
        for i, s in enumerate(kept, 1):
            folder = out / f"seed-{s}"
            if kwargs.get("figure", True) and not (folder / "figure5.png").exists():
                from aara.experiment.figures import figure5  # killed before it was drawn

                figure5(folder, folder / "figure5.png")
            echo(f"[{i}/{len(seeds)}] seed {s}: finished before, kept")
        done = len(kept)

        def report(s: int, summary: dict[str, Any] | None, exc: BaseException | None) -> None:
            nonlocal done
            done += 1
            if exc is not None:
                echo(f"[{done}/{len(seeds)}] seed {s} FAILED: {_error_text(exc)}")
                return
            tot = summary["totals"]  # type: ignore[index]
            echo(
                f"[{done}/{len(seeds)}] seed {s}: {tot['steps']} steps, NPs "
                f"{tot['np_total']} (+{tot['np_positive']}/-{tot['np_negative']}), "
                f"later visits {tot['revisit_nps']}, first visits learned "
                f"{tot['first_visits_learned']}, {tot['wall_time_s']:.0f} s  "
                f"({time.perf_counter() - t0:.0f} s so far)"
            )

        tasks = {s: {"out": out / f"seed-{s}", "seed": s, **kwargs} for s in to_run}
        run_in_processes(tasks, jobs, report, errors)
    finally:
        summaries, failures, incomplete = _collect(out, seeds, errors)
        agg = aggregate(summaries)
        agg["requested"] = list(seeds)
        agg["failures"] = {str(s): v for s, v in sorted(failures.items())}
        agg["incomplete"] = {str(s): v for s, v in sorted(incomplete.items())}
        agg["wall_time_s"] = round(time.perf_counter() - t0, 1)
        try:
            write_json_atomic(out / "aggregate.json", agg)
            _write_csv(out / "seeds.csv", summaries)
        finally:
            lock.release()
    return agg


def run_in_processes(
    tasks: dict[Any, dict[str, Any]],
    jobs: int,
    report: Callable[[Any, dict[str, Any] | None, BaseException | None], None],
    errors: dict[Any, BaseException],
) -> None:
    """Run :func:`~aara.experiment.run.run_experiment` ``(**kwargs)`` for every task, in
    ``jobs`` spawned processes (MuJoCo's GL context must not be forked).

    As each ends, ``report(key, summary, None)`` is called, or ``report(key, None, exc)``
    for a run that raised (it is also put in ``errors``; the other runs go on). Ctrl-C in
    a worker interrupts the run going on there (it records where) and starts no other
    (:class:`SeedNotRun`); any exception here cancels the runs not started, waits for the
    others, and is raised again.
    """
    if not tasks:
        return
    pool = ProcessPoolExecutor(
        max_workers=max(1, min(jobs, len(tasks))),
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
    )
    futures = {pool.submit(_one, task): key for key, task in tasks.items()}
    try:
        for fut in as_completed(futures):
            key = futures[fut]
            try:
                summary = fut.result()
            except Exception as exc:  # keep the other runs going
                errors[key] = exc
                report(key, None, exc)
                continue
            report(key, summary, None)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _collect(
    out: Path, seeds: list[int], errors: dict[int, BaseException]
) -> tuple[dict[int, dict[str, Any]], dict[int, str], dict[int, str]]:
    """Every seed's outcome, read from its run folder (see :func:`collect_runs`)."""
    return collect_runs({s: out / f"seed-{s}" for s in seeds}, errors)


def collect_runs(
    folders: dict[Any, Path], errors: dict[Any, BaseException]
) -> tuple[dict[Any, dict[str, Any]], dict[Any, str], dict[Any, str]]:
    """Every run's outcome, read from its folder (``folders``: key → run folder): the
    summaries of the finished runs, the failures (crashes; ``errors`` holds the
    exceptions the runs raised) and the runs not finished (e.g. "interrupted at t = 812")."""
    summaries: dict[Any, dict[str, Any]] = {}
    failures: dict[Any, str] = {}
    incomplete: dict[Any, str] = {}
    for s, folder in folders.items():
        err = errors.get(s)
        if not (folder / "config.json").is_file():
            if err is not None and not isinstance(err, _CUT):
                failures[s] = _error_text(err)
            else:
                incomplete[s] = "not run"
            continue
        state = run_state(folder)
        if state.finished:
            summary = _read_summary(folder, [])
            if isinstance(summary.get("totals"), dict) and isinstance(summary.get("visits"), list):
                summaries[s] = summary
            else:
                failures[s] = f"{state.describe()}, but {folder / 'summary.json'} is damaged"
        elif err is not None and not isinstance(err, _CUT):
            failures[s] = _error_text(err)
        elif state.status.startswith("crashed"):
            failures[s] = state.describe()
        else:
            incomplete[s] = state.describe()
    return summaries, failures, incomplete


def aggregate(summaries: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Median, min and max of each figure over seeds, with the paper's value."""
    rows = {}
    for key, label in METRICS:
        vals = [s["totals"][key] for s in summaries.values() if key in s["totals"]]
        if not vals:
            continue
        rows[key] = {
            "label": label,
            "median": float(np.median(vals)),
            "min": float(np.min(vals)),
            "max": float(np.max(vals)),
            "paper": PAPER.get(key),
            "per_seed": {str(s): summaries[s]["totals"][key] for s in sorted(summaries)},
        }
    learned = {
        str(s): all(v["learned"] for v in sm["visits"] if v["occurrence"] == 1)
        for s, sm in sorted(summaries.items())
    }
    visits_needing_nps: dict[str, int] = {}
    for sm in summaries.values():
        for v in sm["visits"]:
            if v["occurrence"] > 1 and v["np_positive"] + v["np_negative"] > 0:
                key = f"{v['env']}#{v['occurrence']}"
                visits_needing_nps[key] = visits_needing_nps.get(key, 0) + 1
    return {
        "seeds": sorted(summaries),
        "metrics": rows,
        "first_visits_learned": learned,
        "later_visits_with_nps": visits_needing_nps,
        "runs_without_revisit_nps": sum(
            1 for s in summaries.values() if s["totals"]["revisit_nps"] == 0
        ),
    }


def format_aggregate(agg: dict[str, Any]) -> str:
    lines = [f"{len(agg['seeds'])} seeds: {agg['seeds']}"]
    lines.append(f"  {'figure':<26} {'median':>9} {'min':>8} {'max':>8} {'paper':>8}")
    for row in agg["metrics"].values():
        paper = "" if row["paper"] is None else f"{row['paper']:g}"
        lines.append(
            f"  {row['label']:<26} {row['median']:>9g} {row['min']:>8g} {row['max']:>8g} {paper:>8}"
        )
    ok = sum(agg["first_visits_learned"].values())
    lines.append(f"  every first visit learned in {ok} of {len(agg['seeds'])} seeds")
    lines.append(
        f"  runs with no NP on any later visit: {agg['runs_without_revisit_nps']} "
        f"of {len(agg['seeds'])} (paper: all)"
    )
    if agg["later_visits_with_nps"]:
        lines.append(
            "  later visits that needed NPs (visit: seeds): "
            + ", ".join(f"{k}: {v}" for k, v in sorted(agg["later_visits_with_nps"].items()))
        )
    for s, why in agg.get("failures", {}).items():
        lines.append(f"  FAILED seed {s}: {why}")
    for s, why in agg.get("incomplete", {}).items():
        lines.append(f"  seed {s}: {why} (not in the figures above; aara run --resume)")
    return "\n".join(lines)


def _write_csv(path: Path, summaries: dict[int, dict[str, Any]]) -> None:
    import csv

    keys = [k for k, _ in METRICS] + ["first_visits_learned"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seed", *keys])
        for s in sorted(summaries):
            tot = summaries[s]["totals"]
            w.writerow([s, *(tot.get(k, "") for k in keys)])
