"""The fast world's calibration: what the simulated eye sees and how long things take.

A :class:`Calibration` is built from MuJoCo run records (each run folder's
``steps/*.parquet``: per time-step the perception ``p`` and the scene) by
:func:`build_calibration` (``aara calibrate --from RUN_FOLDERS... --out FILE``). It holds:

- **the eye**: for each ball colour and *eye key* (the ball's place, the arm's phase, the
  hand's phase; see :func:`ball_key`, :func:`arm_key`, :func:`hand_key`) the pixel count of
  that colour in each of the 192 cells of the 16 x 12 grid (a cell of the 320 x 240 frame
  is 20 x 20 = 400 px; perception's element is count / 400, so a painted image reproduces
  it exactly); the element-wise median over every time-step seen in that state;
- **the hand's sense** (``p0`` ... ``p5``) per hand key, the median likewise;
- **timings** (time-steps of 0.1 s): each arm move per (from, to, carrying, started at
  rest) — when the arm is nearest its target and when it has settled; the hand's closing
  and opening, with and without a ball (when it grasps, when it lets go, when it stops);
  and each ball's roll as the sequence of places MuJoCo reported, per (start, end);
- **provenance**: the records it was built from (folder, seed, world versions, steps) and
  the package's version.

The element values are taken as recorded, never tuned; nothing of the model or the tutor
is calibrated. See ``docs/fast-world.md``.

State keys, per time-step ``t`` of a record: ``p(t)`` is perceived at the start of step
``t``, i.e. on the table as it was after step ``t - 1`` (the scene columns of row
``t - 1``) and the tutor's actions then (a ball put or taken away shows in row ``t``).
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aara.world.base import BALLS

#: Format of the calibration file (bumped when keys or arrays change meaning).
FORMAT = 1
#: Pixels of one grid cell of the 320 x 240 eye (20 x 20).
CELL_AREA = 400
N_CELLS = 192
N_PROPRIO = 6
GREEN0, BLUE0 = 6, 198
#: Where a ball starts a roll (released from the hand, falling from the palm, or rolling
#: into POS3 from POS4 when POS3 is freed).
ROLL_ORIGINS = ("held", "POS5", "POS4")
#: A roll ends once the ball has stayed at one place this many time-steps.
ROLL_STABLE = 5
#: The columns a record must have.
COLUMNS = (
    "t",
    "green_where",
    "blue_where",
    "arm_nearest",
    "arm_target",
    "arm_settled",
    "hand_state",
    "hand_target",
    "hand_holding",
    "p_idx",
    "p_val",
)


class CalibrationError(ValueError):
    """A calibration file or a record folder that cannot be used (names the file)."""


# ---------------------------------------------------------------------- keys
def arm_key(settled: bool, target: str, start: str, age: int, clean: bool) -> str:
    """The arm's phase: ``at:POS1`` at rest, or ``mv:FROM:TO:AGE:c|i`` while moving
    (``AGE`` time-steps since the move began; ``c`` it began at rest, ``i`` it interrupted
    another move)."""
    if settled:
        return f"at:{target}"
    return f"mv:{start}:{target}:{age}:{'c' if clean else 'i'}"


def hand_key(moving: bool, target: str, age: int, held_at_start: bool, holding: bool) -> str:
    """The hand's phase: ``open``/``closed`` at rest (``+`` holding a ball), or
    ``TARGET:AGE:S:N`` while moving (``S``/``N``: 1 if it held a ball when the motion began
    / holds one now)."""
    if not moving:
        return f"{target}{'+' if holding else ''}"
    return f"{target}:{age}:{int(held_at_start)}:{int(holding)}"


def ball_key(where: str, roll: tuple[str, str, int] | None = None) -> str:
    """A ball's place: its ``where``, or ``roll:ORIGIN:END:AGE`` during a roll."""
    if roll is not None:
        return f"roll:{roll[0]}:{roll[1]}:{roll[2]}"
    return where


def eye_key(colour: str, ball: str, arm: str, hand: str) -> str:
    """The key of one ball's image: ``colour|ball|arm|hand``."""
    return f"{colour}|{ball}|{arm}|{hand}"


# ---------------------------------------------------------------------- the table
@dataclass
class Calibration:
    """The fast world's eye and timings (see the module docstring).

    Attributes
    ----------
    eye : dict of str to numpy.ndarray
        Eye key → uint16 pixel counts of the ball's colour in the 192 cells.
    eye_n : dict of str to int
        Eye key → how many time-steps of the records it was seen in.
    proprio : dict of str to numpy.ndarray
        Hand key → the 6 proprioceptive elements.
    timings : dict
        ``arm``: ``"FROM>TO|carry|clean"`` → [steps to nearest, steps to settled];
        ``hand``: durations (``close``, ``grasp``, ``close_grasp``, ``open``,
        ``open_grasp``, ``release``); ``roll``: ``"ORIGIN>END"`` → the list of places of
        the roll, one per time-step.
    provenance : dict
        The records it was built from and the versions.
    """

    eye: dict[str, np.ndarray]
    eye_n: dict[str, int]
    proprio: dict[str, np.ndarray]
    timings: dict[str, Any]
    provenance: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str | Path) -> Path:
        """Write the table as a compressed ``.npz`` (arrays and JSON strings only)."""
        path = Path(path)
        keys = sorted(self.eye)
        pkeys = sorted(self.proprio)
        np.savez_compressed(
            path,
            format=np.array(FORMAT),
            eye_keys=np.array(keys, dtype=str),
            eye_counts=np.stack([self.eye[k] for k in keys]).astype(np.uint16),
            eye_n=np.array([self.eye_n[k] for k in keys], dtype=np.int64),
            proprio_keys=np.array(pkeys, dtype=str),
            proprio=np.stack([self.proprio[k] for k in pkeys]).astype(np.float64),
            timings=np.array(json.dumps(self.timings, sort_keys=True)),
            provenance=np.array(json.dumps(self.provenance, sort_keys=True)),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a table written by :meth:`save`.

        Raises
        ------
        CalibrationError
            The file is missing, not such a table, of another format, or inconsistent.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise CalibrationError(f"calibration file {path}: not found") from None
        except Exception as exc:  # not an npz, truncated, ...
            raise CalibrationError(
                f"calibration file {path}: not a calibration table ({exc})"
            ) from None
        need = ("format", "eye_keys", "eye_counts", "eye_n", "proprio_keys", "proprio")
        missing = [k for k in (*need, "timings", "provenance") if k not in data]
        if missing:
            raise CalibrationError(f"calibration file {path}: missing {missing}")
        if int(data["format"]) != FORMAT:
            raise CalibrationError(
                f"calibration file {path}: format {int(data['format'])}, expected {FORMAT}"
            )
        keys, counts = data["eye_keys"], data["eye_counts"]
        if (
            counts.ndim != 2
            or counts.shape != (len(keys), N_CELLS)
            or len(data["eye_n"]) != len(keys)
        ):
            raise CalibrationError(f"calibration file {path}: eye arrays of mismatched shapes")
        if counts.size and int(counts.max()) > CELL_AREA:
            raise CalibrationError(f"calibration file {path}: a cell count above {CELL_AREA}")
        pk, pv = data["proprio_keys"], data["proprio"]
        if pv.ndim != 2 or pv.shape != (len(pk), N_PROPRIO):
            raise CalibrationError(f"calibration file {path}: proprio arrays of mismatched shapes")
        try:
            timings = json.loads(str(data["timings"]))
            provenance = json.loads(str(data["provenance"]))
        except json.JSONDecodeError as exc:
            raise CalibrationError(f"calibration file {path}: bad JSON ({exc})") from None
        for part in ("arm", "hand", "roll"):
            if part not in timings:
                raise CalibrationError(f"calibration file {path}: no {part} timings")
        return cls(
            eye={str(k): counts[i].astype(np.uint16) for i, k in enumerate(keys)},
            eye_n={str(k): int(n) for k, n in zip(keys, data["eye_n"], strict=True)},
            proprio={str(k): pv[i].astype(np.float64) for i, k in enumerate(pk)},
            timings=timings,
            provenance=provenance,
        )


#: The calibration tables shipped with the package, by name: ``"default"`` (built from the
#: E1-E3 MuJoCo records; the fast world's table unless it is given another) and
#: ``"family"`` (the same records, plus those of the task family's calibration set for the
#: states they lack; ``docs/fast-world.md``, "The family on the fast world"). A study or a
#: run chooses one by name (``calibration="family"``).
CALIBRATIONS = ("default", "family")
_TABLE_FILES = {"default": "fast_calibration.npz", "family": "fast_calibration_family.npz"}


def default_path() -> Path:
    """The calibration table shipped with the package (the ``"default"`` table)."""
    return table_path("default")


def table_path(name: str) -> Path:
    """The file of the shipped table ``name`` (a name of :data:`CALIBRATIONS`).

    Raises
    ------
    CalibrationError
        ``name`` is not a shipped table.
    """
    if not isinstance(name, str) or name not in _TABLE_FILES:
        raise CalibrationError(
            f"unknown calibration table {name!r}; the shipped tables are {', '.join(CALIBRATIONS)}"
        )
    return Path(__file__).parent / "data" / _TABLE_FILES[name]


def resolve_calibration(calibration: str | Path) -> Path:
    """The file of a calibration given by name or file: a name of :data:`CALIBRATIONS` (a
    ``str``; a name wins over a file of the same name) is its shipped table, anything else
    an existing file.

    Raises
    ------
    CalibrationError
        Neither a shipped table's name nor an existing file (the message lists the names);
        not a ``str`` or path.
    """
    if isinstance(calibration, str) and calibration in _TABLE_FILES:
        return table_path(calibration)
    if not isinstance(calibration, (str, Path)) or not str(calibration).strip():
        raise CalibrationError(
            f"calibration must be a table's name ({', '.join(CALIBRATIONS)}) or a file, "
            f"got {calibration!r}"
        )
    path = Path(calibration)
    if not path.is_file():
        raise CalibrationError(
            f"calibration {str(calibration)!r} is neither a shipped table "
            f"({', '.join(CALIBRATIONS)}) nor an existing file"
        )
    return path


def file_digest(path: str | Path) -> str:
    """The first 12 hex digits of the SHA-256 of a file's bytes (how the fast world names
    its table in :attr:`~aara.world.base.WorldInfo.versions`, ``"calibration"``)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def calibration_record(calibration: str | Path | None) -> dict[str, str] | None:
    """What a run records of the calibration it was given: ``{"table": NAME, "sha256":
    DIGEST}`` for a shipped table, ``{"file": FILE_NAME, "sha256": DIGEST}`` for a file
    (its name only: the digest is what identifies it, wherever it is), None for none (the
    fast world's own choice: ``AARA_FAST_CALIBRATION``, else the default table). The
    digest is :func:`file_digest`'s, as the world's ``versions`` records it; a table whose
    contents change is recorded differently.

    Raises
    ------
    CalibrationError
        See :func:`resolve_calibration`.
    """
    if calibration is None:
        return None
    path = resolve_calibration(calibration)
    try:
        digest = file_digest(path)
    except OSError as exc:
        raise CalibrationError(f"calibration file {path}: cannot be read ({exc})") from None
    if isinstance(calibration, str) and calibration in _TABLE_FILES:
        return {"table": calibration, "sha256": digest}
    return {"file": path.name, "sha256": digest}


# ---------------------------------------------------------------------- records → states
def _load_record(folder: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    import pyarrow.parquet as pq

    parts = sorted((folder / "steps").glob("*.parquet"))
    if not parts:
        raise CalibrationError(f"record folder {folder}: no steps/*.parquet")
    try:
        config = json.loads((folder / "config.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CalibrationError(f"record folder {folder}: no readable config.json ({exc})") from None
    if config.get("world") != "mujoco":
        raise CalibrationError(
            f"record folder {folder}: world {config.get('world')!r}, a calibration needs "
            "MuJoCo records"
        )
    tables = [pq.read_table(p, columns=list(COLUMNS)) for p in parts]
    rows: list[dict[str, Any]] = []
    for tab in tables:
        rows.extend(tab.to_pylist())
    rows.sort(key=lambda r: r["t"])
    if [r["t"] for r in rows] != list(range(len(rows))):
        raise CalibrationError(f"record folder {folder}: its time-steps are not 0..n-1")
    return rows, config


def _tutor_moved(before: str, after: str) -> bool:
    """A change of a ball's place that only the tutor's hand makes (seen at once)."""
    return (
        after == "out"
        or before == "out"
        or (after in ("POS1", "POS3", "POS5") and before not in ("held", "rolling"))
    )


@dataclass
class _Track:
    """The phases of one record, time-step by time-step (the state ``p(t)`` was seen in)."""

    arm: list[str]
    hand: list[str]
    balls: dict[str, list[str]]


def _states(rows: Sequence[dict[str, Any]]) -> tuple[_Track, dict[str, list]]:
    """The eye keys of every ``p(t)`` of a record, and the timing samples it shows."""
    n = len(rows)
    samples: dict[str, list] = defaultdict(list)
    # the scene after each step (row j), with ages; index j + 1 is the state p(j + 1) saw
    arm_after, hand_after = [], []
    a_start, a_from, a_clean = -1, "POS5", True
    h_start, h_held0 = -1, False
    prev = {"arm_target": "POS5", "arm_nearest": "POS5", "arm_settled": True,
            "hand_target": "open", "hand_state": "open", "hand_holding": ""}  # fmt: skip
    move_open: dict[str, Any] | None = None
    hand_open: dict[str, Any] | None = None
    for j, r in enumerate(rows):
        if r["arm_target"] != prev["arm_target"]:
            if move_open is not None:
                move_open = None  # interrupted: no timing sample
            a_start, a_from, a_clean = j, prev["arm_nearest"], bool(prev["arm_settled"])
            move_open = {
                "key": f"{a_from}>{r['arm_target']}|{int(bool(prev['hand_holding']))}"
                f"|{int(a_clean)}",
                "near": None,
            }
        age = j - a_start + 1
        if move_open is not None:
            if move_open["near"] is None and r["arm_nearest"] == r["arm_target"]:
                move_open["near"] = age
            if r["arm_settled"]:
                samples["arm:" + move_open["key"]].append([move_open["near"] or age, age])
                move_open = None
        arm_after.append(arm_key(bool(r["arm_settled"]), r["arm_target"], a_from, age, a_clean))
        if r["hand_target"] != prev["hand_target"]:
            h_start, h_held0 = j, bool(prev["hand_holding"])
            hand_open = {
                "target": r["hand_target"],
                "held0": h_held0,
                "clean": prev["hand_state"] != "moving",
                "change": None,
            }
        hage = j - h_start + 1
        holding = bool(r["hand_holding"])
        if hand_open is not None:
            if hand_open["change"] is None and holding != hand_open["held0"]:
                hand_open["change"] = hage
            if r["hand_state"] != "moving" and hand_open["clean"]:
                kind = "close" if hand_open["target"] == "closed" else "open"
                samples[f"hand:{kind}:{int(hand_open['held0'])}:{int(holding)}"].append(
                    [hand_open["change"] or 0, hage]
                )
                hand_open = None
            elif r["hand_state"] != "moving":
                hand_open = None
        hand_after.append(
            hand_key(r["hand_state"] == "moving", r["hand_target"], hage, h_held0, holding)
        )
        prev = r
    # the balls: places seen by p(t), rolls tracked as episodes
    balls: dict[str, list[str]] = {}
    for ball in BALLS:
        col = f"{ball}_where"
        seen = [rows[0][col]]
        for t in range(1, n):
            before, after = rows[t - 1][col], rows[t][col]
            seen.append(after if _tutor_moved(before, after) else before)
        keys = list(seen)
        t = 1
        while t < n:
            origin = seen[t - 1]
            if (origin in ROLL_ORIGINS and seen[t] == "rolling") or (
                origin == "held" and seen[t] in ("POS1", "POS6")
            ):
                # a roll from t: until the ball stays ROLL_STABLE steps at one place
                end = t
                while end < n and seen[end] not in ("held", "out"):
                    if seen[end] != "rolling" and all(
                        seen[k] == seen[end] for k in range(end, min(n, end + ROLL_STABLE))
                    ):
                        break
                    end += 1
                if end >= n or seen[end] in ("held", "out"):
                    t = end + 1
                    continue
                dest = seen[end]
                if origin == "POS4" and dest != "POS3":
                    t = end + 1
                    continue
                for k in range(t, end):
                    keys[k] = ball_key("", (origin, dest, k - t + 1))
                samples[f"roll:{origin}>{dest}"].append(tuple(seen[t:end]))
                t = end + 1
            else:
                t += 1
        balls[ball] = keys
    arm = ["at:POS5", *arm_after[:-1]]
    hand = ["open", *hand_after[:-1]]
    return _Track(arm, hand, balls), samples


def _median_counts(stack: list[np.ndarray]) -> np.ndarray:
    return np.round(np.median(np.stack(stack), axis=0)).astype(np.uint16)


def build_calibration(folders: Iterable[str | Path]) -> Calibration:
    """Build the fast world's calibration from MuJoCo run folders.

    Parameters
    ----------
    folders : iterable of path
        Run folders (each with ``config.json`` and ``steps/*.parquet``) of runs on the
        ``mujoco`` world.

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        No folder, a folder that is not a MuJoCo record, or a record whose eye is not the
        320 x 240 one (an element that is not a whole number of pixels of 400).
    """
    from importlib.metadata import version  # not ``aara.__version__``: aara imports the model

    folders = [Path(f) for f in folders]
    if not folders:
        raise CalibrationError("no record folders given")
    eye_obs: dict[str, list[np.ndarray]] = defaultdict(list)
    prop_obs: dict[str, list[np.ndarray]] = defaultdict(list)
    samples: dict[str, list] = defaultdict(list)
    records = []
    for folder in folders:
        rows, config = _load_record(folder)
        track, s = _states(rows)
        for k, v in s.items():
            samples[k].extend(v)
        for t, r in enumerate(rows):
            idx = np.asarray(r["p_idx"], dtype=np.int64)
            val = np.asarray(r["p_val"], dtype=np.float64)
            p = np.zeros(GREEN0 + 2 * N_CELLS)
            p[idx] = val
            counts = p[GREEN0:] * CELL_AREA
            whole = np.round(counts)
            if np.abs(counts - whole).max() > 1e-6:
                raise CalibrationError(
                    f"record folder {folder}: step {t}: an element is not a whole number of "
                    f"pixels of {CELL_AREA} (not the 320 x 240 eye)"
                )
            prop_obs[track.hand[t]].append(p[:GREEN0])
            for ball, off in (("green", 0), ("blue", N_CELLS)):
                where = track.balls[ball][t]
                if where == "out":
                    continue
                key = eye_key(ball, where, track.arm[t], track.hand[t])
                eye_obs[key].append(whole[off : off + N_CELLS].astype(np.int64))
        records.append(
            {
                "folder": str(folder),
                "seed": config.get("seed"),
                "learner": config.get("learner"),
                "steps": len(rows),
                "world_info": config.get("world_info", {}),
            }
        )
    eye = {k: _median_counts(v) for k, v in eye_obs.items()}
    proprio = {k: np.median(np.stack(v), axis=0) for k, v in prop_obs.items()}
    return Calibration(
        eye=eye,
        eye_n={k: len(v) for k, v in eye_obs.items()},
        proprio=proprio,
        timings=_timings(samples),
        provenance={
            "records": records,
            "aara": version("aara"),
            "method": "element-wise median of the recorded p per state key",
            "format": FORMAT,
        },
    )


def extend_calibration(base: Calibration, extra: Calibration) -> Calibration:
    """``base`` with the states only ``extra`` has: every eye state, hand state, arm move,
    hand timing and roll of ``extra`` whose key ``base`` lacks is added; a key both have
    keeps ``base``'s value (so what ``base``'s records visit looks and times the same).

    ``provenance`` lists ``base``'s records, then ``extra``'s with ``"new states only"``.
    """
    if base.provenance.get("format") != extra.provenance.get("format"):
        raise CalibrationError(
            f"extend_calibration: tables of formats {base.provenance.get('format')!r} and "
            f"{extra.provenance.get('format')!r}"
        )
    timings = {part: {**extra.timings.get(part, {}), **base.timings[part]} for part in base.timings}
    added = [{**r, "new states only": True} for r in extra.provenance.get("records", [])]
    return Calibration(
        eye={**extra.eye, **base.eye},
        eye_n={**extra.eye_n, **base.eye_n},
        proprio={**extra.proprio, **base.proprio},
        timings=timings,
        provenance={
            **base.provenance,
            "records": [*base.provenance.get("records", []), *added],
            "method": base.provenance.get("method", "")
            + "; the records marked 'new states only' add the states the others lack",
        },
    )


def _timings(samples: dict[str, list]) -> dict[str, Any]:
    arm: dict[str, list[int]] = {}
    hand: dict[str, list[int]] = {}
    roll: dict[str, list[str]] = {}
    for k, v in sorted(samples.items()):
        kind, _, rest = k.partition(":")
        if kind == "arm":
            a = np.asarray(v)
            arm[rest] = [int(np.round(np.median(a[:, 0]))), int(np.round(np.median(a[:, 1])))]
        elif kind == "hand":
            a = np.asarray(v)
            hand[rest] = [int(np.round(np.median(a[:, 0]))), int(np.round(np.median(a[:, 1])))]
        elif kind == "roll":
            counts = Counter(v)
            best = max(counts.items(), key=lambda kv: (kv[1], -len(kv[0]), kv[0]))[0]
            roll[rest] = list(best)
    return {"arm": arm, "hand": hand, "roll": roll}


def main(argv: list[str] | None = None) -> int:
    """``aara calibrate``: rebuild the fast world's calibration table from MuJoCo records."""
    import argparse

    ap = argparse.ArgumentParser(
        prog="aara calibrate",
        description="Rebuild the fast world's calibration (its eye and timings) from MuJoCo "
        "run records.",
    )
    ap.add_argument(
        "--from",
        dest="folders",
        nargs="+",
        required=True,
        metavar="RUN_FOLDER",
        help="run folders of MuJoCo runs (each with config.json and steps/)",
    )
    ap.add_argument(
        "--add-from",
        dest="extra",
        nargs="+",
        default=[],
        metavar="RUN_FOLDER",
        help="more MuJoCo run folders that only add the states the --from records lack "
        "(a state both have keeps the --from records' value)",
    )
    ap.add_argument(
        "--out", default=None, help=f"where to write the table (default: {default_path()})"
    )
    args = ap.parse_args(argv)
    try:
        cal = build_calibration(args.folders)
        if args.extra:
            cal = extend_calibration(cal, build_calibration(args.extra))
    except CalibrationError as exc:
        ap.exit(2, f"aara calibrate: {exc}\n")
    out = Path(args.out) if args.out else default_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    cal.save(out)
    steps = sum(r["steps"] for r in cal.provenance["records"])
    print(
        f"{out}: {len(cal.eye)} eye states, {len(cal.proprio)} hand states, "
        f"{len(cal.timings['arm'])} arm moves, from {len(args.folders) + len(args.extra)} "
        f"records ({steps} steps)"
    )
    return 0
