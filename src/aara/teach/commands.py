"""The commands of ``aara teach``, parsed and checked before anything changes.

:func:`parse_command` turns a message from the page (JSON) into a :class:`Command`, or
raises :class:`CommandError` naming what is wrong; a bad command changes nothing.

A message is checked before it is parsed: at most :data:`MAX_MESSAGE_BYTES` of UTF-8,
nested at most :data:`MAX_DEPTH` deep (a cheap scan of its brackets, so ``json.loads``
never recurses deeply), standard JSON only (no ``NaN``/``Infinity``), and no string in it
with a lone surrogate (which could not be sent back in a reply).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from aara.learners.registry import NAMES
from aara.teach.models import ModelNameError, check_name
from aara.tutor.base import NP_MAGNITUDE
from aara.tutor.situations import ENVIRONMENTS
from aara.world.base import BALLS, UNITS, Embodiment

#: Time-steps per second of wall time at speed 1: robot speed (one step is 0.1 s).
STEP_RATE = 10.0
#: The speed factors allowed (besides ``"max"``, as fast as possible).
MIN_SPEED, MAX_SPEED = 0.25, 20.0
#: Where the tutor can put a ball ("hand": into the open hand at POS5).
PUT_PLACES = ("POS1", "POS3", "POS6", "hand")
#: Time-steps of each unit's state and lability kept for the page's sparklines.
HISTORY = 120
#: NPs listed in the state.
RECENT_NPS = 25
#: The longest single-step burst one command may ask for.
MAX_STEPS_PER_COMMAND = 1000
#: The longest message (bytes of UTF-8) read as a command; a command is a few dozen.
MAX_MESSAGE_BYTES = 16 * 1024
#: The deepest nesting of arrays and objects in a message (a command is 1 deep).
MAX_DEPTH = 8
#: The longest ``"id"`` string echoed in a reply, and the largest ``"id"`` number
#: (integers beyond 2**53 do not survive JavaScript).
MAX_ID_CHARS, MAX_ID_NUMBER = 100, 2**53

WorldFactory = Callable[[], Embodiment]


class CommandError(ValueError):
    """A command that is malformed, or that cannot be carried out now; nothing changed.

    Attributes
    ----------
    id : str, int, float or None
        The command's ``"id"``, if it had a valid one (the reply echoes it).
    """

    def __init__(self, message: str, id: str | int | float | None = None) -> None:
        super().__init__(message)
        self.id = id


class MessageTooLarge(CommandError):
    """A message longer than :data:`MAX_MESSAGE_BYTES` (HTTP 413)."""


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
    "save": {"name": False, "overwrite": False},
    "load": {"name": True},
    "learner": {"name": True},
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
    id : str, int, float or None
        The client's ``"id"``, echoed in the reply.
    """

    cmd: str
    args: Mapping[str, Any] = field(default_factory=dict)
    id: str | int | float | None = None


def _show(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (an error message echoes it)."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print
        return "a number too long to show"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_number(x: Any) -> bool:
    """A JSON number that is finite (any int: math.isfinite of a huge int overflows)."""
    if isinstance(x, bool):
        return False
    return isinstance(x, int) or (isinstance(x, float) and math.isfinite(x))


def _choice(cmd: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise CommandError(f"{cmd!r}: {name} must be one of {list(choices)}, not {_show(value)}")
    return value


def _model_name(cmd: str, value: Any) -> str:
    try:
        return check_name(value)
    except ModelNameError as exc:
        raise CommandError(f"{cmd!r}: {exc}") from None


# JSON strings (as json.loads reads them) and brackets, for the scan before parsing
_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_BRACKET = re.compile(r"[\[\]{}]")


def nesting_depth(text: str, limit: int = MAX_DEPTH) -> int:
    """How deep the arrays and objects of JSON ``text`` nest (counting stops past
    ``limit``): brackets inside strings do not count. Cheap: two regular expressions.

    Any text that ``json.loads`` would recurse into ``d`` levels deep scans as at least
    ``d`` (an unterminated string is not a string here, so its brackets count).
    """
    depth = peak = 0
    for m in _BRACKET.finditer(_STRING.sub("", text)):
        if m.group() in "[{":
            depth += 1
            if depth > peak:
                peak = depth
                if peak > limit:
                    break
        else:
            depth = max(0, depth - 1)
    return peak


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not standard JSON")


def _decode(msg: str | bytes | bytearray) -> Any:
    """The JSON value of a message, after the checks of size and nesting."""
    if isinstance(msg, bytes | bytearray):
        size = len(msg)
    else:
        size = len(msg.encode("utf-8", "surrogatepass"))
    if size > MAX_MESSAGE_BYTES:
        raise MessageTooLarge(
            f"a command is at most {MAX_MESSAGE_BYTES} bytes; this message has {size}"
        )
    if isinstance(msg, bytes | bytearray):
        try:
            msg = bytes(msg).decode("utf-8")
        except UnicodeDecodeError:
            raise CommandError("a command is UTF-8 JSON text") from None
    if nesting_depth(msg) > MAX_DEPTH:
        raise CommandError(f"a command is nested at most {MAX_DEPTH} deep; this one more")
    try:
        return json.loads(msg, parse_constant=_no_constant)
    except RecursionError:  # the scan should make this impossible
        raise CommandError("a command is nested too deeply") from None
    except ValueError as exc:
        raise CommandError(f"not JSON: {exc}") from None


def _check_strings(value: Any) -> None:
    """Refuse strings (keys or values, at any depth) that are not valid Unicode."""
    todo = [value]
    while todo:
        v = todo.pop()
        if isinstance(v, dict):
            todo.extend(v.keys())
            todo.extend(v.values())
        elif isinstance(v, list | tuple):
            todo.extend(v)
        elif isinstance(v, str):
            try:
                v.encode("utf-8")
            except UnicodeEncodeError:
                raise CommandError(
                    "a command's strings must be valid Unicode: one has a lone surrogate "
                    "(such as \\udcff)"
                ) from None


def _check_id(ident: Any) -> str | int | float | None:
    if ident is None:
        return None
    if isinstance(ident, str) and len(ident) <= MAX_ID_CHARS:
        return ident
    if _is_number(ident) and abs(ident) <= MAX_ID_NUMBER:
        return ident
    raise CommandError(
        f'"id" must be a string of at most {MAX_ID_CHARS} characters or a number of at most 2**53'
    )


def parse_command(msg: Any) -> Command:
    """Check a command (a dict, or its JSON text) and normalise its arguments.

    The commands (JSON objects; an optional ``"id"`` is echoed in the reply)::

        {"cmd": "np", "unit": "arm" | "hand", "value": "good" | "bad"}
        {"cmd": "put", "ball": "green" | "blue", "where": "POS1" | "POS3" | "POS6" | "hand"}
        {"cmd": "remove", "ball": "green" | "blue"}
        {"cmd": "reset"}  or  {"cmd": "reset", "env": "E2"}
        {"cmd": "pause"}, {"cmd": "resume"}, {"cmd": "step"} (or "n": 1..1000)
        {"cmd": "speed", "value": 0.25..20 | "max"}
        {"cmd": "autopilot", "on": true | false}  (optional "env": "E1" | "E2" | "E3")
        {"cmd": "save"}  or  {"cmd": "save", "name": "my-model.npz"}
            (optional "overwrite": true replaces a model of that name)
        {"cmd": "load", "name": "my-model.npz"}
        {"cmd": "learner", "name": "aara" | "aara-multiplicative" | "ultrastable"
            | "accumulator" | "tamer"}  (a new model of that learner, the session's seed)

    Models are saved and loaded by name in the session's models folder
    (:mod:`aara.teach.models`), never by path.

    Raises
    ------
    CommandError
        Too long or too deeply nested (:class:`MessageTooLarge` for the size), not JSON,
        a string that is not valid Unicode, not an object, an unknown command, a missing,
        unknown or bad field. Its ``id`` is the command's ``"id"`` once that was read.
    """
    if isinstance(msg, str | bytes | bytearray):
        msg = _decode(msg)
    if not isinstance(msg, dict):
        raise CommandError('a command is a JSON object such as {"cmd": "pause"}')
    _check_strings(msg)
    ident = _check_id(msg.get("id"))
    try:
        return _parse(msg, ident)
    except CommandError as exc:
        exc.id = ident
        raise


def _parse(msg: dict[str, Any], ident: str | int | float | None) -> Command:
    cmd = msg.get("cmd")
    if not isinstance(cmd, str) or cmd not in COMMANDS:
        raise CommandError(f"unknown command {_show(cmd)}; expected one of {list(COMMANDS)}")
    spec = COMMANDS[cmd]
    if cmd in ("save", "load") and "path" in msg:
        raise CommandError(
            f"{cmd!r}: models are saved and loaded by name in the models folder: send "
            '"name" (e.g. "my-model.npz"), not "path"'
        )
    extra = sorted(set(msg) - set(spec) - {"cmd", "id"}, key=repr)
    if extra:
        raise CommandError(f"{cmd!r} takes no field {', '.join(map(_show, extra[:5]))}")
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
                f"not {_show(value)}"
            )
    elif cmd == "autopilot":
        if not isinstance(msg["on"], bool):
            raise CommandError(f"'autopilot': on must be true or false, not {_show(msg['on'])}")
        args["on"] = msg["on"]
        if msg.get("env") is not None:
            args["env"] = _choice(cmd, "env", msg["env"], ENVIRONMENTS)
    elif cmd == "save":
        if msg.get("name") is not None:
            args["name"] = _model_name(cmd, msg["name"])
        overwrite = msg.get("overwrite", False)
        if not isinstance(overwrite, bool):
            raise CommandError(f"'save': overwrite must be true or false, not {_show(overwrite)}")
        args["overwrite"] = overwrite
    elif cmd == "load":
        args["name"] = _model_name(cmd, msg["name"])
    elif cmd == "learner":
        args["name"] = _choice(cmd, "name", msg["name"], NAMES)
    return Command(cmd, args, ident)
