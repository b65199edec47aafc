"""What the page of ``aara teach`` shows of a session: its state as JSON-ready data, and
the eye and scene images as JPEG. It reads the session; it changes nothing."""

from __future__ import annotations

import io
import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from aara.tutor.situations import classify

if TYPE_CHECKING:  # pragma: no cover - typing only
    from aara.teach.session import TeachSession


def page_state(self: TeachSession) -> dict[str, Any]:
    """Everything the page shows of ``self`` (a session), as JSON-ready data.

    Nothing of it is needed to teach: a person sees the table; the model's side is shown
    to explain it.
    """
    scene = self._scene
    sit = classify(self.env, scene)
    p = self.abstractions_now()
    nz = np.flatnonzero(p)
    pending = {**self._pending, **self.human.queued}
    units = {}
    for name, states in self.model.units.items():
        state, index, lability, activations, _ = self.loop._probe(name)
        hist = self._history[name]
        units[name] = {
            "states": list(states),
            "state": state,
            "index": index,
            "lability": finite(lability, 5),  # None: the learner has no lability
            "activations": [finite(a, 4) for a in activations],
            "target": scene.target(name),
            "moving": not scene.arm.settled if name == "arm" else scene.hand.state == "moving",
            "appropriate": sit.appropriate(name),
            "pending": pending.get(name),
            "history": {
                "t": [h[0] for h in hist],
                "index": [h[1] for h in hist],
                "lability": [h[2] for h in hist],
            },
        }
    return {
        "t": self.loop.t,
        "time": round(scene.time, 2),
        "paused": self.paused,
        "speed": "max" if self.speed is None else self.speed,
        "autopilot": self.autopilot,
        "env": self.env,
        "situation": sit.name,
        "visit": self.book.index,
        "trial": self.loop.context.get("trial"),
        "units": units,
        "elements": {
            "n": int(p.size),
            "idx": nz.tolist(),
            "val": [round(v, 3) for v in p[nz].tolist()],
            "alpha": getattr(self.model.params, "alpha", None),  # None: not AARA
            "associated": sorted(self.loop.associated),
        },
        "nps": list(self._recent),
        "np_counts": dict(self._counts),
        "scene": {
            "balls": {
                b: {
                    "where": s.where,
                    # None: the world cannot tell (a real table, aara.world.base.UNKNOWN)
                    "position": [round(x, 4) if math.isfinite(x) else None for x in s.position],
                }
                for b, s in scene.balls.items()
            },
            "arm": asdict(scene.arm),
            "hand": asdict(scene.hand),
            "still": scene.still,
        },
        "model": {
            "t": self.model.t,
            "seed": self.model.seed,
            "learner": self.learner,
            "rule": getattr(self.model.params, "rule", None),  # None: not AARA
        },
        "run": str(self.folder),
        "world": self.world.info.name,
        "saved": self.saved[-5:],
        "error": self.error,
        # a real table (aara.world.yarp): the ball actions the person is asked to make
        **({"by_hand": list(self.world.by_hand)} if hasattr(self.world, "by_hand") else {}),
    }


def eye_jpeg(self: TeachSession) -> bytes:
    """The right eye's image now, as JPEG."""
    return _jpeg(self.world.observe().image)


def scene_jpeg(self: TeachSession) -> bytes | None:
    """The scene view for people now, as JPEG (None: the world has none)."""
    try:
        return _jpeg(self.world.render(), quality=80)
    except NotImplementedError:
        return None


def _jpeg(image: np.ndarray, quality: int = 85) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(
        buf, format="JPEG", quality=quality
    )
    return buf.getvalue()


def finite(x: float, digits: int) -> float | None:
    """``x`` rounded, or None where it is not a finite number (JSON has no NaN)."""
    x = float(x)
    return round(x, digits) if np.isfinite(x) else None
