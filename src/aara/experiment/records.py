"""Run folders: everything one experiment did, written as it happens.

Layout of a run folder::

    RUN/
      config.json     the full configuration: parameters, seed, world, tutor timing,
                      protocol, package versions, command line (written first)
      steps/          the time series, one row per time-step, in Parquet parts of
                      ``flush_every`` rows (part-00000.parquet, ...), written as the run goes
      events.jsonl    one JSON object per line, flushed at once: visit starts and ends,
                      NPs (with the elements they acted on), trial ends, unteachable NPs
      summary.json    the visits and totals; rewritten (atomically) at every visit's end
                      with "status": "running", at the end with "status": "complete"
      model.npz       the model's learned state (aara.model.persist), saved at each visit's
                      end and at the end
      figure5.png     Figure 5, drawn from the record at the end

A run killed midway keeps every finished Parquet part, every event and the last summary;
:func:`load_run` reads such a folder too (``status`` says how far it got).

The time series' columns: ``t``, ``time``, ``visit``, ``env``, ``trial``, ``situation``;
per unit ``c_<unit>`` (state name), ``ci_<unit>`` (index), ``l_<unit>``, ``a_<unit>_<state>``
(activations), ``n_<unit>`` (the NP applied at this step, 0 if none), ``switch_<unit>``,
``want_<unit>`` (the tutor's appropriate reaction; empty where it does not care);
the table: ``<ball>_where``, ``<ball>_x|y|z``, ``arm_nearest``, ``arm_target``,
``arm_settled``, ``hand_state``, ``hand_target``, ``hand_holding``; and the abstractions,
stored sparsely and exactly: ``p_idx`` (indices of non-zero elements) and ``p_val``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from aara.atomic import atomic_write


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to ``path`` via a temporary file and a rename (never half written)."""
    with atomic_write(path, "w") as f:
        json.dump(obj, f, indent=2, default=_json_default)
        f.write("\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


class RunWriter:
    """Writes a run folder as the run goes (see the module docstring).

    Parameters
    ----------
    folder : path
        Created if needed; refuses a folder that already holds a run unless ``overwrite``.
    config : dict
        The full configuration, written to ``config.json`` at once.
    flush_every : int
        Time-steps per Parquet part.
    """

    def __init__(
        self,
        folder: str | Path,
        config: dict[str, Any],
        flush_every: int = 500,
        overwrite: bool = False,
    ) -> None:
        self.folder = Path(folder)
        if (self.folder / "config.json").exists() and not overwrite:
            raise FileExistsError(
                f"{self.folder} already holds a run; choose another --out or remove it"
            )
        (self.folder / "steps").mkdir(parents=True, exist_ok=True)
        for old in (self.folder / "steps").glob("part-*.parquet"):
            old.unlink()
        for name in ("events.jsonl", "summary.json"):
            (self.folder / name).unlink(missing_ok=True)
        write_json_atomic(self.folder / "config.json", config)
        self._rows: list[dict[str, Any]] = []
        self._part = 0
        self.flush_every = flush_every
        self._events = open(self.folder / "events.jsonl", "a", buffering=1)

    def step(self, row: dict[str, Any]) -> None:
        """Record one time-step's row."""
        self._rows.append(row)
        if len(self._rows) >= self.flush_every:
            self.flush()

    def event(self, event: dict[str, Any]) -> None:
        """Record one event (written and flushed at once)."""
        self._events.write(json.dumps(event, default=_json_default) + "\n")
        self._events.flush()

    def flush(self) -> None:
        """Write the buffered rows as a new Parquet part."""
        if not self._rows:
            return
        table = pa.Table.from_pylist(self._rows)
        path = self.folder / "steps" / f"part-{self._part:05d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
        self._part += 1
        self._rows = []

    def summary(self, summary: dict[str, Any]) -> None:
        write_json_atomic(self.folder / "summary.json", summary)

    def close(self) -> None:
        self.flush()
        if not self._events.closed:
            self._events.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class RunRecord:
    """A run folder read back: ``steps`` (a pandas DataFrame), ``events``, ``summary``,
    ``config``."""

    folder: Path
    config: dict[str, Any]
    steps: Any  # pandas.DataFrame
    events: list[dict[str, Any]]
    summary: dict[str, Any]

    @property
    def units(self) -> dict[str, list[str]]:
        return self.config["units"]

    @property
    def n_abstractions(self) -> int:
        return int(self.config["n_abstractions"])

    def abstractions(self, rows: Any = None) -> np.ndarray:
        """The dense (T, P) abstractions of all (or the selected) time-steps."""
        df = self.steps if rows is None else self.steps.loc[rows]
        out = np.zeros((len(df), self.n_abstractions))
        for i, (idx, val) in enumerate(zip(df["p_idx"], df["p_val"], strict=True)):
            out[i, np.asarray(idx, dtype=np.int64)] = val
        return out

    def nps(self) -> list[dict[str, Any]]:
        return [e for e in self.events if e.get("kind") == "np"]


def load_run(folder: str | Path) -> RunRecord:
    """Read a run folder (complete or interrupted).

    Raises
    ------
    FileNotFoundError
        Not a run folder (no ``config.json``).
    """
    import pandas as pd

    folder = Path(folder)
    if not (folder / "config.json").exists():
        raise FileNotFoundError(f"{folder} is not a run folder (no config.json)")
    config = json.loads((folder / "config.json").read_text())
    parts = sorted((folder / "steps").glob("part-*.parquet"))
    if parts:
        steps = pd.concat([pq.read_table(p).to_pandas() for p in parts], ignore_index=True)
    else:
        steps = pd.DataFrame()
    events = []
    ev_path = folder / "events.jsonl"
    if ev_path.exists():
        for line in ev_path.read_text().splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a line cut by a crash: keep what came before
    summary_path = folder / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return RunRecord(folder=folder, config=config, steps=steps, events=events, summary=summary)
