"""Bad input raises a clear error at construction, naming the problem and the fix."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_pwcq import PWCQLB, QHat, QLearning
from tests.toy_envs import Chain, Ramp


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(gamma=1.0), "gamma"),
        (dict(gamma=-0.1), "gamma"),
        (dict(learning_rate=-0.1), "learning_rate"),
        (dict(visit_decay=-1.0), "visit_decay"),
        (dict(exploration_initial_eps=1.5), "exploration_initial_eps"),
        (dict(exploration_final_eps=-0.1), "exploration_final_eps"),
        (dict(exploration_fraction=2.0), "exploration_fraction"),
        (dict(exploration_delta=-1), "exploration_delta"),
        (dict(exploration_delta=[1, 1]), "exploration_delta"),
        (dict(circular_actions=[True, False]), "circular_actions"),
        (dict(q_init=float("nan")), "q_init"),
        (dict(max_reward=float("inf")), "max_reward=inf must be finite"),
        (dict(max_reward=float("nan")), "max_reward=nan must be finite"),
    ],
)
def test_bad_hyperparameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        QLearning(Chain(), **kwargs)


def test_the_boundaries_of_the_ranges_are_accepted() -> None:
    """γ = 0, α = 0, ε = 0 and 1, a fraction of 0 or 1, ω = 0, δ = 0: each end of a documented range is valid."""
    for kwargs in [
        dict(gamma=0.0),
        dict(learning_rate=0.0),
        dict(visit_decay=0.0),
        dict(exploration_initial_eps=0.0, exploration_final_eps=1.0),
        dict(exploration_fraction=0.0),
        dict(exploration_fraction=1.0),
        dict(exploration_delta=0),
        dict(q_init=-1e9, max_reward=0.0),
    ]:
        model = QLearning(Chain(), **kwargs).learn(total_timesteps=10)
        assert model.num_timesteps == 10, kwargs
    still = QLearning(Chain(), learning_rate=0.0, exploration_fraction=0.0, exploration_final_eps=0.2)
    still.learn(total_timesteps=10)
    assert not still.q_table.any() and still.exploration_rate == 0.2  # α = 0 learns nothing; ε at its end at once


def test_qhat_without_an_optimistic_start() -> None:
    with pytest.raises(ValueError, match=r"^QHat \(Heger's minimax rule\) .* optimistic start"):  # names the class
        QHat(Chain())


class Spaces(gym.Env):
    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


@pytest.mark.parametrize(
    ("observation_space", "action_space", "kwargs", "error", "match"),
    [
        (spaces.Discrete(3), spaces.Box(-1, 1, (2,)), {}, TypeError, "DiscretizeAction"),
        (spaces.Dict({"a": spaces.Discrete(2)}), spaces.Discrete(2), {}, TypeError, "FlattenObservation"),
        (spaces.Box(0, 1, (2,)), spaces.Discrete(2), {}, ValueError, "bins"),
        (spaces.Box(-np.inf, np.inf, (1,)), spaces.Discrete(2), dict(bins=[5]), ValueError, "infinite bounds"),
        (spaces.Box(0, 1, (1,)), spaces.Discrete(2), dict(bins=[[0, 0.5, 0.4]]), ValueError, "strictly increasing"),
    ],
)
def test_unsupported_spaces(observation_space, action_space, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        PWCQLB(Spaces(observation_space, action_space), policy_kwargs=kwargs)


def test_a_float_cell_count_is_named() -> None:
    with pytest.raises(ValueError, match=r"bins\[0\]=5.0 must be an int"):
        QLearning(gym.make("MountainCar-v0"), policy_kwargs=dict(bins=[5.0, 5]))


def test_box_without_bins_names_the_fix() -> None:
    with pytest.raises(ValueError, match=r"policy_kwargs=dict\(bins="):
        QLearning(Ramp())
