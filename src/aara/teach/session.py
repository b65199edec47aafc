"""The teaching session of ``aara teach``: one simulation, driven by validated commands.

Nothing here knows of the web. :class:`TeachSession` owns the world (the simulated iCub
by default), the perceptual system, the learner (AARA by default, or any of
:data:`aara.learners.registry.NAMES`: ``learner=``, or the ``learner`` command, which
starts the session's model afresh with another) and a :class:`~aara.experiment.loop.Loop`
that records everything into a run folder of the same format as ``aara demo``'s (so
``aara plot`` and ``aara explain`` work on it). Two tutors can teach:

- :class:`HumanTutor`, the person at the page: "good" (+0.5) or "bad" (−0.5) for a unit,
  applied at the next time-step, and the person's hand actions on the balls, carried out
  at once (so the reply says whether the world allowed them);
- with the autopilot on, the :class:`~aara.tutor.scripted.ScriptedTutor` of docs/design.md §4
  decides for the environment chosen (E1, E2 or E3), and the person's presses are still
  allowed (a person's NP wins over the autopilot's for the same unit and time-step).

Every NP is recorded with ``"reason": "person"`` (or the scripted tutor's reason), the
judged ``"state"`` (the unit's target as the scene shows it), and the ``"situation"`` and
``"appropriate"`` reaction of :func:`~aara.tutor.situations.classify` for the chosen
environment, so ``aara explain`` can read a taught run like a scripted one.

A new *visit* (the run record's unit of an environment's teaching) starts when the
environment changes or the autopilot is switched on or off; its ``phase`` is
``"autopilot"`` or ``"person"``.

:class:`~aara.teach.runner.SessionRunner` runs a session in one thread, the only one that
touches it: at robot speed (10 time-steps per second of wall time; 0.25-20 times that, or as fast as
possible; paused; single steps). Commands come in through a thread-safe queue; they are
parsed and checked first (:func:`parse_command`), and a bad one gets an error reply and
changes nothing. The thread publishes :class:`Frame` s (the state, and the eye image and
the scene view as JPEG) for any number of viewers; a viewer that goes away changes
nothing. The record's rows, its summary and the model are written every ``save_every``
steps (and on pause and on shutdown), so a crash loses little.
"""

from __future__ import annotations

import datetime
import sys
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from aara.experiment.bookkeeping import Bookkeeping
from aara.experiment.loop import Loop
from aara.experiment.protocol import PAPER, VisitPlan, VisitRecord
from aara.experiment.records import RunWriter
from aara.learners.base import Learner, give_context
from aara.learners.registry import NAMES, load_learner, make_learner
from aara.model import AARA, Params
from aara.perception import Perception, perception_from
from aara.teach import view
from aara.teach.commands import (
    HISTORY,
    RECENT_NPS,
    Command,
    CommandError,
    WorldFactory,
    parse_command,
)
from aara.teach.human import HumanTutor
from aara.teach.models import ModelsFolder
from aara.tutor.base import NP_MAGNITUDE
from aara.tutor.policy import DEFAULT_PRESET, tutor_preset
from aara.tutor.scripted import ScriptedTutor, TutorTiming
from aara.tutor.situations import ENVIRONMENTS, start_layout
from aara.world import make_world
from aara.world.base import BALLS, UNITS, UNKNOWN, Embodiment, SceneState, TutorAction

#: Why the autopilot cannot teach on a world whose balls are unknown (a real table).
NO_AUTOPILOT = (
    "the autopilot (the scripted tutor) needs to know where the balls are, which this "
    "world cannot tell (a real table): teach by hand"
)


def balls_known(scene: SceneState) -> bool:
    """The world reports where the balls are (not so on a real table: UNKNOWN)."""
    return all(b.where != UNKNOWN for b in scene.balls.values())


# --------------------------------------------------------------------------- the session
def default_run_folder(root: str | Path = "runs") -> Path:
    """``runs/teach-<YYYYmmdd-HHMMSS>`` (with ``-2``, ``-3``, ... if that one is taken)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"teach-{stamp}"
    candidate, i = base, 1
    while candidate.exists():
        i += 1
        candidate = base.with_name(f"{base.name}-{i}")
    return candidate


def check_model(model: Learner, n_abstractions: int) -> None:
    """Refuse a model that does not fit this robot (its units or perception differ).

    Raises
    ------
    ValueError
    """
    if model.n_abstractions != n_abstractions:
        raise ValueError(
            f"the model reacts to {model.n_abstractions} abstractions; this robot's "
            f"perception gives {n_abstractions}"
        )
    units = {k: list(v) for k, v in model.units.items()}
    if units != {k: list(v) for k, v in UNITS.items()}:
        raise ValueError(f"the model's units {units} are not this robot's {dict(UNITS)}")


class TeachSession:
    """The simulation of ``aara teach`` (see the module docstring). Not thread-safe: one
    thread makes it and uses it (:class:`SessionRunner` does).

    Parameters
    ----------
    out : path, optional
        The run folder (default :func:`default_run_folder`).
    world : {"mujoco", "abstract"} or callable
        The world, by name or as a factory of an :class:`~aara.world.base.Embodiment`
        (tests use :class:`~aara.world.abstract.AbstractTabletop`).
    model : Learner, path or None
        A model to go on teaching (AARA or a baseline of :mod:`aara.learners`), or the
        path of one saved before (any path: the caller owns the machine; read with
        :func:`~aara.learners.registry.load_learner`); None makes a new one with
        ``learner``, ``seed`` and ``params``.
    learner : str, optional
        The new model's learner, one of :data:`~aara.learners.registry.NAMES` (default
        ``"aara"``); with ``model`` given, it must be that model's.
    seed : int
        Seeds the new model's offsets and the world.
    env : str
        The environment whose table names the situations at the start (E1).
    params : Params, optional
        Of a new AARA model (default the paper's); not for a baseline.
    timing : TutorTiming, optional
        The autopilot's timing.
    tutor : str
        The autopilot's reward preset, a name of :data:`aara.tutor.policy.TUTOR_PRESETS`
        (default ``"at-start"``); recorded in the configuration.
    autopilot : bool
        Start with the scripted tutor teaching.
    save_every : int
        Time-steps between writes of the rows, the summary and the model.
    overwrite : bool
        Replace a run already in ``out``.
    argv : list of str, optional
        The command line, for the configuration.
    models : path, optional
        The models folder: the only place the ``save`` and ``load`` commands write and
        read, by name (:class:`~aara.teach.models.ModelsFolder`; default ``out/models``).

    Raises
    ------
    ValueError
        A bad world, environment, learner or model; FileExistsError: ``out`` holds a run.
    """

    def __init__(
        self,
        out: str | Path | None = None,
        *,
        world: str | WorldFactory = "mujoco",
        model: Learner | str | Path | None = None,
        learner: str | None = None,
        seed: int = 0,
        env: str = "E1",
        params: Params | None = None,
        timing: TutorTiming | None = None,
        autopilot: bool = False,
        save_every: int = 100,
        overwrite: bool = False,
        argv: list[str] | None = None,
        models: str | Path | None = None,
        tutor: str = DEFAULT_PRESET,
    ) -> None:
        preset = tutor_preset(tutor)  # an unknown name: a ValueError naming the presets
        if env not in ENVIRONMENTS:
            raise ValueError(f"unknown environment {env!r}; expected one of {ENVIRONMENTS}")
        if save_every < 1:
            raise ValueError("save_every must be >= 1")
        if learner is not None and learner not in NAMES:
            raise ValueError(f"unknown learner {learner!r}; learners are {list(NAMES)}")
        self.perception = Perception()
        loaded_from = None
        if model is None:
            model = self._new_model(learner or "aara", seed, params)
        elif isinstance(model, str | Path):
            loaded_from = str(Path(model).resolve())
            model = load_learner(model)
        check_model(model, self.perception.n_elements)
        name = learner_name(model)
        if learner is not None and learner != name:
            raise ValueError(f"the model is a {name!r} learner, not {learner!r}")
        timing = timing or TutorTiming()
        self.world: Embodiment = (
            make_world(world, scene_size=(360, 480)) if isinstance(world, str) else world()
        )
        settings = getattr(self.world, "perception_settings", None)
        if callable(settings):  # a real robot's own hues and closure bands
            try:
                self.perception = perception_from(settings())
            except BaseException:
                self.world.close()
                raise
        if autopilot and not balls_known(self.world.scene()):
            self.world.close()
            raise ValueError(NO_AUTOPILOT)
        world_name = world if isinstance(world, str) else self.world.info.name
        self.folder = Path(out) if out is not None else default_run_folder()
        self.models = ModelsFolder(self.folder / "models" if models is None else models)
        self.seed, self.save_every = seed, save_every
        config = {
            "seed": seed,
            "world": world_name,
            "world_info": asdict(self.world.info),
            "units": {k: list(v) for k, v in model.units.items()},
            "n_abstractions": self.perception.n_elements,
            "learner": name,
            "params": model.params.to_dict(),  # type: ignore[attr-defined]
            "model_seed": model.seed,
            "model_loaded_from": loaded_from,
            "tutor": {
                "kind": "interactive",
                "magnitude": NP_MAGNITUDE,
                "autopilot": {"kind": "scripted", **preset.record(), "timing": asdict(timing)},
            },
            "env": env,
            "save_every": save_every,
            "versions": _versions(),
            "argv": list(sys.argv if argv is None else argv),
            "started": datetime.datetime.now().isoformat(timespec="seconds"),
        }
        try:
            self.writer = RunWriter(
                self.folder, config, flush_every=save_every, overwrite=overwrite
            )
        except BaseException:
            self.world.close()
            raise
        self.loop = Loop(self.world, self.perception, model, self.writer)
        self.book = Bookkeeping(self.loop)
        self.human = HumanTutor(env)
        self.scripted = ScriptedTutor(timing, preset=preset)
        self.env, self.autopilot = env, False
        self.paused = False
        #: Speed factor (1: robot speed), or None: as fast as possible.
        self.speed: float | None = 1.0
        #: Bumped by every step and every command: the state a viewer sees has changed.
        self.version = 0
        self.saved: list[str] = []
        self.error: str | None = None
        self.closed = False
        self._t0 = time.perf_counter()
        self._pending: dict[str, float] = {}
        self._pending_events: list[dict[str, Any]] = []
        self._recent: deque[dict[str, Any]] = deque(maxlen=RECENT_NPS)
        self._counts = {"positive": 0, "negative": 0, "unteachable": 0, "person": 0}
        self._history: dict[str, deque[tuple[int, int, float]]] = {
            u: deque(maxlen=HISTORY) for u in UNITS
        }
        self._p_now: tuple[int, np.ndarray] | None = None
        self._scene = self.loop.begin(seed, start_layout(env), label=env)
        self._new_visit(env, autopilot)
        self._note_history()

    def _new_model(self, name: str, seed: int, params: Params | None = None) -> Learner:
        """A new learner ``name`` for this robot (``params``: AARA's only)."""
        P = self.perception.n_elements
        if name == "aara" and params is not None:
            return AARA(P, UNITS, params=params, seed=seed)
        if params is not None:
            raise ValueError(f"params (aara.Params) are AARA's, not the {name!r} learner's")
        return make_learner(name, P, UNITS, seed)

    # ------------------------------------------------------------------ properties
    @property
    def model(self) -> Learner:
        """The model being taught (``load`` and ``learner`` replace it)."""
        return self.loop.model

    @property
    def learner(self) -> str:
        """The name of the model's learner (:data:`~aara.learners.registry.NAMES`)."""
        return learner_name(self.model)

    @property
    def t(self) -> int:
        """Time-steps made in this session."""
        return self.loop.t

    @property
    def visits(self) -> list[VisitRecord]:
        """The visits so far (the run's bookkeeping)."""
        return self.book.visits

    @property
    def scene(self) -> SceneState:
        """What a person at the table sees now."""
        return self._scene

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """One time-step: the NPs decided since the last one, the model, the world, the
        record; then the tutor (the autopilot, if on) watches the table."""
        nps = dict(self._pending)
        events = {e["unit"]: e for e in self._pending_events}
        for ev in self.human.take():  # the person's presses win over the autopilot's
            nps[ev["unit"]] = ev["n"]
            events[ev["unit"]] = ev
        self._pending, self._pending_events = {}, []
        tutor = self.scripted if self.autopilot else self.human
        self._scene, fb, done = self.book.turn(tutor, nps, list(events.values()))
        for ev in done:
            self._note_np(ev)
        if self.autopilot:
            self._pending = dict(fb.nps)
            self._pending_events = [e for e in fb.events if e["kind"] == "np"]
        for ev in fb.events:
            if ev["kind"] == "trial_end":
                # a person decides when to leave: the plan only sets the learned flag
                self.book.end_trial(ev, self._plan)
        self.version += 1
        self._note_history()
        if self.loop.t % self.save_every == 0:
            self.checkpoint()

    @property
    def _plan(self) -> VisitPlan:
        """The visit in progress as a plan: learned after the protocol's ``leave_after``
        NP-free trials in a row, never ended by a trial count."""
        v = self.book.visit
        return VisitPlan(v.env, v.phase, max_trials=sys.maxsize)

    def _note_np(self, ev: dict[str, Any]) -> None:
        """Keep an NP for the page (its counts and the recent list)."""
        if ev["kind"] == "unteachable":
            self._counts["unteachable"] += 1
        elif ev["n"] > 0:
            self._counts["positive"] += 1
        else:
            self._counts["negative"] += 1
        if ev.get("reason") == "person":
            self._counts["person"] += 1
        keys = ("t", "unit", "n", "kind", "reason", "situation", "state", "appropriate")
        self._recent.append({k: ev.get(k) for k in keys})

    def _note_history(self) -> None:
        for name in UNITS:
            _, index, lability, _, _ = self.loop._probe(name)
            self._history[name].append((self.loop.t, index, view.finite(lability, 4)))

    # ------------------------------------------------------------------ commands
    def execute(self, command: Command | Mapping[str, Any] | str) -> dict[str, Any]:
        """Carry out one command; returns the reply ``{"ok": True, ...}``.

        Raises
        ------
        CommandError
            A malformed command, or one the world or the session cannot carry out now
            (e.g. a ball put into a hand that is not open at POS5); nothing changed.
        """
        cmd = command if isinstance(command, Command) else parse_command(command)
        if self.closed:
            raise CommandError("the session has ended")
        reply = getattr(self, f"_cmd_{cmd.cmd}")(**cmd.args) or {}
        self.version += 1
        out: dict[str, Any] = {"ok": True, "cmd": cmd.cmd, **reply}
        if cmd.id is not None:
            out["id"] = cmd.id
        return out

    def _cmd_np(self, unit: str, n: float) -> dict[str, Any]:
        self.human.press(unit, n, self._scene, trial=self.loop.context.get("trial"))
        return {"unit": unit, "n": n, "at": self.loop.t}

    def _cmd_put(self, ball: str, where: str) -> dict[str, Any]:
        scene = self._scene
        other = next(b for b in BALLS if b != ball)
        other_where = scene.balls[other].where
        if where in ("POS1", "POS3", "POS6") and other_where == where:
            raise CommandError(f"{where} is taken by the {other} ball")
        if where == "hand" and not scene.hand_ready_for_ball:
            empty = scene.hand.holding is None and other_where != "POS5"
            raise CommandError(
                "a ball can be put into the hand only while the arm is at POS5 with the "
                "hand open" + ("" if empty else " and empty: the hand is not empty")
            )
        self._person_acts(TutorAction("put", ball, where))
        return {"ball": ball, "where": where}

    def _cmd_remove(self, ball: str) -> dict[str, Any]:
        if self._scene.balls[ball].where == "out":
            raise CommandError(f"the {ball} ball is not on the table")
        self._person_acts(TutorAction("remove", ball))
        return {"ball": ball}

    def _person_acts(self, action: TutorAction) -> None:
        try:
            self.world.tutor_act(action)
        except ValueError as exc:
            raise CommandError(str(exc)) from None
        self._scene = self.world.scene()
        (self.scripted if self.autopilot else self.human).look(self._scene)
        self.loop.event(
            {
                "kind": "tutor_action",
                "by": "person",
                "t": self.loop.t,
                "visit": self.book.index,
                "action": action.kind,
                "ball": action.ball,
                "where": action.where,
            }
        )

    def _cmd_reset(self, env: str | None = None) -> dict[str, Any]:
        env = env or self.env
        self.human.clear()
        self._pending, self._pending_events = {}, []
        self._scene = self.loop.begin(self.seed, start_layout(env), label=env)
        self.loop.event(
            {"kind": "reset", "by": "person", "t": self.loop.t, "visit": self.book.index}
        )
        if env != self.env:
            self._new_visit(env, self.autopilot)
        else:
            self.loop.context["trial"] += 1
            if self.autopilot:  # the world's clock restarted: the tutor starts afresh
                self._autopilot_acts(self.scripted.begin_visit(env, self._scene))
        return {"env": env}

    def _cmd_pause(self) -> dict[str, Any]:
        self.paused = True
        self.checkpoint()
        return {"paused": True}

    def _cmd_resume(self) -> dict[str, Any]:
        self.paused = False
        self.error = None
        return {"paused": False}

    def _cmd_step(self, n: int = 1) -> dict[str, Any]:
        self.paused = True
        for _ in range(n):
            self.step()
        return {"t": self.loop.t, "paused": True}

    def _cmd_speed(self, value: float | None) -> dict[str, Any]:
        self.speed = value
        return {"speed": "max" if value is None else value}

    def _cmd_autopilot(self, on: bool, env: str | None = None) -> dict[str, Any]:
        env = env or self.env
        if on and not balls_known(self._scene):
            raise CommandError(NO_AUTOPILOT)
        if on != self.autopilot or env != self.env:
            self._new_visit(env, on)
        return {"autopilot": on, "env": env}

    def _cmd_save(self, name: str | None = None, overwrite: bool = False) -> dict[str, Any]:
        if name is None:
            name = self.models.free_name(f"model-t{self.loop.t:06d}")
        try:
            saved = self.models.save(self.model, name, overwrite=overwrite)
        except (OSError, ValueError) as exc:
            raise CommandError(f"cannot save: {exc}") from None
        saved = saved.resolve()
        self.saved.append(str(saved))
        self.loop.event(
            {
                "kind": "model_saved",
                "t": self.loop.t,
                "name": name,
                "path": str(saved),
                "model_t": self.model.t,
            }
        )
        return {"name": name, "path": str(saved)}

    def _cmd_load(self, name: str) -> dict[str, Any]:
        try:
            model = self.models.load(name)
            check_model(model, self.perception.n_elements)
        except (OSError, ValueError) as exc:
            raise CommandError(f"cannot load: {exc}") from None
        source = self.models.path(name).resolve()
        self._replace_model(model)
        self.loop.event(
            {
                "kind": "model_loaded",
                "t": self.loop.t,
                "name": name,
                "path": str(source),
                "learner": learner_name(model),
                "model_t": model.t,
                "model_seed": model.seed,
            }
        )
        self._note_history()
        return {
            "name": name,
            "path": str(source),
            "learner": learner_name(model),
            "model_t": model.t,
        }

    def _cmd_learner(self, name: str) -> dict[str, Any]:
        model = self._new_model(name, self.seed)
        self._replace_model(model)
        self.loop.event(
            {"kind": "learner_changed", "t": self.loop.t, "learner": name, "model_seed": model.seed}
        )
        self._note_history()
        return {"learner": name, "model_seed": model.seed}

    def _replace_model(self, model: Learner) -> None:
        """Go on with ``model`` (checked to fit): the person's queued presses and the
        autopilot's pending NPs are dropped, a learner that takes the environment's label
        is given it, and the world acts on the model's reactions."""
        self.loop.replace_model(model)
        give_context(model, self.env)  # Ashby's accumulator: its gate, before its states
        self.human.clear()
        self._pending, self._pending_events = {}, []
        self.world.act(model.states)
        self._scene = self.world.scene()

    # ------------------------------------------------------------------ visits
    def _new_visit(self, env: str, autopilot: bool) -> None:
        """End the visit in progress (if any) and start one of ``env``."""
        book = self.book
        if book.empty_visit:  # nothing happened in it (e.g. the autopilot switched on at once)
            book.drop_visit()
        elif book.visits:
            book.end_visit()
        self.env, self.autopilot = env, autopilot
        self._pending, self._pending_events = {}, []
        self.human.begin_visit(env, self._scene)
        book.begin_visit(env, "autopilot" if autopilot else "person")
        if autopilot:
            self._autopilot_acts(self.scripted.begin_visit(env, self._scene))

    def _autopilot_acts(self, actions: list[TutorAction]) -> None:
        self._scene = self.book.tutor_acts(self.scripted, actions)

    # ------------------------------------------------------------------ the record
    def summary(self, status: str = "running") -> dict[str, Any]:
        """The totals, like ``aara demo``'s ``summary.json``."""
        return {
            "status": status,
            "seed": self.seed,
            "model_seed": self.model.seed,
            "tutor": "interactive",
            "visits": [v.to_dict() for v in self.visits],
            "totals": {
                **self.book.totals(),
                "np_person": self._counts["person"],
                "model_steps": self.model.t,
                "wall_time_s": round(time.perf_counter() - self._t0, 2),
            },
            "associated_elements": sorted(self.loop.associated),
            "paper": PAPER,
        }

    def checkpoint(self, status: str = "running") -> None:
        """Write the buffered rows, the summary and the model to the run folder."""
        self.writer.flush()
        self.writer.summary(self.summary(status))
        self.loop.save_model()

    def close(self, status: str = "stopped") -> None:
        """End the session: the last rows, the summary, the model; release the world."""
        if self.closed:
            return
        self.closed = True
        try:
            self.book.end_visit()
            self.loop.save_model()  # the model first: a final summary means all is in
            self.writer.close()
            self.writer.summary(self.summary(status))
        finally:
            self.world.close()

    def __enter__(self) -> TeachSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ views
    def abstractions_now(self) -> np.ndarray:
        """p of what the robot sees now (the eye image of :meth:`eye_jpeg`)."""
        if self._p_now is None or self._p_now[0] != self.version:
            self._p_now = (self.version, np.asarray(self.perception(self.world.observe())))
        return self._p_now[1]

    def state(self) -> dict[str, Any]:
        """Everything the page shows, as JSON-ready data (:func:`aara.teach.view.page_state`)."""
        return view.page_state(self)

    def eye_jpeg(self) -> bytes:
        """The right eye's image now, as JPEG."""
        return view.eye_jpeg(self)

    def scene_jpeg(self) -> bytes | None:
        """The scene view for people now, as JPEG (None: the world has none)."""
        return view.scene_jpeg(self)


def learner_name(model: object) -> str:
    """The learner's name (:func:`aara.experiment.run.learner_name`)."""
    from aara.experiment.run import learner_name as name_of

    return name_of(model)


def _versions() -> dict[str, str]:
    from importlib import metadata

    from aara.experiment.run import versions

    out = versions()
    for pkg in ("fastapi", "uvicorn", "websockets", "pillow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out
