"""The per-step shortcuts of issue 20 compute exactly what they replace.

Each shortcut is checked against the plain computation it stands for: the info copy against ``deepcopy``, the
ordered tied actions of a long row against a scan of the row, the unrolled 2-D cell lookup against the
vectorised one, the inline local-exploration draw against the per-actuator one, the greedy episode's most-visited
choice against its definition. ``tests/test_bit_identity.py`` checks the same end to end.
"""

from __future__ import annotations

from copy import deepcopy

import numpy as np
import pytest
from gymnasium import spaces

from sb3_pwcq.exploration import EpsilonGreedy
from sb3_pwcq.grid import ActionCodec, StateGrid
from sb3_pwcq.policies import TabularPolicy
from sb3_pwcq.vec_env import copy_infos

ARRAY = np.arange(3.0)
INFOS = [
    [{"distance_cm": 1.0, "angle_deg": -2.5, "battery": np.float64(0.9), "is_success": False}],
    [{"TimeLimit.truncated": True, "terminal_observation": ARRAY, "episode": {"r": -200.0, "l": 200, "t": 1.5}}],
    [{"x": ARRAY, "y": ARRAY}],  # one array reached twice: deepcopy keeps the aliasing
    [{"a": [1, 2]}, {"b": {"nested": {"deeper": 1}}}],  # containers: deepcopy itself
    [{(1, 2): 3, "n": None, "s": "text", "i": np.int64(4)}],
    [{"objects": np.array([{"k": 1}], dtype=object)}],
    [{}, {"x": np.float32(2.0)}],
]


@pytest.mark.parametrize("infos", INFOS)
def test_copy_infos_is_deepcopy(infos) -> None:
    copied, reference = copy_infos(infos), deepcopy(infos)
    assert repr(copied) == repr(reference)
    assert copied is not infos and all(a is not b for a, b in zip(copied, infos, strict=True))
    for info, original in zip(copied, infos, strict=True):
        for key, value in info.items():
            if isinstance(value, np.ndarray | dict | list):
                assert value is not original[key]  # nothing mutable is shared with the env's dict
    if infos is INFOS[2]:
        assert copied[0]["x"] is copied[0]["y"]


def long_row_policy() -> TabularPolicy:
    """Three cells of 48 actions: longer than ``SMALL_ROW``, so the ordered tied actions are used."""
    return TabularPolicy(spaces.Discrete(3), spaces.MultiDiscrete([6, 8]))


def reference_draw(row: np.ndarray, rng: np.random.Generator) -> int:
    """``sample_greedy``'s definition: uniform among the maximal actions, with one draw of ``integers``."""
    tied = np.flatnonzero(row == row.max())
    return int(tied[int(rng.integers(len(tied)))]) if len(tied) > 1 else int(tied[0])


@pytest.mark.parametrize("seed", range(4))
def test_the_ordered_tied_actions_of_a_long_row_stay_exact(seed: int) -> None:
    policy, rng = long_row_policy(), np.random.default_rng(seed)
    ours, theirs = np.random.default_rng(100 + seed), np.random.default_rng(100 + seed)
    values = [0.0, -1.0, -2.0, 1.0]  # few distinct values: many ties, maxima going up and down
    for _ in range(3000):
        cell, action = int(rng.integers(3)), int(rng.integers(48))
        policy.write(cell, action, values[int(rng.integers(len(values)))])
        for c in range(3):
            row = policy.q_values[c]
            assert policy.row_max[c] == row.max() and policy.row_greedy[c] == row.argmax()
            assert policy.row_ties[c] == np.count_nonzero(row == row.max())
            if policy._tied[c] is not None:
                assert list(policy._tied[c]) == np.flatnonzero(row == row.max()).tolist()
        if rng.random() < 0.5:  # draws build the arrays, which later writes must keep exact
            assert policy.sample_greedy(cell, ours) == reference_draw(policy.q_values[cell], theirs)


def test_most_visited_greedy_is_its_definition() -> None:
    policy, rng = long_row_policy(), np.random.default_rng(5)
    policy.tie_break = "most_visited"
    for _ in range(2000):
        cell, action = int(rng.integers(3)), int(rng.integers(48))
        policy.write(cell, action, float(rng.integers(-2, 1)))
        policy.visits[cell, action] += 1
        if rng.random() < 0.3:
            policy.sample_greedy(cell, rng)  # builds the ordered tied actions
        row = policy.q_values[cell]
        tied = np.flatnonzero(row >= row.max())
        assert policy.most_visited_greedy(cell) == int(tied[np.argmax(policy.visits[cell, tied])])


def test_the_unrolled_2d_cell_lookup_is_the_vectorised_one() -> None:
    space = spaces.Box(np.array([0.0, -180.0], dtype=np.float32), np.array([600.0, 180.0], dtype=np.float32))
    grid = StateGrid(space, [[0, 30, 60, 100, 200, 600], 12])
    observations = np.random.default_rng(0).uniform([-50, -200], [700, 200], size=(500, 2)).astype(np.float32)
    observations[:5] = [[0, -180], [30, 0], [600, 180], [60, -150], [99.999, 150]]  # on and near edges
    assert grid.cell_list(observations) == grid.cells(observations).tolist()
    for row in observations[:50]:
        assert grid.cell_list(row[None]) == grid.cells(row[None]).tolist()
    with pytest.raises(ValueError, match="NaN"):
        grid.cell_list(np.array([[1.0, np.nan]]))


def test_the_one_env_action_is_the_batched_one() -> None:
    for space in (spaces.MultiDiscrete([6, 24, 9]), spaces.Discrete(5, start=2), spaces.MultiBinary(3)):
        codec = ActionCodec(space)
        for index in range(codec.n_actions):
            one, batched = codec.to_env_from_list([index]), codec.to_env(np.array([index]))
            assert one.dtype == batched.dtype and one.shape == batched.shape and (one == batched).all()
        assert not np.shares_memory(codec.to_env_from_list([0]), codec._env_table)


@pytest.mark.parametrize("circular", [[False, True, False], True, False])
@pytest.mark.parametrize("delta", [[2, 1, 2], 1, [0, 3, 20]])
def test_the_precomputed_windows_draw_as_the_per_actuator_spec(circular, delta) -> None:
    """``explore`` with its precomputed windows against the draw written from the actuators' own parameters."""
    codec = ActionCodec(spaces.MultiDiscrete([6, 24, 9]))
    explorer = EpsilonGreedy(codec.actuator_table, codec.nvec, delta, circular)

    def draw(actuator: int, center: int, rng: np.random.Generator) -> int:
        n, d = explorer.nvec[actuator], explorer.delta[actuator]
        if 2 * d + 1 >= n:
            return int(rng.integers(n))
        if explorer.circular[actuator]:
            return (center + int(rng.integers(-d, d + 1))) % n
        return int(rng.integers(max(0, center - d), min(n - 1, center + d) + 1))

    ours, theirs = np.random.default_rng(1), np.random.default_rng(1)
    for greedy in np.random.default_rng(2).integers(codec.n_actions, size=300).tolist():
        centers = codec.actuator_table[greedy].tolist()
        expected = sum(
            stride * draw(actuator, center, theirs)
            for actuator, (stride, center) in enumerate(zip(explorer._strides, centers, strict=True))
        )
        assert explorer.explore(greedy, ours) == expected
