"""One experiment, end to end: build the world, perception, learner and tutor; run the
protocol; write the run folder; draw Figure 5.

This is what ``aara demo``, ``aara run`` and ``aara compare`` call. The learner is AARA
by default, or any of :data:`aara.learners.registry.NAMES` (``learner=``): the same world,
perception, scripted tutor and protocol teach each. ``config.json`` records it as
``"learner"`` (its name) and ``"params"`` (its parameters: :class:`aara.Params` for AARA,
the baseline's own otherwise), and the tasks taught whole as ``"tasks"`` (name -> the task
file's contents, :func:`aara.tutor.taskfile.table_to_data`; the protocol's
:attr:`~aara.experiment.protocol.Protocol.tasks`). The scripted tutor's reward preset
(``tutor=``, a name of :data:`aara.tutor.policy.TUTOR_PRESETS`) is recorded in
``"tutor"`` as ``"preset"`` (its name) and ``"policy"`` (its choices), beside its
``"timing"``; records made before presets had neither and ran the default, ``at-start``.
The perceptual system's grid of cells per hue (``grid=``, :class:`aara.perception.Grid`;
the paper's 16 x 12 by default) is recorded as ``"grid"``, ``[cols, rows]``; records made
before it was a choice perceived with 16 x 12 (docs/design.md §3).
"""

from __future__ import annotations

import platform
import sys
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aara.experiment.loop import Experiment
from aara.experiment.protocol import Protocol
from aara.experiment.records import RunWriter, check_run_folder
from aara.learners.base import Learner
from aara.learners.registry import NAMES, make_learner
from aara.model import AARA, Params
from aara.tutor.policy import DEFAULT_PRESET, tutor_preset
from aara.tutor.scripted import ScriptedTutor, TutorTiming
from aara.world.base import UNITS, Embodiment

if TYPE_CHECKING:
    from aara.perception import Grid

WORLDS = ("mujoco", "abstract", "fast")
#: The learners that are AARA (one per update rule; ``params`` is their :class:`Params`).
AARA_LEARNERS = {"aara": "threshold", "aara-multiplicative": "multiplicative"}
#: What a learner is told of the scripted tutor's delay, unless its parameters say otherwise.
#: TAMER's credit density models the delay of whoever gives the reinforcement (Knox & Stone
#: fit theirs to people); here that is the scripted tutor, whose delay is known exactly
#: (:attr:`ScriptedTutor.DELAY`): the NP credits the reaction it judged. A person teaching
#: (``aara teach``) keeps Knox & Stone's human density. See docs/design.md §6.
TUTOR_DELAY: dict[str, dict[str, float]] = {
    "tamer": {
        "delay": "uniform",
        "delay_min": ScriptedTutor.DELAY[0],
        "delay_max": ScriptedTutor.DELAY[1],
    },
}


def make_world(
    name: str,
    scene: str = "default",
    calibration: str | Path | None = None,
    grid: Grid | tuple[int, int] | str = (16, 12),
    **mujoco_options: Any,
) -> Embodiment:
    """The embedded worlds: ``"mujoco"`` (the simulated iCub; default) or ``"abstract"``.

    ``scene`` names a scene of :data:`aara.world.mujoco_scene.SCENES` (the MuJoCo world
    only: the abstract world has one table, and refuses any scene but ``"default"``);
    ``calibration`` is the fast world's table (a name of
    :data:`aara.world.calibration.CALIBRATIONS` or a file; None: its own choice);
    ``grid`` is the grid the world will be perceived with (:func:`check_grid`: only the
    MuJoCo world takes one but the paper's); ``mujoco_options`` go to
    :class:`~aara.world.mujoco_world.MujocoTabletop` (e.g. ``scene_size``).
    """
    check_scene(name, scene)
    check_calibration(name, calibration)
    check_grid(name, grid)
    if name == "mujoco":
        from aara.world.mujoco_world import MujocoTabletop

        if scene != "default":
            mujoco_options["scene"] = scene
        return MujocoTabletop(**mujoco_options)
    if name == "abstract":
        from aara.world.abstract import AbstractTabletop

        return AbstractTabletop()
    if name == "fast":  # the abstract table's rules, MuJoCo's eye and timings
        from aara.world.fast import FastTabletop

        return FastTabletop(calibration)
    raise ValueError(f"unknown world {name!r}; expected one of {WORLDS}")


#: The scenes of the MuJoCo world (:data:`aara.world.mujoco_scene.SCENES`, named here so
#: that checking a name does not import MuJoCo).
SCENES = ("default", "hidden-carry")


def check_scene(world: str, scene: str) -> None:
    """A ``ValueError`` unless ``scene`` is a scene of ``world`` (only the MuJoCo world
    has variants; the abstract and fast worlds have only ``"default"``: the fast world's
    calibration table was made on the default scene)."""
    if not isinstance(scene, str) or scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}; expected one of {SCENES}")
    if world != "mujoco" and scene != "default":
        raise ValueError(
            f"scene {scene!r} is a scene of the MuJoCo world; the {world} world has only 'default'"
        )


def check_calibration(world: str, calibration: str | Path | None) -> None:
    """A ``ValueError`` if a ``calibration`` is given for a world but the fast one."""
    if calibration is not None and world != "fast":
        raise ValueError(
            f"calibration {str(calibration)!r} is the fast world's table; the {world} world "
            "has none"
        )


#: The MuJoCo world's eye, (height, width) (``TableLayout.eye_size`` of every scene, named
#: here so that checking a grid does not import MuJoCo).
MUJOCO_EYE = (240, 320)


def check_grid(world: str, grid: Grid | tuple[int, int] | str) -> Grid:
    """The :class:`aara.perception.Grid` of ``grid`` (a Grid, ``(cols, rows)`` or
    ``"COLSxROWS"``), checked against ``world`` (docs/design.md §3).

    The MuJoCo world renders its eye at 320 x 240: it takes any grid that divides the
    frame (16 x 12, 32 x 24, 64 x 48, ...). The abstract world paints each ball as whole
    cells of the paper's 16 x 12 grid, and the fast world looks up tables of pixel counts
    per 16 x 12 cell: both take only the paper's grid (a finer one would only cut the
    same painted cells into pieces).

    Raises
    ------
    ValueError
        A bad grid; a grid but 16 x 12 off the MuJoCo world; a grid that does not divide
        the MuJoCo eye's frame.
    """
    from aara.perception import PAPER_GRID, Grid

    g = Grid.of(grid)
    if world in ("abstract", "fast") and g != PAPER_GRID:
        why = (
            "paints each ball as whole cells of the paper's 16x12 grid"
            if world == "abstract"
            else "is a table of pixel counts per cell of the paper's 16x12 grid"
        )
        raise ValueError(
            f"grid {g}: the {world} world {why}, so it can be perceived only with 16x12 "
            "(a finer grid needs an image rendered at that resolution: --world mujoco)"
        )
    if world == "mujoco":
        g.check_frame(*MUJOCO_EYE)
    return g


def versions() -> dict[str, str]:
    """Versions of everything whose numbers can change a run's results."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("aara", "numpy", "mujoco", "icub-models", "gymnasium", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def learner_name(model: object) -> str:
    """The :data:`~aara.learners.registry.NAMES` name of a learner object (AARA by its rule)."""
    if isinstance(model, AARA):
        return "aara" if model.params.rule == "threshold" else "aara-multiplicative"
    kind = getattr(type(model), "kind", None)
    if not isinstance(kind, str) or kind not in NAMES:
        raise ValueError(f"not a learner of aara.learners: {type(model).__name__}")
    return kind


def resolve_learner(
    learner: str = "aara",
    params: Params | None = None,
    learner_params: dict[str, Any] | None = None,
) -> tuple[str, dict[str, Any]]:
    """The learner's recorded name and its full parameters, checked.

    ``params`` (an :class:`aara.Params`) belongs to the AARA learners: ``"aara"`` with
    ``rule="multiplicative"`` *is* ``"aara-multiplicative"`` (and is recorded so);
    ``learner_params`` (a dict) to the baselines.

    Returns
    -------
    name : str
    params : dict
        Every parameter, defaults filled in (what ``config.json`` records as ``"params"``).

    Raises
    ------
    ValueError
        An unknown learner; ``params`` for a baseline or ``learner_params`` for AARA;
        ``"aara-multiplicative"`` with ``params.rule`` not multiplicative; a bad parameter.
    """
    if not isinstance(learner, str) or learner not in NAMES:
        raise ValueError(f"unknown learner {learner!r}; learners are {list(NAMES)}")
    if learner in AARA_LEARNERS:
        if learner_params:
            raise ValueError(
                f"learner_params are a baseline's; give {learner!r}'s as params (aara.Params)"
            )
        if params is None:
            params = Params.paper()
            if learner == "aara-multiplicative":
                params = Params.from_dict({**params.to_dict(), "rule": "multiplicative"})
        elif not isinstance(params, Params):
            raise ValueError(f"params must be an aara.Params, got {type(params).__name__}")
        elif learner == "aara-multiplicative" and params.rule != "multiplicative":
            raise ValueError(
                "learner 'aara-multiplicative' is AARA with rule='multiplicative', "
                f"not {params.rule!r}"
            )
        name = "aara" if params.rule == "threshold" else "aara-multiplicative"
        return name, params.to_dict()
    if params is not None:
        raise ValueError(
            f"params (aara.Params) are AARA's; give {learner!r}'s as learner_params (a dict)"
        )
    if learner_params is not None and not isinstance(learner_params, dict):
        raise ValueError(f"learner_params must be a dict, got {type(learner_params).__name__}")
    learner_params = dict(learner_params or {})
    delay = TUTOR_DELAY.get(learner, {})
    if not delay.keys() & learner_params.keys():  # the user's delay, if any, wins whole
        learner_params.update(delay)
    probe = make_learner(learner, 1, UNITS, 0, **learner_params)
    return learner, probe.params.to_dict()  # type: ignore[attr-defined]


def build_learner(name: str, params: dict[str, Any], n_abstractions: int, seed: int) -> Learner:
    """The learner ``name`` with the full ``params`` of :func:`resolve_learner`."""
    if name in AARA_LEARNERS:
        return AARA(n_abstractions, UNITS, params=Params.from_dict(params), seed=seed)
    return make_learner(name, n_abstractions, UNITS, seed, **params)


def settings(
    world: str = "mujoco",
    params: Params | None = None,
    timing: TutorTiming | None = None,
    protocol: Protocol | None = None,
    max_steps: int = 60_000,
    learner: str = "aara",
    learner_params: dict[str, Any] | None = None,
    scene: str = "default",
    tutor: str = DEFAULT_PRESET,
    calibration: str | Path | None = None,
    grid: Grid | tuple[int, int] | str = (16, 12),
) -> dict[str, Any]:
    """What, besides the seed, decides a run's results: the fields of ``config.json`` that
    runs of one experiment share (``aara run --resume`` and ``aara compare --resume``
    check them). A record without ``"learner"`` (made before there was a choice) is AARA's;
    one without ``"tasks"`` (made before tasks were files) taught the shipped E1, E2, E3;
    one without ``"scene"`` (made before there were scenes) ran on ``"default"``; one
    whose ``"tutor"`` has no ``"preset"`` (made before presets) ran ``at-start``; one
    without ``"grid"`` (made before grids) perceived with ``[16, 12]``. The fast
    world's have ``"calibration"`` (:func:`aara.world.calibration.calibration_record`: the
    table's name or file and digest; None, and absent from ``config.json``, for none given).

    Raises
    ------
    ValueError
        See :func:`resolve_learner`; a scene not of ``world`` (:func:`check_scene`); an
        unknown ``tutor`` preset; a ``calibration`` off the fast world, or not a shipped
        table's name nor a file; a grid ``world`` does not take (:func:`check_grid`).
    """
    check_scene(world, scene)
    check_calibration(world, calibration)
    cells = check_grid(world, grid)
    preset = tutor_preset(tutor)
    name, full = resolve_learner(learner, params, learner_params)
    timing = timing or TutorTiming()
    protocol = protocol or Protocol.paper()
    out = {
        "world": world,
        "scene": scene,
        "learner": name,
        "params": full,
        "tutor": {"kind": "scripted", **preset.record(), "timing": asdict(timing)},
        "protocol": protocol.to_dict(),
        "tasks": protocol.tasks_record(),
        "max_steps": max_steps,
        "grid": cells.to_list(),
    }
    if world == "fast":
        from aara.world.calibration import calibration_record

        out["calibration"] = calibration_record(calibration)
    return out


def run_experiment(
    out: str | Path,
    seed: int = 0,
    world: str = "mujoco",
    params: Params | None = None,
    timing: TutorTiming | None = None,
    protocol: Protocol | None = None,
    max_steps: int = 60_000,
    progress: bool = False,
    overwrite: bool = False,
    figure: bool = True,
    learner: str = "aara",
    learner_params: dict[str, Any] | None = None,
    scene: str = "default",
    tutor: str = DEFAULT_PRESET,
    calibration: str | Path | None = None,
    grid: Grid | tuple[int, int] | str = (16, 12),
) -> dict[str, Any]:
    """Run the paper's experiment (or ``protocol``) with ``seed``; returns the summary.

    The same seed seeds the world and the learner (AARA's offsets b, Ashby's step
    functions). Everything is written to the run folder ``out`` (see
    :mod:`aara.experiment.records`).

    Parameters
    ----------
    learner : str
        One of :data:`aara.learners.registry.NAMES` (default ``"aara"``).
    params : aara.Params, optional
        AARA's parameters (the AARA learners only; default the paper's).
    learner_params : dict, optional
        A baseline's parameters (see :func:`aara.learners.make_learner`).
    scene : str
        The MuJoCo world's scene (:data:`aara.world.mujoco_scene.SCENES`; default
        ``"default"``), recorded in ``config.json``.
    tutor : str
        The scripted tutor's reward preset, a name of
        :data:`aara.tutor.policy.TUTOR_PRESETS` (default ``"at-start"``).
    calibration : str or path, optional
        The fast world's table: a name of :data:`aara.world.calibration.CALIBRATIONS` or a
        file (default None: ``AARA_FAST_CALIBRATION``, else the default table); recorded
        in ``config.json`` as ``"calibration"`` (:func:`settings`) when given.
    grid : aara.perception.Grid, (int, int) or str
        The perceptual system's cells per hue (default the paper's ``(16, 12)``, P = 390;
        ``(32, 24)``: P = 1542; ``(64, 48)``: P = 6150), the MuJoCo world only
        (:func:`check_grid`); recorded in ``config.json`` as ``"grid"``.

    Raises
    ------
    aara.experiment.records.RunFolderError
        ``out`` cannot take the run (it holds a run and ``overwrite`` is false; it holds
        something else; a live process writes it); checked before anything is built.
    ValueError
        ``max_steps`` < 1, an unknown ``world`` or ``tutor`` preset, a bad learner or
        parameter (:func:`resolve_learner`), a bad ``calibration`` (:func:`settings`), a
        grid the world does not take (:func:`check_grid`).
    """
    from aara.perception import Perception

    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    if world not in WORLDS:
        raise ValueError(f"unknown world {world!r}; expected one of {WORLDS}")
    timing = timing or TutorTiming()
    protocol = protocol or Protocol.paper()
    shared = settings(
        world, params, timing, protocol, max_steps, learner, learner_params, scene, tutor,
        calibration=calibration, grid=grid,
    )  # fmt: skip
    check_run_folder(out, overwrite)
    perception = Perception(grid=shared["grid"])
    env = make_world(world, scene, calibration=calibration, grid=shared["grid"])
    try:
        perception.check_world(env)  # the world's own frame and grids
        model = build_learner(shared["learner"], shared["params"], perception.n_elements, seed)
        config = {
            "seed": seed,
            "world": world,
            "scene": scene,
            "grid": shared["grid"],
            "world_info": asdict(env.info),
            "units": UNITS,
            "n_abstractions": perception.n_elements,
            "learner": shared["learner"],
            "params": shared["params"],
            "model_seed": model.seed,
            "tutor": shared["tutor"],
            "protocol": shared["protocol"],
            "tasks": shared["tasks"],
            "max_steps": max_steps,
            **({"calibration": shared["calibration"]} if calibration is not None else {}),
            "versions": versions(),
            "argv": sys.argv,
        }
        writer = RunWriter(out, config, overwrite=overwrite)
    except BaseException:
        env.close()
        raise
    exp = Experiment(
        env,
        getattr(env, "perceive", perception),  # a calibrated world gives p itself (fast)
        model,
        ScriptedTutor(timing, tables=protocol.tables, preset=tutor),
        protocol,
        writer,
        seed=seed,
        max_steps=max_steps,
    )
    bar = _progress_bar(seed) if progress else None
    with writer:
        try:
            summary = exp.run(progress=bar.update if bar else None)
        finally:
            if bar:
                bar.close()
            env.close()
    if figure:
        from aara.experiment.figures import figure5

        figure5(Path(out), Path(out) / "figure5.png")
    return summary


class _progress_bar:
    """A tqdm bar: time-steps, environment, trial and NPs so far."""

    def __init__(self, seed: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(unit=" steps", desc=f"seed {seed}", dynamic_ncols=True, mininterval=0.5)
        self.last = 0

    def update(self, info: dict[str, Any]) -> None:
        self.bar.update(info["t"] - self.last)
        self.last = info["t"]
        self.bar.set_postfix_str(
            f"visit {info['visit']}/{info['n_visits']} {info['env']}#{info['occurrence']} "
            f"trial {info['trial']}  NPs +{info['np_positive']}/-{info['np_negative']}",
            refresh=False,
        )

    def close(self) -> None:
        self.bar.close()
