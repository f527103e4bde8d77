"""Local ε-greedy: the window, wrapping, truncation, uniformity, and the coin."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from gymnasium import spaces
from scipy.stats import chisquare

from sb3_pwcq.exploration import EpsilonGreedy
from sb3_pwcq.grid import ActionCodec

NVEC = [6, 24, 9]  # the robot's speed × direction × rotation


def explorer(delta, circular=(False, True, False), nvec=NVEC) -> tuple[EpsilonGreedy, ActionCodec]:
    codec = ActionCodec(spaces.MultiDiscrete(nvec))
    return EpsilonGreedy(codec.actuator_table, codec.nvec, delta, list(circular)), codec


def draws(delta, greedy_actuators, n=30_000, **kwargs) -> np.ndarray:
    explore, codec = explorer(delta, **kwargs)
    greedy = int(codec.to_index(np.array([greedy_actuators]))[0])
    rng = np.random.default_rng(0)
    indices = [explore.explore(greedy, rng) for _ in range(n)]
    return codec.actuator_table[indices]


def assert_uniform(values: np.ndarray, support: list[int]) -> None:
    counts = Counter(values.tolist())
    assert set(counts) == set(support)
    assert chisquare([counts[v] for v in support]).pvalue > 0.001


def test_window_truncates_ordinary_and_wraps_circular() -> None:
    sample = draws([1, 2, 1], (0, 23, 4))
    assert_uniform(sample[:, 0], [0, 1])  # speed 0 − 1 is out of range: window truncated to {0, 1}
    assert_uniform(sample[:, 1], [21, 22, 23, 0, 1])  # direction wraps around 24
    assert_uniform(sample[:, 2], [3, 4, 5])


def test_window_at_the_upper_end() -> None:
    sample = draws(2, (5, 0, 8))
    assert_uniform(sample[:, 0], [3, 4, 5])
    assert_uniform(sample[:, 1], [22, 23, 0, 1, 2])
    assert_uniform(sample[:, 2], [6, 7, 8])


def test_wide_window_is_uniform_over_all_values() -> None:
    sample = draws([3, 12, 4], (0, 0, 0))  # 2δ + 1 ≥ n on every actuator
    for actuator, n in enumerate(NVEC):
        assert_uniform(sample[:, actuator], list(range(n)))


def test_ordinary_epsilon_greedy_is_uniform_over_all_actions() -> None:
    sample = draws(None, (2, 5, 4), n=60_000)
    flat = np.ravel_multi_index(sample.T, NVEC)
    assert_uniform(flat, list(range(int(np.prod(NVEC)))))


def test_discrete_action_window() -> None:
    codec = ActionCodec(spaces.Discrete(10))
    explore = EpsilonGreedy(codec.actuator_table, codec.nvec, 2, False)
    rng = np.random.default_rng(1)
    assert_uniform(np.array([explore.explore(9, rng) for _ in range(6000)]), [7, 8, 9])


def test_coin_probability() -> None:
    explore, _ = explorer(1)
    rng = np.random.default_rng(2)
    greedy = 100
    chosen = np.array([explore.choose(greedy, 0.3, rng) for _ in range(20_000)])
    # an explorative draw may land on the greedy action itself (1 in 2·3·3 here), so P(≠ greedy) = .3 · 17/18
    assert abs((chosen != greedy).mean() - 0.3 * 17 / 18) < 0.01
    assert all(explore.choose(greedy, 0.0, rng) == greedy for _ in range(100))


@pytest.mark.parametrize("delta", [-1, [1, 1], 1.5, [1, -2, 0]])
def test_bad_delta(delta) -> None:
    with pytest.raises(ValueError, match="exploration_delta"):
        explorer(delta)
