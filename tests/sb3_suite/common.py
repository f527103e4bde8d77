"""What the ported SB3 tests share: our five algorithms and discrete stand-ins for the envs SB3's tests use.

SB3's tests pick ``CartPole-v1`` for DQN and ``Pendulum-v1`` for the continuous-action algorithms. Here every
algorithm takes discrete actions, so ``CartPole-v1`` stays (its Box observation gridded by :data:`CARTPOLE_BINS`)
and ``Pendulum-v1`` becomes :data:`PENDULUM_ID`: the same env with ``DiscretizeAction`` (registered below, so it can
be passed by id as SB3's tests pass ``"Pendulum-v1"``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.classic_control.pendulum import PendulumEnv
from gymnasium.wrappers import DiscretizeAction

from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning

ALGOS = [QLearning, QHat, QLB, PWCQ, PWCQLB]
PER_STEP = (QLearning, QHat, QLB)  # one update per env step
PIECEWISE_CONSTANT = (PWCQ, PWCQLB)  # one update per held action

#: Pendulum-v1 with its torque in 5 steps, as an id (SB3's tests pass env ids)
PENDULUM_ID = "SB3Suite/PendulumDiscrete-v1"

#: edges of CartPole-v1's observation (cart position, velocity, pole angle, angular velocity): 81 cells
CARTPOLE_BINS = [[-2.4, -0.8, 0.8, 2.4], [-3.0, -0.5, 0.5, 3.0], [-0.21, -0.05, 0.05, 0.21], [-3.0, -0.5, 0.5, 3.0]]
#: Pendulum's (cos θ, sin θ, θ') in 4 × 4 × 4 cells
PENDULUM_BINS = [4, 4, 4]

#: per env id: the grid of its Box observation (None: already discrete) and its largest one-step reward
ENV_NEEDS: dict[str, tuple[list | None, float]] = {
    "CartPole-v1": (CARTPOLE_BINS, 1.0),
    PENDULUM_ID: (PENDULUM_BINS, 0.0),
    "Taxi-v3": (None, 20.0),
    "Taxi-v4": (None, 20.0),
}


def make_discrete_pendulum(**kwargs: Any) -> gym.Env:
    return DiscretizeAction(PendulumEnv(**kwargs), bins=5)


if PENDULUM_ID not in gym.registry:
    gym.register(PENDULUM_ID, entry_point=make_discrete_pendulum, max_episode_steps=200)


def table_kwargs(
    model_class: type, env_id: str | None = None, bins: list | None = None, max_reward: float = 1.0
) -> dict:
    """What one of our algorithms needs beyond SB3's call: a grid for a Box observation (``bins``) and, for QHat,
    the largest reward (its optimistic start). ``env_id`` looks both up in :data:`ENV_NEEDS`."""
    if env_id is not None:
        bins, max_reward = ENV_NEEDS[env_id]
    kwargs: dict[str, Any] = {}
    if bins is not None:
        kwargs["policy_kwargs"] = dict(bins=bins)
    if model_class is QHat:
        kwargs["max_reward"] = max_reward
    return kwargs
