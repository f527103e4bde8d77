"""The VecEnv a tabular algorithm wraps a plain env in.

SB3's :class:`~stable_baselines3.common.vec_env.DummyVecEnv` hands out its observation buffer through
``copy.deepcopy`` of an ``OrderedDict`` of arrays, on every step. For a tabular learner on a cheap env that
generic copy is ~5 % of a learning step (measured on the robot env: ``benchmarks/throughput.py``). The
buffers are always numpy arrays (``DummyVecEnv`` allocates them itself), so copying each array is the same
copy, done directly. Everything else is ``DummyVecEnv``'s own behaviour.
"""

from __future__ import annotations

from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs
from stable_baselines3.common.vec_env.util import dict_to_obs


class ArrayCopyDummyVecEnv(DummyVecEnv):
    """A ``DummyVecEnv`` that copies its observation buffers with ``ndarray.copy`` instead of ``deepcopy``."""

    def _obs_from_buf(self) -> VecEnvObs:
        return dict_to_obs(self.observation_space, {key: buffer.copy() for key, buffer in self.buf_obs.items()})


def vectorize(env: GymEnv, monitor_wrapper: bool = True) -> VecEnv:
    """``env`` as a VecEnv: a VecEnv is returned as it is; a plain env gets a ``Monitor`` (unless it has
    one, or ``monitor_wrapper`` is False) and an :class:`ArrayCopyDummyVecEnv`, as SB3 would give it a
    ``DummyVecEnv``."""
    if isinstance(env, VecEnv):
        return env
    if monitor_wrapper and not is_wrapped(env, Monitor):
        env = Monitor(env)
    return ArrayCopyDummyVecEnv([lambda: env])
