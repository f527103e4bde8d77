"""The paper's exploitation-trial protocol, as an SB3 callback.

Every ``every`` learning episodes, learning is suspended and one greedy episode runs on the **same** env
the learner trains on (on a real robot there is only one); its length, return and success are recorded,
then learning resumes. The trials do not touch the table and do not count as training timesteps.

    protocol = ExploitationTrials(every=5, max_learning_episodes=150)
    model.learn(total_timesteps=150 * 200, callback=protocol)
    protocol.trials  # 30 ExploitationTrial rows

A trial's success is the env's word for it: ``info["is_success"]`` at the episode's last step (the
gymnasium/SB3 convention, from which SB3's algorithms and ``EvalCallback`` log success rates). For an env that
gives no such key it is ``None``, unknown (termination is not success: a FrozenLake agent terminates in
a hole), except for the envs of :data:`GOAL_TESTS`, whose own map says whether the last state is the goal.

A trial starts from the observation the env shows right after the learning episode ended (the VecEnv
has just reset it, with the env's default reset); after the trial the env resets again and learning
resumes from there. The callback works with SB3's own algorithms too (DQN, PPO, A2C), so deep baselines
run under the same protocol.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_pwcq.grid import gym_action


@dataclass(frozen=True)
class ExploitationTrial:
    """One greedy episode between learning episodes."""

    index: int  #: 1-based trial number
    learning_episodes: int  #: learning episodes completed before this trial
    steps: int
    episode_return: float
    success: bool | None  #: the env's ``info["is_success"]`` (see :func:`episode_success`); None: unknown
    learning_timesteps: int = 0  #: the learner's ``num_timesteps`` when the trial ran (trials excluded)

    def as_row(self) -> dict[str, int | float | bool | None]:
        return asdict(self)


class TrialObserver(Protocol):
    """Something that watches the trials' steps too (SB3 calls no callback during them), e.g.
    :class:`~sb3_pwcq.callbacks.ExposureMonitor`: add it to :attr:`ExploitationTrials.observers`."""

    def before_trial(self) -> None:
        """A trial is about to start (the learning episode before it has just ended)."""

    def trial_step(self, info: Mapping[str, Any], done: bool) -> None:
        """One step of the trial: the env's info and whether the trial ended there."""


class ExploitationTrials(BaseCallback):
    """Runs one greedy exploitation trial every ``every`` learning episodes.

    :param every: learning episodes between two trials (the paper: 5)
    :param max_learning_episodes: stop training after this many learning episodes (and their trial);
        ``None`` lets ``total_timesteps`` decide
    :param on_episode: called with the number of learning episodes after each one (e.g. a progress bar)
    :param abandon: polled at every step of a trial; True abandons the trial (it is not recorded) and stops
        training (e.g. :meth:`sb3_pwcq.stopping.OperatorStop.is_requested`); None: trials always finish
    :param verbose: 1 prints each trial
    """

    def __init__(
        self,
        every: int = 5,
        max_learning_episodes: int | None = None,
        on_episode: Callable[[int], None] | None = None,
        abandon: Callable[[], bool] | None = None,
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
        self.abandon = abandon
        self.abandoned = False  #: a trial was abandoned (``abandon``): training stopped there
        self.learning_episodes = 0
        #: learning env steps of episodes an operator stopped on an env without a saved state (they do not count
        #: toward ``max_learning_episodes``), and whether the trial a stop abandoned is still to run
        self.stopped_steps = 0
        self.trial_due = False
        self._last_end = 0  # the learner's num_timesteps at the last learning episode's end
        self.trials: list[ExploitationTrial] = []
        self._trial_steps = self._counted = 0  #: :attr:`trial_steps` and how many trials it counts
        self.observers: list[TrialObserver] = []  #: told about every trial step (:class:`TrialObserver`)

    def _init_callback(self) -> None:
        if self.training_env.num_envs != 1:
            raise ValueError(
                f"The exploitation protocol runs on the one training env, but it has {self.training_env.num_envs} "
                "sub-envs; use n_envs=1 (one robot)."
            )

    def _on_training_start(self) -> None:
        self._last_end = self.model.num_timesteps
        if self.trial_due:  # a resumed run on a robot: the trial a stop abandoned runs again first
            self.trial_due = False
            self._run_trial(self.model._last_obs)

    def _on_step(self) -> bool:
        if self.max_learning_episodes is not None and self.learning_episodes >= self.max_learning_episodes:
            return False  # resumed only for the last trial, which a stop abandoned: it ran at the start
        if not self.locals["dones"][0]:
            return True
        self._last_end = self.model.num_timesteps
        self.learning_episodes += 1
        if self.on_episode is not None:
            self.on_episode(self.learning_episodes)
        if self.learning_episodes % self.every == 0:
            self._run_trial(self.locals["new_obs"])
        if self.abandoned:
            return False
        return self.max_learning_episodes is None or self.learning_episodes < self.max_learning_episodes

    def _run_trial(self, observation: np.ndarray) -> None:
        """Run, record and log one trial (if it is abandoned, nothing is recorded and :attr:`abandoned` is set)."""
        for observer in self.observers:
            observer.before_trial()
        played = greedy_episode(self.model, self.training_env, observation, self.abandon, self._observe_trial_step)
        if played is None:
            self.abandoned = True
            return
        steps, episode_return, success, observation = played
        trial = ExploitationTrial(
            len(self.trials) + 1, self.learning_episodes, steps, episode_return, success, self.num_timesteps
        )
        self.trials.append(trial)
        self._resume_learning_from(observation)
        self.logger.record("exploit/ep_len", steps)
        self.logger.record("exploit/ep_rew", episode_return)
        if success is not None:  # an env that does not say gets no success curve rather than a made-up one
            self.logger.record("exploit/success", float(success))
        self.logger.record("exploit/trial", trial.index, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)
        if self.verbose:
            print(f"exploitation trial {trial.index}: {steps} steps, return {episode_return:.1f}, success {success}")

    @property
    def trial_steps(self) -> int:
        """Env steps of the trials so far (kept as they come: a budgeted run reads it at every env step)."""
        if self._counted != len(self.trials):  # trials appended or put back since the last count
            self._trial_steps, self._counted = sum(trial.steps for trial in self.trials), len(self.trials)
        return self._trial_steps

    def keep_stopped_episode(self) -> None:
        """An operator stopped the run on an env without a saved state (a robot): the episode in progress is
        kept, not run again. A stopped learning episode does not count toward ``max_learning_episodes`` (its
        steps go to :attr:`stopped_steps`); a stopped trial runs again when learning resumes. Observers with
        a ``keep_stopped_episode()`` (the exposure counts) keep their row of it."""
        if self.abandoned:
            self.trial_due = True
        else:
            self.stopped_steps += self.model.num_timesteps - self._last_end
        for observer in self.observers:
            if hasattr(observer, "keep_stopped_episode"):
                observer.keep_stopped_episode()

    def state(self) -> dict[str, Any]:
        """The counters and trials, as JSON data (a checkpoint's; :meth:`restore` puts them back)."""
        state = {"learning_episodes": self.learning_episodes, "trials": [trial.as_row() for trial in self.trials]}
        if self.stopped_steps or self.trial_due:  # a stop on a robot; other checkpoints stay as they were
            state.update(stopped_steps=self.stopped_steps, trial_due=self.trial_due)
        return state

    def restore(self, state: Mapping[str, Any]) -> None:
        self.learning_episodes = int(state["learning_episodes"])
        self.trials = [ExploitationTrial(**row) for row in state["trials"]]
        self.stopped_steps = int(state.get("stopped_steps", 0))
        self.trial_due = bool(state.get("trial_due", False))

    def _observe_trial_step(self, info: Mapping[str, Any], done: bool) -> None:
        for observer in self.observers:
            observer.trial_step(info, done)

    def _resume_learning_from(self, observation: np.ndarray) -> None:
        """The VecEnv reset the env at the trial's end: learning must resume from that observation."""
        if hasattr(self.model, "replace_last_observation"):  # ours
            self.model.replace_last_observation(observation)
        else:
            # SB3's own algorithms store the step's local ``new_obs`` as their next observation after this
            # callback returns; VecEnvs return a fresh array each step, so overwriting it in place is safe.
            self.locals["new_obs"][...] = observation


class BudgetedTrials(ExploitationTrials):
    """The paper's protocol that also stops learning once the robot's env steps — ``offset`` (the recording) +
    learning + trials — reach ``budget`` (the deep baselines' equal-steps comparison), at the first of that and
    ``max_learning_episodes``.

    :param budget: env steps the run may take (a trial under way when they are reached finishes first)
    :param offset: env steps taken before learning (the recording's)
    :param every: learning episodes between two trials
    :param max_learning_episodes: as for :class:`ExploitationTrials`
    :param on_trial: called after each trial with this callback (e.g. to report to Optuna; it may raise)
    :param kwargs: :class:`ExploitationTrials`' ``on_episode``, ``abandon``, ``verbose``
    """

    def __init__(
        self,
        budget: int,
        offset: int = 0,
        every: int = 5,
        max_learning_episodes: int | None = None,
        on_trial: Callable[[BudgetedTrials], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(every, max_learning_episodes, **kwargs)
        self.budget, self.offset = budget, offset
        self.on_trial = on_trial

    @property
    def env_steps(self) -> int:
        """Every env step the robot has taken: recording, learning, trials."""
        return self.offset + self.model.num_timesteps + self.trial_steps

    def _on_step(self) -> bool:
        trials = len(self.trials)
        keep_going = super()._on_step()
        if len(self.trials) > trials and self.on_trial is not None:
            self.on_trial(self)
        return keep_going and self.env_steps < self.budget

    def trial_env_steps(self) -> list[int]:
        """Env steps the robot had taken when each trial began (recording and earlier trials included)."""
        return trial_x(self.trials, self.offset)


def trial_x(trials: Sequence[ExploitationTrial] | Sequence[Mapping[str, Any]], offset: int) -> list[int]:
    """Env steps taken before each trial: ``offset`` + learning steps + the earlier trials' steps."""
    rows = [t.as_row() if isinstance(t, ExploitationTrial) else t for t in trials]
    before, xs = 0, []
    for row in rows:
        xs.append(offset + int(row["learning_timesteps"]) + before)
        before += int(row["steps"])
    return xs


#: ``attribute(name)`` reads an attribute of the (unwrapped) env, ``final`` is the episode's last observation
GoalTest = Callable[[Callable[[str], Any], Any], bool]


def _frozen_lake_goal(attribute: Callable[[str], Any], final: Any) -> bool:
    """FrozenLake ends on a hole ``H`` or on the goal ``G`` of its map ``desc``: only ``G`` is a success."""
    return bool(np.asarray(attribute("desc")).flat[int(np.asarray(final).reshape(-1)[0])] == b"G")


#: envs that do not set ``info["is_success"]`` but whose own state says whether the goal was reached,
#: keyed by their registered entry point (whatever the map or reward schedule)
GOAL_TESTS: dict[str, GoalTest] = {"gymnasium.envs.toy_text.frozen_lake:FrozenLakeEnv": _frozen_lake_goal}


def episode_success(info: Mapping[str, Any], attribute: Callable[[str], Any], final: Any) -> bool | None:
    """Whether an episode reached its goal, as the env says: ``info["is_success"]`` of its last step.

    :param info: the info dict of the episode's last step
    :param attribute: reads an attribute of the env (``env.get_wrapper_attr`` or a VecEnv's ``get_attr``)
    :param final: the episode's last observation (a VecEnv's ``terminal_observation``)
    :return: True or False; None (unknown) for an env that does not say and has no :data:`GOAL_TESTS` entry
    """
    if info.get("is_success") is not None:
        return bool(info["is_success"])
    spec = attribute("spec")
    test = GOAL_TESTS.get(getattr(spec, "entry_point", None)) if spec is not None else None
    return None if test is None else test(attribute, final)


def greedy_episode(
    model: Any,
    env: VecEnv,
    observation: np.ndarray,
    abandon: Callable[[], bool] | None = None,
    on_step: Callable[[Mapping[str, Any], bool], None] | None = None,
) -> tuple[int, float, bool | None, np.ndarray] | None:
    """Run one greedy episode on a one-env VecEnv from ``observation``.

    :param abandon: polled before every step; True ends the episode there (None is returned)
    :param on_step: called after every step with the env's info and whether the episode ended there
    :return: steps, return, success (:func:`episode_success`: the env's ``info["is_success"]``, None if
        it does not say), and the observation after the VecEnv's automatic reset; None if abandoned
    """
    steps, episode_return = 0, 0.0
    while True:
        if abandon is not None and abandon():
            return None
        action, _ = model.predict(observation, deterministic=True)
        observation, rewards, dones, infos = env.step(action)
        steps += 1
        episode_return += float(rewards[0])
        if on_step is not None:
            on_step(infos[0], bool(dones[0]))
        if dones[0]:
            final = infos[0].get("terminal_observation", observation[0])
            success = episode_success(infos[0], lambda name: env.get_attr(name, indices=[0])[0], final)
            return steps, episode_return, success, observation


def run_episode(
    policy: Any, env: Any, seed: int | None = None, options: dict[str, Any] | None = None
) -> tuple[int, float, bool | None]:
    """One greedy episode of ``policy`` (anything with SB3's ``predict``) on a plain gymnasium env.

    :return: steps, return, and its success (:func:`episode_success`; None if the env does not say)
    """
    observation, info = env.reset(seed=seed, options=options)
    steps, episode_return, done = 0, 0.0, False
    while not done:
        action, _ = policy.predict(observation, deterministic=True)
        observation, reward, terminated, truncated, info = env.step(gym_action(action))
        steps, episode_return, done = steps + 1, episode_return + float(reward), terminated or truncated
    return steps, episode_return, episode_success(info, env.get_wrapper_attr, observation)
