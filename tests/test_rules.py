"""Each rule's update against numbers computed by hand on the 3-state chain."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_pwcq import QLB, QHat, QLearning
from sb3_pwcq.rules import LowerBoundRule, MinimaxRule, StandardRule
from tests.toy_envs import Chain

# No exploration, constant α = 0.5, γ = 0.9. The table starts at q0 for action 0 and at a distinct lower
# value for action 1, so the greedy choice never meets a tie (ties are drawn at random while learning).
HAND = dict(learning_rate=0.5, gamma=0.9, visit_decay=0.0, exploration_initial_eps=0.0, exploration_final_eps=0.0)


def two_episodes(algo_class: type, q0: float = 0.0, q1: float = -50.0, **kwargs: float) -> np.ndarray:
    model = algo_class(Chain(), seed=0, q_init=q0, **{**HAND, **kwargs})
    model.q_table = np.array([[q0, q1]] * 3)
    model.learn(total_timesteps=2)  # episode 1: states 0 then 1
    model.learn(total_timesteps=2, reset_num_timesteps=False)  # episode 2, greedy on the updated table
    assert model.policy.visits.sum() == 4
    return model.q_table


def test_the_base_rule_and_collector_are_abstract() -> None:
    from sb3_pwcq.collectors import Collector
    from sb3_pwcq.rules import UpdateRule

    with pytest.raises(NotImplementedError, match=r"^$"):
        UpdateRule()(2.0, 6.0, 0.25)
    with pytest.raises(NotImplementedError, match=r"^$"):
        Collector(1, 0.9).segment_ends(0, 1, False)
    assert StandardRule.uses_step_size and LowerBoundRule.uses_step_size and not MinimaxRule.uses_step_size
    assert LowerBoundRule.logs_lower_bound_fraction and not StandardRule.logs_lower_bound_fraction
    assert not MinimaxRule.logs_lower_bound_fraction


def test_rules_alone() -> None:
    assert StandardRule()(2.0, 6.0, 0.25) == 3.0
    assert MinimaxRule()(2.0, 6.0, 0.25) == 2.0 and MinimaxRule()(2.0, -1.0, 0.25) == -1.0
    assert LowerBoundRule()(2.0, 6.0, 0.25) == 3.0 and LowerBoundRule()(2.0, -1.0, 0.25) == -1.0


def test_q_learning_by_hand() -> None:
    # ep 1: Q(0,0) = 0 + .5(−1 + .9·0 − 0) = −.5 ; Q(1,0) = .5·10 = 5
    # ep 2: Q(0,0) = −.5 + .5(−1 + .9·5 + .5) = 1.5 ; Q(1,0) = 5 + .5(10 − 5) = 7.5
    np.testing.assert_array_equal(two_episodes(QLearning), [[1.5, -50.0], [7.5, -50.0], [0.0, -50.0]])


def test_q_learning_visit_decay_by_hand() -> None:
    # ω = 1: second updates use α = .5 / 2 = .25: Q(0,0) = −.5 + .25(3.5 + .5) = .5 ; Q(1,0) = 5 + .25·5 = 6.25
    np.testing.assert_array_equal(two_episodes(QLearning, visit_decay=1.0), [[0.5, -50.0], [6.25, -50.0], [0.0, -50.0]])


def test_minimax_by_hand() -> None:
    # start 20 / 15. ep 1: Q(0,0) = min(20, −1 + .9·20) = 17 ; Q(1,0) = min(20, 10) = 10
    # ep 2: greedy(0) = a0: min(17, −1 + .9·max(10, 15)) = 12.5 ; greedy(1) = a1 (15 > 10): min(15, 10) = 10
    np.testing.assert_array_equal(two_episodes(QHat, q0=20.0, q1=15.0), [[12.5, 15.0], [10.0, 10.0], [20.0, 15.0]])


def test_qhat_optimistic_start_from_max_reward() -> None:
    model = QHat(Chain(), gamma=0.9, max_reward=10.0)
    assert model.q_table.min() == model.q_table.max() == pytest.approx(100.0)


def test_lower_bound_by_hand() -> None:
    # ep 1: Q(0,0): U = −1 < 0 → −1 ; Q(1,0): U = 10 ≥ 0 → .5·10 = 5
    # ep 2: Q(0,0): U = −1 + .9·5 = 3.5 ≥ −1 → −1 + .5·4.5 = 1.25 ; Q(1,0): U = 10 ≥ 5 → 7.5
    np.testing.assert_array_equal(two_episodes(QLB), [[1.25, -50.0], [7.5, -50.0], [0.0, -50.0]])


def test_first_update_replace_by_hand() -> None:
    # ep 1: first updates replace the start: Q(0,0) = U = −1 ; Q(1,0) = 10
    # ep 2: ordinary steps: Q(0,0) = −1 + .5(−1 + .9·10 + 1) = 3.5 ; Q(1,0) = 10 + .5(10 − 10) = 10
    table = two_episodes(QLearning, first_update="replace")
    np.testing.assert_array_equal(table, [[3.5, -50.0], [10.0, -50.0], [0.0, -50.0]])


def test_first_update_replace_only_replaces_each_pair_s_first_target() -> None:
    # After episode 1 the pairs hold their first targets: Q(0,0) = −1, Q(1,0) = 10 (a step would give −.5, 5).
    # Episode 2 steps: Q(0,0) = −1 + .5(−1 + .9·10 + 1) = 3.5 ; episode 3 steps again: 3.5 + .5(8 − 3.5) = 5.75.
    model = QLearning(Chain(), seed=0, q_init=0.0, first_update="replace", **HAND)
    model.q_table = np.array([[0.0, -50.0]] * 3)
    tables = []
    for _ in range(3):
        model.learn(total_timesteps=2, reset_num_timesteps=False)
        tables.append(model.q_table[:2, 0].tolist())
    assert tables == [[-1.0, 10.0], [3.5, 10.0], [5.75, 10.0]]


def test_unknown_first_update_is_refused() -> None:
    with pytest.raises(ValueError, match="first_update='always'"):
        QLearning(Chain(), first_update="always")
