"""The experiment loop: world → perception → model → world, the tutor watching.

One time-step t:

1. the world's observation → perception → p(t);
2. the NPs the tutor decided after the previous step are checked (an NP that can act on no
   element is recorded as ``unteachable`` and not applied) and given to the model with
   p(t): ``model.step(p, nps)`` → the reaction-states;
3. the world acts on them and advances 0.1 s;
4. the tutor watches the table (never the model) → NPs for step t + 1 and its actions on
   the balls, carried out now;
5. everything is recorded; trial ends move the protocol on.

The loop is the only place that sees both the model and the tutor; it passes nothing of
the model to the tutor.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from aara.experiment.protocol import Protocol, VisitRecord
from aara.experiment.records import RunWriter
from aara.model import AARA
from aara.tutor.base import Feedback, Tutor
from aara.tutor.situations import start_layout
from aara.world.base import BALLS, Embodiment, Observation, SceneState

#: The paper's results to set ours against (SPEC §5).
PAPER = {
    "np_total": 27,
    "np_positive": 7,
    "np_negative": 20,
    "steps": 5070,
    "associated_elements": 27,
    "revisit_nps": 0,
}

Perceive = Callable[[Observation], np.ndarray]
Progress = Callable[[dict[str, Any]], None]


class Experiment:
    """Wires a world, a perception, a model and a tutor, and runs a protocol.

    Parameters
    ----------
    world : Embodiment
    perceive : callable
        Observation → p, the abstractions (length ``model.n_abstractions``).
    model : AARA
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
        model: AARA,
        tutor: Tutor,
        protocol: Protocol,
        writer: RunWriter | None = None,
        seed: int = 0,
        max_steps: int = 100_000,
    ) -> None:
        self.world, self.perceive, self.model, self.tutor = world, perceive, model, tutor
        self.protocol, self.writer, self.seed, self.max_steps = protocol, writer, seed, max_steps
        self.units = model.units
        prm = model.params
        self._multiplicative = prm.rule == "multiplicative"
        self._alpha = prm.alpha
        self.visits: list[VisitRecord] = []
        self.associated: set[int] = set()
        self.t = 0
        self.status = "not started"
        self._occurrences: dict[str, int] = {}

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
            if self.writer is not None:
                self.writer.close()
                self.writer.summary(summary)
                self._save_model()
        return summary

    def _run(self, progress: Progress | None) -> None:
        world, model, tutor = self.world, self.model, self.tutor
        plans = self.protocol.visits
        world.reset(seed=self.seed, layout=start_layout(plans[0].env))
        world.act(model.states)  # Eq. 1 at t = 0: the model's first reactions
        vi = 0
        self._begin_visit(vi)
        pending: dict[str, float] = {}
        pending_events: list[dict[str, Any]] = []
        while True:
            if self.t >= self.max_steps:
                self.status = "max_steps"
                self._end_visit(vi, learned=False)
                return
            obs = world.observe()
            p = np.asarray(self.perceive(obs), dtype=np.float64)
            applied, np_events = self._check_nps(p, pending, pending_events)
            a_pre = self._activations(p) if applied else None
            reactions = model.step(p, applied)
            for ev in np_events:
                self._complete_np_event(ev, a_pre)
                self._event(ev)
            world.act(reactions)
            world.advance()
            scene = world.scene()
            fb = tutor.watch(scene)
            self._tutor_acts(fb.actions)
            self._record(p, applied, scene, fb)
            visit = self.visits[-1]
            visit.steps += 1
            for ev in fb.events:
                if ev["kind"] == "trial_end":
                    ev = {**ev, "t": self.t, "visit": vi}
                    self._event(ev)
                    plan = plans[vi]
                    if visit.end_trial(plan, ev["np_free"], ev["outcome"] == "reset"):
                        self._end_visit(vi, visit.learned)
                        vi += 1
                        if vi >= len(plans):
                            self.status = "complete"
                            self.t += 1
                            return
                        self._begin_visit(vi)
                        pending_events, fb.nps = [], {}
                        break
            pending = dict(fb.nps)
            pending_events = [dict(e, visit=vi) for e in fb.events if e["kind"] == "np"]
            self.t += 1
            if progress is not None and (self.t % 10 == 0):
                progress(self.progress_info())

    # ------------------------------------------------------------------ visits
    def _begin_visit(self, vi: int) -> None:
        plan = self.protocol.visits[vi]
        occ = self._occurrences[plan.env] = self._occurrences.get(plan.env, 0) + 1
        self.visits.append(VisitRecord(plan.env, occ, plan.phase, start=self.t))
        self._tutor_acts(self.tutor.begin_visit(plan.env, self.world.scene()))
        self._event(
            {
                "kind": "visit_start",
                "t": self.t,
                "visit": vi,
                "env": plan.env,
                "occurrence": occ,
                "phase": plan.phase,
            }
        )

    def _tutor_acts(self, actions: list) -> None:
        """Carry out the tutor's actions on the balls, then let it see the result."""
        if not actions:
            return
        for action in actions:
            try:
                self.world.tutor_act(action)
            except ValueError as exc:  # e.g. a ball put where the other already is
                self._event(
                    {"kind": "action_failed", "t": self.t, "action": str(action), "error": str(exc)}
                )
        self.tutor.look(self.world.scene())

    def _end_visit(self, vi: int, learned: bool | None) -> None:
        v = self.visits[-1]
        v.learned = bool(learned)
        self._event({"kind": "visit_end", "t": self.t, "visit": vi, **v.to_dict()})
        if self.writer is not None:
            self.writer.flush()
            self.writer.summary(self.summary())
            self._save_model()

    # ------------------------------------------------------------------ NPs
    def _check_nps(
        self, p: np.ndarray, pending: dict[str, float], events: list[dict[str, Any]]
    ) -> tuple[dict[str, float], list[dict[str, Any]]]:
        """Split the tutor's NPs into those applied and those that can act on nothing."""
        applied: dict[str, float] = {}
        out = []
        active = np.flatnonzero(p > 0 if self._multiplicative else p >= self._alpha)
        by_unit = {e["unit"]: e for e in events}
        for unit, n in pending.items():
            ev = dict(by_unit.get(unit, {"kind": "np", "unit": unit, "n": n}))
            ev["t"] = self.t
            ev["elements"] = active.tolist()
            if active.size == 0:
                ev["kind"] = "unteachable"
                self.visits[-1].unteachable += 1
                self.tutor.unteachable(unit, [])
                self._event(ev)
                continue
            applied[unit] = n
            self.associated.update(active.tolist())
            v = self.visits[-1]
            if n > 0:
                v.np_positive += 1
            else:
                v.np_negative += 1
            out.append(ev)
        return applied, out

    def _activations(self, p: np.ndarray) -> dict[str, np.ndarray]:
        return {u: self.model.unit(u).offsets + p @ self.model.unit(u).weights for u in self.units}

    def _complete_np_event(self, ev: dict[str, Any], a_pre: dict[str, np.ndarray] | None) -> None:
        """Add the margin between the appropriate and the judged reaction's activations."""
        unit = ev["unit"]
        states = list(self.units[unit])
        want, judged = ev.get("appropriate"), ev.get("state")
        a_post = self.model.unit(unit).activations
        if want in states and judged in states and a_pre is not None:
            i, j = states.index(want), states.index(judged)
            ev["margin_before"] = float(a_pre[unit][i] - a_pre[unit][j])
            ev["margin_after"] = float(a_post[i] - a_post[j])
        ev["activations_after"] = a_post.tolist()

    # ------------------------------------------------------------------ records
    def _event(self, ev: dict[str, Any]) -> None:
        if self.writer is not None:
            self.writer.event(ev)

    def _record(
        self, p: np.ndarray, applied: dict[str, float], scene: SceneState, fb: Feedback
    ) -> None:
        if self.writer is None:
            return
        v = self.visits[-1]
        row: dict[str, Any] = {
            "t": self.t,
            "time": scene.time,
            "visit": len(self.visits) - 1,
            "env": v.env,
            "occurrence": v.occurrence,
            "trial": v.trials + 1,
            "situation": fb.situation,
        }
        for name in self.units:
            u = self.model.unit(name)
            row[f"c_{name}"] = u.state
            row[f"ci_{name}"] = u.state_index
            row[f"l_{name}"] = u.lability
            for s, a in zip(u.reactions, u.activations.tolist(), strict=True):
                row[f"a_{name}_{s}"] = a
            row[f"n_{name}"] = float(applied.get(name, 0.0))
            row[f"switch_{name}"] = u.switch_update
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
        row["p_idx"] = nz.astype(np.uint16).tolist()
        row["p_val"] = p[nz].tolist()
        self.writer.step(row)

    def _save_model(self) -> None:
        if self.writer is not None:
            self.model.save(self.writer.folder / "model.npz")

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
        visits = [v.to_dict() for v in self.visits]
        npos = sum(v.np_positive for v in self.visits)
        nneg = sum(v.np_negative for v in self.visits)
        first_seen: set[str] = set()
        revisit = 0
        for v in self.visits:
            if v.env in first_seen:
                revisit += v.np_positive + v.np_negative
            first_seen.add(v.env)
        return {
            "status": self.status,
            "seed": self.seed,
            "model_seed": self.model.seed,
            "visits": visits,
            "totals": {
                "steps": self.t,
                "np_positive": npos,
                "np_negative": nneg,
                "np_total": npos + nneg,
                "revisit_nps": revisit,
                "associated_elements": len(self.associated),
                "unteachable": sum(v.unteachable for v in self.visits),
                "trials": sum(v.trials for v in self.visits),
                "trials_reset": sum(v.trials_reset for v in self.visits),
                "first_visits_learned": all(
                    v.learned for v in self.visits if v.occurrence == 1 and v.phase == "main"
                ),
                "wall_time_s": round(getattr(self, "wall_time", 0.0), 2),
            },
            "associated_elements": sorted(self.associated),
            "paper": PAPER,
        }
