"""Every learner of the package by name: the one list the CLI, the runner, the tuner, the zoo and the tables read.

:data:`LEARNERS` holds the five tabular algorithms of the paper and SB3's seven deep learners of the fair fight.
Each entry names its class as an import path, so that reading the list (the CLI's ``--algo`` choices, a table's
labels) imports neither torch nor Stable-Baselines3; :meth:`Learner.algorithm_class` imports it when a run needs
it. This module imports nothing of ``sb3_pwcq`` at its top; :func:`load_learner` loads any model this package saved.
"""

from __future__ import annotations

import importlib
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_DEMO_EPISODES = 60  #: the paper's recording, for the learners that learn from one
KICKOFF = "OmniRobotKickoff-v0"  #: the paper's task, discrete actions (DQN, PWC-DQN, the recording)
CONTINUOUS = "OmniRobotKickoffContinuous-v0"  #: the same task with a Box command (PPO, SAC, TD3)
NET_ARCHS = [[32, 32], [64, 64], [128, 128], [256, 256]]  #: every deep learner's network sizes in the search


@dataclass(frozen=True)
class Learner:
    """One learner: its class, what it learns in and from, and how its hyperparameters are searched.

    :param name: the CLI's ``--algo`` (and ``runs.csv``'s ``algorithm``)
    :param label: how tables and figures name it
    :param class_path: ``module:Class``, imported only by :meth:`algorithm_class`; or the class itself, for a
        learner added at run time (a benchmark's variant of an algorithm, a test's)
    :param actions: the action spaces it learns in: ``"box"``, ``"discrete"`` (``Discrete``, or ``MultiDiscrete``,
        flattened for a deep learner) or ``"any"`` of them
    :param demonstrations: learns from a recording (every tabular algorithm; a deep ``*_demos`` learner in its
        second replay buffer)
    :param space: the Optuna search space, ``[tune.space]`` entries (:mod:`sb3_pwcq.tune`); None for a tabular
        algorithm, whose space is the env's preset's ``[tune.space]``. A deep learner's ``net_arch`` and
        ``log_std_init`` go into ``policy_kwargs``, ``action_noise_sigma`` becomes a ``NormalActionNoise``
    :param env_id: the id a deep learner is tuned on and runs on in the fair fight (None: tabular)
    :param observation: how a deep learner sees the robot: ``"polar"`` (:class:`~sb3_pwcq.wrappers.PolarFeatures`)
        or ``"scaled"`` (to [-1, 1])
    :param flatten: a deep learner's ``MultiDiscrete`` actions flattened to one ``Discrete``
    :param fixed: hyperparameters every run of it takes (not searched)
    """

    name: str
    label: str
    class_path: str | type
    actions: str
    demonstrations: bool
    space: Mapping[str, Mapping[str, Any]] | None = None
    env_id: str | None = None
    observation: str = "polar"
    flatten: bool = False
    fixed: Mapping[str, Any] = field(default_factory=dict)

    @property
    def tabular(self) -> bool:
        """Whether it is one of the paper's five tabular algorithms (else one of SB3's deep learners)."""
        return self.env_id is None

    def algorithm_class(self) -> type[Any]:
        """The class (its module imported now)."""
        if isinstance(self.class_path, type):
            return self.class_path
        module, _, name = self.class_path.partition(":")
        return getattr(importlib.import_module(module), name)

    @property
    def off_policy(self) -> bool:
        from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

        return issubclass(self.algorithm_class(), OffPolicyAlgorithm)


def _tabular(name: str, label: str, cls: str) -> Learner:
    return Learner(name, label, f"sb3_pwcq.algorithms:{cls}", "discrete", demonstrations=True)


_NETS = {"choices": NET_ARCHS}
_GAMMAS = {"choices": [0.95, 0.98, 0.99, 0.995]}
SAC_SPACE = {
    "learning_rate": {"low": 1e-4, "high": 3e-3, "log": True},
    "batch_size": {"choices": [64, 128, 256]},
    "learning_starts": {"choices": [100, 1000, 5000]},
    "gamma": _GAMMAS,
    "tau": {"choices": [0.005, 0.01, 0.02, 0.05]},
    "gradient_steps": {"choices": [1, 2]},
    "net_arch": _NETS,
}
DQN_SPACE = {
    "learning_rate": {"low": 1e-5, "high": 3e-3, "log": True},
    "batch_size": {"choices": [32, 64, 128, 256]},
    "buffer_size": {"choices": [10_000, 50_000, 300_000]},
    "learning_starts": {"choices": [0, 1000, 5000]},
    "gamma": _GAMMAS,
    "target_update_interval": {"choices": [100, 500, 1000, 5000]},
    "train_freq": {"choices": [1, 4, 8]},
    "exploration_fraction": {"low": 0.05, "high": 0.5},
    "exploration_final_eps": {"low": 0.0, "high": 0.2},
    "net_arch": _NETS,
}
TD3_SPACE = {
    **{k: v for k, v in SAC_SPACE.items() if k != "gradient_steps"},
    "action_noise_sigma": {"choices": [0.1, 0.2, 0.3, 0.5]},
}
PPO_SPACE = {
    "learning_rate": {"low": 1e-5, "high": 3e-3, "log": True},
    "n_steps": {"choices": [256, 512, 1024, 2048]},
    "batch_size": {"choices": [32, 64, 128, 256]},
    "n_epochs": {"choices": [5, 10, 20]},
    "gamma": {"choices": [0.95, 0.98, 0.99, 0.995, 0.999]},
    "gae_lambda": {"choices": [0.9, 0.95, 0.98, 1.0]},
    "clip_range": {"choices": [0.1, 0.2, 0.3]},
    "ent_coef": {"low": 1e-8, "high": 0.01, "log": True},
    "log_std_init": {"low": -2.0, "high": 0.5},
    "net_arch": _NETS,
}
_DEMO = {"demo_fraction": 0.5}
_LATE_START = {"learning_starts": {"choices": [0, 1000, 5000]}}  # with the recording in the buffer, at once

#: every learner, by name: the tabular algorithms first, then the deep learners in the fair fight's order
LEARNERS: dict[str, Learner] = {
    learner.name: learner
    for learner in (
        _tabular("q", "Q-learning", "QLearning"),
        _tabular("qhat", "Q̂ (Heger)", "QHat"),
        _tabular("qlb", "Q_LB", "QLB"),
        _tabular("pwcq", "PWC-Q", "PWCQ"),
        _tabular("pwcqlb", "PWC-Q_LB", "PWCQLB"),
        Learner("ppo", "PPO", "stable_baselines3:PPO", "any", False, PPO_SPACE, CONTINUOUS),
        Learner("sac", "SAC", "stable_baselines3:SAC", "box", False, SAC_SPACE, CONTINUOUS),
        Learner("td3", "TD3", "stable_baselines3:TD3", "box", False, TD3_SPACE, CONTINUOUS),
        Learner("dqn", "DQN", "stable_baselines3:DQN", "discrete", False, DQN_SPACE, KICKOFF, flatten=True),
        Learner(
            "sac_demos",
            "SAC + recording (RLPD's recipe)",
            "sb3_pwcq.deep:DemoSAC",
            "box",
            True,
            # RLPD: an update-to-data ratio above 1
            {**SAC_SPACE, "gradient_steps": {"choices": [2, 4]}, **_LATE_START},
            CONTINUOUS,
            fixed=_DEMO,
        ),
        Learner(
            "pwc_dqn", "PWC-DQN", "sb3_pwcq.deep:PWCDQN", "discrete", False, DQN_SPACE, KICKOFF, "scaled", flatten=True
        ),
        Learner(
            "td3_demos",
            "TD3 + recording",
            "sb3_pwcq.deep:DemoTD3",
            "box",
            True,
            {**TD3_SPACE, **_LATE_START},
            CONTINUOUS,
            fixed=_DEMO,
        ),
    )
}
TABULAR = tuple(name for name, learner in LEARNERS.items() if learner.tabular)  #: ``q`` ... ``pwcqlb``
DEEP = tuple(name for name, learner in LEARNERS.items() if not learner.tabular)  #: ``ppo`` ... ``td3_demos``


def check_name(name: str) -> Learner:
    """The learner called ``name``.

    :raises ValueError: naming every learner, if there is none of that name
    """
    if name not in LEARNERS:
        raise ValueError(f"algo={name!r}: choose one of {', '.join(LEARNERS)}.")
    return LEARNERS[name]


def learner_class(name: str) -> type[Any]:
    """The class of the learner called ``name``."""
    return check_name(name).algorithm_class()


def saved_class(path: str | Path) -> type[Any]:
    """The class that saved ``path``, read from the archive's JSON alone: a tabular algorithm (its
    ``algorithm_name``) or a deep learner ``sb3-pwcq train`` built (its ``sb3_pwcq_learner``).

    :raises ValueError: for any other file
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path} is not a saved SB3 model ({error}).") from None
    tabular = {str(LEARNERS[name].class_path).partition(":")[2]: name for name in TABULAR}
    name = tabular.get(data.get("algorithm_name")) or data.get("sb3_pwcq_learner")
    if name not in LEARNERS:
        raise ValueError(f"{path} was not saved by sb3-pwcq (neither a tabular algorithm nor a learner it names).")
    return LEARNERS[name].algorithm_class()


def load_learner(path: str | Path, env: Any = None, **kwargs: Any) -> Any:
    """Load any model this package saved, tabular or deep, with the class that saved it (:func:`saved_class`);
    ``kwargs`` go to its ``load`` (``device="cpu"`` unless given)."""
    return saved_class(path).load(path, env=env, **{"device": "cpu", **kwargs})


load_model = load_learner  #: the loader's earlier name, kept for code that uses it
