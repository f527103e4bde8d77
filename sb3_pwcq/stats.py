"""Interval estimates for runs of the protocol, with rliable (Agarwal et al., "Deep RL at the Edge of the
Statistical Precipice", NeurIPS 2021).

The unit of evidence is a run (one seed: its own recording, learner and env); its trials are not
independent of each other, so every bootstrap resamples runs, never trials. Per run:

- **last-10 steps**: the mean steps of its last 10 exploitation trials (lower is better);
- **late timeouts**: how many of its late exploitation trials (after learning episode 50, i.e. after trial
  10 at one trial every 5 episodes) hit the time limit, out of how many;
- **gap closed**: ``(sub − last-10 steps) / (sub − expert)`` with the reference controllers' mean steps
  taken as constants (1: as good as the expert, 0: no better than the demonstrator).

Aggregates over runs, each with a 95 % percentile CI from rliable's stratified bootstrap
(:func:`rliable.library.get_interval_estimates`, :data:`REPS` replications): the interquartile mean (IQM)
and the mean of the last-10 steps, the late-timeout rate (the mean of the per-run rates: with equal trials per
run, the pooled rate), and the mean gap closed. Between two settings X and Y: the probability of improvement
P(X better than Y) (rliable's Mann–Whitney estimate: a tie counts one half), for the last-10 steps and for the
late-timeout rate. P = 0.5 is no difference; a verdict needs its CI to exclude 0.5.

Every bootstrap draws from numpy's stream seeded anew with :data:`SEED`: the same runs give the same numbers,
whatever else was computed before (the tables do not depend on the order runs finished in).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import statistics
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rliable import library, metrics

from sb3_pwcq.protocol import trial_x

LAST = 10  #: the last-10 trials
TIME_LIMIT = 200  #: the robot's ids' episode limit, in env steps
EARLY_TRIALS = 10  #: trials up to this one (learning episode 50 at one trial every 5) are not "late"
LATE_EPISODE = 50  #: trials after this learning episode are "late" ("hit 200 steps after trial 50")
EXPERT_FACTOR = 1.2  #: "expert level": a trial within 1.2× the expert's mean steps
REPORTED_SEEDS = range(20)  #: the runs the docs report; tuning uses seeds from 100 on
#: bootstrap replications: rliable's default for performance profiles. Its 50,000 for point estimates costs
#: minutes per table here (a Python call per replication); at 2,000 a CI bound moves by well under its width.
REPS = 2_000
SEED = 0  #: every bootstrap's RandomState seed
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % CI."""

    value: float
    low: float
    high: float

    def format(self, digits: int = 1) -> str:
        return f"{self.value:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"

    def scaled(self, factor: float) -> Interval:
        return Interval(self.value * factor, self.low * factor, self.high * factor)


@dataclass(frozen=True)
class RunScores:
    """One setting's per-run scores, one entry per run (seed), in a fixed order."""

    last_steps: np.ndarray  #: mean steps of each run's last 10 trials
    late_timeouts: np.ndarray  #: each run's late trials that hit the time limit
    late_trials: np.ndarray  #: each run's late trials

    @classmethod
    def from_curves(
        cls,
        curves: Sequence[Sequence[int]],
        early_trials: int | Sequence[int] = EARLY_TRIALS,
        time_limit: int = TIME_LIMIT,
    ) -> RunScores:
        """From each run's exploitation-trial steps, in trial order; the trials after the first
        ``early_trials`` (one number for every run, or one per run) are late."""
        if not curves or any(len(curve) == 0 for curve in curves):
            raise ValueError("Every run needs at least one exploitation trial.")
        early = [early_trials] * len(curves) if isinstance(early_trials, int) else list(early_trials)
        late = [list(curve[n:]) for curve, n in zip(curves, early, strict=True)]
        return cls(
            last_steps=np.array([np.mean(curve[-LAST:]) for curve in curves], dtype=np.float64),
            late_timeouts=np.array([sum(s >= time_limit for s in steps) for steps in late], dtype=np.float64),
            late_trials=np.array([len(steps) for steps in late], dtype=np.float64),
        )

    @property
    def n_runs(self) -> int:
        return len(self.last_steps)

    @property
    def timeout_rates(self) -> np.ndarray:
        """Each run's share of late trials at the limit (0 for a run without late trials)."""
        return np.divide(
            self.late_timeouts, self.late_trials, out=np.zeros_like(self.late_timeouts), where=self.late_trials > 0
        )

    def gaps(self, references: Mapping[str, float]) -> np.ndarray | None:
        """Each run's gap closed between the sub-optimal and the expert controllers (None without both)."""
        sub, expert = references.get("sub_optimal"), references.get("expert")
        if not sub or not expert or sub == expert:
            return None
        return (sub - self.last_steps) / (sub - expert)


def _column(values: np.ndarray) -> np.ndarray:
    """rliable's layout: (runs × tasks), one task."""
    return np.asarray(values, dtype=np.float64).reshape(-1, 1)


def bootstrap(score_dict: Mapping[str, Any], func: Callable[..., Any], reps: int) -> tuple[dict, dict]:
    """rliable's stratified bootstrap (percentile CIs), its resamples drawn from numpy's global stream seeded
    with :data:`SEED` (rliable 1.2 draws its indices from ``np.random``, whatever ``random_state`` it is
    given); the caller's global stream is restored afterwards."""
    saved = np.random.get_state()
    np.random.seed(SEED)
    try:
        return library.get_interval_estimates(score_dict, func, reps=reps, confidence_interval_size=CONFIDENCE)
    finally:
        np.random.set_state(saved)


class IntervalMemo:
    """Intervals computed before, by what they were computed from: the bootstrap's kind, its replications,
    seed and level, and the exact bytes of its inputs. A docs table is re-derived from its data in seconds
    instead of minutes (a probability of improvement costs ~2,000 Mann–Whitney tests), and it cannot go
    stale: changed data are new keys, computed afresh. :meth:`used` is what the tables needed, to be saved."""

    def __init__(self, known: Mapping[str, Sequence[float]] | None = None) -> None:
        self.known = {key: tuple(value) for key, value in (known or {}).items()}
        self.used: dict[str, tuple[float, float, float]] = {}

    @staticmethod
    def key(kind: str, reps: int, *inputs: np.ndarray) -> str:
        digest = hashlib.sha256(f"{kind}|{reps}|{SEED}|{CONFIDENCE}".encode())
        for values in inputs:
            values = np.ascontiguousarray(values, dtype=np.float64)
            digest.update(f"|{values.shape}|".encode() + values.tobytes())
        return digest.hexdigest()

    def get(self, key: str, compute: Callable[[], Interval]) -> Interval:
        if key not in self.known:
            found = compute()
            self.known[key] = (found.value, found.low, found.high)
        self.used[key] = self.known[key]
        return Interval(*self.used[key])


_memo: IntervalMemo | None = None


@contextlib.contextmanager
def remembered_intervals(path: Path, save: str | None = None) -> Iterator[IntervalMemo]:
    """Within the block, intervals come from the JSON file ``path`` when their inputs are the same (see
    :class:`IntervalMemo`). ``save="add"`` then writes the file back with the intervals used added;
    ``save="exactly"`` with only those (after regenerating every table: what no table uses goes)."""
    global _memo

    def read() -> dict[str, list[float]]:
        return json.loads(Path(path).read_text()) if Path(path).exists() else {}

    previous, _memo = _memo, IntervalMemo(read())
    try:
        yield _memo
        if save is not None:  # "add" reads the file again: another table may have been written meanwhile
            kept = _memo.used if save == "exactly" else {**read(), **_memo.used}
            Path(path).write_text(json.dumps(dict(sorted(kept.items())), indent=0) + "\n")
    finally:
        _memo = previous


def _remembered(kind: str, reps: int, inputs: Sequence[np.ndarray], compute: Callable[[], Interval]) -> Interval:
    return compute() if _memo is None else _memo.get(IntervalMemo.key(kind, reps, *inputs), compute)


def interval(values: np.ndarray, aggregate: Callable[[np.ndarray], float], reps: int = REPS) -> Interval:
    """``aggregate`` over runs (an rliable metric) with its stratified-bootstrap CI."""

    def compute() -> Interval:
        points, cis = bootstrap({"x": _column(values)}, lambda scores: np.array([aggregate(scores)]), reps)
        return Interval(float(points["x"][0]), float(cis["x"][0][0]), float(cis["x"][1][0]))

    name = f"{aggregate.__module__}.{aggregate.__qualname__}"
    if "<" in name:  # a lambda or a local function: no name that says what it computes, so nothing to key by
        return compute()
    return _remembered(f"interval:{name}", reps, [values], compute)


def probability_of_improvement(better: np.ndarray, worse: np.ndarray, reps: int = REPS) -> Interval:
    """P(a run of the first scores beats one of the second), higher scores better, with its CI."""

    def compute() -> Interval:
        points, cis = bootstrap({"x,y": (_column(better), _column(worse))}, metrics.probability_of_improvement, reps)
        low, high = np.ravel(cis["x,y"])
        return Interval(float(points["x,y"]), float(low), float(high))

    return _remembered("probability_of_improvement", reps, [better, worse], compute)


@dataclass(frozen=True)
class Summary:
    """One setting's aggregates, each with its CI."""

    n_runs: int
    iqm: Interval  #: IQM of the last-10 steps
    mean: Interval  #: mean of the last-10 steps
    timeout_rate: Interval  #: late trials at the limit / late trials
    late_timeouts: int
    late_trials: int
    gap: Interval | None  #: mean gap closed (None without both reference controllers)


def summarize(scores: RunScores, references: Mapping[str, float], reps: int = REPS) -> Summary:
    gaps = scores.gaps(references)
    return Summary(
        n_runs=scores.n_runs,
        iqm=interval(scores.last_steps, metrics.aggregate_iqm, reps),
        mean=interval(scores.last_steps, metrics.aggregate_mean, reps),
        timeout_rate=interval(scores.timeout_rates, metrics.aggregate_mean, reps),
        late_timeouts=int(scores.late_timeouts.sum()),
        late_trials=int(scores.late_trials.sum()),
        gap=None if gaps is None else interval(gaps, metrics.aggregate_mean, reps),
    )


@dataclass(frozen=True)
class Improvement:
    """P(X better than Y) for the last-10 steps and for the late-timeout rate (fewer is better for both)."""

    steps: Interval
    timeouts: Interval


def improvement(x: RunScores, y: RunScores, reps: int = REPS) -> Improvement:
    """How likely a run of X does better than one of Y: fewer last-10 steps; fewer late timeouts."""
    return Improvement(
        steps=probability_of_improvement(-x.last_steps, -y.last_steps, reps),
        timeouts=probability_of_improvement(-x.timeout_rates, -y.timeout_rates, reps),
    )


def performance_profiles(
    scores: Mapping[str, RunScores], thresholds: np.ndarray, reps: int = REPS
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable's score distributions of the last-10 steps: per setting, the fraction of runs that took fewer
    than each threshold of steps, with its CI (lower-is-better steps enter rliable negated)."""
    profile = np.asarray(thresholds, dtype=np.float64)
    return bootstrap(
        {name: _column(-s.last_steps) for name, s in scores.items()},
        lambda runs: library.score_distributions(runs, -profile),
        reps,
    )


def verdict(p: Interval) -> str:
    """How a probability of improvement reads: better / worse when its CI excludes 0.5, else not decided."""
    if p.low > 0.5:
        return "better"
    if p.high < 0.5:
        return "worse"
    return "not decided"


SUMMARY_COLUMNS = (
    "runs",
    "last-10 IQM [95 % CI]",
    "last-10 mean [95 % CI]",
    "late 200-step trials",
    "late 200-step rate % [95 % CI]",
    "gap closed [95 % CI]",
)


def summary_cells(summary: Summary) -> list[str]:
    """A :class:`Summary` as the cells of :data:`SUMMARY_COLUMNS`."""
    return [
        str(summary.n_runs),
        summary.iqm.format(),
        summary.mean.format(),
        f"{summary.late_timeouts} / {summary.late_trials}",
        summary.timeout_rate.scaled(100).format(),
        "—" if summary.gap is None else summary.gap.format(digits=2),
    ]


def improvement_cells(p: Improvement) -> list[str]:
    return [p.steps.format(digits=2), p.timeouts.format(digits=2)]


def summary_record(summary: Summary) -> dict[str, float | int | str]:
    """A :class:`Summary` as flat CSV fields: each interval as value, low and high."""
    record: dict[str, float | int | str] = {"runs": summary.n_runs}
    for name in ("iqm", "mean", "timeout_rate", "gap"):
        estimate = getattr(summary, name)
        for part in ("value", "low", "high"):
            record[f"{name}_{part}"] = "" if estimate is None else round(getattr(estimate, part), 6)
    record["late_timeouts"], record["late_trials"] = summary.late_timeouts, summary.late_trials
    return record


def improvement_record(p: Improvement, prefix: str) -> dict[str, float]:
    return {
        f"{prefix}_{what}_{part}": round(getattr(getattr(p, what), part), 6)
        for what in ("steps", "timeouts")
        for part in ("value", "low", "high")
    }


# ----------------------------------------------------------------------------------------------- a run's scores
def last10_mean(steps: Sequence[int]) -> float:
    """The mean steps of a run's last :data:`LAST` trials (NaN without a trial)."""
    return float(np.mean(steps[-LAST:])) if len(steps) else math.nan


def late_timeouts(
    trials: Sequence[Mapping[str, Any]], late_episode: int = LATE_EPISODE, time_limit: int = TIME_LIMIT
) -> tuple[int, int]:
    """The trials after learning episode ``late_episode`` that hit the time limit, and how many there were."""
    late = [int(t["steps"]) for t in trials if int(t["learning_episodes"]) > late_episode]
    return sum(s >= time_limit for s in late), len(late)


def first_reaching(trials: Sequence[Mapping[str, Any]], offset: int, threshold: float, strictly: bool) -> int | None:
    """Env steps taken before the first trial with fewer (``strictly``) or at most ``threshold`` steps; None if
    no trial got there."""
    for x, trial in zip(trial_x(trials, offset), trials, strict=True):
        steps = int(trial["steps"])
        if steps < threshold or (not strictly and steps <= threshold):
            return x
    return None


def reached_median(values: Sequence[int | None]) -> tuple[float | None, str]:
    """The median over runs of the env steps until a bar was first reached, a run that never did counting as
    never (after every number): the median (None when it is never) and its text ("never" when fewer than half
    the runs got there, "≥ X" when exactly half did, X the last of them)."""
    reached = sorted(v for v in values if v is not None)
    n, k = len(values), len(reached)
    if 2 * k <= n:  # the median run never got there
        return None, "never" if k == 0 or 2 * k < n else f"≥ {reached[-1]:,}"
    median = statistics.median(reached + [math.inf] * (n - k))
    return median, f"{median:,.0f}"
