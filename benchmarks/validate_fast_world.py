"""Validation of the fast world against the simulated iCub: the same seeds, side by side.

Run:  python benchmarks/validate_fast_world.py --mujoco RUN_FOLDER... --fast RUN_FOLDER...
      [--json]

Each folder is one run (with ``summary.json``) or a folder of runs (its ``seed*``
sub-folders). Runs are paired by seed; only seeds finished on both worlds count. Prints,
per figure (NPs of each visit, NPs on later visits, total NPs, trials, time-steps), the
median and min-max on each world, a two-sample Mann-Whitney U test (two-sided, normal
approximation with tie correction; written here to keep scipy out of the dependencies),
and the per-seed Spearman rank correlation between the worlds; then how many seeds have
the same later-visit NP count. See ``docs/fast-world.md``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np


def runs(folders: list[str]) -> dict[int, dict]:
    """Seed → summary of every complete run in ``folders``."""
    out: dict[int, dict] = {}
    for f in folders:
        p = Path(f)
        cands = [p] if (p / "summary.json").exists() else sorted(p.glob("seed*"))
        for c in cands:
            try:
                s = json.loads((c / "summary.json").read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if s.get("status") == "complete":
                out[int(s["seed"])] = s
    return out


def figures(s: dict) -> dict[str, float]:
    """The compared figures of one run's summary."""
    t = s["totals"]
    out = {}
    for v in s["visits"]:
        if v.get("phase", "main") == "main":
            out[f"NPs {v['env']}#{v['occurrence']}"] = v["np_positive"] + v["np_negative"]
    out["NPs on later visits"] = t["revisit_nps"]
    out["NPs total"] = t["np_total"]
    out["trials"] = t["trials"]
    out["time-steps"] = t["steps"]
    return out


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):  # average ranks of ties
        m = x == v
        r[m] = r[m].mean()
    return r


def spearman(a, b) -> float:
    """Spearman's rank correlation (NaN if either side is constant)."""
    ra, rb = _ranks(np.asarray(a, float)), _ranks(np.asarray(b, float))
    if ra.std() == 0 or rb.std() == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def mann_whitney(a, b) -> tuple[float, float]:
    """Two-sided Mann-Whitney U: (U of ``a``, p), normal approximation, tie-corrected,
    with continuity correction."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n1, n2 = len(a), len(b)
    r = _ranks(np.concatenate([a, b]))
    u = r[:n1].sum() - n1 * (n1 + 1) / 2
    n = n1 + n2
    _, ties = np.unique(np.concatenate([a, b]), return_counts=True)
    var = n1 * n2 / 12 * ((n + 1) - (ties**3 - ties).sum() / (n * (n - 1)))
    if var <= 0:
        return float(u), 1.0
    z = (abs(u - n1 * n2 / 2) - 0.5) / math.sqrt(var)
    return float(u), float(math.erfc(max(z, 0.0) / math.sqrt(2)))


def compare(mujoco: dict[int, dict], fast: dict[int, dict]) -> dict:
    """The side-by-side figures over the seeds both worlds finished."""
    seeds = sorted(set(mujoco) & set(fast))
    fm = {s: figures(mujoco[s]) for s in seeds}
    ff = {s: figures(fast[s]) for s in seeds}
    names = list(dict.fromkeys(k for s in seeds for k in fm[s]))
    rows = []
    for name in names:
        a = [fm[s].get(name, 0) for s in seeds]
        b = [ff[s].get(name, 0) for s in seeds]
        _, p = mann_whitney(a, b)
        rows.append(
            {
                "figure": name,
                "mujoco": [float(np.median(a)), min(a), max(a)],
                "fast": [float(np.median(b)), min(b), max(b)],
                "mann_whitney_p": p,
                "spearman": spearman(a, b),
            }
        )
    later = [(fm[s]["NPs on later visits"], ff[s]["NPs on later visits"]) for s in seeds]
    return {
        "seeds": seeds,
        "rows": rows,
        "later_same": sum(a == b for a, b in later),
        "later": {s: list(v) for s, v in zip(seeds, later, strict=True)},
        "wall_time_s": {
            "mujoco": [mujoco[s]["totals"].get("wall_time_s") for s in seeds],
            "fast": [fast[s]["totals"].get("wall_time_s") for s in seeds],
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mujoco", nargs="+", required=True, help="MuJoCo run folders")
    ap.add_argument("--fast", nargs="+", required=True, help="fast-world run folders")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    res = compare(runs(args.mujoco), runs(args.fast))
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    if not res["seeds"]:
        print("no seed finished on both worlds")
        return 1
    seeds = res["seeds"]
    print(f"{len(seeds)} seeds on both worlds: {seeds[0]}..{seeds[-1]}")
    print("| figure | MuJoCo median (min-max) | fast median (min-max) | Mann-Whitney p "
          "| Spearman ρ |")  # fmt: skip
    print("|---|---|---|---|---|")

    def fmt(v):
        return f"{v[0]:g} ({v[1]:g}-{v[2]:g})"

    for r in res["rows"]:
        rho = "n/a" if math.isnan(r["spearman"]) else f"{r['spearman']:.2f}"
        print(
            f"| {r['figure']} | {fmt(r['mujoco'])} | {fmt(r['fast'])} "
            f"| {r['mann_whitney_p']:.2f} | {rho} |"
        )
    print(
        f"later-visit NPs equal in {res['later_same']} of {len(seeds)} seeds; "
        "per seed (MuJoCo, fast): "
        + ", ".join(f"{s}: {a}/{b}" for s, (a, b) in res["later"].items())
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
