"""Env wrappers that let SB3's deep baselines run on the robot env.

- :class:`FlattenMultiDiscreteAction` exposes a ``MultiDiscrete(nvec)`` action space as ``Discrete(prod(nvec))``:
  SB3's DQN only supports ``Discrete`` actions, and the robot's ``MultiDiscrete([6, 24, 9])`` has 1296 actions.
  Index ``i`` is the C-order ravel of the three indices, the same as :func:`numpy.ravel_multi_index`.
- :func:`scale_observation` rescales a bounded ``Box`` observation to ``[-1, 1]`` with gymnasium's own
  :class:`gymnasium.wrappers.RescaleObservation`: the robot's raw observation is ``[0..600 cm, -180..180 deg]``,
  a range that makes MLPs with default initialisation learn slowly. It only rescales (an affine map per
  component): no clipping, no running statistics, no information added or removed.
- :class:`PolarFeatures` turns the robot's ``[distance cm, angle deg]`` into ``[distance scaled to [-1, 1] by the
  camera range, cos(angle), sin(angle)]``, ``Box(-1, 1, (3,), float32)``: the observation as a deep learner wants
  it, with no jump where the angle wraps from 180 to -180 deg. For the discrete and the continuous-command robots
  (``OmniRobotKickoffContinuous-v0``, ...: SAC, TD3 and PPO on a ``Box`` command).

    env = FlattenMultiDiscreteAction(scale_observation(gym.make("OmniRobotGoToBall-v0")))
    env.action_space  # Discrete(1296)
    env = PolarFeatures(gym.make("OmniRobotKickoffContinuous-v0"))  # for SAC: Box(-1, 1, (3,)) in and out

One more is for any learner on a real machine: :class:`ControlPeriod` keeps a fixed control period on the wall
clock, reports each step's measured period in ``info["step_duration_s"]`` and counts the missed deadlines
(:class:`sb3_pwcq.callbacks.ControlPeriodLogger` logs them); :class:`SpeedSeparation` limits a velocity
command's speed toward the obstacles, as the simulated robot's ``speed_separation`` option does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import RescaleObservation

__all__ = ["ControlPeriod", "FlattenMultiDiscreteAction", "PeriodStats", "PolarFeatures", "scale_observation"]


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


class PolarFeatures(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The robot's ``[distance cm, angle deg]`` as ``[distance in [-1, 1], cos(angle), sin(angle)]``, float32.

    The distance is mapped affinely from the space's bounds, ``[0, 600]`` cm on the robot (600 is the camera's
    range: the ball beyond it reads 1), to ``[-1, 1]``. The angle becomes its cosine and sine: -180 and 180 deg
    are the same bearing, which as one input an MLP would see at the two ends of its range. Nothing is lost
    (``atan2(sin, cos)`` is the angle again) and nothing is clipped beyond float rounding.

    :param env: an env whose observation space is a ``Box`` of shape (2,), ``[distance, angle deg]``, with finite
        distance bounds and angle bounds ``[-180, 180]``: the robot's, with either action type
    :raises TypeError: for any other observation space
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        low, high = _polar_bounds(env.observation_space)
        self._distance_low = low
        self._distance_scale = 2.0 / (high - low)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

    def constants(self) -> dict[str, Any]:
        """The wrapper as JSON data (an exported policy applies it with numpy alone)."""
        return {"kind": "polar", "distance_low": self._distance_low, "distance_scale": self._distance_scale}

    @staticmethod
    def check_space(space: spaces.Space) -> None:
        """:raises TypeError: unless ``space`` is the robot's ``[distance, angle deg]`` Box (see the class)"""
        _polar_bounds(space)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        distance, angle = np.asarray(observation, dtype=np.float64).tolist()
        scaled = (distance - self._distance_low) * self._distance_scale - 1.0
        radians = math.radians(angle)
        return np.array((min(max(scaled, -1.0), 1.0), math.cos(radians), math.sin(radians)), dtype=np.float32)


def _polar_bounds(space: spaces.Space) -> tuple[float, float]:
    """The distance bounds of a ``[distance, angle deg]`` Box (``TypeError`` for any other space)."""
    if not isinstance(space, spaces.Box) or space.shape != (2,):
        raise TypeError(
            f"PolarFeatures needs the robot's observation, a Box of shape (2,) [distance, angle deg]; got {space!r}."
        )
    (d_low, a_low), (d_high, a_high) = space.low.tolist(), space.high.tolist()
    if not (math.isfinite(d_low) and math.isfinite(d_high) and d_low < d_high):
        raise TypeError(
            f"PolarFeatures needs finite distance bounds to scale by; got [{d_low}, {d_high}] in {space!r}."
        )
    if (a_low, a_high) != (-180.0, 180.0):
        raise TypeError(
            f"PolarFeatures needs an angle in degrees, bounds [-180, 180]; got [{a_low}, {a_high}] in {space!r}."
        )
    return d_low, d_high


class PeriodStats:
    """A running summary of measured periods in O(1) memory, however long the robot runs.

    ``count``, ``mean``, ``std`` (the jitter: the population standard deviation, by Welford's update, which
    stays exact over millions of steps where a running sum of squares would cancel), ``min``, ``max`` and
    ``max_deviation`` (the largest ``|period − nominal|``). Before the first value the statistics are NaN.

    :param nominal: the period the measurements should have, in seconds
    """

    def __init__(self, nominal: float) -> None:
        self.nominal = nominal
        self.count = 0
        self._mean = 0.0
        self._m2 = 0.0  # Σ (x − mean)², kept up to date by Welford's update
        self.min = math.inf
        self.max = -math.inf
        self._max_deviation = 0.0

    def add(self, value: float) -> None:
        """Take one measured period (s) in."""
        self.count += 1
        delta = value - self._mean
        self._mean += delta / self.count
        self._m2 += delta * (value - self._mean)
        self.min = min(self.min, value)
        self.max = max(self.max, value)
        self._max_deviation = max(self._max_deviation, abs(value - self.nominal))

    @property
    def mean(self) -> float:
        return self._mean if self.count else math.nan

    @property
    def std(self) -> float:
        return math.sqrt(self._m2 / self.count) if self.count else math.nan

    @property
    def max_deviation(self) -> float:
        return self._max_deviation if self.count else math.nan

    @classmethod
    def merged(cls, parts: list[PeriodStats]) -> PeriodStats:
        """One summary of several (the sub-envs of a VecEnv), as if all their values had been added to one
        (Chan et al.'s pairwise combination of the means and the sums of squares). ``nominal`` is theirs if
        they share it, else NaN; ``max_deviation`` is the largest of theirs, each from its own nominal."""
        nominals = {part.nominal for part in parts}
        out = cls(nominals.pop() if len(nominals) == 1 else math.nan)
        for part in parts:
            if not part.count:
                continue
            count = out.count + part.count
            delta = part._mean - out._mean
            out._m2 += part._m2 + delta * delta * out.count * part.count / count
            out._mean += delta * part.count / count
            out.count = count
            out.min, out.max = min(out.min, part.min), max(out.max, part.max)
            out._max_deviation = max(out._max_deviation, part._max_deviation)
        return out

    def as_dict(self) -> dict[str, float]:
        """The summary in seconds, for a JSON record."""
        return {
            "count": self.count,
            "mean_s": self.mean,
            "std_s": self.std,
            "min_s": self.min if self.count else math.nan,
            "max_s": self.max if self.count else math.nan,
            "max_deviation_s": self.max_deviation,
        }

    def __repr__(self) -> str:
        return f"PeriodStats(count={self.count}, mean={self.mean:.6f}, std={self.std:.6f}, nominal={self.nominal})"


class ControlPeriod(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Keep a fixed control period on the wall clock, as a real robot is commanded: one step every ``period_s``.

    **The schedule.** ``reset()`` anchors it when the wrapped env's reset returns: whatever the reset took (a
    robot driven back to its start) is not a period. Step ``k`` of the episode is due at ``anchor + k ·
    period_s``, its *deadline*: ``step()`` waits for the deadline, then calls the wrapped ``step``. Deadlines
    advance by exactly ``period_s`` (``deadline += period_s``), never from the moment a wait ended, so a late
    wake-up does not shift the steps after it: the schedule does not drift. When a deadline is missed — the
    wrapped step, or the work between two steps (the learner's), took longer than the period — that is an
    *overrun*: it is counted, and the schedule is re-anchored at that moment (the late step runs at once, the
    next one a full period after it). It never catches up with a burst of short periods: that would command
    the robot faster than its rate.

    **What it measures.**

    - ``info["step_duration_s"]``: the wall time from the start of the previous step's wrapped ``step`` (for
      the first step of an episode, from the end of ``reset()``) to the start of this one's. It is the time
      between the two observations of the transition this step reports, as the robot lives it, and the time
      the previous action was held: ``period_s`` while the schedule is kept, more after an overrun.
    - ``overruns``: missed deadlines, each counted once and as soon as it is known: when a step returns after
      the next deadline (its own work took longer than its period), or else when ``step()`` is called after
      its deadline (the work between the steps did). Not reset by ``reset()``.
    - ``durations``: a :class:`PeriodStats` of every ``step_duration_s`` since construction (mean, ``std`` as
      the jitter, largest deviation from ``period_s``), in constant memory.

    **Waiting precisely.** ``time.sleep`` wakes late by the OS's timer granularity and scheduling: here
    (Linux) typically 50–300 µs, on Windows up to a millisecond or more. So the wait sleeps until ``spin_s``
    before the deadline and spins on the clock for the rest: a step starts within microseconds of its
    deadline, for the CPU time of ``spin_s`` per period (2.5 % of a core at 1 ms in 40 ms). Raise ``spin_s``
    on a loaded or Windows machine; ``spin_s=0`` only sleeps.

    :param env: the env to pace (a robot; any gymnasium env)
    :param period_s: the control period in seconds, > 0 (the simulated robot's is 0.04: 25 Hz)
    :param spin_s: the last stretch of each wait spent spinning instead of sleeping, in seconds, ≥ 0
    :param clock: the clock, in seconds (``time.perf_counter``: monotonic, the finest there is); tests give a fake
    :param sleep: how to sleep a number of seconds (``time.sleep``); tests give a fake that advances their clock
    :raises ValueError: if ``period_s`` is not a positive finite number or ``spin_s`` a finite one ≥ 0
    """

    def __init__(
        self,
        env: gym.Env,
        period_s: float,
        spin_s: float = 0.001,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        # the clock and the sleep are not recorded: an env re-created from its spec runs on the real ones
        gym.utils.RecordConstructorArgs.__init__(self, period_s=period_s, spin_s=spin_s)
        gym.Wrapper.__init__(self, env)
        if not _is_seconds(period_s) or period_s <= 0:
            raise ValueError(
                f"ControlPeriod: period_s={period_s!r} must be a positive, finite number of seconds (0.04 is 25 Hz)."
            )
        if not _is_seconds(spin_s) or spin_s < 0:
            raise ValueError(
                f"ControlPeriod: spin_s={spin_s!r} must be a finite number of seconds ≥ 0 (0: only sleep)."
            )
        self.period_s = float(period_s)
        self.spin_s = float(spin_s)
        self.overruns = 0
        self.durations = PeriodStats(self.period_s)
        self._clock, self._sleep = clock, sleep
        self._deadline: float | None = None  # when the next step is due; None until the first reset
        self._last_start = 0.0  # when the previous step started (or the reset ended)
        self._overrun_counted = False  # the next step's deadline is already known missed, and counted

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        result = self.env.reset(**kwargs)
        self._last_start = self._clock()  # the schedule starts now: the reset's own time is not a period
        self._deadline = self._last_start + self.period_s
        self._overrun_counted = False
        return result

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._deadline is None:
            raise gym.error.ResetNeeded("ControlPeriod: call reset() before step(); it starts the schedule.")
        self._wait_for_deadline()
        start = self._clock()
        observation, reward, terminated, truncated, info = self.env.step(action)
        duration = start - self._last_start
        self._last_start = start
        self._deadline += self.period_s
        if self._clock() > self._deadline:  # this step's own work ran past the next deadline: known now
            self.overruns += 1
            self._overrun_counted = True
        self.durations.add(duration)
        info["step_duration_s"] = duration
        return observation, reward, terminated, truncated, info

    def _wait_for_deadline(self) -> None:
        """Return at the step's deadline; if it has passed, count the overrun (once) and re-anchor there."""
        assert self._deadline is not None
        deadline = self._deadline
        now = self._clock()
        if now > deadline:
            if not self._overrun_counted:
                self.overruns += 1
            self._deadline = now  # re-anchor: the following deadlines count from this late start
        while now < deadline:
            remaining = deadline - now
            if remaining > self.spin_s:
                self._sleep(remaining - self.spin_s)  # leaves spin_s for the OS's late wake-up
            now = self._clock()  # within spin_s of the deadline this loop spins
        self._overrun_counted = False


def _is_seconds(value: Any) -> bool:
    """Whether ``value`` is a finite real number (a bool is not a duration)."""
    return (
        isinstance(value, int | float | np.integer | np.floating)
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


class SpeedSeparation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Speed and separation monitoring for a robot of your own that takes velocity commands: each ``Box``
    command ``(vx, vy, omega)`` has its speed toward every obstacle limited so that the robot can always brake
    to the hard-touch speed before it touches it, by the rule the simulated robot's ``speed_separation`` option
    applies (:mod:`sb3_pwcq_envs.safety`, the same code).

    The env reports what the rule reads in ``info["separation"]``, after ``reset()`` and every step, from its
    own sensors:

    - ``velocity``: the robot's body-frame ``(vx, vy, omega)`` now (m/s, rad/s; x ahead, y to the left);
    - ``obstacles``: one ``(ux, uy, gap_m)`` or ``(ux, uy, gap_m, touch_m_s)`` per obstacle, the unit vector
      toward it in the body frame, the free gap, bumper to obstacle (m), and the closing speed a touch of it may
      have (without it, the rule's hard-touch speed; 0.0 for a wall: brake to a standstill before it); the rule
      takes the camera's distance error off each gap;
    - ``goal`` (optional): where the task ends before a contact with one of the obstacles, as
      :func:`sb3_pwcq_envs.safety.facing_rate` describes (the simulated robot's: the ball within ±15° and
      50 cm).

    The command the env gets is the limited one; ``info["exposure"]["command_limited"]`` (or, without
    exposure keys, ``info["command_limited"]``) is the speed in m/s the layer took off
    (:func:`sb3_pwcq_envs.safety.speed_taken`).

    :param env: a gymnasium env with a ``Box(-1, 1, (3,))`` action of body-frame velocity fractions
    :param max_speed_m_s: the translation speed of a command 1.0 (the simulated robot's: 1.8)
    :param max_rotation_rad_s: the rotation rate of a command 1.0 (the simulated robot's: 0.94)
    :param radius_m: the robot's radius (a turn the layer changed counts at its rim in ``command_limited``)
    :param rule: the rule's numbers, a :class:`sb3_pwcq_envs.safety.SeparationRule` (default: the simulated
        robot's hard-touch speed, braking and 40 ms, the first version); the second version, the reach, with
        ``reach_m_s2`` your robot's acceleration limit (``SeparationRule(reach_m_s2=3.0)`` is the simulated
        robot's ``speed_separation="reach"``), and the third, the fallback, with ``fallback=True`` too (the
        simulated robot's ``speed_separation="fallback"``; it acts only where the env reports a ``goal``)
    :raises ValueError: if the action space is not such a ``Box``
    """

    def __init__(
        self, env: gym.Env, max_speed_m_s: float, max_rotation_rad_s: float, radius_m: float = 0.25, rule: Any = None
    ) -> None:
        from sb3_pwcq_envs.safety import SeparationRule

        gym.utils.RecordConstructorArgs.__init__(
            self, max_speed_m_s=max_speed_m_s, max_rotation_rad_s=max_rotation_rad_s
        )
        gym.Wrapper.__init__(self, env)
        space = env.action_space
        if not isinstance(space, spaces.Box) or space.shape != (3,):
            raise ValueError(
                f"SpeedSeparation limits velocity commands, a Box of shape (3,) (vx, vy, omega); the env's action "
                f"space is {space}."
            )
        if not (max_speed_m_s > 0 and max_rotation_rad_s > 0):
            raise ValueError("SpeedSeparation: max_speed_m_s and max_rotation_rad_s must be positive.")
        self.scale = np.array([max_speed_m_s, max_speed_m_s, max_rotation_rad_s])
        self.rule = rule if rule is not None else SeparationRule()
        self.radius_m = radius_m
        self._state: dict[str, Any] | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self._state = self._separation(info)
        return observation, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise RuntimeError("SpeedSeparation: reset() the env before the first step.")
        sent, taken = self.let_through(action, self._state)
        observation, reward, terminated, truncated, info = self.env.step(sent)
        self._state = self._separation(info)
        (info["exposure"] if isinstance(info.get("exposure"), dict) else info)["command_limited"] = taken
        return observation, reward, terminated, truncated, info

    def let_through(self, action: Any, state: dict[str, Any]) -> tuple[Any, float]:
        """What the layer sends for ``action`` in ``state`` (an ``info["separation"]``), and the speed it took off."""
        from sb3_pwcq_envs.safety import limit_command, speed_taken

        command = np.asarray(action, dtype=np.float64) * self.scale
        limited = np.array(limit_command((command[0], command[1], command[2]), state, self.rule))
        if np.array_equal(limited, command):
            return action, 0.0
        return limited / self.scale, speed_taken(command, limited, self.radius_m)  # float64: the env rounds it

    @staticmethod
    def _separation(info: dict[str, Any]) -> dict[str, Any]:
        state = info.get("separation")
        if not isinstance(state, dict) or "velocity" not in state or "obstacles" not in state:
            raise ValueError(
                "SpeedSeparation needs the env's info['separation'] with 'velocity' and 'obstacles' after reset() "
                "and every step (see its docstring)."
            )
        return state
