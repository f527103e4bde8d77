"""Demonstrations: record an expert once, save it without pickle, replay it into any algorithm.

A recording is raw per-step transitions in the env's own formats — observation, action, reward, next
observation, terminated, truncated — in episode order, so every algorithm (per-step or piecewise-constant,
any grid) can replay the same data, as the paper did.

File format (``.npz``, read with ``allow_pickle=False``): the arrays ``observations``, ``actions``,
``rewards`` (float64), ``next_observations``, ``terminated``, ``truncated`` (bool), all with the same first
dimension, and ``meta``, a JSON string: ``{"format": "sb3-pwcq-demonstrations", "version": 1,
"observation_space": ..., "action_space": ..., "env_id": ...}`` with the spaces described as plain JSON.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_pwcq.extras import require_extra
from sb3_pwcq.grid import gym_action
from sb3_pwcq.npz_files import read_field, read_meta

FORMAT_NAME, FORMAT_VERSION = "sb3-pwcq-demonstrations", 1
ARRAY_FIELDS = ("observations", "actions", "rewards", "next_observations", "terminated", "truncated")


class DemonstrationFormatError(ValueError):
    """A demonstrations file is not ours, or is damaged."""


class Expert(Protocol):
    """Anything with SB3's ``predict()``: the reference controllers, an SB3 model, an sb3-pwcq model."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True): ...


def space_to_json(space: spaces.Space) -> dict[str, Any]:
    """A plain-JSON description of a Discrete, MultiDiscrete or Box space."""
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "start": np.asarray(space.start).tolist()}
    if isinstance(space, spaces.Box):
        return {"type": "Box", "low": space.low.tolist(), "high": space.high.tolist(), "dtype": str(space.dtype)}
    raise TypeError(f"Demonstrations support Discrete, MultiDiscrete and Box spaces, not {space}.")


def space_from_json(data: Any) -> spaces.Space:
    """Inverse of :func:`space_to_json`."""
    try:
        kind = data.get("type")
        if kind == "Discrete":
            return spaces.Discrete(data["n"], start=data["start"])
        if kind == "MultiDiscrete":
            return spaces.MultiDiscrete(data["nvec"], start=data["start"])
        if kind == "Box":
            dtype = np.dtype(data["dtype"])
            return spaces.Box(np.array(data["low"], dtype=dtype), np.array(data["high"], dtype=dtype), dtype=dtype)
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise DemonstrationFormatError(f"Damaged space description {data!r:.120} ({error!r}).") from error
    raise DemonstrationFormatError(f"Unknown space description {data!r:.120}.")


@dataclass
class Demonstrations:
    """A recording of per-step transitions, in episode order.

    :param observation_space: the env's observation space
    :param action_space: the env's action space
    :param observations: observation before each step, shape ``(n, *obs_shape)``
    :param actions: action taken, in the env's format, shape ``(n, *action_shape)``
    :param rewards: reward of each step, shape ``(n,)``
    :param next_observations: observation after each step (the real last one at an episode's end)
    :param terminated: whether the step ended the episode in a terminal state
    :param truncated: whether the step ended the episode by a time limit
    :param env_id: the env's registered id, if known
    """

    observation_space: spaces.Space
    action_space: spaces.Space
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_observations: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    env_id: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.rewards = np.asarray(self.rewards, dtype=np.float64)
        self.terminated = np.asarray(self.terminated, dtype=bool)
        self.truncated = np.asarray(self.truncated, dtype=bool)
        self._check()

    def __len__(self) -> int:
        return len(self.rewards)

    @property
    def n_episodes(self) -> int:
        """Number of complete episodes (an unfinished last one is not counted)."""
        return int(np.count_nonzero(self.terminated | self.truncated))

    def episodes(self) -> Iterator[slice]:
        """The slice of each episode (the last one may be unfinished)."""
        ends = np.flatnonzero(self.terminated | self.truncated) + 1
        start = 0
        for end in [*ends.tolist(), len(self)]:
            if end > start:
                yield slice(start, end)
            start = end

    def _check(self) -> None:
        if self.rewards.ndim != 1:
            raise DemonstrationFormatError(f"Field 'rewards' has shape {self.rewards.shape}, expected (n,).")
        n = len(self.rewards)
        obs_shape, action_shape = self.observation_space.shape, self.action_space.shape
        expected = {
            "observations": (n, *obs_shape),
            "next_observations": (n, *obs_shape),
            "actions": (n, *action_shape),
            "rewards": (n,),
            "terminated": (n,),
            "truncated": (n,),
        }
        for name, shape in expected.items():
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.shape != shape:
                got = getattr(value, "shape", type(value).__name__)
                raise DemonstrationFormatError(f"Field '{name}' has shape {got}, expected {shape}.")
        for name in ("observations", "next_observations", "actions"):
            kind = getattr(self, name).dtype.kind
            if kind not in "iuf":
                raise DemonstrationFormatError(f"Field '{name}' has dtype {getattr(self, name).dtype}, not numeric.")
        if not np.isfinite(self.rewards).all():
            raise DemonstrationFormatError("Field 'rewards' contains NaN or infinity.")
        for name, space in (
            ("observations", self.observation_space),
            ("next_observations", self.observation_space),
            ("actions", self.action_space),
        ):
            problem = _outside(getattr(self, name), space)
            if problem:
                raise DemonstrationFormatError(f"Field '{name}' {problem} for {space}.")

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the recording as ``.npz`` (no pickle); returns the path written."""
        path = Path(path)
        meta = {
            **self.meta,
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "observation_space": space_to_json(self.observation_space),
            "action_space": space_to_json(self.action_space),
            "env_id": self.env_id,
        }
        arrays = {name: getattr(self, name) for name in ARRAY_FIELDS}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        """Read a recording written by :meth:`save`; raise :class:`DemonstrationFormatError` if it is not."""
        try:
            archive = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise DemonstrationFormatError(f"{path} is not a readable .npz file: {error}") from error
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise DemonstrationFormatError(f"{path} holds a single array, not an sb3-pwcq recording (.npz).")
        with archive:
            missing = [name for name in ("meta", *ARRAY_FIELDS) if name not in archive.files]
            if missing:
                raise DemonstrationFormatError(f"{path} lacks the field(s) {missing}; is it an sb3-pwcq recording?")
            meta = _read_meta(_read_array(archive, "meta", path), path)
            arrays = {name: _read_array(archive, name, path) for name in ARRAY_FIELDS}
        for name in ("terminated", "truncated"):
            if arrays[name].dtype != bool:
                raise DemonstrationFormatError(f"Field '{name}' has dtype {arrays[name].dtype}, expected bool.")
        if arrays["rewards"].dtype.kind != "f":
            raise DemonstrationFormatError(f"Field 'rewards' has dtype {arrays['rewards'].dtype}, expected float.")
        return cls(
            observation_space=space_from_json(meta.pop("observation_space", None)),
            action_space=space_from_json(meta.pop("action_space", None)),
            env_id=meta.pop("env_id", None),
            meta={k: v for k, v in meta.items() if k not in ("format", "version")},
            **arrays,
        )

    # ------------------------------------------------------------------ Minari
    def to_minari(self, dataset_id: str, **metadata: Any) -> Any:
        """Export as a Minari dataset (``pip install sb3-pwcq[minari]``); returns the ``MinariDataset``."""
        require_extra("minari", "Demonstrations.to_minari")
        import minari
        from minari.data_collector import EpisodeBuffer

        buffers = []
        for index, episode in enumerate(self.episodes()):
            observations = np.concatenate([self.observations[episode], self.next_observations[episode][-1:]])
            buffers.append(
                EpisodeBuffer(
                    id=index,
                    observations=list(observations),
                    actions=list(self.actions[episode]),
                    rewards=self.rewards[episode].tolist(),
                    terminations=self.terminated[episode].tolist(),
                    truncations=self.truncated[episode].tolist(),
                )
            )
        return minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=self.env_id,
            observation_space=self.observation_space,
            action_space=self.action_space,
            algorithm_name=metadata.pop("algorithm_name", "sb3-pwcq demonstrations"),
            description=metadata.pop("description", f"{self.n_episodes} episodes recorded with sb3-pwcq"),
            **metadata,
        )

    @classmethod
    def from_minari(cls, dataset: Any) -> Demonstrations:
        """Import a Minari dataset (a ``MinariDataset`` or its id) recorded on Discrete/MultiDiscrete/Box spaces."""
        require_extra("minari", "Demonstrations.from_minari")
        import minari

        if isinstance(dataset, str):
            dataset = minari.load_dataset(dataset)
        episodes = (
            (e.observations, e.actions, e.rewards, e.terminations, e.truncations) for e in dataset.iterate_episodes()
        )
        env_spec = dataset.spec.env_spec
        env_id = env_spec.id if env_spec is not None else None
        return cls._from_episodes(episodes, dataset.observation_space, dataset.action_space, env_id)

    @classmethod
    def from_trajectories(
        cls, trajectories: Iterable[Any], observation_space: spaces.Space, action_space: spaces.Space
    ) -> Demonstrations:
        """Import trajectories shaped as the ``imitation`` library's ``TrajectoryWithRew`` (duck-typed):
        ``obs`` with T + 1 rows, ``acts`` and ``rews`` with T, and ``terminal`` (did the last step end the
        episode in a terminal state; if not, it was cut). Objects with those attributes or dicts with those keys.
        """

        def field_of(trajectory: Any, name: str) -> Any:
            value = trajectory.get(name) if isinstance(trajectory, Mapping) else getattr(trajectory, name, None)
            if value is None:
                raise DemonstrationFormatError(f"A trajectory has no '{name}'; expected obs, acts, rews, terminal.")
            return value

        def episode(trajectory: Any) -> tuple:
            n = len(field_of(trajectory, "acts"))
            ends = np.zeros(n, dtype=bool)
            ends[-1:] = True
            terminal = bool(field_of(trajectory, "terminal"))
            flags = (ends, np.zeros(n, dtype=bool)) if terminal else (np.zeros(n, dtype=bool), ends)
            return (field_of(trajectory, "obs"), field_of(trajectory, "acts"), field_of(trajectory, "rews"), *flags)

        return cls._from_episodes(map(episode, trajectories), observation_space, action_space, None)

    @classmethod
    def _from_episodes(
        cls, episodes: Iterable[tuple], observation_space: spaces.Space, action_space: spaces.Space, env_id: str | None
    ) -> Demonstrations:
        """Build a recording from episodes ``(observations with T + 1 rows, actions, rewards, terminations,
        truncations)``."""
        parts: dict[str, list[np.ndarray]] = {name: [] for name in ARRAY_FIELDS}
        for observations, actions, rewards, terminations, truncations in episodes:
            observations = np.asarray(observations)
            if len(observations) != len(actions) + 1:
                raise DemonstrationFormatError(
                    f"An episode has {len(observations)} observations for {len(actions)} actions; expected one more "
                    "observation than actions (the last one after the last step)."
                )
            parts["observations"].append(observations[:-1])
            parts["next_observations"].append(observations[1:])
            parts["actions"].append(np.asarray(actions))
            parts["rewards"].append(np.asarray(rewards, dtype=np.float64))
            terminated = np.asarray(terminations, dtype=bool)
            truncated = np.asarray(truncations, dtype=bool).copy()
            if len(truncated) and not (terminated[-1] or truncated[-1]):
                truncated[-1] = True  # an episode that ends unflagged was cut: never replay across it
            parts["terminated"].append(terminated)
            parts["truncated"].append(truncated)
        if not parts["rewards"]:
            raise DemonstrationFormatError("No episodes to import.")
        return cls(
            observation_space=observation_space,
            action_space=action_space,
            env_id=env_id,
            **{name: np.concatenate(values) for name, values in parts.items()},
        )

    # ------------------------------------------------------------------ statistics
    def best_return(self, gamma: float) -> float:
        """The largest discounted return ``Σ γ^t r_t`` of an episode, from its first step."""
        best = -np.inf
        for episode in self.episodes():
            rewards = self.rewards[episode]
            best = max(best, float(np.dot(gamma ** np.arange(len(rewards)), rewards)))
        return best


#: what ``demonstrations=`` of the algorithms accepts
DemonstrationSource = Demonstrations | str | Path | Sequence[Any] | Any


def as_demonstrations(
    source: DemonstrationSource, observation_space: spaces.Space, action_space: spaces.Space
) -> Demonstrations:
    """A recording from what a user has: a :class:`Demonstrations`; a path to our ``.npz``; a Minari dataset
    or its id; or a sequence of ``imitation``-style trajectories (for the given spaces)."""
    if isinstance(source, Demonstrations):
        return source
    if isinstance(source, str | Path):
        if Path(source).suffix == ".npz" or Path(source).exists():
            return Demonstrations.load(source)
        return Demonstrations.from_minari(str(source))
    if hasattr(source, "iterate_episodes"):  # a MinariDataset
        return Demonstrations.from_minari(source)
    if isinstance(source, Sequence):
        return Demonstrations.from_trajectories(source, observation_space, action_space)
    raise TypeError(
        f"demonstrations={type(source).__name__}: pass a Demonstrations, a path to its .npz, a Minari dataset "
        "(or its id), or a sequence of trajectories with obs, acts, rews and terminal."
    )


def _outside(values: np.ndarray, space: spaces.Space) -> str | None:
    """Why ``values`` (one row per step) do not fit ``space``, or None. Box values may lie beyond the bounds
    (the grid files them into the outer cells, as at run time) but must be finite."""
    if isinstance(space, spaces.Box):
        return None if np.isfinite(values).all() else "contains NaN or infinity"
    if not np.array_equal(values, np.round(values)):
        return "has non-integral values"
    nvec = space.n if isinstance(space, spaces.Discrete) else space.nvec
    low = np.asarray(space.start)
    if np.any(values < low) or np.any(values >= low + nvec):
        return "has values outside the space"
    return None


def _read_array(archive: Any, name: str, path: str | Path) -> np.ndarray:
    return read_field(archive, name, path, DemonstrationFormatError)


def _read_meta(raw: np.ndarray, path: str | Path) -> dict[str, Any]:
    return read_meta(raw, path, FORMAT_NAME, FORMAT_VERSION, "an sb3-pwcq recording", DemonstrationFormatError)


class Recorder:
    """Records a teacher's episodes from a loop of your own (a joystick, a script, a controller on the robot),
    one call per step, into the :class:`Demonstrations` that ``train --demos`` takes::

        recorder = Recorder(env)                      # or Recorder(observation_space, action_space, env_id)
        observation, _ = env.reset()
        while recorder.n_episodes < 60:
            action = command_to_action(read_joystick())   # the action in the env's own format
            next_observation, reward, terminated, truncated, _ = env.step(action)
            recorder.step(observation, action, reward, next_observation, terminated, truncated)
            observation = env.reset()[0] if terminated or truncated else next_observation
        recorder.demonstrations().save("teacher.npz")

    :param env_or_space: the env (its spaces and id are taken), or its observation space
    :param action_space: the env's action space (with a space as the first argument)
    :param env_id: the env's registered id, if known
    """

    def __init__(
        self, env_or_space: gym.Env | spaces.Space, action_space: spaces.Space | None = None, env_id: str | None = None
    ) -> None:
        if isinstance(env_or_space, gym.Env):
            spec = env_or_space.spec
            env_id = env_id or (spec.id if spec is not None else None)
            env_or_space, action_space = env_or_space.observation_space, env_or_space.action_space
        if action_space is None:
            raise TypeError("Recorder(observation_space, action_space): give the action space, or the env.")
        self.observation_space, self.action_space, self.env_id = env_or_space, action_space, env_id
        self._columns: dict[str, list] = {name: [] for name in ARRAY_FIELDS}
        self._complete = 0  # steps of the complete episodes

    @property
    def n_episodes(self) -> int:
        """Complete episodes recorded."""
        return int(sum(self._columns["terminated"][i] or self._columns["truncated"][i] for i in range(self._complete)))

    def step(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool, truncated: bool
    ) -> None:
        """One step: what was observed, the action sent (in the env's format), what came of it.

        :raises ValueError: if the action is not in the env's action space
        """
        action = gym_action(action)
        if not self.action_space.contains(np.asarray(action, dtype=self.action_space.dtype)):
            raise ValueError(f"Recorder: action {action!r} is not in the action space {self.action_space}.")
        self._add(observation, action, reward, next_observation, terminated, truncated)

    def _add(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool, truncated: bool
    ) -> None:
        values = (observation, action, float(reward), next_observation, bool(terminated), bool(truncated))
        for name, value in zip(ARRAY_FIELDS, values, strict=True):
            self._columns[name].append(value)
        if terminated or truncated:
            self._complete = len(self._columns["rewards"])

    def demonstrations(self, complete_only: bool = True) -> Demonstrations:
        """What was recorded: the complete episodes (``complete_only``), or every step."""
        n = self._complete if complete_only else len(self._columns["rewards"])
        empty = {"observations": self.observation_space, "next_observations": self.observation_space}
        arrays = {}
        for name, values in self._columns.items():
            if values[:n]:
                arrays[name] = np.asarray(values[:n])
            elif name in empty:
                arrays[name] = np.zeros((0, *empty[name].shape), dtype=empty[name].dtype)
            else:
                shape = self.action_space.shape if name == "actions" else ()
                arrays[name] = np.zeros((0, *shape), dtype=self.action_space.dtype if name == "actions" else float)
        return Demonstrations(self.observation_space, self.action_space, env_id=self.env_id, **arrays)


class RecordingInterrupted(KeyboardInterrupt):
    """Ctrl-C while recording: the robot was sent its zero command; :attr:`demonstrations` holds the complete
    episodes recorded before it."""

    def __init__(self, reason: str, demonstrations: Demonstrations) -> None:
        super().__init__(reason)
        self.demonstrations = demonstrations


def collect_demonstrations(
    env: gym.Env,
    expert: Expert,
    n_episodes: int,
    seed: int | None = None,
    reset_options: dict[str, Any] | None = None,
    deterministic: bool = True,
) -> Demonstrations:
    """Let ``expert`` drive ``env`` for ``n_episodes`` and record every transition (:class:`Recorder`).

    :param env: a gymnasium env (not a VecEnv); its time limit ends episodes as usual
    :param expert: anything with SB3's ``predict()``
    :param n_episodes: number of episodes to record
    :param seed: seeds the first ``reset`` (later resets continue the env's random stream)
    :param reset_options: passed to every ``reset``, e.g. ``{"ball_within_cm": 400}`` for the robot
    :param deterministic: passed to ``expert.predict``
    :raises RecordingInterrupted: on Ctrl-C, after the env's ``stop_motion()`` (if it has one), with the
        episodes recorded so far
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes} must be at least 1.")
    if not isinstance(env, gym.Env):
        raise TypeError(f"collect_demonstrations needs a gymnasium env, not {type(env).__name__} (use one env).")
    recorder = Recorder(env)
    try:
        for episode in range(n_episodes):
            observation, _ = env.reset(seed=seed if episode == 0 else None, options=reset_options)
            done = False
            while not done:
                action, _ = expert.predict(observation, deterministic=deterministic)
                next_observation, reward, terminated, truncated, _ = env.step(gym_action(action))
                recorder._add(observation, gym_action(action), reward, next_observation, terminated, truncated)
                observation, done = next_observation, terminated or truncated
    except KeyboardInterrupt as interrupt:
        with contextlib.suppress(AttributeError):
            env.get_wrapper_attr("stop_motion")()  # the robot stands, whatever the step in progress sent
        raise RecordingInterrupted(str(interrupt) or "SIGINT", recorder.demonstrations()) from None
    return recorder.demonstrations()
