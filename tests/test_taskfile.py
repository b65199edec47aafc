"""Tasks as files (aara.tutor.taskfile): the shipped E1-E3 are today's tables, a custom
file runs end to end, and every kind of mistake is refused with its line and reason."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from aara.cli import main
from aara.tutor import situations
from aara.tutor.taskfile import (
    SHIPPED,
    TASKS_DIR,
    TaskFileError,
    load_task,
    load_tasks,
    parse_task,
    table_from_data,
    table_to_data,
)
from test_tutor_table import N_SCENES, frozen_classify, scenes

E1_TEXT = (TASKS_DIR / "E1.toml").read_text(encoding="utf-8")


def _line_of(text: str, snippet: str) -> int:
    """The 1-based line of the one line of ``text`` that holds ``snippet``."""
    hits = [i for i, line in enumerate(text.splitlines(), 1) if snippet in line]
    assert len(hits) == 1, (snippet, hits)
    return hits[0]


def _edit(old: str, new: str, text: str = E1_TEXT) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


# --------------------------------------------------------------------------- the shipped files
@pytest.mark.parametrize("env", SHIPPED)
def test_a_shipped_file_classifies_as_the_hand_written_table(env: str) -> None:
    """Freshly read from its file: the same situation as the frozen classify, every scene."""
    table = load_task(env)
    assert situations.TABLES[env] == table
    n = 0
    for s in scenes():
        new, old = table.classify(s), frozen_classify(env, s)
        got = (new.env, new.name, new.arm, new.hand, new.phase, new.done, new.setup)
        assert got == (old.env, old.name, old.arm, old.hand, old.phase, old.done, old.setup)
        n += 1
    assert n == N_SCENES


@pytest.mark.parametrize("env", SHIPPED)
def test_a_table_goes_to_data_and_back(env: str) -> None:
    """table_to_data is what config.json records; it reads back to the same table, also
    after JSON and after pickling (seeds run in other processes)."""
    table = load_task(env)
    data = json.loads(json.dumps(table_to_data(table)))
    assert table_from_data(data) == table
    assert pickle.loads(pickle.dumps(table)) == table
    assert data["situation"][-1]["otherwise"] is True


def test_names_and_paths() -> None:
    assert list(load_tasks("E1, E3")) == ["E1", "E3"]
    assert load_task(TASKS_DIR / "E2.toml") == situations.TABLES["E2"]
    with pytest.raises(TaskFileError, match=r"^E9: no such task; the shipped tasks are E1"):
        load_task("E9")
    with pytest.raises(TaskFileError, match=r"cannot read the task file"):
        load_task("/nonexistent/t.toml")
    with pytest.raises(TaskFileError, match=r"another task is named 'E1'"):
        load_tasks(["E1", "E1"])


# --------------------------------------------------------------------------- mistakes
def _refused(text: str, line: int | None, reason: str) -> TaskFileError:
    with pytest.raises(TaskFileError) as info:
        parse_task(text, "bad.toml")
    err = info.value
    assert (err.file, err.line) == ("bad.toml", line), str(err)
    assert reason in err.reason, err.reason
    assert str(err).startswith(f"bad.toml:{line}: ")
    return err


def test_a_toml_syntax_error_names_its_line() -> None:
    text = _edit('phase = "green held"', 'phase = "green held')
    _refused(text, _line_of(text, 'phase = "green held'), "not TOML")


def test_an_unknown_key_names_its_line() -> None:
    text = _edit("done = true\n", "done = true\ndoen = false\n")
    _refused(
        text, _line_of(text, "doen"), "situation 3 ('green at POS3'), doen: unknown key 'doen'"
    )
    text = _edit('task = "', 'tsk = "x"\ntask = "')
    _refused(text, _line_of(text, "tsk"), "tsk: unknown key 'tsk'")


def test_an_unknown_place_names_its_line() -> None:
    text = _edit('green = ["POS3", "POS4"]', 'green = ["POS3", "POS9"]')
    _refused(
        text,
        _line_of(text, "POS9"),
        "when.at.green: unknown place 'POS9' for the green ball; expected one of",
    )
    text = _edit('green = "POS1"\nblue = "out"', 'green = "POS2"\nblue = "out"')
    _refused(text, _line_of(text, 'green = "POS2"'), "start.green: unknown place 'POS2'")
    text = _edit('at = { green = "held" }', 'at = { green = "hled" }')
    _refused(text, _line_of(text, "hled"), "situation 1 ('green held'), when.at.green")


def test_other_unknown_names_name_their_line() -> None:
    text = _edit('arm = "POS1", hand', 'arm = "POS3", hand')
    _refused(text, _line_of(text, '"POS3", hand'), "react.arm: unknown reaction 'POS3' of the arm")
    text = _edit('rule = "grasp"', 'rule = "juggle"')
    _refused(text, _line_of(text, "juggle"), "react.hand.rule: unknown rule 'juggle'")
    text = _edit('phase = "green at POS1"\n', 'phase = "green at POS9"\n')
    _refused(text, _line_of(text, "POS9"), "phase: unknown phase 'green at POS9'")
    text = _edit("not_at = { blue", 'hand_state = "ajar", not_at = { blue')
    _refused(text, _line_of(text, "ajar"), "setup 1, when.hand_state: unknown hand state 'ajar'")


def test_a_missing_reaction_for_a_judged_unit_names_its_line() -> None:
    rolling = 'name = "green rolling"\nwhen = { at = { green = "rolling" } }\n'
    text = _edit(
        rolling + 'react = { arm = "don\'t care", hand = "don\'t care" }',
        rolling + 'react = { arm = "don\'t care" }',
    )
    err = _refused(
        text,
        _line_of(text, 'react = { arm = "don\'t care" }'),
        "situation 2 ('green rolling'), react: no reaction for the hand, which the task "
        "judges (in 'green held', line",
    )
    assert 'write hand = "don\'t care"' in err.reason


def test_a_unit_no_situation_judges_may_be_left_out() -> None:
    """The arm alone judged: no situation needs to speak of the hand."""
    text = E1_TEXT
    for rule in ('{ rule = "release", at = "POS2" }', '{ rule = "grasp", at = "POS1" }'):
        text = _edit(f", hand = {rule}", "", text)
    text = text.replace(', hand = "don\'t care"', "")
    table = parse_task(text, "arm-only.toml")
    assert all("hand" not in row.react for row in table.rows)


def test_overlapping_situations_are_named_with_a_scene_both_match() -> None:
    text = _edit(
        'when = { at = { green = "POS1" }, hand_empty = true }', "when = { hand_empty = true }"
    )
    pos3 = _line_of(text, 'name = "green at POS3"') - 1  # its [[situation]] header
    err = _refused(
        text,
        _line_of(text, "when = { hand_empty = true }"),
        "situation 4 ('green at POS1, hand empty'), when: this situation and 'green at POS3' "
        f"(line {pos3}) can both match the same "
        "scene (green POS3, blue POS1, hand open empty, arm settled at POS1)",
    )
    assert "exclude each other" in err.reason


def test_the_otherwise_situation_is_one_and_every_other_matches_something() -> None:
    text = _edit(
        'name = "green rolling"\nwhen = { at = { green = "rolling" } }',
        'name = "green rolling"\notherwise = true',
    )
    _refused(text, _line_of(text, 'name = "green off the task"') - 1, "exactly one 'otherwise")
    text = _edit(
        'when = { at = { green = "rolling" } }',
        'when = { at = { green = "rolling" }, not_at = { green = "rolling" } }',
    )
    _refused(text, _line_of(text, 'not_at = { green = "rolling" }'), "matches no scene")
    text = _edit("otherwise = true\n", "")
    _refused(text, _line_of(text, 'name = "green off the task"') - 1, "needs either when")


def test_phase_or_reset_and_done() -> None:
    text = _edit("reset = true\n", "")
    _refused(text, _line_of(text, 'name = "green off the task"') - 1, "phase = NAME or reset")
    text = _edit('phase = "green down"\ndone = true', "reset = true\ndone = true")
    _refused(text, _line_of(text, "done = true"), "a situation that is done cannot be reset")
    text = _edit("done = true\n", "")
    first = next(i for i, ln in enumerate(text.splitlines(), 1) if ln == "[[situation]]")
    _refused(text, first, "no situation is done: a trial could never end")


# --------------------------------------------------------------------------- the command line
def _mine(tmp_path: Path, name: str = "mine", task: str | None = None) -> Path:
    text = _edit('name = "E1"', f'name = "{name}"')
    if task is not None:
        text = _edit('task = "move the green ball from POS1 to POS3"', f'task = "{task}"', text)
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_custom_task_runs_end_to_end(tmp_path: Path, capsys) -> None:
    """E1 under another name teaches exactly as E1 does; its record holds it whole."""
    common = ["--world", "abstract", "--max-trials", "2", "--seed", "3"]
    mine = _mine(tmp_path)
    rc = main(
        ["demo", *common, "--tasks", str(mine), "--protocol", "mine", "--out", str(tmp_path / "m")]
    )
    assert rc == 0
    assert main(["demo", *common, "--protocol", "E1", "--out", str(tmp_path / "e1")]) == 0
    capsys.readouterr()
    got = json.loads((tmp_path / "m" / "summary.json").read_text())
    want = json.loads((tmp_path / "e1" / "summary.json").read_text())
    for key in ("steps", "np_positive", "np_negative", "associated_elements"):
        assert got["totals"][key] == want["totals"][key]
    assert [v["env"] for v in got["visits"]] == ["mine"]
    config = json.loads((tmp_path / "m" / "config.json").read_text())
    assert list(config["tasks"]) == ["mine"]
    assert table_from_data(config["tasks"]["mine"]) == load_task(mine)
    e1_config = json.loads((tmp_path / "e1" / "config.json").read_text())
    assert e1_config["tasks"] == {"E1": json.loads(json.dumps(table_to_data(load_task("E1"))))}
    events = (tmp_path / "m" / "events.jsonl").read_text()
    assert '"mine: green at POS1, hand empty"' in events and '"E1: ' not in events


def test_a_bad_task_file_at_the_command_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(_edit('green = ["POS3", "POS4"]', 'green = ["POS3", "POS9"]'), "utf-8")
    line = _line_of(bad.read_text(), "POS9")
    for cmd in (["demo", "--out", str(tmp_path / "d")], ["run", "--out", str(tmp_path / "r")]):
        args = [*cmd, "--world", "abstract", "--tasks", f"E1,{bad}", "--protocol", "E1"]
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        where = "situation 3 ('green at POS3'), when.at.green"
        assert f"argument --tasks: {bad}:{line}: {where}: unknown place 'POS9'" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written


def test_the_protocol_names_the_tasks(tmp_path: Path, capsys) -> None:
    common = ["demo", "--world", "abstract", "--out", str(tmp_path / "d")]
    assert main([*common, "--tasks", "E1,E2", "--protocol", "E3"]) == 2
    err = capsys.readouterr().err
    assert "argument --protocol: expected 'paper' or a list of E1, E2 (the names of" in err
    assert "got 'E3'" in err
    assert main([*common, "--tasks", str(_mine(tmp_path))]) == 2  # paper needs E1-E3
    assert "the paper protocol visits E1, E2, E3; no task E1, E2, E3 among mine" in (
        capsys.readouterr().err
    )
    assert main([*common, "--tasks", "E4"]) == 2
    assert "argument --tasks: E4: no such task" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_resume_refuses_other_tasks(tmp_path: Path, capsys) -> None:
    """Same name, other content: the record says what was taught, and resume refuses."""
    out = str(tmp_path / "seeds")
    common = ["run", "--world", "abstract", "--max-trials", "2", "--jobs", "1", "--out", out]
    (tmp_path / "a").mkdir()
    first = _mine(tmp_path / "a")
    assert main([*common, "--seeds", "0", "--tasks", str(first), "--protocol", "mine"]) == 0
    (tmp_path / "b").mkdir()
    other = _mine(tmp_path / "b", task="move the green ball, again")
    rc = main([*common, "--seeds", "0-1", "--resume", "--tasks", str(other), "--protocol", "mine"])
    assert rc == 2
    assert "was run with another 'tasks'" in capsys.readouterr().err
    assert not (tmp_path / "seeds" / "seed-1").exists()
