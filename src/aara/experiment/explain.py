"""Why a run needed the NPs it needed: ``aara explain RUN``.

For every situation of the tutor's table: how often it came up, the elements active in it
(>= α), the NPs per unit and per trial, and at each NP the margin between the appropriate
and the judged reaction's activation (a unit switches unprompted only when the right
reaction leads by more than λ/μ = 1). Then the overlaps between situations, the paper's
open question (§V):

* **destructive**: NPs given in one context (a situation and the reaction the tutor wanted
  there) that, through shared elements, worked against the reaction wanted in another
  context where NPs were needed later — they undid its learning. An NP n on reaction z
  changes, on each shared element, the margin of the later context's wanted reaction r
  by +n if z = r and by −n otherwise (against z); a negative sum is destructive;
* **constructive**: a situation whose unit did the right thing at its first encounter,
  without any NP there, on weights that NPs in earlier situations had set (shared elements,
  same direction) — generalisation.

Every NP on a later visit (an environment's occurrence > 1, E4's visits included; the
paper saw none) is labelled with the *mechanism* that explains it (:func:`mechanism_of`,
docs/design.md §5), by the first of these rules that holds:

1. a reward (n > 0) that follows, in the same visit, trial and situation, a punishment of
   the same unit: that punishment's mechanism (the reward of its correction);
2. **M1**, the hand opens mid-carry: a hand NP, reason "started a wrong reaction", the
   hand opening (state ``open``, wanted ``closed``) in ``<env>: green held`` or
   ``<env>: blue held``;
3. **M2**, the arm waits at POS5 at the start of an E1 trial (the end of an E1 trial
   looks like the start of E2, whose arm goes to POS5): an arm NP in E1's
   ``E1: green at POS1, hand empty`` whose judged reaction is ``POS5``;
4. **M3**, after E3's carries: any other arm NP in E1#3 or E3#2 (the first visits after
   E3's); its label says whether the ball was held then (the situation ``... held``) or
   the hand empty (the start of a trial);
5. otherwise ``other: <situation> <unit> <state>→<wanted>``.

:func:`mechanisms` tabulates them over many run folders (``aara explain --mechanisms``).

Everything is computed from the run record alone.

A baseline's record (``aara run --learner ...``) is explained as far as AARA's notions
reach it: its situations, NPs and margins (from its own activations, where it has them)
are reported; α, λ/μ and the overlaps (a reading of Eq. 4's shared elements) are AARA's,
so its situations list the elements active (> 0) instead, and the overlaps are not
computed: ``"not_computed"`` says so.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aara.experiment.records import RunRecord, load_run, write_json_atomic
from aara.perception import PAPER_GRID, Grid

#: The learners that are AARA (the others have no α, λ, μ).
AARA_LEARNERS = ("aara", "aara-multiplicative")
#: The fields of an NP event that the explanation and the mechanism table carry over.
NP_FIELDS = (
    "t",
    "visit",
    "trial",
    "situation",
    "unit",
    "n",
    "reason",
    "state",
    "appropriate",
    "margin_before",
    "margin_after",
)

#: The mechanisms of later-visit NPs (see the module docstring), key -> what it is.
MECHANISMS: dict[str, str] = {
    "M1": "the hand opens mid-carry",
    "M2": "the arm waits at POS5 at the start of an E1 trial",
    "M3": "an arm NP in E1#3 or E3#2, after E3's carries",
    "other": "none of the above",
}


def mechanism_of(event: dict[str, Any], env: str, occurrence: int) -> tuple[str, str]:
    """The mechanism of one NP (rules 2-5 of the module docstring; rule 1, a reward
    taking its punishment's, is :func:`later_visit_nps`'): ``(key, label)``, a key of
    :data:`MECHANISMS` and a line that says it.

    Parameters
    ----------
    event : dict
        The NP event (``unit``, ``reason``, ``situation``, ``state``, ``appropriate``).
    env : str
        The environment of the NP's visit (e.g. ``"E1"``).
    occurrence : int
        The visit's occurrence of ``env`` (1 = the first visit).
    """
    unit, state, want = event.get("unit"), event.get("state"), event.get("appropriate")
    situation = str(event.get("situation", ""))
    if (
        unit == "hand"
        and event.get("reason") == "started a wrong reaction"
        and (state, want) == ("open", "closed")
        and situation in (f"{env}: green held", f"{env}: blue held")
    ):
        return "M1", f"M1 {MECHANISMS['M1']} ({situation})"
    if (
        unit == "arm"
        and env == "E1"
        and situation == "E1: green at POS1, hand empty"
        and state == "POS5"
    ):
        return "M2", f"M2 {MECHANISMS['M2']}"
    if unit == "arm" and (env, occurrence) in (("E1", 3), ("E3", 2)):
        when = "ball held" if situation.endswith(" held") else "hand empty"
        return "M3", f"M3 arm NP in {env}#{occurrence}, {when} ({situation})"
    return "other", f"other: {situation} {unit} {state}→{want}"


def later_visit_nps(
    nps: list[dict[str, Any]], env_of_visit: dict[int, str], occurrence_of_visit: dict[int, int]
) -> list[dict[str, Any]]:
    """The NPs of later visits (occurrence > 1), in order, each with its ``env``,
    ``occurrence``, ``mechanism`` (a key of :data:`MECHANISMS`) and ``mechanism_label``:
    the rules of the module docstring."""
    out: list[dict[str, Any]] = []
    punished: dict[tuple, tuple[str, str]] = {}  # (visit, trial, situation, unit) -> last
    for e in nps:
        occ = int(occurrence_of_visit.get(e["visit"], 1))
        if occ <= 1:
            continue
        env = str(env_of_visit.get(e["visit"], str(e.get("situation", "")).split(":")[0]))
        key = (e["visit"], e.get("trial"), e.get("situation"), e["unit"])
        if e["n"] > 0 and key in punished:
            mech, label = punished[key]
            label += " (the reward of its correction)"
        else:
            mech, label = mechanism_of(e, env, occ)
            if e["n"] < 0:
                punished[key] = (mech, label)
        out.append(
            {
                **{k: e.get(k) for k in NP_FIELDS},
                "env": env,
                "occurrence": occ,
                "mechanism": mech,
                "mechanism_label": label,
            }
        )
    return out


def _visits_of(df: Any) -> tuple[dict[int, str], dict[int, int]]:
    """Each visit's environment and occurrence, from the steps."""
    by_visit = df.groupby("visit")
    occurrence = {int(k): int(v) for k, v in by_visit["occurrence"].first().items()}
    env = {int(k): str(v) for k, v in by_visit["env"].first().items()} if "env" in df else {}
    return env, occurrence


def mechanism_counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    """NPs per mechanism key (every key of :data:`MECHANISMS`, zeros included)."""
    counts = dict.fromkeys(MECHANISMS, 0)
    for r in rows:
        counts[r["mechanism"]] += 1
    return counts


@dataclass
class SituationReport:
    name: str
    steps: int
    occurrences: int
    elements: list[int]
    nps: dict[str, dict[str, int]] = field(default_factory=dict)  # unit -> {"+": n, "-": n}
    nps_by_trial: dict[str, list[int]] = field(default_factory=dict)  # unit -> per trial
    revisit_nps: dict[str, int] = field(default_factory=dict)


def _typical_elements(p: np.ndarray, alpha: float) -> list[int]:
    """Elements >= α in at least half of the steps given (rows of p)."""
    if len(p) == 0:
        return []
    share = (p >= alpha).mean(axis=0)
    return np.flatnonzero(share >= 0.5).tolist()


def explain(record: RunRecord | str | Path) -> dict[str, Any]:
    """The analysis of a run record, as a dictionary (see :func:`format_report`)."""
    rec = record if isinstance(record, RunRecord) else load_run(record)
    df = rec.steps
    if len(df) == 0:
        raise ValueError(f"{rec.folder} has no time-steps recorded")
    units = rec.units
    learner = rec.config.get("learner", "aara")
    is_aara = learner in AARA_LEARNERS
    not_computed: list[str] = []
    if is_aara:
        alpha, lam, mu = rec.param("alpha"), rec.param("lam"), rec.param("mu")
        threshold = alpha
    else:  # α, λ, μ are AARA's: elements active (> 0) instead, no switch margin
        alpha = lam = mu = None
        threshold = float(np.nextafter(0.0, 1.0))
        not_computed = [
            "elements >= α: α is AARA's; the situations list the elements active (> 0)",
            f"lability and the switch margin λ/μ: {learner} has neither",
            "destructive and constructive overlaps: a reading of AARA's Eq. 4 "
            f"(shared elements >= α), not of {learner}",
        ]
    rec.require_columns(
        ["t", "visit", "trial", "occurrence", "situation"]
        + [f"{c}_{u}" for u in units for c in ("c", "want")],
        "explain the run",
    )
    p = rec.abstractions()
    nps = rec.nps()

    # ---- situations
    sit = df["situation"].to_numpy()
    changes = np.r_[True, sit[1:] != sit[:-1]]
    reports: dict[str, SituationReport] = {}
    for name in dict.fromkeys(sit):
        rows = sit == name
        reports[name] = SituationReport(
            name=name,
            steps=int(rows.sum()),
            occurrences=int((rows & changes).sum()),
            elements=_typical_elements(p[rows], threshold),
        )
    trials = df.groupby(["visit", "trial"]).size().index.tolist()
    occurrence_of_visit = df.groupby("visit")["occurrence"].first().to_dict()
    for name, r in reports.items():
        for u in units:
            r.nps[u] = {"+": 0, "-": 0}
            r.revisit_nps[u] = 0
            per_trial: dict[tuple[int, int], int] = defaultdict(int)
            for e in nps:
                if e["situation"] == name and e["unit"] == u:
                    r.nps[u]["+" if e["n"] > 0 else "-"] += 1
                    per_trial[(e["visit"], e["trial"])] += 1
                    if occurrence_of_visit.get(e["visit"], 1) > 1:
                        r.revisit_nps[u] += 1
            seen = [
                k
                for k in trials
                if (
                    df.loc[(df["visit"] == k[0]) & (df["trial"] == k[1]), "situation"] == name
                ).any()
            ]
            r.nps_by_trial[u] = [per_trial.get(k, 0) for k in seen]

    np_rows = [{key: e.get(key) for key in NP_FIELDS} for e in nps]

    destructive = _undoing(nps) if is_aara else []
    constructive = _constructive(df, p, alpha, nps, units) if alpha is not None else []
    env_of_visit, _ = _visits_of(df)
    revisits = later_visit_nps(nps, env_of_visit, occurrence_of_visit)
    return {
        "run": str(rec.folder),
        "learner": learner,
        "grid": rec.grid.to_list(),
        "not_computed": not_computed,
        "status": rec.describe(),
        "problems": list(rec.problems),
        "summary": rec.summary.get("totals", {}),
        "lambda_over_mu": lam / max(mu, 1e-300) if lam is not None and mu is not None else None,
        "situations": [r.__dict__ for r in reports.values()],
        "nps": np_rows,
        "revisit_nps": revisits,
        "mechanisms": mechanism_counts(revisits),
        "destructive": destructive,
        "constructive": constructive,
    }


def _undoing(nps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """For each pair of contexts (unit, situation, wanted reaction): how much the earlier
    context's NPs worked against the later context's wanted reaction (see the module
    docstring). Only pairs with a negative effect (destructive) are returned."""
    pairs: dict[tuple, dict[str, Any]] = {}
    for j, later in enumerate(nps):
        r = later.get("appropriate")
        if r is None:
            continue
        els_j = set(later.get("elements", []))
        key_j = (later["unit"], later["situation"], r)
        for earlier in nps[:j]:
            key_i = (earlier["unit"], earlier["situation"], earlier.get("appropriate"))
            if earlier["unit"] != later["unit"] or key_i == key_j:
                continue
            shared = els_j & set(earlier.get("elements", []))
            if not shared:
                continue
            effect = earlier["n"] * (1.0 if earlier["state"] == r else -1.0) * len(shared)
            d = pairs.setdefault(
                (key_i, key_j),
                {
                    "unit": later["unit"],
                    "by": earlier["situation"],
                    "by_wanted": key_i[2],
                    "undone": later["situation"],
                    "undone_wanted": r,
                    "elements": set(),
                    "effect": 0.0,
                },
            )
            d["effect"] += effect
            d["elements"] |= shared
    out = [dict(d, elements=sorted(d["elements"])) for d in pairs.values() if d["effect"] < 0]
    return sorted(out, key=lambda d: d["effect"])


def _constructive(df, p, alpha, nps, units) -> list[dict[str, Any]]:
    """Situations whose unit was right at first, unprompted, on weights set elsewhere."""
    out = []
    np_sits = {(e["situation"], e["unit"]) for e in nps}
    first_np_t = {}
    for e in nps:
        first_np_t.setdefault((e["situation"], e["unit"]), e["t"])
    for u in units:
        want = df[f"want_{u}"].to_numpy()
        state = df[f"c_{u}"].to_numpy()
        sits = df["situation"].to_numpy()
        for name in dict.fromkeys(sits):
            rows = np.flatnonzero((sits == name) & (want != ""))
            if len(rows) == 0 or (name, u) in np_sits:
                continue
            if not (state[rows] == want[rows]).mean() >= 0.9:
                continue
            first = rows[0]
            active = set(np.flatnonzero(p[first] >= alpha).tolist())
            helpers: dict[str, list[int]] = defaultdict(list)
            for e in nps:
                if e["unit"] != u or e["t"] > df["t"].iloc[first]:
                    continue
                shared = active & set(e.get("elements", []))
                good = (e["n"] > 0 and e["state"] == want[first]) or (
                    e["n"] < 0 and e["state"] != want[first]
                )
                if shared and good:
                    helpers[e["situation"]].extend(sorted(shared))
            if helpers:
                out.append(
                    {
                        "situation": name,
                        "unit": u,
                        "reaction": want[first],
                        "helped_by": {s: sorted(set(v)) for s, v in helpers.items()},
                    }
                )
    return out


def format_report(report: dict[str, Any], max_nps: int = 60) -> str:
    """The analysis as text, for the terminal."""
    lines = [f"Run {report['run']}"]
    learner = report.get("learner", "aara")
    if report.get("status", "complete") != "complete":
        lines.append(f"  {report['status']}: what follows covers the time-steps recorded")
    for problem in report.get("problems", []):
        lines.append(f"  damaged record: {problem}")
    element_name = Grid.of(report.get("grid", PAPER_GRID)).element_name  # a record's grid
    s = report["summary"]
    if s:
        lines.append(
            f"  {s.get('steps')} steps; NPs {s.get('np_total')} (+{s.get('np_positive')} / "
            f"-{s.get('np_negative')}); on later visits {s.get('revisit_nps')}; "
            f"{s.get('associated_elements')} "
            + ("associated elements" if learner in AARA_LEARNERS else "elements changed by NPs")
            + "; unteachable "
            f"{s.get('unteachable')}"
        )
    if learner not in AARA_LEARNERS:
        lines.append(f"  learner: {learner}; not computed for it:")
        lines.extend(f"    - {why}" for why in report.get("not_computed", []))
    if report.get("lambda_over_mu") is not None:
        lines.append(
            f"  a unit switches unprompted only when the right reaction leads by > "
            f"λ/μ = {report['lambda_over_mu']:g}"
        )
    lines.append("")
    active = ">= α" if learner in AARA_LEARNERS else "active (> 0)"
    lines.append(f"Situations (elements {active} in at least half of their steps; NPs per unit)")
    for r in report["situations"]:
        els = " ".join(element_name(k) for k in r["elements"]) or "(none)"
        npu = "  ".join(
            f"{u} +{v['+']}/-{v['-']}"
            + (f" [later visits {r['revisit_nps'][u]}]" if r["revisit_nps"][u] else "")
            for u, v in r["nps"].items()
        )
        lines.append(f"  {r['name']}: {r['steps']} steps, {r['occurrences']}x; {els}")
        lines.append(f"      NPs: {npu}")
        for u, counts in r["nps_by_trial"].items():
            if any(counts):
                lines.append(f"      {u} NPs per trial: {counts}")
    lines.append("")
    lines.append("NPs (margin = a[appropriate] - a[judged], before -> after the NP)")
    for e in report["nps"][:max_nps]:
        mb, ma = e.get("margin_before"), e.get("margin_after")
        margin = f"{mb:+.2f} -> {ma:+.2f}" if mb is not None and ma is not None else ""
        lines.append(
            f"  t={e['t']:>5} {e['unit']:<4} {e['n']:+.1f} {e['state']:>6} (want "
            f"{e['appropriate']}) {margin:>16}  {e['situation']} — {e['reason']}"
        )
    if len(report["nps"]) > max_nps:
        lines.append(f"  ... {len(report['nps']) - max_nps} more in explain.json")
    lines.append("")
    if report["revisit_nps"]:
        lines.append("NPs on later visits (the paper's claim is none):")
        for e in report["revisit_nps"]:
            where = f"{e['env']}#{e['occurrence']} " if "env" in e else ""
            mech = f" [{e['mechanism']}]" if "mechanism" in e else ""
            lines.append(
                f"  t={e['t']:>5} {where}{e['unit']} {e['n']:+.1f} {e['state']} "
                f"(want {e['appropriate']}) in {e['situation']}: {e['reason']}{mech}"
            )
        if "mechanisms" in report:
            lines.append("")
            lines.append("Later-visit NPs by mechanism (rules: aara.experiment.explain):")
            labels: dict[tuple[str, str], int] = defaultdict(int)
            for e in report["revisit_nps"]:
                labels[(e["mechanism"], e["mechanism_label"])] += 1
            for key, n in report["mechanisms"].items():
                if n:
                    lines.append(f"  {key}: {n}  ({MECHANISMS[key]})")
                    lines.extend(f"      {lb}: {c}" for (k, lb), c in labels.items() if k == key)
    else:
        lines.append("No NP on any later visit.")
    lines.append("")
    if learner not in AARA_LEARNERS:
        lines.append(f"Overlaps: not computed for {learner} (an AARA reading, see above).")
        return "\n".join(lines)
    lines.append("Destructive overlaps (NPs in one context that worked against the reaction")
    lines.append("wanted in another, where NPs were needed later; effect in NP units):")
    if not report["destructive"]:
        lines.append("  none")
    for d in report["destructive"][:20]:
        els = " ".join(element_name(k) for k in d["elements"])
        lines.append(
            f"  {d['unit']}: {d['by']} (want {d['by_wanted']})  undid  {d['undone']} "
            f"(want {d['undone_wanted']}) on {els}: {d['effect']:+.1f}"
        )
    lines.append("")
    lines.append("Constructive overlaps (right at first sight, on weights learned elsewhere):")
    if not report["constructive"]:
        lines.append("  none")
    for c in report["constructive"]:
        helped = "; ".join(
            f"{s} ({' '.join(element_name(k) for k in ks)})" for s, ks in c["helped_by"].items()
        )
        lines.append(f"  {c['unit']} '{c['reaction']}' in {c['situation']}: helped by {helped}")
    return "\n".join(lines)


def explain_run(folder: str | Path | RunRecord) -> str:
    """Analyse a run folder, write ``explain.json`` there, and return the text report."""
    rec = folder if isinstance(folder, RunRecord) else load_run(folder)
    report = explain(rec)
    write_json_atomic(rec.folder / "explain.json", report)
    return format_report(report)


# --------------------------------------------------------------------------- many runs
def run_folders(root: str | Path) -> list[Path]:
    """The run folders (those with a ``config.json``) at or under ``root``: ``root``
    itself if it is one, else every one below it (a comparison's, an ``aara run``'s), in
    order of their paths, ``seed<N>`` by N.

    Raises
    ------
    ValueError
        ``root`` is not a folder, or holds no run folder.
    """
    import re

    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"folder of runs: {root} is not a folder")
    if (root / "config.json").is_file():
        return [root]

    def order(p: Path) -> list[Any]:
        return [int(x) if x.isdigit() else x for x in re.split(r"(\d+)", str(p.relative_to(root)))]

    found = sorted({c.parent for c in root.rglob("config.json") if c.is_file()}, key=order)
    if not found:
        raise ValueError(f"folder of runs: {root} holds no run folder (no config.json below it)")
    return found


def mechanisms(folders: list[str | Path] | str | Path) -> dict[str, Any]:
    """The mechanisms of the later-visit NPs of many runs.

    Parameters
    ----------
    folders : path or list of paths
        Run folders, or a folder of runs (:func:`run_folders`: a comparison's, say).

    Returns
    -------
    dict
        ``"runs"``: a pandas DataFrame, one row per run: ``run`` (its folder), ``learner``,
        ``tutor`` (the reward preset), ``scene``, ``grid`` (``"16x12"``), ``seed``,
        ``status``,
        ``later_visit_nps`` and a column per key of :data:`MECHANISMS` (its NPs);
        ``"nps"``: one row per later-visit NP (``run``, the rows of
        :func:`later_visit_nps`).
    """
    import pandas as pd

    if isinstance(folders, str | Path):
        folders = run_folders(folders)
    runs, nps = [], []
    for folder in folders:
        rec = load_run(folder)
        rec.require_columns(["t", "visit", "trial", "occurrence"], "label its later-visit NPs")
        env, occ = _visits_of(rec.steps)
        rows = later_visit_nps(rec.nps(), env, occ)
        tutor = rec.config.get("tutor")
        preset = tutor.get("preset", "at-start") if isinstance(tutor, dict) else "at-start"
        runs.append(
            {
                "run": str(rec.folder),
                "learner": rec.config.get("learner", "aara"),
                "tutor": preset,
                "scene": rec.config.get("scene", "default"),
                "grid": str(rec.grid),
                "seed": rec.config.get("seed"),
                "status": rec.status,
                "later_visit_nps": len(rows),
                **mechanism_counts(rows),
            }
        )
        nps.extend({"run": str(rec.folder), **r} for r in rows)
    columns = ["run", "env", "occurrence", "visit", "trial", "t", "unit", "n", "reason"]
    columns += ["situation", "state", "appropriate", "mechanism", "mechanism_label"]
    return {
        "runs": pd.DataFrame(runs),
        "nps": pd.DataFrame(nps, columns=columns) if not nps else pd.DataFrame(nps)[columns],
    }


def format_mechanisms(table: dict[str, Any]) -> str:
    """:func:`mechanisms`' tables as text: per configuration (learner, tutor preset,
    scene, and the grid when not every run perceived with the paper's), the runs, the
    later-visit NPs (median, min-max over runs), the runs with none, and the NPs of each
    mechanism (total; runs with any); then the labels of the NPs that no rule names
    (``other``)."""
    runs, nps = table["runs"], table["nps"]
    keys = ["learner", "tutor", "scene"]
    if "grid" in runs and (runs["grid"] != str(PAPER_GRID)).any():
        keys.append("grid")
    head = ["/".join(keys), "runs", "later NPs", "none", *MECHANISMS]
    out = [head]
    for config, g in runs.groupby(keys, sort=False):
        later = g["later_visit_nps"].to_numpy()
        cells = [
            "/".join(config),
            str(len(g)),
            f"{np.median(later):g} ({later.min()}-{later.max()})",
            f"{int((later == 0).sum())}/{len(g)}",
        ]
        cells += [f"{int(g[k].sum())} ({int((g[k] > 0).sum())})" for k in MECHANISMS]
        out.append(cells)
    widths = [max(len(r[i]) for r in out) for i in range(len(head))]
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in out
    ]
    lines.append(
        "  later NPs: median (min-max) over runs; none: runs with no later-visit NP; per "
        "mechanism: NPs (runs with any)"
    )
    for key, what in MECHANISMS.items():
        lines.append(f"  {key}: {what}")
    other = nps[nps["mechanism"] == "other"]
    if len(other):
        lines.append("")
        lines.append("NPs no rule names:")
        for label, n in other["mechanism_label"].value_counts().items():
            lines.append(f"  {n:>4}  {label}")
    return "\n".join(lines)
