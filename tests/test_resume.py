"""``aara run`` killed with ``kill -9`` and resumed gives what an uninterrupted run gives."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from aara.cli import main
from aara.experiment.records import STAMP_FIELDS, load_run, run_state

ARGS = ["--world", "abstract", "--protocol", "E1,E2"]
SRC = Path(__file__).parents[1] / "src"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """Seeds 0-2, never interrupted."""
    out = tmp_path_factory.mktemp("reference") / "seeds"
    assert main(["run", *ARGS, "--seeds", "0-2", "--jobs", "2", "--out", str(out)]) == 0
    return out


def _start(out: Path, seeds: str, jobs: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    cmd = [sys.executable, "-m", "aara.cli", "run", *ARGS, "--seeds", seeds]
    return subprocess.Popen(
        [*cmd, "--jobs", str(jobs), "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group, workers included
    )


def _states(out: Path, seeds: range) -> dict[int, object]:
    return {
        s: run_state(out / f"seed-{s}")
        for s in seeds
        if (out / f"seed-{s}" / "config.json").exists()
    }


def _wait(proc: subprocess.Popen, until, timeout: float = 600) -> None:
    end = time.monotonic() + timeout
    while not until():
        assert proc.poll() is None, f"aara run ended too early:\n{proc.stdout.read()}"
        assert time.monotonic() < end, "timed out"
        time.sleep(0.03)


def _summary(folder: Path) -> dict:
    s = json.loads((folder / "summary.json").read_text())
    for key in STAMP_FIELDS:
        s.pop(key)
    s["totals"].pop("wall_time_s")
    return s


def _steps(folder: Path) -> pa.Table:
    return pa.concat_tables(
        [pq.read_table(p) for p in sorted((folder / "steps").glob("part-*.parquet"))]
    )


def assert_same_seed(a: Path, b: Path) -> None:
    assert _summary(a) == _summary(b)
    assert _steps(a).equals(_steps(b))
    assert load_run(a).events == load_run(b).events
    ca, cb = (json.loads((f / "config.json").read_text()) for f in (a, b))
    ca.pop("argv"), cb.pop("argv")
    assert ca == cb
    with np.load(a / "model.npz") as ma, np.load(b / "model.npz") as mb:
        assert sorted(ma.files) == sorted(mb.files)
        for k in ma.files:
            assert np.array_equal(ma[k], mb[k]), k
    assert (a / "figure5.png").stat().st_size > 10_000


def _aggregate(out: Path) -> dict:
    agg = json.loads((out / "aggregate.json").read_text())
    agg.pop("wall_time_s")
    agg["metrics"].pop("wall_time_s")
    return agg


@pytest.mark.slow
def test_kill_9_of_the_process_group_then_resume(reference, tmp_path, capsys) -> None:
    out = tmp_path / "seeds"
    proc = _start(out, "0-2", jobs=2)
    try:  # one seed finished, another one live with a Parquet part written: mid-run
        _wait(
            proc,
            lambda: (
                any(st.finished for st in _states(out, range(3)).values())
                and any(
                    st.status == "running" and st.last_step is not None
                    for st in _states(out, range(3)).values()
                )
            ),
        )
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
    time.sleep(0.2)  # the OS lets go of the killed workers' locks
    states = _states(out, range(3))
    kept = sorted(s for s, st in states.items() if st.finished)
    cut = sorted(s for s, st in states.items() if not st.finished)
    assert kept and cut and not (out / "aggregate.json").exists()
    for s in cut:
        rec = load_run(out / f"seed-{s}")
        assert rec.status == "interrupted" and rec.summary.get("status", "running") == "running"
        if len(rec.steps):
            assert rec.describe() == f"interrupted at t = {int(rec.steps['t'].max())}"
            assert main(["plot", str(out / f"seed-{s}")]) == 0
            assert f"interrupted at t = {int(rec.steps['t'].max())}" in capsys.readouterr().err

    # without --resume: refused, nothing touched
    files = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    assert main(["run", *ARGS, "--seeds", "0-2", "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == files
    # resumed with other options: refused too
    assert main(["run", *ARGS, "--max-steps", "999", "--seeds", "0-2", "--out", str(out),
                 "--resume"]) == 2  # fmt: skip
    assert "was run with another 'max_steps'" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == files

    kept_files = {
        p: m for p, m in files.items() if p.is_file() and any(f"seed-{s}" in p.parts for s in kept)
    }
    assert main(["run", *ARGS, "--seeds", "0-2", "--jobs", "2", "--out", str(out), "--resume"]) == 0
    text = capsys.readouterr().out
    for s in kept:
        assert f"seed {s}: finished before, kept" in text
    # the finished seeds were kept as they were; the others were run again from scratch
    assert {p: p.stat().st_mtime_ns for p in kept_files} == kept_files
    for s in range(3):
        assert run_state(out / f"seed-{s}").status == "complete"
        assert_same_seed(out / f"seed-{s}", reference / f"seed-{s}")
    assert _aggregate(out) == _aggregate(reference)
    assert (out / "seeds.csv").read_text().splitlines()[0] == (
        (reference / "seeds.csv").read_text().splitlines()[0]
    )


@pytest.mark.slow
def test_a_killed_worker_is_interrupted_in_the_aggregate(reference, tmp_path, capsys) -> None:
    out = tmp_path / "seeds"
    proc = _start(out, "0-1", jobs=1)
    try:
        _wait(proc, lambda: (st := _states(out, range(1)).get(0)) is not None
              and st.status == "running" and st.last_step is not None)  # fmt: skip
        worker = run_state(out / "seed-0").writer["pid"]
        os.kill(worker, signal.SIGKILL)
        text, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 1
    n = int(load_run(out / "seed-0").steps["t"].max())
    agg = json.loads((out / "aggregate.json").read_text())
    assert agg["incomplete"] == {"0": f"interrupted at t = {n}", "1": "not run"}
    assert agg["seeds"] == [] and agg["failures"] == {}
    assert f"seed 0: interrupted at t = {n}" in text
    assert main(["run", *ARGS, "--seeds", "0-1", "--out", str(out), "--resume"]) == 0
    for s in range(2):
        assert_same_seed(out / f"seed-{s}", reference / f"seed-{s}")
    agg = json.loads((out / "aggregate.json").read_text())
    assert agg["seeds"] == [0, 1] and agg["incomplete"] == {}


@pytest.mark.slow
def test_ctrl_c_stops_every_seed_at_once_and_says_where(tmp_path) -> None:
    out = tmp_path / "seeds"
    proc = _start(out, "0-3", jobs=2)
    try:
        _wait(proc, lambda: any(st.last_step is not None for st in _states(out, range(4)).values()))
        os.killpg(proc.pid, signal.SIGINT)
        text, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130 and "interrupted; what was done so far" in text
    agg = json.loads((out / "aggregate.json").read_text())
    started = sorted(int(p.name.split("-")[1]) for p in out.glob("seed-*"))
    assert started and agg["seeds"] == [] and agg["failures"] == {}
    for s in range(4):
        if s in started:  # the loop itself recorded the interruption
            rec = load_run(out / f"seed-{s}")
            assert rec.status == "interrupted"
            # (no summary at all if Ctrl-C came before the run's first visit ended)
            assert rec.summary.get("status", "interrupted") == "interrupted"
            assert agg["incomplete"][str(s)] == rec.describe()
        else:  # the queued seeds were not started after Ctrl-C
            assert agg["incomplete"][str(s)] == "not run"


def test_resume_runs_a_finished_seed_again_when_its_records_are_damaged(
    reference, tmp_path, capsys
) -> None:
    import shutil

    out = tmp_path / "seeds"
    shutil.copytree(reference, out)
    events = out / "seed-1" / "events.jsonl"
    lines = events.read_text().splitlines(keepends=True)
    events.write_text(
        "".join(lines[:3]) + lines[3][: len(lines[3]) // 2] + "\n" + "".join(lines[4:])
    )
    assert run_state(out / "seed-1").finished and load_run(out / "seed-1").problems
    intact = {p: p.stat().st_mtime_ns for p in (out / "seed-0").rglob("*") if p.is_file()}

    assert main(["run", *ARGS, "--seeds", "0-2", "--jobs", "1", "--out", str(out), "--resume"]) == 0
    text = capsys.readouterr().out
    assert "seed 0: finished before, kept" in text and "seed 2: finished before, kept" in text
    assert "seed 1: finished before, kept" not in text
    assert f"{out / 'seed-1'}: finished, but its records are damaged (" in text
    assert "it is run again" in text
    assert {p: p.stat().st_mtime_ns for p in intact} == intact  # the intact seed untouched
    assert load_run(out / "seed-1").problems == []
    assert_same_seed(out / "seed-1", reference / "seed-1")
    assert _aggregate(out) == _aggregate(reference)
