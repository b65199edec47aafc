"""The fast world: its calibration table, its eye, its timings, its fall-backs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aara.perception import Perception
from aara.world import make_world
from aara.world.calibration import (
    CELL_AREA,
    Calibration,
    CalibrationError,
    build_calibration,
    default_path,
)
from aara.world.calibration import main as calibrate_main
from aara.world.fast import FastObservation, FastTabletop

FIXTURE = Path(__file__).parent / "data" / "fast_record"


@pytest.fixture(scope="module")
def shipped() -> Calibration:
    return Calibration.load(default_path())


def test_shipped_table_loads_with_its_provenance(shipped: Calibration) -> None:
    prov = shipped.provenance
    assert prov["records"], "no records in the provenance"
    for r in prov["records"]:
        assert r["folder"] and r["steps"] > 0
        assert r["world_info"]["versions"]["mujoco"]
    assert prov["aara"]
    assert len(shipped.eye) > 100 and len(shipped.proprio) > 5
    assert {"arm", "hand", "roll"} <= set(shipped.timings)


def test_the_world_factory_makes_it() -> None:
    w = make_world("fast")
    assert isinstance(w, FastTabletop)
    assert w.info.name == "fast-tabletop"


def _world_at(key_hint: str, shipped: Calibration) -> tuple[FastTabletop, str]:
    w = FastTabletop(shipped)
    w.reset(layout={"green": "POS1"})
    keys = w.state_keys()
    assert keys[0] == key_hint
    return w, keys[0]


def test_a_state_in_the_table_gives_its_calibrated_p(shipped: Calibration) -> None:
    key = "green|POS1|at:POS5|open"
    assert key in shipped.eye
    w, _ = _world_at(key, shipped)
    obs = w.observe()
    want = shipped.eye[key] / CELL_AREA
    assert isinstance(obs, FastObservation)
    np.testing.assert_array_equal(obs.p[6:198], want)
    np.testing.assert_array_equal(obs.p[198:], 0.0)
    np.testing.assert_array_equal(obs.p[:6], shipped.proprio["open"])
    # the painted image gives the same through the perception, exactly
    np.testing.assert_array_equal(Perception()(obs), obs.p)
    np.testing.assert_array_equal(w.perceive(obs), obs.p)
    assert w.coverage()["exact"] >= 2 and w.coverage()["fallback"] == 0


def test_along_a_task_the_painted_eye_equals_the_calibrated_p(shipped: Calibration) -> None:
    w = FastTabletop(shipped)
    per = Perception()
    w.reset(layout={"green": "POS1", "blue": "POS3"})
    plan = [{"arm": "POS1", "hand": "closed"}, {"arm": "POS2"}, {"hand": "open"}, {"arm": "POS5"}]
    for k in range(80):
        if k % 20 == 0:
            w.act(plan[k // 20])
        obs = w.advance()
        np.testing.assert_array_equal(per(obs), obs.p)
    assert w.scene().balls["green"].where == "POS4"  # released over the ramp, POS3 taken


def test_timings_are_the_tables(shipped: Calibration) -> None:
    w = FastTabletop(shipped)
    w.reset(layout={"green": "POS1"})
    near, settle = shipped.timings["arm"]["POS5>POS1|0|1"]
    grasp, closed = shipped.timings["hand"]["close:0:1"]
    w.act({"arm": "POS1"})
    seen_near = seen_settled = None
    for k in range(1, 40):
        w.advance()
        s = w.scene()
        if seen_near is None and s.arm.nearest == "POS1":
            seen_near = k
        if seen_settled is None and s.arm.settled:
            seen_settled = k
    assert (seen_near, seen_settled) == (near, settle)
    w.act({"hand": "closed"})
    got_grasp = got_closed = None
    for k in range(1, 30):
        w.advance()
        s = w.scene()
        if got_grasp is None and s.hand.holding == "green":
            got_grasp = k
        if got_closed is None and s.hand.state == "closed":
            got_closed = k
    assert (got_grasp, got_closed) == (grasp, closed)
    seq = shipped.timings["roll"]["held>POS3"]
    w.act({"arm": "POS2"})
    for _ in range(30):
        w.advance()
    w.act({"hand": "open"})
    release = shipped.timings["hand"]["open:1:0"][0]
    wheres = []
    for _ in range(release + len(seq) + 3):
        w.advance()
        wheres.append(w.scene().balls["green"].where)
    assert wheres[release - 1 : release - 1 + len(seq)] == seq
    assert wheres[release - 1 + len(seq)] == "POS3"


def test_an_unknown_state_falls_back_and_is_counted(shipped: Calibration) -> None:
    cal = Calibration(
        eye={k: v for k, v in shipped.eye.items() if k != "green|POS1|at:POS5|open"},
        eye_n=dict(shipped.eye_n),
        proprio=dict(shipped.proprio),
        timings=shipped.timings,
        provenance=shipped.provenance,
    )
    w = FastTabletop(cal)
    w.reset(layout={"green": "POS1"})
    used, how = w.lookup("green|POS1|at:POS5|open")
    assert how == "fallback" and used is not None and used.split("|")[1] == "POS1"
    if "blue|POS1|at:POS5|open" in cal.eye:  # the same state in the other colour is nearest
        assert used == "blue|POS1|at:POS5|open"
    w.observe()
    cov = w.coverage()
    assert cov["fallback"] >= 1
    assert cov["fallback_keys"]["green|POS1|at:POS5|open"] >= 1
    assert w.lookup("green|nowhere|at:POS5|open") == (None, "missing")


def test_same_seed_same_run(shipped: Calibration) -> None:
    def run() -> list:
        w = FastTabletop(shipped)
        w.reset(seed=3, layout={"green": "POS1"})
        out = []
        for k in range(60):
            w.act({"arm": ("POS1", "POS2", "POS6")[(k // 15) % 3], "hand": "closed"})
            out.append((w.advance().p.tobytes(), w.scene()))
        return out

    assert run() == run()


def test_calibrate_rebuilds_a_table_from_a_record_folder(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cal.npz"
    assert calibrate_main(["--from", str(FIXTURE), "--out", str(out)]) == 0
    assert "eye states" in capsys.readouterr().out
    cal = Calibration.load(out)
    assert cal.provenance["records"][0]["folder"] == str(FIXTURE)
    assert cal.provenance["records"][0]["steps"] == 400
    # the first step saw the green ball at POS1, the arm at rest at POS5, the hand open
    assert "green|POS1|at:POS5|open" in cal.eye
    again = build_calibration([FIXTURE])
    assert sorted(again.eye) == sorted(cal.eye)
    for k in cal.eye:
        np.testing.assert_array_equal(again.eye[k], cal.eye[k])
    assert cal.timings["hand"]  # the record closes and opens the hand


def test_bad_table_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="not found"):
        Calibration.load(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(CalibrationError, match="not a calibration table"):
        Calibration.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(CalibrationError, match="missing"):
        FastTabletop(other)
    with pytest.raises(ValueError, match="calibration must be"):
        FastTabletop(42)  # type: ignore[arg-type]


def test_calibrate_refuses_a_folder_that_is_not_a_mujoco_record(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="no steps"):
        build_calibration([tmp_path])
    with pytest.raises(CalibrationError, match="no record folders"):
        build_calibration([])


def test_extend_calibration_adds_only_the_states_the_base_lacks(shipped: Calibration) -> None:
    from aara.world.calibration import extend_calibration

    kept, other = "green|POS1|at:POS1|open", "green|POS3|at:POS1|open"
    base = Calibration(
        eye={k: v for k, v in shipped.eye.items() if k != other},
        eye_n={k: n for k, n in shipped.eye_n.items() if k != other},
        proprio=dict(shipped.proprio),
        timings={"arm": {}, "hand": dict(shipped.timings["hand"]), "roll": {}},
        provenance=dict(shipped.provenance),
    )
    changed = {k: v + 1 for k, v in shipped.eye.items()}  # every state differs in extra
    extra = Calibration(
        eye=changed,
        eye_n=dict(shipped.eye_n),
        proprio={k: v * 0 for k, v in shipped.proprio.items()},
        timings=shipped.timings,
        provenance={**shipped.provenance, "records": [{"folder": "x"}]},
    )
    got = extend_calibration(base, extra)
    assert np.array_equal(got.eye[kept], shipped.eye[kept])  # base's value kept
    assert np.array_equal(got.eye[other], shipped.eye[other] + 1)  # extra's new state added
    assert all(np.array_equal(got.proprio[k], shipped.proprio[k]) for k in shipped.proprio)
    assert got.timings["arm"] == shipped.timings["arm"]  # base had none: all added
    assert got.timings["hand"] == shipped.timings["hand"]
    assert got.provenance["records"][-1] == {"folder": "x", "new states only": True}
    assert len(got.provenance["records"]) == len(shipped.provenance["records"]) + 1
    with pytest.raises(CalibrationError, match="formats"):
        extend_calibration(base, Calibration({}, {}, {}, {}, {"format": -1}))


# ---------------------------------------------------------------------- named tables
def test_the_shipped_tables_by_name(shipped: Calibration) -> None:
    from aara.world.calibration import CALIBRATIONS, file_digest, table_path

    assert CALIBRATIONS == ("default", "family")
    assert table_path("default") == default_path()
    family = Calibration.load(table_path("family"))
    # the family table is the default's records plus the calibration set's, for the
    # states they lack only: every state of the default table keeps its value
    assert set(shipped.eye) < set(family.eye)
    assert all(np.array_equal(family.eye[k], v) for k, v in shipped.eye.items())
    assert all(np.array_equal(family.proprio[k], v) for k, v in shipped.proprio.items())
    assert all(family.timings["arm"][k] == v for k, v in shipped.timings["arm"].items())
    records = family.provenance["records"]
    assert records[: len(shipped.provenance["records"])] == shipped.provenance["records"]
    added = records[len(shipped.provenance["records"]) :]
    assert len(added) == 3 and all(r["new states only"] for r in added)
    assert (len(family.eye), len(family.proprio), len(family.timings["arm"])) == (3530, 35, 43)
    for name in CALIBRATIONS:
        w = FastTabletop(name)
        assert w.info.versions["calibration"] == file_digest(table_path(name))
    assert FastTabletop().info.versions == FastTabletop("default").info.versions


def test_a_name_that_is_no_table_nor_file_is_refused(tmp_path: Path, monkeypatch) -> None:
    from aara.world.calibration import resolve_calibration, table_path

    monkeypatch.chdir(tmp_path)
    for bad in ("familly", "", str(tmp_path / "none.npz")):
        with pytest.raises(CalibrationError, match=r"\(default, family\)"):
            FastTabletop(bad)
        with pytest.raises(CalibrationError, match="default, family"):
            resolve_calibration(bad)
    assert isinstance(CalibrationError("x"), ValueError)
    # a name wins over a file of the same name; a file by its path
    Path("family").write_bytes(b"not a table")
    assert resolve_calibration("family") == table_path("family")
    assert resolve_calibration(Path("family")) == Path("family")


def test_the_environment_variable_still_chooses_the_table(monkeypatch) -> None:
    from aara.world.calibration import file_digest, table_path
    from aara.world.fast import CALIBRATION_ENV

    family = file_digest(table_path("family"))
    monkeypatch.setenv(CALIBRATION_ENV, str(table_path("family")))
    assert FastTabletop().info.versions["calibration"] == family
    # a table given beats the variable
    assert FastTabletop("default").info.versions["calibration"] != family


def test_a_calibration_is_the_fast_worlds_only(tmp_path: Path) -> None:
    from aara.experiment.run import make_world, run_experiment, settings

    for world in ("abstract", "mujoco"):
        with pytest.raises(ValueError, match="the fast world's table"):
            make_world(world, calibration="family")
        with pytest.raises(ValueError, match="the fast world's table"):
            settings(world=world, calibration="default")
        with pytest.raises(ValueError, match="the fast world's table"):
            run_experiment(tmp_path / world, world=world, calibration="family")
        assert not (tmp_path / world).exists()
        assert "calibration" not in settings(world=world)
    with pytest.raises(ValueError, match=r"\(default, family\)"):
        run_experiment(tmp_path / "bad", world="fast", calibration="famliy")
    assert not (tmp_path / "bad").exists()
    assert settings(world="fast")["calibration"] is None


def _tiny_fast_run(out: Path, calibration: str | None) -> dict:
    from aara.experiment.protocol import Protocol
    from aara.experiment.run import run_experiment

    return run_experiment(
        out,
        seed=1,
        world="fast",
        protocol=Protocol.parse("E1,E3", max_trials=3, leave_after=3),
        max_steps=400,
        figure=False,
        calibration=calibration,
    )


def test_a_run_records_its_table_and_the_default_is_no_table(tmp_path: Path) -> None:
    import json

    from aara.world.calibration import file_digest, table_path

    runs = {c: _tiny_fast_run(tmp_path / str(c), c) for c in (None, "default", "family")}
    config = {c: json.loads((tmp_path / str(c) / "config.json").read_text()) for c in runs}
    assert "calibration" not in config[None]  # as before tables had names
    for name in ("default", "family"):
        digest = file_digest(table_path(name))
        assert config[name]["calibration"] == {"table": name, "sha256": digest}
        assert config[name]["world_info"]["versions"]["calibration"] == digest

    def steps(c: str | None):
        import pandas as pd

        parts = sorted((tmp_path / str(c) / "steps").glob("*.parquet"))
        return pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)

    # the default table named is the same run as no table; the family's is another
    assert steps(None).equals(steps("default"))
    assert not steps(None).equals(steps("family"))
    assert runs[None]["visits"] == runs["default"]["visits"]


def test_aara_run_resume_refuses_another_table(tmp_path: Path, capsys) -> None:
    from aara.cli import main

    out = str(tmp_path / "r")
    base = ["run", "--world", "fast", "--seeds", "0", "--out", out, "--jobs", "1"]
    base += ["--protocol", "E1", "--max-trials", "2", "--max-steps", "300"]
    assert main([*base, "--calibration", "family"]) in (0, 1)
    capsys.readouterr()
    for other in ([], ["--calibration", "default"]):
        assert main([*base, *other, "--resume"]) == 2
        err = capsys.readouterr().err
        assert "another 'calibration'" in err and "'family'" in err, err
    assert main([*base, "--calibration", "family", "--resume"]) in (0, 1)
    assert "another" not in capsys.readouterr().err
    assert main(["run", "--world", "abstract", "--calibration", "family", "--out", out]) == 2
    assert "only with --world fast" in capsys.readouterr().err
    assert main(["demo", "--world", "fast", "--calibration", "nope", "--out", out + "x"]) == 2
    assert "default, family" in capsys.readouterr().err
    assert not Path(out + "x").exists()


def test_aara_compare_takes_a_table_records_it_and_resumes_only_with_it(
    tmp_path: Path, capsys
) -> None:
    import json

    from aara.cli import main
    from aara.world.calibration import file_digest, table_path

    out = tmp_path / "c"
    base = ["compare", "--world", "fast", "--learners", "aara", "--seeds", "0", "--jobs", "1"]
    base += ["--protocol", "E1", "--max-trials", "2", "--out", str(out)]
    assert main([*base, "--calibration", "family"]) in (0, 1)
    config = json.loads((out / "aara" / "seed0" / "config.json").read_text())
    assert config["calibration"] == {"table": "family", "sha256": file_digest(table_path("family"))}
    capsys.readouterr()
    assert main([*base, "--resume"]) == 2  # the run was made with another table
    assert "calibration" in capsys.readouterr().err
    assert main([*base, "--calibration", "family", "--resume"]) in (0, 1)
    assert "finished before, kept" in capsys.readouterr().out
    bad = tmp_path / "bad"
    argv = ["compare", "--world", "abstract", "--calibration", "family", "--out", str(bad)]
    assert main(argv) == 2
    assert "only with --world fast" in capsys.readouterr().err
    assert not bad.exists()
