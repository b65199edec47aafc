"""The YARP embodiment (aara.world.yarp).

Two parts:

- without YARP: the configuration file and its checks, and the embodiment's safety logic
  (first move asks, dry run, stall, lost connection, missing frame, close stops) against
  a board and a camera written here in Python (they record what they are told);
- against YARP itself (skipped, saying why, only where ``import yarp`` fails): a private
  name server on loopback and YARP's fake devices (tests/yarp_fixtures.py).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from aara.perception import perception_from
from aara.world.base import ARM_POSTURES, DT, UNKNOWN
from aara.world.yarp.config import (
    DEFAULT_CONFIG,
    BoardLimits,
    ConfigError,
    check_against_board,
    load_config,
)
from yarp_fixtures import FAKE_VELOCITY_MAX, LIMITS_MAX, LIMITS_MIN, YarpNetwork, yarp_missing

WHY_NO_YARP = yarp_missing()
needs_yarp = pytest.mark.skipif(WHY_NO_YARP is not None, reason=WHY_NO_YARP or "")
ROOT = Path(__file__).resolve().parents[1]


def _limits(n: int = 16) -> BoardLimits:
    return BoardLimits(
        position=list(zip(LIMITS_MIN[:n], LIMITS_MAX[:n], strict=True)),
        velocity=[(0.0, FAKE_VELOCITY_MAX)] * n,
    )


def _config_text(**replace: str) -> str:
    text = DEFAULT_CONFIG.read_text(encoding="utf-8")
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def _write(tmp_path: Path, text: str, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# =========================================================================== the file
def test_default_config_reads_and_fits_the_icub_limits() -> None:
    cfg = load_config()
    assert cfg.count == 16 and cfg.arm_axes == tuple(range(7))
    assert cfg.hand_axes == tuple(range(7, 16))
    assert set(cfg.postures) == set(ARM_POSTURES)
    assert cfg.ports("icubSim") == ("/icubSim/right_arm", "/icubSim/cam/right")
    assert cfg.ports("icub") == ("/icub/right_arm", "/icub/cam/right")
    assert check_against_board(cfg, 16, _limits()) == []
    # the hand's closure is read where open and closed differ (not the adduction axis 7)
    assert cfg.closure_axes() == tuple(range(1, 9))
    p = perception_from(cfg.perception_settings())
    assert (p.green.lo, p.blue.hi, p.closed_min) == (85.0, 265.0, 0.9)


@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ("[postures]", "[postures_]", "missing section [postures]"),
        ("POS6 = [-0.07, 95.78, 69.02, 86.70, -14.08, -52.87, 1.01]", "", "lacks ['POS6']"),
        ("POS1 = [-12.94, 32.09,", "POS1 = [32.09,", "postures.POS1] must be a list of 7"),
        ("width = 320", "width = 'wide'", "camera.width] must be a whole number"),
        ("arm_speed = 10.0", "arm_speed = -1.0", "motion.arm_speed] must be > 0"),
        ("arm_speed = 10.0", "arm_speed = nan", "must be a finite number"),
        ("hand = [7, 8,", "hand = [6, 8,", "arm and hand share axes [6]"),
        ("count = 16", "count = 12", "each 0..11"),
        ('board = "/{robot}/right_arm"', 'board = "right arm"', "must be a YARP port name"),
        ("closed_min = 0.9", "closed_min = 0.9\nspeed = 2", "unknown entries ['speed']"),
        ("lo = 85.0, hi = 165.0", "lo = 85.0, hi = 265.0", "must span 0..120 degrees"),
        (
            "closed = [10.0, 80.0, 30.0, 60.0, 60.0, 90.0, 60.0, 90.0, 150.0]",
            "closed = [10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "the same on every axis",
        ),
    ],
)
def test_bad_config_files_are_refused_with_the_entry_named(
    tmp_path: Path, old: str, new: str, says: str
) -> None:
    path = _write(tmp_path, _config_text(**{old: new}))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert says in str(err.value)
    assert str(path) in str(err.value)


def test_unreadable_and_non_toml_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the configuration"):
        load_config(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match="is not TOML"):
        load_config(_write(tmp_path, "[ports\nboard = 1"))


def test_the_check_against_the_board_names_axis_value_and_limit() -> None:
    cfg = load_config()
    lim = _limits()
    lim.position[3] = (40.0, 106.0)  # the elbow cannot bend below 40 deg: POS2 is at 34.84
    lim.velocity[8] = (0.0, 20.0)  # the thumb slower than the hand's 30 deg/s
    problems = check_against_board(cfg, 16, lim)
    assert "posture POS2: axis 3 at 34.84 deg is outside the board's limits [40, 106]" in problems
    assert "motion.hand_speed 30 deg/s is above axis 8's velocity limit 20" in problems
    assert len(problems) == 2
    assert check_against_board(cfg, 12, _limits(12)) == [
        "the board has 12 axes, the configuration 16"
    ]


# =========================================================================== safety logic
class ScriptedBoard:
    """A board in Python: each axis moves toward its target at its reference speed (in
    wall time); ``stuck`` axes never move; ``block`` stops an axis at a value on its way
    up (fingers that meet a ball); ``dead`` fails reads."""

    def __init__(
        self, axes: int = 16, stuck: tuple[int, ...] = (), block: dict | None = None
    ) -> None:
        self.axes = axes
        self.q = np.zeros(axes)
        self.q[7:16] = load_config().hand["open"]
        self.q[:7] = load_config().postures["POS5"]
        self.goal = self.q.copy()
        self.speed = np.zeros(axes)
        self.stuck, self.dead = set(stuck), False
        self.block = dict(block or {})
        self.calls: list[tuple] = []
        self._t = time.monotonic()

    def limits(self) -> BoardLimits:
        return _limits(self.axes)

    def encoders(self) -> np.ndarray:
        from aara.world.yarp.board import YarpError

        if self.dead:
            raise YarpError("lost the connection to /robot/right_arm: no fresh encoder reading")
        now = time.monotonic()
        step = self.speed * (now - self._t)
        self._t = now
        for a in range(self.axes):
            if a not in self.stuck:
                goal = min(self.goal[a], self.block.get(a, math.inf))
                d = goal - self.q[a]
                self.q[a] += float(np.clip(d, -step[a], step[a]))
        return self.q.copy()

    def prepare(self, axes, speeds) -> None:
        self.calls.append(("prepare", list(axes), list(speeds)))
        self.speed[list(axes)] = speeds

    def move(self, axes, targets) -> None:
        self.calls.append(("move", list(axes), list(targets)))
        self.goal[list(axes)] = targets

    def stop(self) -> bool:
        self.calls.append(("stop",))
        self.goal = self.q.copy()
        return True

    def close(self) -> None:
        self.calls.append(("close",))


class ScriptedCamera:
    def __init__(self) -> None:
        self.frames = True
        self.closed = False

    def poll(self):
        return np.full((240, 320, 3), 90, np.uint8) if self.frames else None

    def wait(self, timeout: float):
        return np.full((240, 320, 3), 90, np.uint8)

    def close(self) -> None:
        self.closed = True


def _fast_config(**motion):
    """The default file with fast speeds (the scripted board moves at them)."""
    from dataclasses import replace

    return replace(load_config(), arm_speed=50.0, hand_speed=50.0, **motion)


def _world(board=None, camera=None, confirm=lambda q: True, **kw):
    from aara.world.yarp.embodiment import YarpTabletop

    return YarpTabletop(
        "robot",
        kw.pop("config", None) or _fast_config(),
        board=board or ScriptedBoard(),
        camera=camera or ScriptedCamera(),
        confirm=confirm,
        **kw,
    )


def test_nothing_moves_until_the_first_move_is_confirmed() -> None:
    from aara.world.yarp.embodiment import YarpWorldError

    board, asked = ScriptedBoard(), []
    world = _world(board, confirm=lambda q: asked.append(q) or False)
    with pytest.raises(YarpWorldError, match="not moving: the first motion was not confirmed"):
        world.reset()
    assert len(asked) == 1 and "right arm is about to move" in asked[0]
    assert "at 50 deg/s (arm), 50 deg/s (hand)" in asked[0]
    assert not [c for c in board.calls if c[0] in ("prepare", "move")]
    with pytest.raises(YarpWorldError, match="it is not moved again"):
        world.act({"arm": "POS1"})
    assert not [c for c in board.calls if c[0] in ("prepare", "move")]
    world.close()


def test_motions_use_position_control_at_the_configured_speeds() -> None:
    board = ScriptedBoard()
    cfg = _fast_config()
    with _world(board, config=cfg) as world:
        world.reset(layout={"green": "POS1", "blue": None})
        assert world.by_hand == [
            "put the green ball at POS1",
            "take the blue ball off the table",
        ]
        prepare = [c for c in board.calls if c[0] == "prepare"]
        assert prepare == [("prepare", list(range(16)), [50.0] * 16)]
        world.act({"arm": "POS1", "hand": "closed"})
        moves = [c for c in board.calls if c[0] == "move"]
        assert moves[-2] == ("move", list(range(7)), list(cfg.postures["POS1"]))
        assert moves[-1] == ("move", list(range(7, 16)), list(cfg.hand["closed"]))
        world.act({"arm": "POS1"})  # the same state again: no new command
        assert len([c for c in board.calls if c[0] == "move"]) == len(moves)
    assert board.calls[-2:] == [("stop",), ("close",)]


def test_a_person_is_asked_to_put_a_ball_at_pos6_and_never_at_pos2() -> None:
    # the task family's places (aara.world.base.PUT_PLACES): POS6 as well
    with _world() as world:
        world.reset(layout={"green": "POS6", "blue": "POS3"})
        assert world.by_hand == ["put the green ball at POS6", "put the blue ball at POS3"]
        with pytest.raises(ValueError, match=r"the green ball can start at one of .* not 'POS2'"):
            world.reset(layout={"green": "POS2", "blue": None})
        assert world.by_hand == ["put the green ball at POS6", "put the blue ball at POS3"]


def test_a_dry_run_only_reads() -> None:
    board = ScriptedBoard()
    asked: list[str] = []
    with _world(board, confirm=lambda q: asked.append(q) or True, dry_run=True) as world:
        world.reset()
        world.act({"arm": "POS2", "hand": "closed"})
        for _ in range(3):
            world.advance()
        assert world.commands[-2:] == [(0, "arm", "POS2"), (0, "hand", "closed")]
        assert world.scene().arm.target == "POS2" and not world.scene().arm.settled
    assert asked == []
    assert [c[0] for c in board.calls] == ["close"]  # no prepare, move or stop


def test_a_stalled_joint_stops_the_board_and_is_not_retried() -> None:
    from aara.world.yarp.embodiment import YarpWorldError

    board = ScriptedBoard(stuck=(3,))  # the elbow does not move
    with _world(board, config=_fast_config(stall_time=0.5)) as world:
        world.reset()
        world.act({"arm": "POS2"})
        with pytest.raises(YarpWorldError, match="stalled joint: axis 3") as err:
            for _ in range(30):
                world.advance()
        assert "short of its target 34.8" in str(err.value)
        assert board.calls[-1] == ("stop",)
        moves = len([c for c in board.calls if c[0] == "move"])
        with pytest.raises(YarpWorldError, match="it is not moved again"):
            world.act({"arm": "POS1"})
        with pytest.raises(YarpWorldError):
            world.advance()
        assert len([c for c in board.calls if c[0] == "move"]) == moves


def test_a_hand_closing_on_an_object_is_a_grasp_not_a_stall() -> None:
    cfg = _fast_config(stall_time=0.3)
    closed, opened = np.array(cfg.hand["closed"]), np.array(cfg.hand["open"])
    # the fingers (axes 9-15) meet a ball halfway; the thumb's opposition (8) goes all the way
    half = {a: float((opened + closed)[a - 7] / 2) for a in range(9, 16)}
    board = ScriptedBoard(block=half)
    with _world(board, config=cfg) as world:
        world.reset()
        perception = perception_from(world.perception_settings())
        world.act({"hand": "closed"})
        for _ in range(40):
            obs = world.advance()
            p = perception(obs)
        assert world.failed is None
        assert np.allclose(obs.hand, [1.0] + [0.5] * 7, atol=0.01)
        assert np.all(obs.hand_velocity == 0.0)
        assert (p[0], p[1]) == (0.0, 1.0)  # closed around an object, not on nothing
        assert world.scene().hand.state == "closed"
        # with nothing in the way the same hand closes fully: on nothing
        board.block.clear()
        for _ in range(20):
            p = perception(world.advance())
        assert (p[0], p[1]) == (1.0, 0.0)


def test_lost_connection_and_missing_frame_stop_the_robot() -> None:
    from aara.world.yarp.embodiment import YarpWorldError

    board = ScriptedBoard()
    with _world(board) as world:
        world.reset()
        board.dead = True
        with pytest.raises(YarpWorldError, match="lost the connection"):
            world.advance()
        assert board.calls[-1] == ("stop",)
    camera = ScriptedCamera()
    board = ScriptedBoard()
    with _world(board, camera, config=_fast_config(frame_timeout=0.25)) as world:
        world.reset()
        camera.frames = False
        with pytest.raises(YarpWorldError, match="missing frame"):
            for _ in range(10):
                world.advance()
        assert board.calls[-1] == ("stop",)


def test_the_scene_says_the_balls_are_unknown_and_holds_dt() -> None:
    with _world() as world:
        world.reset(layout={"green": "hand"})
        s = world.scene()
        assert all(b.where == UNKNOWN for b in s.balls.values())
        assert all(math.isnan(x) for b in s.balls.values() for x in (*b.position, b.speed))
        assert s.arm.settled and s.arm.target == "POS5" and s.hand.state == "open"
        t0 = time.monotonic()
        for _ in range(5):
            world.advance()
        assert time.monotonic() - t0 >= 5 * DT - 0.01
        assert world.rate is not None and world.rate <= 1 / DT + 0.5


def test_config_that_does_not_fit_the_board_moves_nothing() -> None:
    from dataclasses import replace

    board = ScriptedBoard()
    cfg = replace(_fast_config(), arm_speed=80.0)
    with pytest.raises(ConfigError, match="above axis 0's velocity limit 50"):
        _world(board, config=cfg)
    assert [c[0] for c in board.calls] == ["close"]


def test_the_scripted_tutor_commands_refuse_the_yarp_world() -> None:
    from aara.cli import main

    for cmd in ("demo", "run", "compare"):
        r = subprocess.run(
            [sys.executable, "-m", "aara.cli", cmd, "--world", "yarp"],
            capture_output=True,
            text=True,
            env=dict(os.environ, PYTHONPATH=str(ROOT / "src")),
            timeout=60,
        )
        assert r.returncode == 2
        assert "a real table does not report where the balls are" in r.stderr
        assert "aara teach --world yarp" in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    assert main(["yarp", "nonsense"]) == 2


def test_importing_aara_world_does_not_import_yarp() -> None:
    code = (
        "import sys, aara, aara.world, aara.world.yarp, aara.world.yarp.embodiment, "
        "aara.world.yarp.check; print('yarp' in sys.modules)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT / "src")),
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


# =========================================================================== real YARP
@pytest.fixture(scope="module")
def net(tmp_path_factory):
    """A name server, the fake /icubSim right_arm board and right eye."""
    if WHY_NO_YARP is not None:
        pytest.skip(WHY_NO_YARP)
    network = YarpNetwork(tmp_path_factory.mktemp("yarp"))
    try:
        network.start()
        network.board("/icubSim/right_arm")
        network.camera("/icubSim/cam/right")
        yield network
    finally:
        network.close()


def _client(name: str = "/icubSim/right_arm"):
    """A second, independent client of the board (what the robot really does)."""
    from aara.world.yarp.board import Board, local_name

    return Board(name, local_name("/aara-test", f"watch{name}"), 0.5)


@needs_yarp
def test_connects_and_each_state_reaches_the_fake_encoders(net: YarpNetwork) -> None:
    from aara.world.yarp.embodiment import YarpTabletop

    cfg = load_config()
    watch = _client()
    try:
        with YarpTabletop("icubSim", confirm=lambda q: True) as world:
            world.reset()
            for posture in ARM_POSTURES:
                world.act({"arm": posture})
                obs = _advance_until(world, lambda: world.scene().arm.settled)
                assert np.allclose(obs.arm, cfg.postures[posture], atol=cfg.tolerance)
                assert np.allclose(watch.encoders()[:7], cfg.postures[posture], atol=1e-6)
            for state in ("closed", "open"):
                world.act({"hand": state})
                _advance_until(
                    world,
                    lambda s=state: np.allclose(
                        watch.encoders()[7:], cfg.hand[s], atol=cfg.tolerance
                    ),
                )
                assert np.allclose(watch.encoders()[7:], cfg.hand[state], atol=1e-6)
            obs = world.advance()
            assert np.allclose(obs.hand, 0.0, atol=0.02)  # open: closure 0 on every axis
            # limited speed position control: the board holds the configured speeds
            speeds = watch.ref_speeds()
            assert np.allclose(speeds[:7], cfg.arm_speed) and np.allclose(
                speeds[7:], cfg.hand_speed
            )
    finally:
        watch.close()


def _advance_until(world, ok, timeout: float = 10.0):
    end = time.monotonic() + timeout
    world.advance()
    while not ok():
        assert time.monotonic() < end, "timed out"
        world.advance()
    return world.advance()


@needs_yarp
def test_a_frame_arrives_and_perception_reads_390_elements(net: YarpNetwork) -> None:
    from aara.world.yarp.embodiment import YarpTabletop

    with YarpTabletop("icubSim", dry_run=True) as world:
        first = world.observe().image
        assert first.shape == (240, 320, 3) and first.dtype == np.uint8
        world.advance()
        p = perception_from(world.perception_settings())(world.advance())
        assert p.shape == (390,) and np.all((p >= 0) & (p <= 1))
        assert world.frames >= 3  # the first, then one at each step


@needs_yarp
def test_the_gymnasium_env_runs_on_the_yarp_world(net: YarpNetwork) -> None:
    """The env over a (simulated) iCub: the camera's size, the configuration's hues, and
    each action a position command the fake board's encoders reach."""
    from aara.envs import ICubTabletopEnv
    from aara.world.yarp.embodiment import YarpTabletop

    cfg = load_config()
    watch = _client()
    try:
        world = YarpTabletop("icubSim", confirm=lambda q: True)
        env = ICubTabletopEnv(world=world)
        try:
            assert env.observation_space["image"].shape == (240, 320, 3)
            assert env.perception.green == perception_from(cfg.perception_settings()).green
            obs, info = env.reset(seed=0)
            assert env.observation_space.contains(obs)
            arm = list(ARM_POSTURES).index("POS6")
            end = time.monotonic() + 10.0
            while not np.allclose(watch.encoders()[:7], cfg.postures["POS6"], atol=1e-6):
                assert time.monotonic() < end, "the board never reached POS6"
                obs, reward, terminated, truncated, info = env.step(np.array([arm, 0]))
                assert (reward, terminated, truncated) == (0.0, False, False)
            obs, _, _, _, info = env.step(np.array([arm, 0]))
            assert env.observation_space.contains(obs) and obs["abstractions"].shape == (390,)
            assert np.allclose(obs["joints"][:7], cfg.postures["POS6"], atol=cfg.tolerance)
            assert info["arm"]["target"] == "POS6"
        finally:
            env.close()
            world.close()
    finally:
        watch.close()


@needs_yarp
def test_yarp_check_reads_everything_and_moves_nothing(net: YarpNetwork) -> None:
    watch = _client()
    try:
        before_q, before_v = watch.encoders(), watch.ref_speeds()
        r = _aara(["yarp", "check", "--robot", "icubSim"], net)
        assert r.returncode == 0, r.stderr
        assert "board /icubSim/right_arm: 16 axes (nothing was moved)" in r.stdout
        assert "camera /icubSim/cam/right: a 320x240 frame" in r.stdout
        assert "the configuration fits the board's limits" in r.stdout
        for axis in range(16):  # each axis with its limits
            line = next(x for x in r.stdout.splitlines() if x.split()[:1] == [str(axis)])
            assert f"{LIMITS_MIN[axis]:.2f}" in line and f"{LIMITS_MAX[axis]:.2f}" in line
        assert np.array_equal(watch.encoders(), before_q)
        assert np.array_equal(watch.ref_speeds(), before_v)
    finally:
        watch.close()
    r = _aara(["yarp", "check", "--robot", "nobody"], net)
    assert r.returncode == 2
    errors = [x for x in r.stderr.splitlines() if x.startswith("error:")]
    assert errors == [
        "error: no control board at /nobody/right_arm (no port /nobody/right_arm/rpc:i)"
    ]


def _aara(argv: list[str], net: YarpNetwork, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "aara.cli", *argv],
        capture_output=True,
        text=True,
        env=dict(
            net.env,
            PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
        ),
        timeout=timeout,
    )


@needs_yarp
def test_a_bad_config_is_refused_before_anything_moves(net: YarpNetwork, tmp_path: Path) -> None:
    from aara.world.yarp.embodiment import YarpTabletop

    path = _write(
        tmp_path, _config_text(**{"POS6 = [-0.07, 95.78, 69.02": "POS6 = [-0.07, 95.78, 99.02"})
    )
    watch = _client()
    try:
        before = watch.encoders()
        with pytest.raises(
            ConfigError,
            match=r"posture POS6: axis 2 at 99.02 deg is outside the board's limits \[-37, 80\]",
        ):
            YarpTabletop("icubSim", config=path, confirm=lambda q: True)
        assert np.array_equal(watch.encoders(), before)
        r = _aara(["yarp", "check", "--robot", "icubSim", "--config", str(path)], net)
        assert r.returncode == 1 and "posture POS6: axis 2 at 99.02 deg" in r.stdout
    finally:
        watch.close()


@pytest.mark.parametrize("device", ["board", "camera"])
@needs_yarp
def test_a_device_killed_mid_run_stops_the_robot_and_keeps_the_record(
    net: YarpNetwork, tmp_path: Path, device: str
) -> None:
    from aara.experiment.records import load_run
    from aara.teach.session import TeachSession
    from aara.world.yarp.embodiment import YarpTabletop, YarpWorldError

    robot = f"kill{device}"
    net.board(f"/{robot}/right_arm")
    net.camera(f"/{robot}/cam/right")
    session = TeachSession(
        tmp_path / "run",
        world=lambda: YarpTabletop(robot, confirm=lambda q: True),
        save_every=5,
    )
    watch = _client(f"/{robot}/right_arm") if device == "camera" else None
    try:
        for _ in range(12):
            session.step()
        net.kill(f"{device} /{robot}/{'right_arm' if device == 'board' else 'cam/right'}")
        with pytest.raises(YarpWorldError) as err:
            for _ in range(50):
                session.step()
        why = "lost the connection" if device == "board" else "missing frame"
        assert why in str(err.value)
        world = session.world
        assert world.failed is not None and why in world.failed
        with pytest.raises(YarpWorldError, match="it is not moved again"):
            world.act({"arm": "POS2" if world.arm_target != "POS2" else "POS1"})
        if watch is not None:  # the board still answers: it is still, where it was
            q0 = watch.encoders()
            time.sleep(0.3)
            assert np.array_equal(watch.encoders(), q0)
    finally:
        if watch is not None:
            watch.close()
        session.close(status="error")
        net.stop(f"board /{robot}/right_arm")
        net.stop(f"camera /{robot}/cam/right")
    rec = load_run(tmp_path / "run")
    assert rec.problems == [] and len(rec.steps) >= 12


def _teach(tmp_path: Path, *extra: str):
    from aara.teach.screenshot import TeachServer

    return TeachServer(
        tmp_path / "run", world="yarp", extra=["--robot", "icubSim", *extra], startup_timeout=120
    )


def _posture_of(q: np.ndarray) -> str | None:
    cfg = load_config()
    for name, target in cfg.postures.items():
        if np.allclose(q[:7], target, atol=1e-6):
            return name
    return None


@needs_yarp
def test_teach_serves_the_page_and_a_bad_press_moves_the_board(
    net: YarpNetwork, tmp_path: Path
) -> None:
    import httpx

    watch = _client()
    try:
        with _teach(tmp_path, "--yes") as server:
            page = httpx.get(server.url, timeout=10)
            assert page.status_code == 200 and "aara teach" in page.text
            state = httpx.get(server.url + "api/state", timeout=10).json()
            assert state["world"] == "yarp-icub"
            assert state["by_hand"] == [
                "put the green ball at POS1",
                "take the blue ball off the table",
            ]
            assert state["scene"]["balls"]["green"] == {"where": UNKNOWN, "position": [None] * 3}
            # reset brought the arm to POS5, then the model's first reaction (its own
            # start state) was commanded: the board is at the posture the page shows
            start = state["scene"]["arm"]["target"]
            assert _posture_of(watch.encoders()) == start
            refused = httpx.post(
                server.url + "api/command", json={"cmd": "autopilot", "on": True}, timeout=10
            )
            assert refused.status_code == 400 and "a real table" in refused.json()["error"]
            moved = None
            for _ in range(20):
                r = httpx.post(
                    server.url + "api/command",
                    json={"cmd": "np", "unit": "arm", "value": "bad"},
                    timeout=10,
                )
                assert r.status_code == 200, r.text
                time.sleep(1.0)
                moved = _posture_of(watch.encoders())
                if moved not in (None, start):
                    break
            assert moved in ARM_POSTURES and moved != start, f"the arm never left {start}"
            state = httpx.get(server.url + "api/state", timeout=10).json()
            # what the page shows is what the board was commanded
            assert state["scene"]["arm"]["target"] == _posture_of(watch.encoders())
            r = httpx.post(
                server.url + "api/command",
                json={"cmd": "put", "ball": "green", "where": "POS3"},
                timeout=10,
            )
            assert r.status_code == 200
            state = httpx.get(server.url + "api/state", timeout=10).json()
            assert state["by_hand"][-1] == "the person put the green ball at POS3"
            rate = state["rate"]
        q = watch.encoders()  # Ctrl-C (the server's stop) left the board still
        time.sleep(0.3)
        assert np.array_equal(watch.encoders(), q)
    finally:
        watch.close()
    assert server.returncode == 0, "\n".join(server.output)
    assert 5.0 <= rate <= 10.5, rate  # the page's rate: about 1/DT against the fake devices


@needs_yarp
def test_teach_refuses_the_autopilot_and_a_dry_run_moves_nothing(
    net: YarpNetwork, tmp_path: Path
) -> None:
    r = _aara(["teach", "--world", "yarp", "--robot", "icubSim", "--autopilot"], net)
    assert r.returncode == 2 and "the scripted tutor cannot teach on the yarp world" in r.stderr
    import httpx

    watch = _client()
    try:
        before = watch.encoders()
        with _teach(tmp_path, "--dry-run") as server:
            for _ in range(6):
                httpx.post(
                    server.url + "api/command",
                    json={"cmd": "np", "unit": "arm", "value": "bad"},
                    timeout=10,
                )
                time.sleep(0.5)
            state = httpx.get(server.url + "api/state", timeout=10).json()
            assert state["t"] > 5 and state["error"] is None
        assert np.array_equal(watch.encoders(), before)
    finally:
        watch.close()


@pytest.mark.browser
@needs_yarp
def test_teach_in_chromium_bad_for_the_arm_changes_the_commanded_joints(
    net: YarpNetwork, tmp_path: Path
) -> None:
    from aara.teach.screenshot import CHROMIUM, open_browser, wait_for

    if not Path(CHROMIUM).exists():
        pytest.skip(f"needs Debian's chromium at {CHROMIUM}")
    pytest.importorskip("playwright.sync_api", reason="needs Playwright for Python")
    watch = _client()
    try:
        with _teach(tmp_path, "--yes") as server, open_browser() as browser:
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(server.url)
            page.wait_for_selector("#conn.on", timeout=30_000)
            page.wait_for_selector("#arm-state")
            assert "by hand, please: put the green ball at POS1" in page.text_content("#ball-where")
            start = _posture_of(watch.encoders())
            before = page.text_content("#arm-state")
            moved = None
            for _ in range(20):
                page.click("#btn-arm-bad")
                try:
                    moved = wait_for(
                        lambda: (
                            _posture_of(watch.encoders()) not in (None, start)
                            and _posture_of(watch.encoders())
                        ),
                        3,
                        "the board's arm to move",
                    )
                    break
                except TimeoutError:
                    continue
            assert moved and moved != start, "the board's commanded joints never changed"
            wait_for(lambda: page.text_content("#arm-state") == moved, 10, "the page's arm")
            assert page.text_content("#arm-state") != before
            assert not errors, errors
    finally:
        watch.close()
    assert server.returncode == 0, "\n".join(server.output)
