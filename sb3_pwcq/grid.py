"""The two index maps a tabular learner needs: observation → state cell, and action index ↔ env action.

State cells
    ``Discrete(n)`` observations are their own cells. ``MultiDiscrete(nvec)`` observations are raveled
    in C order over ``nvec``, ``MultiBinary`` ones over their bits (``2 ** n`` cells). ``Box`` observations go
    through a per-dimension discretizer: each entry of ``bins`` is either an int ``k`` (``k`` equal cells between
    that dimension's finite bounds) or a strictly increasing list of ``k + 1`` edges (``k`` cells,
    ``[e_0, e_1), [e_1, e_2), ... [e_{k-1}, e_k]``).
    Values below the first edge fall in the first cell and values above the last edge in the last cell
    (a sensor that reads past its range still lands in the outermost cell). The cell index of an
    observation is the C-order ravel of its per-dimension cell indices (``np.ravel_multi_index``).
    A NaN or infinite Box observation raises ``ValueError``: a sensor fault is never filed into a cell.
    The arithmetic is :mod:`sb3_pwcq.cells` (numpy alone), which an exported policy (:mod:`sb3_pwcq.deploy`)
    shares.

Actions
    ``Discrete(n)`` actions are their own index; ``MultiDiscrete(nvec)`` actions (one entry per actuator)
    are raveled in C order over ``nvec``, 1-D ``MultiBinary(n)`` ones as ``MultiDiscrete([2] * n)``.
    ``ActionCodec`` converts table indices to the env's own format.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_pwcq.cells import BOX, INDEX, MULTI_INDEX, CellMap

BinsSpec = Sequence[int | Sequence[float]]
#: action spaces up to this size keep one precomputed env action per table index
MAX_CACHED_ACTIONS = 1 << 16


def gym_action(action: Any) -> Any:
    """A predicted action as a plain gymnasium env's ``step`` takes it. ``predict`` returns, as SB3's policies do, a
    0-d array for a ``Discrete`` space; toy-text envs (FrozenLake, Taxi) look it up in a dict, so it goes as an int."""
    return action.item() if isinstance(action, np.ndarray) and action.ndim == 0 else action


class UnsupportedSpaceError(TypeError, AssertionError):
    """A space the table cannot hold. Both a ``TypeError`` and, as SB3's algorithms raise for a space they do not
    support (``assert isinstance(action_space, supported_action_spaces)``), an ``AssertionError``."""


def _unsupported(kind: str, space: spaces.Space, what_to_do: str) -> UnsupportedSpaceError:
    return UnsupportedSpaceError(f"Unsupported {kind} space {space}: {what_to_do}")


class StateGrid:
    """Maps a batch of observations to integer state cells.

    :param observation_space: the env's observation space (``Discrete``, ``MultiDiscrete`` or ``Box``)
    :param bins: for a ``Box`` space, one entry per dimension: an int (uniform cells over the dimension's
        finite bounds) or a strictly increasing list of edges. Must be ``None`` for discrete spaces.
    """

    def __init__(self, observation_space: spaces.Space, bins: BinsSpec | None = None) -> None:
        self.observation_space = observation_space
        self.edges: list[np.ndarray] = []
        self._row_shape: tuple[int, ...] | None = None  # a Box's: one observation of a batch
        self._pair_grid: tuple[list[float], list[float], int] | None = None  # a 2-D Box's inner edges, 2nd size
        if isinstance(observation_space, spaces.Discrete):
            self._reject_bins(bins, observation_space)
            self.shape: tuple[int, ...] = (int(observation_space.n),)
            self.cell_map = CellMap(INDEX, self.shape, offset=observation_space.start)
        elif isinstance(observation_space, spaces.MultiDiscrete):
            self._reject_bins(bins, observation_space)
            if observation_space.nvec.ndim != 1:
                raise _unsupported("observation", observation_space, "only 1-D MultiDiscrete is supported.")
            self.shape = tuple(int(n) for n in observation_space.nvec)
            self.cell_map = CellMap(MULTI_INDEX, self.shape, offset=observation_space.start)
        elif isinstance(observation_space, spaces.MultiBinary):  # one 0/1 entry per bit, any shape, C order
            self._reject_bins(bins, observation_space)
            self.shape = (2,) * int(np.prod(observation_space.shape))
            self.cell_map = CellMap(MULTI_INDEX, self.shape, offset=np.zeros(len(self.shape), dtype=np.int64))
        elif isinstance(observation_space, spaces.Box):
            self.edges = _box_edges(observation_space, bins)
            self.shape = tuple(len(e) - 1 for e in self.edges)
            self.cell_map = CellMap(BOX, self.shape, edges=self.edges)
            # the inner edges (the outer ones clip) as lists, for the per-step path's bisections
            self._inner_edge_lists = [e.tolist() for e in self.cell_map.inner_edges]
            self._row_shape = observation_space.shape
            if len(self.shape) == 2:  # the robot's (distance, angle): its per-step lookup, unrolled
                self._pair_grid = (*self._inner_edge_lists, self.shape[1])
        else:
            raise _unsupported(
                "observation",
                observation_space,
                "use Discrete, MultiDiscrete, MultiBinary or a Box with policy_kwargs=dict(bins=...); "
                "flatten Dict/Tuple observations first (gymnasium.wrappers.FlattenObservation).",
            )
        self.n_states = int(np.prod(self.shape))
        # Discrete(n) starting at 0: the observation is its own cell (the learner's fast path).
        self.is_identity = isinstance(observation_space, spaces.Discrete) and int(observation_space.start) == 0

    @staticmethod
    def _reject_bins(bins: BinsSpec | None, space: spaces.Space) -> None:
        if bins is not None:
            raise ValueError(f"bins={bins!r} was given but the observation space {space} is already discrete.")

    def cells(self, observations: np.ndarray) -> np.ndarray:
        """Cell index (int64, shape ``(n,)``) of each observation of a batch (:meth:`sb3_pwcq.cells.CellMap.cells`)."""
        return self.cell_map.cells(observations)

    def cell_list(self, observations: np.ndarray) -> list[int]:
        """Cells of a batch as a Python list (what the per-step loop indexes with).

        Same result as :meth:`cells`; for Box grids it bisects plain lists, which for the few observations
        of one env step is several times cheaper than numpy's vectorised calls.
        """
        if self.is_identity:
            return np.asarray(observations, dtype=np.int64).reshape(-1).tolist()
        if not self.edges:
            return self.cells(observations).tolist()
        if type(observations) is np.ndarray and observations.shape[1:] == self._row_shape:
            rows = observations.tolist()  # a VecEnv's batch (the per-step path): no conversion to make
        else:
            rows = np.asarray(observations).reshape(-1, len(self.shape)).tolist()
        if self._pair_grid is not None:
            pair_cell = self._pair_cell
            return [pair_cell(value0, value1) for value0, value1 in rows]
        cells = []
        for row in rows:
            cell = 0
            for value, edges, size in zip(row, self._inner_edge_lists, self.shape, strict=True):
                if not math.isfinite(value):
                    self.cells(np.array([row]))  # raises the NaN/inf error with the whole observation
                cell = cell * size + bisect.bisect_right(edges, value)
            cells.append(cell)
        return cells

    def _pair_cell(self, value0: float, value1: float) -> int:
        """The cell of a 2-D Box observation: two bisections."""
        if not (math.isfinite(value0) and math.isfinite(value1)):
            self.cells(np.array([[value0, value1]]))  # raises the NaN/inf error with the whole observation
        edges0, edges1, size1 = self._pair_grid
        return bisect.bisect_right(edges0, value0) * size1 + bisect.bisect_right(edges1, value1)

    def batch_cell(self, batch: np.ndarray) -> int:
        """``cell_list(batch)[0]`` for a batch of one observation (a one-env VecEnv's, the per-step path)."""
        if self._pair_grid is not None and type(batch) is np.ndarray and batch.shape == (1, 2):
            ((value0, value1),) = batch.tolist()
            return self._pair_cell(value0, value1)
        return self.cell_list(batch)[0]

    def cell(self, observation: np.ndarray | int) -> int:
        """Cell index of a single observation."""
        return int(self.cells(np.asarray(observation)[None])[0])


def _box_edges(space: spaces.Box, bins: BinsSpec | None) -> list[np.ndarray]:
    if len(space.shape) != 1:
        raise _unsupported("observation", space, "only 1-D Box observations can be gridded; flatten it first.")
    if bins is None:
        raise ValueError(
            f"The Box observation space {space} needs a grid: pass policy_kwargs=dict(bins=[...]) with one "
            "entry per dimension (an int for uniform cells, or a list of increasing edges)."
        )
    if isinstance(bins, int | np.integer) or len(bins) != space.shape[0]:
        raise ValueError(f"bins={bins!r} must have one entry per dimension of {space} ({space.shape[0]}).")
    edges = []
    for dim, spec in enumerate(bins):
        if isinstance(spec, int | np.integer):
            low, high = float(space.low[dim]), float(space.high[dim])
            if spec < 1:
                raise ValueError(f"bins[{dim}]={spec}: the number of cells must be at least 1.")
            if not (np.isfinite(low) and np.isfinite(high)):
                raise ValueError(
                    f"bins[{dim}]={spec} asks for uniform cells, but dimension {dim} of {space} has infinite "
                    f"bounds [{low}, {high}]; give explicit edges for it instead."
                )
            edges.append(np.linspace(low, high, int(spec) + 1))
            continue
        edge = np.asarray(spec, dtype=np.float64)
        if edge.ndim != 1 or len(edge) < 2 or not np.isfinite(edge).all() or np.any(np.diff(edge) <= 0):
            raise ValueError(
                f"bins[{dim}]={spec!r} must be an int (number of cells) or a strictly increasing list of at "
                "least 2 finite edges."
            )
        edges.append(edge)
    return edges


class ActionCodec:
    """Table action index ↔ the env's action (``Discrete``, ``MultiDiscrete`` or 1-D ``MultiBinary``).

    :param action_space: the env's action space
    """

    def __init__(self, action_space: spaces.Space) -> None:
        self.action_space = action_space
        if isinstance(action_space, spaces.Discrete):
            self.nvec = np.array([int(action_space.n)], dtype=np.int64)
            self.start = np.array([int(action_space.start)], dtype=np.int64)
            self.multi = False
        elif isinstance(action_space, spaces.MultiDiscrete) and action_space.nvec.ndim == 1:
            self.nvec = action_space.nvec.astype(np.int64)
            self.start = np.asarray(action_space.start, dtype=np.int64)
            self.multi = True
        elif isinstance(action_space, spaces.MultiBinary):
            if not isinstance(action_space.n, int | np.integer):  # SB3's check and message
                raise UnsupportedSpaceError(
                    f"Multi-dimensional MultiBinary({action_space.n}) action space is not supported. "
                    "You can flatten it instead."
                )
            self.nvec = np.full(int(action_space.n), 2, dtype=np.int64)
            self.start = np.zeros(int(action_space.n), dtype=np.int64)
            self.multi = True
        else:
            raise _unsupported(
                "action",
                action_space,
                "use Discrete, 1-D MultiDiscrete or 1-D MultiBinary actions; for a Box action space wrap the env in "
                "gymnasium.wrappers.DiscretizeAction first.",
            )
        self.n_actions = int(np.prod(self.nvec))
        # One row per table index: the per-actuator indices (0-based), precomputed so decoding is a lookup.
        self.actuator_table = np.stack(np.unravel_index(np.arange(self.n_actions), self.nvec), axis=1)
        self._env_table = self.actuator_table + self.start
        #: each index's env action as a one-row batch, copied out by the per-step path (not for huge spaces)
        self._env_rows = (
            None
            if self.n_actions > MAX_CACHED_ACTIONS
            else [
                self._env_table[i : i + 1] if self.multi else self._env_table[i : i + 1, 0]
                for i in range(self.n_actions)
            ]
        )
        self.is_identity = not self.multi and int(self.start[0]) == 0

    def to_env(self, indices: np.ndarray) -> np.ndarray:
        """Env actions for a batch of table indices: shape ``(n,)`` for Discrete, ``(n, k)`` otherwise."""
        rows = self._env_table[indices]
        return rows if self.multi else rows[:, 0]

    def to_env_from_list(self, indices: list[int]) -> np.ndarray:
        """As :meth:`to_env`, from a list of indices (the per-step loop's fast path)."""
        if self.is_identity:
            return np.array(indices, dtype=np.int64)
        if len(indices) == 1 and self._env_rows is not None:  # one env: a copy of its row, not a fancy index
            return self._env_rows[indices[0]].copy()
        return self.to_env(np.array(indices, dtype=np.int64))

    def to_index(self, env_actions: np.ndarray) -> np.ndarray:
        """Table indices for a batch of env actions."""
        actuators = np.asarray(env_actions, dtype=np.int64).reshape(-1, len(self.nvec)) - self.start
        if np.any(actuators < 0) or np.any(actuators >= self.nvec):
            raise ValueError(f"Actions {np.asarray(env_actions).tolist()} lie outside {self.action_space}.")
        return np.ravel_multi_index(actuators.T, self.nvec).astype(np.int64)
