"""Reproduce the paper's Figure 2 (the grid, tables, figures): the same as ``sb3-pwcq reproduce``.

The script's body lives in ``sb3_pwcq/reproduce.py`` so the installed command can run it; read it there,
top to bottom.

    python benchmarks/headline/figure2.py [--backend local|ray] [--seeds 0 1 2 3 4] [--out results/figure2]

The docs' tables of a grid (``benchmarks/tables.py``) come from its ``trials.csv``, ``runs.csv`` and
``references.json`` copied to ``docs/results/data/figure2/``; the grid's own tables are made in
``sb3_pwcq/reproduce.py``, the two below (the paper's numbers beside ours, the safe-improvement bars) here,
since they also read the main job's data and ``nonstationary_references.py``'s.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import numpy as np

from sb3_pwcq.reproduce import LATE_EPISODE, TIME_LIMIT, first_within, grid_report, main
from sb3_pwcq.stats import Interval
from sb3_pwcq_envs import ANY_BEARING_IDS, KICKOFF_IDS

STATIONARY, FAULTY = KICKOFF_IDS  # the paper's task: the one its numbers were measured on
#: Figure 2 of the paper (the real robot, 3 runs), read from its text
PAPER = {
    "sub_optimal": "≈ 152 steps",
    "expert": "≈ 48 steps",
    "q": "fast at first, then alternates good and bad trials, often 200 steps",
    "qlb": "as Q-learning, worse",
    "pwcqlb": "improves steadily, close to the best, no trial at 200",
    "fault": "PWC-Q_LB adapted",
}


def paper_table(data: Path) -> str:
    """The paper's numbers beside the grid's, on the paper's task (the kick-off start)."""
    report = grid_report(data)
    refs = report.references[STATIONARY]

    def learner(name: str, env: str = STATIONARY) -> str:
        summary = report.summary(name, env)
        return f"IQM {summary.iqm.format(1)}; {summary.late_timeouts} of {summary.late_trials} late trials at 200"

    best = report.summary("pwcqlb", STATIONARY)
    seeds = first_within(report.mine("pwcqlb", STATIONARY), refs["expert"]).split("(")[1].rstrip(")")
    rows = [
        ("sub-optimal hand-coded controller", PAPER["sub_optimal"], f"{refs['sub_optimal']:.1f} steps"),
        ("best hand-coded policy", PAPER["expert"], f"{refs['expert']:.1f} steps (`ExpertController`)"),
        ("Q-learning", PAPER["q"], learner("q")),
        ("Q_LB", PAPER["qlb"], learner("qlb")),
        (
            "PWC-Q_LB",
            PAPER["pwcqlb"],
            f"{learner('pwcqlb')}; gap closed {best.gap.format(2)}; within 1.2× the expert at least once: {seeds}",
        ),
        (
            "wheel loses grip",
            PAPER["fault"],
            f"PWC-Q_LB {learner('pwcqlb', FAULTY)}; Q-learning {learner('q', FAULTY)}",
        ),
    ]
    seeds_run = len(report.mine("pwcqlb", STATIONARY))
    lines = [f"| | paper (real robot, 3 runs) | here (simulation, {seeds_run} seeds; 95 % CIs) |", "|---|---|---|"]
    return "\n".join([*lines, *(f"| {a} | {b} | {c} |" for a, b, c in rows)]) + "\n"


def job_verdict(below_demonstrator: bool, none_at_limit: bool) -> str:
    if below_demonstrator and none_at_limit:
        return "met"
    return "half met" if below_demonstrator or none_at_limit else "missed"


def decided_better(interval: Interval) -> bool:
    return interval.low > 0.5


def safe_improvement_bars(data: Path) -> str:
    """Issue 18's bars on the reported seeds, each with what the grid, the own-robot references and the main
    job measured, and whether it is met: on the any-bearing task, where they were set (its grid, and the main
    job as it then ran, in ``data/main-job-any-bearing/``)."""
    from nonstationary_references import seed_gaps_interval  # benchmarks/: the own-robot references

    stationary, envs = ANY_BEARING_IDS[0], ANY_BEARING_IDS
    report = grid_report(data, ANY_BEARING_IDS)
    ours = report.summary("pwcqlb", stationary)
    rate = ours.timeout_rate
    demonstrator = report.references[stationary]["sub_optimal"]
    vs = {(than, env): report.improvement("pwcqlb", than, env).timeouts for than in ("q", "qlb") for env in envs}
    own = json.loads((data / "nonstationary-references.json").read_text())
    pooled = {
        key: statistics.mean(s for row in own["seeds"] for s in row[key])
        for key in ("learned", "sub_optimal", "expert")
    }
    pooled_gap = (pooled["sub_optimal"] - pooled["learned"]) / (pooled["sub_optimal"] - pooled["expert"])
    per_seed = seed_gaps_interval(own)
    job = np.loadtxt(data / "main-job-any-bearing" / "exploit.csv", delimiter=",", skiprows=1, usecols=2)[-10:]  # steps
    clean = sum(
        not any(row["steps"] >= TIME_LIMIT and row["learning_episodes"] > LATE_EPISODE for row in run["trials"])
        for run in report.mine("pwcqlb", stationary)
    )
    runs = len(report.mine("pwcqlb", stationary))

    def verdict(met: bool) -> str:
        return "met" if met else "missed"

    def both(than: str) -> str:
        return " / ".join(vs[(than, env)].format(2) for env in envs)

    iqm_met, upper_met = ours.iqm.value <= 90, ours.iqm.high < demonstrator
    rows = [
        (
            f"stationary PWC-Q_LB: at most {ours.late_trials // 50} of {ours.late_trials} late trials at 200 (2 %)",
            f"{ours.late_timeouts} of {ours.late_trials}: {100 * rate.value:.1f} % [{100 * rate.low:.1f}, "
            f"{100 * rate.high:.1f}]",
            verdict(ours.late_timeouts <= ours.late_trials // 50),
        ),
        (
            f"stationary IQM of the last-10 ≤ 90 steps, the CI's upper end below the demonstrator's {demonstrator:.1f}",
            ours.iqm.format(1),
            f"IQM {verdict(iqm_met)}; upper end {verdict(upper_met)}",
        ),
        (
            "fewer late timeouts than Q-learning, P(PWC-Q_LB better) above 0.5: stationary / non-stationary",
            both("q"),
            verdict(all(decided_better(vs[("q", env)]) for env in envs)),
        ),
        (
            "fewer late timeouts than Q_LB: stationary / non-stationary",
            both("qlb"),
            verdict(all(decided_better(vs[("qlb", env)]) for env in envs)),
        ),
        (
            "non-stationary: half the gap between the controllers on the learner's own drained, faulted robot",
            f"last {own['last']} on the learner's own robot {pooled['learned']:.1f} against sub-optimal "
            f"{pooled['sub_optimal']:.1f} / expert {pooled['expert']:.1f} there: pooled {pooled_gap:.2f}; "
            f"per seed {per_seed.format(2)}",
            verdict(per_seed.value >= 0.5),
        ),
        (
            "main job (seed 0): last 10 below the demonstrator, none at 200",
            f"{job.mean():.1f}, {int((job >= TIME_LIMIT).sum())} at 200",
            job_verdict(job.mean() < demonstrator, job.max() < TIME_LIMIT),
        ),
        (
            "aim: no late timeout on any reported seed; gap to the expert closed ≥ 0.9",
            f"{clean} of {runs} seeds without one; gap {ours.gap.format(2)}",
            verdict(clean == runs and ours.gap.value >= 0.9),
        ),
    ]
    lines = ["| bar | measured (95 % CI) | |", "|---|---|---|"]
    return "\n".join([*lines, *(f"| {a} | {b} | {c} |" for a, b, c in rows)]) + "\n"


if __name__ == "__main__":
    main()
