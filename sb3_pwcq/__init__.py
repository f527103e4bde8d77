"""sb3-pwcq: piecewise-constant and lower-bound tabular Q-learning as Stable-Baselines3 algorithms."""

import sb3_pwcq_envs  # noqa: F401  (registers the robot env ids; does not import pybullet)
from sb3_pwcq.algorithms import PWCQ, PWCQLB, QLB, QHat, QLearning
from sb3_pwcq.policies import TabularPolicy
from sb3_pwcq.tabular import TabularAlgorithm

__version__ = "0.1.0"

__all__ = ["PWCQ", "PWCQLB", "QLB", "QHat", "QLearning", "TabularAlgorithm", "TabularPolicy"]
