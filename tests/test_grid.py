"""The state grid and the action codec."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from sb3_pwcq.grid import ActionCodec, StateGrid

PAPER_BINS = [[0, 50, 100, 200, 350, 600], list(range(-180, 181, 15))]
ROBOT_OBS = spaces.Box(np.array([0, -180], np.float32), np.array([600, 180], np.float32))


def test_paper_grid_cells_and_clipping() -> None:
    grid = StateGrid(ROBOT_OBS, PAPER_BINS)
    assert grid.shape == (5, 24) and grid.n_states == 120
    obs = np.array([[0, -180], [49.9, -0.1], [50, 0], [599, 179.9], [-5, -200], [700, 250], [250, 14.99]])
    expected = [(0, 0), (0, 11), (1, 12), (4, 23), (0, 0), (4, 23), (3, 12)]
    np.testing.assert_array_equal(grid.cells(obs), [np.ravel_multi_index(e, (5, 24)) for e in expected])


def test_cell_list_agrees_with_cells() -> None:
    grid = StateGrid(ROBOT_OBS, PAPER_BINS)
    rng = np.random.default_rng(0)
    obs = np.concatenate([rng.uniform([-50, -200], [700, 200], size=(2000, 2)), [[50, 15], [350, -180], [600, 180]]])
    assert grid.cell_list(obs) == grid.cells(obs).tolist()
    with pytest.raises(ValueError, match="NaN or infinity"):
        grid.cell_list(np.array([[10.0, np.nan]]))


def test_uniform_bins_from_bounds() -> None:
    grid = StateGrid(spaces.Box(-1.0, 1.0, shape=(2,)), [4, 2])
    np.testing.assert_array_equal(grid.cells(np.array([[-1, -1], [-0.49, 0.0], [0.99, 0.99]])), [0, 3, 7])


def test_one_cell_is_a_valid_grid_and_zero_cells_is_not() -> None:
    grid = StateGrid(spaces.Box(-1.0, 1.0, shape=(2,)), [1, 3])  # the first dimension ignored
    assert grid.shape == (1, 3) and grid.n_states == 3
    assert grid.cells(np.array([[-1.0, -1.0], [0.9, 0.0], [5.0, 1.0]])).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match=r"bins\[1\]=0: the number of cells must be at least 1"):
        StateGrid(spaces.Box(-1.0, 1.0, shape=(2,)), [1, 0])


def test_multibinary_and_offset_multidiscrete_cells() -> None:
    bits = StateGrid(spaces.MultiBinary(3))  # 2^3 cells, C order: the first bit is the most significant
    assert bits.shape == (2, 2, 2) and bits.n_states == 8
    assert bits.cells(np.array([[0, 0, 0], [1, 0, 1], [1, 1, 1]])).tolist() == [0, 5, 7]
    square = StateGrid(spaces.MultiBinary((2, 2)))  # any shape, raveled
    assert square.n_states == 16 and square.cells(np.array([[[1, 0], [0, 1]]])).tolist() == [9]
    offset = StateGrid(spaces.MultiDiscrete([3, 4], start=[1, -2]))  # values from start to start + n - 1
    assert offset.cells(np.array([[1, -2], [3, 1], [2, 0]])).tolist() == [0, 11, 6]


def test_cell_list_of_a_multidiscrete_grid() -> None:
    grid = StateGrid(spaces.MultiDiscrete([3, 4]))  # not the identity, no edges: the list path defers to cells()
    assert grid.cell_list(np.array([[1, 2], [2, 3], [0, 0]])) == [6, 11, 0]


def test_explicit_edges_may_make_one_cell() -> None:
    grid = StateGrid(spaces.Box(-1.0, 1.0, shape=(2,)), [[-1.0, 1.0], [-1.0, 0.0, 1.0]])
    assert grid.shape == (1, 2) and grid.cells(np.array([[0.5, -0.5], [-3.0, 0.5]])).tolist() == [0, 1]


def test_discrete_and_multidiscrete_cells() -> None:
    assert StateGrid(spaces.Discrete(5, start=2)).cells(np.array([2, 6])).tolist() == [0, 4]
    grid = StateGrid(spaces.MultiDiscrete([3, 4]))
    assert grid.n_states == 12 and grid.cells(np.array([[2, 3], [1, 0]])).tolist() == [11, 4]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_observation_raises(bad: float) -> None:
    grid = StateGrid(ROBOT_OBS, PAPER_BINS)
    with pytest.raises(ValueError, match="NaN or infinity"):
        grid.cells(np.array([[100.0, bad]]))


@pytest.mark.parametrize(
    ("space", "bins", "error", "match"),
    [
        (ROBOT_OBS, None, ValueError, "needs a grid"),
        (ROBOT_OBS, [5], ValueError, "one entry per dimension"),
        (ROBOT_OBS, [[0, 50, 50, 100], 24], ValueError, "strictly increasing"),
        (ROBOT_OBS, [[0, 100, 50], 24], ValueError, "strictly increasing"),
        (ROBOT_OBS, [[0], 24], ValueError, "at least 2"),
        (spaces.Box(-np.inf, np.inf, shape=(1,)), [4], ValueError, "infinite bounds"),
        # one infinite bound is enough to forbid uniform cells (a mutant that asked for both survived)
        (spaces.Box(np.zeros(1), np.full(1, np.inf)), [4], ValueError, "infinite bounds"),
        (spaces.Box(np.full(1, -np.inf), np.zeros(1)), [4], ValueError, "infinite bounds"),
        (spaces.Box(0, 1, shape=(2, 2)), [2, 2], TypeError, "1-D Box"),
        (spaces.Discrete(3), [3], ValueError, "already discrete"),
        (spaces.MultiBinary(3), [2, 2, 2], ValueError, r"space MultiBinary\(3\) is already discrete"),
        (spaces.Dict({"a": spaces.Discrete(2)}), None, TypeError, "FlattenObservation"),
    ],
)
def test_bad_grids(space, bins, error, match) -> None:
    with pytest.raises(error, match=match):
        StateGrid(space, bins)


def test_a_2d_multidiscrete_observation_is_refused_and_named() -> None:
    with pytest.raises(TypeError, match=r"(?s)^Unsupported observation space MultiDiscrete\(\[\[2 3\].*only 1-D"):
        StateGrid(spaces.MultiDiscrete([[2, 3], [4, 5]]), None)


def test_a_box_action_space_is_refused_and_named() -> None:
    with pytest.raises(TypeError, match=r"^Unsupported action space Box\(.*DiscretizeAction"):
        ActionCodec(spaces.Box(-1.0, 1.0, shape=(2,)))


def test_infinite_box_with_explicit_edges_is_fine() -> None:
    grid = StateGrid(spaces.Box(-np.inf, np.inf, shape=(1,)), [[-1.0, 0.0, 1.0]])
    assert grid.cells(np.array([[-5.0], [0.5], [1e9]])).tolist() == [0, 1, 1]


def test_action_codec_round_trip() -> None:
    codec = ActionCodec(spaces.MultiDiscrete([6, 24, 9]))
    assert codec.n_actions == 1296
    indices = np.arange(1296)
    env_actions = codec.to_env(indices)
    assert env_actions.shape == (1296, 3)
    assert env_actions[1].tolist() == [0, 0, 1] and env_actions[9].tolist() == [0, 1, 0]
    np.testing.assert_array_equal(codec.to_index(env_actions), indices)
    discrete = ActionCodec(spaces.Discrete(4, start=1))
    assert discrete.to_env(np.array([0, 3])).tolist() == [1, 4]
    assert discrete.to_env_from_list([0, 3]).tolist() == [1, 4] and not discrete.is_identity  # the fast path too
    plain = ActionCodec(spaces.Discrete(4))
    assert plain.is_identity and plain.to_env_from_list([0, 3]).tolist() == [0, 3]
    assert codec.to_env_from_list([1, 9]).tolist() == [[0, 0, 1], [0, 1, 0]]
    with pytest.raises(ValueError, match="outside"):
        codec.to_index(np.array([[6, 0, 0]]))


def test_multibinary_actions_are_multidiscrete_twos() -> None:
    codec = ActionCodec(spaces.MultiBinary(3))
    assert codec.n_actions == 8 and codec.multi
    assert codec.to_env(np.array([0, 5, 7])).tolist() == [[0, 0, 0], [1, 0, 1], [1, 1, 1]]
    assert codec.to_index(np.array([[1, 0, 1]])).tolist() == [5]
    with pytest.raises(TypeError, match=r"Multi-dimensional MultiBinary\(\(2, 3\)\) action space is not supported"):
        ActionCodec(spaces.MultiBinary((2, 3)))


def test_box_actions_are_refused_with_advice() -> None:
    with pytest.raises(TypeError, match="DiscretizeAction"):
        ActionCodec(spaces.Box(-1, 1, shape=(2,)))
