"""The interval estimates: per-run scores by hand, aggregates and CIs equal to rliable's own for the same input."""

from __future__ import annotations

import numpy as np
import pytest
from rliable import library, metrics

from sb3_pwcq import stats

#: two runs of 30 trials: (a) slow, then 100, then 50; (b) 100, five late timeouts, then 60
CURVES = [[200] * 10 + [100] * 10 + [50] * 10, [100] * 10 + [200] * 5 + [60] * 15]


def test_per_run_scores_by_hand() -> None:
    scores = stats.RunScores.from_curves(CURVES)
    assert scores.last_steps.tolist() == [50.0, 60.0]
    assert scores.late_timeouts.tolist() == [0.0, 5.0] and scores.late_trials.tolist() == [20.0, 20.0]
    assert scores.timeout_rates.tolist() == [0.0, 0.25]
    assert scores.gaps({"sub_optimal": 140.0, "expert": 40.0}).tolist() == [0.9, 0.8]
    assert scores.gaps({"expert": 40.0}) is None
    per_run_early = stats.RunScores.from_curves(CURVES, early_trials=[0, 15])  # run (b)'s timeouts are early
    assert per_run_early.late_timeouts.tolist() == [10.0, 0.0] and per_run_early.late_trials.tolist() == [30.0, 15.0]
    with pytest.raises(ValueError, match="at least one exploitation trial"):
        stats.RunScores.from_curves([[100], []])


def test_point_estimates_by_hand() -> None:
    scores = stats.RunScores(np.array([50.0, 60.0, 100.0, 200.0]), np.zeros(4), np.full(4, 20.0))
    summary = stats.summarize(scores, {"sub_optimal": 150.0, "expert": 50.0}, reps=100)
    assert summary.iqm.value == 80.0  # the middle two of four
    assert summary.mean.value == 102.5 and summary.gap.value == pytest.approx(0.475)
    assert summary.timeout_rate.value == 0.0 and summary.n_runs == 4
    # x = [1, 2, 3] against y = [0, 2, 2]: 5 wins and 2 ties in 9 pairs -> (5 + 2 / 2) / 9
    assert stats.probability_of_improvement(np.array([1.0, 2, 3]), np.array([0.0, 2, 2]), 100).value == 6 / 9


def test_intervals_are_rlibles_own() -> None:
    """Each CI is rliable's stratified bootstrap, numpy's global stream seeded with SEED, the same replications."""
    rng = np.random.default_rng(3)
    x, y = rng.integers(40, 201, 12).astype(float), rng.integers(60, 201, 9).astype(float)
    reps = 500

    def rliable(score_dict, func):
        np.random.seed(stats.SEED)  # rliable 1.2 resamples with np.random
        points, cis = library.get_interval_estimates(score_dict, func, reps=reps)
        return float(np.ravel(points["k"])[0]), *map(float, np.ravel(cis["k"]))

    ours = stats.interval(x, metrics.aggregate_iqm, reps)
    expected = rliable({"k": x.reshape(-1, 1)}, lambda s: np.array([metrics.aggregate_iqm(s)]))
    assert (ours.value, ours.low, ours.high) == expected
    assert ours.low < ours.value < ours.high
    p = stats.probability_of_improvement(-x, -y, reps)
    expected = rliable({"k": (-x.reshape(-1, 1), -y.reshape(-1, 1))}, metrics.probability_of_improvement)
    assert (p.value, p.low, p.high) == expected
    # lower steps are better: the improvement of X over Y on steps is rliable's on the negated scores
    scores_x = stats.RunScores(x, np.zeros_like(x), np.full_like(x, 20))
    scores_y = stats.RunScores(y, np.zeros_like(y), np.full_like(y, 20))
    assert stats.improvement(scores_x, scores_y, reps).steps == p
    assert stats.improvement(scores_x, scores_y, reps).timeouts.value == 0.5  # equal (zero) rates


def test_the_same_scores_give_the_same_numbers_whatever_ran_before() -> None:
    x = np.arange(10, dtype=float)
    first = stats.interval(x, metrics.aggregate_mean, 300)
    stats.interval(x[::-1] * 3, metrics.aggregate_iqm, 300)
    np.random.seed(12345)
    state = np.random.get_state()[1].copy()
    assert stats.interval(x, metrics.aggregate_mean, 300) == first
    assert (np.random.get_state()[1] == state).all()  # the caller's global stream is left as it was


def test_performance_profile_counts_runs_below_each_threshold() -> None:
    scores = {"a": stats.RunScores(np.array([50.0, 100.0, 150.0, 200.0]), np.zeros(4), np.ones(4))}
    profiles, cis = stats.performance_profiles(scores, np.array([40.0, 60.0, 150.0, 201.0]), reps=200)
    assert profiles["a"].tolist() == [0.0, 0.25, 0.5, 1.0]  # fewer than tau steps (150 itself is not fewer)
    assert cis["a"].shape == (2, 4)


def test_formats_and_verdicts() -> None:
    assert stats.Interval(97.6, 89.5, 108.34).format() == "97.6 [89.5, 108.3]"
    assert stats.Interval(0.1, 0.05, 0.2).scaled(100).format() == "10.0 [5.0, 20.0]"
    assert stats.verdict(stats.Interval(0.7, 0.55, 0.85)) == "better"
    assert stats.verdict(stats.Interval(0.3, 0.15, 0.45)) == "worse"
    assert stats.verdict(stats.Interval(0.6, 0.45, 0.75)) == "not decided"
