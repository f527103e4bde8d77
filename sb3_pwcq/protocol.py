"""The paper's exploitation-trial protocol, as an SB3 callback.

Every ``every`` learning episodes, learning is suspended and one greedy episode runs on the **same** env
the learner trains on (on a real robot there is only one); its length, return and success are recorded,
then learning resumes. The trials do not touch the table and do not count as training timesteps.

    protocol = ExploitationTrials(every=5, max_learning_episodes=150)
    model.learn(total_timesteps=150 * 200, callback=protocol)
    protocol.trials  # 30 ExploitationTrial rows

A trial starts from the observation the env shows right after the learning episode ended (the VecEnv
has just reset it, with the env's default reset); after the trial the env resets again and learning
resumes from there. The callback works with SB3's own algorithms too (DQN, PPO, A2C), so deep baselines
run under the same protocol.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv


@dataclass(frozen=True)
class ExploitationTrial:
    """One greedy episode between learning episodes."""

    index: int  #: 1-based trial number
    learning_episodes: int  #: learning episodes completed before this trial
    steps: int
    episode_return: float
    success: bool  #: the episode terminated (reached its goal) rather than hitting the time limit
    learning_timesteps: int = 0  #: the learner's ``num_timesteps`` when the trial ran (trials excluded)

    def as_row(self) -> dict[str, int | float | bool]:
        return asdict(self)


class ExploitationTrials(BaseCallback):
    """Runs one greedy exploitation trial every ``every`` learning episodes.

    :param every: learning episodes between two trials (the paper: 5)
    :param max_learning_episodes: stop training after this many learning episodes (and their trial);
        ``None`` lets ``total_timesteps`` decide
    :param on_episode: called with the number of learning episodes after each one (e.g. a progress bar)
    :param verbose: 1 prints each trial
    """

    def __init__(
        self,
        every: int = 5,
        max_learning_episodes: int | None = None,
        on_episode: Callable[[int], None] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if every < 1:
            raise ValueError(f"every={every} must be at least 1.")
        if max_learning_episodes is not None and max_learning_episodes < 1:
            raise ValueError(f"max_learning_episodes={max_learning_episodes} must be at least 1.")
        self.every = every
        self.max_learning_episodes = max_learning_episodes
        self.on_episode = on_episode
        self.learning_episodes = 0
        self.trials: list[ExploitationTrial] = []

    def _init_callback(self) -> None:
        if self.training_env.num_envs != 1:
            raise ValueError(
                f"The exploitation protocol runs on the one training env, but it has {self.training_env.num_envs} "
                "sub-envs; use n_envs=1 (one robot)."
            )

    def _on_step(self) -> bool:
        if not self.locals["dones"][0]:
            return True
        self.learning_episodes += 1
        if self.on_episode is not None:
            self.on_episode(self.learning_episodes)
        if self.learning_episodes % self.every == 0:
            self._run_trial(self.locals["new_obs"])
        return self.max_learning_episodes is None or self.learning_episodes < self.max_learning_episodes

    def _run_trial(self, observation: np.ndarray) -> None:
        steps, episode_return, success, observation = greedy_episode(self.model, self.training_env, observation)
        trial = ExploitationTrial(
            len(self.trials) + 1, self.learning_episodes, steps, episode_return, success, self.num_timesteps
        )
        self.trials.append(trial)
        self._resume_learning_from(observation)
        self.logger.record("exploit/ep_len", steps)
        self.logger.record("exploit/ep_rew", episode_return)
        self.logger.record("exploit/success", float(success))
        self.logger.record("exploit/trial", trial.index, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)
        if self.verbose:
            print(f"exploitation trial {trial.index}: {steps} steps, return {episode_return:.1f}, success {success}")

    def _resume_learning_from(self, observation: np.ndarray) -> None:
        """The VecEnv reset the env at the trial's end: learning must resume from that observation."""
        if hasattr(self.model, "replace_last_observation"):  # ours
            self.model.replace_last_observation(observation)
        else:
            # SB3's own algorithms store the step's local ``new_obs`` as their next observation after this
            # callback returns; VecEnvs return a fresh array each step, so overwriting it in place is safe.
            self.locals["new_obs"][...] = observation


def greedy_episode(model: Any, env: VecEnv, observation: np.ndarray) -> tuple[int, float, bool, np.ndarray]:
    """Run one greedy episode on a one-env VecEnv from ``observation``.

    :return: steps, return, success (terminated rather than truncated), and the observation after the
        VecEnv's automatic reset
    """
    steps, episode_return = 0, 0.0
    while True:
        action, _ = model.predict(observation, deterministic=True)
        observation, rewards, dones, infos = env.step(action)
        steps += 1
        episode_return += float(rewards[0])
        if dones[0]:
            return steps, episode_return, not infos[0].get("TimeLimit.truncated", False), observation


def run_episode(
    policy: Any, env: Any, seed: int | None = None, options: dict[str, Any] | None = None
) -> tuple[int, float, bool]:
    """One greedy episode of ``policy`` (anything with SB3's ``predict``) on a plain gymnasium env.

    :return: steps, return, and whether it terminated (reached its goal) rather than being truncated
    """
    observation, _ = env.reset(seed=seed, options=options)
    steps, episode_return, done, terminated = 0, 0.0, False, False
    while not done:
        action, _ = policy.predict(observation, deterministic=True)
        observation, reward, terminated, truncated, _ = env.step(action)
        steps, episode_return, done = steps + 1, episode_return + float(reward), terminated or truncated
    return steps, episode_return, bool(terminated)
