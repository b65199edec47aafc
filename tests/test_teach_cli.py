"""``aara teach``'s command line: every bad option is one error line and exit status 2,
never a traceback; a malformed ``--load`` file is refused before anything starts."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")

from aara import AARA
from aara.teach.server import _without_token, build_parser, main, serving_token
from aara.world.base import UNITS

#: Options argparse refuses (their type functions check the range).
BAD_OPTIONS = [
    ["--port", "-1"],
    ["--port", "70000"],
    ["--port", "65536"],
    ["--port", "abc"],
    ["--port", "1.5"],
    ["--port", ""],
    ["--port", " 80"],
    ["--port", "8_000"],
    ["--port", "٨٠٠٠"],
    ["--port", "99999999999999999999999"],
    ["--seed", "-1"],
    ["--seed", "x"],
    ["--seed", "1e3"],
    ["--host", ""],
    ["--host", "a b"],
    ["--host", "evil@host"],
    ["--host", "[::1"],
    ["--host", "127.0.0.1:8000"],
    ["--host", "a\x00b"],
    ["--token", "short"],
    ["--token", "has spaces in it, sixteen+"],
    ["--token", "é" * 20],
    ["--speed", "99"],
    ["--speed", "nan"],
    ["--world", "moon"],
    ["--env", "E9"],
]


@pytest.mark.parametrize("argv", BAD_OPTIONS, ids=[" ".join(a) for a in BAD_OPTIONS])
def test_bad_options_are_one_error_line_and_status_2(argv, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and errors[0].startswith("aara teach: error: argument ")


def test_ports_and_seeds_in_range_are_accepted() -> None:
    for port in ("0", "1", "8000", "65535"):
        assert build_parser().parse_args(["--port", port]).port == int(port)
    assert build_parser().parse_args(["--seed", "12345678901"]).seed == 12345678901
    assert build_parser().parse_args(["--host", "::1"]).host == "::1"
    assert build_parser().parse_args(["--host", "[::1]"]).host == "::1"
    assert build_parser().parse_args(["--host", "localhost"]).host == "localhost"
    token = "A" * 16
    assert build_parser().parse_args(["--token", token]).token == token


def test_help_says_when_a_token_is_needed(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--token" in out and "?token=" in out and "--models" in out
    assert "another interface" in out


def _model_files(tmp: Path) -> dict[str, Path]:
    good = AARA(390, UNITS, seed=0).save(tmp / "good.npz")
    files = {
        "empty": b"",
        "text": b"not a model",
        "truncated": good.read_bytes()[:500],
        "cut at the end": good.read_bytes()[:-100],
    }
    buf = io.BytesIO()
    np.savez(buf, header=np.array([1, 2, 3], dtype=object))
    files["pickled"] = buf.getvalue()
    buf = io.BytesIO()
    np.savez(buf, x=np.zeros(3))
    files["foreign npz"] = buf.getvalue()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("header.npy", b"garbage")
    files["bad npy"] = buf.getvalue()
    out = {}
    for name, data in files.items():
        out[name] = tmp / f"{name.replace(' ', '-')}.npz"
        out[name].write_bytes(data)
    AARA(390, {"arm": ["POS1", "POS2"], "hand": ["open", "closed"]}).save(tmp / "units.npz")
    out["other units"] = tmp / "units.npz"
    AARA(12, UNITS).save(tmp / "small.npz")
    out["other perception"] = tmp / "small.npz"
    out["a folder"] = tmp
    out["missing"] = tmp / "missing.npz"
    return out


def test_a_malformed_load_file_is_one_error_line_and_status_2(tmp_path, capsys) -> None:
    files = _model_files(tmp_path)
    for what, path in files.items():
        run = tmp_path / f"run-{what.replace(' ', '-')}"
        argv = ["--load", str(path), "--world", "abstract", "--port", "0", "--out", str(run)]
        assert main(argv) == 2, what
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err, what
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: --load"), (what, lines)
        assert str(path) in lines[0]
        assert "Starting" not in captured.out  # refused before the world starts
        assert not run.exists(), what


def test_models_must_be_a_folder(tmp_path, capsys) -> None:
    (tmp_path / "file").write_text("x")
    argv = ["--models", str(tmp_path / "file"), "--world", "abstract", "--port", "0"]
    assert main(argv) == 2
    assert (
        capsys.readouterr().err.strip() == f"error: --models: {tmp_path / 'file'} is not a folder"
    )


def test_the_aara_command_exits_2_without_a_traceback(tmp_path) -> None:
    (tmp_path / "bad.npz").write_bytes(b"junk")
    for argv in (["--port", "-1"], ["--port", "70000"], ["--load", str(tmp_path / "bad.npz")]):
        proc = subprocess.run(
            [sys.executable, "-m", "aara.cli", "teach", *argv, "--world", "abstract"],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=tmp_path,
        )
        assert proc.returncode == 2, (argv, proc.stderr)
        assert "Traceback" not in proc.stderr and proc.stderr.count("error:") == 1


def test_a_token_is_needed_off_loopback_or_when_given() -> None:
    assert serving_token("127.0.0.1") is None and serving_token("localhost") is None
    assert serving_token("::1") is None
    made = {serving_token("0.0.0.0") for _ in range(3)} | {serving_token("192.0.2.7")}
    assert len(made) == 4 and all(len(t) >= 40 for t in made)  # new and random each time
    assert serving_token("127.0.0.1", "A" * 16) == "A" * 16
    assert serving_token("0.0.0.0", "B" * 16) == "B" * 16


def test_the_recorded_command_line_leaves_the_token_out() -> None:
    argv = ["--token", "T" * 16, "--port", "0", "--token=" + "U" * 16]
    assert _without_token(argv) == ["--token", "***", "--port", "0", "--token=***"]


def test_the_token_can_come_from_the_environment_out_of_the_process_list(tmp_path) -> None:
    from aara.teach.server import TOKEN_ENV, given_token

    assert given_token(None, {}) is None
    assert given_token(None, {TOKEN_ENV: "E" * 16}) == "E" * 16
    assert given_token("O" * 16, {TOKEN_ENV: "E" * 16}) == "O" * 16  # the option wins
    for bad in ("", "short", "x" * 257, "has space in it!!", "é" * 16):
        with pytest.raises(ValueError, match=TOKEN_ENV):
            given_token(None, {TOKEN_ENV: bad})
    # a bad one in the environment: refused in one line, before anything is made
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "aara.cli", "teach", "--world", "abstract", "--port", "0",
         "--out", str(out)],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
        env={**os.environ, TOKEN_ENV: "short"},
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"error: {TOKEN_ENV}: a token is 16..256 characters of letters, digits and . _ ~ - "
        "(it has 5 characters)"
    ]
    assert not out.exists()
