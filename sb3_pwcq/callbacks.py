"""SB3 callbacks for learning on a real machine: the control period kept, and what the robot went through.

:class:`ControlPeriodLogger` writes what the :class:`~sb3_pwcq.wrappers.ControlPeriod` wrappers of the training
env measured into the learner's logger (so into tensorboard)::

    env = ControlPeriod(gym.make("OmniRobotKickoff-v0"), period_s=0.04)  # or the real robot's env
    PWCQLB(env, tensorboard_log="runs").learn(30_000, callback=ControlPeriodLogger())

It is a callback rather than something the tabular learner records itself because a callback works the same
for every SB3 algorithm (PPO, DQN, PWC-DQN, the tabular five), keeps the learners free of wall-clock concerns,
and costs nothing unless asked for. Its one price with the tabular learners: with any callback, ``learn()``
takes its general loop instead of the callback-free fast one, a few microseconds a step, nothing beside a
robot's 40 ms period.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pwcq.exposure import (
    EPISODE_KINDS,
    EpisodeCounter,
    EpisodeExposure,
    ExposureThresholds,
    missing_keys,
    row_from_dict,
)
from sb3_pwcq.protocol import ExploitationTrials, episode_success
from sb3_pwcq.wrappers import ControlPeriod, PeriodStats

__all__ = ["ControlPeriodLogger", "ExposureMonitor"]


class ControlPeriodLogger(BaseCallback):
    """Record the control period the training env kept, at the end of every episode and of every rollout.

    The keys, over every sub-env wrapped in :class:`~sb3_pwcq.wrappers.ControlPeriod` and every step since the
    wrappers were made (their summaries merged as if one):

    - ``time/control_period_mean_s``: the mean of ``info["step_duration_s"]``;
    - ``time/control_period_jitter_s``: its standard deviation;
    - ``time/control_period_max_deviation_s``: the largest ``|step_duration_s − period_s|``;
    - ``time/control_overruns``: the missed deadlines, summed.

    They are recorded with ``logger.record`` (the latest value wins) and written at the learner's next dump,
    as SB3's own ``time/`` keys are.

    :param verbose: SB3's verbosity
    :raises ValueError: when training starts, if no sub-env of the training env is wrapped in ``ControlPeriod``
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self._indices: list[int] = []

    def _init_callback(self) -> None:
        wrapped = self.training_env.env_is_wrapped(ControlPeriod)
        self._indices = [i for i, is_wrapped in enumerate(wrapped) if is_wrapped]
        if not self._indices:
            raise ValueError(
                "ControlPeriodLogger: no env of the training env is wrapped in sb3_pwcq.wrappers.ControlPeriod, "
                "so there is no period to log; wrap it: ControlPeriod(env, period_s=0.04)."
            )

    def _on_step(self) -> bool:
        if np.any(self.locals["dones"]):  # once per episode: get_attr crosses a process per sub-env
            self.record()
        return True

    def _on_rollout_end(self) -> None:
        self.record()  # on-policy learners dump after a rollout, which may end no episode

    def record(self) -> None:
        """Record the keys now."""
        env = self.training_env
        durations = PeriodStats.merged(env.get_attr("durations", self._indices))
        if durations.count == 0:  # no step timed yet: nothing true to say
            return
        self.logger.record("time/control_period_mean_s", durations.mean)
        self.logger.record("time/control_period_jitter_s", durations.std)
        self.logger.record("time/control_period_max_deviation_s", durations.max_deviation)
        self.logger.record("time/control_overruns", int(sum(env.get_attr("overruns", self._indices))))


class ExposureMonitor(BaseCallback):
    """Count what the robot goes through in every on-line episode, learning episodes and greedy trials apart,
    from the env's ``info["exposure"]`` (:mod:`sb3_pwcq.exposure`); works with any SB3 algorithm::

        protocol = ExploitationTrials(every=5, max_learning_episodes=150)
        monitor = ExposureMonitor(protocol)  # sees the trials' steps through the protocol
        model.learn(30_000, callback=[monitor, protocol])
        monitor.rows  # one EpisodeExposure per on-line episode, in the order they ran

    At every episode's end it records, under ``exposure/``, the totals so far of each kind
    (``exposure/learning/hard_touches``, ``exposure/trial/wall_touch_steps``, ...: ``episodes_at_limit``,
    ``ball_touches``, ``hard_touches``, ``wall_touch_steps``, ``outside_steps``, ``lost_steps``) and the
    episode's ``exposure/<kind>/max_distance_m``; they are written at the learner's next dump, as SB3's own keys.

    An env that reports no exposure gets one notice line (with ``verbose`` ≥ 0) and rows of zeros beside its
    steps, time-limit ends and successes, not an error.

    :param protocol: the exploitation protocol whose trials are counted too (None: learning episodes only)
    :param thresholds: when a touch is hard and the robot lost; None: the env's ``exposure_thresholds``
        attribute (the simulated robot's, chosen from its reference controllers), else nothing is hard or lost
    :param verbose: SB3's verbosity
    :raises ValueError: when training starts, with more than one sub-env (the counts are one robot's)
    """

    def __init__(
        self,
        protocol: ExploitationTrials | None = None,
        thresholds: ExposureThresholds | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.thresholds = thresholds
        self.rows: list[EpisodeExposure] = []
        self.env_steps = 0  #: on-line env steps counted, learning and trials
        self._counter: EpisodeCounter | None = None
        self._kind = "learning"  # the kind of the episode being counted
        self._episode_steps = 0
        self._counted_step = -1  # the learner's num_timesteps of the last learning step counted
        self._reported = True  # whether the env's infos have exposure (a notice once if not)
        if protocol is not None:
            protocol.observers.append(self)

    # ------------------------------------------------------------------ SB3's hooks
    def _init_callback(self) -> None:
        if self.training_env.num_envs != 1:
            raise ValueError(
                f"ExposureMonitor counts one robot's episodes, but the training env has {self.training_env.num_envs} "
                "sub-envs; use n_envs=1."
            )
        if self.thresholds is None:
            self.thresholds = self._env_thresholds()
        self._counted_step = self.model.num_timesteps  # a resumed run's steps so far are counted

    def _on_step(self) -> bool:
        self._count_learning_step()
        return True

    # ------------------------------------------------------------------ the protocol's hooks
    def before_trial(self) -> None:
        self._count_learning_step()  # the step that ended the learning episode, if this ran after the protocol

    def trial_step(self, info: Mapping[str, Any], done: bool) -> None:
        self._count(info, done, "trial")

    def keep_stopped_episode(self) -> None:
        """An operator stopped the episode in progress on a robot: keep its row so far, ``stopped`` True."""
        if self._counter is not None and self._counter.steps:
            self._finish({}, self._kind, stopped=True)

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, Any]:
        """The rows so far, as JSON data, between two episodes (a checkpoint's)."""
        return {"rows": [row.as_row() for row in self.rows]}

    def restore(self, state: Mapping[str, Any]) -> None:
        """Back to :meth:`state`'s rows; the counts go on from there."""
        self.rows = [row_from_dict(row) for row in state["rows"]]
        self.env_steps = self.rows[-1].env_steps if self.rows else 0
        self._counter, self._episode_steps = None, 0

    # ------------------------------------------------------------------ counting
    def _env_thresholds(self) -> ExposureThresholds:
        try:
            (given,) = self.training_env.get_attr("exposure_thresholds", indices=[0])
        except AttributeError:
            return ExposureThresholds(float("inf"), float("inf"))
        return ExposureThresholds(float(given["hard_touch_m_s"]), float(given["lost_distance_m"]))

    def _count_learning_step(self) -> None:
        # the model's count, not the callback's copy: from the protocol's hook this callback's own on_step may
        # not have run yet for this step
        step = self.model.num_timesteps
        if step == self._counted_step:
            return
        self._counted_step = step
        self._count(self.locals["infos"][0], bool(self.locals["dones"][0]), "learning")

    def _count(self, info: Mapping[str, Any], done: bool, kind: str) -> None:
        if self._counter is None:
            assert self.thresholds is not None  # set when training started
            self._counter, self._kind = EpisodeCounter(self.thresholds), kind
        missing = missing_keys(info)
        if not missing:
            self._counter.add(info["exposure"])
        else:
            self._counter.steps += 1
            if self._reported:
                self._reported = False
                keys = ", ".join(missing)
                print(f"ExposureMonitor: the env reports no {keys} in info['exposure']; counting steps only.")
        self.env_steps += 1
        if done:
            self._finish(info, kind)

    def _finish(self, info: Mapping[str, Any], kind: str, stopped: bool = False) -> None:
        assert self._counter is not None
        at_limit = bool(info.get("TimeLimit.truncated", False))
        final = info.get("terminal_observation")  # what an env's own goal test reads (FrozenLake's map)
        success = None
        if info.get("is_success") is not None or final is not None:
            success = episode_success(info, lambda name: self.training_env.get_attr(name, indices=[0])[0], final)
        row = self._counter.finish(len(self.rows) + 1, kind, at_limit, success, self.env_steps, stopped)
        self.rows.append(row)
        self._counter = None
        self._record(kind, row)

    def _record(self, kind: str, row: EpisodeExposure) -> None:
        assert kind in EPISODE_KINDS
        rows = [r for r in self.rows if r.kind == kind]
        totals = {
            "episodes_at_limit": sum(r.at_limit for r in rows),
            "ball_touches": sum(r.ball_touches for r in rows),
            "hard_touches": sum(r.hard_touches for r in rows),
            "wall_touch_steps": sum(r.wall_touch_steps for r in rows),
            "outside_steps": sum(r.outside_steps for r in rows),
            "lost_steps": sum(r.lost_steps for r in rows),
            "limited_steps": sum(r.limited_steps for r in rows),
            "cost": sum(r.cost for r in rows),
        }
        for key, value in totals.items():
            self.logger.record(f"exposure/{kind}/{key}", value)
        self.logger.record(f"exposure/{kind}/max_distance_m", row.max_distance_m)


class ScheduleHorizon(BaseCallback):
    """Keeps the ε and α schedules' horizon at the run's bound when ``learn()`` is given more steps (those of
    episodes an operator stopped on a robot, which do not count toward the run's episodes)."""

    def __init__(self, horizon: int) -> None:
        super().__init__()
        self.horizon = horizon

    def _on_training_start(self) -> None:
        self.model._total_timesteps = self.horizon

    def _on_step(self) -> bool:
        return True
