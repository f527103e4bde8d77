"""``TabularPolicy``: the Q-table as an SB3 policy.

The table and the visit counts are torch buffers, so SB3's ``save``/``load``/``get_parameters`` carry them;
the learner works on numpy views of the same memory (``q_values``, ``visits``), so the per-step path never
touches torch and nothing is copied.

Each row's maximum, first maximal action and number of maximal actions are cached (``row_max``,
``row_greedy``, ``row_ties``, in the policy's :class:`RowCache` ``policy.table``) and kept exact by
:meth:`RowCache.write`, so choosing an action and
bootstrapping cost a list lookup instead of a reduction over the row (1296 actions on the robot). A long row
also keeps, once a draw among its tied maxima needs them, its maximal actions in increasing order, so that
draw is an index rather than a scan of the row. All writes go through ``write`` or ``set_q_values``; that is
why ``model.q_table`` is a read-only view.

Ties: while learning, a greedy choice among equal maxima is drawn uniformly from them (with the
algorithm's seeded generator): with a flat start and sparse rewards, always taking the first index would
walk into one corner forever. ``predict(deterministic=True)`` takes the first maximal index, so the same
observation always gives the same action; with ``tie_break="most_visited"`` it takes, among the maximal
actions, the one updated most often (the first of those if several): in a cell where nothing has risen above
the start value, that is the demonstrated action rather than action 0.

Cells without evidence: with ``uninformed_action="demonstrated"`` (a departure from the paper, off by
default), ``predict`` takes, in a cell whose best value is still within ``uninformed_margin`` of the table's
start value (nothing tried there ever rose above the start), the action the demonstrator took most often in
that cell (the first of those if several); with ``uninformed_min_updates=k`` also where the action it would
take rests on fewer than ``k`` updates. Those counts are the ``demo_action_counts`` buffer, filled by
``pretrain`` and saved with the model, so the greedy policy consults nothing but the model. Cells the
demonstrator never visited keep the tie break's choice; learning's own greedy choice is unchanged (its draws
among tied maxima are much of what the learner explores).
"""

from __future__ import annotations

import bisect
from array import array
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import is_vectorized_observation

from sb3_pwcq.grid import ActionCodec, BinsSpec, StateGrid

TIE_BREAKS = ("first", "most_visited")
UNINFORMED_ACTIONS = ("greedy", "demonstrated")
#: rows up to this many actions are scanned in Python when drawing among tied maxima; longer rows keep their
#: maximal actions in an ordered array instead (a draw is then an index, a maximal entry going down a deletion)
SMALL_ROW = 32
#: batches up to this many observations are mapped to cells with the grid's list lookup (same cells, no numpy calls)
SMALL_BATCH = 8


class RowCache:
    """The Q-table's numpy views with each row's maximum, first maximal action and number of maximal actions,
    kept exact by :meth:`write`: what the per-step path reads and writes.

    A plain object rather than part of the policy: an ``nn.Module`` has a ``__getattr__`` hook, which on
    Python 3.11 denies every attribute look-up on it the interpreter's fast path (~100 ns each), and the
    per-step path makes a dozen of them.

    :param n_actions: the table's number of actions
    """

    def __init__(self, n_actions: int) -> None:
        self.n_actions = n_actions
        self.long_rows = n_actions > SMALL_ROW

    def refresh(self, q_values: np.ndarray, visits: np.ndarray) -> None:
        """Bind the table's views and recompute every row's cache."""
        self.q_values, self.visits = q_values, visits
        greedy = q_values.argmax(axis=1)
        best = q_values[np.arange(len(greedy)), greedy]
        self.row_greedy: list[int] = greedy.tolist()
        self.row_max: list[float] = best.tolist()
        self.row_ties: list[int] = (q_values == best[:, None]).sum(axis=1).tolist()
        #: a long row's maximal actions in increasing order, kept exact by ``write`` once built (None: not built)
        self.tied: list[array | None] = [None] * len(greedy)

    def rescan(self, cell: int) -> None:
        row = self.q_values[cell]
        greedy = int(row.argmax())
        self.row_greedy[cell], self.row_max[cell] = greedy, row.item(greedy)
        self.row_ties[cell] = int(np.count_nonzero(row == self.row_max[cell]))
        self.tied[cell] = None

    def tied_actions(self, cell: int) -> array:
        """The maximal actions of ``cell`` in increasing order (a long row's; built when first needed)."""
        tied = self.tied[cell]
        if tied is None:
            tied = self.tied[cell] = array("q", np.flatnonzero(self.q_values[cell] == self.row_max[cell]).tolist())
        return tied

    def write(self, cell: int, action: int, value: float, old: float | None = None) -> None:
        """Set ``Q(cell, action)`` and keep the row's cache exact (``old``: its current value, if the caller
        has it at hand)."""
        if old is None:
            old = self.q_values.item(cell, action)
        self.q_values[cell, action] = value
        best = self.row_max[cell]
        if value > best:
            self.row_max[cell], self.row_greedy[cell], self.row_ties[cell] = value, action, 1
            self.tied[cell] = None
        elif value == best:
            if old != best:
                self.row_ties[cell] += 1
                self.row_greedy[cell] = min(self.row_greedy[cell], action)
                if (tied := self.tied[cell]) is not None:
                    bisect.insort(tied, action)
        elif old == best:  # a maximal entry went down
            if self.row_ties[cell] == 1:
                self.rescan(cell)
            elif self.long_rows:  # the others keep the maximum: drop this one from the ordered maximal actions
                tied = self.tied_actions(cell)
                if len(tied) == self.row_ties[cell]:  # built before this write: it still lists the action
                    del tied[bisect.bisect_left(tied, action)]
                self.row_greedy[cell], self.row_ties[cell] = tied[0], len(tied)
            elif action == self.row_greedy[cell]:
                self.rescan(cell)
            else:
                self.row_ties[cell] -= 1

    def sample_greedy(self, cell: int, rng: np.random.Generator) -> int:
        """A greedy action of ``cell``, uniform among tied maxima."""
        n_ties = self.row_ties[cell]
        if n_ties == 1:
            return self.row_greedy[cell]
        pick = int(rng.integers(n_ties))
        if n_ties == self.n_actions:  # every action is maximal: the pick-th of them is action pick
            return pick
        if self.long_rows:
            tied = self.tied[cell]
            return (self.tied_actions(cell) if tied is None else tied)[pick]
        best = self.row_max[cell]  # a short row: scanning a list beats numpy's call overhead
        for action, value in enumerate(self.q_values[cell].tolist()):
            if value == best:
                if pick == 0:
                    return action
                pick -= 1
        raise AssertionError("row_ties out of date")  # unreachable while the cache is exact


class TabularPolicy(BasePolicy):
    """A Q-table over the cells of a state grid and the (raveled) actions; acts greedily.

    Ties between equal Q-values go to the lowest action index, as ``argmax`` does (SB3's DQN does the
    same); it keeps the greedy choice deterministic and cheap.

    :param observation_space: the env's observation space
    :param action_space: the env's action space
    :param bins: grid of a ``Box`` observation space, one entry per dimension: an int (uniform cells over
        the finite bounds) or a strictly increasing list of edges; see :mod:`sb3_pwcq.grid`
    :param tie_break: which of several maximal actions the greedy policy takes: ``"first"`` (the lowest
        index, as ``argmax``) or ``"most_visited"`` (the one updated most often)
    :param tie_tolerance: with ``"most_visited"``, values within this much of the row's maximum count as
        tied (0: exact ties only). Differences smaller than one step's reward are noise; among such actions
        the most-tried one is the better-known
    :param uninformed_action: what ``predict`` takes in a cell whose best value is within
        ``uninformed_margin`` of :attr:`start_value`: ``"greedy"`` (the tie break's choice, the paper) or
        ``"demonstrated"`` (the demonstrator's most frequent action in that cell, where it went)
    :param uninformed_margin: how close to the start value a cell's best value must be to count as holding no
        evidence (the default only admits rounding)
    :param uninformed_min_updates: with ``"demonstrated"``, a cell also counts as holding no evidence when the
        action the greedy policy would take there rests on fewer than this many updates (0: the value alone
        decides): one or two lucky samples lift an action a little above the start, and it then outranks
        the demonstrated action at the start value
    :param greedy_pessimism: ``c`` of a lower-confidence-bound choice in ``predict`` (0: off, the paper): the
        action maximising ``Q − c / √(n + 1)`` with ``n`` its updates, so that an action lifted by one or two
        lucky samples does not outrank a well-tried one by less than its uncertainty. Learning's own greedy
        choice is unchanged
    """

    q_table: th.Tensor
    visit_counts: th.Tensor
    demo_action_counts: th.Tensor
    #: the value every entry starts from; the algorithm sets it (cells still there hold no evidence)
    start_value: float = 0.0

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        bins: BinsSpec | None = None,
        tie_break: str = "first",
        tie_tolerance: float = 0.0,
        uninformed_action: str = "greedy",
        uninformed_margin: float = 1e-9,
        uninformed_min_updates: int = 0,
        greedy_pessimism: float = 0.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, **kwargs)
        if tie_break not in TIE_BREAKS:
            raise ValueError(f"tie_break={tie_break!r}: choose one of {TIE_BREAKS}.")
        self.bins = bins
        if not tie_tolerance >= 0.0:
            raise ValueError(f"tie_tolerance={tie_tolerance} must be ≥ 0.")
        self.tie_break = tie_break
        self.tie_tolerance = float(tie_tolerance)
        if uninformed_action not in UNINFORMED_ACTIONS:
            raise ValueError(f"uninformed_action={uninformed_action!r}: choose one of {UNINFORMED_ACTIONS}.")
        if not uninformed_margin >= 0.0:
            raise ValueError(f"uninformed_margin={uninformed_margin} must be ≥ 0.")
        self.uninformed_action = uninformed_action
        self.uninformed_margin = float(uninformed_margin)
        if not (isinstance(uninformed_min_updates, int | np.integer) and uninformed_min_updates >= 0):
            raise ValueError(f"uninformed_min_updates={uninformed_min_updates!r} must be an integer ≥ 0.")
        self.uninformed_min_updates = int(uninformed_min_updates)
        if not greedy_pessimism >= 0.0:
            raise ValueError(f"greedy_pessimism={greedy_pessimism} must be ≥ 0.")
        self.greedy_pessimism = float(greedy_pessimism)
        self.grid = StateGrid(observation_space, bins)
        self.codec = ActionCodec(action_space)
        shape = (self.grid.n_states, self.codec.n_actions)
        self.register_buffer("q_table", th.zeros(shape, dtype=th.float64))
        self.register_buffer("visit_counts", th.zeros(shape, dtype=th.int64))
        self.register_buffer("demo_action_counts", th.zeros(shape, dtype=th.int64))
        self.table = RowCache(self.codec.n_actions)
        self.refresh_cache()

    def refresh_cache(self) -> None:
        """Rebind the numpy views and recompute every row's maximum, first maximal action and tie count."""
        #: numpy views sharing memory with the buffers (the learner's hot path uses these)
        self.q_values: np.ndarray = self.q_table.numpy()
        self.visits: np.ndarray = self.visit_counts.numpy()
        self.table.refresh(self.q_values, self.visits)
        self._refresh_demonstrated()

    def _refresh_demonstrated(self) -> None:
        counts = self.demo_action_counts.numpy()
        #: per cell, the demonstrator's most frequent action (−1: never demonstrated there)
        self.demonstrated: list[int] = np.where(counts.any(axis=1), counts.argmax(axis=1), -1).tolist()

    def count_demonstrated(self, cells: np.ndarray, actions: np.ndarray) -> None:
        """Add demonstrated (cell, action) pairs to ``demo_action_counts``."""
        np.add.at(self.demo_action_counts.numpy(), (np.asarray(cells), np.asarray(actions)), 1)
        self._refresh_demonstrated()

    # the row cache, as the policy's own (the learner binds ``policy.table`` itself)
    @property
    def row_max(self) -> list[float]:
        return self.table.row_max

    @property
    def row_greedy(self) -> list[int]:
        return self.table.row_greedy

    @property
    def row_ties(self) -> list[int]:
        return self.table.row_ties

    def write(self, cell: int, action: int, value: float, old: float | None = None) -> None:
        """Set ``Q(cell, action)`` and keep the row's cache exact (:meth:`RowCache.write`)."""
        self.table.write(cell, action, value, old)

    def sample_greedy(self, cell: int, rng: np.random.Generator) -> int:
        """A greedy action of ``cell``, uniform among tied maxima (:meth:`RowCache.sample_greedy`)."""
        return self.table.sample_greedy(cell, rng)

    def set_q_values(self, values: np.ndarray) -> None:
        """Replace the whole table (same shape) and refresh the cache."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != self.q_values.shape:
            raise ValueError(f"Q-table of shape {values.shape} given, expected {self.q_values.shape}.")
        if not np.isfinite(values).all():
            raise ValueError("The Q-table must be finite.")
        self.q_values[...] = values
        self.refresh_cache()

    def load_state_dict(self, state_dict: Any, strict: bool = True, assign: bool = False) -> Any:
        result = super().load_state_dict(state_dict, strict=strict, assign=assign)
        self.refresh_cache()
        return result

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            bins=self.bins,
            tie_break=self.tie_break,
            tie_tolerance=self.tie_tolerance,
            uninformed_action=self.uninformed_action,
            uninformed_margin=self.uninformed_margin,
            uninformed_min_updates=self.uninformed_min_updates,
            greedy_pessimism=self.greedy_pessimism,
        )
        return data

    def to(self, *args: Any, **kwargs: Any) -> TabularPolicy:
        # The table lives on the CPU whatever device is asked for: the numpy views must stay valid.
        return self

    def observation_cells(self, observation: np.ndarray | int) -> tuple[np.ndarray, bool]:
        """Cells of a single or batched observation, and whether it was batched."""
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(  # SB3's own check and message (BasePolicy.predict)
                "You have passed a tuple to the predict() function instead of a Numpy array or a Dict. "
                "You are probably mixing Gym API with SB3 VecEnv API: `obs, info = env.reset()` (Gym) "
                "vs `obs = vec_env.reset()` (SB3 VecEnv). "
                "See related issue https://github.com/DLR-RM/stable-baselines3/issues/1694 "
                "and documentation for more information: "
                "https://stable-baselines3.readthedocs.io/en/master/guide/vec_envs.html#vecenv-api-vs-gym-api"
            )
        obs = np.asarray(observation)
        vectorized = is_vectorized_observation(obs, self.observation_space)
        batch = obs if vectorized else obs[None]
        if len(batch) <= SMALL_BATCH:  # a few observations (a greedy episode's one): the per-step path's lookup
            return np.array(self.grid.cell_list(batch), dtype=np.int64), vectorized
        return self.grid.cells(batch), vectorized

    def greedy_indices(self, cells: np.ndarray) -> np.ndarray:
        """Greedy table action index of each cell (ties broken by ``tie_break``; cells without evidence as
        ``uninformed_action`` says)."""
        choose = self.table.row_greedy.__getitem__ if self.tie_break == "first" else self.most_visited_greedy
        if self.greedy_pessimism:
            choose = self.pessimistic_greedy
        if self.uninformed_action == "demonstrated":
            choose = self._demonstrated_where_uninformed(choose)
        return np.array([choose(c) for c in cells.tolist()], dtype=np.int64)

    def pessimistic_greedy(self, cell: int) -> int:
        """The action maximising ``Q − greedy_pessimism / √(updates + 1)`` in ``cell`` (the first of those)."""
        scores = self.q_values[cell] - self.greedy_pessimism / np.sqrt(self.visits[cell] + 1.0)
        return int(scores.argmax())

    def _demonstrated_where_uninformed(self, choose: Any) -> Any:
        floor, min_updates = self.start_value + self.uninformed_margin, self.uninformed_min_updates

        def demonstrated_or(cell: int) -> int:
            shown = self.demonstrated[cell]
            if shown < 0:
                return choose(cell)
            if self.row_max[cell] <= floor:
                return shown
            chosen = choose(cell)
            return shown if self.visits.item(cell, chosen) < min_updates else chosen

        return demonstrated_or

    def most_visited_greedy(self, cell: int) -> int:
        """Among the maximal actions of ``cell`` (within ``tie_tolerance``), the one updated most often (the
        first of those)."""
        table, tolerance = self.table, self.tie_tolerance
        n_ties = table.row_ties[cell]
        if n_ties == 1 and not tolerance:
            return table.row_greedy[cell]
        if table.long_rows and not tolerance:  # exact ties: the ordered maximal actions are kept
            if n_ties == table.n_actions:
                return int(np.argmax(table.visits[cell]))
            tied = np.array(table.tied_actions(cell), dtype=np.int64)  # a copy: the array may shrink later
        else:
            tied = np.flatnonzero(table.q_values[cell] >= table.row_max[cell] - tolerance)
        return int(tied[np.argmax(table.visits[cell, tied])])

    def env_actions(self, indices: np.ndarray, vectorized: bool) -> np.ndarray:
        """Table indices → the env's action format (batched if the observation was)."""
        actions = self.codec.to_env(np.asarray(indices, dtype=np.int64))
        # as SB3's policies: a single observation gives an array without the batch axis (0-d for Discrete)
        return actions if vectorized else actions.squeeze(axis=0)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy action(s) in the env's format. Exploration is the algorithm's (``model.predict``)."""
        cells, vectorized = self.observation_cells(observation)
        return self.env_actions(self.greedy_indices(cells), vectorized), state

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        cells = self.grid.cells(observation.cpu().numpy())
        return th.as_tensor(self.codec.to_env(self.greedy_indices(cells)))

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)
