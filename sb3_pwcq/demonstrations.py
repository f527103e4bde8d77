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

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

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
        import minari

        if isinstance(dataset, str):
            dataset = minari.load_dataset(dataset)
        parts: dict[str, list[np.ndarray]] = {name: [] for name in ARRAY_FIELDS}
        for episode in dataset.iterate_episodes():
            observations = np.asarray(episode.observations)
            parts["observations"].append(observations[:-1])
            parts["next_observations"].append(observations[1:])
            parts["actions"].append(np.asarray(episode.actions))
            parts["rewards"].append(np.asarray(episode.rewards, dtype=np.float64))
            terminated = np.asarray(episode.terminations, dtype=bool)
            truncated = np.asarray(episode.truncations, dtype=bool).copy()
            if len(truncated) and not (terminated[-1] or truncated[-1]):
                truncated[-1] = True  # an episode that ends unflagged was cut: never replay across it
            parts["terminated"].append(terminated)
            parts["truncated"].append(truncated)
        env_spec = dataset.spec.env_spec
        return cls(
            observation_space=dataset.observation_space,
            action_space=dataset.action_space,
            env_id=env_spec.id if env_spec is not None else None,
            **{name: np.concatenate(values) for name, values in parts.items()},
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
    try:
        return archive[name]
    except ValueError as error:  # object arrays: they would need pickle, which we never load
        raise DemonstrationFormatError(f"{path}: field '{name}' cannot be read without pickle ({error}).") from error


def _read_meta(raw: np.ndarray, path: str | Path) -> dict[str, Any]:
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as error:
        raise DemonstrationFormatError(f"{path}: the 'meta' field is not JSON ({error}).") from error
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise DemonstrationFormatError(f"{path} is not an sb3-pwcq recording (format {meta!r:.80}).")
    if meta.get("version") != FORMAT_VERSION:
        raise DemonstrationFormatError(f"{path} has format version {meta.get('version')}, expected {FORMAT_VERSION}.")
    return meta


def collect_demonstrations(
    env: gym.Env,
    expert: Expert,
    n_episodes: int,
    seed: int | None = None,
    reset_options: dict[str, Any] | None = None,
    deterministic: bool = True,
) -> Demonstrations:
    """Let ``expert`` drive ``env`` for ``n_episodes`` and record every transition.

    :param env: a gymnasium env (not a VecEnv); its time limit ends episodes as usual
    :param expert: anything with SB3's ``predict()``
    :param n_episodes: number of episodes to record
    :param seed: seeds the first ``reset`` (later resets continue the env's random stream)
    :param reset_options: passed to every ``reset``, e.g. ``{"ball_within_cm": 400}`` for the robot
    :param deterministic: passed to ``expert.predict``
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes} must be at least 1.")
    if not isinstance(env, gym.Env):
        raise TypeError(f"collect_demonstrations needs a gymnasium env, not {type(env).__name__} (use one env).")
    columns: dict[str, list] = {name: [] for name in ARRAY_FIELDS}
    for episode in range(n_episodes):
        observation, _ = env.reset(seed=seed if episode == 0 else None, options=reset_options)
        done = False
        while not done:
            action, _ = expert.predict(observation, deterministic=deterministic)
            next_observation, reward, terminated, truncated, _ = env.step(action)
            for name, value in zip(
                ARRAY_FIELDS, (observation, action, reward, next_observation, terminated, truncated), strict=True
            ):
                columns[name].append(value)
            observation, done = next_observation, terminated or truncated
    spec = env.spec
    return Demonstrations(
        observation_space=env.observation_space,
        action_space=env.action_space,
        env_id=spec.id if spec is not None else None,
        **{name: np.asarray(values) for name, values in columns.items()},
    )
