"""The YARP embodiment's configuration: one TOML file a lab edits for its robot.

The default, ``icub.toml`` beside this module (:data:`DEFAULT_CONFIG`), holds the ports,
the camera's image size, the motion's speeds and tolerances, the arm's four postures and
the hand's open and closed states as joint vectors, and perception's settings. It is
read and checked by :func:`load_config` (its form: names, types, lengths, finite
values) and then against a control board by :func:`check_against_board` (every vector
inside the board's position limits, every speed inside its velocity limits), before
anything moves. This module does not import ``yarp``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aara.world.base import ARM_POSTURES, HAND_STATES

#: The configuration shipped with the package (the iCub's right arm and right eye).
DEFAULT_CONFIG = Path(__file__).with_name("icub.toml")
#: The robots' port prefixes ``--robot`` accepts: letters, digits, ``_`` and ``-``.
ROBOT_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")

_SECTIONS = {
    "ports": {"board", "camera", "local"},
    "camera": {"width", "height", "frame_timeout"},
    "motion": {"arm_speed", "hand_speed", "tolerance", "stall_time", "connection_timeout"},
    "axes": {"count", "arm", "hand"},
    "postures": set(ARM_POSTURES),
    "hand": set(HAND_STATES),
    "perception": {"green", "blue", "closed_min", "grip_min", "still", "release"},
}
_HUE_KEYS = {"lo", "hi", "s_min", "v_min"}


class ConfigError(ValueError):
    """A configuration file that cannot drive the robot (the message names the file and
    the entry)."""


@dataclass(frozen=True)
class YarpConfig:
    """A checked configuration (see ``icub.toml`` for what each entry means).

    Attributes
    ----------
    board, camera, local : str
        Port names, ``{robot}`` still in them (:meth:`ports` fills it in).
    width, height : int
        The camera's image size (pixels).
    frame_timeout, connection_timeout, stall_time : float
        Seconds.
    arm_speed, hand_speed, tolerance : float
        deg/s, deg/s, deg.
    count : int
        Axes of the control board.
    arm_axes, hand_axes : tuple of int
        The board's axes of the arm's and the hand's joint vectors.
    postures : dict
        Posture name (:data:`~aara.world.base.ARM_POSTURES`) to its arm joint vector.
    hand : dict
        ``"open"`` and ``"closed"`` to the hand's joint vectors.
    perception : dict
        Keyword arguments of :class:`aara.perception.Perception`.
    source : str
        The file read.
    """

    board: str
    camera: str
    local: str
    width: int
    height: int
    frame_timeout: float
    arm_speed: float
    hand_speed: float
    tolerance: float
    stall_time: float
    connection_timeout: float
    count: int
    arm_axes: tuple[int, ...]
    hand_axes: tuple[int, ...]
    postures: dict[str, tuple[float, ...]]
    hand: dict[str, tuple[float, ...]]
    perception: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def ports(self, robot: str) -> tuple[str, str]:
        """The board's and the camera's port names for ``robot`` (e.g. ``"icubSim"``).

        Raises
        ------
        ValueError
            A robot name that is empty or has characters other than letters, digits,
            ``_`` and ``-``.
        """
        if not robot or not set(robot) <= ROBOT_CHARS:
            raise ValueError(
                f"robot {robot!r}: a port prefix of letters, digits, '_' and '-' "
                "(e.g. icub or icubSim)"
            )
        return self.board.replace("{robot}", robot), self.camera.replace("{robot}", robot)

    def closure_axes(self) -> tuple[int, ...]:
        """The hand axes (indices into :attr:`hand_axes`) whose open and closed values
        differ: the ones proprioception reads."""
        o, c = self.hand["open"], self.hand["closed"]
        return tuple(i for i in range(len(o)) if abs(c[i] - o[i]) > self.tolerance)

    def perception_settings(self) -> dict[str, Any]:
        """Keyword arguments of :class:`aara.perception.Perception` (the hues as dicts of
        :class:`aara.perception.Hue`'s fields; the world does not import perception)."""
        return {k: dict(v) if isinstance(v, Mapping) else v for k, v in self.perception.items()}


def _where(path: str, key: str) -> str:
    return f"{path}: [{key}]"


def _number(path: str, key: str, value: Any, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{_where(path, key)} must be a finite number, not {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{_where(path, key)} must be > 0, not {value!r}")
    return float(value)


def _vector(path: str, key: str, value: Any, n: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(f"{_where(path, key)} must be a list of {n} numbers (degrees)")
    return tuple(_number(path, key, v, positive=False) for v in value)


def _axes(path: str, key: str, value: Any, count: int) -> tuple[int, ...]:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(a, int) and not isinstance(a, bool) for a in value)
    ):
        raise ConfigError(f"{_where(path, key)} must be a non-empty list of axis numbers")
    if any(not 0 <= a < count for a in value) or len(set(value)) != len(value):
        raise ConfigError(
            f"{_where(path, key)}: axes must be distinct, each 0..{count - 1}, not {value}"
        )
    return tuple(value)


def _port(path: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value.startswith("/") or any(c.isspace() for c in value):
        raise ConfigError(
            f"{_where(path, key)} must be a YARP port name ('/...', no spaces), not {value!r}"
        )
    return value


def parse_config(data: Mapping[str, Any], source: str = "<config>") -> YarpConfig:
    """Check a configuration's contents (a TOML file's tables) and build it.

    Raises
    ------
    ConfigError
        A missing or unknown section or entry, a wrong type, a vector of the wrong
        length, an axis out of range or used twice, a bad hue.
    """
    p = source
    for section, keys in _SECTIONS.items():
        got = data.get(section)
        if not isinstance(got, Mapping):
            raise ConfigError(f"{p}: missing section [{section}]")
        missing, unknown = keys - set(got), set(got) - keys
        if missing:
            raise ConfigError(f"{p}: [{section}] lacks {sorted(missing)}")
        if unknown:
            raise ConfigError(f"{p}: [{section}] has unknown entries {sorted(unknown)}")
    extra = set(data) - set(_SECTIONS)
    if extra:
        raise ConfigError(f"{p}: unknown sections {sorted(extra)}")
    ports, cam, mot, axes = data["ports"], data["camera"], data["motion"], data["axes"]
    count = axes["count"]
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigError(f"{_where(p, 'axes.count')} must be a positive whole number")
    arm_axes = _axes(p, "axes.arm", axes["arm"], count)
    hand_axes = _axes(p, "axes.hand", axes["hand"], count)
    if set(arm_axes) & set(hand_axes):
        raise ConfigError(
            f"{p}: [axes] arm and hand share axes {sorted(set(arm_axes) & set(hand_axes))}"
        )
    size = {}
    for k in ("width", "height"):
        v = cam[k]
        if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 8192:
            raise ConfigError(f"{_where(p, 'camera.' + k)} must be a whole number 16..8192")
        size[k] = v
    postures = {
        name: _vector(p, f"postures.{name}", data["postures"][name], len(arm_axes))
        for name in ARM_POSTURES
    }
    hand = {
        name: _vector(p, f"hand.{name}", data["hand"][name], len(hand_axes)) for name in HAND_STATES
    }
    perc: dict[str, Any] = {}
    for k, v in data["perception"].items():
        if k in ("green", "blue"):
            if not isinstance(v, Mapping) or set(v) - _HUE_KEYS or not {"lo", "hi"} <= set(v):
                raise ConfigError(
                    f"{_where(p, 'perception.' + k)} must be a table of lo, hi "
                    "(degrees) and optionally s_min, v_min"
                )
            hue = {
                hk: _number(p, f"perception.{k}.{hk}", hv, positive=False) for hk, hv in v.items()
            }
            if not 0 <= hue["hi"] - hue["lo"] <= 120:
                raise ConfigError(
                    f"{_where(p, 'perception.' + k)}: lo..hi must span 0..120 degrees of hue "
                    f"(inside one sector), not {hue['lo']:g}..{hue['hi']:g}"
                )
            if not all(0 <= hue.get(m, 0) <= 1 for m in ("s_min", "v_min")):
                raise ConfigError(f"{_where(p, 'perception.' + k)}: s_min, v_min must be 0..1")
            perc[k] = hue
        else:
            perc[k] = _number(p, f"perception.{k}", v)
    cfg = YarpConfig(
        board=_port(p, "ports.board", ports["board"]),
        camera=_port(p, "ports.camera", ports["camera"]),
        local=_port(p, "ports.local", ports["local"]),
        width=size["width"],
        height=size["height"],
        frame_timeout=_number(p, "camera.frame_timeout", cam["frame_timeout"]),
        arm_speed=_number(p, "motion.arm_speed", mot["arm_speed"]),
        hand_speed=_number(p, "motion.hand_speed", mot["hand_speed"]),
        tolerance=_number(p, "motion.tolerance", mot["tolerance"]),
        stall_time=_number(p, "motion.stall_time", mot["stall_time"]),
        connection_timeout=_number(p, "motion.connection_timeout", mot["connection_timeout"]),
        count=count,
        arm_axes=arm_axes,
        hand_axes=hand_axes,
        postures=postures,
        hand=hand,
        perception=perc,
        source=source,
    )
    if not cfg.closure_axes():
        raise ConfigError(f"{p}: [hand] open and closed are the same on every axis")
    return cfg


def load_config(path: str | Path | None = None) -> YarpConfig:
    """Read and check a configuration file (default :data:`DEFAULT_CONFIG`).

    Raises
    ------
    ConfigError
        A file that cannot be read, is not TOML, or does not pass :func:`parse_config`.
    """
    path = Path(DEFAULT_CONFIG if path is None else path).expanduser()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the configuration {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not TOML: {exc}") from None
    return parse_config(data, str(path))


@dataclass(frozen=True)
class BoardLimits:
    """A control board's own limits, per axis (degrees, deg/s)."""

    position: Sequence[tuple[float, float]]
    velocity: Sequence[tuple[float, float]]


def check_against_board(cfg: YarpConfig, axes: int, limits: BoardLimits) -> list[str]:
    """What in ``cfg`` the board (``axes`` axes, ``limits``) cannot do; empty: all fits.

    Every posture and hand state must lie inside each axis's position limits, and the
    reference speeds inside its velocity limits (a board reporting a velocity maximum of
    0 or less is taken to give none).
    """
    problems = []
    if axes != cfg.count:
        problems.append(f"the board has {axes} axes, the configuration {cfg.count}")
        if axes < cfg.count:
            return problems
    vectors = [(f"posture {n}", cfg.arm_axes, q) for n, q in cfg.postures.items()]
    vectors += [(f"hand {n}", cfg.hand_axes, q) for n, q in cfg.hand.items()]
    for what, idx, q in vectors:
        for axis, value in zip(idx, q, strict=True):
            lo, hi = limits.position[axis]
            if not lo <= value <= hi:
                problems.append(
                    f"{what}: axis {axis} at {value:g} deg is outside the board's "
                    f"limits [{lo:g}, {hi:g}]"
                )
    for what, idx, speed in (
        ("motion.arm_speed", cfg.arm_axes, cfg.arm_speed),
        ("motion.hand_speed", cfg.hand_axes, cfg.hand_speed),
    ):
        for axis in idx:
            vmax = limits.velocity[axis][1]
            if vmax > 0 and speed > vmax:
                problems.append(
                    f"{what} {speed:g} deg/s is above axis {axis}'s velocity limit {vmax:g}"
                )
    return problems
