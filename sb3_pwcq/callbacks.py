"""SB3 callbacks for learning on a real machine.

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

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pwcq.wrappers import ControlPeriod, PeriodStats

__all__ = ["ControlPeriodLogger"]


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
