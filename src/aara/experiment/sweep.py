"""``aara sweep STUDY.toml``: a study's grid of runs on Dask distributed, into one table.

Each run of the study (:meth:`aara.experiment.study.Study.runs`) is one Dask task, made
by :func:`run_one` on a worker into its own run folder (:mod:`aara.experiment.records`).
The workers are a ``LocalCluster`` on this machine by default (``workers`` processes of
one thread each), or those of an existing scheduler (``scheduler=ADDRESS``), or of any
cluster a :class:`distributed.Client` is given for (e.g. ``dask-jobqueue``'s
``SLURMCluster``; docs/scaling.md, "On a cluster"). The workers must see ``out`` (one
filesystem, shared on a cluster).

The folder of a sweep::

    OUT/
      study.toml        the study file, as given
      plan.json         the grid: every run's id and inputs, in the table's order
      runs/<run id>/    one run folder per run (config.json records its inputs whole)
      sweep.parquet     a row per run x task visit (:data:`COLUMNS`), rewritten
                        atomically as runs finish, in the plan's order
      sweep.json        every run's outcome and wall time, failures, the cluster used
      scaling.json      the study's figures (aara.experiment.scaling), and its PNGs
      writer.lock       held while ``aara sweep`` works on it

A run that raises is retried (``retries``), and so is one whose worker died (Dask
reschedules it; the scheduler's ``allowed-failures``, 3 by default, bounds that): the
retry removes what the dead attempt left and runs it again from scratch; a run that
fails every time is recorded as failed and the sweep goes on. ``resume`` keeps the runs
whose folders hold a finished run (``summary.json``'s status ``complete`` or
``max_steps``; a run cut short, even by ``kill -9``, never counts) made with the same
settings, and makes only the others. The table holds no wall time: the same study gives
the same table, whatever the number of workers.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from aara.atomic import atomic_write
from aara.experiment.records.base import (
    LOCK_NAME,
    RunFolderError,
    write_json_atomic,
)
from aara.experiment.records.folders import (
    _is_temp,
    _listing,
    claim_folder,
    foreign_entries,
    remove_run,
)
from aara.experiment.records.reader import run_state
from aara.experiment.study import RunSpec, Study, visit_roles

__all__ = [
    "COLUMNS",
    "SweepError",
    "read_table",
    "run_one",
    "run_rows",
    "sweep",
]

#: The columns of ``sweep.parquet``: a row per run x task visit, in the plan's order.
COLUMNS = (
    "run_id",  # the run's id (plan.json; its folder is runs/<run_id>)
    "run_index",  # its place in the study's grid
    "learner",  # aara.learners.registry.NAMES
    "rule",  # AARA's update rule, "" for a baseline
    "world",
    "seed",
    "order",  # the N tasks taught, comma-separated, in order
    "n_tasks",  # N
    "max_trials",
    "leave_after",
    "visit",  # 1 = the run's first visit
    "round",  # k: the round of learning the k-th task, then revisiting the k-1 before it
    "env",  # the task visited
    "position",  # the task's place in the order (1 = first)
    "kind",  # "new" (its first visit) or "revisit"
    "later_tasks",  # tasks taught after this one before this visit (0 for "new")
    "occurrence",  # 1 = the first visit to env
    "reached",  # False: the run ended before this visit (its cap on time-steps)
    "np_positive",
    "np_negative",
    "np_total",  # NPs given and applied in the visit
    "unteachable",  # NPs the tutor gave that could act on nothing (AARA)
    "trials",
    "trials_reset",
    "steps",
    "learned",  # the visit ended with leave_after NP-free trials in a row
    "right_first",  # "new" only: learned with no NP at all (constructive overlap)
    "lost",  # "revisit" only: the tutor had to correct it (NPs or unteachable NPs > 0)
    "status",  # the run's: "complete" or "max_steps"
)
_INTS = ("np_positive", "np_negative", "np_total", "unteachable", "trials", "trials_reset", "steps")
#: What a sweep's folder holds besides ``runs/``.
SWEEP_FILES = frozenset(
    {
        "study.toml",
        "plan.json",
        "sweep.parquet",
        "sweep.json",
        "scaling.json",
        "new_task_nps.png",
        "revisit_nps.png",
        "survival.png",
        "interference.png",
        LOCK_NAME,
    }
)
#: The Dask topic the workers announce a run's start on (the progress bar's "running").
TOPIC = "aara-sweep"


class SweepError(RunFolderError):
    """A sweep's folder that holds another study's runs, or a plan of another study."""


# --------------------------------------------------------------------------- on a worker
def _fail_once(fault: dict[str, Any] | None) -> threading.Timer | None:
    """Tests' hook: the first run that creates ``fault["marker"]`` fails, by ``"raise"``
    (a RuntimeError before it starts) or ``"exit"`` (its worker process dies,
    ``os._exit``, ``fault["after_s"]`` seconds into the run: a half-written run)."""
    if not fault:
        return None
    try:
        fd = os.open(fault["marker"], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return None
    os.close(fd)
    if fault["kind"] == "raise":
        raise RuntimeError("the test hook's failure (aara.experiment.sweep._fail_once)")
    timer = threading.Timer(float(fault.get("after_s", 0.0)), os._exit, (70,))
    timer.daemon = True
    timer.start()
    return timer


def _undo_eager_trim() -> None:
    """Undo Dask's ``MALLOC_TRIM_THRESHOLD_`` in this worker (glibc only).

    A Dask nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand freed
    memory back to the system at once); setting it turns off glibc's adaptive mmap
    threshold, so every array over 128 KiB (the eye's images, every time-step) is
    mapped and unmapped afresh: a run took 2-3x as long as in a plain process
    (benchmarks/bench_sweep.py). The thresholds set here are glibc's adaptive maximum.
    """
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ or not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 32 * 2**20)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 64 * 2**20)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):  # not glibc: nothing to undo
        pass


def _announce(run_id: str) -> None:
    try:
        from distributed import get_worker

        get_worker().log_event(TOPIC, {"run": run_id, "state": "start"})
    except (ImportError, ValueError):  # not on a Dask worker (run_one called directly)
        pass


def run_one(spec: RunSpec, folder: str | Path, fault: dict[str, Any] | None = None) -> dict:
    """Make the run ``spec`` into ``folder`` (what each Dask task does); its summary.

    A folder that already holds the run finished (a worker that died after finishing
    it) is kept and its summary returned; one that holds part of it (a dead attempt) is
    removed first and the run made again from scratch.
    """
    from aara.experiment.run import run_experiment

    folder = Path(folder)
    if folder.exists():
        if run_state(folder).finished:
            return json.loads((folder / "summary.json").read_bytes())
        remove_run(folder)
    if spec.calibration is not None:  # the table this worker sees is the one of the run id
        from aara.world.calibration import calibration_record

        here = calibration_record(spec.calibration)
        if here != spec.settings["calibration"]:
            raise ValueError(
                f"run {spec.run_id}: this worker's calibration {spec.calibration!r} is "
                f"{here}, not the study's {spec.settings['calibration']}"
            )
    _undo_eager_trim()
    timer = _fail_once(fault)
    _announce(spec.run_id)
    try:
        return run_experiment(
            folder,
            seed=spec.seed,
            world=spec.world,
            protocol=spec.protocol(),
            max_steps=spec.max_steps,
            learner=spec.learner,
            figure=False,
            calibration=spec.calibration,
        )
    finally:
        if timer is not None:
            timer.cancel()


# --------------------------------------------------------------------------- the table
def run_rows(spec: RunSpec, summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The rows of ``sweep.parquet`` for one finished run (its ``summary.json``)."""
    recorded = summary["visits"]
    occurrences: dict[str, int] = {}
    rows = []
    for i, role in enumerate(visit_roles(spec.order)):
        occ = occurrences[role.env] = occurrences.get(role.env, 0) + 1
        row: dict[str, Any] = {
            "run_id": spec.run_id,
            "run_index": spec.index,
            "learner": spec.learner,
            "rule": spec.rule,
            "world": spec.world,
            "seed": spec.seed,
            "order": ",".join(spec.order),
            "n_tasks": spec.n_tasks,
            "max_trials": spec.max_trials,
            "leave_after": spec.leave_after,
            "visit": i + 1,
            "round": role.round,
            "env": role.env,
            "position": role.position,
            "kind": role.kind,
            "later_tasks": role.later_tasks,
            "occurrence": occ,
            "reached": i < len(recorded),
            "status": summary["status"],
        }
        if i < len(recorded):
            v = recorded[i]
            if v["env"] != role.env:
                raise ValueError(f"run {spec.run_id}: visit {i + 1} is {v['env']}, not {role.env}")
            row.update({k: int(v[k]) for k in _INTS if k != "np_total"})
            row["np_total"] = row["np_positive"] + row["np_negative"]
            row["learned"] = bool(v["learned"])
            corrected = row["np_total"] + row["unteachable"] > 0
            row["right_first"] = (row["learned"] and not corrected) if role.kind == "new" else None
            row["lost"] = corrected if role.kind == "revisit" else None
        else:
            row.update({k: None for k in _INTS})
            row.update(learned=False, right_first=None, lost=None)
        rows.append(row)
    return rows


def make_table(rows: Sequence[dict[str, Any]]) -> Any:
    """The rows as the DataFrame of ``sweep.parquet`` (:data:`COLUMNS`, fixed dtypes),
    sorted by run then visit."""
    import pandas as pd

    df = pd.DataFrame(list(rows), columns=list(COLUMNS))
    for col in ("run_id", "learner", "rule", "world", "order", "env", "kind", "status"):
        df[col] = df[col].astype("string")
    for col in (
        "run_index",
        "seed",
        "n_tasks",
        "max_trials",
        "leave_after",
        "visit",
        "round",
        "position",
        "later_tasks",
        "occurrence",
    ):
        df[col] = df[col].astype("int64")
    for col in _INTS:
        df[col] = df[col].astype("Int64")
    df["reached"] = df["reached"].astype(bool)
    df["learned"] = df["learned"].astype(bool)
    for col in ("right_first", "lost"):
        df[col] = df[col].astype("boolean")
    return df.sort_values(["run_index", "visit"], kind="stable").reset_index(drop=True)


def _write_table(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from aara.atomic import atomic_write

    table = pa.Table.from_pandas(make_table(rows), preserve_index=False)
    with atomic_write(path, "wb") as f:
        pq.write_table(table, f)


def read_table(path: str | Path) -> Any:
    """``sweep.parquet`` (or a sweep's folder) as a DataFrame of :data:`COLUMNS`."""
    import pandas as pd

    path = Path(path)
    if path.is_dir():
        path = path / "sweep.parquet"
    return pd.read_parquet(path)


# --------------------------------------------------------------------------- the folder
def _entries(out: Path) -> tuple[dict[str, Path], list[str]]:
    """The run folders of a sweep's folder by id, and every entry that does not belong."""
    runs: dict[str, Path] = {}
    foreign: list[str] = []
    for entry in sorted(out.iterdir()):
        if entry.name == "runs" and entry.is_dir() and not entry.is_symlink():
            for sub in sorted(entry.iterdir()):
                if sub.is_dir() and not sub.is_symlink():
                    runs[sub.name] = sub
                    foreign.extend(f"runs/{sub.name}/{x}" for x in foreign_entries(sub))
                else:
                    foreign.append(f"runs/{sub.name}")
        elif not (
            (entry.name in SWEEP_FILES or _is_temp(entry.name))
            and entry.is_file()
            and not entry.is_symlink()
        ):
            foreign.append(entry.name + ("/" if entry.is_dir() else ""))
    return runs, foreign


def plan_sweep(
    out: str | Path, study: Study, runs: Sequence[RunSpec], resume: bool = False
) -> tuple[list[RunSpec], list[RunSpec]]:
    """Check, without touching anything, that ``study`` can be swept into ``out``; the
    runs to make and those kept (``resume``: finished with the same settings).

    Raises
    ------
    RunExistsError
        ``out`` holds a sweep and ``resume`` is not given.
    NotARunFolderError
        ``out`` is a file, or holds anything but a sweep's runs and files.
    SweepError
        ``resume``: ``out`` holds another study's sweep (its plan, or runs not of this
        study's grid).
    RunInUseError
        A live process writes ``out`` or one of its runs.
    RunFolderError
        ``resume``: a finished run was made with other settings (names the field).
    """
    from aara.experiment.aggregate import plan_runs

    out = Path(out)
    by_id = {r.run_id: r for r in runs}
    make, keep = plan_runs(
        out,
        list(by_id),
        _entries,
        lambda run_id: by_id[run_id].settings,
        folder_kind="a sweep's folder",
        exists="already holds a sweep ({what}); pass --resume to finish it, or choose "
        "another --out",
        hint="or choose another --out",
        resume=resume,
    )
    if out.is_dir():  # resuming: the folder must hold this study's sweep, not another's
        plan = out / "plan.json"
        if plan.is_file():
            try:
                name = json.loads(plan.read_bytes()).get("study")
            except (OSError, ValueError, AttributeError):
                name = None
            if name != study.name:
                raise SweepError(
                    f"{out} holds the sweep of study {name!r}, not {study.name!r}; "
                    "choose another --out"
                )
        strangers = sorted(set(_entries(out)[0]) - set(by_id))
        if strangers:
            raise SweepError(
                f"{out} holds runs that are not of this study's grid ({_listing(strangers)}): "
                "the study file changed; choose another --out"
            )
    return [by_id[i] for i in make], [by_id[i] for i in keep]


def _summary_of(folder: Path) -> dict[str, Any] | None:
    try:
        summary = json.loads((folder / "summary.json").read_bytes())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or not isinstance(summary.get("visits"), list):
        return None
    return summary


# --------------------------------------------------------------------------- the cluster
def _client(workers: int, scheduler: str | None) -> tuple[Any, Any]:
    """A Dask client (and the LocalCluster it made, or None) for ``scheduler`` or a
    LocalCluster of ``workers`` processes of one thread each, dashboard off."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        return Client(scheduler), None
    # one run at a time per worker: no run waits queued on a busy worker while another
    # is idle (the default lets a worker take 1.1 x its threads)
    with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,  # no dashboard; and the scheduler's HTTP routes
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # on a free local port
            silence_logs=logging.ERROR,
        )
    try:
        return Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


class _Progress:
    """Runs done, running and failed: a tqdm bar (or nothing)."""

    def __init__(self, total: int, done: int, show: bool) -> None:
        self.lock = threading.Lock()
        self.started: set[str] = set()
        self.finished: set[str] = set()
        self.failed = 0
        self.bar = None
        if show:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit=" runs", dynamic_ncols=True)
            self._postfix()

    def on_event(self, event: Any) -> None:
        _, msg = event
        if isinstance(msg, dict) and msg.get("state") == "start":
            with self.lock:
                self.started.add(str(msg.get("run")))
            self._postfix()

    def end(self, run_id: str, failed: bool) -> None:
        with self.lock:
            self.finished.add(run_id)
            self.failed += failed
        if self.bar is not None:
            self.bar.update(1)
            self._postfix()

    def _postfix(self) -> None:
        if self.bar is not None:
            with self.lock:
                running = len(self.started - self.finished)
                failed = self.failed
            self.bar.set_postfix_str(f"running {running}, failed {failed}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- the sweep
def sweep(
    study: Study,
    out: str | Path,
    workers: int = 2,
    scheduler: str | None = None,
    client: Any = None,
    resume: bool = False,
    retries: int = 2,
    progress: bool = True,
    figures: bool = True,
    echo: Callable[[str], None] = print,
    _fault: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Make every run of ``study`` on Dask; write ``sweep.parquet`` (as runs finish),
    ``sweep.json``, and the study's figures; return ``sweep.json``'s content.

    Parameters
    ----------
    study : Study
        From :func:`aara.experiment.study.load_study`.
    out : path
        The sweep's folder: new or empty, unless ``resume``.
    workers : int
        Worker processes of the LocalCluster (one thread each); not used with
        ``scheduler`` or ``client``.
    scheduler : str, optional
        The address of a running Dask scheduler (``tcp://host:8786``) whose workers see
        ``out``.
    client : distributed.Client, optional
        A client of any cluster (e.g. ``dask-jobqueue``'s ``SLURMCluster``); left open.
    resume : bool
        Keep the runs that finished; make the others.
    retries : int
        How many times a run that raises is tried again.
    progress : bool
        Show a progress bar (runs done, running, failed) on stderr.
    figures : bool
        Draw the figures and write ``scaling.json`` at the end.
    echo : callable
        Where the lines about the sweep go.

    Raises
    ------
    ValueError
        Bad ``workers`` or ``retries``; both ``scheduler`` and ``client``.
    aara.experiment.records.RunFolderError
        ``out`` cannot take the sweep (:func:`plan_sweep`); checked before anything is
        touched or any worker started.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
    if scheduler is not None and client is not None:
        raise ValueError("give a scheduler's address or a client, not both")
    out = Path(out)
    runs = study.runs()
    to_run, kept = plan_sweep(out, study, runs, resume=resume)

    def prepare(folder: Path) -> None:
        for spec in to_run:
            remove_run(folder / "runs" / spec.run_id)

    lock = claim_folder(out, overwrite=resume, clear=prepare)
    t0 = time.perf_counter()
    rows: dict[str, list[dict[str, Any]]] = {}
    outcome: dict[str, dict[str, Any]] = {}
    result: dict[str, Any] = {}
    where = scheduler or ("a given client" if client is not None else f"{workers} local workers")
    try:
        (out / "runs").mkdir(exist_ok=True)
        with atomic_write(out / "study.toml", "w") as f:
            f.write(study.text)
        write_json_atomic(
            out / "plan.json",
            {"study": study.name, "file": study.file, "runs": [r.inputs() for r in runs]},
        )
        for spec in kept:
            summary = _summary_of(out / "runs" / spec.run_id)
            if summary is None:  # finished, yet unreadable: made again next time
                outcome[spec.run_id] = {"state": "failed", "why": "summary.json unreadable"}
                continue
            rows[spec.run_id] = run_rows(spec, summary)
            outcome[spec.run_id] = _done(summary, kept=True)
        echo(
            f"study {study.name!r}: {len(runs)} runs, {len(kept)} finished before and kept, "
            f"{len(to_run)} to make on {where} -> {out}"
        )
        _write_table(out / "sweep.parquet", [r for v in rows.values() for r in v])
        if to_run:
            _run_all(
                to_run,
                out,
                rows,
                outcome,
                workers,
                scheduler,
                client,
                retries,
                _Progress(len(runs), len(runs) - len(to_run), progress),
                _fault,
            )
    finally:
        try:
            all_rows = [r for spec in runs for r in rows.get(spec.run_id, [])]
            _write_table(out / "sweep.parquet", all_rows)
            failed = {k: v["why"] for k, v in outcome.items() if v["state"] == "failed"}
            result = {
                "study": study.name,
                "file": study.file,
                "runs": len(runs),
                "finished": sum(v["state"] == "finished" for v in outcome.values()),
                "kept": sorted(s.run_id for s in kept),
                "failed": failed,
                "not_run": [s.run_id for s in runs if s.run_id not in outcome],
                "cluster": where,
                "wall_time_s": round(time.perf_counter() - t0, 2),
                "run_wall_time_s": {
                    k: v["wall_time_s"] for k, v in outcome.items() if "wall_time_s" in v
                },
            }
            write_json_atomic(out / "sweep.json", result)
        finally:
            lock.release()
    if figures and all_rows:
        from aara.experiment.scaling import write_scaling

        result["scaling"] = write_scaling(make_table(all_rows), out)
    return result


def _done(summary: dict[str, Any], kept: bool = False) -> dict[str, Any]:
    return {
        "state": "finished",
        "status": summary.get("status"),
        "kept": kept,
        "wall_time_s": float(summary.get("totals", {}).get("wall_time_s", float("nan"))),
    }


def _run_all(
    to_run: Sequence[RunSpec],
    out: Path,
    rows: dict[str, list[dict[str, Any]]],
    outcome: dict[str, dict[str, Any]],
    workers: int,
    scheduler: str | None,
    client: Any,
    retries: int,
    bar: _Progress,
    fault: dict[str, Any] | None,
) -> None:
    """Submit every run, collect each as it finishes, rewrite the table as they do."""
    from distributed import as_completed

    own = client is None
    cluster = None
    if own:
        client, cluster = _client(min(workers, len(to_run)), scheduler)
    try:
        client.subscribe_topic(TOPIC, bar.on_event)
        futures: dict[Any, RunSpec] = {}
        # keys of this sweep only: two sweeps of the same runs into two folders on one
        # scheduler are two sets of tasks (equal keys would be computed once)
        token = uuid.uuid4().hex[:8]
        futures = {
            client.submit(
                run_one,
                spec,
                str(out / "runs" / spec.run_id),
                fault,
                key=f"aara-run-{spec.run_id}-{token}",
                retries=retries,
                pure=False,
            ): spec
            for spec in to_run
        }
        last = time.monotonic()
        for fut in as_completed(futures):
            spec = futures[fut]
            if fut.status == "finished":
                summary = fut.result()
                rows[spec.run_id] = run_rows(spec, summary)
                outcome[spec.run_id] = _done(summary)
                bar.end(spec.run_id, failed=False)
            else:
                exc = fut.exception()
                outcome[spec.run_id] = {"state": "failed", "why": f"{type(exc).__name__}: {exc}"}
                bar.end(spec.run_id, failed=True)
            fut.release()
            if time.monotonic() - last >= 2.0:  # stream the table, at most every 2 s
                _write_table(out / "sweep.parquet", [r for v in rows.values() for r in v])
                last = time.monotonic()
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        bar.close()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
