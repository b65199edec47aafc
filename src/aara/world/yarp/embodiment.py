"""The iCub (or iCub_SIM) at a real table, over YARP: :class:`YarpTabletop`.

It implements :class:`~aara.world.base.Embodiment` on the robot's ``right_arm`` control
board (16 axes: the 7 arm joints, then the hand's) and its right eye's camera port:

- ``act`` turns a reaction-state into one position command (the arm's posture or the
  hand's open/closed joint vector of the configuration file, :mod:`.config`), at the
  configuration's limited reference speeds;
- ``advance`` holds the world's time-step ``DT`` in wall time (robot time is real time
  here), then reads the encoders and the newest frame;
- observations: the newest frame, the 7 arm encoders, and the hand's closure per closure
  axis (0 at ``open``, 1 at ``closed``) with its rate of change, from which perception
  reads "finished closing" and "closed around an object" (fingers that stopped short of
  their closed target) as it does on the simulated iCub (docs/design.md §3).

**What a real table cannot tell.** Nothing reports where the balls are: every ball of
:meth:`scene` is ``where=UNKNOWN`` (:data:`aara.world.base.UNKNOWN`) with a NaN position
and speed, and ``hand.holding`` is None. So the scripted tutor, which reads the balls,
cannot teach here (``aara demo/run/compare --world yarp`` refuse; the teaching page's
autopilot too); the tutor is a person at the table (``aara teach --world yarp``).
``reset(layout=...)`` and :meth:`tutor_act` move nothing: they add to :attr:`by_hand`,
the ball actions the person is asked to make, or said they made, by hand.

**Safety.** Nothing moves before the configuration has been checked against the board's
own position and velocity limits; with ``dry_run`` nothing moves at all (the board and
the camera are only read; commands are kept, not sent); the first motion asks
``confirm`` (a question on the terminal by default) and nothing moves without a yes.
A lost connection (no fresh encoder reading), a stalled joint (an arm joint off its
target that has not moved for ``stall_time``), a missing frame, or a refused command
stops the board where it is and raises :class:`YarpWorldError`; after that the world
refuses every further motion (it is never retried blindly: make a new world once the
cause is fixed). :meth:`close` (also on Ctrl-C, through ``with`` or the caller's
``finally``) stops every axis before it lets go of the board.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from aara.world.base import (
    ARM_POSTURES,
    BALLS,
    DT,
    HAND_STATES,
    PUT_PLACES,
    UNKNOWN,
    ArmState,
    BallState,
    Embodiment,
    HandState,
    Observation,
    SceneState,
    TutorAction,
    WorldInfo,
)
from aara.world.yarp.config import ConfigError, YarpConfig, check_against_board, load_config

#: The longest a reset may take to bring the arm to POS5 and open the hand (s).
RESET_TIMEOUT = 60.0


class YarpWorldError(RuntimeError):
    """The robot was stopped: a lost connection, a stalled joint, a missing frame, a
    refused command, or a first move not confirmed. The message says which."""


def ask_terminal(question: str) -> bool:
    """Ask ``question`` on the terminal; True only for an answer of ``yes``.

    Without a terminal (stdin not interactive) nothing is asked and the answer is no.
    """
    if not sys.stdin or not sys.stdin.isatty():
        print(f"{question}\n(no terminal to answer on: not moving; pass --yes)", file=sys.stderr)
        return False
    try:
        return input(f"{question}\nType 'yes' to move: ").strip().lower() == "yes"
    except EOFError:
        return False


class YarpTabletop(Embodiment):
    """The robot over YARP (see the module docstring).

    Parameters
    ----------
    robot : str
        The robot's port prefix: ``"icub"`` (default) or ``"icubSim"``.
    config : YarpConfig, path or None
        The configuration (default: the package's ``icub.toml``).
    dry_run : bool
        Only read: never set a control mode, a speed or a position.
    confirm : callable or None
        Asked once, with a description, before the first motion; must return True for
        anything to move (default :func:`ask_terminal`).
    board, camera : optional
        Already-open :class:`~aara.world.yarp.board.Board` and
        :class:`~aara.world.yarp.camera.Camera` (or objects with their methods; default:
        opened here on the configuration's ports).

    Raises
    ------
    ConfigError
        A bad configuration, or one the board cannot carry out (a joint vector outside
        its limits, a speed above them): nothing was moved.
    YarpError
        YARP is missing, or the board or the camera cannot be reached.
    """

    def __init__(
        self,
        robot: str = "icub",
        config: YarpConfig | str | None = None,
        *,
        dry_run: bool = False,
        confirm: Callable[[str], bool] | None = None,
        board: Any = None,
        camera: Any = None,
    ) -> None:
        self.config = cfg = config if isinstance(config, YarpConfig) else load_config(config)
        board_port, camera_port = cfg.ports(robot)
        self.robot, self.dry_run = robot, dry_run
        self.confirm = ask_terminal if confirm is None else confirm
        self._board = self._camera = None
        try:
            if board is None:
                from aara.world.yarp.board import Board, local_name

                board = Board(
                    board_port, local_name(cfg.local, "right_arm"), cfg.connection_timeout
                )
            self._board = board
            problems = check_against_board(cfg, board.axes, board.limits())
            if problems:
                raise ConfigError(
                    f"{cfg.source} does not fit the board at {board_port}: " + "; ".join(problems)
                )
            if camera is None:
                from aara.world.yarp.board import local_name
                from aara.world.yarp.camera import Camera

                camera = Camera(
                    camera_port, local_name(cfg.local, "cam/right:i"), (cfg.height, cfg.width)
                )
            self._camera = camera
            self._q = board.encoders()
            self._frame = camera.wait(cfg.frame_timeout)
        except BaseException:
            self.close()
            raise
        self._frame_at = time.monotonic()
        #: Frames received so far.
        self.frames = 1
        self.info = WorldInfo(
            name="yarp-icub",
            versions={"yarp": _yarp_version()},
        )
        self._arm_idx = list(cfg.arm_axes)
        self._hand_idx = list(cfg.hand_axes)
        self._closure_idx = [self._hand_idx[i] for i in cfg.closure_axes()]
        o = np.array(cfg.hand["open"])[list(cfg.closure_axes())]
        c = np.array(cfg.hand["closed"])[list(cfg.closure_axes())]
        self._open, self._span = o, c - o
        self._postures = {k: np.array(v) for k, v in cfg.postures.items()}
        self._hand_q = {k: np.array(v) for k, v in cfg.hand.items()}
        self.arm_target, self.hand_target = "POS5", "open"
        self._confirmed = False
        self._prepared = False
        self.failed: str | None = None
        #: Ball actions asked of the person (reset) or that the person said were made.
        self.by_hand: list[str] = []
        self.t = 0
        self._last_wall = time.monotonic()
        self._closure = self._closure_of(self._q)
        self._closure_v = np.zeros_like(self._closure)
        self._moved_at = {"arm": self._last_wall, "hand": self._last_wall}
        self._history: deque[tuple[float, np.ndarray]] = deque()
        #: Commands sent (or, in a dry run, kept): (time-step, unit, state).
        self.commands: list[tuple[int, str, str]] = []
        #: Wall time of each advance, for the rate held (the last 100).
        self.step_walls: deque[float] = deque(maxlen=100)

    # ------------------------------------------------------------------ Embodiment
    def reset(
        self, seed: int | None = None, layout: Mapping[str, str | None] | None = None
    ) -> Observation:
        """Bring the arm to POS5 with the hand open (waiting until both are there), and
        ask the person to place the balls per ``layout`` (:attr:`by_hand`); the seed is
        accepted for the interface (a real table has no randomness to seed)."""
        self._check_alive()
        for name, where in (layout or {}).items():
            if name not in BALLS:
                raise ValueError(f"unknown ball {name!r}; expected one of {BALLS}")
            if where is not None and where not in PUT_PLACES:
                raise ValueError(
                    f"the {name} ball can start at one of {PUT_PLACES} or None, not {where!r}"
                )
        self.by_hand = [_say(name, (layout or {}).get(name)) for name in BALLS]
        self.arm_target, self.hand_target = "POS5", "open"
        self._send("arm", "POS5")
        self._send("hand", "open")
        self.t = 0
        end = time.monotonic() + RESET_TIMEOUT
        self._last_wall = time.monotonic()
        self._read()
        while not self.dry_run and not (self._at("arm") and self._at("hand")):
            if time.monotonic() > end:
                self._fail(
                    f"reset: the arm did not reach POS5 with the hand open in {RESET_TIMEOUT:g} s"
                )
            self._tick()
        self.t = 0
        return self.observe()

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
        self._check_alive()
        for unit, state in reactions.items():
            if state != (self.arm_target if unit == "arm" else self.hand_target):
                if unit == "arm":
                    self.arm_target = state
                else:
                    self.hand_target = state
                self._send(unit, state)

    def advance(self) -> Observation:
        """Wait until ``DT`` has passed since the last step, then read the robot."""
        self._check_alive()
        self._tick()
        self.t += 1
        return self.observe()

    def observe(self) -> Observation:
        return Observation(
            time=self.t * DT,
            image=self._frame,
            arm=self._q[self._arm_idx].copy(),
            hand=self._closure.copy(),
            hand_velocity=self._closure_v.copy(),
        )

    def scene(self) -> SceneState:
        """The arm and the hand as the encoders tell; the balls unknown (see the module
        docstring)."""
        nan = (math.nan, math.nan, math.nan)
        balls = {b: BallState(name=b, position=nan, where=UNKNOWN, speed=math.nan) for b in BALLS}
        arm_q = self._q[self._arm_idx]
        nearest = min(ARM_POSTURES, key=lambda k: float(np.max(np.abs(arm_q - self._postures[k]))))
        moving = bool(np.any(np.abs(self._closure_v) >= self.config.perception.get("still", 0.05)))
        # still, the hand is where its motion ended: open, or closed (on nothing or on
        # an object: the fingers stopped where they met it)
        hand_state = "moving" if moving else self.hand_target
        return SceneState(
            time=self.t * DT,
            balls=balls,
            arm=ArmState(nearest=nearest, target=self.arm_target, settled=self._at("arm")),
            hand=HandState(state=hand_state, target=self.hand_target, holding=None),
        )

    def tutor_act(self, action: TutorAction) -> None:
        """A person's hand action on the balls: nothing here can carry it out, so it is
        noted in :attr:`by_hand` as made by the person."""
        place = "into the hand" if action.where == "hand" else f"at {action.where}"
        did = (
            f"the person put the {action.ball} ball {place}"
            if action.kind == "put"
            else f"the person took the {action.ball} ball off the table"
        )
        self.by_hand.append(did)

    def render(self) -> np.ndarray:
        """The right eye's newest frame (this world has no other view)."""
        return self._frame.copy()

    def perception_settings(self) -> dict[str, Any]:
        """The configuration's hues and closure bands, as keyword arguments of
        :class:`aara.perception.Perception` (hues as dicts)."""
        return self.config.perception_settings()

    @property
    def eye_size(self) -> tuple[int, int]:
        """The camera's image size, (height, width) (for the Gymnasium env)."""
        return (self.config.height, self.config.width)

    @property
    def rate(self) -> float | None:
        """Time-steps per second of wall time over the last 100 steps (None before 2)."""
        if len(self.step_walls) < 2:
            return None
        span = self.step_walls[-1] - self.step_walls[0]
        return (len(self.step_walls) - 1) / span if span > 0 else None

    def close(self) -> None:
        """Stop every axis where it is (unless a dry run), then release the board and the
        camera. Safe to call more than once."""
        board, camera = self._board, self._camera
        self._board = self._camera = None
        try:
            if (
                board is not None
                and not getattr(self, "dry_run", True)
                and getattr(self, "_prepared", False)
            ):
                board.stop()
        finally:
            if camera is not None:
                camera.close()
            if board is not None:
                board.close()

    # ------------------------------------------------------------------ the robot
    def _check_alive(self) -> None:
        if self.failed is not None:
            raise YarpWorldError(f"the robot was stopped ({self.failed}); it is not moved again")
        if self._board is None:
            raise YarpWorldError("the world is closed")

    def _fail(self, why: str) -> None:
        """Stop the board where it is, remember why, raise."""
        stopped = True
        if not self.dry_run and self._board is not None:
            stopped = self._board.stop()
        self.failed = why if stopped else f"{why}; the stop command was not acknowledged either"
        raise YarpWorldError(self.failed)

    def _target(self, unit: str) -> tuple[list[int], np.ndarray]:
        if unit == "arm":
            return self._arm_idx, self._postures[self.arm_target]
        return self._hand_idx, self._hand_q[self.hand_target]

    def _send(self, unit: str, state: str) -> None:
        from aara.world.yarp.board import YarpError

        self.commands.append((self.t, unit, state))
        now = time.monotonic()
        self._moved_at[unit] = now
        if self.dry_run:
            return
        axes, target = self._target(unit)
        if not self._confirmed:
            speeds = (
                f"{self.config.arm_speed:g} deg/s (arm), {self.config.hand_speed:g} deg/s (hand)"
            )
            question = (
                f"The {self.robot} robot's right arm is about to move (first motion: {unit} to "
                f"{state}, at {speeds}). Is the space around it clear?"
            )
            if not self.confirm(question):
                self.failed = "the first motion was not confirmed"
                raise YarpWorldError(f"not moving: {self.failed}")
            self._confirmed = True
        try:
            if not self._prepared:
                cfg = self.config
                self._board.prepare(
                    self._arm_idx + self._hand_idx,
                    [cfg.arm_speed] * len(self._arm_idx) + [cfg.hand_speed] * len(self._hand_idx),
                )
                self._prepared = True
            self._board.move(axes, [float(v) for v in target])
        except YarpError as exc:
            self._fail(str(exc))

    def _at(self, unit: str) -> bool:
        axes, target = self._target(unit)
        if unit == "hand" and self.hand_target == "closed":
            # closing stops on an object short of the target: done once still
            return bool(np.all(np.abs(self._closure_v) < self.config.perception.get("still", 0.05)))
        return bool(np.all(np.abs(self._q[axes] - target) <= self.config.tolerance))

    def _tick(self) -> None:
        """Hold DT since the last tick, then read."""
        wait = self._last_wall + DT - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        self._read()

    def _read(self) -> None:
        from aara.world.yarp.board import YarpError

        now = time.monotonic()
        try:
            q = self._board.encoders()
        except YarpError as exc:
            self._fail(str(exc))
        try:
            frame = self._camera.poll()
        except YarpError as exc:
            self._fail(str(exc))
        if frame is not None:
            self._frame, self._frame_at = frame, now
            self.frames += 1
        elif now - self._frame_at > self.config.frame_timeout:
            self._fail(
                f"missing frame: none from the camera for {now - self._frame_at:.1f} s "
                f"(more than [camera] frame_timeout {self.config.frame_timeout:g} s)"
            )
        dt = now - self._last_wall
        closure = self._closure_of(q)
        self._closure_v = (closure - self._closure) / dt if dt > 0 else np.zeros_like(closure)
        self._closure, self._q, self._last_wall = closure, q, now
        self.step_walls.append(now)
        self._check_stall(now)

    def _closure_of(self, q: np.ndarray) -> np.ndarray:
        return (q[self._closure_idx] - self._open) / self._span

    def _check_stall(self, now: float) -> None:
        """An arm joint off its target that has not moved by ``tolerance`` for
        ``stall_time`` has stalled (so has a hand that does not open)."""
        if self.dry_run:
            return
        cfg = self.config
        self._history.append((now, self._q.copy()))
        while self._history and now - self._history[0][0] > cfg.stall_time:
            self._history.popleft()
        for unit in ("arm", "hand"):
            if unit == "hand" and self.hand_target == "closed":
                continue  # stopping short on an object is a grasp, not a stall
            if self._at(unit) or now - self._moved_at[unit] < cfg.stall_time:
                continue
            then, old = self._history[0]
            if now - then < cfg.stall_time - 2 * DT:
                continue  # not watched for long enough yet
            axes, target = self._target(unit)
            off = np.abs(self._q[axes] - target) > cfg.tolerance
            still = np.abs(self._q[axes] - old[axes]) < cfg.tolerance
            stuck = [a for a, o, s in zip(axes, off, still, strict=True) if o and s]
            if stuck:
                goal = float(target[axes.index(stuck[0])])
                self._fail(
                    f"stalled joint: axis {stuck[0]} has not moved for {cfg.stall_time:g} s, "
                    f"{self._q[stuck[0]]:.1f} deg, short of its target {goal:.1f} "
                    f"({unit} to {self.arm_target if unit == 'arm' else self.hand_target})"
                )


def _say(ball: str, where: str | None) -> str:
    if where is None:
        return f"take the {ball} ball off the table"
    if where == "hand":
        return f"put the {ball} ball into the open hand"
    return f"put the {ball} ball at {where}"


def _yarp_version() -> str:
    try:
        import yarp  # type: ignore[import-not-found]

        return str(getattr(yarp, "__version__", "unknown"))
    except Exception:
        return "unknown"
