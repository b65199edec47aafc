"""The commands of ``aara teach``, parsed and checked before anything changes.

:func:`parse_command` turns a message from the page (JSON) into a :class:`Command`, or
raises :class:`CommandError` naming what is wrong; a bad command changes nothing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from aara.tutor.base import NP_MAGNITUDE
from aara.tutor.situations import ENVIRONMENTS
from aara.world.base import BALLS, UNITS, Embodiment

#: Time-steps per second of wall time at speed 1: robot speed (one step is 0.1 s).
STEP_RATE = 10.0
#: The speed factors allowed (besides ``"max"``, as fast as possible).
MIN_SPEED, MAX_SPEED = 0.25, 20.0
#: Where the tutor can put a ball ("hand": into the open hand at POS5).
PUT_PLACES = ("POS1", "POS3", "hand")
#: Time-steps of each unit's state and lability kept for the page's sparklines.
HISTORY = 120
#: NPs listed in the state.
RECENT_NPS = 25
#: The longest single-step burst one command may ask for.
MAX_STEPS_PER_COMMAND = 1000

WorldFactory = Callable[[], Embodiment]


class CommandError(ValueError):
    """A command that is malformed, or that cannot be carried out now; nothing changed."""


# --------------------------------------------------------------------------- commands
#: Each command's fields: name -> required?
COMMANDS: dict[str, dict[str, bool]] = {
    "np": {"unit": True, "value": True},
    "put": {"ball": True, "where": True},
    "remove": {"ball": True},
    "reset": {"env": False},
    "pause": {},
    "resume": {},
    "step": {"n": False},
    "speed": {"value": True},
    "autopilot": {"on": True, "env": False},
    "save": {"path": False},
    "load": {"path": True},
}


@dataclass(frozen=True)
class Command:
    """A parsed, checked command: ``cmd`` and its normalised arguments.

    Attributes
    ----------
    cmd : str
        One of :data:`COMMANDS`.
    args : dict
        Keyword arguments of the session's handler (e.g. ``{"unit": "arm", "n": -0.5}``).
    id : str, int or None
        The client's ``"id"``, echoed in the reply.
    """

    cmd: str
    args: Mapping[str, Any] = field(default_factory=dict)
    id: str | int | None = None


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _choice(cmd: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise CommandError(f"{cmd!r}: {name} must be one of {list(choices)}, not {value!r}")
    return value


def _npz_path(cmd: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise CommandError(f"{cmd!r}: path must be a non-empty string, not {value!r}")
    if not value.strip().endswith(".npz"):
        raise CommandError(f"{cmd!r}: a model file's name ends in .npz, not {value!r}")
    return value.strip()


def parse_command(msg: Any) -> Command:
    """Check a command (a dict, or its JSON text) and normalise its arguments.

    The commands (JSON objects; an optional ``"id"`` is echoed in the reply)::

        {"cmd": "np", "unit": "arm" | "hand", "value": "good" | "bad"}
        {"cmd": "put", "ball": "green" | "blue", "where": "POS1" | "POS3" | "hand"}
        {"cmd": "remove", "ball": "green" | "blue"}
        {"cmd": "reset"}  or  {"cmd": "reset", "env": "E2"}
        {"cmd": "pause"}, {"cmd": "resume"}, {"cmd": "step"} (or "n": 1..1000)
        {"cmd": "speed", "value": 0.25..20 | "max"}
        {"cmd": "autopilot", "on": true | false}  (optional "env": "E1" | "E2" | "E3")
        {"cmd": "save"}  or  {"cmd": "save", "path": "my-model.npz"}
        {"cmd": "load", "path": "my-model.npz"}

    Raises
    ------
    CommandError
        Not JSON, not an object, an unknown command, a missing, unknown or bad field.
    """
    if isinstance(msg, bytes | bytearray):
        try:
            msg = msg.decode("utf-8")
        except UnicodeDecodeError:
            raise CommandError("a command is UTF-8 JSON text") from None
    if isinstance(msg, str):
        try:
            msg = json.loads(msg)
        except ValueError as exc:
            raise CommandError(f"not JSON: {exc}") from None
    if not isinstance(msg, dict):
        raise CommandError('a command is a JSON object such as {"cmd": "pause"}')
    ident = msg.get("id")
    if ident is not None and not (isinstance(ident, str) or _is_number(ident)):
        raise CommandError('"id" must be a string or a number')
    cmd = msg.get("cmd")
    if not isinstance(cmd, str) or cmd not in COMMANDS:
        raise CommandError(f"unknown command {cmd!r}; expected one of {list(COMMANDS)}")
    spec = COMMANDS[cmd]
    extra = sorted(set(msg) - set(spec) - {"cmd", "id"})
    if extra:
        raise CommandError(f"{cmd!r} takes no field {', '.join(map(repr, extra))}")
    missing = [k for k, required in spec.items() if required and k not in msg]
    if missing:
        raise CommandError(f"{cmd!r} needs {', '.join(map(repr, missing))}")
    args: dict[str, Any] = {}
    if cmd == "np":
        args["unit"] = _choice(cmd, "unit", msg["unit"], tuple(UNITS))
        value = _choice(cmd, "value", msg["value"], ("good", "bad"))
        args["n"] = NP_MAGNITUDE if value == "good" else -NP_MAGNITUDE
    elif cmd == "put":
        args["ball"] = _choice(cmd, "ball", msg["ball"], BALLS)
        args["where"] = _choice(cmd, "where", msg["where"], PUT_PLACES)
    elif cmd == "remove":
        args["ball"] = _choice(cmd, "ball", msg["ball"], BALLS)
    elif cmd == "reset":
        if msg.get("env") is not None:
            args["env"] = _choice(cmd, "env", msg["env"], ENVIRONMENTS)
    elif cmd == "step":
        n = msg.get("n", 1)
        if not (isinstance(n, int) and not isinstance(n, bool)) or not (
            1 <= n <= MAX_STEPS_PER_COMMAND
        ):
            raise CommandError(f"'step': n must be an integer 1..{MAX_STEPS_PER_COMMAND}")
        args["n"] = n
    elif cmd == "speed":
        value = msg["value"]
        if value == "max":
            args["value"] = None
        elif _is_number(value) and MIN_SPEED <= value <= MAX_SPEED:
            args["value"] = float(value)
        else:
            raise CommandError(
                f"'speed': value must be a number {MIN_SPEED}..{MAX_SPEED:g} or \"max\", "
                f"not {value!r}"
            )
    elif cmd == "autopilot":
        if not isinstance(msg["on"], bool):
            raise CommandError(f"'autopilot': on must be true or false, not {msg['on']!r}")
        args["on"] = msg["on"]
        if msg.get("env") is not None:
            args["env"] = _choice(cmd, "env", msg["env"], ENVIRONMENTS)
    elif cmd == "save":
        if msg.get("path") is not None:
            args["path"] = _npz_path(cmd, msg["path"])
    elif cmd == "load":
        args["path"] = _npz_path(cmd, msg["path"])
    return Command(cmd, args, ident)
