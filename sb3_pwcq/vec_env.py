"""The VecEnv a tabular algorithm wraps a plain env in.

SB3's :class:`~stable_baselines3.common.vec_env.DummyVecEnv` hands out its observation buffer through
``copy.deepcopy`` of an ``OrderedDict`` of arrays on every step: for a tabular learner on a cheap env, a
visible share of a step (``python benchmarks/throughput.py`` shows both VecEnvs under the same bare loop).
The buffers are numpy arrays that ``DummyVecEnv`` allocates itself, so copying each array is the same copy,
done directly. This overrides one private method of SB3's (``_obs_from_buf``); all else is ``DummyVecEnv``.
"""

from __future__ import annotations

from collections import OrderedDict

from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs
from stable_baselines3.common.vec_env.patch_gym import _patch_env
from stable_baselines3.common.vec_env.util import dict_to_obs


class ArrayCopyDummyVecEnv(DummyVecEnv):
    """A ``DummyVecEnv`` that copies its observation buffers with ``ndarray.copy`` instead of ``deepcopy``."""

    def _obs_from_buf(self) -> VecEnvObs:
        copies = OrderedDict((key, buffer.copy()) for key, buffer in self.buf_obs.items())
        return dict_to_obs(self.observation_space, copies)


def vectorize(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
    """``env`` as a VecEnv, as SB3's ``BaseAlgorithm._wrap_env`` makes it but in an
    :class:`ArrayCopyDummyVecEnv`: a VecEnv is returned as it is; a plain env is patched (old gym APIs, as
    SB3 does), gets a ``Monitor`` unless it has one or ``monitor_wrapper`` is False, and is vectorized."""
    if isinstance(env, VecEnv):
        return env
    env = _patch_env(env)
    if monitor_wrapper and not is_wrapped(env, Monitor):
        if verbose >= 1:
            print("Wrapping the env with a `Monitor` wrapper")
        env = Monitor(env)
    if verbose >= 1:
        print("Wrapping the env in an ArrayCopyDummyVecEnv.")
    return ArrayCopyDummyVecEnv([lambda: env])
