"""Benchmark of the fast world against the simulated iCub: the paper's protocol, per seed.

Run:  python benchmarks/bench_fast_world.py [--seeds 0,1] [--mujoco RUN_FOLDER...]
      [--run-mujoco] [--json]

Runs the paper's protocol (AARA, the scripted tutor) on the fast world for each seed into
a temporary folder and times it (the wall time the run records). MuJoCo's per-seed wall
time is read from the ``summary.json`` of the given MuJoCo run folders (or runs here with
``--run-mujoco``, slower by a minute or more per seed). Prints the per-seed wall times
and the ratio of the medians. On a loaded machine both get slower; compare times taken
under the same load (``--run-mujoco``). Target (issue 13): at least 20x.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from aara.experiment.run import run_experiment


def recorded(folders: list[str]) -> dict[int, float]:
    """Seed → recorded wall time of the complete runs in ``folders`` (runs or parents)."""
    out = {}
    for f in folders:
        p = Path(f)
        for c in [p] if (p / "summary.json").exists() else sorted(p.glob("seed*")):
            try:
                s = json.loads((c / "summary.json").read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if s.get("status") == "complete":
                out[int(s["seed"])] = float(s["totals"]["wall_time_s"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1", help="comma-separated seeds (default 0,1)")
    ap.add_argument("--mujoco", nargs="*", default=[], help="MuJoCo run folders")
    ap.add_argument("--run-mujoco", action="store_true", help="run MuJoCo here too")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    fast, mujoco = {}, recorded(args.mujoco)
    with tempfile.TemporaryDirectory(prefix="bench-fast-") as tmp:
        for s in seeds:
            summ = run_experiment(Path(tmp) / f"fast{s}", seed=s, world="fast", figure=False)
            fast[s] = summ["totals"]["wall_time_s"]
            if args.run_mujoco:
                summ = run_experiment(Path(tmp) / f"mj{s}", seed=s, world="mujoco", figure=False)
                mujoco[s] = summ["totals"]["wall_time_s"]
    both = [s for s in seeds if s in mujoco]
    ratio = (
        statistics.median(mujoco[s] for s in both) / statistics.median(fast[s] for s in both)
        if both
        else None
    )
    if args.json:
        print(json.dumps({"fast": fast, "mujoco": mujoco, "ratio": ratio}))
        return 0
    print("seed  fast (s)  mujoco (s)  ratio")
    for s in seeds:
        m = mujoco.get(s)
        r = f"{m / fast[s]:6.1f}x" if m else "     -"
        print(f"{s:4d}  {fast[s]:8.2f}  {m if m else float('nan'):10.2f}  {r}")
    if ratio is not None:
        print(f"median ratio {ratio:.1f}x (target >= 20x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
