"""Shared helpers for the simulated world's tests: one compiled world per test process.

Compiling the scene takes about a second, so the tests share one
:class:`~aara.world.mujoco_world.MujocoTabletop`; every test starts by ``reset`` or
``stage``, which restore the whole state.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from aara.world.base import DT


@lru_cache(maxsize=1)
def shared_world():
    """The process-wide world (created on first use)."""
    from aara.world.mujoco_world import MujocoTabletop

    return MujocoTabletop()


def run_until(world, predicate, seconds: float) -> float | None:
    """Advance until ``predicate(world.scene())``; the robot time it took, or None."""
    for k in range(1, round(seconds / DT) + 1):
        world.advance()
        if predicate(world.scene()):
            return k * DT
    return None


def run_for(world, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        world.advance()


def ball_contacts(world, ball: str) -> list[str]:
    """Names of the geoms the ball touches now."""
    m, d = world.model, world.data
    bid = m.body(f"ball_{ball}").id
    names = []
    for c in d.contact[: d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if m.geom_bodyid[g1] == bid:
            names.append(m.geom(g2).name)
        elif m.geom_bodyid[g2] == bid:
            names.append(m.geom(g1).name)
    return names


def distance(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a, float) - np.asarray(b, float)))
