"""Port of SB3's ``tests/test_tensorboard.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release
line) to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder.

Not ported, as it involves no algorithm (SB3's ``get_latest_run_id``): ``test_escape_log_name``.
"""

import os

import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam

from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning
from tests.sb3_suite.common import PENDULUM_ID, table_kwargs

# SB3: a2c / ppo on CartPole-v1, sac / td3 on Pendulum-v1; keys are the default run names (the class names)
MODEL_DICT = {
    "QLearning": (QLearning, "CartPole-v1"),
    "QHat": (QHat, "CartPole-v1"),
    "QLB": (QLB, "CartPole-v1"),
    "PWCQ": (PWCQ, PENDULUM_ID),
    "PWCQLB": (PWCQLB, PENDULUM_ID),
}

N_STEPS = 100


class HParamCallback(BaseCallback):
    """
    Saves the hyperparameters and metrics at the start of the training, and logs them to TensorBoard.
    """

    def _on_training_start(self) -> None:
        hparam_dict: dict[str, str | float] = {
            "algorithm": self.model.__class__.__name__,
            "gamma": self.model.gamma,  # type: ignore[attr-defined]
        }
        if isinstance(self.model.learning_rate, float):  # Can also be Schedule, in that case, we don't report
            hparam_dict["learning rate"] = self.model.learning_rate
        # define the metrics that will appear in the `HPARAMS` Tensorboard tab by referencing their tag
        # Tensorbaord will find & display metrics from the `SCALARS` tab
        metric_dict: dict[str, float] = {
            "rollout/ep_len_mean": 0,
        }
        self.logger.record(
            "hparams",
            HParam(hparam_dict, metric_dict),
            exclude=("stdout", "log", "json", "csv"),
        )

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("model_name", MODEL_DICT.keys())
def test_tensorboard(tmp_path, model_name):
    # Skip if no tensorboard installed
    pytest.importorskip("tensorboard")

    logname = model_name  # SB3: model_name.upper(), which is its class name
    algo, env_id = MODEL_DICT[model_name]
    kwargs = table_kwargs(algo, env_id)  # SB3: n_steps (PPO), train_freq (SAC, TD3)
    model = algo("TabularPolicy", env_id, verbose=1, tensorboard_log=tmp_path, **kwargs)
    model.learn(N_STEPS, callback=HParamCallback())
    model.learn(N_STEPS, reset_num_timesteps=False)

    assert os.path.isdir(tmp_path / str(logname + "_1"))
    assert not os.path.isdir(tmp_path / str(logname + "_2"))

    logname = "tb_multiple_runs_" + model_name
    model.learn(N_STEPS, tb_log_name=logname)
    model.learn(N_STEPS, tb_log_name=logname)

    assert os.path.isdir(tmp_path / str(logname + "_1"))
    # Check that the log dir name increments correctly
    assert os.path.isdir(tmp_path / str(logname + "_2"))
