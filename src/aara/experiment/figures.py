"""Figure 5 of the paper, drawn from a run record.

Top: the arm's current reaction-state c_A and lability l_A; middle: the hand's c_H and
l_H; bottom: the activity of every abstraction element ever associated (>= α when an NP
was applied). NPs are up (+0.5) and down (−0.5) triangles; environment visits are bands.

A baseline's record (``aara run --learner ...``) is drawn as far as it goes: it has no
lability (its ``l_<unit>`` is NaN: the panel says so), its bottom panel shows the
elements its NPs changed (only those ever active when there are many: a jump of Ashby's
step-function changes all of them), and the rewards Ashby's systems ignore by design are
hollow triangles.

A run perceived with a grid other than the paper's 16 x 12 (``aara run --grid``) names
its elements on its own grid (``g<cell>`` of ``cols * rows`` cells) and says the grid
and P in the title; the paper's figures it is set beside are the paper's, at P = 390.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aara.atomic import atomic_write
from aara.experiment.records import RunRecord, load_run
from aara.perception import PAPER_GRID

ENV_COLOURS = {"E1": "#e8f1fb", "E2": "#fdf0e2", "E3": "#eaf6ea"}
#: A baseline's elements changed by NPs shown one by one up to this many (else those
#: ever active).
MAX_ROWS = 60


def figure5(record: RunRecord | str | Path, path: str | Path | None = None, dpi: int = 130):
    """Draw Figure 5 from a run record; save it to ``path`` if given. Returns the figure.

    A run that did not complete says so under the title (e.g. "interrupted at t = 812");
    a damaged record (:attr:`~aara.experiment.records.RunRecord.problems`) too.

    Raises
    ------
    ValueError
        No time-steps recorded; :class:`~aara.experiment.records.RunRecordError` (a
        ValueError) for a record that lacks what the figure needs.
    FileNotFoundError
        Not a run folder.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = record if isinstance(record, RunRecord) else load_run(record)
    df = rec.steps
    if len(df) == 0:
        raise ValueError(f"{rec.folder} has no time-steps recorded yet")
    units = rec.units
    rec.require_columns(
        ["t", "visit", "env", "occurrence"] + [f"{c}_{u}" for u in units for c in ("ci", "l", "n")],
        "draw Figure 5",
    )
    t = df["t"].to_numpy()
    learner = rec.config.get("learner", "aara")
    is_aara = learner in ("aara", "aara-multiplicative")
    assoc = sorted(
        {k for e in rec.nps() for k in e.get("elements", []) if 0 <= k < rec.n_abstractions}
    )
    changed = len(assoc)
    dense = rec.abstractions()[:, assoc] if assoc else None
    if dense is not None and not is_aara and changed > MAX_ROWS:  # e.g. a jump changes all
        active = np.flatnonzero(dense.max(axis=0) > 0)
        assoc, dense = [assoc[i] for i in active], dense[:, active]
    ignored = [e for e in rec.nps() if e.get("ignored") and isinstance(e.get("t"), int)]

    fig, axes = plt.subplots(
        len(units) + 1,
        1,
        figsize=(13, 2.1 * len(units) + 3.2),
        sharex=True,
        gridspec_kw={"height_ratios": [1] * len(units) + [1.7]},
    )
    _env_bands(axes, df)
    for ax, (unit, states) in zip(axes[:-1], units.items(), strict=False):
        ci = df[f"ci_{unit}"].to_numpy()
        ax.step(t, ci + 1, where="post", color="black", lw=1.0, label=f"c ({unit})")
        ax.set_yticks(range(1, len(states) + 1), [f"{i + 1}: {s}" for i, s in enumerate(states)])
        ax.set_ylim(0.5, len(states) + 0.5)
        ax.set_ylabel(f"c ({unit})")
        lab = ax.twinx()
        lability = df[f"l_{unit}"].to_numpy(dtype=float)
        lab.plot(t, lability, color="tab:red", lw=0.8, alpha=0.8)
        lab.set_ylim(0, 1.05)
        lab.set_ylabel(f"l ({unit})", color="tab:red")
        if np.isnan(lability).all():
            lab.text(
                0.99,
                0.95,
                f"no lability: {learner} has none",
                transform=lab.transAxes,
                ha="right",
                va="top",
                fontsize=8,
                color="tab:red",
            )
        mine = [e for e in ignored if e.get("unit") == unit]
        if mine:
            rows = np.searchsorted(t, [e["t"] for e in mine]).clip(0, len(t) - 1)
            ax.scatter(
                t[rows],
                ci[rows] + 1,
                marker="^",
                s=36,
                facecolor="none",
                edgecolor="tab:green",
                linewidth=0.8,
                zorder=5,
                label="reward ignored by design",
            )
        n = df[f"n_{unit}"].to_numpy()
        for sign, marker, colour in ((1, "^", "tab:green"), (-1, "v", "tab:red")):
            sel = np.sign(n) == sign
            if sel.any():
                ax.scatter(
                    t[sel],
                    ci[sel] + 1,
                    marker=marker,
                    s=36,
                    color=colour,
                    edgecolor="black",
                    linewidth=0.4,
                    zorder=5,
                )
    ax = axes[-1]
    if assoc and dense is not None:
        ax.imshow(
            dense.T,
            aspect="auto",
            interpolation="nearest",
            cmap="Greys",
            vmin=0,
            vmax=1,
            extent=(t[0] - 0.5, t[-1] + 0.5, len(assoc) - 0.5, -0.5),
        )
        step = max(1, len(assoc) // 30)
        ticks = list(range(0, len(assoc), step))
        ax.set_yticks(ticks, [rec.element_name(assoc[i]) for i in ticks], fontsize=7)
    if is_aara:
        ax.set_ylabel(f"associated elements ({len(assoc)})")
    elif len(assoc) < changed:
        ax.set_ylabel(f"changed by NPs: {changed}\n(the {len(assoc)} ever active)", fontsize=8)
    else:
        ax.set_ylabel(f"elements changed by NPs ({changed})", fontsize=8)
    ax.set_xlabel("time-step (0.1 s)")
    s = rec.summary.get("totals", {})
    nps = (
        f"{s.get('steps', len(df))} steps, NPs {s.get('np_total', '?')} "
        f"(+{s.get('np_positive', '?')} / −{s.get('np_negative', '?')}), "
    )
    grid = "" if rec.grid == PAPER_GRID else f", grid {rec.grid} (P = {rec.n_abstractions})"
    where = f"on {rec.config.get('world', '?')}{grid} — seed {rec.config.get('seed', '?')}: "
    if is_aara:
        title = (
            f"AARA {where}{nps}"
            f"{len(assoc)} associated elements   [paper: 5070 steps, 27 NPs (+7 / −20), 27]"
        )
    else:
        title = (
            f"{learner} {where}{nps}{changed} elements changed by NPs"
            "   [paper's AARA: 5070 steps, 27 NPs (+7 / −20)]"
        )
    if rec.status != "complete":
        title += f"\n{rec.describe()}"
    if rec.problems:
        title += f"\nrecord damaged: {len(rec.problems)} problem(s), see aara plot's warnings"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if path is not None:  # via a temporary file: a killed process leaves no half image
        path = Path(path)
        try:
            with atomic_write(path, "wb") as f:
                fig.savefig(f, dpi=dpi, format=path.suffix[1:].lower() or None)
        finally:
            plt.close(fig)
    return fig


def _env_bands(axes, df) -> None:
    visits = df.groupby("visit", sort=True).agg(
        start=("t", "min"),
        end=("t", "max"),
        env=("env", "first"),
        occurrence=("occurrence", "first"),
    )
    for i, row in visits.iterrows():
        colour = ENV_COLOURS.get(row["env"], "#f0f0f0")
        for ax in axes:
            ax.axvspan(row["start"] - 0.5, row["end"] + 0.5, color=colour, lw=0, zorder=0)
        axes[0].text(
            (row["start"] + row["end"]) / 2,
            1.02,
            f"{row['env']}",
            transform=axes[0].get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=7,
        )
        if i:
            for ax in axes:
                ax.axvline(row["start"] - 0.5, color="grey", lw=0.4, zorder=1)
