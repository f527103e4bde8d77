"""The piecewise-constant collector: held actions, the SMDP target, truncation, several envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_pwcq import PWCQ, PWCQLB, QLearning
from tests.toy_envs import Ramp

EVERY_3 = dict(bins=[[0, 3, 6, 9, 12]])  # Ramp's cell changes every 3 steps
HAND = dict(learning_rate=0.5, gamma=0.5, visit_decay=0.0, exploration_initial_eps=0.0, exploration_final_eps=0.0)


def no_ties(model):
    """Start action 1 far below action 0, so the greedy action is 0 without a tie to draw."""
    model.q_table = np.array([[0.0, -50.0]] * model.q_table.shape[0])
    return model


def record_updates(model) -> list[tuple[int, int, bool]]:
    """Wrap the model's segment closing to record (start cell, next cell, terminated)."""
    seen: list[tuple[int, int, bool]] = []
    close = model._close_segment

    def recording(next_cell: int, terminated: bool, env_index: int = 0) -> None:
        seen.append((model.collector.start[env_index], next_cell, terminated))
        close(next_cell, terminated, env_index)

    model._close_segment = recording
    return seen


def test_smdp_update_by_hand() -> None:
    # γ = .5. Cell j holds the steps reaching x = 3j+1, 3j+2, 3j+3 (rewards = x):
    # G0 = 1 + .5·2 + .25·3 = 2.75, G1 = 4 + 2.5 + 1.5 = 8, G2 = 7 + 4 + 2.25 = 13.25, G3 = 10 + 5.5 + 3 = 18.5
    # episode 1 (updates in order; each next cell still 0): Q(j, 0) = .5 Gj; the last one is terminal.
    model = no_ties(PWCQ(Ramp(), policy_kwargs=EVERY_3, seed=0, **HAND))
    model.learn(total_timesteps=12)
    np.testing.assert_array_equal(model.q_table[:, 0], [1.375, 4.0, 6.625, 9.25])
    assert model.policy.visits.sum() == 4
    # episode 2: Q(0,0) = 1.375 + .5(2.75 + .125·4 − 1.375) = 2.3125, then Q(1,0) = 4 + .5(8 + .125·6.625 − 4) ...
    model.learn(total_timesteps=3, reset_num_timesteps=False)
    assert model.q_table[0, 0] == 2.3125


def test_action_held_exactly_k_steps_and_no_self_update() -> None:
    env = Ramp()
    model = PWCQ(env, policy_kwargs=EVERY_3, seed=3, exploration_initial_eps=1.0, exploration_final_eps=1.0)
    updates = record_updates(model)
    model.learn(total_timesteps=12 * 20)
    blocks = np.array(env.actions).reshape(-1, 3)
    assert (blocks == blocks[:, :1]).all(), "the action changed inside a cell"
    assert len(set(blocks[:, 0].tolist())) == 2, "exploration should have tried both actions"
    assert len(updates) == 4 * 20
    assert all(start != nxt for start, nxt, terminated in updates if not terminated)


def test_per_step_collector_updates_every_step() -> None:
    model = QLearning(Ramp(), policy_kwargs=EVERY_3, seed=0, **HAND)
    updates = record_updates(model)
    model.learn(total_timesteps=12)
    assert len(updates) == 12
    assert sum(start == nxt for start, nxt, _ in updates) == 8  # the self-updates PWC avoids


def test_truncation_closes_held_action_and_bootstraps() -> None:
    # TimeLimit 4: segment 0 (x: 0→3) closes on the cell change; segment 1 starts in cell 1 and is cut at
    # x = 4, still in cell 1: the one documented self-update, bootstrapping from the last observation.
    # Cell 1 starts at 6 (action 0) so that the bootstrap max Q(1,·) is not zero and each mistake gives its own value.
    env = gym.wrappers.TimeLimit(Ramp(), max_episode_steps=4)
    model = PWCQ(env, policy_kwargs=EVERY_3, seed=0, **HAND)
    model.q_table = np.array([[0.0, -50.0], [6.0, -50.0], [0.0, -50.0], [0.0, -50.0]])
    updates = record_updates(model)
    model.learn(total_timesteps=4)
    assert updates == [(0, 1, False), (1, 1, False)]
    # segment 0 (3 steps, G = 2.75): U = 2.75 + .125 · max Q(1,·) = 2.75 + .75 = 3.5 → Q(0,0) = .5 · 3.5 = 1.75
    assert model.q_table[0, 0] == 1.75
    # segment 1 (1 step, r = 4), cut: U = 4 + .5 · max Q(1,·) = 4 + 3 = 7 → Q(1,0) = 6 + .5 (7 − 6) = 6.5.
    # As a termination it would be U = 4 → 5; bootstrapping from the reset observation (cell 0, max 1.75)
    # U = 4.875 → 5.4375; from nothing (max Q = 0, as the old test set it up) 6 + .5 (4 − 6) = 5.
    assert model.q_table[1, 0] == 6.5
    assert model.policy.visits.sum() == 2


def test_two_envs_hold_their_own_segments() -> None:
    venv = make_vec_env(lambda: gym.wrappers.TimeLimit(Ramp(), max_episode_steps=5), n_envs=2, seed=0)
    model = PWCQLB(venv, policy_kwargs=EVERY_3, seed=0, exploration_initial_eps=1.0, exploration_final_eps=1.0)
    model.learn(total_timesteps=2 * 50)
    for sub_env in venv.envs:
        actions = sub_env.unwrapped.actions
        # episodes of 5 steps: cells hold steps 1-3 and 4-5 (the second cut by the time limit)
        for episode in np.array(actions).reshape(-1, 5):
            assert len(set(episode[:3])) == 1 and len(set(episode[3:])) == 1
    assert model.policy.visits.sum() == 2 * 10 * 2


def test_learn_twice_continues_held_action() -> None:
    # Stopping in the middle of a held action and continuing gives the same table as one learn().
    one = PWCQ(Ramp(), policy_kwargs=EVERY_3, seed=5, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    one.learn(total_timesteps=100)
    two = PWCQ(Ramp(), policy_kwargs=EVERY_3, seed=5, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    two.learn(total_timesteps=50)
    assert two.collector.held[0] >= 0 and two.collector.steps[0] == 50 % 12 % 3
    two.learn(total_timesteps=50, reset_num_timesteps=False)
    np.testing.assert_array_equal(one.q_table, two.q_table)
    np.testing.assert_array_equal(one.policy.visits, two.policy.visits)


@pytest.mark.parametrize("algo_class", [QLearning, PWCQ])
def test_callback_stop_leaves_table_consistent(algo_class: type) -> None:
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    model = algo_class(Ramp(), policy_kwargs=EVERY_3, seed=0)
    model.learn(total_timesteps=10_000, callback=StopTrainingOnMaxEpisodes(max_episodes=3))
    assert model.num_timesteps == 36
    updates_per_episode = 12 if algo_class is QLearning else 4
    assert model.policy.visits.sum() == 3 * updates_per_episode
