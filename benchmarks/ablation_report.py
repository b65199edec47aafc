"""The revisit ablation of docs/revisits.md: runs grouped by world, tutor preset, scene and grid.

Run: python benchmarks/ablation_report.py RUN_OR_FOLDER... [--json FILE] Reads every
complete AARA run of the paper's protocol under the given folders (``aara run`` or
``aara compare`` outputs alike: each run's ``config.json`` says its world, tutor preset,
scene and perception grid), groups them by (world, tutor preset, scene, grid; the grid
only when it is not the paper's 16x12), and prints the comparison's own figures per
group (:func:`aara.experiment.compare.summarize`: NPs in all, on first and on later
visits, runs with no later-visit NP, trials per task, steps; medians with min-max) and
the mechanisms of the later-visit NPs (:func:`aara.experiment.explain.mechanisms`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from aara.experiment.compare import Configuration, format_compare, summarize, visit_table
from aara.experiment.explain import format_mechanisms, mechanisms
from aara.experiment.protocol import Protocol


def runs(paths: list[str]) -> list[Path]:
    out = []
    for p in map(Path, paths):
        out += (
            [p]
            if (p / "summary.json").exists()
            else sorted(q.parent for q in p.rglob("summary.json"))
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders, or folders holding runs")
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)
    groups: dict[str, dict] = {}
    protocol = None
    for run in runs(args.runs):
        summary = json.loads((run / "summary.json").read_text())
        config = json.loads((run / "config.json").read_text())
        if summary.get("status") != "complete" or config.get("learner", "aara") != "aara":
            continue
        protocol = Protocol.paper()
        if config["protocol"] != protocol.to_dict():
            raise SystemExit(f"{run}: not the paper's protocol (this report is for it alone)")
        tutor = config["tutor"].get("preset", "at-start")
        scene = config.get("scene", "default")
        grid = config.get("grid", [16, 12])
        label = f"{config['world']}/{tutor}/{scene}"
        if grid != [16, 12]:
            label += f"/{grid[0]}x{grid[1]}"
        g = groups.setdefault(label, {"config": Configuration("aara", tutor, scene), "runs": {}})
        if summary["seed"] in g["runs"]:
            raise SystemExit(f"{run}: seed {summary['seed']} twice in {label}")
        g["runs"][summary["seed"]] = (run, summary)
    if protocol is None:
        raise SystemExit("no complete AARA run in " + " ".join(args.runs))
    everything = {}
    for label, g in groups.items():  # one summary per group: the comparison's own keys
        configs = {label: g["config"]}  # (learner, tutor, scene) would merge worlds, grids
        summaries = {(label, s): r[1] for s, r in g["runs"].items()}
        seeds = sorted(g["runs"])
        table = visit_table(summaries, protocol, configs, seeds)
        result = {
            **summarize(table, summaries, configs, seeds, protocol),
            "axes": ["world/tutor/scene[/grid]"],
            "seeds": seeds,
        }
        everything[label] = result["learners"][label]
        print(f"{label}: seeds {seeds}")
        print(format_compare(result))
        print(format_mechanisms(mechanisms([r[0] for r in g["runs"].values()])))
        print()
    result = {"learners": everything}
    if args.json:
        Path(args.json).write_text(json.dumps(result["learners"], indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
