"""A fast world calibrated on the simulated iCub: the abstract table's rules, MuJoCo's eye
and timings.

:class:`FastTabletop` keeps the rules of :class:`~aara.world.abstract.AbstractTabletop`
(what grasps, what rolls where, the tutor's actions) but takes everything the model and
the tutor can tell apart from a :class:`~aara.world.calibration.Calibration` built from
MuJoCo records (``aara calibrate``):

- **its eye** shows, for each ball, the pixel counts MuJoCo's eye rendered in the same
  state (the ball's place or the point of its roll, the arm at rest or the point along
  its move, the hand's phase), cell by cell; the observation's image is painted with
  exactly those counts (pure green and blue pixels on grey), so
  :class:`~aara.perception.Perception` gives the calibrated values, and :meth:`perceive`
  gives the same vector without painting and classifying the image (the experiment uses
  it: that is most of the speed). The hand's encoders are set so that perception's
  ``p0``/``p1`` are the calibrated ones;
- **its timings** are MuJoCo's, per arm move (from, to, carrying a ball, started at rest
  or not), for the hand's closing and opening (grasp, release) and for each roll.

A state the table does not hold falls back to the nearest one it does (see
:meth:`FastTabletop.lookup`), and every look-up is counted (:meth:`coverage`), so a
validation can say how much of a run was seen exactly. Validation against MuJoCo:
``docs/fast-world.md``.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from aara.world.abstract import AbstractTabletop
from aara.world.base import (
    ARM_POSTURES,
    BALLS,
    DT,
    HAND_STATES,
    ArmState,
    HandState,
    Observation,
    SceneState,
    TutorAction,
    WorldInfo,
)
from aara.world.calibration import (
    BLUE0,
    CALIBRATIONS,
    CELL_AREA,
    GREEN0,
    N_CELLS,
    N_PROPRIO,
    Calibration,
    CalibrationError,
    arm_key,
    ball_key,
    eye_key,
    file_digest,
    hand_key,
    resolve_calibration,
)

#: The painted colours (pure hues, well inside perception's thresholds) and the grey table.
PAINT = {"green": (0, 255, 0), "blue": (0, 0, 255)}
GREY = 90
#: Hand encoders that make perception's closure elements the calibrated ones (still hand).
_ENCODER = {0: 1.0, 1: 0.55, None: 0.0}
#: The arm timing used for a move the table has never seen (MuJoCo's usual 1 s move).
DEFAULT_MOVE = (6, 11)
_HUGE = 10**6
#: An environment variable naming another calibration file for worlds made without one
#: (``aara run --world fast`` in a study of the calibration itself).
CALIBRATION_ENV = "AARA_FAST_CALIBRATION"
#: The flat pixel indices of each cell of the 320 x 240 frame (column-major cells), row by
#: row inside the cell; and the ranks 0..399 of a cell's pixels.
_RANKS = np.arange(CELL_AREA)
_CELL_PIXELS = np.array(
    [
        [(row * 20 + i) * 320 + col * 20 + j for i in range(20) for j in range(20)]
        for col in range(16)
        for row in range(12)
    ]
)


class FastObservation(Observation):
    """An :class:`~aara.world.base.Observation` that also carries its calibrated ``p``.

    Its ``image`` (a painting whose perception is ``p``) is made only when read: the
    experiment loop perceives through :meth:`FastTabletop.perceive` and never needs it,
    and painting was half of this world's step time. Like every observation it is
    read-only.
    """

    p: np.ndarray | None

    def __init__(
        self,
        time: float,
        arm: np.ndarray,
        hand: np.ndarray,
        hand_velocity: np.ndarray,
        p: np.ndarray,
        image: np.ndarray | None = None,
    ) -> None:
        for name, value in (
            ("time", time),
            ("arm", arm),
            ("hand", hand),
            ("hand_velocity", hand_velocity),
            ("p", p),
            ("_image", image),
        ):
            object.__setattr__(self, name, value)

    @property
    def image(self) -> np.ndarray:  # type: ignore[override]
        if self._image is None:
            img = _paint_p(self.p)
            img.flags.writeable = False
            object.__setattr__(self, "_image", img)
        return self._image

    def __repr__(self) -> str:
        return f"FastObservation(time={self.time!r}, p=<{int(np.count_nonzero(self.p))} on>)"


class _Shared:
    """One loaded calibration and its memoised look-ups (a fallback search costs
    milliseconds; each state's answer never changes for one table)."""

    def __init__(self, calibration: Calibration) -> None:
        self.calibration = calibration
        self.memo: dict[str, tuple[str | None, str]] = {}
        self.pmemo: dict[str, tuple[str, str]] = {}
        self.seen: dict[tuple[str, ...], tuple[np.ndarray, float, tuple]] = {}


#: Calibration files loaded in this process, by the digest of their bytes.
_LOADED: dict[str, _Shared] = {}


def _parse_arm(k: str) -> tuple:
    parts = k.split(":")
    if parts[0] == "at":
        return ("at", parts[1])
    return ("mv", parts[1], parts[2], int(parts[3]), parts[4])


def _parse_hand(k: str) -> tuple:
    parts = k.split(":")
    if len(parts) == 1:
        return ("rest", parts[0].rstrip("+"), parts[0].endswith("+"))
    return ("mv", parts[0], int(parts[1]), parts[2], parts[3])


def _arm_cost(want: tuple, have: tuple) -> float:
    if want == have:
        return 0.0
    if want[0] == "mv" and have[0] == "mv":
        if want[1:3] == have[1:3]:
            return abs(want[3] - have[3]) + (0.5 if want[4] != have[4] else 0.0)
        if want[2] == have[2]:
            return 30.0 + abs(want[3] - have[3])
        return 100.0 + abs(want[3] - have[3])
    if want[0] == "at" and have[0] == "mv":
        return 20.0 - min(have[3], 19) * 0.1 if have[2] == want[1] else 200.0
    if want[0] == "mv" and have[0] == "at":
        near = want[2] if want[3] >= 6 else want[1]
        return 20.0 if have[1] == near else 200.0
    return 300.0


def _hand_cost(want: tuple, have: tuple) -> float:
    if want == have:
        return 0.0
    if want[0] == "mv" and have[0] == "mv" and want[1] == have[1]:
        return abs(want[2] - have[2]) + (5.0 if want[3:] != have[3:] else 0.0)
    if want[0] == "rest" and have[0] == "rest":
        return 50.0 if want[1] == have[1] else 100.0
    target_w = want[1]
    target_h = have[1]
    return 20.0 if target_w == target_h else 100.0


def _ball_cost(want: str, have: str) -> float:
    if want == have:
        return 0.0
    if want.startswith("roll:"):
        _, o, d, age = want.split(":")
        if have.startswith(f"roll:{o}:{d}:"):
            return float(abs(int(have.split(":")[3]) - int(age)))
        if have == d:
            return 50.0
    return float(_HUGE)


class FastTabletop(AbstractTabletop):
    """The abstract table's rules with MuJoCo's eye and timings (see the module docstring).

    Parameters
    ----------
    calibration : Calibration, str, Path or None
        The table; or the name of a shipped one (:data:`~aara.world.calibration.CALIBRATIONS`:
        ``"default"``, ``"family"``); or a ``.npz`` file of one; None: the file named by
        the environment variable ``AARA_FAST_CALIBRATION`` if set, else the default table.

    Raises
    ------
    aara.world.calibration.CalibrationError
        A name that is not a shipped table's and not an existing file (the message lists
        the names); a calibration file that is not a calibration table.
    """

    def __init__(self, calibration: Calibration | str | Path | None = None) -> None:
        if calibration is None or isinstance(calibration, (str, Path)):
            env = os.environ.get(CALIBRATION_ENV)
            given = calibration if calibration is not None else (env or "default")
            path = resolve_calibration(given)  # refuses "" (it fell back to the default)
            try:
                digest = file_digest(path)
            except OSError:
                digest = ""
            shared = _LOADED.get(digest) if digest else None
            if shared is None:
                cal = Calibration.load(path)  # refuses a missing or bad file
                shared = _LOADED[digest] = _Shared(cal)
            cal = shared.calibration
        elif isinstance(calibration, Calibration):
            cal, digest, shared = calibration, "in-memory", _Shared(calibration)
        else:
            raise ValueError(
                f"calibration must be a Calibration, a file or None, not {type(calibration)}"
            )
        self.calibration = cal
        t = cal.timings
        self._arm_t = {k: tuple(v) for k, v in t["arm"].items()}
        self._hand_t = {k: tuple(v) for k, v in t["hand"].items()}
        self._roll_t = {k: list(v) for k, v in t["roll"].items()}
        self._eye_index: dict[str, list[tuple[str, str, tuple, tuple]]] = {}
        for k in sorted(cal.eye):
            c, b, a, h = k.split("|")
            self._eye_index.setdefault(b, []).append((k, c, _parse_arm(a), _parse_hand(h)))
        # look-ups memoised per calibration file, shared by the worlds of one process
        self._memo, self._pmemo, self._seen = shared.memo, shared.pmemo, shared.seen
        self.lookups: Counter[str] = Counter()
        self.fallbacks: Counter[str] = Counter()
        self._obs: tuple[tuple, FastObservation] | None = None
        super().__init__()
        records = cal.provenance.get("records", [])
        self.info = WorldInfo(
            name="fast-tabletop",
            versions={"calibration": digest, "calibration_records": str(len(records))},
        )

    # ------------------------------------------------------------------ Embodiment
    def reset(
        self, seed: int | None = None, layout: Mapping[str, str | None] | None = None
    ) -> Observation:
        """Arm at rest at POS5, hand open, balls per ``layout`` (deterministic; the seed is
        accepted for the interface)."""
        self.arm_from = self.arm_to = "POS5"
        self.arm_age, self.arm_clean, self.arm_timing = 0, True, (0, 0)
        self.hand_target, self.hand_age, self.hand_held0 = "open", 0, False
        self.hand_moving = False
        self._rolls: dict[str, tuple[str, str, int, list[str]]] = {}
        return super().reset(seed, layout)

    def act(self, reactions: Mapping[str, str]) -> None:
        for unit, state in reactions.items():
            if unit == "arm":
                if state not in ARM_POSTURES:
                    raise ValueError(f"unknown arm posture {state!r}; expected {ARM_POSTURES}")
            elif unit == "hand":
                if state not in HAND_STATES:
                    raise ValueError(f"unknown hand state {state!r}; expected {HAND_STATES}")
            else:
                raise ValueError(f"unknown unit {unit!r}; expected 'arm' or 'hand'")
        for unit, state in reactions.items():
            if unit == "arm" and state != self.arm_to:
                self.arm_from, self.arm_clean = self._arm_nearest(), self._arm_settled()
                self.arm_to, self.arm_age = state, 0
                self.arm_timing = self.move_timing(
                    self.arm_from, state, self.holding is not None, self.arm_clean
                )
            elif unit == "hand" and state != self.hand_target:
                self.hand_target, self.hand_age = state, 0
                self.hand_held0, self.hand_moving = self.holding is not None, True

    def move_timing(self, start: str, to: str, carrying: bool, clean: bool) -> tuple[int, int]:
        """(steps until the arm is nearest ``to``, steps until it has settled) for a move,
        from the table; a move it has not seen takes the nearest one it has (the other
        ``clean``, then not carrying), else :data:`DEFAULT_MOVE`."""
        for c, k in ((carrying, clean), (carrying, not clean), (False, clean), (False, not clean)):
            got = self._arm_t.get(f"{start}>{to}|{int(c)}|{int(k)}")
            if got is not None:
                return got
        return DEFAULT_MOVE

    def advance(self) -> Observation:
        self.t += 1
        if not self._arm_settled():
            self.arm_age += 1
        # a ball resting in the open hand falls once the arm has moved away from POS5
        for name, b in self.balls.items():
            if b.where == "POS5" and self._arm_nearest() != "POS5":
                self._start_roll(b, "elsewhere", 0, name)
        self._advance_hand()
        self._advance_rolls()
        return self.observe()

    def observe(self) -> Observation:
        keys = self.state_keys()
        if self._obs is not None and self._obs[0] == (self.t, keys):
            return self._obs[1]
        seen = self._seen.get(keys)
        if seen is None:
            hows: list[tuple[str, str]] = []
            p = self._calibrated_p(keys, hows)
            p.flags.writeable = False
            on = int(np.flatnonzero(p[:N_PROPRIO])[0]) if p[:N_PROPRIO].any() else None
            seen = self._seen[keys] = (p, _ENCODER.get(on, 0.0), tuple(hows))
        p, closure, hows = seen
        for key, how in hows:  # every look-up counts, memoised or not
            self.lookups[how] += 1
            if how != "exact":
                self.fallbacks[key] += 1
        obs = FastObservation(
            time=self.t * DT,
            arm=np.zeros(7),
            hand=np.array([closure]),
            hand_velocity=np.zeros(1),
            p=p,
        )
        self._obs = ((self.t, keys), obs)
        return obs

    def perceive(self, obs: Observation) -> np.ndarray:
        """The calibrated ``p`` of one of this world's observations (what
        :class:`~aara.perception.Perception` gives on its painted image, without painting).

        Raises
        ------
        ValueError
            ``obs`` is not an observation of a fast world.
        """
        if not isinstance(obs, FastObservation) or obs.p is None:
            raise ValueError("obs must be an observation of a FastTabletop")
        return obs.p.copy()

    def scene(self) -> SceneState:
        balls = self._ball_states()
        state = "moving" if self.hand_moving else self.hand_target
        return SceneState(
            time=self.t * DT,
            balls=balls,
            arm=ArmState(
                nearest=self._arm_nearest(), target=self.arm_to, settled=self._arm_settled()
            ),
            hand=HandState(state=state, target=self.hand_target, holding=self.holding),  # type: ignore[arg-type]
        )

    def tutor_act(self, action: TutorAction) -> None:
        """Carry out a tutor's action (the abstract table's rules); a refused one
        (ValueError) changes nothing."""
        super().tutor_act(action)
        self._rolls.pop(action.ball, None)

    def render(self) -> np.ndarray:
        """The eye image, enlarged (this world has no other view)."""
        return np.kron(self.observe().image, np.ones((2, 2, 1), dtype=np.uint8))

    # ------------------------------------------------------------------ coverage
    def coverage(self) -> dict[str, object]:
        """How the look-ups went since the world was made: ``exact``, ``fallback`` and
        ``missing`` counts (per ball image and hand sense looked up), and the fallen-back
        keys with their counts."""
        return {
            "exact": self.lookups["exact"],
            "fallback": self.lookups["fallback"],
            "missing": self.lookups["missing"],
            "fallback_keys": dict(self.fallbacks.most_common()),
        }

    def lookup(self, key: str) -> tuple[str | None, str]:
        """The table's key used for eye key ``key``, and how it was found.

        Returns ``(key, "exact")`` if the table has it; else the nearest key with the same
        ball place (for a roll: the same roll at the nearest age, then the roll's end
        place), the nearest hand phase (same motion at the nearest age, then at rest with
        the same target), the nearest arm phase (the same move at the nearest age, then the
        posture the arm is nearest), the other ball's colour last, ``"fallback"``; and
        ``(None, "missing")`` if no key has that ball place (the ball is then not seen).
        """
        if key in self.calibration.eye:
            return key, "exact"
        got = self._memo.get(key)
        if got is None:
            colour, ball, arm, hand = key.split("|")
            want_a, want_h = _parse_arm(arm), _parse_hand(hand)
            best, best_cost = None, (float(_HUGE), 0.0, 0.0)
            places = [ball] + ([ball.split(":")[2]] if ball.startswith("roll:") else [])
            groups = [pl for pl in places if pl in self._eye_index]
            if ball.startswith("roll:"):
                pre = ":".join(ball.split(":")[:3]) + ":"
                groups += [b for b in self._eye_index if b.startswith(pre) and b != ball]
            for b2 in sorted(set(groups)):
                bcost = _ball_cost(ball, b2)
                for k, c2, a2, h2 in self._eye_index[b2]:
                    cost = (
                        bcost,
                        _hand_cost(want_h, h2) + _arm_cost(want_a, a2),
                        0.0 if c2 == colour else 1.0,
                    )
                    if cost < best_cost:
                        best, best_cost = k, cost
            got = (best, "fallback") if best is not None else (None, "missing")
            self._memo[key] = got
        return got

    def state_keys(self) -> tuple[str, ...]:
        """The eye keys of the two balls (``""`` for a ball off the table) and the hand key
        of the state now."""
        a = self._arm_key()
        h = self._hand_key()
        out = []
        for name in BALLS:
            b = self.balls[name]
            if b.where == "out":
                out.append("")
                continue
            roll = self._rolls.get(name)
            bk = ball_key(b.where, (roll[0], roll[1], roll[2]) if roll else None)
            out.append(eye_key(name, bk, a, h))
        return (*out, h)

    # ------------------------------------------------------------------ internals
    def _arm_nearest(self) -> str:
        if getattr(self, "arm_timing", None) is None or self._arm_settled():
            return self.arm_to
        return self.arm_to if self.arm_age >= self.arm_timing[0] else self.arm_from

    def _arm_settled(self) -> bool:
        return self.arm_age >= self.arm_timing[1]

    def _arm_key(self) -> str:
        return arm_key(
            self._arm_settled(), self.arm_to, self.arm_from, self.arm_age, self.arm_clean
        )

    def _hand_key(self) -> str:
        return hand_key(
            self.hand_moving,
            self.hand_target,
            self.hand_age,
            self.hand_held0,
            self.holding is not None,
        )

    def _advance_hand(self) -> None:
        if not self.hand_moving:
            return
        self.hand_age += 1
        age = self.hand_age
        if self.hand_target == "closed":
            if self.hand_held0:  # closing again on a ball it still holds
                done = self._hand_t.get("close:0:1", (6, 7))
                settle = max(1, done[1] - done[0])
            else:
                grasp = self._hand_t.get("close:0:1", (6, 7))
                if self.holding is None and age == grasp[0]:
                    ball = self._graspable()
                    if ball is not None:
                        self.holding = ball
                        self.balls[ball].where = "held"
                        self._rolls.pop(ball, None)
                held = self.holding is not None
                settle = grasp[1] if held else self._hand_t.get("close:0:0", (0, 11))[1]
            self.hand_q = 1.0
        else:
            if self.hand_held0:
                rel = self._hand_t.get("open:1:0", (3, 7))
                if self.holding is not None and age >= rel[0]:
                    self._release()
                settle = rel[1]
            else:
                settle = self._hand_t.get("open:0:0", (0, 11))[1]
            self.hand_q = 0.0
        if age >= settle:
            self.hand_moving = False

    def _start_roll(self, ball, to: str, steps: int, name: str | None = None) -> None:  # type: ignore[override]
        """Start a roll of ``ball`` (from where it is) to ``to``, as MuJoCo's record of
        such a roll shows it (``steps`` is the abstract world's, unused)."""
        if name is None:
            name = next(n for n, b in self.balls.items() if b is ball)
        origin = "held" if ball.where in ("held", "rolling") else ball.where
        seq = self._roll_t.get(f"{origin}>{to}")
        if seq is None:  # a roll the records never showed: the abstract world's
            seq = ["rolling"] * max(steps, 1)
        ball.rolling_to, ball.rolling_left = to, len(seq)
        if seq:
            ball.where = seq[0]
            self._rolls[name] = (origin, to, 0, seq)  # age 1 once this step is over
        else:
            ball.where = to
            self._rolls.pop(name, None)

    def _advance_rolls(self) -> None:
        for name, b in self.balls.items():
            roll = self._rolls.get(name)
            if roll is None:
                continue
            origin, to, age, seq = roll
            if age == 0:  # started in this step
                self._rolls[name] = (origin, to, 1, seq)
            elif age >= len(seq):
                b.where, b.rolling_to, b.rolling_left = to, None, 0
                del self._rolls[name]
            else:
                b.where = seq[age]
                self._rolls[name] = (origin, to, age + 1, seq)
        # a ball at POS4 rolls into POS3 once POS3 is free (MuJoCo's ramp)
        if "POS4>POS3" in self._roll_t:
            taken = any(b.where == "POS3" or b.rolling_to == "POS3" for b in self.balls.values())
            for name, b in self.balls.items():
                if not taken and b.where == "POS4" and name not in self._rolls:
                    self._start_roll(b, "POS3", 1, name)
                    if name in self._rolls:
                        o, d, _, s = self._rolls[name]
                        self._rolls[name] = (o, d, 1, s)
                    taken = True

    def _calibrated_p(self, keys: tuple[str, ...], hows: list[tuple[str, str]]) -> np.ndarray:
        """``p`` of the state with eye and hand ``keys``; appends each look-up's
        ``(key, how)`` to ``hows`` (counted by :meth:`observe`)."""
        p = np.zeros(GREEN0 + 2 * N_CELLS)
        for key, off in zip(keys[:2], (GREEN0, BLUE0), strict=True):
            if not key:
                continue
            used, how = self.lookup(key)
            hows.append((key, how))
            if used is not None:
                p[off : off + N_CELLS] = self.calibration.eye[used] / CELL_AREA
        p[:N_PROPRIO] = self._proprio(keys[2], hows)
        return p

    def _proprio(self, hkey: str, hows: list[tuple[str, str]]) -> np.ndarray:
        table = self.calibration.proprio
        if hkey in table:
            hows.append((hkey, "exact"))
            return table[hkey]
        got = self._pmemo.get(hkey)
        if got is None:
            want = _parse_hand(hkey)
            best = min(sorted(table), key=lambda k: _hand_cost(want, _parse_hand(k)))
            got = self._pmemo[hkey] = (best, "fallback")
        hows.append((hkey, "fallback"))
        return table[got[0]]


def _paint_p(p: np.ndarray) -> np.ndarray:
    """A 320 x 240 image whose perception is ``p``'s visual part, exactly: in each
    cell, ``count`` pixels of the ball's pure hue, row by row (green first, then
    blue after it, in the same cell)."""
    img = np.full((240 * 320, 3), GREY, dtype=np.uint8)
    counts = np.rint(p[GREEN0:] * CELL_AREA).astype(np.int64)
    g, b = counts[:N_CELLS, None], counts[N_CELLS:, None]
    on = np.flatnonzero(g[:, 0] + b[:, 0])
    ranks = _RANKS[None, :]
    pix = _CELL_PIXELS[on]
    img[pix[ranks < g[on]]] = PAINT["green"]
    img[pix[(ranks >= g[on]) & (ranks < g[on] + b[on])]] = PAINT["blue"]
    return img.reshape(240, 320, 3)


__all__ = ["CALIBRATIONS", "CalibrationError", "FastObservation", "FastTabletop"]
