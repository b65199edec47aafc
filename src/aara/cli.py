"""The ``aara`` command line.

Subcommands::

    aara demo        re-run the paper's experiment on the simulated iCub (one seed)
    aara run         many seeds in parallel, then the aggregate of their figures
    aara compare     AARA beside Ashby's two systems and TAMER, same tutor and protocol
    aara sweep       a scaling study's grid of runs on Dask, into one table and figures
    aara plot        redraw Figure 5 from a run folder
    aara explain     why a run needed the NPs it needed (situations, overlaps)
    aara situations  what the robot's eye sees in each situation (visibility check)
    aara tasks check whether the eye can tell apart what task files want (conflicts)
    aara pictures    the scene and eye-view images for the README
    aara postures    re-solve the arm's four postures by inverse kinematics and check them
    aara teach       teach the robot yourself, in the browser
    aara yarp check  a real iCub (or iCub_SIM) over YARP: read everything, move nothing
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aara import __version__
from aara.argtypes import (
    figure_file,
    int_in,
    out_folder,
    protocol_spec,
    run_folder,
    seed_list,
)

#: Ranges of the options (checked where they are parsed).
MAX_SEED = 2**32 - 1
MAX_TRIALS = 1_000_000
MAX_STEPS = 1_000_000_000
MAX_JOBS = 256

DESCRIPTION = """\
AARA: the articulated abstraction-reaction accumulator of Larcombe, Morse & Cangelosi
(2011) on a simulated iCub. A tutor's "good"/"bad" signals (normativity perturbations,
NPs) teach the robot to react to what it sees, one task after another.
"""

EPILOG = """\
examples:
  aara demo                        the paper's run, seed 0, into runs/demo-seed0
  aara demo --seed 3 --out runs/s3
  aara run --seeds 0-9 --jobs 2    ten seeds, then median/min/max of each figure
  aara run --seeds 0-9 --resume    finish the seeds of a run that was cut short
  aara compare --world abstract --seeds 0-4   every learner, five seeds, side by side
  aara plot runs/demo-seed0        redraw its Figure 5
  aara explain runs/demo-seed0     which situations needed NPs, and why
  aara teach                       open the teaching page (http://127.0.0.1:8000)
  aara teach --port 0 --world abstract   any free port, the fast stand-in world
  aara situations                  what the robot's eye can tell apart
  aara yarp check --robot icubSim  reach an iCub_SIM over YARP, read it, move nothing
  aara teach --world yarp --robot icub   teach a real iCub yourself (you move the balls)
"""


def _scripted_world(text: str) -> str:
    """``--world`` of demo, run and compare: a world the scripted tutor can teach in."""
    if text == "yarp":
        raise argparse.ArgumentTypeError(
            "the scripted tutor cannot teach on the yarp world: a real table does not "
            "report where the balls are; teach it yourself: aara teach --world yarp"
        )
    return text


def _protocol_args(p: argparse.ArgumentParser, tasks: bool = False) -> None:
    """The world and the protocol (``aara demo``, ``run`` and ``compare``)."""
    p.add_argument(
        "--world",
        type=_scripted_world,
        choices=("mujoco", "abstract", "fast"),
        default="mujoco",
        help="mujoco: the simulated iCub (default); abstract: a symbolic stand-in "
        "of the same table, for fast studies; fast: the abstract table's rules with the "
        "simulated iCub's eye and timings (docs/fast-world.md)",
    )
    p.add_argument(
        "--max-trials",
        type=int_in(1, MAX_TRIALS),
        default=25,
        metavar="N",
        help="cap on trials per visit; a visit that reaches it is recorded as not "
        "learned and the run goes on (default 25; at least 4 with --protocol paper)",
    )
    if tasks:
        p.add_argument(
            "--tasks",
            default="E1,E2,E3",
            metavar="FILE_OR_NAME[,...]",
            help="the tasks taught: shipped names (E1, E2, E3) or task files (.toml; "
            "docs/design.md §4, 'Writing a task'), comma-separated (default E1,E2,E3)",
        )
    p.add_argument(
        "--protocol",
        type=_visit_list if tasks else protocol_spec,
        default="paper",
        help="'paper' (E1 E2 E1 E2 E3 E1 E2 E3, then E4) or a list like E1,E2"
        + (" (names of --tasks)" if tasks else ""),
    )


def _visit_list(text: str) -> str:
    """``--protocol`` of ``aara demo`` and ``run``: ``paper`` or task names like ``E1,E2``
    (checked against ``--tasks`` once they are read)."""
    envs = [e.strip() for e in text.split(",")]
    if text != "paper" and (not envs or not all(envs)):
        raise argparse.ArgumentTypeError(
            f"expected 'paper' or a list of task names like E1,E2, got {text!r}"
        )
    return text


class HelpLines(argparse.HelpFormatter):
    """argparse's help, except that an option's help with line breaks keeps them (the
    tutor presets, one a line)."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        if "\n" not in text:
            return super()._split_lines(text, width)
        out: list[str] = []
        for line in text.splitlines():
            out.extend(super()._split_lines(line, width))
        return out


def tutor_preset_arg(text: str) -> str:
    """``--tutor``: a name of aara.tutor.policy.TUTOR_PRESETS."""
    from aara.tutor.policy import tutor_preset

    try:
        return tutor_preset(text).name
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _tutor_list(text: str) -> list[str]:
    """``--tutors``: names of aara.tutor.policy.TUTOR_PRESETS, comma-separated, each once."""
    from aara.experiment.compare import parse_tutors

    try:
        return parse_tutors(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def tutor_help(lead: str) -> str:
    from aara.tutor.policy import DEFAULT_PRESET, TUTOR_PRESETS

    lines = [f"  {p.name}: {p.summary}" for p in TUTOR_PRESETS.values()]
    return "\n".join([f"{lead} (default {DEFAULT_PRESET}; docs/design.md §4):", *lines])


def _tutor_arg(p: argparse.ArgumentParser) -> None:
    """``--tutor`` (``aara demo``, ``run``, ``compare``)."""
    from aara.tutor.policy import DEFAULT_PRESET

    p.add_argument(
        "--tutor",
        type=tutor_preset_arg,
        default=DEFAULT_PRESET,
        metavar="PRESET",
        help=tutor_help("the scripted tutor's reward preset"),
    )


def _paper_args(p: argparse.ArgumentParser) -> None:
    """The options of one experiment (``aara demo`` and ``run``)."""
    from aara.learners.registry import NAMES

    _protocol_args(p, tasks=True)
    _tutor_arg(p)
    p.add_argument(
        "--learner",
        choices=NAMES,
        default="aara",
        help="who is taught: AARA (default), AARA with footnote 6's rule, Ashby's "
        "ultrastable system or accumulator of adaptations, or TAMER",
    )
    p.add_argument(
        "--rule",
        choices=("threshold", "multiplicative"),
        default=None,
        help="AARA's Eq. 4 as printed, or the paper's footnote 6 (default threshold; "
        "--rule multiplicative is --learner aara-multiplicative); AARA's only",
    )
    p.add_argument(
        "--max-steps",
        type=int_in(1, MAX_STEPS),
        default=60_000,
        metavar="N",
        help="safety cap on the run's time-steps (default 60000)",
    )
    _calibration_option(p)


def _calibration_option(p: argparse.ArgumentParser) -> None:
    """``--calibration`` of demo, run and compare."""
    p.add_argument(
        "--calibration",
        type=_calibration_arg,
        default=None,
        metavar="NAME|FILE",
        help="the fast world's calibration table: default or family (docs/fast-world.md), "
        "or a file of aara calibrate; recorded in config.json (default: the default table)",
    )


def _calibration_arg(text: str) -> str:
    """``--calibration``: a shipped table's name or an existing table file."""
    from aara.world.calibration import CalibrationError, resolve_calibration

    try:
        resolve_calibration(text)
    except CalibrationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


class UsageError(Exception):
    """Options that do not go together: a one-line error and exit status 2."""


def _protocol(args: argparse.Namespace):
    """The protocol of ``--protocol``, ``--max-trials`` and ``--tasks`` (read here: a task
    file with a mistake is a one-line error naming its line)."""
    from aara.experiment.protocol import Protocol
    from aara.tutor.taskfile import TaskFileError, load_tasks

    if args.max_trials < 4 and args.protocol == "paper":
        raise UsageError(
            "argument --max-trials: must be >= 4 with --protocol paper "
            "(visits end after 4 NP-free trials)"
        )
    tasks = None
    if getattr(args, "tasks", None) is not None:
        try:
            tasks = tuple(load_tasks(args.tasks).values())
        except TaskFileError as exc:
            raise UsageError(f"argument --tasks: {_one_line(str(exc))}") from None
    if tasks is not None and args.protocol != "paper":
        names = [t.env for t in tasks]
        unknown = [e.strip() for e in args.protocol.split(",") if e.strip() not in names]
        if unknown:
            raise UsageError(
                f"argument --protocol: expected 'paper' or a list of {', '.join(names)} "
                f"(the names of --tasks) like {names[0]},..., got {unknown[0]!r}"
            )
    try:
        protocol = Protocol.parse(
            args.protocol,
            max_trials=args.max_trials,
            leave_after=min(4, args.max_trials),
            tasks=tasks,
        )
    except ValueError as exc:
        raise UsageError(f"argument --protocol: {exc}") from None
    return protocol


def _one_line(text: str) -> str:
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _build_kwargs(args: argparse.Namespace) -> dict:
    from aara.experiment.run import AARA_LEARNERS
    from aara.model import Params

    protocol = _protocol(args)
    learner, rule = args.learner, args.rule
    if rule is not None and learner not in AARA_LEARNERS:
        raise UsageError(
            f"argument --rule: is AARA's, not --learner {learner}'s (AARA's learners: "
            f"{', '.join(AARA_LEARNERS)})"
        )
    if learner == "aara-multiplicative" and rule == "threshold":
        raise UsageError("argument --rule: --learner aara-multiplicative is --rule multiplicative")
    return {
        "world": args.world,
        "learner": learner,
        "params": Params(rule=rule or AARA_LEARNERS[learner]) if learner in AARA_LEARNERS else None,
        "protocol": protocol,
        "max_steps": args.max_steps,
        "scene": _scene_of(args),
        "tutor": args.tutor,
        "calibration": _calibration_of(args),
        "grid": _grid_of(args),
    }


def _calibration_of(args: argparse.Namespace) -> str | None:
    """``--calibration`` checked against ``--world`` (aara.experiment.run.check_calibration)."""
    from aara.experiment.run import check_calibration

    try:
        check_calibration(args.world, args.calibration)
    except ValueError as exc:
        raise UsageError(f"argument --calibration: {exc}; only with --world fast") from None
    return args.calibration


def _scene_arg(p: argparse.ArgumentParser) -> None:
    """``--scene`` of demo and run: a named scene of the MuJoCo world."""
    from aara.experiment.run import SCENES

    p.add_argument(
        "--scene",
        choices=SCENES,
        default="default",
        help="the MuJoCo world's scene: default, or hidden-carry (a broader thumb hides the "
        "carried ball from the eye; docs/design.md §2); recorded in config.json",
    )


def _scene_list(text: str) -> list[str]:
    """``--scenes``: names of aara.experiment.run.SCENES, comma-separated, each once."""
    from aara.experiment.compare import parse_scenes

    try:
        return parse_scenes(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _scenes_of(args: argparse.Namespace) -> list[str]:
    """``aara compare``'s scenes: ``--scenes``, else ``--scene`` alone; a scene but
    default off the MuJoCo world is a one-line error."""
    scenes = args.scenes if args.scenes is not None else [args.scene]
    other = [s for s in scenes if s != "default"]
    if other and args.world != "mujoco":
        flag = "--scenes" if args.scenes is not None else "--scene"
        raise UsageError(f"argument {flag}: {other[0]!r} is a scene of --world mujoco only")
    return scenes


def _scene_of(args: argparse.Namespace) -> str:
    if args.scene != "default" and args.world != "mujoco":
        raise UsageError(f"argument --scene: {args.scene!r} is a scene of --world mujoco only")
    return args.scene


def _grid_arg(p: argparse.ArgumentParser) -> None:
    """``--grid`` of demo, run and compare: the perceptual system's cells per hue."""
    p.add_argument(
        "--grid",
        type=_grid,
        default="16x12",
        metavar="COLSxROWS",
        help="cells per hue of the perceptual system: 16x12 (the paper's, P = 390; "
        "default), 32x24 (P = 1542), 64x48 (P = 6150), any grid that divides the eye's "
        "320 x 240 frame; --world mujoco only (docs/design.md §3); recorded in config.json",
    )


def _grid(text: str) -> str:
    """``--grid``: ``COLSxROWS`` (e.g. ``32x24``), checked by aara.perception.Grid."""
    from aara.perception import Grid

    try:
        return str(Grid.parse(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _grid_of(args: argparse.Namespace) -> str:
    """``--grid`` checked against ``--world`` (aara.experiment.run.check_grid)."""
    from aara.experiment.run import check_grid

    try:
        return str(check_grid(args.world, args.grid))
    except ValueError as exc:
        raise UsageError(f"argument --grid: {exc}") from None


def _error(exc: BaseException | str) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return 2


def cmd_demo(args: argparse.Namespace) -> int:
    from aara.experiment.records import RunExistsError, RunFolderError, check_run_folder
    from aara.experiment.run import run_experiment
    from aara.tutor.policy import DEFAULT_PRESET

    kwargs = _build_kwargs(args)
    out = args.out if args.out else _fresh(Path(f"runs/demo-seed{args.seed}"))
    try:
        check_run_folder(out, args.overwrite)
    except RunExistsError as exc:
        return _error(f"{exc} (or pass --overwrite)")
    except (RunFolderError, OSError) as exc:
        return _error(exc)
    who = "" if kwargs["learner"] == "aara" else f", learner {kwargs['learner']}"
    if kwargs["tutor"] != DEFAULT_PRESET:
        who += f", tutor {kwargs['tutor']}"
    print(f"Re-running the paper's experiment on the {args.world} world, seed {args.seed}{who}")
    print(f"  run folder: {out}")
    try:
        summary = run_experiment(
            out, seed=args.seed, progress=True, overwrite=args.overwrite, **kwargs
        )
    except RunExistsError as exc:
        return _error(f"{exc} (or pass --overwrite)")
    except (RunFolderError, OSError) as exc:
        return _error(exc)
    print()
    print(visit_table(summary))
    print()
    print(f"Figure 5: {out / 'figure5.png'}")
    print(f"Record:   {out}  (aara explain {out}: which situations needed NPs and why)")
    return 0


def _fresh(path: Path) -> Path:
    """``path``, or ``path-2``, ``path-3``, ... : the first that is new or empty."""
    candidate, i = path, 1
    while candidate.exists() and not (candidate.is_dir() and not any(candidate.iterdir())):
        i += 1
        candidate = path.with_name(f"{path.name}-{i}")
    return candidate


def visit_table(summary: dict) -> str:
    """The visits of a run beside the paper's figures."""
    names = [f"{v['env']}#{v['occurrence']}" for v in summary["visits"]]
    w = max([4, *map(len, names)]) + 1  # the paper's "E1#1 " as before; a task's name may be longer
    lines = [
        f"{'visit':<7}{'env':<{w}}{'phase':<6}{'steps':>7}{'trials':>8}{'NP-free':>9}"
        f"{'NP+':>6}{'NP-':>6}{'resets':>8}  learned"
    ]
    for i, (v, name) in enumerate(zip(summary["visits"], names, strict=True), 1):
        lines.append(
            f"{i:<7}{name:<{w}}{v['phase']:<6}{v['steps']:>7}"
            f"{v['trials']:>8}{v['np_free_trials']:>9}{v['np_positive']:>6}{v['np_negative']:>6}"
            f"{v['trials_reset']:>8}  {'yes' if v['learned'] else 'NO'}"
        )
    t, p = summary["totals"], summary["paper"]
    lines.append("")
    lines.append(f"{'':<24}{'this run':>12}{'paper':>10}")
    lines.append(f"{'time-steps':<24}{t['steps']:>12}{p['steps']:>10}")
    lines.append(
        f"{'NPs (+ / -)':<24}{t['np_total']:>5} ({t['np_positive']}/{t['np_negative']})"
        f"{p['np_total']:>6} (7/20)"
    )
    lines.append(f"{'NPs on later visits':<24}{t['revisit_nps']:>12}{p['revisit_nps']:>10}")
    lines.append(
        f"{'associated elements':<24}{t['associated_elements']:>12}{p['associated_elements']:>10}"
    )
    lines.append(f"{'unteachable NPs':<24}{t['unteachable']:>12}{0:>10}")
    lines.append(f"{'status':<24}{summary['status']:>12}")
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    from aara.experiment.aggregate import _comparable, format_aggregate, plan_seeds, run_seeds
    from aara.experiment.records import RunFolderError
    from aara.experiment.run import settings

    kwargs = _build_kwargs(args)
    seeds, out = args.seeds, args.out
    try:  # refuse before anything is touched
        plan_seeds(out, seeds, _comparable(settings(**kwargs)), args.overwrite, args.resume)
    except (RunFolderError, OSError) as exc:
        return _error(exc)
    print(f"{len(seeds)} seeds on the {args.world} world, {args.jobs} at a time -> {out}")
    try:
        agg = run_seeds(
            out,
            seeds,
            jobs=args.jobs,
            overwrite=args.overwrite,
            resume=args.resume,
            **kwargs,
        )
    except (RunFolderError, OSError) as exc:
        return _error(exc)
    print()
    print(format_aggregate(agg))
    print(f"\n{out / 'aggregate.json'}, {out / 'seeds.csv'}")
    return 1 if agg["failures"] or agg["incomplete"] else 0


def cmd_compare(args: argparse.Namespace) -> int:
    from aara.experiment.compare import (
        axes_of,
        compare,
        configurations,
        format_compare,
        max_steps_for,
        plan_compare,
        shared_settings,
    )
    from aara.experiment.records import RunFolderError

    protocol = _protocol(args)
    learners, seeds, out = args.learners, args.seeds, args.out
    tutors = args.tutors if args.tutors is not None else [args.tutor]
    scenes = _scenes_of(args)
    run_kwargs = {"world": args.world, "protocol": protocol, "max_steps": max_steps_for(protocol)}
    run_kwargs["grid"] = _grid_of(args)
    run_kwargs["calibration"] = _calibration_of(args)
    configs = configurations(learners, tutors, scenes)
    shared = shared_settings(configs, axes_of(configs), **run_kwargs)
    try:  # refuse before anything is touched
        plan_compare(out, list(shared), seeds, shared, resume=args.resume, overwrite=args.overwrite)
    except (RunFolderError, OSError) as exc:
        return _error(exc)
    argv = getattr(args, "argv", None)
    try:
        result = compare(
            out,
            learners,
            seeds,
            world=args.world,
            protocol=protocol,
            jobs=args.jobs,
            resume=args.resume,
            overwrite=args.overwrite,
            command=["aara", *argv] if argv is not None else list(sys.argv),
            tutors=tutors,
            scenes=scenes,
            grid=run_kwargs["grid"],
            calibration=run_kwargs["calibration"],
        )
    except (RunFolderError, OSError) as exc:
        return _error(exc)
    print()
    print(format_compare(result))
    print(f"\n{out / 'compare.parquet'}, {out / 'compare.json'}, {out / 'compare.png'}")
    return 1 if result["failures"] or result["incomplete"] else 0


def _learner_list(text: str) -> list[str]:
    """``--learners``: names of aara.learners.registry.NAMES, comma-separated, each once."""
    from aara.experiment.compare import parse_learners

    try:
        return parse_learners(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _load(run: Path):
    """The run record, its warnings printed (interrupted, damaged); None after an error."""
    from aara.experiment.records import RunRecordError, load_run

    try:
        rec = load_run(run)
    except (FileNotFoundError, RunRecordError, OSError) as exc:
        _error(exc)
        return None
    for warning in rec.warnings():
        print(f"warning: {run}: {warning}", file=sys.stderr)
    return rec


def cmd_plot(args: argparse.Namespace) -> int:
    from aara.experiment.figures import figure5

    rec = _load(args.run)
    if rec is None:
        return 2
    out = args.out if args.out else args.run / "figure5.png"
    try:
        figure5(rec, out)
    except (ValueError, OSError) as exc:
        return _error(exc)
    print(out)
    return 0


def _folder(text: str) -> Path:
    """``--mechanisms``: an existing folder."""
    from aara.argtypes import _path, _shown

    path = _path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{_shown(text)} is not a folder")
    return path


def _explain_mechanisms(root: Path) -> int:
    """``aara explain --mechanisms FOLDER``: the later-visit NPs of its runs by mechanism."""
    from aara.experiment.explain import format_mechanisms, mechanisms, run_folders
    from aara.experiment.records import RunRecordError

    try:
        table = mechanisms(run_folders(root))
    except (ValueError, FileNotFoundError, RunRecordError, OSError) as exc:
        return _error(_one_line(str(exc)))
    print(format_mechanisms(table))
    return 0


def cmd_explain(args: argparse.Namespace) -> int:
    from aara.experiment.explain import explain, format_report
    from aara.experiment.records import write_json_atomic

    if args.mechanisms is not None:
        return _explain_mechanisms(args.mechanisms)
    rec = _load(args.run)
    if rec is None:
        return 2
    try:
        report = explain(rec)
    except ValueError as exc:
        return _error(exc)
    print(format_report(report))
    path = args.run / "explain.json"
    try:
        write_json_atomic(path, report)
    except OSError as exc:
        print(f"warning: could not write {path}: {exc}", file=sys.stderr)
        return 0
    print(f"\n(also in {path})")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """``aara sweep`` (the block of :mod:`aara.experiment.sweep`)."""
    from aara.experiment.records import RunFolderError
    from aara.experiment.scaling import format_scaling
    from aara.experiment.study import StudyFileError, load_study, study_path
    from aara.experiment.sweep import sweep

    if args.scheduler is not None and any(a.startswith("--workers") for a in args.argv):
        raise UsageError("argument --workers: is the LocalCluster's; not with --scheduler")
    try:
        study = load_study(study_path(args.study))
    except StudyFileError as exc:
        return _error(_one_line(str(exc)))
    out = args.out or Path("runs") / f"sweep-{study.name}"
    try:
        result = sweep(
            study,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            retries=args.retries,
        )
    except (RunFolderError, ValueError, OSError) as exc:
        return _error(exc)
    if "scaling" in result:
        print(format_scaling(result["scaling"]))
    print(
        f"{result['finished']}/{result['runs']} runs finished in {result['wall_time_s']:.0f} s"
        f" -> {out}/sweep.parquet, scaling.json and figures"
    )
    for run, why in result["failed"].items():
        print(f"  FAILED {run}: {why}")
    if result["not_run"]:
        print(f"  {len(result['not_run'])} runs not made (aara sweep --resume)")
    return 1 if result["failed"] or result["not_run"] else 0


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (exit status 2)."""

    def error(self, message: str):  # type: ignore[override]
        message = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from aara.learners.registry import NAMES as LEARNERS

    ap = _Parser(
        prog="aara",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--version", action="version", version=f"aara {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="command")

    p = sub.add_parser(
        "demo",
        help="re-run the paper's experiment on the simulated iCub",
        description="The whole protocol (E1 E2 E1 E2 E3 E1 E2 E3, then E4) with "
        "the scripted tutor, on the simulated iCub, with a progress bar; then "
        "the visits beside the paper's figures and Figure 5.",
        formatter_class=HelpLines,
    )
    p.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=0,
        help=f"seeds the world and the model, 0..{MAX_SEED} (default 0)",
    )
    p.add_argument("--out", type=out_folder, help="run folder (default runs/demo-seed<N>)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run in --out (removed as a whole first; a folder that is not a "
        "run folder is never removed)",
    )
    _paper_args(p)
    _scene_arg(p)
    _grid_arg(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "run",
        help="many seeds in parallel, then the aggregate",
        description="Run the experiment for several seeds in parallel "
        "processes (each in OUT/seed-N), then print the median, min and max of "
        "each figure against the paper's.",
        formatter_class=HelpLines,
    )
    p.add_argument(
        "--seeds",
        type=seed_list,
        default="0-9",
        help="e.g. 0-9 or 0,3,5-7 (default 0-9; at most 10000 seeds, each 0..2^32-1)",
    )
    p.add_argument(
        "--jobs",
        type=int_in(1, MAX_JOBS),
        default=2,
        help=f"processes at once, 1..{MAX_JOBS} (default 2)",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        default="runs/seeds",
        help="folder for the runs (default runs/seeds); must be new or empty unless "
        "--resume or --overwrite",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the runs in --out (removed as a whole first)",
    )
    again.add_argument(
        "--resume",
        action="store_true",
        help="keep the seeds whose runs finished, run the others again from scratch "
        "(same options as the first time), and rewrite the aggregate",
    )
    _paper_args(p)
    _scene_arg(p)
    _grid_arg(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "compare",
        help="AARA beside Ashby's two systems and TAMER: same robot, tutor and protocol",
        description="Teach every learner with every seed through the same protocol, with "
        "the same scripted tutor, on the same world (each run in OUT/<learner>/seed<N>; a "
        "visit not learned within --max-trials is recorded as not learned and the protocol "
        "goes on; each run's cap on time-steps is set from the protocol, so a learner that "
        "never learns ends too). Then OUT/compare.parquet (a row per learner, seed and "
        "visit), OUT/compare.json (per learner: median and min-max over seeds) and "
        "OUT/compare.png (NPs per visit), and the table on stdout. With --tutors, every "
        "learner is taught by every tutor preset (runs in OUT/<learner>/<tutor>/seed<N>); with "
        "--scenes, in every scene of the MuJoCo world (the scene is the folder before "
        "seed<N>).",
        formatter_class=HelpLines,
    )
    p.add_argument(
        "--learners",
        type=_learner_list,
        default=",".join(LEARNERS),
        help=f"comma-separated, each once (default: all of {','.join(LEARNERS)})",
    )
    p.add_argument(
        "--seeds",
        type=seed_list,
        default="0-9",
        help="e.g. 0-9 or 0,3,5-7 (default 0-9); every learner runs every seed",
    )
    p.add_argument(
        "--jobs",
        type=int_in(1, MAX_JOBS),
        default=2,
        help=f"processes at once, 1..{MAX_JOBS} (default 2)",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        default="runs/compare",
        help="folder for the comparison (default runs/compare); must be new or empty "
        "unless --resume or --overwrite",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the comparison in --out (its runs and files are removed first)",
    )
    again.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs that finished (same options as the first time), make the "
        "others again from scratch, and rewrite the table, aggregate and figure",
    )
    _protocol_args(p, tasks=True)
    _tutor_arg(p)
    p.add_argument(
        "--tutors",
        type=_tutor_list,
        default=None,
        metavar="PRESET,...",
        help="tutor presets to compare, comma-separated, each once: every learner is "
        "taught by each (default: --tutor's alone)",
    )
    _calibration_option(p)
    _scene_arg(p)
    p.add_argument(
        "--scenes",
        type=_scene_list,
        default=None,
        metavar="SCENE,...",
        help="MuJoCo scenes to compare, comma-separated, each once: every learner and "
        "preset is taught in each (default: --scene's alone)",
    )
    _grid_arg(p)
    p.set_defaults(func=cmd_compare)

    # ---- aara sweep (aara.experiment.sweep; docs/scaling.md)
    p = sub.add_parser(
        "sweep",
        help="a scaling study's grid of runs on Dask, into one table and its figures",
        description="Read the study file (docs/scaling.md, 'Writing a study'), make every "
        "run of its grid (learners x rules x task orders x seeds x settings; each teaches "
        "its N tasks cumulatively) on Dask distributed: a LocalCluster of --workers "
        "processes by default, or the workers of --scheduler. Each run goes in "
        "OUT/runs/<run id>; OUT/sweep.parquet (a row per run x task visit) is rewritten "
        "as runs finish; then OUT/scaling.json and the figures. A run that fails is "
        "retried; --resume makes only the runs not finished.",
    )
    p.add_argument(
        "study",
        type=Path,
        help="the study file (.toml), or a shipped study: default (AARA over the 12-task "
        "family, fast world), paper-tasks (E1-E3, abstract world) or baselines (the family "
        "with every learner); docs/scaling.md",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        help="the sweep's folder (default runs/sweep-<study name>); must be new or empty "
        "unless --resume",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler (e.g. tcp://10.0.0.1:8786) whose workers see --out; "
        "default: a LocalCluster on this machine",
    )
    p.add_argument(
        "--workers",
        type=int_in(1, MAX_JOBS),
        default=2,
        help=f"LocalCluster worker processes, one thread each, 1..{MAX_JOBS} (default 2)",
    )
    p.add_argument(
        "--retries",
        type=int_in(0, 100),
        default=2,
        help="times a run that raises is tried again (default 2)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs that finished, make the others (from scratch), rewrite the "
        "table and figures",
    )
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("plot", help="redraw Figure 5 from a run folder")
    p.add_argument("run", type=run_folder, help="a run folder (from aara demo, run or teach)")
    p.add_argument(
        "--out",
        type=figure_file,
        help="image file (.png, .pdf, .svg, ...) in an existing folder (default RUN/figure5.png)",
    )
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "explain",
        help="why a run needed the NPs it needed",
        description="For every situation: the NPs per unit and trial, the "
        "elements active, the activation margins at each NP; the situations "
        "whose NPs undo each other (destructive overlap) and those helped by "
        "earlier learning (constructive); each NP on a later visit with the mechanism "
        "that explains it (docs/design.md §5). Writes RUN/explain.json. With --mechanisms "
        "FOLDER instead: the later-visit NPs of every run under FOLDER (a comparison's, "
        "say), counted by mechanism per learner, tutor preset and scene.",
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("run", type=run_folder, nargs="?", help="a run folder")
    which.add_argument(
        "--mechanisms",
        type=_folder,
        metavar="FOLDER",
        help="a folder of runs (e.g. aara compare's --out): their later-visit NPs by "
        "mechanism, one line per learner/tutor/scene",
    )
    p.set_defaults(func=cmd_explain)

    from aara.survey import taskcheck

    p = sub.add_parser("tasks", help="task files: check them before teaching")
    tasks = p.add_subparsers(dest="tasks_command", metavar="{check}", required=True)
    p = tasks.add_parser(
        "check",
        help="can the eye tell apart what the tasks want told apart (conflicts)",
        description="Stage every situation of the tasks on the world; per unit and pair of "
        "situations that want different reactions, say whether some element >= alpha tells "
        "them apart. Two tasks that want different reactions to what looks the same are in "
        "conflict. Exit status 0: no conflict; 1: conflicts (or unteachable or unseen "
        "states); 2: a bad task file (file:line: reason).",
    )
    taskcheck.add_arguments(p)
    p.set_defaults(func=taskcheck.run)

    p = sub.add_parser("situations", help="what the eye sees in each situation", add_help=False)
    p.set_defaults(func=_forward("aara.survey.visibility"))
    p = sub.add_parser("pictures", help="the scene and eye-view images", add_help=False)
    p.set_defaults(func=_forward("aara.survey.pictures"))
    p = sub.add_parser(
        "postures", help="re-solve the arm's postures by inverse kinematics", add_help=False
    )
    p.set_defaults(func=_forward("aara.world.postures"))
    p = sub.add_parser(
        "calibrate", help="rebuild the fast world's eye from MuJoCo records", add_help=False
    )
    p.set_defaults(func=_forward("aara.world.calibration"))
    p = sub.add_parser("teach", help="teach the robot yourself, in the browser", add_help=False)
    p.set_defaults(func=_forward("aara.teach.server"))
    p = sub.add_parser(
        "yarp", help="a real iCub over YARP: aara yarp check (moves nothing)", add_help=False
    )
    p.set_defaults(func=_forward("aara.world.yarp.check", "yarp_main"))
    return ap


#: Forwarded subcommands that report their own errors (the teaching server).
_OWN_ERRORS = frozenset({"aara.teach.server", "aara.world.yarp.check"})


def _forward(module: str, entry: str = "main"):
    """A subcommand whose options are parsed by ``module.main(argv)`` (or ``entry``); a
    file it cannot write is a one-line error (exit status 2), except where ``module``
    reports its own."""

    def run(args: argparse.Namespace) -> int:
        import importlib

        main = getattr(importlib.import_module(module), entry)
        if module in _OWN_ERRORS:
            return int(main(args.rest) or 0)
        try:
            return int(main(args.rest) or 0)
        except OSError as exc:
            return _error(exc)

    return run


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status:
    0 done, 2 a bad option or a refused folder (one line on stderr), 1 seeds that failed
    or a check that found problems, 130 interrupted."""
    argv = sys.argv[1:] if argv is None else argv
    ap = build_parser()
    forwarded = {"situations", "pictures", "postures", "teach", "yarp", "calibrate"}
    try:
        if argv and argv[0] in forwarded:
            args = ap.parse_args(argv[:1])
            args.rest = argv[1:]
        else:
            args = ap.parse_args(argv)
        if not getattr(args, "func", None):
            ap.print_help()
            return 0
        args.argv = list(argv)
        return int(args.func(args) or 0)
    except SystemExit as exc:  # argparse: --help, --version (0) or a bad option (2)
        return _exit_status(exc)
    except UsageError as exc:
        print(f"aara {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted; what was done so far is in the run folder", file=sys.stderr)
        return 130


def _exit_status(exc: SystemExit) -> int:
    if exc.code is None or isinstance(exc.code, int):
        return int(exc.code or 0)
    print(f"error: {exc.code}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
