"""Mechanism M2, measured: the arm's lead at the first E1 after E2, against what it needs.

Run:  python benchmarks/revisit_margins.py RUN_OR_FOLDER... [--csv FILE]

For each complete AARA run: on the first E1 visit after E2 (E1#2), at the first time-step
of ``E1: green at POS1, hand empty`` with the arm's reaction-state at POS5 (it waited there
since the last trial's end, which looks like E2's start), the lead a(POS1) - a(POS5) of
the arm unit, and whether the tutor gave the arm an NP in that situation during the visit.

A unit switches unprompted only when its best reaction leads the current one by more than
λ/μ; from a lead m its lability grows by K(μm − λ) per time-step (docs/design.md §1), so it
switches within the tutor's patience P (time-steps) only if

    m > λ/μ + 1 / (μ K P)            (1.1 with the paper's μ = λ = 0.01, K = 100, P = 10)

The script reads μ, λ, K and the patience from each run's config.json, prints one row per
run, and counts the runs on either side of that bound. docs/revisits.md reports it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

COLS = ["env", "occurrence", "situation", "c_arm", "a_arm_POS1", "a_arm_POS5", "n_arm"]


def run_folders(paths: list[str]) -> list[Path]:
    out = []
    for p in map(Path, paths):
        out += (
            [p]
            if (p / "summary.json").exists()
            else sorted(q.parent for q in p.rglob("summary.json"))
        )
    return out


def measure(run: Path) -> dict | None:
    summary = json.loads((run / "summary.json").read_text())
    config = json.loads((run / "config.json").read_text())
    if summary.get("status") != "complete" or config.get("learner", "aara") not in (
        "aara",
        "aara-multiplicative",
    ):
        return None
    prm, timing = config["params"], config["tutor"]["timing"]
    patience = round(timing["patience"] / 0.1)
    need = prm["lam"] / prm["mu"] + 1 / (prm["mu"] * prm["k"] * patience)
    df = pd.concat(pd.read_parquet(f, columns=COLS) for f in sorted((run / "steps").glob("*")))
    visit = df[(df.env == "E1") & (df.occurrence == 2)]
    start = visit.situation.str.contains("green at POS1")
    waiting = visit[start & (visit.c_arm == "POS5")]
    lead = None if waiting.empty else float(waiting.iloc[0].a_arm_POS1 - waiting.iloc[0].a_arm_POS5)
    return {
        "run": str(run),
        "seed": summary["seed"],
        "tutor": config["tutor"].get("preset", "at-start"),
        "scene": config.get("scene", "default"),
        "lead": lead,
        "needed": round(need, 4),
        "arm_nps": int(((visit.n_arm != 0) & start).sum()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders, or folders holding runs")
    ap.add_argument("--csv", help="also write the rows here")
    args = ap.parse_args(argv)
    rows = [r for r in map(measure, run_folders(args.runs)) if r]
    if not rows:
        raise SystemExit("no complete AARA run in " + " ".join(args.runs))
    d = pd.DataFrame(rows)
    if args.csv:
        d.to_csv(args.csv, index=False)
    print(d.drop(columns="run").to_string(index=False))
    w = d.dropna(subset=["lead"])
    short, enough = w[w.lead <= w.needed], w[w.lead > w.needed]
    print(f"{len(w)} of {len(d)} runs meet green at POS1 on E1#2 with the arm at POS5")
    print(f"lead <= needed: the arm got NPs there in {(short.arm_nps > 0).sum()} of {len(short)}")
    print(f"lead >  needed: the arm got NPs there in {(enough.arm_nps > 0).sum()} of {len(enough)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
