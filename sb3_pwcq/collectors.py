"""Collectors: when an update happens, and with which ``(s, a, return, discount, s')``.

Both collectors share one piece of bookkeeping: a *segment* is an action held from a start cell; each env
step adds ``γ^k r`` to its return and multiplies its discount by ``γ``; when the segment ends, the learner
performs one update with target ``return + discount · max Q(s', ·)`` (no bootstrap on termination).

- :class:`PerStepCollector`: every step ends the segment, so the return is ``r`` and the discount ``γ``
  (ordinary one-step Q-learning).
- :class:`PiecewiseConstantCollector`: the segment ends when the discretized state changes or the episode
  ends, giving the SMDP target ``Σ_{i=1..N} γ^(i−1) r_i + γ^N max Q(s', ·)`` with ``s' ≠ s``. The one
  case where ``s' = s`` is a time-limit truncation inside the start cell: the held action is closed there
  and bootstraps from the last observation, because the episode was cut, not finished.

A learner with ``discount_by="elapsed_time"`` books each step with its own factor ``γ^(dt_i / period)``
instead of ``γ`` (:meth:`Collector.add_with_discount`), so the segment's target becomes
``Σ γ^(t_(i−1) / period) r_i + γ^(t_N / period) max Q(s', ·)``, ``t_i = dt_1 + … + dt_i``.

Each sub-env of a VecEnv has its own segment. The exploration decision is taken when a segment begins
(once per held action). Segments survive between ``learn()`` calls; they are dropped when the env is
reset (``learn(reset_num_timesteps=True)``, loading a model).
"""

from __future__ import annotations


class Collector:
    """Per-env segment bookkeeping shared by both collectors.

    :param n_envs: number of sub-envs
    :param gamma: discount factor
    """

    #: whether ``train/hold_steps_mean`` is logged
    logs_hold_steps = False

    def __init__(self, n_envs: int, gamma: float) -> None:
        self.n_envs = n_envs
        self.gamma = gamma
        self.reset()

    def reset(self) -> None:
        """Drop every segment in progress (the env was reset)."""
        n = self.n_envs
        self.held: list[int] = [-1] * n  # held action index, -1 when no segment is open
        self.start: list[int] = [0] * n  # the segment's start cell
        self.returns: list[float] = [0.0] * n  # Σ γ^(i−1) r_i so far
        self.discounts: list[float] = [1.0] * n  # γ^N so far
        self.steps: list[int] = [0] * n  # N so far

    def begin(self, env_index: int, cell: int, action: int) -> None:
        """Open a segment: hold ``action`` from ``cell``."""
        self.held[env_index] = action
        self.start[env_index] = cell
        self.returns[env_index] = 0.0
        self.discounts[env_index] = 1.0
        self.steps[env_index] = 0

    def accumulate(self, env_index: int, reward: float) -> None:
        """Add one step's reward to the open segment."""
        self.returns[env_index] += self.discounts[env_index] * reward
        self.discounts[env_index] *= self.gamma
        self.steps[env_index] += 1

    def accumulate_with_discount(self, env_index: int, reward: float, step_discount: float) -> None:
        """:meth:`accumulate` with this step's own discount factor in place of γ (``γ^(dt / period)`` when
        the learner discounts by elapsed time): the reward is weighted by the product of the earlier steps'
        factors, the segment's discount multiplied by this one. With ``step_discount == γ`` the same floats
        as :meth:`accumulate`."""
        self.returns[env_index] += self.discounts[env_index] * reward
        self.discounts[env_index] *= step_discount
        self.steps[env_index] += 1

    def segment_ends(self, env_index: int, next_cell: int, done: bool) -> bool:
        raise NotImplementedError

    def add(self, env_index: int, reward: float, next_cell: int, done: bool) -> bool:
        """:meth:`accumulate` one step, then say whether the segment ends (:meth:`segment_ends`)."""
        self.accumulate(env_index, reward)
        return self.segment_ends(env_index, next_cell, done)

    def add_with_discount(
        self, env_index: int, reward: float, next_cell: int, done: bool, step_discount: float
    ) -> bool:
        """:meth:`add` with this step's own discount factor (:meth:`accumulate_with_discount`). Both collectors
        share it: a per-step segment was just begun, so its return is ``r`` and its discount ``step_discount``."""
        self.accumulate_with_discount(env_index, reward, step_discount)
        return self.segment_ends(env_index, next_cell, done)

    def pop(self, env_index: int) -> tuple[int, int, float, float, int]:
        """End the segment and return ``(start cell, action, return, discount, steps)``."""
        i = env_index
        action = self.held[i]
        self.held[i] = -1
        return self.start[i], action, self.returns[i], self.discounts[i], self.steps[i]


class PerStepCollector(Collector):
    """One update per env step (discount γ)."""

    def segment_ends(self, env_index: int, next_cell: int, done: bool) -> bool:
        return True

    def add(self, env_index: int, reward: float, next_cell: int, done: bool) -> bool:
        self.returns[env_index], self.discounts[env_index], self.steps[env_index] = self.one_step(reward)
        return True

    def one_step(self, reward: float) -> tuple[float, float, int]:
        """The segment one step makes: (return, discount, steps). It is :meth:`accumulate`'s arithmetic on a
        segment just begun, written out: ``0 + 1·r``, ``1·γ``, ``0 + 1`` (the same floats)."""
        return 0.0 + reward, self.gamma, 1


class PiecewiseConstantCollector(Collector):
    """Hold the action until the cell changes or the episode ends, then one SMDP update."""

    logs_hold_steps = True

    def segment_ends(self, env_index: int, next_cell: int, done: bool) -> bool:
        return done or next_cell != self.start[env_index]
