"""Does it accumulate? AARA beside the learners a user would compare it with (``aara compare``).

Every learner of :data:`aara.learners.registry.NAMES` is taught by the same scripted tutor
through the same protocol, on the same world and perception, for each seed: one run
folder per learner and seed. The tutor's reward preset
(:data:`aara.tutor.policy.TUTOR_PRESETS`) can be a second axis (``tutors``), and the MuJoCo
world's scene (:data:`aara.experiment.run.SCENES`) a third (``scenes``): then every
learner is taught by every preset in every scene, and a *configuration*
(:class:`Configuration`: learner, preset, scene) is what each line compares. A visit not
learned within its trial cap is recorded as not learned and the protocol goes on; a
learner that never learns still ends, because every run's cap on time-steps
(:func:`max_steps_for`) is larger than any protocol the tutor can make of it.

The folder of a comparison::

    OUT/
      <learner>/seed<N>/   one run folder per learner and seed (aara.experiment.records)
      <learner>/<tutor>/seed<N>/   instead, when more than one tutor preset is compared
      <learner>/<tutor>/<scene>/seed<N>/   ... and more than one scene (a single preset:
                           <learner>/<scene>/seed<N>/)
      compare.parquet      a row per configuration x seed x visit (:data:`COLUMNS`)
      compare.json         per configuration: medians with min-max over seeds; the command
      compare.png          NPs per visit, one line per configuration (median, quartiles)
      writer.lock          held while ``aara compare`` works on it

A configuration's *label* is its folder under ``OUT`` (``aara``, or ``aara/paper`` when the
presets vary, ``aara/paper/hidden-carry`` when the scenes vary too): the key of
``compare.json``'s ``"learners"`` and the figure's legend. An axis that takes a single
value stays out of the folders and labels, so a comparison of learners alone (or of one
scene) keeps its layout and resumes as before.

``compare.parquet`` holds no wall time: the same seeds give the same table. The runs are
made in spawned processes (:func:`aara.experiment.aggregate.run_in_processes`).
``--resume`` keeps the runs that finished with the same settings and makes the others
again from scratch; a folder that holds anything else is never touched, and one that
holds a comparison is refused without ``--resume``.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from aara.experiment.aggregate import (
    _comparable,
    _error_text,
    clear_runs,
    collect_runs,
    plan_runs,
    run_in_processes,
)
from aara.experiment.protocol import PAPER, Protocol
from aara.experiment.records.base import (
    LOCK_NAME,
    write_json_atomic,
)
from aara.experiment.records.folders import (
    _is_temp,
    claim_folder,
    foreign_entries,
    remove_run,
)
from aara.experiment.run import SCENES
from aara.learners.registry import NAMES
from aara.tutor.policy import DEFAULT_PRESET, TUTOR_PRESETS
from aara.tutor.scripted import TutorTiming

__all__ = [
    "AXES",
    "COLUMNS",
    "Configuration",
    "compare",
    "compare_figure",
    "format_compare",
    "max_steps_for",
    "parse_learners",
    "parse_scenes",
    "parse_tutors",
    "plan_compare",
    "visit_table",
]

#: The files of a comparison's folder besides its learners' folders.
COMPARE_FILES = frozenset({"compare.parquet", "compare.json", "compare.png", LOCK_NAME})
#: The columns of ``compare.parquet``, one row per learner x seed x visit of the protocol.
COLUMNS = (
    "learner",  # the learner's name
    "tutor",  # the tutor's reward preset (aara.tutor.policy.TUTOR_PRESETS)
    "scene",  # the MuJoCo world's scene (aara.experiment.run.SCENES; "default" elsewhere)
    "seed",
    "visit",  # 1 = the protocol's first visit
    "env",
    "occurrence",  # 1 = the first visit to env
    "phase",  # "main" or "E4"
    "reached",  # False: the run ended before this visit (at its cap on time-steps)
    "np_positive",
    "np_negative",
    "np_total",
    "unteachable",
    "trials",
    "trials_reset",
    "steps",
    "learned",  # the visit ended with leave_after NP-free trials in a row
    "status",  # the run's: "complete" or "max_steps"
)
#: The figures of ``compare.json`` per learner, as (key, label of the printed table).
FIGURES = (
    ("tasks_learned", "tasks learned"),
    ("visits_learned", "visits learned"),
    ("np_total", "NPs"),
    ("np_first_visits", "NPs, first visits"),
    ("np_later_visits", "NPs, later visits"),
    ("trials_per_task", "trials/task"),
    ("steps", "time-steps"),
    ("wall_time_s", "wall time/run (s)"),
)
#: Where the printed table puts the count of runs with no NP on any later visit (after
#: this figure of :data:`FIGURES`).
ZERO_LATER_AFTER = "np_later_visits"
_SEED_DIR = re.compile(r"seed(0|[1-9][0-9]*)")


class Configuration(NamedTuple):
    """What one line of a comparison teaches: a learner, taught by a tutor preset, in a
    scene of the world.

    A further axis is a further field here, with its names in :data:`AXES`;
    :func:`configurations`, :func:`axes_of` and :meth:`label` follow.
    """

    learner: str
    tutor: str = DEFAULT_PRESET
    scene: str = "default"

    def label(self, axes: Sequence[str]) -> str:
        """The configuration's name and folder under a comparison's ``OUT``: its values
        on ``axes`` (the axes that vary), joined by ``/``; e.g. ``aara/paper`` or
        ``aara/hidden-carry``."""
        return "/".join(getattr(self, a) for a in axes)


#: The axes of a comparison, in the order of their folders, each with its names.
AXES: dict[str, tuple[str, ...]] = {
    "learner": NAMES,
    "tutor": tuple(TUTOR_PRESETS),
    "scene": SCENES,
}


def configurations(
    learners: Sequence[str], tutors: Sequence[str], scenes: Sequence[str] = ("default",)
) -> list[Configuration]:
    """Every learner with every tutor preset in every scene: learners first, then
    presets, then scenes."""
    return [Configuration(n, t, sc) for n in learners for t in tutors for sc in scenes]


def axes_of(configs: Sequence[Configuration]) -> tuple[str, ...]:
    """The axes that name a comparison's folders and lines: the learner always, any other
    axis only when it takes more than one value."""
    return tuple(
        a
        for i, a in enumerate(AXES)
        if i == 0 or len({c[i] for c in configs}) > 1  # fields are in the order of AXES
    )


# --------------------------------------------------------------------------- options
def _names(text: str, valid: Sequence[str], what: str, plural: str, expected: str) -> list[str]:
    """``text``'s comma-separated names of ``valid``, each once (a ``ValueError`` names
    the first bad one: ``what``, ``plural`` and ``expected`` word the messages)."""
    names = [n.strip() for n in text.split(",")]
    if not text.strip() or any(not n for n in names):
        raise ValueError(f"expected {expected}, got {text!r}")
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise ValueError(f"unknown {what} {unknown[0]!r}; {plural} are {', '.join(valid)}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{what} {twice[0]!r} is named twice")
    return names


def parse_learners(text: str) -> list[str]:
    """``"aara,tamer"`` → ``["aara", "tamer"]``: names of :data:`NAMES`, each once.

    Raises
    ------
    ValueError
        An empty list, an unknown name, or a name twice.
    """
    return _names(text, NAMES, "learner", "learners", "learners like aara,tamer")


def parse_tutors(text: str) -> list[str]:
    """``"at-start,paper"`` → ``["at-start", "paper"]``: names of
    :data:`~aara.tutor.policy.TUTOR_PRESETS`, each once.

    Raises
    ------
    ValueError
        An empty list, an unknown name (the message lists the presets), or a name twice.
    """
    return _names(
        text, tuple(TUTOR_PRESETS), "tutor preset", "presets", "tutor presets like at-start,paper"
    )


def parse_scenes(text: str) -> list[str]:
    """``"default,hidden-carry"`` → ``["default", "hidden-carry"]``: names of
    :data:`aara.experiment.run.SCENES`, each once.

    Raises
    ------
    ValueError
        An empty list, an unknown name (the message lists the scenes), or a name twice.
    """
    return _names(text, tuple(SCENES), "scene", "scenes", "scenes like default,hidden-carry")


def check_scenes(world: str, scenes: Sequence[str]) -> None:
    """A ``ValueError`` (one line) if a scene but ``"default"`` is asked of a world that
    has no scenes (only the MuJoCo world has)."""
    other = [s for s in scenes if s != "default"]
    if other and world != "mujoco":
        raise ValueError(
            f"scene {other[0]!r} is a scene of the MuJoCo world; the {world} world has only "
            "'default'"
        )


def max_steps_for(protocol: Protocol, timing: TutorTiming | None = None) -> int:
    """The cap on a run's time-steps that no run of ``protocol`` reaches while the tutor
    makes progress: the sum over visits of ``max_trials`` x (the environment's phases + 1)
    x the tutor's ``stuck`` time.

    The scripted tutor resets a trial that made no progress (reached no new phase) for
    ``stuck``, so a trial lasts at most one ``stuck`` per phase of its environment (the
    +1 is slack for the trial's end and the next layout); a visit ends after
    ``max_trials`` trials, learned or not.
    """
    timing = timing or TutorTiming()
    stuck = timing.steps(timing.stuck)
    phases = {t.env: t.phases for t in protocol.tasks}  # the tasks of --tasks, by name
    return sum(v.max_trials * (len(phases[v.env]) + 1) * stuck for v in protocol.visits)


MAX_STEPS_RULE = (
    "sum over the protocol's visits of max_trials x (phases of its environment + 1) x the "
    "tutor's stuck time in steps (a trial without progress for that long is reset)"
)


# --------------------------------------------------------------------------- folders
def run_folder(out: Path, label: str, seed: int) -> Path:
    """``out/<label>/seed<N>`` (a label: ``aara``, or ``aara/paper``;
    :meth:`Configuration.label`)."""
    return Path(out) / label / f"seed{seed}"


def _walk(
    folder: Path,
    label: str,
    axes: Sequence[str],
    runs: dict[tuple[str, int], Path],
    foreign: list[str],
) -> None:
    """The runs under a configuration's folder ``folder`` (its label so far, ``label``):
    ``seed<N>`` folders, and the folders of the further ``axes``' values, in order."""
    for sub in sorted(folder.iterdir()):
        name = f"{label}/{sub.name}"
        is_dir = sub.is_dir() and not sub.is_symlink()
        m = _SEED_DIR.fullmatch(sub.name)
        if m and is_dir:
            runs[(label, int(m.group(1)))] = sub
            foreign.extend(f"{name}/{x}" for x in foreign_entries(sub))
            continue
        later = [i for i, a in enumerate(axes) if sub.name in AXES[a]]
        if later and is_dir:
            _walk(sub, name, axes[later[0] + 1 :], runs, foreign)
        else:
            foreign.append(name + ("/" if sub.is_dir() else ""))


def _entries(out: Path) -> tuple[dict[tuple[str, int], Path], list[str]]:
    """The run folders of a comparison's folder by (label, seed), in either layout, and
    every entry that does not belong."""
    runs: dict[tuple[str, int], Path] = {}
    foreign: list[str] = []
    for entry in sorted(out.iterdir()):
        if entry.name in NAMES and entry.is_dir() and not entry.is_symlink():
            _walk(entry, entry.name, tuple(AXES)[1:], runs, foreign)
        elif not (
            (entry.name in COMPARE_FILES or _is_temp(entry.name))
            and entry.is_file()
            and not entry.is_symlink()
        ):
            foreign.append(entry.name + ("/" if entry.is_dir() else ""))
    return runs, foreign


def plan_compare(
    out: str | Path,
    labels: Sequence[str],
    seeds: Sequence[int],
    shared: dict[str, dict[str, Any]],
    resume: bool = False,
    overwrite: bool = False,
    note: Callable[[str], None] | None = None,
) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
    """Check, without touching anything, that the comparison can be made in ``out``;
    returns the (label, seed) runs to make and those kept (``resume``: finished with
    the same settings, ``shared[label]``, and intact records: ``note`` is told of a
    damaged one, which is made again; ``overwrite``: none kept, all made again).
    ``labels`` are the configurations' (:meth:`Configuration.label`; learners' names
    when only learners are compared).

    Raises
    ------
    ValueError
        Both ``resume`` and ``overwrite``.
    RunExistsError
        ``out`` holds runs or a comparison, and neither ``resume`` nor ``overwrite`` is
        given.
    NotARunFolderError
        ``out`` is a file, or holds anything but a comparison's runs and files.
    RunInUseError
        A live process writes ``out`` or one of its runs.
    RunFolderError
        ``resume``: a finished run was made with other settings (names the field).
    """
    if resume and overwrite:
        raise ValueError("overwrite and resume exclude each other")
    return plan_runs(
        out,
        [(name, s) for name in labels for s in seeds],
        _entries,
        lambda key: shared[key[0]],
        folder_kind="a comparison's folder",
        exists=(
            "already holds a comparison ({what}); pass --resume to finish it, "
            "--overwrite to replace it, or choose another --out"
        ),
        hint="or pass --overwrite, or choose another --out",
        resume=resume,
        overwrite=overwrite,
        note=note,
    )


def _clear_comparison(out: Path) -> None:
    """Remove a comparison's runs and files (nothing else: a foreign entry is refused)."""
    clear_runs(out, _entries, COMPARE_FILES, "a comparison's folder")
    for name in NAMES:
        sub = out / name
        if sub.is_dir():
            for inner in sorted(sub.rglob("*"), key=lambda p: -len(p.parts)):
                if inner.is_dir() and not inner.is_symlink() and not any(inner.iterdir()):
                    inner.rmdir()  # an emptied folder of a further axis
            if not any(sub.iterdir()):
                sub.rmdir()


def shared_settings(
    configs: Sequence[Configuration], axes: Sequence[str], **run_kwargs: Any
) -> dict[str, dict[str, Any]]:
    """Each configuration's settings by label (what a kept run must have been made
    with; :func:`aara.experiment.run.settings`, as read back from JSON)."""
    from aara.experiment.run import settings

    return {
        c.label(axes): _comparable(
            settings(learner=c.learner, tutor=c.tutor, scene=c.scene, **run_kwargs)
        )
        for c in configs
    }


# --------------------------------------------------------------------------- running
def compare(
    out: str | Path,
    learners: Sequence[str],
    seeds: Sequence[int],
    world: str = "mujoco",
    protocol: Protocol | None = None,
    jobs: int = 2,
    resume: bool = False,
    echo: Callable[[str], None] = print,
    command: Sequence[str] | None = None,
    figure: bool = True,
    overwrite: bool = False,
    tutors: Sequence[str] | None = None,
    scenes: Sequence[str] | None = None,
    grid: Any = (16, 12),
    calibration: str | Path | None = None,
) -> dict[str, Any]:
    """Teach every learner with every seed (the paper's protocol by default); write
    ``compare.parquet``, ``compare.json`` and ``compare.png``; return ``compare.json``'s
    content.

    Parameters
    ----------
    out : path
        The comparison's folder: new or empty, unless ``resume``.
    learners : list of str
        Names of :data:`aara.learners.registry.NAMES`.
    seeds : list of int
    world : {"mujoco", "fast", "abstract"}
    protocol : Protocol, optional
        Default :meth:`Protocol.paper`.
    jobs : int
        Runs at once (spawned processes).
    resume : bool
        Keep the runs that finished with the same settings; make the others again.
    echo : callable
        Where the progress lines go.
    command : list of str, optional
        The command line, recorded in ``compare.json``.
    figure : bool
        Draw each run's Figure 5.
    overwrite : bool
        Replace a comparison in ``out`` (its runs and files are removed first; anything
        else in ``out`` is refused). Excludes ``resume``.
    tutors : list of str, optional
        The scripted tutor's reward presets (:data:`aara.tutor.policy.TUTOR_PRESETS`;
        default ``["at-start"]``): every learner is taught by each. With more than one,
        the runs are in ``out/<learner>/<tutor>/seed<N>``.
    scenes : list of str, optional
        The MuJoCo world's scenes (:data:`aara.experiment.run.SCENES`; default
        ``["default"]``, the only scene of the other worlds): every learner and preset is
        taught in each. With more than one, the scene is the last folder before
        ``seed<N>``.
    grid : aara.perception.Grid, (int, int) or str
        The perceptual system's cells per hue, every run's (default the paper's 16 x 12;
        another on the MuJoCo world only: :func:`aara.experiment.run.check_grid`).
    calibration : str or Path, optional
        The fast world's table, every run's (a name of
        :data:`aara.world.calibration.CALIBRATIONS` or a table file; recorded in each
        run's config, so ``resume`` keeps only runs made with it). None: the world's own.

    Raises
    ------
    ValueError
        Bad learners, tutor presets, scenes (a scene but ``"default"`` off the MuJoCo
        world), seeds, world or ``jobs``; a ``calibration`` off the fast world.
    aara.experiment.records.RunFolderError
        ``out`` cannot take the comparison (see :func:`plan_compare`); checked before
        anything is touched.
    """
    from aara.experiment.run import WORLDS

    learners = parse_learners(",".join(learners)) if learners else parse_learners("")
    tutors = parse_tutors(",".join(tutors)) if tutors is not None else [DEFAULT_PRESET]
    scenes = parse_scenes(",".join(scenes)) if scenes is not None else ["default"]
    seeds = list(seeds)
    if not seeds or any(
        isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**32 for s in seeds
    ):
        raise ValueError(f"seeds must be a non-empty list of integers in 0..2**32-1: {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct: {seeds!r}")
    if world not in WORLDS:
        raise ValueError(f"unknown world {world!r}; expected one of {WORLDS}")
    check_scenes(world, scenes)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    protocol = protocol or Protocol.paper()
    max_steps = max_steps_for(protocol)
    run_kwargs = {
        "world": world,
        "protocol": protocol,
        "max_steps": max_steps,
        "grid": grid,
        "calibration": calibration,
    }
    configs = configurations(learners, tutors, scenes)
    axes = axes_of(configs)
    by_label = {c.label(axes): c for c in configs}
    shared = shared_settings(configs, axes, **run_kwargs)
    out = Path(out)
    to_run, kept = plan_compare(
        out, list(by_label), seeds, shared, resume=resume, overwrite=overwrite, note=echo
    )

    def prepare(folder: Path) -> None:
        if overwrite:
            _clear_comparison(folder)
            return
        for name, s in to_run:
            remove_run(run_folder(folder, name, s))

    lock = claim_folder(out, overwrite=resume or overwrite, clear=prepare)
    t0 = time.perf_counter()
    total = len(configs) * len(seeds)
    errors: dict[tuple[str, int], BaseException] = {}
    result: dict[str, Any] = {}
    presets = f" x {len(tutors)} tutor presets" if len(tutors) > 1 else ""
    presets += f" x {len(scenes)} scenes" if len(scenes) > 1 else ""
    try:
        echo(
            f"{total} runs ({len(learners)} learners{presets} x {len(seeds)} seeds) on the "
            f"{world} world, {jobs} at a time -> {out}; each run capped at {max_steps} "
            "time-steps"
        )
        for i, (name, s) in enumerate(kept, 1):
            folder = run_folder(out, name, s)
            if figure and not (folder / "figure5.png").exists():
                from aara.experiment.figures import figure5  # killed before it was drawn

                figure5(folder, folder / "figure5.png")
            echo(f"[{i}/{total}] {name} seed {s}: finished before, kept")
        done = len(kept)

        def report(
            key: tuple[str, int], summary: dict[str, Any] | None, exc: BaseException | None
        ) -> None:
            nonlocal done
            done += 1
            name, s = key
            if exc is not None:
                echo(f"[{done}/{total}] {name} seed {s} FAILED: {_error_text(exc)}")
                return
            assert summary is not None
            tot, visits = summary["totals"], summary["visits"]
            first = sum(v["np_positive"] + v["np_negative"] for v in visits if v["occurrence"] == 1)
            echo(
                f"[{done}/{total}] {name} seed {s}: {summary['status']}, {tot['steps']} steps, "
                f"NPs {tot['np_total']} (first visits {first}, later {tot['revisit_nps']}), "
                f"visits learned {sum(bool(v['learned']) for v in visits)}/"
                f"{len(protocol.visits)}, {tot['wall_time_s']:.0f} s  "
                f"({time.perf_counter() - t0:.0f} s so far)"
            )

        tasks = {
            (name, s): {
                "out": run_folder(out, name, s),
                "seed": s,
                "learner": by_label[name].learner,
                "tutor": by_label[name].tutor,
                "scene": by_label[name].scene,
                "figure": figure,
                **run_kwargs,
            }
            for name, s in to_run
        }
        run_in_processes(tasks, jobs, report, errors)
    finally:
        try:
            folders = {(n, s): run_folder(out, n, s) for n in by_label for s in seeds}
            summaries, failures, incomplete = collect_runs(folders, errors)
            table = visit_table(summaries, protocol, by_label, seeds)
            result = summarize(table, summaries, by_label, seeds, protocol)
            result.update(
                command=list(command) if command is not None else None,
                axes=list(axes),
                tutors=list(tutors),
                scenes=list(scenes),
                world=world,
                seeds=list(seeds),
                protocol=protocol.to_dict(),
                max_steps=max_steps,
                max_steps_rule=MAX_STEPS_RULE,
                settings={name: shared[name] for name in by_label},
                failures={f"{n} seed {s}": v for (n, s), v in sorted(failures.items())},
                incomplete={f"{n} seed {s}": v for (n, s), v in sorted(incomplete.items())},
                wall_time_s=round(time.perf_counter() - t0, 1),
                paper=PAPER,
            )
            _write_table(out / "compare.parquet", table)
            write_json_atomic(out / "compare.json", result)
            compare_figure(table, out / "compare.png", protocol, by_label)
        finally:
            lock.release()
    return result


# --------------------------------------------------------------------------- the table
def _by_label(configs: Mapping[str, Configuration] | Sequence[str]) -> dict[str, Configuration]:
    """``{label: Configuration}``; a list of learners' names: each with the default preset."""
    if isinstance(configs, Mapping):
        return dict(configs)
    return {name: Configuration(name) for name in configs}


def visit_table(
    summaries: dict[tuple[str, int], dict[str, Any]],
    protocol: Protocol,
    configs: Mapping[str, Configuration] | Sequence[str],
    seeds: Sequence[int],
) -> Any:
    """The rows of ``compare.parquet`` (a pandas DataFrame of :data:`COLUMNS`): one per
    configuration x seed x visit of ``protocol``, for the runs that finished
    (``summaries``, by (label, seed)), in the order of ``configs`` (``{label:
    Configuration}``, or learners' names), then seeds, then visits."""
    import pandas as pd

    counts = ("np_positive", "np_negative", "unteachable", "trials", "trials_reset", "steps")
    rows = []
    for name, config in _by_label(configs).items():
        for s in seeds:
            summary = summaries.get((name, s))
            if summary is None:
                continue
            recorded = summary["visits"]
            occurrences: dict[str, int] = {}
            for i, plan in enumerate(protocol.visits):
                occ = occurrences[plan.env] = occurrences.get(plan.env, 0) + 1
                row: dict[str, Any] = {
                    "learner": config.learner,
                    "tutor": config.tutor,
                    "scene": config.scene,
                    "seed": s,
                    "visit": i + 1,
                    "env": plan.env,
                    "occurrence": occ,
                    "phase": plan.phase,
                    "reached": i < len(recorded),
                    "status": summary["status"],
                }
                if i < len(recorded):
                    v = recorded[i]
                    row.update({k: int(v[k]) for k in counts})
                    row["np_total"] = row["np_positive"] + row["np_negative"]
                    row["learned"] = bool(v["learned"])
                else:
                    row.update({k: None for k in (*counts, "np_total")})
                    row["learned"] = False
                rows.append(row)
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    ints = ("np_positive", "np_negative", "np_total", "unteachable", "trials", "trials_reset")
    for col in (*ints, "steps"):
        df[col] = df[col].astype("Int64")
    df["seed"] = df["seed"].astype("int64")
    df["visit"] = df["visit"].astype("int64")
    df["occurrence"] = df["occurrence"].astype("int64")
    df["reached"] = df["reached"].astype(bool)
    df["learned"] = df["learned"].astype(bool)
    return df


def _write_table(path: Path, table: Any) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from aara.atomic import atomic_write

    with atomic_write(path, "wb") as f:
        pq.write_table(pa.Table.from_pandas(table, preserve_index=False), f)


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }


def _rows_of(table: Any, config: Configuration) -> Any:
    return table[
        (table["learner"] == config.learner)
        & (table["tutor"] == config.tutor)
        & (table["scene"] == config.scene)
    ]


def summarize(
    table: Any,
    summaries: dict[tuple[str, int], dict[str, Any]],
    configs: Mapping[str, Configuration] | Sequence[str],
    seeds: Sequence[int],
    protocol: Protocol,
) -> dict[str, Any]:
    """``compare.json``'s ``"learners"``: per configuration (by label; a learner's name
    when only learners are compared), its ``learner``, ``tutor`` and ``scene``, the median
    and min-max over its finished runs of each of :data:`FIGURES`, and each seed's values.

    * ``tasks_learned``: environments whose first visit was learned (of the protocol's);
    * ``visits_learned``: visits learned, of all the protocol's;
    * ``np_total``: NPs in the run (first visits + later visits, E4's included);
    * ``np_first_visits`` / ``np_later_visits``: NPs on first visits / on the others
      (a later visit: an environment's occurrence > 1, E4's visits included);
    * ``trials_per_task``: the trials of the first visit to each task (environment),
      the leave-after NP-free trials included, averaged over the tasks the run reached;
      a first visit not learned counts its ``max_trials``. The per-task values are in
      ``trials_by_task`` (median, min-max over runs, per environment) and each seed's
      ``trials_first_visit``;
    * ``steps``, ``wall_time_s``: the run's time-steps and wall time.

    Besides these, ``zero_later_visits``: ``{"count": k, "of": n}``, the runs (of the
    ``n`` finished) with no NP on any later visit, the paper's claim.
    """
    envs = [e for e in protocol.names if any(v.env == e for v in protocol.visits)]
    out: dict[str, Any] = {}
    for name, config in _by_label(configs).items():
        per_seed: dict[str, dict[str, Any]] = {}
        for s in seeds:
            summary = summaries.get((name, s))
            if summary is None:
                continue
            rows = _rows_of(table, config)
            rows = rows[rows["seed"] == s]
            first = rows[rows["occurrence"] == 1]
            later = rows[rows["occurrence"] > 1]
            trials = {
                str(r.env): int(r.trials) for r in first.itertuples() if r.reached
            }  # the first visit to each task the run reached
            per_seed[str(s)] = {
                "status": summary["status"],
                "tasks_learned": int(first["learned"].sum()),
                "visits_learned": int(rows["learned"].sum()),
                "np_total": int(rows["np_total"].sum()),
                "np_first_visits": int(first["np_total"].sum()),
                "np_later_visits": int(later["np_total"].sum()),
                "trials_per_task": float(np.mean(list(trials.values()))) if trials else None,
                "trials_first_visit": trials,
                "steps": int(summary["totals"]["steps"]),
                "wall_time_s": float(summary["totals"].get("wall_time_s", float("nan"))),
            }
        statuses: dict[str, int] = {}
        for v in per_seed.values():
            statuses[v["status"]] = statuses.get(v["status"], 0) + 1
        out[name] = {
            "learner": config.learner,
            "tutor": config.tutor,
            "scene": config.scene,
            "runs": len(per_seed),
            "statuses": statuses,
            **{
                key: _stats([v[key] for v in per_seed.values() if v[key] is not None])
                for key, _ in FIGURES
            },
            "zero_later_visits": {
                "count": sum(v["np_later_visits"] == 0 for v in per_seed.values()),
                "of": len(per_seed),
            },
            "trials_by_task": {
                env: _stats(
                    [
                        v["trials_first_visit"][env]
                        for v in per_seed.values()
                        if env in v["trials_first_visit"]
                    ]
                )
                for env in envs
            },
            "per_seed": per_seed,
        }
    return {"learners": out, "tasks": envs, "visits": len(protocol.visits)}


def format_compare(result: dict[str, Any]) -> str:
    """The per-learner table (median (min-max) over seeds) and what did not finish."""
    seeds = result.get("seeds", [])

    def num(v: float, key: str) -> str:
        if float(v).is_integer() or (key == "wall_time_s" and v >= 10):
            return f"{v:.0f}"
        return f"{v:.1f}"

    head = ["/".join(result.get("axes", ["learner"])), "runs"]
    for key, lb in FIGURES:
        head.append(lb)
        if key == ZERO_LATER_AFTER:
            head.append("no later NP")
    table = [head]
    for name, row in result["learners"].items():
        cells = [name, f"{row['runs']}/{len(seeds)}"]
        for key, _ in FIGURES:
            st = row.get(key)
            cells.append(
                "-"
                if st is None
                else f"{num(st['median'], key)} ({num(st['min'], key)}-{num(st['max'], key)})"
            )
            if key == ZERO_LATER_AFTER:
                zero = row.get("zero_later_visits")
                cells.append("-" if zero is None else f"{zero['count']}/{zero['of']}")
        table.append(cells)
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in table
    ]
    n_tasks, n_visits = len(result.get("tasks", [])), result.get("visits", 0)
    lines.append(
        f"  tasks learned: of {n_tasks} (first visit learned); visits learned: of {n_visits}; "
        "median (min-max) over seeds"
    )
    lines.append(
        "  no later NP: runs with no NP on any later visit, of those finished; trials/task: "
        "trials of the first visit to each task, averaged over the tasks"
    )
    capped = [
        f"{name} {row['statuses']['max_steps']}"
        for name, row in result["learners"].items()
        if row["statuses"].get("max_steps")
    ]
    if capped:
        lines.append(
            f"  runs stopped at the cap of {result.get('max_steps')} time-steps: "
            + ", ".join(capped)
        )
    for what, why in result.get("failures", {}).items():
        lines.append(f"  FAILED {what}: {why}")
    for what, why in result.get("incomplete", {}).items():
        lines.append(f"  {what}: {why} (not in the figures above; aara compare --resume)")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the figure
def compare_figure(
    table: Any,
    path: str | Path | None,
    protocol: Protocol,
    learners: Mapping[str, Configuration] | Sequence[str],
    dpi: int = 130,
):
    """NPs per visit (x: the protocol's visits), one line per configuration (``{label:
    Configuration}``, labelled by it, or learners' names): the median over
    seeds with the interquartile band; the first visits to E1/E2/E3 are marked, the later
    visits shaded. Saved to ``path`` if given; returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from aara.atomic import atomic_write

    n = len(protocol.visits)
    x = np.arange(1, n + 1)
    fig, ax = plt.subplots(figsize=(max(9.0, 0.6 * n + 4.5), 4.8))
    occ: dict[str, int] = {}
    labels = []
    for i, plan in enumerate(protocol.visits, 1):
        k = occ[plan.env] = occ.get(plan.env, 0) + 1
        labels.append(f"{plan.env}#{k}" + ("\nE4" if plan.phase == "E4" else ""))
        if k == 1:
            ax.axvline(i, color="black", lw=0.8, ls="--", zorder=1)
            ax.text(
                i,
                1.0,
                f" first {plan.env}",
                transform=ax.get_xaxis_transform(),
                ha="left",
                va="top",
                fontsize=8,
            )
        else:
            ax.axvspan(i - 0.5, i + 0.5, color="#eeeeee", lw=0, zorder=0)
    colours = plt.get_cmap("tab10")
    top = 1.0
    for j, (name, config) in enumerate(_by_label(learners).items()):
        rows = _rows_of(table, config)
        rows = rows[rows["reached"]]
        if rows.empty:
            continue
        med, lo, hi = (np.full(n, np.nan) for _ in range(3))
        for i in range(n):
            vals = rows.loc[rows["visit"] == i + 1, "np_total"].dropna().to_numpy(dtype=float)
            if len(vals):
                med[i], lo[i], hi[i] = np.percentile(vals, [50, 25, 75])
        seeds = rows["seed"].nunique()
        c = colours(j % 10)
        ax.plot(x, med, marker="o", ms=3.5, lw=1.4, color=c, label=f"{name} ({seeds} seeds)")
        ax.fill_between(x, lo, hi, color=c, alpha=0.2, lw=0)
        if np.isfinite(hi).any():
            top = max(top, float(np.nanmax(hi)))
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(-0.3, top * 1.6)
    ax.set_xlim(0.5, n + 0.5)
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_xlabel("visit (grey: a later visit to an environment)")
    ax.set_ylabel("NPs in the visit (median, band: quartiles)")
    ax.set_title("Does it accumulate? NPs per visit, same world, tutor and protocol", fontsize=10)
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    fig.tight_layout()
    if path is not None:
        path = Path(path)
        try:
            with atomic_write(path, "wb") as f:
                fig.savefig(f, dpi=dpi, format="png")
        finally:
            plt.close(fig)
    return fig
