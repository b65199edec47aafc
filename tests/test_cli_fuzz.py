"""Fuzzing the command line: random values of every type for each subcommand's options.

Run in-process through :func:`aara.cli.main` with the heavy work mocked out (the world is
always the abstract one and a run stops after 3 time-steps; the figure, the pictures and
the survey are stand-ins; a sweep makes its runs in this process, not on Dask, and draws
no figures). Whatever the arguments: the exit status is 0 or 2, nothing
prints a traceback, nothing is written outside the ``--out`` given (or its default), and
an exit status of 2 changed nothing at all.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import tempfile
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import aara.experiment.aggregate as aggregate_mod
import aara.experiment.figures as figures_mod
import aara.experiment.run as run_mod
import aara.experiment.scaling as scaling_mod
import aara.experiment.sweep as sweep_mod
import aara.survey.pictures as pictures_mod
import aara.survey.visibility as visibility_mod
import aara.world.postures as postures_mod
from aara.atomic import atomic_write
from aara.cli import main
from aara.experiment.loop import Experiment
from aara.experiment.records import load_run
from aara.tutor.situations import Situation
from aara.world.abstract import AbstractTabletop

#: Examples tried and how they ended, per subcommand (reported by the last test).
TALLY: dict[str, dict[str, int]] = {}


# ----------------------------------------------------------------------------- stand-ins
class _ShortExperiment(Experiment):
    """The real loop and writer, stopped after 3 time-steps."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["max_steps"] = min(kwargs.get("max_steps", 3), 3)
        super().__init__(*args, **kwargs)


def _figure(record: Any, path: Any = None, dpi: int = 130) -> None:
    """figure5 without matplotlib: the same reading and checks, a few bytes written."""
    rec = record if hasattr(record, "steps") else load_run(record)
    if len(rec.steps) == 0:
        raise ValueError(f"{rec.folder} has no time-steps recorded yet")
    rec.require_columns(
        ["t", "visit", "env", "occurrence"]
        + [f"{c}_{u}" for u in rec.units for c in ("ci", "l", "n")],
        "draw Figure 5",
    )
    rec.abstractions()
    if path is not None:
        with atomic_write(path, "wb") as f:
            f.write(b"figure")


class _InlineExecutor:
    """ProcessPoolExecutor's interface, running each task at once in this process."""

    def __init__(self, max_workers: int | None = None, mp_context: Any = None, **_: Any) -> None:
        assert max_workers is not None and max_workers >= 1

    def submit(self, fn, *args):
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:
            fut.set_exception(exc)
        return fut

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


def _pictures(
    out: Any = "docs/images", world: Any = None, alpha: Any = None, grid: Any = None
) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.png").write_bytes(b"png")
    return [out / "scene.png"]


def _survey(alpha: float = 0.3, postures: Any = ("POS1",), **_: Any) -> list:
    recipe = visibility_mod.RECIPES[0]
    sit = Situation(recipe.env, f"{recipe.env}: staged", "POS1", "open", 0)
    return [visibility_mod.Staged(recipe, p, "open", sit, (1,), (0.5,)) for p in postures]


def _run_all_inline(to_run, out, rows, outcome, *_: Any) -> None:
    """sweep's ``_run_all`` without Dask: each run made at once, in this process."""
    for spec in to_run:
        summary = sweep_mod.run_one(spec, out / "runs" / spec.run_id)
        rows[spec.run_id] = sweep_mod.run_rows(spec, summary)
        outcome[spec.run_id] = sweep_mod._done(summary)


def _draw_figures(summary: dict, out: Any) -> list[Path]:
    paths = [Path(out) / f"{n}.png" for n in ("new_task_nps", "revisit_nps", "survival")]
    for path in [*paths, Path(out) / "interference.png"]:
        path.write_bytes(b"png")
    return paths


_IK = postures_mod.IKResult("POS1", (1.0,) * 7, 0.1, 0.2, None, ())


@pytest.fixture(scope="module")
def stand_ins():
    mp = pytest.MonkeyPatch()
    mp.setattr(run_mod, "Experiment", _ShortExperiment)
    mp.setattr(run_mod, "make_world", lambda name, *a, **kw: AbstractTabletop())
    mp.setattr(run_mod, "versions", lambda: {})
    mp.setattr(figures_mod, "figure5", _figure)
    mp.setattr(aggregate_mod, "ProcessPoolExecutor", _InlineExecutor)
    mp.setattr(pictures_mod, "write_pictures", _pictures)
    mp.setattr(visibility_mod, "survey", _survey)
    mp.setattr(visibility_mod, "unstaged", lambda staged: [])  # the stand-in stages one
    mp.setattr(postures_mod, "build_model", lambda *a, **k: None)
    mp.setattr(postures_mod, "solve_all", lambda *a, **k: {"POS1": _IK})
    mp.setattr(postures_mod, "check", lambda *a, **k: {"POS1": _IK})
    mp.setattr(sweep_mod, "_run_all", _run_all_inline)
    mp.setattr(scaling_mod, "draw_figures", _draw_figures)
    yield
    mp.undo()


@pytest.fixture(scope="module")
def fixtures(stand_ins, tmp_path_factory) -> dict[str, Path]:
    """Folders the fuzzed paths are copied from: a run, an interrupted one, damaged ones,
    a folder of seed runs."""
    root = tmp_path_factory.mktemp("fuzz-fixtures")
    out: dict[str, Path] = {}
    quiet = contextlib.redirect_stdout(io.StringIO())
    with quiet, contextlib.redirect_stderr(io.StringIO()):
        base = ["--world", "abstract", "--protocol", "E1"]
        assert main(["demo", *base, "--out", str(root / "run")]) == 0
        assert main(["run", *base, "--seeds", "0-1", "--out", str(root / "seeds")]) == 0
    out["run"] = root / "run"
    out["seeds"] = root / "seeds"
    shutil.copytree(out["run"], root / "interrupted")
    summary = json.loads((root / "interrupted" / "summary.json").read_text())
    (root / "interrupted" / "summary.json").write_text(json.dumps({**summary, "status": "running"}))
    out["interrupted"] = root / "interrupted"
    shutil.copytree(out["run"], root / "damaged")
    with open(root / "damaged" / "events.jsonl", "a") as f:
        f.write("garbage\n{}\n")
    (root / "damaged" / "summary.json").write_text("[")
    out["damaged"] = root / "damaged"
    shutil.copytree(out["run"], root / "no-steps")
    shutil.rmtree(root / "no-steps" / "steps")
    out["no-steps"] = root / "no-steps"
    for name, text in (("bad-config", "[1, 2]"), ("empty-config", "{}")):
        shutil.copytree(out["run"], root / name)
        (root / name / "config.json").write_text(text)
        out[name] = root / name
    return out


# ----------------------------------------------------------------------------- values
NAMES = st.text(min_size=1, max_size=12).filter(
    lambda s: "/" not in s and s not in (".", "..") and not s.startswith("-")
)
FOLDER_KINDS = st.sampled_from(
    [
        "new", "nested", "empty-dir", "file", "under-file", "run", "interrupted", "damaged",
        "seeds", "foreign", "proc", "empty", "long", "nul", "default",
    ]
)  # fmt: skip
RUN_KINDS = st.one_of(
    st.sampled_from(["run", "interrupted", "damaged"]),
    st.sampled_from(
        [
            "run", "interrupted", "damaged", "no-steps", "bad-config", "empty-config",
            "missing", "file", "empty-dir", "seeds", "nul", "empty", "long",
        ]
    ),
)  # fmt: skip
#: Study files of ``aara sweep`` (made in the sandbox: see :data:`STUDY_TEXTS`).
STUDY_KINDS = st.one_of(
    st.just("study"),
    st.sampled_from(
        ["missing", "bad-toml", "bad-field", "bad-world", "bad-task", "bad-seeds",
         "calibration-off-fast", "binary", "empty-dir", "file", "empty", "nul"]
    ),
)  # fmt: skip
FIGURE_KINDS = st.sampled_from(
    ["png", "pdf", "svg", "bad-suffix", "no-suffix", "under-file", "no-folder", "a-dir",
     "proc", "empty", "long", "default"]
)  # fmt: skip

INTS = st.one_of(
    st.integers(-5, 30),
    st.integers(0, 40),
    st.integers(),
    st.sampled_from([2**32 - 1, 2**32, 10**9, 10**9 + 1, 10**6, 10**6 + 1, -(2**63), 256, 257]),
).map(str)
FLOATS = st.one_of(
    st.floats().map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "-0", "0", "1", "0.3", "1.0000001"]),
)
JUNK = st.text(max_size=20)
SEEDS = st.one_of(
    st.tuples(st.integers(-3, 2**32 + 3), st.integers(-2, 3)).map(lambda p: f"{p[0]}-{sum(p)}"),
    st.tuples(st.integers(0, 9), st.integers(0, 2)).map(lambda p: f"{p[0]}-{sum(p)}"),
    st.lists(st.integers(-2, 40), min_size=1, max_size=3).map(lambda xs: ",".join(map(str, xs))),
    st.sampled_from(["0-100000000000", "0-10000", "3-1", "-1", "", ",", "0-", "-", "0--1", "a"]),
    JUNK,
)
PROTOCOLS = st.one_of(
    st.sampled_from(["paper", "E1", "E1,E2", "E3,E1", "E1,,E2 "]),
    st.sampled_from(["paper", "E1", "E1,E2", "E3,E1", "E9", "", " , ", "E1,,E2", "e1"]),
    JUNK,
)


def _mostly(valid, *others):
    """Valid values three times in four (a run must get past the parser often enough)."""
    return st.one_of(valid, valid, valid, st.one_of(*others))


def _choice(*values: str):
    return _mostly(st.sampled_from(values), JUNK)


PAPER = {
    "--world": _choice("abstract", "mujoco"),
    "--max-trials": _mostly(st.integers(4, 30).map(str), INTS, JUNK),
    "--protocol": _mostly(st.sampled_from(["paper", "E1", "E1,E2", "E3, E1 "]), PROTOCOLS),
    "--rule": _choice("threshold", "multiplicative"),
    "--max-steps": _mostly(st.integers(1, 10**9).map(str), INTS, JUNK),
}
COMMANDS: dict[str, dict[str, Any]] = {
    "demo": {
        "--seed": _mostly(st.integers(0, 2**32 - 1).map(str), INTS, JUNK),
        "--out": FOLDER_KINDS,
        "--overwrite": None,
        **PAPER,
    },
    "run": {
        "--seeds": _mostly(
            st.tuples(st.integers(0, 9), st.integers(0, 2)).map(lambda p: f"{p[0]}-{sum(p)}"),
            SEEDS,
        ),
        "--jobs": _mostly(st.integers(1, 256).map(str), INTS, JUNK),
        "--out": FOLDER_KINDS,
        "--overwrite": None,
        "--resume": None,
        **PAPER,
    },
    "compare": {
        "--learners": _mostly(
            st.lists(
                st.sampled_from(
                    ["aara", "aara-multiplicative", "ultrastable", "accumulator", "tamer"]
                ),
                min_size=1,
                max_size=2,
                unique=True,
            ).map(",".join),
            st.sampled_from(["aara,aara", "", ",", "AARA", "tamer,", "nope"]),
            JUNK,
        ),
        "--seeds": _mostly(
            st.tuples(st.integers(0, 9), st.integers(0, 1)).map(lambda p: f"{p[0]}-{sum(p)}"),
            st.sampled_from(["3-1", "-1", "", ",", "0-", "a", "0,0", f"0-{2**32}"]),
            JUNK,
        ),
        "--jobs": _mostly(st.integers(1, 256).map(str), INTS, JUNK),
        "--out": FOLDER_KINDS,
        "--overwrite": None,
        "--resume": None,
        **{k: v for k, v in PAPER.items() if k not in ("--rule", "--max-steps")},
    },
    "plot": {"--out": FIGURE_KINDS},
    "explain": {},
    "situations": {
        "--posture": _choice("POS1", "POS2", "POS5", "POS6"),
        "--alpha": st.one_of(FLOATS, st.floats(0, 1).map(str), JUNK),
        "--values": None,
        "--json": None,
    },
    "pictures": {"--out": FOLDER_KINDS},
    "postures": {"--json": None},
    "sweep": {
        "--out": FOLDER_KINDS,
        "--workers": _mostly(st.integers(1, 4).map(str), INTS, JUNK),
        "--retries": _mostly(st.integers(0, 3).map(str), INTS, JUNK),
        "--resume": None,
        "--scheduler": st.sampled_from(["tcp://127.0.0.1:1", "", "nowhere"]),
    },
}
#: A tiny valid study (one task, two seeds, runs of a few time-steps) and its faults.
STUDY = """
name = "fuzz"
world = "abstract"
tasks = ["E1"]
seeds = [0, 1]
[orders]
random = 1
[protocol]
max_trials = 2
leave_after = 1
max_steps = 20
"""
STUDY_TEXTS = {
    "study": STUDY,
    "bad-toml": STUDY.replace("[orders]", "[orders"),
    "bad-field": STUDY.replace("[orders]", "colour = 3\n[orders]"),
    "bad-world": STUDY.replace('"abstract"', '"moon"'),
    "bad-task": STUDY.replace('"E1"', '"E9"'),
    "bad-seeds": STUDY.replace("[0, 1]", '"3-1"'),
    "calibration-off-fast": STUDY.replace("[orders]", 'calibration = "family"\n[orders]'),
}


@st.composite
def command_lines(draw, command: str) -> tuple[list[Any], list[str]]:
    """``[command, option, value, ...]`` (paths as (kind, name) to make in the sandbox)."""
    spec = COMMANDS[command]
    chosen = draw(st.lists(st.sampled_from(sorted(spec)), max_size=len(spec) + 1)) if spec else []
    argv: list[Any] = [command]
    if command in ("plot", "explain") and draw(st.integers(0, 9)) > 0:
        argv.append((draw(RUN_KINDS), draw(NAMES)))  # the run folder
    if command == "sweep" and draw(st.integers(0, 9)) > 0:
        argv.append((draw(STUDY_KINDS), draw(NAMES)))  # the study file
    for opt in chosen:
        value = spec[opt]
        if value is None:
            argv.append(opt)
            continue
        v = draw(value)
        if value in (FOLDER_KINDS, RUN_KINDS, FIGURE_KINDS):
            v = (v, draw(NAMES))
            if v[0] == "default":
                continue
        if draw(st.integers(0, 9)) == 0 and isinstance(v, str):
            argv.append(f"{opt}={v}")
        else:
            argv.extend([opt, v])
    extra = []
    if draw(st.integers(0, 5)) == 0:
        extra = [draw(st.one_of(JUNK, st.sampled_from(["--bogus", "-x", "--", "--help"])))]
    return argv, extra


# ----------------------------------------------------------------------------- paths
def _make(kind: str, name: str, box: Path, fixtures: dict[str, Path]) -> str:
    """The path of ``kind`` (made in ``box`` as needed)."""
    if kind in STUDY_TEXTS:
        (box / f"{kind}.toml").write_text(STUDY_TEXTS[kind])
        return str(box / f"{kind}.toml")
    if kind == "binary":
        (box / "binary.toml").write_bytes(b"\xff\xfe\x00junk")
        return str(box / "binary.toml")
    if kind in fixtures:
        dest = box / kind
        if not dest.exists():
            shutil.copytree(fixtures[kind], dest)
        return str(dest)
    if kind in ("file", "under-file", "a-dir", "empty-dir", "foreign"):
        (box / "file").write_text("a file")
        (box / "empty-dir").mkdir(exist_ok=True)
        (box / "foreign").mkdir(exist_ok=True)
        (box / "foreign" / "notes.txt").write_text("mine")
    simple = {
        "new": box / name,
        "nested": box / "a" / "b" / name,
        "empty-dir": box / "empty-dir",
        "a-dir": box / "empty-dir",
        "file": box / "file",
        "under-file": box / "file" / name,
        "foreign": box / "foreign",
        "missing": box / "missing",
        "long": box / ("x" * 300),
        "png": box / f"{name}.png",
        "pdf": box / f"{name}.PDF",
        "svg": box / "a" / f"{name}.svg",
        "bad-suffix": box / f"{name}.xyz",
        "no-suffix": box / name,
        "no-folder": box / "nowhere" / f"{name}.png",
    }
    if kind in simple:
        return str(simple[kind])
    return {"proc": "/proc/x", "empty": "", "nul": str(box / "a\x00b")}[kind]


def _snapshot(box: Path) -> dict[str, tuple[str, int, int]]:
    out = {}
    for dirpath, dirs, files in os.walk(box):
        for d in dirs:
            out[os.path.join(dirpath, d)] = ("dir", 0, 0)
        for f in files:
            p = os.path.join(dirpath, f)
            st_ = os.stat(p)
            out[p] = ("file", st_.st_size, st_.st_mtime_ns)
    return out


def _inside(path: str, roots: list[Path]) -> bool:
    p = Path(path)
    return any(p == r or r in p.parents for r in roots)


def _ancestor(path: str, roots: list[Path]) -> bool:
    p = Path(path)
    return any(p in r.parents for r in roots)


def _allowed(command: str, argv: list[str], paths: list[str], box: Path) -> list[Path]:
    """Where ``argv`` may write: its ``--out`` (or the default), or the run folder's own
    file for plot (figure5.png) and explain (explain.json); ``paths`` are the paths made
    for the example."""
    out = None
    for i, a in enumerate(argv):
        if a == "--out" and i + 1 < len(argv):
            out = argv[i + 1]

    def at(p: str) -> Path:
        return Path(os.path.abspath(box / p))

    if command in ("demo", "run", "compare", "pictures", "sweep"):
        default = {
            "demo": "runs",
            "run": "runs/seeds",
            "compare": "runs/compare",
            "pictures": "docs/images",
            "sweep": "runs/sweep-fuzz",
        }[command]
        return [at(out if out is not None else default)]
    if command == "plot":
        return [at(out)] if out is not None else [at(p) / "figure5.png" for p in paths]
    if command == "explain":
        return [at(p) / "explain.json" for p in paths]
    return []


def _check(
    command: str, argv: list[str], paths: list[str], box: Path, before: dict, after: dict, rc: int
) -> None:
    changed = [p for p in set(before) | set(after) if before.get(p) != after.get(p)]
    if rc == 2:
        assert not changed, f"exit 2 but changed {changed}"
        return
    roots = _allowed(command, argv, paths, box)
    if rc == 0 and roots and "--help" not in argv:  # it did write what it was asked for
        assert any(_inside(p, roots) and after.get(p, ("",))[0] == "file" for p in changed), (
            argv,
            changed,
        )
    for p in changed:
        name = os.path.basename(p)
        temp_of_root = any(
            Path(p).parent == r.parent and name.startswith(f".{r.name}.") for r in roots
        )
        ok = (
            _inside(p, roots)
            or temp_of_root
            or (after.get(p, ("",))[0] == "dir" and _ancestor(p, roots))
        )
        assert ok, f"{argv} wrote {p} outside {roots}"


def _fuzz(command: str, drawn, fixtures: dict[str, Path]) -> None:
    raw, extra = drawn
    tally = TALLY.setdefault(command, {"tried": 0, "exit 0": 0, "exit 2": 0})
    with tempfile.TemporaryDirectory(prefix="aara-fuzz-") as tmp:
        box = Path(tmp)
        paths = [_make(a[0], a[1], box, fixtures) for a in raw if isinstance(a, tuple)]
        made = iter(paths)
        argv = [next(made) if isinstance(a, tuple) else a for a in raw] + list(extra)
        before = _snapshot(box)
        cwd = os.getcwd()
        err, outp = io.StringIO(), io.StringIO()
        os.chdir(box)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(outp):
                rc = main(argv)
        finally:
            os.chdir(cwd)
        after = _snapshot(box)
        tally["tried"] += 1
        tally[f"exit {rc}"] = tally.get(f"exit {rc}", 0) + 1
        assert rc in (0, 2), (argv, rc, err.getvalue())
        assert "Traceback" not in err.getvalue(), (argv, err.getvalue())
        if rc == 2 and argv[1:2] != ["--help"]:
            assert "error" in err.getvalue(), (argv, err.getvalue())
        _check(command, argv, paths, box, before, after, rc)


FUZZ = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_fuzzed_arguments_end_in_0_or_2_and_write_only_into_out(command, fixtures) -> None:
    @FUZZ
    @given(drawn=command_lines(command))
    def fuzz(drawn) -> None:
        _fuzz(command, drawn, fixtures)

    fuzz()
    tally = TALLY[command]
    assert tally["tried"] >= 20 and tally["exit 0"] + tally["exit 2"] == tally["tried"]


def test_fuzz_tally(capsys) -> None:
    """The counts of the examples above (shown with ``pytest -s``)."""
    with capsys.disabled():
        for command, tally in sorted(TALLY.items()):
            print(f"\nfuzz {command}: {tally}")
