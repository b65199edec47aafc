"""The experiment loop: world → perception → model → world, the tutor watching.

One time-step t:

1. the world's observation → perception → p(t);
2. the NPs the tutor decided after the previous step are given to the model with p(t):
   ``model.step(p, nps)`` → the reaction-states; the model reports what it did
   (``model.last_step``, a :class:`~aara.model.report.StepReport`): an NP that Eq. 4
   could act on no element with is recorded as ``unteachable`` (it changed nothing, and
   none can while no element is >= α; the tutor is told). Only AARA's empty report means
   that: a baseline's NP that acted on no element is recorded as given, flagged
   ``ignored`` (a reward to Ashby's systems, by design) or ``acted_on_nothing`` (TAMER:
   its credit fell on steps that already predicted it, or it moved only the bias), and
   the tutor goes on teaching (see :func:`nothing_acted_is_unteachable`);
3. the world acts on them and advances 0.1 s;
4. the tutor watches the table (never the model) → NPs for step t + 1 and its actions on
   the balls, carried out now;
5. everything is recorded; trial ends move the protocol on.

:class:`Loop` is that wiring and its record, whoever the tutor is (the scripted one, or a
person at ``aara teach``); :class:`Experiment` adds the protocol and the scripted tutor.
The loop is the only place that sees both the model and the tutor; it passes nothing of
the model to the tutor.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from aara.experiment.bookkeeping import Bookkeeping
from aara.experiment.protocol import PAPER, Protocol, VisitRecord
from aara.experiment.records import RunWriter
from aara.learners.base import Learner, give_context
from aara.model.report import StepReport
from aara.tutor.base import Feedback, Tutor
from aara.world.base import BALLS, Embodiment, Observation, SceneState, TutorAction

Perceive = Callable[[Observation], np.ndarray]
Progress = Callable[[dict[str, Any]], None]


def nothing_acted_is_unteachable(model: object) -> bool:
    """Whether an NP that acted on no element tells that the unit cannot be taught here:
    the learner says so with its ``nothing_acted_is_unteachable`` flag.

    True for :class:`aara.AARA`: Eq. 4 acts on the elements >= α, so an NP that acted on
    none found none, and no NP can act while p stays so (the loop records it as
    ``unteachable`` and the tutor stops teaching that unit in that situation). False for
    the baselines: a negative NP to Ashby's systems always acts, a positive one never (by
    design); a TAMER NP acts on nothing when its credit falls on steps whose Ĥ already
    predicted it (the next one may not) or moves only the bias weight, which is no
    element (:mod:`aara.learners.tamer`). Neither says the unit cannot be taught.
    """
    return bool(getattr(model, "nothing_acted_is_unteachable", False))


def check_perception(world: Embodiment, perceive: Perceive, model: Learner) -> None:
    """Refuse a perception that does not fit the model or the world.

    A perception that says its size (``n_elements``, :class:`aara.perception.Perception`)
    must give the model's ``n_abstractions``; one that can check the world
    (:meth:`aara.perception.Perception.check_world`) must have a grid the world can be
    perceived with (the abstract and fast worlds paint the paper's 16 x 12 cells) and
    that cuts its eye's frame.

    Raises
    ------
    ValueError
        Either does not fit (the message names the sizes or the grids).
    """
    n = getattr(perceive, "n_elements", None)
    if isinstance(n, int) and n != model.n_abstractions:
        raise ValueError(
            f"the perception gives {n} abstractions; the model reacts to {model.n_abstractions}"
        )
    check = getattr(perceive, "check_world", None)
    if callable(check):
        check(world)


class Loop:
    """world → perception → model → world, recorded: one time-step per :meth:`step`.

    Parameters
    ----------
    world : Embodiment
    perceive : callable
        Observation → p, the abstractions (length ``model.n_abstractions``).
    model : Learner
        The AARA model, or any learner of :mod:`aara.learners` (a baseline).
    writer : RunWriter, optional
        Where the record goes (None: nothing is recorded).
    """

    def __init__(
        self, world: Embodiment, perceive: Perceive, model: Learner, writer: RunWriter | None = None
    ) -> None:
        check_perception(world, perceive, model)
        self.world, self.perceive, self.writer = world, perceive, writer
        self._adopt(model)
        self.associated: set[int] = set()
        self.t = 0
        self.p = np.zeros(model.n_abstractions)
        self.last_applied: dict[str, float] = {}
        #: Where the run is (e.g. visit, env, occurrence, trial): added to every row, and its
        #: ``visit`` to every event. Set by whoever drives the loop.
        self.context: dict[str, Any] = {}

    def replace_model(self, model: Learner) -> None:
        """Go on with another model (e.g. one loaded by a person), the record continuing.

        Raises
        ------
        ValueError
            The model's abstractions or units differ from this one's.
        """
        if model.n_abstractions != self.model.n_abstractions:
            raise ValueError(
                f"the model reacts to {model.n_abstractions} abstractions, "
                f"not {self.model.n_abstractions}"
            )
        if dict(model.units) != dict(self.units):
            raise ValueError(f"the model's units {model.units} are not {self.units}")
        self._adopt(model)

    def _adopt(self, model: Learner) -> None:
        """Run ``model`` from now on, with what its NPs that act on nothing mean."""
        self.model, self.units = model, model.units
        self._ignores_positive = bool(getattr(model, "ignores_positive_nps", False))
        self._unteachable_if_idle = nothing_acted_is_unteachable(model)

    def begin(
        self, seed: int | None, layout: dict[str, str | None], label: str | None = None
    ) -> SceneState:
        """Reset the world (and the perception's memory, if it has one); the model's first
        reactions (Eq. 1 at t = 0) take effect.

        ``label`` is the environment about to be taught, given only to a learner that
        asks for it (:func:`~aara.learners.base.give_context`: Ashby's accumulator).
        """
        if label is not None:
            give_context(self.model, label)
        reset = getattr(self.perceive, "reset", None)
        if callable(reset):
            reset()
        self.world.reset(seed=seed, layout=layout)
        self.world.act(self.model.states)
        return self.world.scene()

    def step(
        self, nps: dict[str, float], np_events: list[dict[str, Any]] | None = None
    ) -> tuple[SceneState, list[dict[str, Any]]]:
        """One time-step with the NPs decided after the previous one.

        Returns the scene after the world advanced and the NP events of this step, each
        completed with its time, the elements it acted on and the activation margins; an
        NP that could act on no element comes back with ``kind == "unteachable"`` and is
        not applied (it would change nothing) if the model is AARA; a baseline's comes
        back as an NP, flagged ``ignored`` or ``acted_on_nothing``
        (:func:`nothing_acted_is_unteachable`).
        """
        obs = self.world.observe()
        p = self.p = np.asarray(self.perceive(obs), dtype=np.float64)
        reactions = self.model.step(p, nps)
        report = self.model.last_step
        by_unit = {e["unit"]: e for e in (np_events or [])}
        applied: dict[str, float] = {}
        events = []
        for unit, n in nps.items():
            ev = dict(by_unit.get(unit, {"kind": "np", "unit": unit, "n": n}))
            acted = report.acted.get(unit, ())
            ev.update(t=self.t, elements=[int(i) for i in acted])
            if "visit" in self.context:
                ev["visit"] = self.context["visit"]
            if len(acted) == 0 and n > 0 and self._ignores_positive:
                ev["ignored"] = True  # by design (Ashby's systems have no reward)
            elif len(acted) == 0 and self._unteachable_if_idle:  # Eq. 4: no element >= α
                ev["kind"] = "unteachable"
            elif len(acted) == 0:  # a baseline's NP on no element: given, not unteachable
                ev["acted_on_nothing"] = True
                applied[unit] = n
            else:
                applied[unit] = n
                self.associated.update(ev["elements"])
            events.append(ev)
        self.last_applied = applied
        for ev in events:
            if ev["kind"] == "np":
                self._complete_np_event(ev, report)
            self.event(ev)
        self.world.act(reactions)
        self.world.advance()
        return self.world.scene(), events

    def record(self, scene: SceneState, fb: Feedback) -> None:
        """Record the time-step just made, with what the tutor made of it."""
        if self.writer is not None:
            self.writer.step(self._row(scene, fb))
        self.t += 1

    def tutor_acts(self, actions: list[TutorAction]) -> list[TutorAction]:
        """Carry out the tutor's actions on the balls; returns those the world refused."""
        failed = []
        for action in actions:
            try:
                self.world.tutor_act(action)
            except ValueError as exc:  # e.g. a ball put where the other already is
                failed.append(action)
                self.event(
                    {"kind": "action_failed", "t": self.t, "action": str(action), "error": str(exc)}
                )
        return failed

    def event(self, ev: dict[str, Any]) -> None:
        if self.writer is not None:
            self.writer.event(ev)

    def save_model(self) -> None:
        if self.writer is not None:
            self.model.save(self.writer.folder / "model.npz")

    # ------------------------------------------------------------------ internals
    def _complete_np_event(self, ev: dict[str, Any], report: StepReport) -> None:
        """Add the margin between the appropriate and the judged reaction's activations,
        before and after the step (from the model's report; none if it has no
        activations)."""
        unit = ev["unit"]
        states = list(self.units[unit])
        want, judged = ev.get("appropriate"), ev.get("state")
        before, after = report.activations_before, report.activations_after
        if after is None:
            return
        a_post = after[unit]
        if want in states and judged in states and before is not None:
            i, j = states.index(want), states.index(judged)
            ev["margin_before"] = float(before[unit][i] - before[unit][j])
            ev["margin_after"] = float(a_post[i] - a_post[j])
        ev["activations_after"] = a_post.tolist()

    def _probe(self, name: str) -> tuple[str, int, float, list[float], int]:
        """Unit ``name``'s state, its index, lability, activations and the update of its
        last switch. AARA has them all; a baseline has its state and, where it has
        them, activations (lability NaN, switch -1)."""
        unit_of = getattr(self.model, "unit", None)
        if unit_of is not None:
            u = unit_of(name)
            return u.state, u.state_index, u.lability, u.activations.tolist(), u.switch_update
        reactions = list(self.units[name])
        state = self.model.states[name]
        after = self.model.last_step.activations_after if self.model.t else None
        acts = after[name].tolist() if after is not None else [math.nan] * len(reactions)
        return state, reactions.index(state), math.nan, acts, -1

    def _row(self, scene: SceneState, fb: Feedback) -> dict[str, Any]:
        p = self.p
        row: dict[str, Any] = {
            "t": self.t,
            "time": scene.time,
            **self.context,
            "situation": fb.situation,
        }
        for name, reactions in self.units.items():
            state, index, lability, activations, switch = self._probe(name)
            row[f"c_{name}"] = state
            row[f"ci_{name}"] = index
            row[f"l_{name}"] = lability
            for s, a in zip(reactions, activations, strict=True):
                row[f"a_{name}_{s}"] = a
            row[f"n_{name}"] = float(self.last_applied.get(name, 0.0))
            row[f"switch_{name}"] = switch
            row[f"want_{name}"] = fb.appropriate.get(name) or ""
        for ball in BALLS:
            b = scene.balls[ball]
            row[f"{ball}_where"] = b.where
            row[f"{ball}_x"], row[f"{ball}_y"], row[f"{ball}_z"] = map(float, b.position)
        row["arm_nearest"] = scene.arm.nearest
        row["arm_target"] = scene.arm.target
        row["arm_settled"] = bool(scene.arm.settled)
        row["hand_state"] = scene.hand.state
        row["hand_target"] = scene.hand.target
        row["hand_holding"] = scene.hand.holding or ""
        nz = np.flatnonzero(p)
        row["p_idx"] = nz.tolist()  # (a finer grid's P may pass 2**16)
        row["p_val"] = p[nz].tolist()
        return row


class Experiment:
    """A protocol taught by a (scripted) tutor, on a :class:`Loop`.

    Parameters
    ----------
    world : Embodiment
    perceive : callable
        Observation → p, the abstractions (length ``model.n_abstractions``).
    model : Learner
        The AARA model, or a baseline of :mod:`aara.learners`.
    tutor : Tutor
    protocol : Protocol
    writer : RunWriter, optional
        Where the record goes; None keeps nothing but the summary.
    seed : int
        The world's seed (the model has its own, recorded in the configuration).
    max_steps : int
        A safety cap on the run's length; a run that reaches it ends with status
        ``"max_steps"``.
    """

    def __init__(
        self,
        world: Embodiment,
        perceive: Perceive,
        model: Learner,
        tutor: Tutor,
        protocol: Protocol,
        writer: RunWriter | None = None,
        seed: int = 0,
        max_steps: int = 100_000,
    ) -> None:
        self.loop = Loop(world, perceive, model, writer)
        self.book = Bookkeeping(self.loop)
        self.world, self.model, self.tutor, self.writer = world, model, tutor, writer
        self.protocol, self.seed, self.max_steps = protocol, seed, max_steps
        self.status = "not started"

    @property
    def t(self) -> int:
        return self.loop.t

    @property
    def visits(self) -> list[VisitRecord]:
        """The visits so far (the bookkeeping's)."""
        return self.book.visits

    # ------------------------------------------------------------------ running
    def run(self, progress: Progress | None = None) -> dict[str, Any]:
        """Run the whole protocol; returns the summary (also written to the run folder)."""
        t0 = time.perf_counter()
        self.status = "running"
        try:
            self._run(progress)
        except KeyboardInterrupt:
            self.status = "interrupted"
            raise
        except BaseException as exc:
            self.status = f"crashed: {type(exc).__name__}: {exc}"
            raise
        finally:
            self.wall_time = time.perf_counter() - t0
            summary = self.summary()
            if self.writer is not None:  # the model first: a final summary means all is in
                self.loop.save_model()
                self.writer.close()
                self.writer.summary(summary)
        return summary

    def _run(self, progress: Progress | None) -> None:
        loop, book, plans = self.loop, self.book, self.protocol.visits
        loop.begin(self.seed, dict(self.protocol.task(plans[0].env).start), label=plans[0].env)
        vi = 0
        self._begin_visit(vi)
        pending: dict[str, float] = {}
        pending_events: list[dict[str, Any]] = []
        while True:
            if loop.t >= self.max_steps:
                self.status = "max_steps"
                self._end_visit(learned=False)
                return
            _, fb, _ = book.turn(self.tutor, pending, pending_events)
            pending, pending_events = dict(fb.nps), [e for e in fb.events if e["kind"] == "np"]
            for ev in fb.events:
                if ev["kind"] != "trial_end" or not book.end_trial(ev, plans[vi]):
                    continue
                self._end_visit()
                vi += 1
                if vi >= len(plans):
                    self.status = "complete"
                    return
                self._begin_visit(vi)
                pending, pending_events = {}, []
                break
            if progress is not None and (loop.t % 10 == 0):
                progress(self.progress_info())

    # ------------------------------------------------------------------ visits
    def _begin_visit(self, vi: int) -> None:
        plan = self.protocol.visits[vi]
        self.book.begin_visit(plan.env, plan.phase)
        self.book.tutor_acts(self.tutor, self.tutor.begin_visit(plan.env, self.world.scene()))

    def _end_visit(self, learned: bool | None = None) -> None:
        self.book.end_visit(learned)
        if self.writer is not None:
            self.writer.flush()
            self.writer.summary(self.summary())
            self.loop.save_model()

    # ------------------------------------------------------------------ summaries
    def progress_info(self) -> dict[str, Any]:
        v = self.visits[-1] if self.visits else None
        npos = sum(x.np_positive for x in self.visits)
        nneg = sum(x.np_negative for x in self.visits)
        return {
            "t": self.t,
            "visit": len(self.visits),
            "n_visits": len(self.protocol.visits),
            "env": v.env if v else "",
            "occurrence": v.occurrence if v else 0,
            "trial": (v.trials + 1) if v else 0,
            "np_positive": npos,
            "np_negative": nneg,
        }

    def summary(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "seed": self.seed,
            "model_seed": self.model.seed,
            "visits": [v.to_dict() for v in self.visits],
            "totals": {
                **self.book.totals(),
                "first_visits_learned": all(
                    v.learned for v in self.visits if v.occurrence == 1 and v.phase == "main"
                ),
                "wall_time_s": round(getattr(self, "wall_time", 0.0), 2),
            },
            "associated_elements": sorted(self.loop.associated),
            "paper": PAPER,
        }
