"""How far does accumulation scale? The figures of a sweep's table (``sweep.parquet``).

Everything is read from the table of :mod:`aara.experiment.sweep` (a row per run × task
visit of a cumulative protocol, :func:`aara.experiment.study.cumulative_protocol`); only
the visits a run reached count. One curve per learner (and per setting that varies in
the table: world, max_trials, leave_after). The bands are 95% percentile bootstrap
intervals of the plotted statistic over the runs (1000 resamples, a fixed seed: the same
table gives the same figures).

- **NPs per new task against N** (``new_task_nps.png``): for the N-th task of an order,
  the NPs of its first visit (to learn it, with N - 1 tasks already taught), and the
  probability that it was *right at first sight*: learned on its first visit without
  any NP (constructive overlap: what the earlier tasks left made it right).
- **Revisit NPs against N** (``revisit_nps.png``): after learning the N-th task, the NPs
  of revisiting the N - 1 before it (their sum per run), and the fraction of those
  revisits on which the task was *lost*: the tutor had to correct it (an NP, or an NP
  that could act on nothing; destructive overlap).
- **Survival** (``survival.png``): the probability that a task learned on its first
  visit survives k later tasks: it was lost on none of the k revisits that follow them.
- **Interference** (``interference.png``): for tasks i and j, how often learning j
  undid i: the fraction of runs teaching i before j in which i was lost on its revisit
  in j's round (right after j was learned; the revisits of that round before i's may
  share the blame).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "bootstrap_ci",
    "format_scaling",
    "interference",
    "new_task_curve",
    "revisit_curve",
    "scaling_summary",
    "survival_curve",
    "write_scaling",
]

#: Resamples and seed of the bootstrap bands.
BOOTSTRAP = 1000
BOOTSTRAP_SEED = 0
_SETTINGS = ("world", "max_trials", "leave_after")


def bootstrap_ci(
    values: Any,
    stat: Callable[[np.ndarray], float] = np.mean,
    n: int = BOOTSTRAP,
    level: float = 0.95,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """The percentile bootstrap interval of ``stat`` over ``values`` (NaN, NaN if empty).

    Raises
    ------
    ValueError
        ``n`` < 1 or ``level`` not in (0, 1).
    """
    if n < 1 or not 0 < level < 1:
        raise ValueError(f"need n >= 1 and 0 < level < 1, got n={n}, level={level}")
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n, x.size))
    if stat is np.mean:
        stats = x[idx].mean(axis=1)
    else:
        stats = np.array([stat(x[i]) for i in idx])
    lo, hi = np.percentile(stats, [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)


def _point(values: Any) -> dict[str, Any]:
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "lo": None, "hi": None}
    lo, hi = bootstrap_ci(x)
    return {"n": int(x.size), "mean": float(x.mean()), "lo": lo, "hi": hi}


def groups(table: Any) -> dict[str, Any]:
    """The table's rows by curve: learner, plus each setting that varies in the table."""
    varying = [c for c in _SETTINGS if table[c].nunique() > 1]
    out: dict[str, Any] = {}
    keys = ["learner", *varying]
    for key, rows in table.groupby(keys, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        label = str(key[0]) + "".join(f" {c}={v}" for c, v in zip(varying, key[1:], strict=True))
        out[label] = rows
    return out


def new_task_curve(rows: Any) -> dict[int, dict[str, Any]]:
    """Per N (the task's position): its first visit's NPs and P(right at first sight)."""
    new = rows[(rows["kind"] == "new") & rows["reached"]]
    out = {}
    for n, r in new.groupby("position"):
        out[int(n)] = {
            "nps": _point(r["np_total"].to_numpy(dtype=float)),
            "right_first": _point(r["right_first"].to_numpy(dtype=float)),
            "learned": float(r["learned"].mean()),
        }
    return out


def revisit_curve(rows: Any) -> dict[int, dict[str, Any]]:
    """Per N >= 2 (the round): the NPs of revisiting the N - 1 earlier tasks (their sum
    per run, for the runs that reached every revisit of the round), and the fraction of
    revisits lost."""
    rev = rows[(rows["kind"] == "revisit") & rows["reached"]]
    out = {}
    for n, r in rev.groupby("round"):
        per_run = r.groupby("run_id")
        complete = per_run.size() == int(n) - 1
        sums = per_run["np_total"].sum()[complete]
        out[int(n)] = {
            "nps": _point(sums.to_numpy(dtype=float)),
            "lost": _point(r["lost"].to_numpy(dtype=float)),
        }
    return out


def survival_curve(rows: Any) -> dict[int, dict[str, Any]]:
    """Per k >= 0: P(a task learned on its first visit is lost on none of its first k
    revisits), over the (run, task) pairs that reached k revisits."""
    reached = rows[rows["reached"]]
    firsts = reached[(reached["kind"] == "new") & reached["learned"]]
    rev = reached[reached["kind"] == "revisit"]
    lost_at: dict[tuple[str, str], list[bool]] = {}
    ordered = rev.sort_values("later_tasks", kind="stable")[["run_id", "env", "lost"]]
    for run, env, lost in ordered.itertuples(index=False):
        lost_at.setdefault((run, env), []).append(bool(lost))
    most = int(rows["n_tasks"].max()) - 1 if len(rows) else 0
    out = {}
    for k in range(most + 1):
        vals = []
        for run, env in firsts[["run_id", "env"]].itertuples(index=False):
            seq = lost_at.get((run, env), [])
            if len(seq) >= k:
                vals.append(0.0 if any(seq[:k]) else 1.0)
        out[k] = _point(vals)
    return out


def interference(rows: Any) -> dict[str, dict[str, dict[str, Any]]]:
    """``M[i][j]``: of the runs teaching i before j (i reached on its revisit in j's
    round), the fraction in which i was lost there, and how many runs (``n``)."""
    reached = rows[rows["reached"]]
    new = reached[reached["kind"] == "new"][["run_id", "round", "env"]]
    rev = reached[reached["kind"] == "revisit"][["run_id", "round", "env", "lost"]]
    both = rev.merge(new, on=["run_id", "round"], suffixes=("_i", "_j"))
    tasks = sorted(set(rows["env"]))
    out: dict[str, dict[str, dict[str, Any]]] = {i: {} for i in tasks}
    for (i, j), r in both.groupby(["env_i", "env_j"]):
        out[str(i)][str(j)] = {"n": len(r), "p": float(r["lost"].astype(float).mean())}
    return out


def scaling_summary(table: Any) -> dict[str, Any]:
    """``scaling.json``: per curve, the four figures' numbers."""
    out: dict[str, Any] = {
        "runs": int(table["run_id"].nunique()),
        "bootstrap": {"resamples": BOOTSTRAP, "seed": BOOTSTRAP_SEED, "level": 0.95},
        "curves": {},
    }
    for label, rows in groups(table).items():
        out["curves"][label] = {
            "runs": int(rows["run_id"].nunique()),
            "new_task": new_task_curve(rows),
            "revisit": revisit_curve(rows),
            "survival": survival_curve(rows),
            "interference": interference(rows),
        }
    return out


def format_scaling(summary: dict[str, Any]) -> str:
    """A few lines per curve: by N, NPs to learn the new task, P(right at first sight),
    revisit NPs and P(lost); and survival."""

    def num(p: dict[str, Any] | None, pct: bool = False) -> str:
        if not p or p.get("mean") is None:
            return "-"
        if pct:
            return f"{100 * p['mean']:.0f}%"
        return f"{p['mean']:.1f} [{p['lo']:.1f}, {p['hi']:.1f}]"

    lines = []
    for label, c in summary["curves"].items():
        lines.append(f"{label} ({c['runs']} runs)")
        lines.append(
            f"  {'N':>3}  {'NPs, new task [95% CI]':<26}{'right 1st':>10}  "
            f"{'NPs, revisits [95% CI]':<26}{'lost':>6}"
        )
        for n in sorted(set(c["new_task"]) | set(c["revisit"]), key=int):
            new, rev = c["new_task"].get(n, {}), c["revisit"].get(n, {})
            lines.append(
                f"  {n:>3}  {num(new.get('nps')):<26}{num(new.get('right_first'), True):>10}  "
                f"{num(rev.get('nps')):<26}{num(rev.get('lost'), True):>6}"
            )
        surv = ", ".join(f"k={k}: {num(v, True)}" for k, v in c["survival"].items())
        lines.append(f"  P(a task survives k later tasks): {surv}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- figures
def _save(fig: Any, path: Path, dpi: int = 130) -> None:
    import matplotlib.pyplot as plt

    from aara.atomic import atomic_write

    try:
        with atomic_write(path, "wb") as f:
            fig.savefig(f, dpi=dpi, format="png")
    finally:
        plt.close(fig)


def _curve(ax: Any, curve: dict[int, dict[str, Any]], key: str | None, label: str, c: Any) -> None:
    xs = sorted(curve)
    pts = [curve[x][key] if key else curve[x] for x in xs]
    keep = [(x, p) for x, p in zip(xs, pts, strict=True) if p["n"]]
    if not keep:
        return
    x = np.array([k for k, _ in keep], dtype=float)
    mean = np.array([p["mean"] for _, p in keep])
    lo = np.array([p["lo"] for _, p in keep])
    hi = np.array([p["hi"] for _, p in keep])
    ax.plot(x, mean, marker="o", ms=4, lw=1.5, color=c, label=label)
    ax.fill_between(x, lo, hi, color=c, alpha=0.2, lw=0)


def draw_figures(summary: dict[str, Any], out: str | Path) -> list[Path]:
    """The four PNGs of the module docstring into the folder ``out``; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    curves = summary["curves"]
    colours = plt.get_cmap("tab10")
    paths = []

    def pair(name: str, part: str, left: tuple[str, str], right: tuple[str, str], title: str):
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        for j, (label, c) in enumerate(curves.items()):
            _curve(axes[0], c[part], left[0], label, colours(j % 10))
            _curve(axes[1], c[part], right[0], label, colours(j % 10))
        axes[0].set_ylabel(left[1])
        axes[1].set_ylabel(right[1])
        axes[1].set_ylim(-0.03, 1.03)
        for ax in axes:
            ax.set_xlabel("N: tasks taught so far")
            ax.xaxis.get_major_locator().set_params(integer=True)
            ax.grid(alpha=0.3)
        if axes[0].get_legend_handles_labels()[0]:
            axes[0].legend(fontsize=8)
        fig.suptitle(title + " (mean, band: 95% bootstrap CI)", fontsize=10)
        fig.tight_layout()
        _save(fig, out / name)
        paths.append(out / name)

    pair(
        "new_task_nps.png",
        "new_task",
        ("nps", "NPs to learn the N-th task (first visit)"),
        ("right_first", "P(right at first sight: no NP)"),
        "Learning the N-th task",
    )
    pair(
        "revisit_nps.png",
        "revisit",
        ("nps", "NPs to revisit the N - 1 earlier tasks"),
        ("lost", "P(an earlier task lost on revisit)"),
        "Revisiting after the N-th task",
    )

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for j, (label, c) in enumerate(curves.items()):
        _curve(ax, c["survival"], None, label, colours(j % 10))
    ax.set_xlabel("k: later tasks taught")
    ax.set_ylabel("P(task not lost on any of its k revisits)")
    ax.set_ylim(-0.03, 1.03)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("Survival of a learned task (mean, band: 95% bootstrap CI)", fontsize=10)
    fig.tight_layout()
    _save(fig, out / "survival.png")
    paths.append(out / "survival.png")

    labels = list(curves)
    n_max = max((len(curves[label]["interference"]) for label in labels), default=1)
    side = max(4.0, 0.5 * n_max + 1.5)  # a cell of about half an inch: 12 tasks stay legible
    fig, axes = plt.subplots(
        1, len(labels), figsize=(side * len(labels) + 1.5, side + 1.2), squeeze=False
    )
    for ax, label in zip(axes[0], labels, strict=True):
        m = curves[label]["interference"]
        tasks = sorted(m)
        grid = np.full((len(tasks), len(tasks)), np.nan)
        small = len(tasks) > 6  # many tasks: the fraction only, the counts are in scaling.json
        for a, i in enumerate(tasks):
            for b, j in enumerate(tasks):
                cell = m[i].get(j)
                if cell:
                    grid[a, b] = cell["p"]
                    ax.text(
                        b,
                        a,
                        f"{cell['p']:.2f}" if small else f"{cell['p']:.2f}\nn={cell['n']}",
                        ha="center",
                        va="center",
                        fontsize=6 if small else 7,
                        color="white" if cell["p"] > 0.6 else "black",
                    )
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="Reds")
        ax.set_xticks(range(len(tasks)), tasks, fontsize=7, rotation=60, ha="right")
        ax.set_yticks(range(len(tasks)), tasks, fontsize=7)
        ax.set_xlabel("j: the task just learned")
        if ax is axes[0][0]:
            ax.set_ylabel("i: the earlier task")
        ax.set_title(label, fontsize=9)
    fig.tight_layout(rect=(0, 0, 0.92, 0.95))
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.6, label="P(learning j undid i)")
    fig.suptitle("Interference: how often learning j undid i", fontsize=10)
    _save(fig, out / "interference.png")
    paths.append(out / "interference.png")
    return paths


def write_scaling(table: Any, out: str | Path) -> dict[str, Any]:
    """``scaling.json`` and the four figures of ``table`` into the folder ``out``; returns
    ``scaling.json``'s content."""
    from aara.experiment.records.base import write_json_atomic

    summary = scaling_summary(table)
    write_json_atomic(Path(out) / "scaling.json", summary)
    draw_figures(summary, out)
    return summary
