"""The VecEnv a tabular algorithm wraps a plain env in.

SB3's :class:`~stable_baselines3.common.vec_env.DummyVecEnv` hands out its observation buffer through
``copy.deepcopy`` of an ``OrderedDict`` of arrays, and its infos through ``copy.deepcopy`` of the list of
info dicts, on every step: for a tabular learner, a visible share of a step (``python
benchmarks/cost/throughput.py`` shows both VecEnvs under the same bare loop; on the robot the infos' deepcopy was
the largest single item of the learner's overhead). :class:`ArrayCopyDummyVecEnv` makes the same copies,
done directly:

- the observation buffers are numpy arrays that ``DummyVecEnv`` allocates itself, so copying each array
  is the copy ``deepcopy`` makes;
- an info dict whose keys and values are immutable scalars, numpy arrays of a plain dtype and flat dicts of
  scalars (``Monitor``'s ``"episode"``) — what gymnasium's and this package's envs return — is copied as
  ``deepcopy`` would copy it: a new list of new dicts, each array copied, each scalar shared (``deepcopy``
  shares immutable objects too). Anything else, or one object reached twice (``deepcopy`` would keep the
  aliasing), goes through ``deepcopy`` itself. So the copy is exact for every env; nothing is assumed about
  whether an env reuses its dicts.

``step_wait`` is ``DummyVecEnv``'s, statement for statement, with these copies. All else is ``DummyVecEnv``.

One addition, :meth:`ArrayCopyDummyVecEnv.step_lent`, steps a one-env VecEnv for a caller that keeps
nothing past the step (a tabular ``learn()`` without a callback): the buffers end as ``step_wait`` leaves
them, but no copy is handed out, so the caller copies what it keeps.
"""

from __future__ import annotations

from collections import OrderedDict
from copy import deepcopy
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn
from stable_baselines3.common.vec_env.patch_gym import _patch_env
from stable_baselines3.common.vec_env.util import dict_to_obs

#: immutable types: ``deepcopy`` returns these objects themselves (numpy scalars get an equal copy)
_SCALARS = frozenset(
    {bool, int, float, complex, str, bytes, type(None), np.bool_, np.float16, np.float32, np.float64}
    | {np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64}
)


def _copy_value(value: Any, seen: set[int]) -> Any:
    """``value`` as ``deepcopy`` copies it, or the sentinel ``_COPY_ALL`` for what needs ``deepcopy`` itself."""
    kind = type(value)
    if kind in _SCALARS:
        return value
    if id(value) in seen:  # reached twice: deepcopy would alias the two copies
        return _COPY_ALL
    seen.add(id(value))
    if kind is np.ndarray and not value.dtype.hasobject:
        return value.copy(order="K")  # what ndarray.__deepcopy__ does for a plain dtype
    if kind is dict and all(type(k) in _SCALARS and type(v) in _SCALARS for k, v in value.items()):
        return dict(value)
    return _COPY_ALL


_COPY_ALL = object()


def copy_infos(infos: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``copy.deepcopy(infos)``, without ``deepcopy``'s generic machinery for the usual info dicts."""
    seen: set[int] = set()
    copies = []
    for info in infos:
        if type(info) is not dict:
            return deepcopy(infos)
        copy = info.copy()  # the scalars are shared, as deepcopy shares them; the rest is replaced below
        copies.append(copy)
        if _SCALARS.issuperset(map(type, info.values())) and _SCALARS.issuperset(map(type, info)):
            continue  # scalars only (most steps): checked in C, without a Python loop
        for key, value in info.items():
            if type(key) not in _SCALARS:
                return deepcopy(infos)
            if type(value) not in _SCALARS:
                value = _copy_value(value, seen)
                if value is _COPY_ALL:
                    return deepcopy(infos)
                copy[key] = value
    return copies


class ArrayCopyDummyVecEnv(DummyVecEnv):
    """A ``DummyVecEnv`` that copies its observation buffers with ``ndarray.copy`` and its infos with
    :func:`copy_infos`, the copies ``deepcopy`` makes."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # an unstructured space has one buffer, under the key None: it is the observation
        structured = isinstance(self.observation_space, spaces.Dict | spaces.Tuple)
        self._single_buffer = None if structured else self.buf_obs[None]

    def step_wait(self) -> VecEnvStepReturn:
        step_env = self._step_env
        for env_idx in range(self.num_envs):
            step_env(env_idx)
        return self._obs_from_buf(), self.buf_rews.copy(), self.buf_dones.copy(), copy_infos(self.buf_infos)

    def _step_env(self, env_idx: int) -> tuple[bool, dict[str, Any]]:
        """``DummyVecEnv.step_wait``'s work for one sub-env, into the buffers; returns its done and its info."""
        env = self.envs[env_idx]
        obs, self.buf_rews[env_idx], terminated, truncated, info = env.step(self.actions[env_idx])
        self.buf_infos[env_idx] = info
        self.buf_dones[env_idx] = done = terminated or truncated  # the flag stored is done's truth value
        info["TimeLimit.truncated"] = truncated and not terminated
        if done:
            info["terminal_observation"] = obs
            obs, self.reset_infos[env_idx] = env.reset()
        self._save_obs(env_idx, obs)
        return bool(done), info

    @property
    def observation_buffer(self) -> np.ndarray | None:
        """The batch of current observations the VecEnv writes into (None for a Dict or Tuple space): what
        ``step_wait`` hands out a copy of."""
        return self._single_buffer

    def step_lent(self, actions: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """``step_async(actions)`` and ``step_wait()`` of a one-env VecEnv, for a caller that keeps nothing past
        the step: the buffers end as ``step_wait`` leaves them, and it returns the reward as the (float32)
        buffer holds it, done, and the env's own info dict, *lent*: not copied, so the caller copies what it
        keeps. The observation is in :attr:`observation_buffer`."""
        self.actions = actions
        done, info = self._step_env(0)
        return self.buf_rews.item(0), done, info

    def _save_obs(self, env_idx: int, obs: VecEnvObs) -> None:
        if self._single_buffer is None:
            super()._save_obs(env_idx, obs)
        else:
            self._single_buffer[env_idx] = obs

    def _obs_from_buf(self) -> VecEnvObs:
        if self._single_buffer is not None:
            return self._single_buffer.copy()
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
