"""``aara explain``: the mechanism behind each later-visit NP (M1 the hand opens mid-carry,
M2 the arm waits at POS5, M3 arm NPs in E1#3 and E3#2, other), one run and many.

The rules are checked on NP events made up for them, then on a recorded run (the abstract
world, seed 1: it has NPs on later visits, M3's and others).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from aara.cli import main
from aara.experiment.explain import (
    MECHANISMS,
    explain,
    format_report,
    later_visit_nps,
    mechanism_of,
    mechanisms,
    run_folders,
)
from aara.experiment.records import load_run


def np_event(unit, state, want, situation, reason="settled on a wrong reaction", n=-0.5, **kw):
    return {
        "unit": unit,
        "state": state,
        "appropriate": want,
        "situation": situation,
        "reason": reason,
        "n": n,
        "t": kw.pop("t", 0),
        "visit": kw.pop("visit", 3),
        "trial": kw.pop("trial", 1),
        **kw,
    }


WRONG = "started a wrong reaction"


@pytest.mark.parametrize(
    ("event", "env", "occ", "key"),
    [
        (np_event("hand", "open", "closed", "E1: green held", WRONG), "E1", 2, "M1"),
        (np_event("hand", "open", "closed", "E2: blue held", WRONG), "E2", 2, "M1"),
        # not a hand opening mid-carry: it settled, or closed, or the ball was not held
        (np_event("hand", "open", "closed", "E1: green held"), "E1", 2, "other"),
        (np_event("hand", "closed", "open", "E1: green held", WRONG), "E1", 2, "other"),
        (
            np_event("hand", "open", "closed", "E1: green at POS1, hand empty", WRONG),
            "E1",
            2,
            "other",
        ),
        # the arm waiting at POS5 as an E1 trial starts, in E1#3 too (M2 before M3)
        (np_event("arm", "POS5", "POS1", "E1: green at POS1, hand empty"), "E1", 2, "M2"),
        (np_event("arm", "POS5", "POS1", "E1: green at POS1, hand empty"), "E1", 3, "M2"),
        (np_event("arm", "POS6", "POS1", "E1: green at POS1, hand empty", WRONG), "E1", 3, "M3"),
        (np_event("arm", "POS6", "POS1", "E1: green at POS1, hand empty", WRONG), "E1", 2, "other"),
        (np_event("arm", "POS1", "POS2", "E3: green held"), "E3", 2, "M3"),
        (
            np_event("arm", "POS2", "POS1", "E3: blue at POS3, green not in play, hand empty"),
            "E3",
            2,
            "M3",
        ),
        (np_event("arm", "POS1", "POS2", "E3: green held"), "E3", 3, "other"),  # E4's E3
        (np_event("hand", "closed", "open", "E3: green at POS4"), "E3", 2, "other"),
    ],
)
def test_the_rules(event, env, occ, key) -> None:
    got, label = mechanism_of(event, env, occ)
    assert got == key, label
    assert label.startswith(f"{key} " if key != "other" else "other: ")


def test_the_labels_say_what_happened() -> None:
    held = mechanism_of(np_event("arm", "POS1", "POS2", "E3: green held"), "E3", 2)[1]
    empty = mechanism_of(np_event("arm", "POS2", "POS1", "E1: green at POS3"), "E1", 3)[1]
    assert "E3#2, ball held" in held and "E1#3, hand empty" in empty
    other = mechanism_of(np_event("hand", "closed", "open", "E1: green at POS3"), "E1", 2)
    assert other == ("other", "other: E1: green at POS3 hand closed→open")


def test_only_later_visits_and_a_reward_takes_its_punishments_mechanism() -> None:
    sit = "E1: green at POS1, hand empty"
    nps = [
        np_event("arm", "POS5", "POS1", sit, visit=1, t=1),  # a first visit: left out
        np_event("arm", "POS5", "POS1", sit, visit=3, t=5),  # M2
        np_event("arm", "POS1", "POS1", sit, "reward: started", n=0.5, visit=3, t=7),
        np_event("arm", "POS1", "POS1", sit, "reward: started", n=0.5, visit=3, t=9, trial=2),
        np_event("hand", "open", "closed", "E1: green held", WRONG, visit=3, t=12),
    ]
    rows = later_visit_nps(nps, {1: "E1", 2: "E2", 3: "E1"}, {1: 1, 2: 1, 3: 2})
    assert [r["t"] for r in rows] == [5, 7, 9, 12]
    assert [r["mechanism"] for r in rows] == ["M2", "M2", "other", "M1"]
    assert "the reward of its correction" in rows[1]["mechanism_label"]
    # a reward in another trial follows no punishment there: its own rule
    assert rows[2]["mechanism_label"] == "other: E1: green at POS1, hand empty arm POS1→POS1"
    assert all(r["env"] == "E1" and r["occurrence"] == 2 for r in rows)


# --------------------------------------------------------------------------- a record
@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("mechanisms")
    assert main(["demo", "--world", "abstract", "--seed", "1", "--out", str(root / "s1")]) == 0
    return root


def test_each_later_visit_np_of_a_run_has_its_mechanism(runs: Path, capsys) -> None:
    rec = load_run(runs / "s1")
    occurrence = rec.steps.groupby("visit")["occurrence"].first()
    env = rec.steps.groupby("visit")["env"].first()
    later = [e for e in rec.nps() if occurrence[e["visit"]] > 1]
    assert later, "seed 1 has NPs on later visits"
    report = explain(rec)
    rows = report["revisit_nps"]
    assert [r["t"] for r in rows] == [e["t"] for e in later]
    assert len(rows) == rec.summary["totals"]["revisit_nps"]
    assert sum(report["mechanisms"].values()) == len(rows)
    assert set(report["mechanisms"]) == set(MECHANISMS)
    for r, e in zip(rows, later, strict=True):
        assert (r["env"], r["occurrence"]) == (env[e["visit"]], occurrence[e["visit"]])
        arm_after_e3 = e["unit"] == "arm" and (r["env"], r["occurrence"]) in (("E1", 3), ("E3", 2))
        if arm_after_e3 and e["state"] != "POS5":
            assert r["mechanism"] == "M3", r
        if r["mechanism"] == "other":
            assert r["mechanism_label"].startswith(f"other: {e['situation']} {e['unit']} ")
    assert report["mechanisms"]["M3"] > 0
    text = format_report(report)
    assert "Later-visit NPs by mechanism" in text
    assert f"M3: {report['mechanisms']['M3']}  (" in text
    capsys.readouterr()
    assert main(["explain", str(runs / "s1")]) == 0
    assert "[M3]" in capsys.readouterr().out


def test_mechanisms_over_a_folder_of_runs(runs: Path, capsys) -> None:
    report = explain(runs / "s1")
    assert run_folders(runs) == [runs / "s1"] and run_folders(runs / "s1") == [runs / "s1"]
    table = mechanisms(runs)
    row = table["runs"].iloc[0]
    assert (row["learner"], row["tutor"], row["scene"], row["seed"]) == (
        "aara",
        "at-start",
        "default",
        1,
    )
    assert row["later_visit_nps"] == len(report["revisit_nps"])
    assert {k: int(row[k]) for k in MECHANISMS} == report["mechanisms"]
    assert table["nps"]["mechanism"].tolist() == [r["mechanism"] for r in report["revisit_nps"]]
    capsys.readouterr()
    assert main(["explain", "--mechanisms", str(runs)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("aara/at-start/default"))
    m3 = report["mechanisms"]["M3"]
    assert line.split()[1] == "1" and f"{m3} (1)" in line
    if report["mechanisms"]["other"]:
        assert "NPs no rule names:" in out


def test_a_folder_without_runs_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    assert main(["explain", "--mechanisms", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds no run folder" in err and err.count("\n") == 1
    assert main(["explain"]) == 2
    assert "one of the arguments run --mechanisms is required" in capsys.readouterr().err
    with pytest.raises(ValueError, match="is not a folder"):
        run_folders(tmp_path / "nope")
