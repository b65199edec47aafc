"""The named scenes of the MuJoCo world (docs/design.md §2): ``"hidden-carry"`` keeps the
carried ball off the cells that mean "ball at POS1", and is otherwise the same task.

The cells of "green at POS1" are measured here by staging (the ball at rest at POS1, the
arm away), and the carry is measured by stepping the world through it: the hand closes on
the ball at POS1, then the arm carries it to POS2 (and to POS5, POS6).
"""

from __future__ import annotations

import json
import subprocess
import sys
from functools import lru_cache

import numpy as np
import pytest

from aara.model import Params
from aara.perception import GREEN0, N_CELLS, Perception
from world_fixtures import shared_world

ALPHA = Params.paper().alpha
#: A cell the resting ball covers at least this much is one of "the ball at POS1"'s cells
#: (a tenth: the cells >= alpha and their neighbours the ball reaches into).
TOUCHED = 0.1


@lru_cache(maxsize=1)
def hidden_world():
    from aara.world.mujoco_world import MujocoTabletop

    return MujocoTabletop(scene="hidden-carry")


def green(obs) -> np.ndarray:
    return Perception()(obs)[GREEN0 : GREEN0 + N_CELLS]


def settled(world, **stage) -> np.ndarray:
    world.stage(**stage)
    for _ in range(5):
        obs = world.advance()
    return green(obs)


def pos1_cells(world) -> set[int]:
    """The green cells the ball at rest at POS1 touches, with the arm away (at POS5, POS2)."""
    cells: set[int] = set()
    for arm in ("POS5", "POS2"):
        g = settled(world, arm=arm, hand="open", balls={"green": "POS1"})
        cells |= set(np.flatnonzero(g >= TOUCHED).tolist())
    return cells


def carry(world, goal: str, steps: int = 20) -> list[np.ndarray]:
    """Grasp the green ball at POS1 and carry it to ``goal``: the green cells at each step."""
    world.stage(arm="POS1", hand="open", balls={"green": "POS1"})
    world.act({"hand": "closed"})
    for _ in range(10):
        world.advance()
    assert world.hand.holding == "green"
    world.act({"arm": goal})
    seen = [green(world.advance()) for _ in range(steps)]
    arm = world.scene().arm
    assert arm.settled and arm.target == goal
    assert world.hand.holding == "green"
    return seen


def test_default_scene_is_the_default_layout():
    from aara.world import mujoco_scene as ms

    assert ms.SCENES["default"] is ms.DEFAULT_LAYOUT
    assert ms.scene_name(ms.DEFAULT_LAYOUT) == "default"
    assert shared_world().scene_name == "default"
    assert hidden_world().scene_name == "hidden-carry"
    # the variant changes the hand's thumb only: same table, eye and postures
    hidden = ms.SCENES["hidden-carry"]
    assert hidden.hand != ms.DEFAULT_LAYOUT.hand
    assert ms.replace(hidden, hand=ms.DEFAULT_HAND) == ms.DEFAULT_LAYOUT


def test_pos1_cells_are_the_same_on_both_scenes():
    cells = pos1_cells(shared_world())
    assert {67, 68, 69, 80, 81} <= cells  # the abstract world's list: the cells >= alpha
    assert pos1_cells(hidden_world()) == cells


def test_default_carry_lights_a_pos1_cell():
    """The fault the variant removes (issue 14's M1): on the default scene the lifted
    ball lights g67, a cell of the ball at POS1, well above alpha."""
    world = shared_world()
    cells = sorted(pos1_cells(world))
    peak = np.max([g[cells] for g in carry(world, "POS2")], axis=0)
    assert peak.max() >= 2 * ALPHA
    assert cells[int(np.argmax(peak))] == 67


@pytest.mark.parametrize("goal", ["POS2", "POS5", "POS6"])
def test_hidden_carry_lights_no_pos1_cell(goal):
    world = hidden_world()
    cells = sorted(pos1_cells(world))
    seen = carry(world, goal)
    peak = max(float(g[cells].max()) for g in seen)
    assert peak < ALPHA, f"a POS1 cell at {peak:.2f} on the way to {goal}"
    # the ball is in view on the way (it is carried, not gone)
    assert max(float(g.max()) for g in seen) >= ALPHA


def test_held_ball_at_pos2_is_still_seen():
    """The release lesson is taught on the held-at-POS2 cells: they stay >= alpha."""
    default = settled(shared_world(), arm="POS2", hand="closed", holding="green")
    hidden = settled(hidden_world(), arm="POS2", hand="closed", holding="green")
    on = np.flatnonzero(default >= ALPHA)
    assert len(on) >= 2
    assert (hidden[on] >= ALPHA).all(), dict(
        zip(on.tolist(), hidden[on].round(2).tolist(), strict=True)
    )
    # and the carry ends on them
    assert (carry(hidden_world(), "POS2")[-1][on] >= ALPHA).all()


@pytest.mark.slow
def test_hidden_carry_passes_the_survey():
    from aara.survey.visibility import check, survey, unstaged

    staged = survey(world=hidden_world())
    assert [str(p) for p in check(staged)] == []
    assert unstaged(staged) == []


def test_bad_scene_is_refused():
    from aara.experiment.run import make_world, settings
    from aara.world import mujoco_scene as ms
    from aara.world.mujoco_world import MujocoTabletop

    with pytest.raises(ValueError, match=r"unknown scene 'nope'; expected one of"):
        ms.scene_layout("nope")
    with pytest.raises(ValueError, match="unknown scene"):
        MujocoTabletop(scene="nope")
    with pytest.raises(ValueError, match="not both"):
        MujocoTabletop(ms.SCENES["hidden-carry"], scene="default")
    with pytest.raises(ValueError, match="abstract world has only 'default'"):
        make_world("abstract", "hidden-carry")
    with pytest.raises(ValueError, match="unknown scene"):
        settings("mujoco", scene="nope")
    with pytest.raises(ValueError, match="abstract world"):
        settings("abstract", scene="hidden-carry")


def test_cli_refuses_a_bad_scene_in_one_line(tmp_path):
    for argv, what in (
        (["demo", "--scene", "nope"], "invalid choice: 'nope'"),
        (["demo", "--world", "abstract", "--scene", "hidden-carry"], "--world mujoco only"),
        (["run", "--world", "abstract", "--scene", "hidden-carry"], "--world mujoco only"),
    ):
        r = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from aara.cli import main; sys.exit(main())",
                *argv,
                "--out",
                str(tmp_path / "x"),
            ],
            capture_output=True,
            text=True,
            check=False,
        )
        assert r.returncode == 2
        last = r.stderr.strip().splitlines()[-1]
        assert what in last, r.stderr
        assert not (tmp_path / "x").exists()


def test_config_records_the_scene_and_resume_refuses_another(tmp_path):
    from aara.experiment.aggregate import _comparable, check_settings
    from aara.experiment.records import RunFolderError
    from aara.experiment.run import run_experiment, settings

    out = tmp_path / "run"
    run_experiment(out, seed=0, world="abstract", max_steps=30, figure=False)
    config = json.loads((out / "config.json").read_text())
    assert config["scene"] == "default"
    check_settings(out, config, _comparable(settings("abstract", max_steps=30)), "")
    other = {**_comparable(settings("abstract", max_steps=30)), "scene": "hidden-carry"}
    with pytest.raises(RunFolderError, match="another 'scene'"):
        check_settings(out, config, other, "")
    # a record made before there were scenes ran on the default scene
    del config["scene"]
    check_settings(out, config, _comparable(settings("abstract", max_steps=30)), "")
    with pytest.raises(RunFolderError, match="another 'scene'"):
        check_settings(out, config, other, "")


def test_fast_world_refuses_a_scene_variant():
    """The fast world's table was calibrated on the default scene: a variant is refused
    before anything runs, not recorded and silently ignored."""
    from aara.experiment.run import check_scene, settings

    with pytest.raises(ValueError, match="fast world has only 'default'"):
        check_scene("fast", "hidden-carry")
    with pytest.raises(ValueError, match="fast world has only 'default'"):
        settings(world="fast", scene="hidden-carry")
