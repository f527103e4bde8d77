"""sb3-pwcq: piecewise-constant and lower-bound tabular Q-learning as Stable-Baselines3 algorithms."""

import sb3_pwcq_envs  # noqa: F401  (registers the robot env ids; does not import pybullet)
from sb3_pwcq.algorithms import PWCQ, PWCQLB, QLB, QHat, QLearning, load_model
from sb3_pwcq.demonstrations import DemonstrationFormatError, Demonstrations, collect_demonstrations
from sb3_pwcq.policies import TabularPolicy
from sb3_pwcq.protocol import ExploitationTrial, ExploitationTrials
from sb3_pwcq.tabular import TabularAlgorithm

__version__ = "0.1.0"

__all__ = [
    "PWCDQN",  # lazy (module __getattr__ below)
    "PWCQ",
    "PWCQLB",
    "PWCQRDQN",  # lazy: needs sb3-contrib
    "QLB",
    "DemonstrationFormatError",
    "Demonstrations",
    "ExploitationTrial",
    "ExploitationTrials",
    "QHat",
    "QLearning",
    "TabularAlgorithm",
    "TabularPolicy",
    "collect_demonstrations",
    "load_model",
]


def __getattr__(name: str) -> object:
    """``PWCDQN`` and ``PWCQRDQN`` from :mod:`sb3_pwcq.deep`, imported on first use (``import sb3_pwcq`` does not
    import sb3-contrib)."""
    if name in ("PWCDQN", "PWCQRDQN"):
        from sb3_pwcq import deep

        return getattr(deep, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
