"""Tiny envs whose values can be computed by hand."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Chain(gym.Env):
    """States 0 → 1 → 2 (terminal), whatever the action: reward −1, then +10 on reaching state 2."""

    observation_space = spaces.Discrete(3)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.state = 0
        return self.state, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        self.state += 1
        terminal = self.state == 2
        return self.state, 10.0 if terminal else -1.0, terminal, False, {}


class Ramp(gym.Env):
    """A 1-D position that grows by 1 per step from 0 to ``length`` (terminal); the reward of the step
    that reaches position ``x`` is ``x``. Gridded by edges every ``k``, the cell changes every ``k`` steps.
    The action has no effect; ``actions`` records what was sent."""

    action_space = spaces.Discrete(2)

    def __init__(self, length: int = 12) -> None:
        self.length = length
        self.observation_space = spaces.Box(0.0, float(length), shape=(1,), dtype=np.float32)
        self.actions: list[int] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.x = 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.actions.append(int(action))
        self.x += 1
        return np.array([float(self.x)], dtype=np.float32), float(self.x), self.x == self.length, False, {}


class Gamble(gym.Env):
    """One decision: action 0 pays 0 or 10 with equal odds, action 1 pays 4 for sure; then the end.

    Expected values: Q(0) = 5, Q(1) = 4. Worst cases: Q(0) = 0, Q(1) = 4.
    """

    observation_space = spaces.Discrete(1)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        reward = 4.0 if action == 1 else float(10 * self.np_random.integers(2))
        return 0, reward, True, False, {}


class Corridor(gym.Env):
    """Deterministic corridor of ``n`` cells; actions 0 = left, 1 = stay, 2 = right; reward −1 per step,
    terminal at the right end. Its Q* is given by :func:`corridor_q_star`."""

    action_space = spaces.Discrete(3)

    def __init__(self, n: int = 5) -> None:
        self.n = n
        self.observation_space = spaces.Discrete(n)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.state = 0
        return self.state, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        self.state = int(np.clip(self.state + int(action) - 1, 0, self.n - 1))
        return self.state, -1.0, self.state == self.n - 1, False, {}


def corridor_q_star(n: int, gamma: float, sweeps: int = 1000) -> np.ndarray:
    """Value iteration on :class:`Corridor` (the terminal row stays 0: it is never updated)."""
    q = np.zeros((n, 3))
    for _ in range(sweeps):
        new = np.zeros_like(q)
        for s in range(n - 1):
            for a in range(3):
                s_next = int(np.clip(s + a - 1, 0, n - 1))
                new[s, a] = -1.0 + (0.0 if s_next == n - 1 else gamma * q[s_next].max())
        q = new
    return q


class Faulty(gym.Env):
    """Discrete env that raises on its ``fail_at``-th step (counting over its whole life)."""

    observation_space = spaces.Discrete(3)
    action_space = spaces.Discrete(2)

    def __init__(self, fail_at: int, exception: type[BaseException] = RuntimeError) -> None:
        self.fail_at, self.exception, self.n_steps = fail_at, exception, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self.state = 0
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        self.n_steps += 1
        if self.n_steps == self.fail_at:
            raise self.exception("sensor cable unplugged")
        self.state = (self.state + 1 + int(action)) % 3
        return self.state, -1.0, self.state == 2, False, {}
