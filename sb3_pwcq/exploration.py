"""ε-greedy action choice: ordinary (uniform over all actions) or local (a window around the greedy one).

Local ε-greedy (the paper's second ingredient): one coin per action. With probability ``1 − ε`` the greedy
action is taken; with probability ``ε`` the *whole* action is explorative, and each actuator's index is
drawn uniformly from its window ``[a* − δ, a* + δ]``:

- an ordinary actuator's window is truncated to the valid range (uniform over what remains, so there is
  no bias toward the ends, as clipping would give);
- a circular actuator (a heading) wraps around;
- when ``2δ + 1 ≥ n`` the window spans the actuator and the draw is uniform over all its ``n`` values.

With several actuators the paper draws every one of them (``actuators="all"``), so a change of one actuator
alone — one speed step up, same heading and rotation — is drawn with probability ``Π 1/(2δ_k + 1)``
(1/27 on the robot with δ = 1). ``actuators="one"`` (a departure from the paper) changes one actuator,
chosen uniformly among those that can move, to another index of its window, and keeps the others greedy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_pwcq.grid import MAX_CACHED_ACTIONS


def _per_actuator(value, n_actuators: int, name: str) -> list:
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != n_actuators:
            raise ValueError(f"{name}={list(value)!r} needs one entry per actuator ({n_actuators}).")
        return list(value)
    return [value] * n_actuators


class EpsilonGreedy:
    """Chooses table action indices given greedy ones.

    :param actuator_table: ``(n_actions, n_actuators)`` per-actuator index of each table action
    :param nvec: number of values of each actuator
    :param delta: ``None`` for ordinary ε-greedy, else the half-width of the local window (an int for
        every actuator, or one int per actuator)
    :param circular: which actuators wrap around (one bool per actuator, or one bool for all)
    :param actuators: ``"all"`` (every actuator drawn in its window, the paper) or ``"one"`` (one actuator
        moves to another index of its window, the others stay greedy)
    """

    def __init__(
        self,
        actuator_table: np.ndarray,
        nvec: np.ndarray,
        delta: int | Sequence[int] | None,
        circular: bool | Sequence[bool],
        actuators: str = "all",
    ) -> None:
        if actuators not in ("all", "one"):
            raise ValueError(f"exploration_actuators={actuators!r}: choose 'all' (the paper's) or 'one'.")
        self.actuators = actuators
        self.nvec = [int(n) for n in nvec]
        self.n_actions = int(np.prod(self.nvec))
        self.actuator_table = actuator_table
        self.circular = [bool(c) for c in _per_actuator(circular, len(self.nvec), "circular_actions")]
        if delta is None:
            self.delta = None
            return
        deltas = _per_actuator(delta, len(self.nvec), "exploration_delta")
        for d in deltas:
            if not isinstance(d, int | np.integer) or isinstance(d, bool) or d < 0:
                raise ValueError(f"exploration_delta={delta!r}: each δ must be an int ≥ 0 (index units).")
        self.delta = [int(d) for d in deltas]
        self._strides = [int(s) for s in np.cumprod([1, *self.nvec[::-1]])[-2::-1]]
        # each table index's draw bounds, kept once first drawn (not for huge spaces)
        self._bounds_table: list[list[tuple[int, int, int, int]] | None] | None = (
            [None] * self.n_actions if self.n_actions <= MAX_CACHED_ACTIONS else None
        )

    def _bounds(self, centers: list[int]) -> list[tuple[int, int, int, int]]:
        """Per actuator, its draw around its index ``centers[k]``: ``(stride, low, high, n)``, the new index being
        ``integers(low, high)``, taken mod ``n`` when ``n`` is not 0 (a circular window that wraps).

        An ordinary window is truncated to the valid range; a circular one is ``center ± δ`` mod ``n`` (one draw
        of ``integers(center − δ, center + δ + 1)`` is the draw ``center + integers(−δ, δ + 1)``: the same
        span, so the same number drawn, shifted); a window of ``2δ + 1 ≥ n`` spans the actuator."""
        bounds = []
        for stride, n, delta, circular, center in zip(
            self._strides, self.nvec, self.delta, self.circular, centers, strict=True
        ):
            if 2 * delta + 1 >= n:
                bounds.append((stride, 0, n, 0))
            elif circular:
                bounds.append((stride, center - delta, center + delta + 1, n))
            else:
                bounds.append((stride, max(0, center - delta), min(n - 1, center + delta) + 1, 0))
        return bounds

    def explore(self, greedy: int, rng: np.random.Generator) -> int:
        """An explorative table index around ``greedy`` (the coin has already been flipped)."""
        if self.delta is None:
            return int(rng.integers(self.n_actions))
        table = self._bounds_table
        bounds = None if table is None else table[greedy]
        if bounds is None:
            bounds = self._bounds(self.actuator_table[greedy].tolist())
            if table is not None:
                table[greedy] = bounds
        if self.actuators == "one":
            return self._move_one(greedy, bounds, rng)
        index = 0
        for stride, low, high, wrap in bounds:
            index += stride * _draw(low, high, wrap, rng)
        return index

    def _move_one(self, greedy: int, bounds: list[tuple[int, int, int, int]], rng: np.random.Generator) -> int:
        """``greedy`` with one movable actuator, chosen uniformly, at another index of its window."""
        movable = [k for k in range(len(bounds)) if self.delta[k] > 0 and self.nvec[k] > 1]
        if not movable:
            return greedy
        actuator = movable[int(rng.integers(len(movable)))]
        stride, low, high, wrap = bounds[actuator]
        center = greedy // stride % self.nvec[actuator]
        while (value := _draw(low, high, wrap, rng)) == center:  # rejection: uniform over the others
            pass
        return greedy + stride * (value - center)

    def choose(self, greedy: int, epsilon: float, rng: np.random.Generator) -> int:
        """The greedy index with probability ``1 − ε``, else an explorative one."""
        if epsilon > 0.0 and rng.random() < epsilon:
            return self.explore(greedy, rng)
        return greedy


def _draw(low: int, high: int, wrap: int, rng: np.random.Generator) -> int:
    """One actuator's new index: ``integers(low, high)``, mod ``wrap`` unless it is 0 (see ``_bounds``)."""
    value = int(rng.integers(low, high))
    return value % wrap if wrap else value
