"""Convergence on small MDPs with known answers."""

from __future__ import annotations

import numpy as np

from sb3_pwcq import QLB, QHat, QLearning
from tests.toy_envs import Corridor, Gamble, corridor_q_star

UNIFORM = dict(exploration_initial_eps=1.0, exploration_final_eps=1.0)  # off-policy: every pair keeps being tried


def test_q_learning_reaches_q_star_of_a_deterministic_mdp() -> None:
    gamma = 0.9
    model = QLearning(Corridor(5), gamma=gamma, learning_rate=0.5, visit_decay=0.0, seed=0, **UNIFORM)
    model.learn(total_timesteps=20_000)
    np.testing.assert_allclose(model.q_table, corridor_q_star(5, gamma), atol=1e-9)


def test_stochastic_mdp_worst_case_expected_and_lower_bound() -> None:
    common = dict(gamma=0.9, seed=0, **UNIFORM)
    q_hat = QHat(Gamble(), q_init=20.0, **common).learn(total_timesteps=2_000)
    q_learning = QLearning(Gamble(), learning_rate=1.0, visit_decay=1.0, **common).learn(total_timesteps=20_000)
    q_lb = QLB(Gamble(), learning_rate=1.0, visit_decay=1.0, **common).learn(total_timesteps=20_000)
    # Heger: the worst case of each action (0 for the gamble, 4 for the sure thing)
    np.testing.assert_array_equal(q_hat.q_table, [[0.0, 4.0]])
    # Q-learning with α = 1/n is the running mean: the expected values 5 and 4
    np.testing.assert_allclose(q_learning.q_table, [[5.0, 4.0]], atol=0.15)
    # the lower bound ends at or below Q-learning (and exactly 4 on the deterministic action)
    assert q_lb.q_table[0, 0] <= q_learning.q_table[0, 0]
    assert q_lb.q_table[0, 0] < 1.0  # a fresh 0 payout resets it; α = 1/n keeps later gains small
    assert q_lb.q_table[0, 1] == 4.0
    # greedy choices: Q-learning gambles, the two pessimists take the sure 4
    assert q_learning.predict(0, deterministic=True)[0] == 0
    assert q_hat.predict(0, deterministic=True)[0] == 1 and q_lb.predict(0, deterministic=True)[0] == 1
