"""The command line, on the abstract world (the MuJoCo demo is exercised elsewhere)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from aara.cli import main


def test_help_explains(capsys) -> None:
    assert main([]) == 0
    out = capsys.readouterr().out
    for cmd in ("demo", "run", "plot", "explain", "situations", "teach"):
        assert cmd in out
    with pytest.raises(SystemExit):
        main(["demo", "--help"])
    assert "--seed" in capsys.readouterr().out


def test_demo_plot_explain(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    args = ["demo", "--world", "abstract", "--protocol", "E1,E2", "--seed", "1", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "paper" in text and "E1#1" in text and "E2#1" in text and "figure5.png" in text
    assert (out / "figure5.png").exists() and (out / "summary.json").exists()
    assert main(args) == 2  # will not overwrite a run by accident
    assert "--overwrite" in capsys.readouterr().err
    (out / "figure5.png").unlink()
    assert main(["plot", str(out)]) == 0 and (out / "figure5.png").exists()
    assert main(["explain", str(out)]) == 0
    assert "Situations" in capsys.readouterr().out and (out / "explain.json").exists()
    assert main(["plot", str(tmp_path / "nothing")]) == 2


def test_run_many_seeds(tmp_path: Path, capsys) -> None:
    out = tmp_path / "seeds"
    rc = main(
        [
            "run",
            "--seeds",
            "0-2",
            "--jobs",
            "2",
            "--world",
            "abstract",
            "--protocol",
            "E1",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "median" in text and "3 seeds" in text
    agg = json.loads((out / "aggregate.json").read_text())
    assert agg["seeds"] == [0, 1, 2]
    row = agg["metrics"]["np_total"]
    assert row["min"] <= row["median"] <= row["max"] and row["paper"] == 27
    assert (out / "seed-2" / "figure5.png").exists() and (out / "seeds.csv").exists()


def test_bad_seeds_are_clear(capsys) -> None:
    assert main(["run", "--seeds", "3-1"]) == 2
    assert "seeds must look like" in capsys.readouterr().err
