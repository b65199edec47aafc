"""How well the fast world's calibration table covers a run: exact, fallen-back and missing
look-ups, per key.

Run:  python benchmarks/fast_world_coverage.py --protocol T1,T2,... [--tasks family]
      [--seed 0] [--max-trials 25] [--out DIR] [--calibration FILE] [--top 15] [--json]

Makes one ordinary run on the fast world (``run_experiment``, the same run as ``aara run
--world fast`` with these options; the run folder goes to ``--out``, ``summary.json`` and
all) and prints ``FastTabletop.coverage()`` of its world: how many of the eye's and the
hand's look-ups found their state in the table (exact), took the nearest known one
(fallback) or found no state with that ball place (missing: the ball is not drawn), and
the keys that fell back or were missing most often. ``--calibration`` is the table to use
(a shipped table's name, ``default`` or ``family``, or a table file; default: the default
table). See ``docs/fast-world.md``, "The family on the fast world".
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import aara.experiment.run as run_module
from aara.experiment.protocol import Protocol
from aara.tutor.taskfile import load_tasks


def coverage_run(
    out: Path,
    protocol: str,
    tasks: str = "family",
    seed: int = 0,
    max_trials: int = 25,
    calibration: str | Path | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One fast-world run of ``protocol`` over ``tasks`` with the table ``calibration``
    (as ``run_experiment``'s); returns its summary and its world's coverage, the
    fallen-back keys split into ``fallback_keys`` and ``missing_keys`` (key → look-ups)."""
    if max_trials < 1:
        raise ValueError(f"max_trials must be >= 1, got {max_trials}")
    table = tuple(load_tasks(tasks).values())
    proto = Protocol.parse(
        protocol, max_trials=max_trials, leave_after=min(4, max_trials), tasks=table
    )
    made: list[Any] = []
    original = run_module.make_world

    def keep(name: str, scene: str = "default", **kw: Any):
        env = original(name, scene, **kw)
        made.append(env)
        return env

    run_module.make_world = keep
    try:
        summary = run_module.run_experiment(
            out,
            seed=seed,
            world="fast",
            protocol=proto,
            overwrite=True,
            figure=False,
            calibration=calibration,
        )
    finally:
        run_module.make_world = original
    world = made[0]
    cov = world.coverage()
    missing = {  # an eye key (colour|ball|arm|hand) can be missing; a hand key falls back
        k: n
        for k, n in cov["fallback_keys"].items()
        if k.count("|") == 3 and world.lookup(k)[1] == "missing"
    }
    cov["missing_keys"] = missing
    cov["fallback_keys"] = {k: n for k, n in cov["fallback_keys"].items() if k not in missing}
    return summary, cov


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocol", required=True, help="task names, comma-separated")
    ap.add_argument("--tasks", default="family", help="as aara run --tasks (default family)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-trials", type=int, default=25)
    ap.add_argument("--out", default=None, help="run folder (default a temporary one)")
    ap.add_argument(
        "--calibration", default=None, help="a shipped table's name or a table file (.npz)"
    )
    ap.add_argument("--top", type=int, default=15, help="keys listed of each kind")
    ap.add_argument("--json", action="store_true", help="print the coverage as JSON")
    args = ap.parse_args(argv)
    if args.calibration is not None:
        from aara.world.calibration import CalibrationError, resolve_calibration

        try:
            resolve_calibration(args.calibration)
        except CalibrationError as exc:
            ap.error(f"argument --calibration: {exc}")
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="fast-coverage-"))
    try:
        summary, cov = coverage_run(
            out, args.protocol, args.tasks, args.seed, args.max_trials, args.calibration
        )
    except ValueError as exc:
        ap.error(str(exc))
    (out / "coverage.json").write_text(json.dumps(cov, indent=1) + "\n")
    if args.json:
        print(json.dumps(cov, indent=1))
        return 0
    n = cov["exact"] + cov["fallback"] + cov["missing"]
    t = summary["totals"]
    print(
        f"run -> {out} ({summary['status']}): NPs {t['np_total']}, trials {t['trials']}, "
        f"time-steps {t['steps']}"
    )
    for v in summary["visits"]:
        print(
            f"  {v['env']}#{v['occurrence']}: NPs {v['np_positive'] + v['np_negative']}, "
            f"trials {v['trials']}, learned {v.get('learned')}"
        )
    print(
        f"look-ups {n}: exact {cov['exact']} ({cov['exact'] / max(n, 1):.1%}), "
        f"fallback {cov['fallback']} ({cov['fallback'] / max(n, 1):.1%}), "
        f"missing {cov['missing']} ({cov['missing'] / max(n, 1):.1%}); "
        f"distinct keys fallen back {len(cov['fallback_keys'])}, missing "
        f"{len(cov['missing_keys'])}"
    )
    for kind in ("missing_keys", "fallback_keys"):
        items = sorted(cov[kind].items(), key=lambda kv: -kv[1])[: args.top]
        if items:
            print(f"{kind.replace('_', ' ')} (most looked up):")
            for k, c in items:
                print(f"  {c:6d}  {k}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
