"""Perception of the simulated scene: what the eye sees of the balls, the hand, the rest."""

from __future__ import annotations

import numpy as np
import pytest

from aara.perception import BLUE0, GREEN0, Perception
from aara.world.base import ARM_POSTURES
from world_fixtures import run_until, shared_world

ALPHA = 0.3  # the paper's α (the model's parameter; perception only gives fractions)
P = Perception()


@pytest.fixture(scope="module")
def world():
    return shared_world()


def active(p, lo, hi):
    return np.flatnonzero(p[lo:hi] >= ALPHA)


@pytest.mark.parametrize("arm", ["POS2", "POS5", "POS6"])
def test_the_green_ball_at_pos1_lights_green_cells_only(world, arm):
    p = P(world.stage(arm=arm, balls={"green": "POS1"}))
    assert len(active(p, GREEN0, BLUE0)) >= 3
    assert len(active(p, BLUE0, 390)) == 0


@pytest.mark.parametrize("arm", ARM_POSTURES)
@pytest.mark.parametrize("hand", ["open", "closed"])
def test_ramp_robot_and_table_give_no_colour(world, arm, hand):
    p = P(world.stage(arm=arm, hand=hand))
    assert p[GREEN0:].max() < 0.02


def test_nor_does_the_arm_on_its_way(world):
    world.stage(arm="POS5")
    for goal in ("POS1", "POS2", "POS6", "POS5"):
        world.act({"arm": goal})
        for _ in range(15):
            assert P(world.advance())[GREEN0:].max() < 0.02


def test_the_hand_over_the_ball_at_pos1_hides_part_of_it(world):
    away = P(world.stage(arm="POS5", balls={"green": "POS1"}))
    over = P(world.stage(arm="POS1", balls={"green": "POS1"}))
    n_away, n_over = len(active(away, GREEN0, BLUE0)), len(active(over, GREEN0, BLUE0))
    assert 0 < n_over < n_away
    assert set(active(over, GREEN0, BLUE0)) < set(active(away, GREEN0, BLUE0))


def test_the_same_cells_whether_staged_or_reached(world):
    staged = P(world.stage(arm="POS1", balls={"green": "POS1"}))
    world.reset(layout={"green": "POS1"})
    world.act({"arm": "POS1"})
    assert run_until(world, lambda s: s.arm.settled, 2.0)
    for _ in range(5):
        reached = P(world.advance())
    assert np.array_equal(np.flatnonzero(staged >= ALPHA), np.flatnonzero(reached >= ALPHA))


def test_the_closure_elements_come_on_only_when_the_hand_has_finished(world):
    # closing on nothing (arm away from the ball): p0, once still; never p1
    world.stage(arm="POS5", balls={"green": "POS1"})
    world.act({"hand": "closed"})
    seen = []
    for _ in range(20):
        obs = world.advance()
        p = P(obs)
        seen.append((p[0], p[1], world.scene().hand.state))
        if world.scene().hand.state == "moving":
            assert p[0] == p[1] == 0.0
    assert seen[-1][:2] == (1.0, 0.0) and seen[-1][2] == "closed"
    # closing around the ball at POS1: p1 once still; never p0
    world.stage(arm="POS1", balls={"green": "POS1"})
    world.act({"hand": "closed"})
    for _ in range(20):
        p = P(world.advance())
        assert p[0] == 0.0
    assert p[1] == 1.0 and world.scene().hand.holding == "green"
    # and opening: p1 stays on while the fingers are still on the ball, off once they
    # let go of it (the context of the opening does not change as it starts)
    world.act({"hand": "open"})
    p = P(world.advance())
    assert p[1] == 1.0 and world.scene().hand.holding == "green"
    for _ in range(10):
        p = P(world.advance())
        if world.scene().hand.holding is None:
            break
    assert world.scene().hand.holding is None and p[0] == p[1] == 0.0
    # opening from a hand closed on nothing: p0 stays on until the hand is open that far
    world.stage(arm="POS5", balls={"green": "POS1"})
    world.act({"hand": "closed"})
    for _ in range(20):
        p = P(world.advance())
    assert p[0] == 1.0
    world.act({"hand": "open"})
    trace = []
    for _ in range(15):
        obs = world.advance()
        trace.append((float(obs.hand.mean()), *P(obs)[:2]))
    assert all(p1 == 0.0 for _, _, p1 in trace)  # never "holding" on the way
    assert all(p0 == (1.0 if q >= P.release else 0.0) for q, p0, _ in trace)
    assert trace[-1][1] == 0.0
