"""``aara sweep``: study files, the cumulative protocol, the table, and the sweep on Dask
(LocalClusters of spawned processes, dashboard off; the abstract world, tiny runs)."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

pytest.importorskip("distributed")

from aara.cli import main
from aara.experiment.compare import max_steps_for
from aara.experiment.protocol import Protocol
from aara.experiment.records import RunExistsError
from aara.experiment.scaling import interference, survival_curve
from aara.experiment.study import (
    StudyFileError,
    cumulative_protocol,
    max_steps_for_tasks,
    parse_study,
    visit_roles,
)
from aara.experiment.sweep import (
    COLUMNS,
    SweepError,
    _client,
    make_table,
    read_table,
    run_rows,
    sweep,
)

# Two tasks, two random orders of them, two seeds: 4 runs of at most 120 time-steps
TINY = """
name = "tiny"
seed = 3
world = "abstract"
tasks = ["E1", "E2"]
seeds = [0, 1]

[orders]
random = 2

[protocol]
max_trials = 2
leave_after = 1
max_steps = 120
"""


@pytest.fixture(scope="module")
def client():
    """One 2-worker LocalCluster for the module (starting one costs seconds)."""
    c, cluster = _client(2, None)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def reference(client, tmp_path_factory):
    """The tiny study swept on 2 workers: its folder."""
    out = tmp_path_factory.mktemp("ref") / "sweep"
    result = sweep(parse_study(TINY), out, client=client, progress=False, echo=lambda s: None)
    assert result["finished"] == 4 and not result["failed"]
    return out


# --------------------------------------------------------------------------- study files
@pytest.mark.parametrize(
    ("old", "new", "field", "reason"),
    [
        ('world = "abstract"\n', "", "world", "missing"),
        ('world = "abstract"', 'world = "abstract"\nworld2 = 1', "world2", "unknown field"),
        ('world = "abstract"', 'world = "moon"', "world", "unknown world 'moon'"),
        ('"E2"]', '"E9"]', "tasks[1]", "no such task"),
        ('"E2"]', '"E1"]', "tasks[1]", "another task of the pool"),
        ("seeds = [0, 1]\n", "", "seeds", "missing"),
        ("seeds = [0, 1]", "seeds = [0, 0]", "seeds", "twice"),
        ("seeds = [0, 1]", 'seeds = "9-3"', "seeds", "seeds must look like"),
        ("seeds = [0, 1]", "seeds = [-1]", "seeds[0]", "integer in 0.."),
        ("random = 2", "random = 3", "orders.random", "integer in 1..2"),  # 2 tasks: 2 orders
        ("random = 2", "random = 1\nwhat = 1", "orders.what", "unknown field"),
        ("max_trials = 2", "max_trials = 0", "protocol.max_trials", "integer in 1.."),
        ("leave_after = 1", "leave_after = 3", "protocol.leave_after", "integer in 1..2"),
        ("max_steps = 120", 'max_steps = "many"', "protocol.max_steps", "integer in 1.."),
    ],
)
def test_bad_study_files_name_the_field(old, new, field, reason):
    assert old in TINY
    with pytest.raises(StudyFileError) as err:
        parse_study(TINY.replace(old, new), "s.toml")
    assert err.value.file == "s.toml" and err.value.field == field, str(err.value)
    assert reason in err.value.reason
    assert str(err.value).startswith(f"s.toml: {field}: ")


def test_more_study_refusals():
    with pytest.raises(StudyFileError, match="not TOML"):
        parse_study("world = ", "s.toml")
    orders = TINY.replace("random = 2", 'list = [["E1", "E1"]]')
    with pytest.raises(StudyFileError, match=r"orders.list\[0\]: names a task twice"):
        parse_study(orders, "s.toml")
    orders = TINY.replace("random = 2", 'list = [["E1", "E3"]]')
    with pytest.raises(StudyFileError, match=r"orders.list\[0\]: 'E3' is not a task of the pool"):
        parse_study(orders, "s.toml")
    rules = TINY.replace("seeds = [0, 1]", 'seeds = [0]\nlearners = ["tamer"]\nrules = ["x"]')
    with pytest.raises(StudyFileError, match="rules: are the rules of learner 'aara'"):
        parse_study(rules, "s.toml")
    rules = TINY.replace("seeds = [0, 1]", 'seeds = [0]\nrules = ["cubic"]')
    with pytest.raises(StudyFileError, match=r"rules\[0\]: unknown rule 'cubic'"):
        parse_study(rules, "s.toml")
    with pytest.raises(StudyFileError, match="learners"):
        parse_study(
            TINY.replace(
                "seeds = [0, 1]",
                'seeds = [0]\nlearners = ["aara", "aara-multiplicative"]\n'
                'rules = ["threshold", "multiplicative"]',
            ),
            "s.toml",
        )
    with pytest.raises(StudyFileError, match=r"n_tasks: must be an integer in 1..2"):
        parse_study(TINY.replace("max_steps = 120", "max_steps = 120\nn_tasks = 3"), "s.toml")


def test_a_task_file_beside_the_study(tmp_path):
    from aara.tutor.taskfile import TASKS_DIR

    text = (TASKS_DIR / "E1.toml").read_text().replace('name = "E1"', 'name = "mine"')
    (tmp_path / "mine.toml").write_text(text)
    (tmp_path / "s.toml").write_text(TINY.replace('"E2"]', '"mine.toml"]'))
    from aara.experiment.study import load_study

    study = load_study(tmp_path / "s.toml")
    assert list(study.tasks) == ["E1", "mine"]
    (tmp_path / "mine.toml").write_text(text.replace("phases =", "phasez ="))
    with pytest.raises(StudyFileError, match=r"tasks\[1\]: .*mine.toml"):
        load_study(tmp_path / "s.toml")


def test_the_grid_and_its_ids():
    study = parse_study(
        TINY.replace(
            "seeds = [0, 1]",
            'seeds = "0-2"\nlearners = ["aara", "tamer"]\nrules = ["threshold", "multiplicative"]',
        ),
        "s.toml",
    )
    runs = study.runs()
    # 3 learners (aara x 2 rules, tamer) x 2 orders x 3 seeds
    assert len(runs) == 18
    assert {(r.learner, r.rule) for r in runs} == {
        ("aara", "threshold"),
        ("aara-multiplicative", "multiplicative"),
        ("tamer", ""),
    }
    assert sorted(study.orders) == [("E1", "E2"), ("E2", "E1")]
    assert len({r.run_id for r in runs}) == 18
    assert [r.index for r in runs] == list(range(18))
    again = parse_study(study.text, "elsewhere.toml").runs()
    assert [r.run_id for r in again] == [r.run_id for r in runs]  # stable, not by file
    other = parse_study(study.text.replace("max_trials = 2", "max_trials = 3"), "s.toml")
    assert not {r.run_id for r in other.runs()} & {r.run_id for r in runs}
    # N = 1: the two orders teach E1 or E2 alone; runs with the same inputs are made once
    one = parse_study(TINY.replace("max_steps = 120", "max_steps = 120\nn_tasks = [1, 2]"))
    assert len(one.runs()) == 2 * 2 + 2 * 2
    assert sorted({r.order for r in one.runs() if r.n_tasks == 1}) == [("E1",), ("E2",)]


def test_random_orders_come_from_the_study_seed():
    three = TINY.replace('tasks = ["E1", "E2"]', 'tasks = ["E1", "E2", "E3"]')
    a = parse_study(three.replace("random = 2", "random = 6"))
    b = parse_study(three.replace("random = 2", "random = 3"))
    c = parse_study(three.replace("random = 2", "random = 3").replace("seed = 3", "seed = 4"))
    assert len(set(a.orders)) == 6  # all of them, distinct
    assert a.orders[:3] == b.orders  # the first k of more are those of k
    assert c.orders != b.orders


# --------------------------------------------------------------------------- the protocol
def test_the_cumulative_protocol_for_three_tasks():
    p = cumulative_protocol(["E1", "E2", "E3"])
    assert [v.env for v in p.visits] == ["E1", "E2", "E1", "E3", "E1", "E2"]
    assert all(v.phase == "main" and v.leave_after == 4 and v.max_trials == 25 for v in p.visits)
    roles = visit_roles(["E3", "E1", "E2"])
    assert [(r.round, r.env, r.position, r.kind, r.later_tasks) for r in roles] == [
        (1, "E3", 1, "new", 0),
        (2, "E1", 2, "new", 0),
        (2, "E3", 1, "revisit", 1),
        (3, "E2", 3, "new", 0),
        (3, "E3", 1, "revisit", 2),
        (3, "E1", 2, "revisit", 1),
    ]
    assert len(cumulative_protocol([f"E{i}" for i in (1, 2, 3)]).visits) == 3 * 4 // 2
    with pytest.raises(ValueError, match="each task once"):
        cumulative_protocol(["E1", "E1"])
    with pytest.raises(ValueError, match="unknown environment"):
        cumulative_protocol(["E1", "E7"])


def test_the_cap_on_time_steps_is_compares_rule():
    p = Protocol.paper()
    assert max_steps_for_tasks(p) == max_steps_for(p)
    q = cumulative_protocol(["E2", "E3"], max_trials=7)
    assert max_steps_for_tasks(q) == max_steps_for(q)


# --------------------------------------------------------------------------- the table
def _summary(visits):
    return {
        "status": "complete",
        "visits": [
            {
                "env": env,
                "np_positive": pos,
                "np_negative": neg,
                "unteachable": unt,
                "trials": 4,
                "trials_reset": 0,
                "steps": 100,
                "learned": learned,
            }
            for env, pos, neg, unt, learned in visits
        ],
    }


def test_right_at_first_sight_and_lost():
    study = parse_study(TINY.replace("random = 2", 'list = [["E2", "E1"]]'))
    spec = study.runs()[0]
    rows = run_rows(
        spec,
        _summary(
            [
                ("E2", 0, 0, 0, True),  # no NP and learned: right at first sight
                ("E1", 0, 0, 1, True),  # an unteachable NP: not right at first sight
                # (the third visit, E2's revisit, not reached: the run hit its cap)
            ]
        ),
    )
    t = make_table(rows)
    assert list(t.columns) == list(COLUMNS)
    assert t["kind"].tolist() == ["new", "new", "revisit"]
    assert t["right_first"].tolist() == [True, False, pd.NA]
    assert t["reached"].tolist() == [True, True, False]
    assert t["lost"].isna().all()
    rows = run_rows(
        spec, _summary([("E2", 1, 0, 0, True), ("E1", 0, 0, 0, False), ("E2", 0, 2, 0, True)])
    )
    t = make_table(rows)
    assert t["right_first"].tolist() == [False, False, pd.NA]  # an NP; not learned
    assert t["lost"].tolist() == [pd.NA, pd.NA, True]
    assert t["np_total"].tolist() == [1, 0, 2]
    with pytest.raises(ValueError, match="visit 1 is E1, not E2"):
        run_rows(spec, _summary([("E1", 0, 0, 0, True)]))


def _table(runs):
    """A table from {run_id: (order, [lost on each revisit, in visit order])}."""
    study = parse_study(
        TINY.replace('tasks = ["E1", "E2"]', 'tasks = ["E1", "E2", "E3"]').replace(
            "random = 2", "random = 6"
        )
    )
    specs = {s.order: s for s in study.runs() if s.seed == 0}
    rows = []
    for order, lost in runs:
        spec = specs[order]
        roles = visit_roles(order)
        it = iter(lost)
        visits = [
            (r.env, 0, 0, 0, True) if r.kind == "new" else (r.env, 0, int(next(it)), 0, True)
            for r in roles
        ]
        rows.extend(run_rows(spec, _summary(visits)))
    return make_table(rows)


def test_survival_and_interference_count_what_they_say():
    # order E1, E2, E3; revisits: E1 (after E2), E1, E2 (after E3)
    table = _table(
        [(("E1", "E2", "E3"), [True, False, True]), (("E2", "E1", "E3"), [False, False, False])]
    )
    surv = survival_curve(table)
    # 6 learned tasks: E1/E2/E3 in each run. k=1: tasks with >= 1 revisit: run 1 E1 (lost),
    # E2 (lost); run 2 E2, E1 (kept) -> 2/4. k=2: run 1 E1 (lost), run 2 E2 (kept) -> 1/2
    assert surv[0]["mean"] == 1.0 and surv[0]["n"] == 6
    assert surv[1]["mean"] == 0.5 and surv[1]["n"] == 4
    assert surv[2]["mean"] == 0.5 and surv[2]["n"] == 2
    m = interference(table)
    assert m["E1"]["E2"] == {"n": 1, "p": 1.0}  # run 1 only teaches E1 before E2
    assert m["E1"]["E3"] == {"n": 2, "p": 0.0}
    assert m["E2"]["E3"] == {"n": 2, "p": 0.5}
    assert m["E2"]["E1"] == {"n": 1, "p": 0.0}
    assert "E3" not in m["E1"] or m["E3"] == {}


# --------------------------------------------------------------------------- on Dask
def test_the_table_has_the_documented_columns(reference):
    t = read_table(reference)
    assert list(t.columns) == list(COLUMNS)
    plan = json.loads((reference / "plan.json").read_text())
    assert [r["run_id"] for r in plan["runs"]] == list(dict.fromkeys(t["run_id"]))
    assert len(t) == 4 * 3  # 4 runs of N = 2: 3 visits each
    assert (reference / "study.toml").read_text() == TINY
    for rid in plan["runs"]:
        config = json.loads((reference / "runs" / rid["run_id"] / "config.json").read_text())
        assert config["seed"] == rid["seed"] and config["world"] == "abstract"
        assert [v["env"] for v in config["protocol"]["visits"]] == [
            rid["order"][0],
            rid["order"][1],
            rid["order"][0],
        ]
        assert config["max_steps"] == 120
    for name in (
        "scaling.json",
        "new_task_nps.png",
        "revisit_nps.png",
        "survival.png",
        "interference.png",
    ):
        assert (reference / name).is_file(), name


def test_same_table_with_one_and_two_workers(reference, tmp_path, capsys):
    (tmp_path / "tiny.toml").write_text(TINY)
    out = tmp_path / "one"
    assert main(["sweep", str(tmp_path / "tiny.toml"), "--workers", "1", "--out", str(out)]) == 0
    assert "4/4 runs finished" in capsys.readouterr().out
    pd.testing.assert_frame_equal(read_table(out), read_table(reference))


def test_a_killed_worker_is_retried_and_the_sweep_finishes(client, reference, tmp_path):
    marker = tmp_path / "died"
    result = sweep(
        parse_study(TINY),
        tmp_path / "s",
        client=client,
        progress=False,
        figures=False,
        echo=lambda s: None,
        _fault={"kind": "exit", "marker": str(marker), "after_s": 0.3},
    )
    assert marker.exists()  # a worker did die
    assert result["finished"] == 4 and not result["failed"] and not result["not_run"]
    pd.testing.assert_frame_equal(read_table(tmp_path / "s"), read_table(reference))


def test_a_failed_run_is_recorded_then_resume_makes_only_it(client, reference, tmp_path):
    out, marker = tmp_path / "s", tmp_path / "raised"
    fault = {"kind": "raise", "marker": str(marker)}
    result = sweep(
        parse_study(TINY),
        out,
        client=client,
        retries=0,
        progress=False,
        figures=False,
        echo=lambda s: None,
        _fault=fault,
    )
    assert len(result["failed"]) == 1 and result["finished"] == 3
    (failed,) = result["failed"]
    assert "test hook" in result["failed"][failed]
    assert set(read_table(out)["run_id"]) == set(read_table(reference)["run_id"]) - {failed}
    lines: list[str] = []
    again = sweep(
        parse_study(TINY),
        out,
        client=client,
        resume=True,
        progress=False,
        figures=False,
        echo=lines.append,
    )
    assert "3 finished before and kept, 1 to make" in lines[0]
    assert sorted(again["kept"]) == sorted(set(result["kept"]) | set(result["run_wall_time_s"]))
    assert again["finished"] == 4 and not again["failed"]
    pd.testing.assert_frame_equal(read_table(out), read_table(reference))

    # and a raise with retries left is retried at once
    out2, marker2 = tmp_path / "s2", tmp_path / "raised2"
    r2 = sweep(
        parse_study(TINY),
        out2,
        client=client,
        retries=1,
        progress=False,
        figures=False,
        echo=lambda s: None,
        _fault={"kind": "raise", "marker": str(marker2)},
    )
    assert marker2.exists() and r2["finished"] == 4 and not r2["failed"]


def test_resume_after_the_sweep_was_killed_makes_only_what_is_missing(client, reference, tmp_path):
    out = tmp_path / "s"
    shutil.copytree(reference, out)
    runs = sorted((out / "runs").iterdir())
    gone, half = runs[0], runs[1]
    shutil.rmtree(gone)
    # a run killed midway: its last summary still says "running" and no process holds it
    summary = json.loads((half / "summary.json").read_text())
    summary["status"] = "running"
    (half / "summary.json").write_text(json.dumps(summary))
    kept = {r.name: (r / "summary.json").stat().st_mtime_ns for r in runs[2:]}
    with pytest.raises(RunExistsError, match="--resume"):
        sweep(
            parse_study(TINY),
            out,
            client=client,
            progress=False,
            figures=False,
            echo=lambda s: None,
        )
    result = sweep(
        parse_study(TINY),
        out,
        client=client,
        resume=True,
        progress=False,
        figures=False,
        echo=lambda s: None,
    )
    assert sorted(result["kept"]) == sorted(kept)
    assert sorted(result["run_wall_time_s"]) == sorted(r.name for r in runs)
    for name, mtime in kept.items():  # untouched
        assert (out / "runs" / name / "summary.json").stat().st_mtime_ns == mtime
    assert json.loads((half / "summary.json").read_text())["status"] == "max_steps"
    pd.testing.assert_frame_equal(read_table(out), read_table(reference))


def test_resume_refuses_another_studys_folder(reference, tmp_path):
    out = tmp_path / "s"
    shutil.copytree(reference, out)
    with pytest.raises(SweepError, match="study 'tiny', not 'other'"):
        sweep(parse_study(TINY.replace('name = "tiny"', 'name = "other"')), out, resume=True)
    with pytest.raises(SweepError, match="not of this study's grid"):
        sweep(parse_study(TINY.replace("seeds = [0, 1]", "seeds = [0]")), out, resume=True)
    (out / "stray.txt").write_text("x")
    from aara.experiment.records import NotARunFolderError

    with pytest.raises(NotARunFolderError, match=r"stray\.txt"):
        sweep(parse_study(TINY), out, resume=True)


def test_the_cli_refuses_a_bad_study_in_one_line(tmp_path, capsys):
    (tmp_path / "bad.toml").write_text(TINY.replace('world = "abstract"', 'world = "moon"'))
    assert main(["sweep", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.toml: world: unknown world 'moon'" in err
    assert not (tmp_path / "o").exists()
    assert (
        main(["sweep", str(tmp_path / "bad.toml"), "--scheduler", "tcp://x:1", "--workers", "3"])
        == 2
    )
    assert "--workers" in capsys.readouterr().err


def _header_runs(path) -> int:
    """The number of runs a shipped study's header comment says it makes."""
    import re

    header = "".join(line for line in path.read_text().splitlines(True) if line.startswith("#"))
    found = re.findall(r"(\d+) runs\b", header)
    assert len(found) == 1, f"{path.name}: its header should say how many runs, once"
    return int(found[0])


def test_the_shipped_studies_read_and_make_the_runs_they_say():
    from aara.experiment.study import DEFAULT_STUDY, STUDIES, load_study, study_path
    from aara.tutor.taskfile import FAMILY

    assert STUDIES == ("default", "paper-tasks", "baselines")
    assert study_path("default") == DEFAULT_STUDY
    studies = {name: load_study(study_path(name)) for name in STUDIES}
    for name, study in studies.items():
        assert study.name == name
        assert len(study.runs()) == _header_runs(study_path(name)), name
    default, paper, base = studies["default"], studies["paper-tasks"], studies["baselines"]
    assert default.worlds == ("fast",) and default.calibration == "family"
    assert set(default.tasks) == set(FAMILY) and len(FAMILY) == 12
    assert {r.n_tasks for r in default.runs()} == {12}
    assert {r.learner for r in default.runs()} == {"aara", "aara-multiplicative"}
    assert sum(r.learner == "aara" for r in default.runs()) >= 20  # per rule
    assert (default.max_trials, default.leave_after) == ((25,), (4,))
    assert paper.worlds == ("abstract",) and paper.calibration is None
    assert set(paper.tasks) == {"E1", "E2", "E3"} and len(paper.runs()) == 60
    # the baselines: the same family, table and protocol; its orders and seeds are the
    # first of the default study's, so its AARA runs are the default study's runs
    assert (base.worlds, base.calibration, base.tasks.keys()) == (
        default.worlds,
        default.calibration,
        default.tasks.keys(),
    )
    assert set(base.learners) == {"aara", "ultrastable", "accumulator", "tamer"}
    assert base.rules == ("threshold", "multiplicative")
    assert set(base.orders) <= set(default.orders) and set(base.seeds) <= set(default.seeds)
    aara = {r.run_id for r in base.runs() if r.rule}
    assert aara and aara <= {r.run_id for r in default.runs()}


def test_a_study_without_calibration_keeps_its_run_ids():
    """The run ids the shipped studies had before studies could name a table (computed
    then): the paper's tasks (the former default study) and the family on the fast world
    with its own table (the former family study)."""
    import hashlib

    from aara.experiment.study import load_study, study_path

    def ids(study):
        out = [r.run_id for r in study.runs()]
        return len(out), out[0], out[-1], hashlib.sha256("\n".join(out).encode()).hexdigest()[:16]

    paper = load_study(study_path("paper-tasks"))
    assert ids(paper) == (
        60,
        "aara-N3-s0-6e412f9175f0",
        "aara-multiplicative-N3-s4-39c3eea45302",
        "ecc16c172d4e53f6",
    )
    text = study_path("default").read_text()
    old_family = (
        text.replace('calibration = "family"\n', "")
        .replace("random = 10 ", "random = 3 ")
        .replace('name = "default"', 'name = "family"')
    )
    assert old_family != text and "calibration" not in old_family.split("[orders]")[0]
    assert ids(parse_study(old_family)) == (
        12,
        "aara-N12-s0-554bbc0439be",
        "aara-multiplicative-N12-s1-36dd4e57a778",
        "bf721946fccb5aa2",
    )


def test_the_slurm_cluster_of_the_docs_builds_its_job_script():
    import signal

    handler = signal.getsignal(signal.SIGINT)
    try:
        jobqueue = pytest.importorskip("dask_jobqueue")
    finally:  # its import makes SIGINT exit the process: keep the other tests' Ctrl-C
        signal.signal(signal.SIGINT, handler)
    cluster = jobqueue.SLURMCluster(
        cores=1,
        processes=1,
        memory="2GB",
        walltime="01:00:00",
        scheduler_options={"dashboard_address": None},
    )
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH" in script and "--nthreads 1" in script


def test_the_run_of_n_tasks_begins_with_the_run_of_fewer(tmp_path):
    """docs/scaling.md: one run of N tasks gives the figures of every N' <= N."""
    from aara.experiment.sweep import run_one

    study = parse_study(
        TINY.replace("random = 2", 'list = [["E2", "E1"]]')
        .replace("seeds = [0, 1]", "seeds = [5]")
        .replace("max_steps = 120", "max_steps = 400\nn_tasks = [1, 2]")
    )
    one, two = study.runs()
    assert (one.order, two.order) == (("E2",), ("E2", "E1"))
    rows = {r.n_tasks: run_rows(r, run_one(r, tmp_path / r.run_id)) for r in (one, two)}
    assert len(rows[2]) == 3
    counts = ("np_positive", "np_negative", "unteachable", "trials", "steps", "learned")
    assert [rows[1][0][k] for k in counts] == [rows[2][0][k] for k in counts]
    assert rows[2][1]["reached"]  # the longer run went on


def test_a_running_scheduler_by_its_address(client, reference, tmp_path):
    address = client.scheduler.address  # the module's LocalCluster, as any scheduler
    result = sweep(
        parse_study(TINY),
        tmp_path / "s",
        scheduler=address,
        progress=False,
        figures=False,
        echo=lambda s: None,
    )
    assert result["cluster"] == address and result["finished"] == 4
    pd.testing.assert_frame_equal(read_table(tmp_path / "s"), read_table(reference))
    with pytest.raises(ValueError, match="not both"):
        sweep(parse_study(TINY), tmp_path / "t", scheduler=address, client=client)


# --------------------------------------------------------------------------- calibration
# The fast world, one task, tiny runs
FAST = TINY.replace('world = "abstract"', 'world = "fast"\ncalibration = "family"')


def test_a_study_names_the_fast_worlds_table():
    from aara.world.calibration import file_digest, table_path

    study = parse_study(FAST, "s.toml")
    assert study.calibration == "family"
    runs = study.runs()
    digest = file_digest(table_path("family"))
    for r in runs:
        assert r.calibration == "family"
        assert r.settings["calibration"] == {"table": "family", "sha256": digest}
        assert r.inputs()["calibration"] == r.settings["calibration"]
    none = parse_study(FAST.replace('calibration = "family"\n', ""), "s.toml").runs()
    default = parse_study(FAST.replace('"family"', '"default"'), "s.toml").runs()
    assert all(r.calibration is None and "calibration" not in r.inputs() for r in none)
    assert all(r.settings["calibration"] is None for r in none)
    # a table is part of a run's inputs: each table (and none) gives other ids
    id_sets = [{r.run_id for r in rs} for rs in (runs, none, default)]
    assert all(len(s) == 4 for s in id_sets)
    assert not (id_sets[0] & id_sets[1] or id_sets[0] & id_sets[2] or id_sets[1] & id_sets[2])


def test_a_table_file_beside_the_study_and_its_contents_in_the_run_id(tmp_path):
    from aara.experiment.study import load_study
    from aara.world.calibration import table_path

    shutil.copyfile(table_path("family"), tmp_path / "mine.npz")
    (tmp_path / "s.toml").write_text(FAST.replace('"family"', '"mine.npz"'))
    study = load_study(tmp_path / "s.toml")
    assert study.calibration == str((tmp_path / "mine.npz").resolve())
    first = study.runs()
    assert first[0].settings["calibration"]["file"] == "mine.npz"
    # the same file name with other contents: other runs
    shutil.copyfile(table_path("default"), tmp_path / "mine.npz")
    again = load_study(tmp_path / "s.toml").runs()
    assert not {r.run_id for r in first} & {r.run_id for r in again}
    # the family's contents under another name: the same digest, yet another name
    assert (
        first[0].settings["calibration"]["sha256"]
        == parse_study(FAST).runs()[0].settings["calibration"]["sha256"]
    )


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (TINY.replace('world = "abstract"', 'world = "abstract"\ncalibration = "family"'),
         "is the fast world's table; world 'abstract' has none"),
        (FAST.replace('world = "fast"', 'world = ["fast", "mujoco"]'),
         "world 'mujoco' has none"),
        (FAST.replace('"family"', '"famly"'), "neither a shipped table (default, family) nor"),
        (FAST.replace('"family"', "3"), "must be a non-empty string"),
        (FAST.replace('"family"', '"s.toml"'), "not a calibration table"),
    ],
)  # fmt: skip
def test_bad_calibrations_are_refused_naming_the_field(tmp_path, text, reason):
    from aara.experiment.study import load_study

    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(StudyFileError) as err:
        load_study(tmp_path / "s.toml")
    assert err.value.field == "calibration" and reason in err.value.reason, str(err.value)
    assert str(err.value).startswith(f"{tmp_path / 's.toml'}: calibration: ")


def test_a_kept_run_of_another_table_is_refused(tmp_path):
    import dataclasses

    from aara.experiment.records import RunFolderError
    from aara.experiment.sweep import plan_sweep, run_one

    study = parse_study(
        FAST.replace("seeds = [0, 1]", "seeds = [0]").replace("random = 2", "random = 1")
    )
    (spec,) = study.runs()
    out = tmp_path / "s"
    run_one(spec, out / "runs" / spec.run_id)
    config = json.loads((out / "runs" / spec.run_id / "config.json").read_text())
    assert config["calibration"] == spec.settings["calibration"]
    assert config["world_info"]["versions"]["calibration"] == spec.settings["calibration"]["sha256"]
    assert plan_sweep(out, study, [spec], resume=True) == ([], [spec])
    # another table: other run ids, so the folder holds runs not of the grid
    other = parse_study(study.text.replace('"family"', '"default"'))
    with pytest.raises(SweepError, match="not of this study's grid"):
        sweep(other, out, resume=True, progress=False, echo=lambda s: None)
    # a run recorded with another table under the same id: its settings are checked
    config["calibration"]["sha256"] = "0" * 12
    (out / "runs" / spec.run_id / "config.json").write_text(json.dumps(config))
    with pytest.raises(RunFolderError, match="another 'calibration'"):
        plan_sweep(out, study, [spec], resume=True)
    # a worker whose table is not the one of the run id refuses to make the run
    stale = dataclasses.replace(
        spec, settings={**spec.settings, "calibration": {"table": "family", "sha256": "0" * 12}}
    )
    with pytest.raises(ValueError, match="this worker's calibration 'family'"):
        run_one(stale, tmp_path / "w")
    assert not (tmp_path / "w").exists()


def test_a_fast_study_with_the_family_table_end_to_end(client, tmp_path):
    study = parse_study(FAST.replace("seeds = [0, 1]", "seeds = [0]"))
    out = tmp_path / "s"
    result = sweep(study, out, client=client, progress=False, figures=False, echo=lambda s: None)
    assert result["finished"] == 2 and not result["failed"]
    table = read_table(out)
    assert set(table["world"]) == {"fast"} and len(table) == 2 * 3
    plan = json.loads((out / "plan.json").read_text())
    assert all(r["calibration"]["table"] == "family" for r in plan["runs"])
