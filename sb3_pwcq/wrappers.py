"""Env wrappers that let SB3's deep baselines run on the robot env.

- :class:`FlattenMultiDiscreteAction` exposes a ``MultiDiscrete(nvec)`` action space as ``Discrete(prod(nvec))``:
  SB3's DQN only supports ``Discrete`` actions, and the robot's ``MultiDiscrete([6, 24, 9])`` has 1296 actions.
  Index ``i`` is the C-order ravel of the three indices, the same as :func:`numpy.ravel_multi_index`.
- :func:`scale_observation` rescales a bounded ``Box`` observation to ``[-1, 1]`` with gymnasium's own
  :class:`gymnasium.wrappers.RescaleObservation`: the robot's raw observation is ``[0..600 cm, -180..180 deg]``,
  a range that makes MLPs with default initialisation learn slowly. It only rescales (an affine map per
  component): no clipping, no running statistics, no information added or removed.

    env = FlattenMultiDiscreteAction(scale_observation(gym.make("OmniRobotGoToBall-v0")))
    env.action_space  # Discrete(1296)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import RescaleObservation

__all__ = ["FlattenMultiDiscreteAction", "scale_observation"]


class FlattenMultiDiscreteAction(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """``MultiDiscrete(nvec)`` actions as ``Discrete(prod(nvec))``, in C order (the last index varies fastest).

    :param env: an env whose action space is ``MultiDiscrete`` (one-dimensional ``nvec``, ``start`` all 0)
    :raises TypeError: if the action space is not ``MultiDiscrete``
    :raises ValueError: if it is multi-dimensional or has a non-zero ``start``
    """

    def __init__(self, env: gym.Env) -> None:
        # recording the (no) constructor arguments lets gymnasium re-create the wrapped env from its spec
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ActionWrapper.__init__(self, env)
        space = env.action_space
        if not isinstance(space, spaces.MultiDiscrete):
            raise TypeError(
                f"FlattenMultiDiscreteAction needs a MultiDiscrete action space, got {space!r}; "
                "a Discrete space needs no flattening."
            )
        if space.nvec.ndim != 1:
            raise ValueError(f"Only a one-dimensional nvec can be flattened, got shape {space.nvec.shape}.")
        if np.any(space.start != 0):
            # the env expects offsets we would have to add back; none of ours uses them, so refuse rather than guess
            raise ValueError(f"MultiDiscrete with a non-zero start ({space.start}) is not supported.")
        self.nvec: tuple[int, ...] = tuple(int(n) for n in space.nvec)
        self._multi_dtype = space.dtype
        self.action_space = spaces.Discrete(int(np.prod(self.nvec)))

    def to_flat(self, action: Any) -> int:
        """The ``Discrete`` index of a ``MultiDiscrete`` action (raises ``ValueError`` if out of range)."""
        return int(np.ravel_multi_index(tuple(int(a) for a in np.asarray(action).reshape(-1)), self.nvec))

    def to_multi(self, index: Any) -> np.ndarray:
        """The ``MultiDiscrete`` action of a ``Discrete`` index, as an array of the wrapped space's dtype."""
        index = int(np.asarray(index).reshape(()))  # SB3 passes a 0-d array; reject anything with more items
        if not 0 <= index < self.action_space.n:
            raise ValueError(f"action index {index} is outside Discrete({self.action_space.n}).")
        return np.array(np.unravel_index(index, self.nvec), dtype=self._multi_dtype)

    def action(self, action: Any) -> np.ndarray:
        return self.to_multi(action)

    def reverse_action(self, action: Any) -> int:
        return self.to_flat(action)


def scale_observation(env: gym.Env, low: float = -1.0, high: float = 1.0) -> gym.Env:
    """Rescale a bounded ``Box`` observation affinely to ``[low, high]`` per component (gymnasium's wrapper).

    Only rescales: it neither clips nor normalises by statistics, so what the net sees is exactly the env's
    observation in other units.
    """
    space = env.observation_space
    if not isinstance(space, spaces.Box) or not space.is_bounded("both"):
        raise TypeError(f"scale_observation needs a bounded Box observation space, got {space!r}.")
    shape = space.shape
    return RescaleObservation(env, np.full(shape, low, dtype=space.dtype), np.full(shape, high, dtype=space.dtype))
