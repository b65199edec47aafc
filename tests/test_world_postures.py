"""The arm's postures: stored joint targets meet their goals; the IK finds them again."""

from __future__ import annotations

import numpy as np
import pytest

from aara.world import postures
from aara.world.mujoco_scene import ARM_JOINTS
from world_fixtures import shared_world


@pytest.fixture(scope="module")
def model():
    return shared_world().model


def test_stored_targets_meet_their_goals(model):
    for name, r in postures.check(model).items():
        assert r.position_error_mm < 0.2, name
        assert r.normal_error_deg < 0.1, name
        assert r.fingers_error_deg is None or r.fingers_error_deg < 0.1, name


def test_stored_targets_are_within_the_joint_limits(model):
    for name, q in postures.TARGETS.items():
        for joint, v in zip(ARM_JOINTS, np.radians(q), strict=True):
            lo, hi = model.jnt_range[model.joint(joint).id]
            assert lo - 1e-6 <= v <= hi + 1e-6, (name, joint)


@pytest.mark.parametrize("name", list(postures.SEEDS))
def test_ik_regenerates_the_targets_from_the_seeds(model, name):
    goal = postures.posture_goals()[name]
    r = postures.solve(model, goal, postures.SEEDS[name], name)
    assert r.position_error_mm < 0.01 and r.normal_error_deg < 0.01
    assert not r.at_limit
    assert np.abs(np.array(r.joints_deg) - postures.TARGETS[name]).max() < 0.05


def test_ik_reports_an_unreachable_goal(model):
    far = postures.PostureGoal("grasp", (-0.9, 0.5, 0.3), (0.0, 0.0, -1.0))
    r = postures.solve(model, far, postures.SEEDS["POS1"])
    assert r.position_error_mm > 50


def test_the_postures_command_prints_targets_and_errors(capsys):
    assert postures.main([]) == 0
    out = capsys.readouterr().out
    assert '"POS1": (' in out and "LIFT1" in out and "mm" in out
