"""The grid of the perceptual system as a parameter (docs/design.md §3): the paper's 16 x 12
by default (unchanged), finer grids on the MuJoCo world's 320 x 240 eye, refused where
the world cannot render them (the abstract and fast worlds) or the frame is not divided."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from aara.cli import main
from aara.experiment.loop import Loop
from aara.experiment.records import RunRecordError, load_run
from aara.experiment.run import MUJOCO_EYE, check_grid, make_world, run_experiment, settings
from aara.model import AARA
from aara.perception import (
    BLUE0,
    GREEN0,
    N_ELEMENTS,
    PAPER_GRID,
    Grid,
    Perception,
    cell_edges,
    cell_of,
    element_index,
    element_name,
)
from aara.world.abstract import AbstractTabletop
from aara.world.base import UNITS

GREEN_RGB = (30, 180, 40)
BLUE_RGB = (25, 60, 230)


def frame(h: int = 240, w: int = 320) -> np.ndarray:
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (150, 110, 80)  # the table's brown: neither hue
    return img


# --------------------------------------------------------------------------- the default
def test_the_default_is_the_papers_grid():
    per = Perception()
    assert per.grid == PAPER_GRID == Grid(16, 12)
    assert per.n_elements == N_ELEMENTS == 390 == PAPER_GRID.n_elements
    assert (PAPER_GRID.green0, PAPER_GRID.blue0) == (GREEN0, BLUE0) == (6, 198)
    assert str(PAPER_GRID) == "16x12" and PAPER_GRID.to_list() == [16, 12]


def test_the_default_grid_gives_todays_values_on_any_frame():
    """An explicit (16, 12) is the default, and both give the values worked out by hand:
    20 x 20 cells on 320 x 240, rounded cells (as before) on a frame 16 x 12 does not
    divide."""
    img = frame()
    img[0:10, 0:20] = GREEN_RGB  # half of cell (0, 0)
    img[0:5, 20:24] = BLUE_RGB  # 20 of cell (1, 0)'s 400 pixels
    a = Perception().from_arrays(img, [1.0], [0.0])
    b = Perception(grid=(16, 12)).from_arrays(img, [1.0], [0.0])
    assert np.array_equal(a, b)
    assert a.shape == (390,)
    assert np.flatnonzero(a).tolist() == [0, GREEN0, BLUE0 + 12]
    assert (a[GREEN0], a[BLUE0 + 12]) == (0.5, 20 / 400)
    # 100 x 170: rows of round(k * 100 / 12) px, columns of round(k * 170 / 16) px
    img = frame(100, 170)
    img[:, :] = GREEN_RGB
    img[0:8, 0:11] = (150, 110, 80)  # cell (0, 0) is rows 0..8, columns 0..11 (8 x 11 px)
    p = Perception().from_arrays(img)
    r, c = cell_edges(100, 170)
    assert (r[1], c[1]) == (8, 11)
    assert p[GREEN0] == 0.0 and p[GREEN0 + 1 : BLUE0].min() == 1.0


# --------------------------------------------------------------------------- finer grids
@pytest.mark.parametrize(
    ("grid", "n"), [((32, 24), 1542), ((64, 48), 6150), ((8, 6), 102), ((320, 240), 153606)]
)
def test_finer_grids_have_their_own_p(grid, n):
    per = Perception(grid=grid)
    assert per.n_elements == n == 6 + 2 * grid[0] * grid[1]
    p = per.from_arrays(frame())
    assert p.shape == (n,) and not p.any()


def test_32x24_fractions_of_a_painted_patch_by_hand():
    """A green 20 x 20 patch at rows 15..34, columns 25..44: 10 x 10 cells, so it covers
    half or a quarter of the cells around its middle one."""
    img = frame()
    img[15:35, 25:45] = GREEN_RGB
    per = Perception(grid=(32, 24))
    p = per.from_arrays(img)
    g0, rows = 6, 24
    # (col, row): pixels of the cell covered (of 100)
    expected = {
        (2, 1): 5 * 5, (3, 1): 10 * 5, (4, 1): 5 * 5,
        (2, 2): 5 * 10, (3, 2): 10 * 10, (4, 2): 5 * 10,
        (2, 3): 5 * 5, (3, 3): 10 * 5, (4, 3): 5 * 5,
    }  # fmt: skip
    want = np.zeros(1542)
    for (col, row), px in expected.items():
        want[g0 + col * rows + row] = px / 100
    assert np.array_equal(p, want)
    assert per.element_name(g0 + 3 * 24 + 2) == "g74"
    assert per.grid.cell_of(g0 + 3 * 24 + 2) == (3, 2)
    # the same patch in blue lands on the blue elements, 768 further on
    img[15:35, 25:45] = BLUE_RGB
    q = per.from_arrays(img)
    assert np.array_equal(q[6 + 768 :], want[6 : 6 + 768]) and not q[: 6 + 768].any()


@pytest.mark.parametrize("grid", [(32, 24), (64, 48)])
def test_a_ball_disc_counted_pixel_by_pixel(grid):
    """A disc (a ball as the eye sees it): each cell's element is the share of its pixels
    inside the disc, counted here one pixel at a time."""
    cols, rows = grid
    ch, cw = 240 // rows, 320 // cols
    img = frame()
    yy, xx = np.mgrid[0:240, 0:320]
    disc = (yy - 101.3) ** 2 + (xx - 167.8) ** 2 <= 13.5**2
    img[disc] = GREEN_RGB
    counts: dict[int, int] = {}
    for y, x in zip(*np.nonzero(disc), strict=True):
        cell = (x // cw) * rows + (y // ch)
        counts[cell] = counts.get(cell, 0) + 1
    p = Perception(grid=grid).from_arrays(img)
    got = {int(i) - 6: float(p[i]) for i in np.flatnonzero(p)}
    assert got == {c: n / (ch * cw) for c, n in counts.items()}
    assert 0 < min(got.values()) < max(got.values()) == 1.0  # whole cells and edges


def test_one_pixel_lights_its_cell_on_64x48():
    per = Perception(grid=(64, 48))
    for y, x in ((0, 0), (239, 319), (117, 42)):
        img = frame()
        img[y, x] = BLUE_RGB
        p = per.from_arrays(img)
        k = per.grid.blue0 + (x // 5) * 48 + y // 5
        assert np.flatnonzero(p).tolist() == [k]
        assert p[k] == 1 / 25
        assert per.grid.cell_of(k) == (x // 5, y // 5)


@pytest.mark.parametrize("grid", [PAPER_GRID, Grid(32, 24), Grid(64, 48), Grid(5, 3)])
def test_names_round_trip_on_every_grid(grid):
    n = grid.n_cells
    per = Perception(grid=grid)
    for i in range(grid.n_elements):
        assert element_index(element_name(i, grid), grid) == i
        assert per.element_index(per.element_name(i)) == i
    assert [element_name(i, grid) for i in (0, 5, 6, 5 + n, 6 + n, 5 + 2 * n)] == [
        "p0",
        "p5",
        "g0",
        f"g{n - 1}",
        "b0",
        f"b{n - 1}",
    ]
    with pytest.raises(ValueError, match="outside"):
        element_name(grid.n_elements, grid)
    for bad in (f"g{n}", f"b{n}", "p6", "x1", "g", "b-1"):
        with pytest.raises(ValueError, match="bad element name"):
            element_index(bad, grid)
    assert cell_of(6 + n - 1, grid) == (grid.cols - 1, grid.rows - 1)
    with pytest.raises(ValueError, match="not visual"):
        cell_of(5, grid)


def test_a_name_means_another_element_on_another_grid():
    assert element_index("b0") == 198
    assert element_index("b0", (32, 24)) == 6 + 768
    assert element_name(198, (32, 24)) == "g192"


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(
    "bad",
    [(0, 12), (16, 0), (-1, 12), (16.0, 12), (True, 12), (16,), (16, 12, 1), "16", None, (4097, 1)],
)
def test_bad_grids_are_refused(bad):
    with pytest.raises(ValueError, match="grid"):
        Perception(grid=bad)


@pytest.mark.parametrize("bad", ["32", "32x", "x24", "32x24x1", "axb", "-1x2", "3.5x2", "", "９x1"])
def test_bad_grid_strings_are_refused(bad):
    with pytest.raises(ValueError, match="grid"):
        Grid.parse(bad)


def test_grid_strings():
    assert Grid.parse("32x24") == Grid(32, 24) == Grid.of("32X24") == Grid.of([32, 24])


@pytest.mark.parametrize(("grid", "shape"), [((7, 5), (240, 320)), ((32, 24), (100, 170))])
def test_a_frame_the_grid_does_not_divide_is_refused_and_changes_nothing(grid, shape):
    per = Perception(grid=grid)
    with pytest.raises(ValueError, match=r"does not divide the \d+ x \d+ frame"):
        per.from_arrays(frame(*shape), [1.0], [0.0])  # closed on nothing: would latch p0
    # opening from there keeps p0 on only if the refused frame had latched it
    good = frame(240, 320) if grid == (32, 24) else frame(240, 315)
    assert per.from_arrays(good, [0.8], [-1.0])[0] == 0.0
    per.from_arrays(good, [1.0], [0.0])
    assert per.from_arrays(good, [0.8], [-1.0])[0] == 1.0  # (the check can fail)


def test_a_frame_smaller_than_the_grid_is_refused():
    with pytest.raises(ValueError, match="smaller than"):
        Perception(grid=(64, 48)).from_arrays(frame(24, 32))


# --------------------------------------------------------------------------- worlds
def test_the_mujoco_eye_is_the_one_named_in_run():
    from aara.world import mujoco_scene as ms

    assert {ms.scene_layout(s).eye_size for s in ms.SCENES} == {MUJOCO_EYE}


@pytest.mark.parametrize("world", ["abstract", "fast"])
def test_abstract_and_fast_refuse_a_finer_grid(world, tmp_path):
    assert check_grid(world, (16, 12)) == PAPER_GRID
    why = "paints each ball as whole cells" if world == "abstract" else "is a table of pixel counts"
    for grid in ((32, 24), "64x48", (8, 6)):
        with pytest.raises(ValueError, match=f"the {world} world {why}"):
            check_grid(world, grid)
        with pytest.raises(ValueError, match=why):
            settings(world, grid=grid)
        with pytest.raises(ValueError, match=why):
            make_world(world, grid=grid)
        with pytest.raises(ValueError, match=why):
            run_experiment(tmp_path / "r", world=world, grid=grid)
    assert not (tmp_path / "r").exists()


def test_the_mujoco_world_takes_grids_that_divide_its_eye(tmp_path):
    assert check_grid("mujoco", "32x24") == Grid(32, 24)
    assert check_grid("mujoco", (64, 48)) == Grid(64, 48)
    assert settings("mujoco", grid=(32, 24))["grid"] == [32, 24]
    assert settings("mujoco")["grid"] == [16, 12]
    for bad in ((7, 5), (30, 24), (32, 25)):
        with pytest.raises(ValueError, match="does not divide the 320 x 240 frame"):
            check_grid("mujoco", bad)
        with pytest.raises(ValueError, match="does not divide"):
            run_experiment(tmp_path / "r", world="mujoco", grid=bad)  # before any world
    assert not (tmp_path / "r").exists()


def test_the_loop_refuses_what_does_not_fit():
    world = AbstractTabletop()
    with pytest.raises(ValueError, match=r"abstract-tabletop can be perceived only with 16x12"):
        Loop(world, Perception(grid=(32, 24)), AARA(1542, UNITS, seed=0))
    with pytest.raises(ValueError, match="gives 1542 abstractions; the model reacts to 390"):
        Loop(world, Perception(grid=(32, 24)), AARA(390, UNITS, seed=0))
    Loop(world, Perception(), AARA(390, UNITS, seed=0))  # the paper's fits


def test_the_fast_world_is_refused_by_perception_too():
    from aara.world.fast import FastTabletop

    with pytest.raises(ValueError, match="perceived only with 16x12"):
        Perception(grid=(32, 24)).check_world(FastTabletop())


def test_the_gymnasium_env_takes_a_grid():
    from aara.envs import ICubTabletopEnv
    from world_fixtures import shared_world

    env = ICubTabletopEnv(world=shared_world(), grid=(32, 24))
    assert env.observation_space["abstractions"].shape == (1542,)
    obs, _ = env.reset(seed=0)
    assert obs["abstractions"].shape == (1542,) and env.observation_space.contains(obs)
    assert obs["abstractions"][6 : 6 + 768].max() > 0  # the green ball at POS1
    with pytest.raises(ValueError, match="does not divide the 320 x 240 frame"):
        ICubTabletopEnv(world=shared_world(), grid=(7, 5))
    with pytest.raises(ValueError, match="not both"):
        ICubTabletopEnv(world=shared_world(), perception=Perception(), grid=(32, 24))


def test_the_eye_picture_draws_a_finer_grid(tmp_path):
    from aara.survey.pictures import eye_figure

    img = frame()
    img[15:35, 25:45] = GREEN_RGB
    p = Perception(grid=(32, 24)).from_arrays(img)
    eye_figure(img, p, 0.3, "32x24", tmp_path / "eye.png", grid=(32, 24))
    assert (tmp_path / "eye.png").stat().st_size > 0
    with pytest.raises(ValueError, match="1542 elements, not the 390"):
        eye_figure(img, p, 0.3, "16x12", tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


# --------------------------------------------------------------------------- records
def _record(tmp_path: Path, **config) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"units": UNITS, **config}))
    return run


def test_a_record_without_a_grid_reads_as_16x12(tmp_path):
    rec = load_run(_record(tmp_path, n_abstractions=390))
    assert rec.grid == PAPER_GRID and rec.element_name(198) == "b0"


def test_a_record_names_elements_on_its_grid(tmp_path):
    rec = load_run(_record(tmp_path, n_abstractions=1542, grid=[32, 24]))
    assert rec.grid == Grid(32, 24) and rec.element_name(198) == "g192"


@pytest.mark.parametrize(
    ("grid", "match"),
    [([32, 24], "gives 1542 abstractions, but 'n_abstractions' is 390"), ([0, 1], "cols, rows"),
     ("32x24", "cols, rows"), ([32], "cols, rows")],
)  # fmt: skip
def test_a_record_with_a_bad_grid_is_refused(tmp_path, grid, match):
    with pytest.raises(RunRecordError, match=match):
        load_run(_record(tmp_path, n_abstractions=390, grid=grid))


# --------------------------------------------------------------------------- the CLI
def _cli(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["demo", "--grid", "32"], "argument --grid: grid must be COLSxROWS, e.g. 32x24"),
        (["run", "--grid", "0x12"], "argument --grid: grid: cols must be an integer"),
        (["compare", "--grid", "nope"], "argument --grid: grid must be COLSxROWS"),
        (["demo", "--grid", "7x5"], "argument --grid: grid 7x5 does not divide the 320 x 240"),
        (["demo", "--world", "abstract", "--grid", "32x24"], "the abstract world paints"),
        (["run", "--world", "fast", "--grid", "64x48"], "the fast world is a table"),
        (["compare", "--world", "abstract", "--grid", "32x24"], "the abstract world paints"),
    ],
)
def test_the_cli_refuses_a_bad_grid_in_one_line(tmp_path, argv, message):
    out = tmp_path / "out"
    rc, err = _cli([*argv, "--out", str(out)])
    assert rc == 2
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_the_cli_passes_the_grid_on(tmp_path, monkeypatch):
    import aara.experiment.run as run_mod
    from aara.experiment.records import RunFolderError

    seen: dict = {}

    def fake(out, seed=0, progress=False, overwrite=False, **kwargs):
        seen.update(kwargs)
        raise RunFolderError("stop here")  # a refusal: nothing is run

    monkeypatch.setattr(run_mod, "run_experiment", fake)
    rc, err = _cli(["demo", "--grid", "32x24", "--out", str(tmp_path / "d")])
    assert rc == 2 and "stop here" in err
    assert seen["grid"] == "32x24" and seen["world"] == "mujoco"
    seen.clear()
    _cli(["demo", "--out", str(tmp_path / "d")])
    assert seen["grid"] == "16x12"


# --------------------------------------------------------------------------- MuJoCo
@pytest.mark.slow
def test_a_short_mujoco_run_on_32x24_records_reloads_and_resumes(tmp_path):
    """A MuJoCo run of 100 time-steps perceived with 32 x 24 cells: P = 1542 in the
    record, the model and Figure 5; ``aara run --resume`` keeps it with the same grid and
    refuses another, changing nothing."""
    from aara.experiment.explain import explain, format_report
    from aara.learners.registry import load_learner

    out = tmp_path / "seeds"
    opts = ["--world", "mujoco", "--protocol", "E1", "--max-steps", "100", "--grid", "32x24"]
    rc, err = _cli(["demo", *opts, "--out", str(out / "seed-0")])
    assert rc == 0, err
    rec = load_run(out / "seed-0")
    assert rec.config["grid"] == [32, 24] and rec.config["n_abstractions"] == 1542
    assert rec.status == "max_steps" and len(rec.steps) == 100
    assert rec.grid == Grid(32, 24)
    p = rec.abstractions()
    assert p.shape == (100, 1542)
    assert p[:, 6 : 6 + 768].max() > 0  # the green ball at POS1 is seen
    assert load_learner(out / "seed-0" / "model.npz").n_abstractions == 1542
    assert (out / "seed-0" / "figure5.png").stat().st_size > 0
    report = explain(rec)
    assert report["grid"] == [32, 24]
    named = [k for s in report["situations"] for k in s["elements"]]
    assert named and max(named) < 1542
    assert rec.element_name(named[0]) in format_report(report)

    before = sorted((p.name, p.stat().st_mtime_ns) for p in (out / "seed-0").iterdir())
    run = ["run", *opts[:-2], "--seeds", "0", "--jobs", "1", "--out", str(out), "--grid"]
    rc, err = _cli([*run, "16x12", "--resume"])
    assert rc == 2 and "another 'grid' ([32, 24], not [16, 12])" in err, err
    assert not (out / "aggregate.json").exists()
    rc, err = _cli([*run, "32x24", "--resume"])
    assert rc == 0, err
    assert json.loads((out / "aggregate.json").read_text())["requested"] == [0]
    after = sorted((p.name, p.stat().st_mtime_ns) for p in (out / "seed-0").iterdir())
    assert after == before  # kept, not run again


@pytest.mark.parametrize("grid", [(32, 24), (64, 48), (8, 6), (320, 240), (1, 1)])
def test_whole_cell_sums_equal_the_indicator_products(grid):
    """A grid that divides the frame is counted by sums over whole cells; the counts are
    those of the paper grid's indicator matrices, applied to the same grid."""
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)  # ~a fifth of pixels each hue
    per = Perception(grid=grid)
    cols, rows = grid
    r, c = per.grid.edges(240, 320)
    R = np.zeros((rows, 240))
    C = np.zeros((320, cols))
    for i in range(rows):
        R[i, r[i] : r[i + 1]] = 1
    for j in range(cols):
        C[c[j] : c[j + 1], j] = 1
    green, blue = per.masks(img)
    area = (240 // rows) * (320 // cols)
    g, b = per.visual(img)
    assert np.array_equal(g, ((R @ green @ C) / area).T.ravel())
    assert np.array_equal(b, ((R @ blue @ C) / area).T.ravel())
    assert g.any() and b.any()
    if area > 1 and per.grid.n_cells > 2:
        assert len(np.unique(g)) > 2  # fractions, not only empty and full cells
