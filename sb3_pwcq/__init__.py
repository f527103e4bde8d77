"""sb3-pwcq: piecewise-constant and lower-bound tabular Q-learning as Stable-Baselines3 algorithms.

The public names are imported on first use (``from sb3_pwcq import PWCQLB``, ``sb3_pwcq.PWCQLB``), not by
``import sb3_pwcq`` itself: an exported policy (:mod:`sb3_pwcq.deploy`) runs on a machine without torch and
Stable-Baselines3, and importing it runs this file. ``import sb3_pwcq`` registers the robot's env ids
(:mod:`sb3_pwcq_envs`: gymnasium, no pybullet) where gymnasium is installed, and skips them where it is not.
"""

import contextlib
import importlib

__version__ = "0.1.0"

#: each public name and the module that defines it
_HOMES = {
    "PWCDQN": "sb3_pwcq.deep",  # imports neither sb3-contrib nor pybullet
    "PWCQ": "sb3_pwcq.algorithms",
    "PWCQLB": "sb3_pwcq.algorithms",
    "PWCQRDQN": "sb3_pwcq.deep",  # needs sb3-contrib
    "QLB": "sb3_pwcq.algorithms",
    "DemonstrationFormatError": "sb3_pwcq.demonstrations",
    "Demonstrations": "sb3_pwcq.demonstrations",
    "ExploitationTrial": "sb3_pwcq.protocol",
    "ExploitationTrials": "sb3_pwcq.protocol",
    "QHat": "sb3_pwcq.algorithms",
    "QLearning": "sb3_pwcq.algorithms",
    "Recorder": "sb3_pwcq.demonstrations",
    "TabularAlgorithm": "sb3_pwcq.tabular",
    "TabularPolicy": "sb3_pwcq.policies",
    "collect_demonstrations": "sb3_pwcq.demonstrations",
    "load_learner": "sb3_pwcq.learners",
    "load_model": "sb3_pwcq.learners",
}
__all__ = list(_HOMES)

# the robot's ids, as `import sb3_pwcq` always registered them (gymnasium and numpy, no pybullet); on a robot's
# computer with numpy alone there is no gymnasium, and the exported policy needs no ids
with contextlib.suppress(ImportError):
    import sb3_pwcq_envs  # noqa: F401


def __getattr__(name: str) -> object:
    """A public name, imported from its module on first use (with :mod:`sb3_pwcq_envs`, which registers the robot's
    env ids: code that imports a class from here and then makes ``OmniRobotKickoff-v0`` needs nothing else)."""
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import sb3_pwcq_envs  # noqa: F401

    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # later look-ups find it without this hook
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
