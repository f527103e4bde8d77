"""Piecewise-constant deep Q-learning on SB3: :class:`PWCDQN` and, with sb3-contrib, :class:`PWCQRDQN`.

The paper's piecewise-constant idea without the table. The network sees the continuous observation; a coarse
grid over it (:class:`~sb3_pwcq.grid.StateGrid`, ``bins`` as the tabular policies take them, or the env's
``pwcq_defaults``) only decides when a held action ends. Per sub-env, the action chosen when a segment
begins (ε-greedy, or the paper's local ε-greedy over the actuators of a flattened ``MultiDiscrete``) is held
until the observation's cell changes or the episode ends; the segment then becomes **one** replay transition
``(s, a, Σ_{i=1..N} γ^(i−1) r_i, s', γ^N)``, booked by :class:`~sb3_pwcq.collectors.PiecewiseConstantCollector`
as for the tabular learners. :class:`SegmentReplayBuffer` stores each transition's discount and returns it as
``ReplayBufferSamples.discounts``, which SB3's DQN (since 2.7) and sb3-contrib's QR-DQN read in place of
``gamma`` in their target, as for SB3's ``NStepReplayBuffer``: the gradient step is theirs, unchanged.

- Termination: no bootstrap (the transition's ``done`` is 1).
- Time-limit truncation: the held action is closed and bootstraps from the last real observation
  (``info["terminal_observation"]``), even when that is still in the start cell.
- The decision is taken once per segment: warm-up (``learning_starts``) actions are uniform, later ones ε-greedy
  with the current ``exploration_rate``; between two decisions no forward pass is made.
- Everything else is SB3's: the learn loop, ``train_freq`` / ``gradient_steps`` (counted in env steps, so a
  PWC-DQN run does as many gradient steps as a DQN run of the same length), the target network, callbacks,
  logging (plus ``train/hold_steps_mean``), ``save`` / ``load`` / ``save_replay_buffer``, ``evaluate_policy``.
- ``predict(deterministic=True)`` is the network's greedy action for the observation, re-decided every step
  (the interrupted-option policy of Sutton, Precup & Singh, 1999); only learning holds actions.

Demonstrations: ``PWCDQN(..., demonstrations=demos, demo_gradient_steps=n)`` cuts the recording into segments
as the tabular ``pretrain`` does, puts them into the replay buffer at the first ``learn()``, and first takes
``n`` gradient steps on the buffer alone. :func:`add_demonstrations` does the same for any SB3 off-policy model;
for plain DQN it stores per-step transitions, so DQN and PWC-DQN can be compared on the same data.

    from sb3_pwcq import PWCDQN
    model = PWCDQN("MlpPolicy", "MountainCar-v0", bins=[8, 8], learning_starts=1000)
    model.learn(50_000)

A recording beside the on-line data, RLPD's recipe (Ball, Smith, Kostrikov & Levine, ICML 2023) on SB3's actor-critics:
:class:`DemoSAC` and :class:`DemoTD3` keep it in a second replay buffer (:class:`DemoReplayBuffer`) and draw half of
every batch from it, their critics normalise every hidden layer (:class:`LayerNormContinuousCritic`), and their
``gradient_steps`` per env step is the update-to-data ratio; :class:`DemoSAC` says what of RLPD is kept.

    model = DemoSAC("MlpPolicy", env, demonstrations=demos, gradient_steps=4)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy

from sb3_pwcq.collectors import Collector, PiecewiseConstantCollector
from sb3_pwcq.demonstrations import Demonstrations, DemonstrationSource, as_demonstrations, space_to_json
from sb3_pwcq.exploration import EpsilonGreedy
from sb3_pwcq.extras import require_extra
from sb3_pwcq.grid import BinsSpec, StateGrid
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction

__all__ = [
    "PWCDQN",
    "PWCQRDQN",  # noqa: F822  (defined on first use by the module's __getattr__: sb3-contrib is optional)
    "DemoMixin",
    "DemoReplayBuffer",
    "DemoSAC",
    "DemoTD3",
    "LayerNormContinuousCritic",
    "LayerNormSACPolicy",
    "LayerNormTD3Policy",
    "PWCMixin",
    "SegmentReplayBuffer",
    "Segments",
    "add_demonstrations",
    "convert_demonstrations",
    "rescale_bins",
]

_SB3_VERSION = tuple(int(part) for part in stable_baselines3.__version__.split(".")[:2])
if _SB3_VERSION < (2, 7):  # pragma: no cover - the installed SB3 is newer
    raise ImportError(
        f"sb3_pwcq.deep needs stable-baselines3 >= 2.7 (its DQN reads ReplayBufferSamples.discounts); "
        f"found {stable_baselines3.__version__}."
    )

SelfPWC = TypeVar("SelfPWC", bound="PWCMixin")


# ----------------------------------------------------------------------------------------------- the buffer
class SegmentReplayBuffer(ReplayBuffer):
    """A replay buffer whose transitions each carry their own bootstrap discount (``γ^N`` of a held segment).

    Samples are SB3's ``ReplayBufferSamples`` with ``discounts`` set, which DQN's and QR-DQN's targets use in
    place of ``gamma``. Storage is one flat column (whatever ``n_envs``): the sub-envs close their segments at
    different times, so transitions arrive one by one, not one row per env step. ``buffer_size`` is the number
    of transitions it holds, as for SB3's buffer.

    :param buffer_size: transitions held (the oldest are overwritten)
    :param observation_space: the observation space
    :param action_space: the action space
    :param device: PyTorch device of the samples
    :param n_envs: the number of sub-envs collecting (accepted for SB3's signature; storage is flat)
    :param optimize_memory_usage: not supported (a segment's next observation is not the next row's)
    :param handle_timeout_termination: for :meth:`add` (SB3's per-step API): a ``TimeLimit.truncated`` step
        bootstraps. Segments carry their own termination flag.
    :param gamma: the discount of a transition added through :meth:`add` (one env step)
    """

    discounts: np.ndarray

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        gamma: float = 0.99,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError(
                "SegmentReplayBuffer does not support optimize_memory_usage=True: a segment's next observation "
                "is not the observation of the next stored transition."
            )
        if isinstance(observation_space, spaces.Dict):
            raise TypeError("SegmentReplayBuffer does not support Dict observations; flatten them first.")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device,
            n_envs=1,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.gamma = float(gamma)
        self.discounts = np.full((self.buffer_size, 1), self.gamma, dtype=np.float32)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's per-step API: each row is one env step, stored with discount ``gamma`` (any number of rows)."""
        rewards = np.asarray(reward, dtype=np.float32).reshape(-1)
        dones = np.asarray(done, dtype=np.float32).reshape(-1)
        timeouts = np.zeros_like(dones)
        if self.handle_timeout_termination:
            timeouts = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=np.float32)
        self._write(obs, next_obs, action, rewards, dones, timeouts, np.full_like(rewards, self.gamma))

    def add_segments(
        self,
        observations: np.ndarray,
        next_observations: np.ndarray,
        actions: np.ndarray,
        returns: np.ndarray,
        terminated: np.ndarray,
        discounts: np.ndarray,
    ) -> None:
        """Store ``k`` closed segments (one row each): start observation, observation where the segment ended,
        held action, ``Σ γ^(i−1) r_i``, whether the episode terminated there (no bootstrap), and ``γ^N``."""
        returns = np.asarray(returns, dtype=np.float32).reshape(-1)
        dones = np.asarray(terminated, dtype=np.float32).reshape(-1)
        self._write(observations, next_observations, actions, returns, dones, np.zeros_like(dones), discounts)

    def add_batch(self, segments: Segments) -> None:
        """Store a :class:`Segments` batch (the collector's closed segments, or a cut recording)."""
        self.add_segments(
            segments.observations,
            segments.next_observations,
            segments.actions,
            segments.returns,
            segments.terminated,
            segments.discounts,
        )

    def _write(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        timeouts: np.ndarray,
        discounts: np.ndarray,
    ) -> None:
        k = len(rewards)
        if k == 0:
            return
        obs = np.asarray(obs).reshape((k, *self.obs_shape))
        next_obs = np.asarray(next_obs).reshape((k, *self.obs_shape))
        actions = np.asarray(actions).reshape((k, self.action_dim))
        discounts = np.asarray(discounts, dtype=np.float32).reshape(-1)
        if k > self.buffer_size:  # only the newest fit
            newest = slice(k - self.buffer_size, None)
            obs, next_obs, actions, rewards = obs[newest], next_obs[newest], actions[newest], rewards[newest]
            dones, timeouts, discounts = dones[newest], timeouts[newest], discounts[newest]
            self.pos = (self.pos + k - self.buffer_size) % self.buffer_size
            k = self.buffer_size
        rows = (self.pos + np.arange(k)) % self.buffer_size
        self.observations[rows, 0] = obs
        self.next_observations[rows, 0] = next_obs
        self.actions[rows, 0] = actions
        self.rewards[rows, 0] = rewards
        self.dones[rows, 0] = dones
        self.timeouts[rows, 0] = timeouts
        self.discounts[rows, 0] = discounts
        if self.pos + k >= self.buffer_size:
            self.full = True
        self.pos = (self.pos + k) % self.buffer_size

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        samples = super()._get_samples(batch_inds, env)
        return samples._replace(discounts=self.to_torch(self.discounts[batch_inds, 0].reshape(-1, 1)))


# ----------------------------------------------------------------------------------------------- segments
@dataclass
class Segments:
    """A batch of closed segments, one row each, in the model's spaces."""

    observations: np.ndarray  #: where each segment began
    next_observations: np.ndarray  #: where it ended (the terminal observation at an episode's end)
    actions: np.ndarray  #: the held action (buffer format)
    returns: np.ndarray  #: ``Σ_{i=1..N} γ^(i−1) r_i``
    terminated: np.ndarray  #: the episode terminated there (no bootstrap)
    discounts: np.ndarray  #: ``γ^N``
    steps: np.ndarray  #: ``N``

    def __len__(self) -> int:
        return len(self.returns)


def _segments(rows: list[tuple[Any, Any, Any, float, bool, float, int]]) -> Segments:
    columns = list(zip(*rows, strict=True)) if rows else [[]] * 7
    return Segments(
        observations=np.array(columns[0]),
        next_observations=np.array(columns[1]),
        actions=np.array(columns[2]),
        returns=np.array(columns[3], dtype=np.float64),
        terminated=np.array(columns[4], dtype=bool),
        discounts=np.array(columns[5], dtype=np.float64),
        steps=np.array(columns[6], dtype=np.int64),
    )


# ----------------------------------------------------------------------------------------------- the mixin
class PWCMixin:
    """The piecewise-constant collector for an SB3 off-policy algorithm (put it first: ``class
    PWCDQN(PWCMixin, DQN)``).

    It overrides SB3's ``_sample_action`` (a new action only for the sub-envs whose segment is closed, drawn by
    the base algorithm's own ``_sample_action``, then held) and ``_store_transition`` (rewards go into the open
    segments; a closed segment becomes one :class:`SegmentReplayBuffer` row), and nothing of the training step.

    :param policy: as for the base algorithm (``"MlpPolicy"``, ...)
    :param env: as for the base algorithm
    :param args: the base algorithm's positional arguments
    :param bins: the grid that decides when a held action ends: for a ``Box`` observation, one entry per
        dimension (an int for uniform cells over its bounds, or a list of increasing edges), in the units of the
        observation the model sees; None for a discrete observation space (its values are the cells). Default:
        the env's ``pwcq_defaults["bins"]`` if no wrapper changed the observation space (else pass them, e.g.
        with :func:`rescale_bins`).
    :param exploration_delta: None for ordinary ε-greedy (an explorative action is uniform over all actions);
        an int, or one per actuator, for the paper's local ε-greedy: each actuator's explorative index is drawn
        within ``±δ`` of the greedy one (:mod:`sb3_pwcq.exploration`)
    :param circular_actions: one bool per actuator (a heading wraps around in local exploration); default: the
        env's ``pwcq_defaults["circular_actions"]`` when it matches the actuators, else none
    :param exploration_actuators: ``"all"`` (the paper) or ``"one"``, as for the tabular algorithms
    :param actuators_nvec: the actuators a ``Discrete`` action index ravels (C order), for local exploration;
        default: the ``nvec`` of a :class:`~sb3_pwcq.wrappers.FlattenMultiDiscreteAction` around the env, else
        one actuator
    :param demonstrations: a recording put into the replay buffer as segments at the first ``learn()`` (a
        :class:`~sb3_pwcq.demonstrations.Demonstrations`, a ``.npz`` path, a Minari dataset, or imitation-style
        trajectories). In the raw env's spaces it is converted through the env's wrappers
        (:func:`convert_demonstrations`). Not saved with the model.
    :param demo_gradient_steps: gradient steps on the buffer holding only the recording, before the first
        on-line step (the target network is updated every ``target_update_interval`` of them)
    :param kwargs: the base algorithm's keyword arguments (``learning_rate``, ``buffer_size``, ...)
    """

    #: the bookkeeping of a held action (the tabular learners' own)
    collector_class: ClassVar[type[Collector]] = PiecewiseConstantCollector

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str | None,
        *args: Any,
        bins: BinsSpec | None = None,
        exploration_delta: int | Sequence[int] | None = None,
        circular_actions: bool | Sequence[bool] | None = None,
        exploration_actuators: str = "all",
        actuators_nvec: Sequence[int] | None = None,
        demonstrations: DemonstrationSource | None = None,
        demo_gradient_steps: int = 0,
        **kwargs: Any,
    ) -> None:
        # set before the base constructor, which calls _setup_model
        self.bins = bins
        self.exploration_delta = exploration_delta
        self.circular_actions = circular_actions
        self.exploration_actuators = exploration_actuators
        self.actuators_nvec = None if actuators_nvec is None else [int(n) for n in actuators_nvec]
        if not isinstance(demo_gradient_steps, int | np.integer) or demo_gradient_steps < 0:
            raise ValueError(f"demo_gradient_steps={demo_gradient_steps!r} must be an int ≥ 0.")
        self.demo_gradient_steps = int(demo_gradient_steps)
        self.demonstrations: Demonstrations | None = None
        self._demonstrations_replayed = False
        self._log_segments = 0
        self._log_hold_steps = 0
        self.n_segments = 0  #: segments stored by on-line learning so far
        super().__init__(policy, env, *args, **kwargs)
        if demonstrations is not None:
            self.demonstrations = self._as_model_demonstrations(demonstrations)

    # ------------------------------------------------------------------ set-up
    def _setup_model(self) -> None:
        if self.env is not None:
            self._resolve_from_env()
        if self.replay_buffer_class is None:
            self.replay_buffer_class = SegmentReplayBuffer
        if not issubclass(self.replay_buffer_class, SegmentReplayBuffer):
            raise ValueError(
                f"{type(self).__name__} stores one transition per held segment with its own discount: "
                f"replay_buffer_class must be SegmentReplayBuffer (or a subclass), not {self.replay_buffer_class}."
            )
        if self.n_steps != 1:
            raise ValueError(f"{type(self).__name__}: n_steps={self.n_steps}; a held segment is its own n-step return.")
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "gamma": self.gamma}
        super()._setup_model()
        self.grid = StateGrid(self.observation_space, self.bins)
        self.explorer = self._make_explorer()
        self.collector = self.collector_class(self.n_envs, self.gamma)
        self._segment_obs: list[np.ndarray | None] = [None] * self.n_envs
        self._held_actions: np.ndarray | None = None
        self._held_buffer_actions: np.ndarray | None = None
        self._rng = np.random.default_rng(self.seed)

    def _resolve_from_env(self) -> None:
        """Fill ``bins``, ``actuators_nvec`` and ``circular_actions`` from the env (explicit arguments win); the
        resolved values are saved with the model, so a loaded model needs no env to rebuild its grid."""
        try:
            hook = self.env.get_attr("pwcq_defaults", indices=[0])[0] or {}
        except AttributeError:
            hook = {}
        if self.bins is None and isinstance(self.observation_space, spaces.Box) and "bins" in hook:
            first = _first_env(self.env)
            if first is not None and space_to_json(first.unwrapped.observation_space) != space_to_json(
                self.observation_space
            ):
                raise ValueError(
                    f"The env's pwcq_defaults bins are in the units of {first.unwrapped.observation_space}, but a "
                    f"wrapper shows the model {self.observation_space}: pass bins= in the units the model sees, "
                    "e.g. sb3_pwcq.deep.rescale_bins(bins, raw_space, model.observation_space)."
                )
            self.bins = hook["bins"]
        if not isinstance(self.action_space, spaces.Discrete):
            return
        n_actions = int(self.action_space.n)
        flattened = self.actuators_nvec is None and self.env.env_is_wrapped(FlattenMultiDiscreteAction, indices=[0])[0]
        if flattened:
            self.actuators_nvec = [int(n) for n in self.env.get_attr("nvec", indices=[0])[0]]
        if self.actuators_nvec is None:
            self.actuators_nvec = [n_actions]
        if int(np.prod(self.actuators_nvec)) != n_actions:
            raise ValueError(f"actuators_nvec={self.actuators_nvec} does not ravel to {self.action_space}.")
        circular, nvec = hook.get("circular_actions"), self.actuators_nvec
        if self.circular_actions is None and flattened and circular is not None and len(circular) == len(nvec):
            self.circular_actions = list(circular)

    def _make_explorer(self) -> EpsilonGreedy | None:
        if not isinstance(self.action_space, spaces.Discrete):
            return None
        nvec = np.array(self.actuators_nvec or [int(self.action_space.n)], dtype=np.int64)
        table = np.stack(np.unravel_index(np.arange(int(np.prod(nvec))), nvec), axis=1)
        circular = False if self.circular_actions is None else self.circular_actions
        return EpsilonGreedy(table, nvec, self.exploration_delta, circular, self.exploration_actuators)

    def _excluded_save_params(self) -> list[str]:
        rebuilt = ["grid", "explorer", "collector", "_rng", "_segment_obs", "_held_actions", "_held_buffer_actions"]
        return [*super()._excluded_save_params(), *rebuilt, "demonstrations"]

    # ------------------------------------------------------------------ acting
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The greedy action if ``deterministic``; else, for ``Discrete`` actions, ε-greedy with the current
        rate, one coin per observation, explorative actions drawn by the explorer (uniform, or local)."""
        if self.explorer is None:
            return super().predict(observation, state, episode_start, deterministic)
        actions, state = self.policy.predict(observation, state, episode_start, deterministic=True)
        if deterministic or self.exploration_rate <= 0.0:
            return actions, state
        flat = np.array(actions).reshape(-1)
        for k in np.flatnonzero(self._rng.random(flat.size) < self.exploration_rate):
            flat[k] = self.explorer.explore(int(flat[k]), self._rng)
        return flat.reshape(np.shape(actions)), state

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """The held actions; the sub-envs without an open segment open one with the base algorithm's choice
        (warm-up: uniform; then :meth:`predict`, non-deterministic)."""
        collector = self.collector
        opening = [i for i, held in enumerate(collector.held) if held < 0]
        if opening:
            actions, buffer_actions = super()._sample_action(learning_starts, action_noise, n_envs)
            if self._held_actions is None or len(self._held_actions) != n_envs:
                self._held_actions, self._held_buffer_actions = np.array(actions), np.array(buffer_actions)
            observations = self._original_last_obs()
            cells = self.grid.cell_list(observations[opening])
            discrete = self.explorer is not None
            for i, cell in zip(opening, cells, strict=True):
                self._held_actions[i] = actions[i]
                self._held_buffer_actions[i] = buffer_actions[i]
                collector.begin(i, cell, int(actions[i]) if discrete else 0)
                self._segment_obs[i] = np.array(observations[i])
        return self._held_actions.copy(), self._held_buffer_actions.copy()

    def _original_last_obs(self) -> np.ndarray:
        """The last observation as the env gave it (before a ``VecNormalize``): what the grid and the buffer see."""
        if self._vec_normalize_env is not None:
            return np.asarray(self._last_original_obs)
        return np.asarray(self._last_obs)

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Add the step's reward to every open segment; store each segment that ends as one transition."""
        if self._vec_normalize_env is not None:
            new_obs_, reward_ = (
                self._vec_normalize_env.get_original_obs(),
                self._vec_normalize_env.get_original_reward(),
            )
        else:
            new_obs_, reward_ = new_obs, reward
        next_obs = np.array(new_obs_)  # a copy: terminal observations go into it
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                if self._vec_normalize_env is not None:
                    terminal = self._vec_normalize_env.unnormalize_obs(terminal)
                next_obs[i] = terminal
        cells = self.grid.cell_list(next_obs)
        collector, closed = self.collector, []
        for i, (step_reward, done) in enumerate(zip(np.asarray(reward_).tolist(), dones.tolist(), strict=True)):
            collector.accumulate(i, step_reward)
            if collector.segment_ends(i, cells[i], done):
                _, _, ret, discount, steps = collector.pop(i)
                terminated = bool(done) and not infos[i].get("TimeLimit.truncated", False)
                closed.append(
                    (self._segment_obs[i], next_obs[i], self._held_buffer_actions[i], ret, terminated, discount, steps)
                )
        if closed:
            self._store_segments(replay_buffer, _segments(closed))
        self._last_obs = new_obs
        if self._vec_normalize_env is not None:
            self._last_original_obs = new_obs_

    def _store_segments(self, replay_buffer: ReplayBuffer, segments: Segments) -> None:
        assert isinstance(replay_buffer, SegmentReplayBuffer)
        replay_buffer.add_batch(segments)
        self.n_segments += len(segments)
        self._log_segments += len(segments)
        self._log_hold_steps += int(segments.steps.sum())

    # ------------------------------------------------------------------ learning
    def learn(
        self: SelfPWC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfPWC:
        """SB3's ``learn``; the constructor's demonstrations go into the buffer first (the first call only).

        :param tb_log_name: tensorboard run name (default: the class name)
        """
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        env_is_reset = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if env_is_reset:  # the env was reset: the held actions in progress are dropped
            self.collector.reset()
        if self.demonstrations is not None and not self._demonstrations_replayed:
            add_demonstrations(self, self.demonstrations, gradient_steps=self.demo_gradient_steps)
        return result

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """The base algorithm's gradient steps, skipped while the buffer is empty: ``learning_starts`` counts env
        steps, and the first segment may not have closed yet."""
        if self.replay_buffer is not None and self.replay_buffer.size() == 0:
            return
        super().train(gradient_steps, batch_size)

    def dump_logs(self) -> None:
        """SB3's logs, plus ``train/hold_steps_mean`` (env steps per segment since the last dump) and
        ``train/segments`` (segments stored so far)."""
        if self._log_segments:
            self.logger.record("train/hold_steps_mean", self._log_hold_steps / self._log_segments)
        self.logger.record("train/segments", self.n_segments, exclude="tensorboard")
        self._log_segments = self._log_hold_steps = 0
        super().dump_logs()

    # ------------------------------------------------------------------ demonstrations
    def _as_model_demonstrations(self, source: DemonstrationSource) -> Demonstrations:
        return model_demonstrations(self, source)

    def demonstration_segments(self, demonstrations: Demonstrations) -> Segments:
        """Cut a recording (in the model's spaces) into this model's segments, in time order.

        As the tabular ``pretrain``: a segment ends when the cell changes, when the episode ends, or when the
        demonstrator switches its action inside the cell. In that last case the transition bootstraps from
        ``max Q`` at the observation where it switched (a different point of the same cell for the network;
        the tabular learner bootstraps from ``Q(s, a_next)`` instead, to avoid a self-update). An unfinished last
        episode's open segment is closed as a truncation (it bootstraps).
        """
        observations, next_observations = demonstrations.observations, demonstrations.next_observations
        cells = self.grid.cell_list(observations)
        next_cells = self.grid.cell_list(next_observations)
        actions = np.asarray(demonstrations.actions).reshape(len(demonstrations), -1)
        action_keys = [row.tobytes() for row in actions]
        ends = (demonstrations.terminated | demonstrations.truncated).tolist()
        terminated, rewards = demonstrations.terminated.tolist(), demonstrations.rewards.tolist()
        replay, rows, start, key = self.collector_class(1, self.gamma), [], 0, None

        def close(next_observation: np.ndarray, is_terminal: bool) -> None:
            _, _, ret, discount, steps = replay.pop(0)
            rows.append((observations[start], next_observation, actions[start], ret, is_terminal, discount, steps))

        for t in range(len(demonstrations)):
            if replay.held[0] >= 0 and action_keys[t] != key:  # switched inside the cell
                close(observations[t], False)
            if replay.held[0] < 0:
                replay.begin(0, cells[t], 0)
                start, key = t, action_keys[t]
            replay.accumulate(0, rewards[t])
            if replay.segment_ends(0, next_cells[t], ends[t]):
                close(next_observations[t], terminated[t])
        if replay.held[0] >= 0:
            close(next_observations[-1], False)
        return _segments(rows)


# ----------------------------------------------------------------------------------------------- the algorithms
class PWCDQN(PWCMixin, DQN):
    """SB3's DQN with piecewise-constant actions: each action is held until the grid cell of the observation
    changes, and each held segment is one replay transition ``(s, a, Σ γ^(i−1) r_i, s', γ^N)``.

    Takes DQN's arguments (``PWCDQN("MlpPolicy", env, learning_rate=..., ...)``) plus ``bins``,
    ``exploration_delta``, ``circular_actions``, ``exploration_actuators``, ``actuators_nvec``,
    ``demonstrations`` and ``demo_gradient_steps`` (see :class:`PWCMixin`).
    """


def _define_pwc_qrdqn() -> type:
    """``PWCQRDQN``, defined on first use so that importing this module does not import sb3-contrib."""
    require_extra("zoo", "PWCQRDQN")  # sb3-contrib comes with rl-zoo3's extra
    from sb3_contrib import QRDQN

    class PWCQRDQN(PWCMixin, QRDQN):
        """sb3-contrib's QR-DQN with piecewise-constant actions (the mechanism of :class:`PWCDQN`): each held
        segment is one transition; QR-DQN's quantile target reads its ``γ^N`` from the samples.

        Takes QR-DQN's arguments plus those of :class:`PWCMixin`.
        """

    PWCQRDQN.__module__ = __name__
    PWCQRDQN.__qualname__ = "PWCQRDQN"
    return PWCQRDQN


def __getattr__(name: str) -> Any:
    if name == "PWCQRDQN":
        cls = _define_pwc_qrdqn()
        globals()["PWCQRDQN"] = cls  # the same class from now on (pickle finds it by name)
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ----------------------------------------------------------------------------------------------- RLPD's recipe
class DemoReplayBuffer(ReplayBuffer):
    """SB3's replay buffer for the on-line data, beside a fixed second buffer holding a recording; every sample
    draws ``demo_fraction`` of its batch from the recording and the rest from the on-line data (RLPD's
    "symmetric sampling" at 0.5: Ball, Smith, Kostrikov & Levine, ICML 2023).

    The on-line part is SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` itself (``add``, ``size``,
    ``buffer_size`` are about it alone): the recording never ages out of the buffer, whatever the run's length.
    Until the recording is set (:meth:`set_demonstrations`) it samples as SB3's buffer; while the on-line part is
    empty, the whole batch comes from the recording. A sample's rows are the on-line ones first, then the
    recorded ones. ``save_replay_buffer`` / ``load_replay_buffer`` keep both parts (one pickle).

    :param buffer_size: on-line transitions held (the oldest are overwritten)
    :param observation_space: the observation space
    :param action_space: the action space
    :param device: PyTorch device of the samples
    :param n_envs: sub-envs collecting (on-line part)
    :param optimize_memory_usage: SB3's option, for the on-line part
    :param handle_timeout_termination: a time-limit end bootstraps (both parts)
    :param demo_fraction: the share of each batch drawn from the recording, rounded to whole rows (in [0, 1])
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        demo_fraction: float = 0.5,
    ) -> None:
        if not 0.0 <= demo_fraction <= 1.0:
            raise ValueError(f"demo_fraction={demo_fraction} must be in [0, 1].")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.demo_fraction = float(demo_fraction)
        self.demos: ReplayBuffer | None = None  #: the recording, one transition per recorded step

    def set_demonstrations(self, demonstrations: Demonstrations) -> int:
        """Hold ``demonstrations`` (in this buffer's spaces; actions as the buffer stores them) as the recorded
        part, replacing any earlier one; returns the number of transitions."""
        demos = ReplayBuffer(
            max(len(demonstrations), 1),
            self.observation_space,
            self.action_space,
            self.device,
            n_envs=1,
            handle_timeout_termination=self.handle_timeout_termination,
        )
        stored = _add_steps(demos, demonstrations) if len(demonstrations) else 0
        self.demos = demos if stored else None
        return stored

    @property
    def demo_size(self) -> int:
        return 0 if self.demos is None else self.demos.size()

    def demo_rows(self, batch_size: int) -> int:
        """How many rows of a batch of ``batch_size`` come from the recording."""
        if self.demo_size == 0:
            return 0
        if self.size() == 0:
            return batch_size
        return round(batch_size * self.demo_fraction)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        recorded = self.demo_rows(batch_size)
        parts = []
        if batch_size > recorded:
            parts.append(super().sample(batch_size - recorded, env=env))
        if recorded:
            parts.append(self.demos.sample(recorded, env=env))
        return parts[0] if len(parts) == 1 else _concatenate(parts)


def _concatenate(parts: Sequence[ReplayBufferSamples]) -> ReplayBufferSamples:
    """One batch of the rows of ``parts``, in order (a per-row discount only if every part has one)."""
    fields = {}
    for name in ReplayBufferSamples._fields:
        values = [getattr(part, name) for part in parts]
        if any(value is None for value in values):
            if not all(value is None for value in values):
                raise ValueError(f"Cannot join samples where only some carry {name}.")
            fields[name] = None
        else:
            fields[name] = th.cat(values, dim=0)
    return ReplayBufferSamples(**fields)


def layer_norm_mlp(input_dim: int, net_arch: Sequence[int], activation_fn: type[th.nn.Module]) -> th.nn.Sequential:
    """A Q-network with one output: each hidden layer is ``Linear → LayerNorm → activation`` (where RLPD puts it)."""
    layers: list[th.nn.Module] = []
    for width in net_arch:
        layers += [th.nn.Linear(input_dim, width), th.nn.LayerNorm(width), activation_fn()]
        input_dim = width
    layers.append(th.nn.Linear(input_dim, 1))
    return th.nn.Sequential(*layers)


class LayerNormContinuousCritic(ContinuousCritic):
    """SB3's ``ContinuousCritic`` (SAC, TD3) whose Q-networks normalise every hidden layer (LayerNorm): RLPD's
    guard against the values of actions far from the data growing without bound. Everything else is SB3's
    (``n_critics``, a shared features extractor, ``forward`` / ``q1_forward``)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[th.nn.Module] = th.nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            features_extractor,
            features_dim,
            activation_fn,
            normalize_images,
            n_critics,
            share_features_extractor,
        )
        input_dim = features_dim + get_action_dim(action_space)
        for index in range(n_critics):  # replaces SB3's plain networks under the same names
            q_net = layer_norm_mlp(input_dim, net_arch, activation_fn)
            self.add_module(f"qf{index}", q_net)
            self.q_networks[index] = q_net


class LayerNormSACPolicy(SACPolicy):
    """SAC's ``MlpPolicy`` with :class:`LayerNormContinuousCritic` critics (the actor is SB3's)."""

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContinuousCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LayerNormContinuousCritic(**critic_kwargs).to(self.device)


class LayerNormTD3Policy(TD3Policy):
    """TD3's ``MlpPolicy`` with :class:`LayerNormContinuousCritic` critics (the actor is SB3's)."""

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContinuousCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LayerNormContinuousCritic(**critic_kwargs).to(self.device)


class DemoMixin:
    """A recording in a second replay buffer of an SB3 actor-critic, sampled ``demo_fraction`` of every batch
    (put it first: ``class DemoSAC(DemoMixin, SAC)``). Only the buffer changes: the gradient step is the base
    algorithm's own.

    :param policy: as for the base algorithm; ``"MlpPolicy"`` is the LayerNorm-critic policy
    :param env: as for the base algorithm
    :param args: the base algorithm's positional arguments
    :param demonstrations: a recording (a :class:`~sb3_pwcq.demonstrations.Demonstrations`, a path to its
        ``.npz``, ...) in the model's spaces, or in those of the env before its observation / action wrappers
        (converted through them, :func:`convert_demonstrations`); None: none (then it learns as the base
        algorithm with LayerNorm critics)
    :param demo_fraction: the share of each batch drawn from the recording (RLPD: 0.5)
    :param kwargs: the base algorithm's keyword arguments (``gradient_steps`` with ``train_freq=1`` is the
        update-to-data ratio)
    """

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str | None,
        *args: Any,
        demonstrations: DemonstrationSource | None = None,
        demo_fraction: float = 0.5,
        **kwargs: Any,
    ) -> None:
        self.demonstrations = demonstrations  # put into the buffer by _setup_model
        if kwargs.get("replay_buffer_class") is None:
            kwargs["replay_buffer_class"] = DemoReplayBuffer
        kwargs["replay_buffer_kwargs"] = {**(kwargs.get("replay_buffer_kwargs") or {}), "demo_fraction": demo_fraction}
        super().__init__(policy, env, *args, **kwargs)

    @property
    def demo_fraction(self) -> float:
        return float(self.replay_buffer_kwargs["demo_fraction"])

    def _setup_model(self) -> None:
        if not issubclass(self.replay_buffer_class, DemoReplayBuffer):
            raise ValueError(
                f"{type(self).__name__} samples a recording beside the on-line data: replay_buffer_class must be "
                f"DemoReplayBuffer (or a subclass), not {self.replay_buffer_class}."
            )
        super()._setup_model()
        if self.demonstrations is not None:
            recording = model_demonstrations(self, self.demonstrations)
            self.replay_buffer.set_demonstrations(buffer_actions(self, recording))
            self.demonstrations = None  # the buffer holds it now (and save_replay_buffer saves it)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demonstrations"]


class DemoSAC(DemoMixin, SAC):
    """SAC learning from a recording as RLPD does (Ball, Smith, Kostrikov & Levine, "Efficient Online Reinforcement
    Learning with Offline Data", ICML 2023), on SB3's own SAC.

    Kept from RLPD: the recording in a second buffer, never overwritten, and every batch half recorded, half
    on-line (``demo_fraction=0.5``); LayerNorm in every hidden layer of the critics (``"MlpPolicy"`` is
    :class:`LayerNormSACPolicy`); an update-to-data ratio above 1 (``train_freq=1`` and ``gradient_steps`` > 1:
    that many gradient steps per env step); no pretraining, no behaviour-cloning or pessimism term.
    Not kept: the ensemble of 10 critics with a random pair for the target (SB3's two critics and their
    minimum instead: ten cost five times the critic's gradient step on this CPU) and RLPD's UTD of 20 (what
    this machine affords is searched instead, see ``sb3-pwcq tune --budget``); SB3's entropy-regularised
    target and its automatic temperature are unchanged.

    Takes SAC's arguments plus ``demonstrations`` and ``demo_fraction`` (see :class:`DemoMixin`).

        model = DemoSAC("MlpPolicy", env, demonstrations=demos, gradient_steps=4, learning_starts=0)
        model.learn(20_000)
        model.save("sac_demos"); model.save_replay_buffer("sac_demos_buffer")  # the buffer keeps the recording
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {**SAC.policy_aliases, "MlpPolicy": LayerNormSACPolicy}

    def __init__(
        self, policy: str | type[BasePolicy], env: GymEnv | str | None, *args: Any, gradient_steps: int = 4, **kwargs
    ) -> None:
        super().__init__(policy, env, *args, gradient_steps=gradient_steps, **kwargs)


class DemoTD3(DemoMixin, TD3):
    """TD3 with a recording in a second buffer, sampled half and half, and LayerNorm critics: the mechanism of
    :class:`DemoSAC` on SB3's TD3 (its deterministic actor, target smoothing and delayed policy updates).

    Takes TD3's arguments plus ``demonstrations`` and ``demo_fraction`` (see :class:`DemoMixin`).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {**TD3.policy_aliases, "MlpPolicy": LayerNormTD3Policy}


def buffer_actions(model: BaseAlgorithm, demonstrations: Demonstrations) -> Demonstrations:
    """The recorded actions as ``model``'s buffer stores on-line ones: a ``Box`` action rescaled to [-1, 1] by its
    policy (SB3's SAC, TD3 and DDPG store scaled actions); other actions as they are."""
    if not isinstance(model.action_space, spaces.Box):
        return demonstrations
    scaled = model.policy.scale_action(np.asarray(demonstrations.actions, dtype=np.float32))
    return dataclasses.replace(demonstrations, actions=scaled)


def model_demonstrations(model: BaseAlgorithm, source: DemonstrationSource) -> Demonstrations:
    """A recording in ``model``'s spaces: as given if it is in them, else converted through the observation and
    action wrappers of the model's (first) env (:func:`convert_demonstrations`).

    :raises ValueError: if neither gives the model's spaces
    """
    demonstrations = as_demonstrations(source, model.observation_space, model.action_space)
    if _same_spaces(demonstrations, model.observation_space, model.action_space):
        return demonstrations
    first = _first_env(model.env) if model.env is not None else None
    if first is not None:
        demonstrations = convert_demonstrations(demonstrations, first)
        if _same_spaces(demonstrations, model.observation_space, model.action_space):
            return demonstrations
    raise ValueError(
        f"The demonstrations' spaces ({demonstrations.observation_space}, {demonstrations.action_space}) are not "
        f"this model's ({model.observation_space}, {model.action_space}); record them on the same env, or convert "
        "them with sb3_pwcq.deep.convert_demonstrations(demonstrations, env)."
    )


# ----------------------------------------------------------------------------------------------- demonstrations
def convert_demonstrations(demonstrations: Demonstrations, env: gym.Env) -> Demonstrations:
    """The recording as ``env``'s outermost wrapper shows it: observations through every observation wrapper,
    actions through every action wrapper's ``reverse_action`` (:class:`~sb3_pwcq.wrappers.FlattenMultiDiscreteAction`
    has one), rewards through every reward wrapper, innermost first.

    :param demonstrations: a recording in the spaces of ``env.unwrapped``
    :param env: the wrapped env (not a VecEnv)
    :raises TypeError: for an action wrapper without ``reverse_action``, or another wrapper that changes a space
    """
    wrappers = []
    current = env
    while isinstance(current, gym.Wrapper):
        wrappers.append(current)
        current = current.env
    observations, next_observations = demonstrations.observations, demonstrations.next_observations
    actions, rewards = demonstrations.actions, demonstrations.rewards
    for wrapper in reversed(wrappers):
        if isinstance(wrapper, gym.ObservationWrapper):
            observations = np.array([wrapper.observation(o) for o in observations])
            next_observations = np.array([wrapper.observation(o) for o in next_observations])
        elif isinstance(wrapper, gym.ActionWrapper):
            reverse = getattr(wrapper, "reverse_action", None)
            if reverse is None:
                raise TypeError(f"{type(wrapper).__name__} has no reverse_action: cannot convert recorded actions.")
            actions = np.array([reverse(a) for a in actions])
        elif isinstance(wrapper, gym.RewardWrapper):
            rewards = np.array([wrapper.reward(r) for r in rewards], dtype=np.float64)
        elif (
            wrapper.observation_space != wrapper.env.observation_space
            or wrapper.action_space != wrapper.env.action_space
        ):
            raise TypeError(f"{type(wrapper).__name__} changes a space but is no observation or action wrapper.")
    return Demonstrations(
        observation_space=env.observation_space,
        action_space=env.action_space,
        observations=observations,
        actions=actions,
        rewards=rewards,
        next_observations=next_observations,
        terminated=demonstrations.terminated,
        truncated=demonstrations.truncated,
        env_id=demonstrations.env_id,
        meta=dict(demonstrations.meta),
    )


def add_demonstrations(model: OffPolicyAlgorithm, demonstrations: Demonstrations, gradient_steps: int = 0) -> int:
    """Put a recording into ``model``'s replay buffer, then take ``gradient_steps`` gradient steps on it.

    A :class:`PWCMixin` model stores it as segments (:meth:`PWCMixin.demonstration_segments`); a model with a
    :class:`DemoReplayBuffer` (:class:`DemoSAC`, :class:`DemoTD3`) as its second, recorded part (replacing an
    earlier recording); any other SB3 off-policy model (DQN, QR-DQN, ...) as per-step transitions, a time-limit
    end stored as SB3 stores one (a timeout, which bootstraps). Call it before ``learn()`` for a plain model
    (``PWCDQN`` calls it at its first ``learn()``). Target networks (DQN, QR-DQN) are updated every
    ``target_update_interval`` gradient steps.
    Logs ``pretrain/transitions``, ``pretrain/gradient_steps`` (and ``pretrain/hold_steps_mean`` for segments).

    :param model: the model (its replay buffer must exist: any constructed SB3 off-policy model)
    :param demonstrations: the recording, in the model's spaces (see :func:`convert_demonstrations`)
    :param gradient_steps: gradient steps on the buffer before on-line learning (0: none)
    :return: the number of transitions stored
    """
    buffer = model.replay_buffer
    if buffer is None:
        raise ValueError("The model has no replay buffer yet.")
    if not _same_spaces(demonstrations, model.observation_space, model.action_space):
        raise ValueError(
            f"The demonstrations' spaces ({demonstrations.observation_space}, {demonstrations.action_space}) are not "
            f"the model's ({model.observation_space}, {model.action_space}); see convert_demonstrations."
        )
    if model.__dict__.get("_logger") is None:  # before the first learn(): a silent logger
        model._logger = Logger(folder=None, output_formats=[])
    if isinstance(model, PWCMixin):
        segments = model.demonstration_segments(demonstrations)
        buffer.add_batch(segments)
        stored = len(segments)
        if stored:
            model.logger.record("pretrain/hold_steps_mean", float(segments.steps.mean()))
        model._demonstrations_replayed = True
    elif isinstance(buffer, DemoReplayBuffer):  # its second buffer, sampled beside the on-line data
        stored = buffer.set_demonstrations(buffer_actions(model, demonstrations))
    else:
        stored = _add_steps(buffer, demonstrations)
    model.logger.record("pretrain/transitions", stored)
    model.logger.record("pretrain/episodes", demonstrations.n_episodes)
    if gradient_steps:
        _pretrain(model, gradient_steps)
    model.logger.record("pretrain/gradient_steps", gradient_steps)
    model.logger.dump(step=model.num_timesteps)
    return stored


def _add_steps(buffer: ReplayBuffer, demonstrations: Demonstrations) -> int:
    """Per-step transitions into an SB3 replay buffer, one column per sub-env, each column a contiguous part
    of the recording. A part's last row and the padding that fills the last column are marked as cuts (a
    timeout where the episode did not end), so an n-step buffer never runs across them."""
    if isinstance(buffer, DictReplayBuffer) or getattr(buffer, "optimize_memory_usage", False):
        raise TypeError(
            f"add_demonstrations supports SB3's ReplayBuffer (not {type(buffer).__name__} with these options)."
        )
    k = len(demonstrations)
    terminated = demonstrations.terminated
    dones = (terminated | demonstrations.truncated).astype(np.float32)
    timeouts = np.zeros(k, dtype=np.float32)
    if buffer.handle_timeout_termination:  # as SB3 stores a time-limit end: done, and a timeout (bootstraps)
        timeouts = (demonstrations.truncated & ~terminated).astype(np.float32)
    if isinstance(buffer, SegmentReplayBuffer):
        rewards = demonstrations.rewards.astype(np.float32)
        buffer._write(
            demonstrations.observations,
            demonstrations.next_observations,
            demonstrations.actions,
            rewards,
            dones,
            timeouts,
            np.full(k, buffer.gamma, dtype=np.float32),
        )
        return k
    n_envs = buffer.n_envs
    rows = -(-k // n_envs)
    if rows > buffer.buffer_size:
        raise ValueError(f"The recording ({k} steps) does not fit the replay buffer ({buffer.buffer_size * n_envs}).")
    index = np.concatenate([np.arange(k), np.arange(rows * n_envs - k) % k]).reshape(n_envs, rows).T  # (rows, n_envs)
    cut = np.zeros(rows * n_envs, dtype=bool)  # in the order of `index`, column by column
    cut[rows - 1 :: rows] = True  # each column's last row
    cut[k:] = True  # the padding
    cut = cut.reshape(n_envs, rows).T
    positions = (buffer.pos + np.arange(rows)) % buffer.buffer_size
    buffer.observations[positions] = demonstrations.observations[index].reshape(buffer.observations[positions].shape)
    buffer.next_observations[positions] = demonstrations.next_observations[index].reshape(
        buffer.next_observations[positions].shape
    )
    buffer.actions[positions] = np.asarray(demonstrations.actions)[index].reshape(rows, n_envs, buffer.action_dim)
    buffer.rewards[positions] = demonstrations.rewards[index]
    buffer.dones[positions] = dones[index]
    buffer.timeouts[positions] = np.maximum(timeouts[index], cut & (dones[index] == 0))
    if buffer.pos + rows >= buffer.buffer_size:
        buffer.full = True
    buffer.pos = (buffer.pos + rows) % buffer.buffer_size
    return k


def _pretrain(model: OffPolicyAlgorithm, gradient_steps: int) -> None:
    """``gradient_steps`` of the model's own ``train`` on its buffer; a DQN-style target network is copied
    every ``target_update_interval`` of them (SAC/TD3 update theirs inside ``train``)."""
    interval = int(getattr(model, "target_update_interval", 0) or 0)
    done = 0
    while done < gradient_steps:
        chunk = min(gradient_steps - done, interval or gradient_steps)
        model.train(gradient_steps=chunk, batch_size=model.batch_size)
        done += chunk
        if interval and chunk == interval:
            _update_target(model)


def _update_target(model: OffPolicyAlgorithm) -> None:
    """What DQN's and QR-DQN's ``_on_step`` do every ``target_update_interval`` env steps."""
    for online, target in (("q_net", "q_net_target"), ("quantile_net", "quantile_net_target")):
        if hasattr(model, online) and hasattr(model, target):
            polyak_update(getattr(model, online).parameters(), getattr(model, target).parameters(), model.tau)
            polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
            return


# ----------------------------------------------------------------------------------------------- helpers
def rescale_bins(bins: BinsSpec, from_space: spaces.Box, to_space: spaces.Box) -> list[int | list[float]]:
    """Grid edges given in ``from_space``'s units, mapped affinely onto ``to_space`` (per dimension, bounds to
    bounds), as :func:`sb3_pwcq.wrappers.scale_observation` maps the observations. An int entry (uniform cells)
    stays as it is."""
    result: list[int | list[float]] = []
    for dim, spec in enumerate(bins):
        if isinstance(spec, int | np.integer):
            result.append(int(spec))
            continue
        low, high = float(from_space.low[dim]), float(from_space.high[dim])
        new_low, new_high = float(to_space.low[dim]), float(to_space.high[dim])
        scale = (new_high - new_low) / (high - low)
        result.append([new_low + (float(edge) - low) * scale for edge in spec])
    return result


def _first_env(venv: VecEnv) -> gym.Env | None:
    """The first gymnasium env of a ``DummyVecEnv`` (through VecEnv wrappers), else None."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv.envs[0] if isinstance(venv, DummyVecEnv) else None


def _same_spaces(demonstrations: Demonstrations, observation_space: spaces.Space, action_space: spaces.Space) -> bool:
    try:
        return space_to_json(demonstrations.observation_space) == space_to_json(observation_space) and space_to_json(
            demonstrations.action_space
        ) == space_to_json(action_space)
    except TypeError:
        return False
