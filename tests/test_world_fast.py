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
