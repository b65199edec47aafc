"""``aara teach``: teach the simulated iCub yourself, in the browser.

- :mod:`aara.teach.session`: the simulation (world → perception → model → world, the
  record), driven by validated commands (:mod:`aara.teach.commands`), taught by the
  person (:mod:`aara.teach.human`) or the autopilot; :mod:`aara.teach.runner` runs it in
  one thread at robot speed. Independent of the web.
- :mod:`aara.teach.server`: the FastAPI app (the page, ``/ws``, ``/api/...``) and the
  ``aara teach`` command line.
- :mod:`aara.teach.screenshot`: drives the page in headless Chromium (the README's
  screenshot, and the browser test).

The web parts need the ``teach`` extra: ``pip install "aara[teach]"``.
"""

from aara.teach.commands import Command, CommandError, parse_command
from aara.teach.human import HumanTutor
from aara.teach.runner import SessionRunner
from aara.teach.session import TeachSession

__all__ = [
    "Command",
    "CommandError",
    "HumanTutor",
    "SessionRunner",
    "TeachSession",
    "parse_command",
]
