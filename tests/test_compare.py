"""``aara compare``: every learner through the same protocol, tutor and world; the table,
the aggregate and the figure; refusals; ``--resume``.

One comparison (AARA and the ultrastable system, seeds 0 and 1, E1 then E2, at most 4
trials a visit, on the abstract world) is made once for the module; the tests read it,
copy it or make a smaller one beside it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aara.cli import main
from aara.experiment.compare import (
    COLUMNS,
    Configuration,
    _entries,
    axes_of,
    compare,
    configurations,
    format_compare,
    max_steps_for,
    parse_learners,
    parse_scenes,
    run_folder,
    shared_settings,
    summarize,
    visit_table,
)
from aara.experiment.explain import explain, format_report
from aara.experiment.figures import figure5
from aara.experiment.protocol import Protocol
from aara.experiment.records import load_run

LEARNERS = ["aara", "ultrastable"]
SEEDS = [0, 1]
ARGS = ["--world", "abstract", "--protocol", "E1,E2", "--max-trials", "4"]
PROTOCOL = Protocol.parse("E1,E2", max_trials=4, leave_after=4)


def run_compare(out: Path, learners: str, seeds: str, *extra: str) -> int:
    argv = ["compare", *ARGS, "--learners", learners, "--seeds", seeds, "--out", str(out)]
    return main([*argv, "--jobs", "2", *extra])


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("compare") / "cmp"
    assert run_compare(out, ",".join(LEARNERS), "0-1") == 0
    return out


def table(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "compare.parquet")


def rows_of(df: pd.DataFrame, learner: str, seed: int) -> pd.DataFrame:
    sel = df[(df["learner"] == learner) & (df["seed"] == seed)]
    return sel.reset_index(drop=True)


def test_the_table_has_a_row_per_learner_seed_and_visit(made: Path) -> None:
    df = table(made)
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == len(LEARNERS) * len(SEEDS) * len(PROTOCOL.visits)
    for learner in LEARNERS:
        for seed in SEEDS:
            folder = made / learner / f"seed{seed}"
            summary = json.loads((folder / "summary.json").read_text())
            config = json.loads((folder / "config.json").read_text())
            assert config["learner"] == learner and config["seed"] == seed
            assert config["max_steps"] == max_steps_for(PROTOCOL)
            rows = rows_of(df, learner, seed)
            assert rows["visit"].tolist() == [1, 2]
            assert rows["env"].tolist() == ["E1", "E2"]
            assert rows["occurrence"].tolist() == [1, 1]
            assert (rows["status"] == summary["status"]).all()
            for (_, row), v in zip(rows.iterrows(), summary["visits"], strict=True):
                assert row["reached"]
                for key in ("np_positive", "np_negative", "trials", "trials_reset", "steps"):
                    assert row[key] == v[key], (learner, seed, key)
                assert row["np_total"] == v["np_positive"] + v["np_negative"]
                assert bool(row["learned"]) == bool(v["learned"])
    # the two learners were taught differently: the table tells them apart
    assert not rows_of(df, "aara", 0)["np_total"].equals(rows_of(df, "ultrastable", 0)["np_total"])


def test_the_aggregate_is_the_table_summed_per_seed(made: Path) -> None:
    result = json.loads((made / "compare.json").read_text())
    df = table(made)
    assert list(result["learners"]) == LEARNERS
    assert result["seeds"] == SEEDS and result["world"] == "abstract"
    assert result["command"][:2] == ["aara", "compare"] and "--learners" in result["command"]
    assert result["max_steps"] == max_steps_for(PROTOCOL)
    assert result["failures"] == {} and result["incomplete"] == {}
    for learner, agg in result["learners"].items():
        assert agg["runs"] == len(SEEDS)
        first = [int(rows_of(df, learner, s)["np_total"].sum()) for s in SEEDS]  # all first
        assert [agg["per_seed"][str(s)]["np_first_visits"] for s in SEEDS] == first
        assert agg["np_first_visits"] == {
            "median": float(np.median(first)),
            "min": float(min(first)),
            "max": float(max(first)),
        }
        assert agg["np_later_visits"]["max"] == 0  # no environment came back
        learned = [int(rows_of(df, learner, s)["learned"].sum()) for s in SEEDS]
        assert [agg["per_seed"][str(s)]["tasks_learned"] for s in SEEDS] == learned
        walls = [agg["per_seed"][str(s)]["wall_time_s"] for s in SEEDS]
        assert all(w > 0 for w in walls)
    png = (made / "compare.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_the_same_seeds_give_the_same_table(made: Path, tmp_path: Path) -> None:
    """A separate comparison of AARA with seed 1 alone: the same rows."""
    out = tmp_path / "again"
    assert run_compare(out, "aara", "1") == 0
    again = table(out)
    assert len(again) == len(PROTOCOL.visits)
    pd.testing.assert_frame_equal(again, rows_of(table(made), "aara", 1))


def test_a_bad_learner_name_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    for bad, said in (("aara,nope", "unknown learner 'nope'"), ("aara,aara", "named twice")):
        assert run_compare(tmp_path / "x", bad, "0") == 2
        err = capsys.readouterr().err
        assert said in err and err.count("\n") == 1, err
    assert not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match="unknown learner"):
        parse_learners("tamer,AARA")


def snapshot(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")}


def test_an_existing_out_is_refused_before_anything_is_touched(
    made: Path, tmp_path: Path, capsys
) -> None:
    before = snapshot(made)
    assert run_compare(made, ",".join(LEARNERS), "0-1") == 2
    err = capsys.readouterr().err
    assert "already holds a comparison" in err and "--resume" in err and err.count("\n") == 1
    assert snapshot(made) == before
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert run_compare(other, "aara", "0", "--resume") == 2
    assert "not a comparison's folder" in capsys.readouterr().err
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


def test_resume_keeps_the_finished_runs(made: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    shutil.copytree(made, out)
    shutil.rmtree(out / "aara" / "seed1")  # as if cut short before it began
    kept = [out / n / f"seed{s}" / "summary.json" for n in LEARNERS for s in SEEDS]
    kept.remove(out / "aara" / "seed1" / "summary.json")
    stamps = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in kept}
    capsys.readouterr()
    # other settings are refused, naming the one that differs
    assert run_compare(out, ",".join(LEARNERS), "0-1", "--resume", "--max-trials", "5") == 2
    assert "another 'protocol'" in capsys.readouterr().err
    assert run_compare(out, ",".join(LEARNERS), "0-1", "--resume") == 0
    said = capsys.readouterr().out
    assert said.count("finished before, kept") == 3 and "aara seed 1: complete" in said
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in kept} == stamps
    pd.testing.assert_frame_equal(table(out), table(made))
    result = json.loads((out / "compare.json").read_text())
    assert result["learners"]["aara"]["runs"] == 2


def test_overwrite_replaces_the_comparison_and_nothing_else(
    made: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "cmp"
    shutil.copytree(made, out)
    assert run_compare(out, "aara", "1", "--overwrite") == 0
    assert sorted(p.name for p in out.iterdir() if p.name != "writer.lock") == [
        "aara",
        "compare.json",
        "compare.parquet",
        "compare.png",
    ]
    assert [p.name for p in (out / "aara").iterdir()] == ["seed1"]  # the rest removed
    pd.testing.assert_frame_equal(table(out), rows_of(table(made), "aara", 1))
    # with a foreign entry it refuses, removing nothing
    (out / "notes.txt").write_text("mine")
    before = snapshot(out)
    capsys.readouterr()
    assert run_compare(out, "aara", "1", "--overwrite") == 2
    assert "not a comparison's folder" in capsys.readouterr().err
    assert snapshot(out) == before
    # and --overwrite with --resume is a usage error
    assert run_compare(out, "aara", "1", "--overwrite", "--resume") == 2
    assert "not allowed with argument --overwrite" in capsys.readouterr().err
    assert snapshot(out) == before


def test_a_baselines_run_is_drawn_and_explained_as_far_as_it_goes(made: Path, tmp_path) -> None:
    rec = load_run(made / "ultrastable" / "seed0")
    assert rec.steps["l_arm"].isna().all()  # Ashby's system has no lability
    fig = figure5(rec, tmp_path / "f.png")
    text = fig._suptitle.get_text()
    assert text.startswith("ultrastable on abstract") and "AARA on" not in text
    assert any("no lability" in t.get_text() for ax in fig.axes for t in ax.texts)
    report = explain(rec)
    assert report["learner"] == "ultrastable" and report["lambda_over_mu"] is None
    assert report["destructive"] == [] and len(report["not_computed"]) == 3
    assert report["nps"], "its NPs are listed"
    out = format_report(report)
    assert "not computed for it" in out and "λ/μ =" not in out
    aara = explain(load_run(made / "aara" / "seed0"))
    assert aara["lambda_over_mu"] == pytest.approx(1.0) and aara["not_computed"] == []


# --------------------------------------------------------------------------- the figures
def test_the_ablation_figures_are_the_tables(made: Path) -> None:
    """Total NPs, runs with no later-visit NP and trials per task, from the table."""
    result = json.loads((made / "compare.json").read_text())
    df = table(made)
    assert (df["scene"] == "default").all() and (df["tutor"] == "at-start").all()
    for learner, agg in result["learners"].items():
        assert agg["scene"] == "default"
        for s in SEEDS:
            rows, v = rows_of(df, learner, s), agg["per_seed"][str(s)]
            assert v["np_total"] == int(rows["np_total"].sum())
            assert v["np_total"] == v["np_first_visits"] + v["np_later_visits"]
            assert v["trials_first_visit"] == dict(
                zip(rows["env"], map(int, rows["trials"]), strict=True)
            )
            assert v["trials_per_task"] == pytest.approx(rows["trials"].mean())
        assert agg["zero_later_visits"] == {"count": 2, "of": 2}  # no environment came back
    text = format_compare(result)
    assert "no later NP" in text.splitlines()[0] and "trials/task" in text.splitlines()[0]
    assert "2/2" in text.splitlines()[1]


def _summary(visits: list[tuple[int, int, int, bool]]) -> dict:
    """A run's summary with visits of (NPs -, NPs +, trials, learned)."""
    vs = [
        {
            "np_negative": neg,
            "np_positive": pos,
            "unteachable": 0,
            "trials": trials,
            "trials_reset": 0,
            "steps": 100 * trials,
            "learned": learned,
        }
        for neg, pos, trials, learned in visits
    ]
    return {
        "status": "complete",
        "visits": vs,
        "totals": {"steps": sum(v["steps"] for v in vs), "wall_time_s": 1.0},
    }


def test_runs_with_no_later_np_and_trials_per_task_count_the_right_visits() -> None:
    protocol = Protocol.parse("E1,E2,E1", max_trials=9, leave_after=4)
    config = {"aara": Configuration("aara")}
    summaries = {
        ("aara", 0): _summary([(3, 1, 6, True), (1, 0, 5, True), (0, 0, 4, True)]),
        ("aara", 1): _summary([(2, 0, 5, True), (4, 2, 9, False), (2, 1, 5, True)]),
        ("aara", 2): _summary([(0, 0, 4, True), (0, 0, 4, True), (0, 0, 4, True)]),
    }
    df = visit_table(summaries, protocol, config, [0, 1, 2])
    agg = summarize(df, summaries, config, [0, 1, 2], protocol)["learners"]["aara"]
    assert agg["zero_later_visits"] == {"count": 2, "of": 3}  # seed 1's E1#2 had 3
    assert [agg["per_seed"][str(s)]["np_total"] for s in range(3)] == [5, 11, 0]
    assert [agg["per_seed"][str(s)]["np_later_visits"] for s in range(3)] == [0, 3, 0]
    # the first visits' trials only (E1#2 is not a task's first visit); a visit not
    # learned counts the trials it took
    assert [agg["per_seed"][str(s)]["trials_per_task"] for s in range(3)] == [5.5, 7.0, 4.0]
    assert agg["trials_per_task"] == {"median": 5.5, "min": 4.0, "max": 7.0}
    assert agg["trials_by_task"]["E2"] == {"median": 5.0, "min": 4.0, "max": 9.0}
    assert set(agg["trials_by_task"]) == {"E1", "E2"}  # the protocol's tasks
    assert agg["np_total"] == {"median": 5.0, "min": 0.0, "max": 11.0}


# --------------------------------------------------------------------------- scenes
def test_configurations_and_labels_with_scenes() -> None:
    one = configurations(["aara", "tamer"], ["at-start"])
    assert axes_of(one) == ("learner",) and [c.label(axes_of(one)) for c in one] == [
        "aara",
        "tamer",
    ]  # one scene: the layout of a comparison of learners, unchanged
    two = configurations(["aara"], ["at-start"], ["default", "hidden-carry"])
    assert two == [Configuration("aara"), Configuration("aara", "at-start", "hidden-carry")]
    assert axes_of(two) == ("learner", "scene")
    assert [c.label(axes_of(two)) for c in two] == ["aara/default", "aara/hidden-carry"]
    four = configurations(["aara"], ["at-start", "paper"], ["default", "hidden-carry"])
    axes = axes_of(four)
    assert axes == ("learner", "tutor", "scene")
    assert [c.label(axes) for c in four] == [
        "aara/at-start/default",
        "aara/at-start/hidden-carry",
        "aara/paper/default",
        "aara/paper/hidden-carry",
    ]
    shared = shared_settings(four, axes, world="mujoco", protocol=PROTOCOL, max_steps=10)
    assert [v["scene"] for v in shared.values()] == ["default", "hidden-carry"] * 2
    assert [v["tutor"]["preset"] for v in shared.values()] == ["at-start"] * 2 + ["paper"] * 2
    assert parse_scenes("hidden-carry, default") == ["hidden-carry", "default"]
    for bad, said in (
        ("", "expected scenes"),
        ("nope", "unknown scene 'nope'"),
        ("default,default", "named twice"),
    ):
        with pytest.raises(ValueError, match=said):
            parse_scenes(bad)


def test_the_runs_of_a_scene_axis_are_found_where_they_are_made(tmp_path: Path) -> None:
    configs = configurations(["aara"], ["at-start", "paper"], ["default", "hidden-carry"])
    axes = axes_of(configs)
    for c in configs:
        run_folder(tmp_path, c.label(axes), 3).mkdir(parents=True)
    assert (tmp_path / "aara" / "paper" / "hidden-carry" / "seed3").is_dir()
    runs, foreign = _entries(tmp_path)
    assert foreign == []
    assert sorted(runs) == sorted((c.label(axes), 3) for c in configs)
    (tmp_path / "aara" / "hidden-carry").mkdir()  # a scene with no preset above it
    (tmp_path / "aara" / "hidden-carry" / "seed0").mkdir()
    (tmp_path / "aara" / "paper" / "nope").mkdir()
    runs, foreign = _entries(tmp_path)
    assert ("aara/hidden-carry", 0) in runs and foreign == ["aara/paper/nope/"]


@pytest.mark.parametrize("world", ["abstract", "fast"])
def test_a_scene_off_the_mujoco_world_is_refused_before_anything_runs(
    tmp_path: Path, capsys, world: str
) -> None:
    out = tmp_path / "x"
    base = ["compare", "--world", world, "--protocol", "E1", "--seeds", "0", "--out", str(out)]
    for extra, flag in (
        (["--scene", "hidden-carry"], "--scene"),
        (["--scenes", "default,hidden-carry"], "--scenes"),
    ):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err
        assert f"argument {flag}: 'hidden-carry' is a scene of --world mujoco only" in err
        assert err.count("\n") == 1, err
    assert main([*base, "--scenes", "default,nope"]) == 2
    assert "unknown scene 'nope'" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match=f"the {world} world has only 'default'"):
        compare(out, ["aara"], [0], world=world, protocol=PROTOCOL, scenes=["hidden-carry"])
    assert not out.exists()
