"""Many seeds: run them in parallel processes and aggregate their figures (``aara run``)."""

from __future__ import annotations

import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from aara.experiment.loop import PAPER
from aara.experiment.records import write_json_atomic

#: The figures compared across seeds, as (key in summary["totals"], label).
METRICS = (
    ("steps", "time-steps"),
    ("np_total", "NPs"),
    ("np_positive", "NPs +"),
    ("np_negative", "NPs -"),
    ("revisit_nps", "NPs on later visits"),
    ("associated_elements", "associated elements"),
    ("unteachable", "unteachable NPs"),
    ("trials_reset", "trials reset"),
    ("wall_time_s", "wall time per seed (s)"),
)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"3"``, ``"0,2,5-7"`` → a list of seeds."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"seeds must look like 0-9 or 0,2,5-7, got {text!r}") from None
    if not out or min(out) < 0:
        raise ValueError(f"seeds must be non-negative integers, got {text!r}")
    return sorted(set(out))


def _one(kwargs: dict[str, Any]) -> dict[str, Any]:
    from aara.experiment.run import run_experiment

    return run_experiment(**kwargs)


def run_seeds(
    out: str | Path, seeds: list[int], jobs: int = 2, echo=print, **kwargs: Any
) -> dict[str, Any]:
    """Run ``seeds`` (each in ``out/seed-N``) in ``jobs`` processes; aggregate; return it."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summaries: dict[int, dict[str, Any]] = {}
    failures: dict[int, str] = {}
    t0 = time.perf_counter()
    tasks = {s: {"out": out / f"seed-{s}", "seed": s, **kwargs} for s in seeds}
    ctx = mp.get_context("spawn")  # MuJoCo's GL context must not be forked
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
        futures = {pool.submit(_one, task): s for s, task in tasks.items()}
        for i, fut in enumerate(as_completed(futures), 1):
            s = futures[fut]
            try:
                summaries[s] = fut.result()
                tot = summaries[s]["totals"]
                echo(
                    f"[{i}/{len(seeds)}] seed {s}: {tot['steps']} steps, NPs {tot['np_total']} "
                    f"(+{tot['np_positive']}/-{tot['np_negative']}), later visits "
                    f"{tot['revisit_nps']}, first visits learned {tot['first_visits_learned']}, "
                    f"{tot['wall_time_s']:.0f} s  ({time.perf_counter() - t0:.0f} s so far)"
                )
            except Exception as exc:  # keep the other seeds going
                failures[s] = f"{type(exc).__name__}: {exc}"
                echo(f"[{i}/{len(seeds)}] seed {s} FAILED: {failures[s]}")
    agg = aggregate(summaries)
    agg["failures"] = failures
    agg["wall_time_s"] = round(time.perf_counter() - t0, 1)
    write_json_atomic(out / "aggregate.json", agg)
    _write_csv(out / "seeds.csv", summaries)
    return agg


def aggregate(summaries: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Median, min and max of each figure over seeds, with the paper's value."""
    rows = {}
    for key, label in METRICS:
        vals = [s["totals"][key] for s in summaries.values() if key in s["totals"]]
        if not vals:
            continue
        rows[key] = {
            "label": label,
            "median": float(np.median(vals)),
            "min": float(np.min(vals)),
            "max": float(np.max(vals)),
            "paper": PAPER.get(key),
            "per_seed": {str(s): summaries[s]["totals"][key] for s in sorted(summaries)},
        }
    learned = {
        str(s): all(v["learned"] for v in sm["visits"] if v["occurrence"] == 1)
        for s, sm in sorted(summaries.items())
    }
    visits_needing_nps: dict[str, int] = {}
    for sm in summaries.values():
        for v in sm["visits"]:
            if v["occurrence"] > 1 and v["np_positive"] + v["np_negative"] > 0:
                key = f"{v['env']}#{v['occurrence']}"
                visits_needing_nps[key] = visits_needing_nps.get(key, 0) + 1
    return {
        "seeds": sorted(summaries),
        "metrics": rows,
        "first_visits_learned": learned,
        "later_visits_with_nps": visits_needing_nps,
        "runs_without_revisit_nps": sum(
            1 for s in summaries.values() if s["totals"]["revisit_nps"] == 0
        ),
    }


def format_aggregate(agg: dict[str, Any]) -> str:
    lines = [f"{len(agg['seeds'])} seeds: {agg['seeds']}"]
    lines.append(f"  {'figure':<26} {'median':>9} {'min':>8} {'max':>8} {'paper':>8}")
    for row in agg["metrics"].values():
        paper = "" if row["paper"] is None else f"{row['paper']:g}"
        lines.append(
            f"  {row['label']:<26} {row['median']:>9g} {row['min']:>8g} {row['max']:>8g} {paper:>8}"
        )
    ok = sum(agg["first_visits_learned"].values())
    lines.append(f"  every first visit learned in {ok} of {len(agg['seeds'])} seeds")
    lines.append(
        f"  runs with no NP on any later visit: {agg['runs_without_revisit_nps']} "
        f"of {len(agg['seeds'])} (paper: all)"
    )
    if agg["later_visits_with_nps"]:
        lines.append(
            "  later visits that needed NPs (visit: seeds): "
            + ", ".join(f"{k}: {v}" for k, v in sorted(agg["later_visits_with_nps"].items()))
        )
    if agg.get("failures"):
        lines.append(f"  FAILED seeds: {agg['failures']}")
    return "\n".join(lines)


def _write_csv(path: Path, summaries: dict[int, dict[str, Any]]) -> None:
    import csv

    keys = [k for k, _ in METRICS] + ["first_visits_learned"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seed", *keys])
        for s in sorted(summaries):
            tot = summaries[s]["totals"]
            w.writerow([s, *(tot.get(k, "") for k in keys)])
