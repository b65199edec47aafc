"""The scripted tutor: the table and timing of docs/design.md §4, behaving like the paper's person.

Timing rules (robot time; :class:`TutorTiming`):

* **Patience.** A settled unit is judged only when the whole scene has been still (no
  unit moving, no ball rolling) for ``patience`` (1 s), counted afresh after anything
  moves and after the unit's last NP — judging at once punishes reactions the robot was
  about to make, and the robot needs time to react to an NP (the paper's tutor: "nothing
  appeared to change, so another was applied").
* **Judging a reaction as it starts.** The moment a unit starts a reaction that is wrong
  in the situation *as it was when the reaction started*, it gets −0.5 (a hand opening
  mid-carry is punished as it opens, while the ball is still held).
* **Reward** (:class:`~aara.tutor.policy.RewardPolicy`; the default preset,
  ``at-start``, is described here). A unit corrected in this occurrence of the situation
  that then *starts* the appropriate reaction gets +0.5, once, at once (the right
  reaction often ends the situation, so a reward that waits for settling is never
  given); with ``reward_when="arrived"`` it gets it once it has reached the reaction, or
  when the situation ends first. A reward earned within the refractory time of the
  correction is given when that time ends, if the unit still shows the right reaction (a
  learner that reacts on the next time-step is rewarded too); ``in_refractory="drop"``
  drops it. ``rewarded`` names the units that may be rewarded after a correction, and
  ``unprompted`` allows a reward of a unit already right at a trial's start.
* **Flailing.** A unit that changes its reaction ``flail_changes`` times within
  ``flail_window`` without settling, unprompted (no NP to it meanwhile), and is now on a
  wrong reaction, gets −0.5.
* **Refractory time.** No NP to a unit within ``refractory`` of its last NP.

Trials: each environment's trial runs from its start layout to its goal (the ball at rest
at POS3/POS4); the tutor then lays out the next trial. A trial with no progress for
``stuck`` (a dropped ball at rest, a stuck arm) is reset and recorded as such; it is not
an NP-free trial. A trial that ended, but whose scene then left it for one with nothing
for the tutor to lay out (a ball knocked away before the next trial's layout), gets the
start layout after ``stuck`` too: without it the tutor waited for ever. A unit whose
NPs cannot act (the loop reports ``unteachable``) gets no more NPs in that situation.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from types import MappingProxyType
from typing import Any

from aara.tutor.base import NP_MAGNITUDE, Feedback, Tutor
from aara.tutor.policy import DEFAULT_PRESET, RewardPolicy, TutorPreset, tutor_preset
from aara.tutor.situations import TABLES, Situation
from aara.tutor.table import Table
from aara.world.base import DT, UNITS, SceneState, TutorAction

REWARD = "reward: started the right reaction"
ARRIVED = "reward: reached the right reaction"
ENDED = "reward: the situation ended on the right reaction"
UNPROMPTED = "reward: already right at the trial's start"


@dataclass(frozen=True)
class TutorTiming:
    """The scripted tutor's timing, in seconds of robot time (see the module docstring).

    These are the tutor's, not the model's: docs/design.md §4 allows tuning them (documented).
    """

    patience: float = 1.0
    refractory: float = 0.2
    flail_window: float = 4.0
    flail_changes: int = 4
    act_delay: float = 0.5  # a person's pause before moving a ball
    done_delay: float = 1.0  # the ball at rest at its goal this long: trial done
    stuck: float = 60.0  # no progress this long: the trial is reset

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, int | float) and value >= 0):
                raise ValueError(f"TutorTiming.{name} must be a number >= 0, got {value!r}")
        if self.flail_changes < 2:
            raise ValueError("TutorTiming.flail_changes must be >= 2")

    def steps(self, seconds: float) -> int:
        return round(seconds / DT)


def layout_actions(scene: SceneState, layout: dict[str, str | None]) -> list[TutorAction]:
    """The tutor's actions that turn the balls of ``scene`` into ``layout``."""
    removes, puts = [], []
    for ball, want in layout.items():
        where = scene.balls[ball].where
        if want is None:
            if where != "out":
                removes.append(TutorAction("remove", ball))
        elif where != want:
            if where != "out":
                removes.append(TutorAction("remove", ball))
            puts.append(TutorAction("put", ball, want))
    return removes + puts


class ScriptedTutor(Tutor):
    """The tutor of docs/design.md §4 as a program (see the module docstring).

    Parameters
    ----------
    timing : TutorTiming, optional
    magnitude : float
        |n| of its NPs (the paper's 0.5).
    tables : mapping, optional
        ``{env: Table}``: the tasks it can teach, by name (default: the shipped E1, E2,
        E3, :data:`aara.tutor.situations.TABLES`).
    preset : str or TutorPreset, optional
        Its reward policy, by name of :data:`aara.tutor.policy.TUTOR_PRESETS` (default
        :data:`~aara.tutor.policy.DEFAULT_PRESET`).

    Attributes
    ----------
    DELAY : tuple of float
        The span of delays, s, between the reaction the tutor judges and its NP reaching
        the learner: it judges the reaction just shown, and its NP arrives on the next
        time-step, so ``(0, DT)``. A learner that credits reinforcement over a delay
        density (TAMER) is given this one when this tutor teaches it (docs/design.md §6).
    """

    DELAY: tuple[float, float] = (0.0, DT)

    def __init__(
        self,
        timing: TutorTiming | None = None,
        magnitude: float = NP_MAGNITUDE,
        tables: Mapping[str, Table] | None = None,
        preset: str | TutorPreset = DEFAULT_PRESET,
    ) -> None:
        self.timing = timing or TutorTiming()
        if not isinstance(preset, TutorPreset):
            preset = tutor_preset(preset)
        self.preset: TutorPreset = preset
        self.policy: RewardPolicy = preset.policy
        if not magnitude > 0:
            raise ValueError(f"magnitude must be > 0, got {magnitude!r}")
        self.magnitude = float(magnitude)
        tables = TABLES if tables is None else tables
        if not isinstance(tables, Mapping) or not tables:
            raise ValueError("tables must be a non-empty mapping env -> Table")
        for env, t in tables.items():
            if not isinstance(t, Table) or t.env != env:
                raise ValueError(f"tables[{env!r}] must be the Table of {env!r}, got {t!r}")
        self.tables: Mapping[str, Table] = MappingProxyType(dict(tables))
        self.env: str | None = None
        self._t = 0
        self._ended_at = 0  # when the last trial ended
        self._visited: set[str] = set()

    # ------------------------------------------------------------------ visits
    def begin_visit(self, env: str, scene: SceneState) -> list[TutorAction]:
        self._table(env)  # validates env
        self.env = env
        self._t = self._step_of(scene)
        self._prev_scene: SceneState | None = scene
        self._prev_sit: Situation | None = self._classify(env, scene)
        self._last_motion = self._t
        self._sit_since = self._t
        self._last_np = {u: -(10**9) for u in UNITS}
        self._corrected = {u: False for u in UNITS}
        self._owed: dict[str, tuple[str, Situation]] = {}
        self._earned: dict[str, tuple[str, Situation]] = {}
        self._silenced: dict[str, str] = {}
        self._changes = {u: deque() for u in UNITS}
        self._trial = 0
        self._first_visit = env not in self._visited
        self._visited.add(env)
        self._new_trial()
        return layout_actions(scene, self._start_layout(env))

    def _new_trial(self) -> None:
        self._trial += 1
        self._trial_start = self._t
        self._trial_np = {"np_positive": 0, "np_negative": 0}
        self._phase = -1
        self._progress_t = self._t
        self._trial_ended = False
        unprompted = self.policy.unprompted
        due = unprompted == "every-trial" or (
            unprompted == "first-visit" and self._first_visit and self._trial == 1
        )
        self._unprompted_due = set(UNITS) if due else set()

    # ------------------------------------------------------------------ watching
    def watch(self, scene: SceneState) -> Feedback:
        if self.env is None:
            raise RuntimeError("begin_visit() first")
        t = self._t = self._step_of(scene)
        sit = self._classify(self.env, scene)
        fb = Feedback(situation=sit.name, appropriate={u: sit.appropriate(u) for u in UNITS})
        self._see(sit)
        if not scene.still:
            self._last_motion = t
        if sit.phase > self._phase:
            self._phase, self._progress_t = sit.phase, t
        self._pay_owed(fb, scene)
        self._judge_started(fb, scene, sit)
        self._pay_earned(fb, scene, sit)
        self._reward_unprompted(fb, scene, sit)
        self._judge_flailing(fb, scene, sit)
        self._judge_settled(fb, scene, sit)
        if self._trials_and_balls(fb, scene, sit):
            self._last_motion = t
        self._prev_scene, self._prev_sit = scene, sit
        return fb

    def _see(self, sit: Situation) -> None:
        """A new situation: its own occurrence, nobody corrected or silenced in it yet."""
        if self._prev_sit is None or sit.name != self._prev_sit.name:
            self._sit_since = self._t
            self._corrected = {u: False for u in UNITS}
            self._silenced = {}

    def _judge_started(self, fb: Feedback, scene: SceneState, sit: Situation) -> None:
        """Reactions that start now, judged in the situation as it was when they started."""
        prev_scene = self._prev_scene
        if prev_scene is None:
            return
        context = self._prev_sit or sit
        for unit in UNITS:
            started = scene.target(unit)
            if started == prev_scene.target(unit):
                continue
            self._last_motion = self._t
            self._note_change(unit, self._t)
            want = context.appropriate(unit)
            if want is None:
                continue
            if started == want:
                if self._corrected[unit] and unit in self.policy.rewarded:
                    if self.policy.reward_when == "arrived":
                        self._earned[unit] = (want, context)
                    else:
                        self._reward(fb, unit, want, REWARD, context, scene)
            else:
                self._np(fb, unit, -1, "started a wrong reaction", context, scene)

    def _reward(
        self, fb: Feedback, unit: str, want: str, reason: str, context: Situation, scene: SceneState
    ) -> None:
        """A reward due now: given, or within the refractory time owed or dropped
        (``policy.in_refractory``)."""
        if self._in_refractory(unit):
            if self.policy.in_refractory == "pay":
                self._owed[unit] = (want, context)
        else:
            self._np(fb, unit, +1, reason, context, scene)

    def _pay_earned(self, fb: Feedback, scene: SceneState, sit: Situation) -> None:
        """``reward_when="arrived"``: a reward earned by starting the right reaction, due
        once the unit has reached it, or when the situation it was earned in ends; dropped
        if the unit gives the reaction up first."""
        for unit, (want, context) in list(self._earned.items()):
            if scene.target(unit) != want:
                del self._earned[unit]
            elif scene.settled(unit):
                del self._earned[unit]
                self._reward(fb, unit, want, ARRIVED, context, scene)
            elif sit.name != context.name:
                del self._earned[unit]
                self._reward(fb, unit, want, ENDED, context, scene)

    def _reward_unprompted(self, fb: Feedback, scene: SceneState, sit: Situation) -> None:
        """``policy.unprompted``: a unit settled on the right reaction in the trial's first
        phase, uncorrected, rewarded once (the paper's time-step 8)."""
        if not self._unprompted_due:
            return
        if sit.phase != 0:
            if sit.phase > 0:
                self._unprompted_due.clear()  # the trial's start is over
            return
        for unit in sorted(self._unprompted_due):
            want = sit.appropriate(unit)
            if self._last_np[unit] >= self._trial_start:
                self._unprompted_due.discard(unit)  # judged already in this trial
            elif want is not None and scene.target(unit) == want and scene.settled(unit):
                self._unprompted_due.discard(unit)
                self._np(fb, unit, +1, UNPROMPTED, sit, scene)

    def _pay_owed(self, fb: Feedback, scene: SceneState) -> None:
        """Rewards earned during the refractory time, given when it ends if the unit still
        shows the reaction it was rewarded for (a learner that reacts on the very next
        time-step would otherwise never be rewarded)."""
        for unit, (want, context) in list(self._owed.items()):
            if scene.target(unit) != want:
                del self._owed[unit]
            elif not self._in_refractory(unit):
                del self._owed[unit]
                self._np(fb, unit, +1, REWARD + " (after the refractory time)", context, scene)

    def _judge_flailing(self, fb: Feedback, scene: SceneState, sit: Situation) -> None:
        """Unprompted changes back and forth, the unit never settling, now on a wrong one."""
        tm = self.timing
        for unit in UNITS:
            ch = self._changes[unit]
            while ch and self._t - ch[0] > tm.steps(tm.flail_window):
                ch.popleft()
            want = sit.appropriate(unit)
            wrong = want is not None and scene.target(unit) != want
            if len(ch) >= tm.flail_changes and not scene.settled(unit) and wrong:
                self._np(fb, unit, -1, "flailing", sit, scene)

    def _judge_settled(self, fb: Feedback, scene: SceneState, sit: Situation) -> None:
        """Settled reactions, after the patience time (counted afresh after anything moves,
        and after the unit's last NP: the robot gets time to react to it)."""
        if not scene.still:
            return
        tm = self.timing
        for unit in UNITS:
            waited = self._t - max(self._last_motion, self._last_np[unit])
            want = sit.appropriate(unit)
            if waited >= tm.steps(tm.patience) and want is not None:
                if scene.target(unit) != want:
                    self._np(fb, unit, -1, "settled on a wrong reaction", sit, scene)

    def _trials_and_balls(self, fb: Feedback, scene: SceneState, sit: Situation) -> bool:
        """End, reset and lay out trials, and do the situation's setup; True if it acted."""
        tm = self.timing
        at_rest = all(b.where != "rolling" for b in scene.balls.values())
        since = self._t - self._sit_since
        if sit.done and not self._trial_ended and at_rest and since >= tm.steps(tm.done_delay):
            fb.events.append(self._end_trial("done"))
        elif self._trial_ended:
            if sit.setup and at_rest:
                fb.actions.extend(sit.setup)
                self._new_trial()
                return True
            if at_rest and self._t - self._ended_at >= tm.steps(tm.stuck):
                assert self.env is not None  # nothing to set up here: lay out the start
                fb.actions.extend(layout_actions(scene, self._start_layout(self.env)))
                self._new_trial()
                return True
        elif sit.phase < 0 and at_rest and since >= tm.steps(tm.act_delay):
            self._reset_trial(fb, scene, "off the task: " + sit.name)
            return True
        elif self._t - self._progress_t >= tm.steps(tm.stuck) and at_rest:
            self._reset_trial(fb, scene, f"no progress in {tm.stuck:g} s")
            return True
        elif sit.setup and at_rest and since >= tm.steps(tm.act_delay) and not sit.done:
            fb.actions.extend(sit.setup)
            return True
        return False

    def _reset_trial(self, fb: Feedback, scene: SceneState, why: str) -> None:
        """End the trial as reset, lay out the start again, begin the next trial."""
        assert self.env is not None
        fb.events.append(self._end_trial("reset", why))
        fb.actions.extend(layout_actions(scene, self._start_layout(self.env)))
        self._new_trial()

    def look(self, scene: SceneState) -> None:
        if self.env is None:
            return
        sit = self._classify(self.env, scene)
        self._see(sit)
        self._prev_scene, self._prev_sit = scene, sit

    def unteachable(self, unit: str, elements: list[int]) -> None:
        if self._prev_sit is not None:
            self._silenced[unit] = self._prev_sit.name

    # ------------------------------------------------------------------ helpers
    def _table(self, env: str) -> Table:
        try:
            return self.tables[env]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown environment {env!r}; expected one of {tuple(self.tables)}"
            ) from None

    def _classify(self, env: str, scene: SceneState) -> Situation:
        return self._table(env).classify(scene)

    def _start_layout(self, env: str) -> dict[str, str | None]:
        return dict(self._table(env).start)

    @staticmethod
    def _step_of(scene: SceneState) -> int:
        return round(scene.time / DT)

    def _in_refractory(self, unit: str) -> bool:
        refractory = max(1, self.timing.steps(self.timing.refractory))
        return self._t - self._last_np[unit] < refractory

    def _note_change(self, unit: str, t: int) -> None:
        self._changes[unit].append(t)

    def _np(
        self, fb: Feedback, unit: str, sign: int, reason: str, sit: Situation, scene: SceneState
    ) -> None:
        t = self._t
        if unit in fb.nps or self._in_refractory(unit):
            return
        if self._silenced.get(unit) == sit.name:
            return
        n = sign * self.magnitude
        fb.nps[unit] = n
        self._last_np[unit] = t
        self._changes[unit].clear()  # changes it causes are not flailing
        self._corrected[unit] = sign < 0
        self._trial_np["np_positive" if sign > 0 else "np_negative"] += 1
        fb.events.append(
            {
                "kind": "np",
                "unit": unit,
                "n": n,
                "reason": reason,
                "situation": sit.name,
                "state": scene.target(unit),
                "appropriate": sit.appropriate(unit),
                "trial": self._trial,
            }
        )

    def _end_trial(self, outcome: str, why: str = "") -> dict[str, Any]:
        self._trial_ended, self._ended_at = True, self._t
        npos, nneg = self._trial_np["np_positive"], self._trial_np["np_negative"]
        return {
            "kind": "trial_end",
            "env": self.env,
            "trial": self._trial,
            "outcome": outcome,
            "why": why,
            "start": self._trial_start,
            "end": self._t,
            "np_positive": npos,
            "np_negative": nneg,
            "np_free": outcome == "done" and npos + nneg == 0,
        }
