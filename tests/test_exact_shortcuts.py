"""The per-step shortcuts of issue 20 compute exactly what they replace.

Each shortcut is checked against the plain computation it stands for: the info copy against ``deepcopy``, the
ordered tied actions of a long row against a scan of the row, the unrolled 2-D cell lookup against the
vectorised one, the inline local-exploration draw against the per-actuator one, the greedy episode's most-visited
choice against its definition. ``tests/test_bit_identity.py`` checks the same end to end.
"""

from __future__ import annotations

from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import PWCQLB, QLearning
from sb3_pwcq.exploration import EpsilonGreedy
from sb3_pwcq.grid import ActionCodec, StateGrid
from sb3_pwcq.policies import TabularPolicy
from sb3_pwcq.vec_env import ArrayCopyDummyVecEnv, copy_infos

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
            if policy.table.tied[c] is not None:
                assert list(policy.table.tied[c]) == np.flatnonzero(row == row.max()).tolist()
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
        assert grid.batch_cell(row[None]) == grid.cells(row[None]).item()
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


def by_value(info: dict) -> str:
    """An info dict by value, without ``Monitor``'s wall-clock episode time."""
    episode = {k: v for k, v in info.get("episode", {}).items() if k != "t"}
    return repr({**info, "episode": episode})


def stepped_states(vec_env: ArrayCopyDummyVecEnv) -> tuple:
    """What a VecEnv keeps between steps: its buffers, infos and reset infos (by value)."""
    return (
        vec_env.observation_buffer.tolist(),
        vec_env.buf_rews.tolist(),
        vec_env.buf_dones.tolist(),
        [by_value(info) for info in vec_env.buf_infos],
        repr(vec_env.reset_infos),
    )


@pytest.mark.parametrize(
    ("env_id", "kwargs", "actions"),
    [
        ("OmniRobotGoToBall-v0", {"max_episode_steps": 5}, [[[5, 12, 4]], [[2, 0, 4]]]),  # dones by the time limit
        ("FrozenLake-v1", {}, [[1], [2]]),  # dones by falling into a hole or reaching the goal
    ],
)
def test_step_lent_leaves_the_vecenv_as_step_wait_does(env_id: str, kwargs: dict, actions: list) -> None:
    lent, waited = (ArrayCopyDummyVecEnv([lambda: Monitor(gym.make(env_id, **kwargs))]) for _ in range(2))
    for vec_env in (lent, waited):
        vec_env.seed(3)
        vec_env.reset()
    dones = 0
    for step in range(40):
        action = np.array(actions[step % 2])  # a batch of one
        reward, done, info = lent.step_lent(action)
        waited.step_async(action)
        _, rewards, waited_dones, infos = waited.step_wait()
        assert (reward, done) == (rewards.item(0), bool(waited_dones[0])) and by_value(info) == by_value(infos[0])
        assert stepped_states(lent) == stepped_states(waited)
        dones += done
    assert dones >= 3


class RecordingClose(QLearning):
    """Replaces a link of the update chain (as a benchmark's variant would): the lent loop must call it."""

    def _close_segment(self, next_cell: int, terminated: bool, env_index: int = 0) -> None:
        self.closed = getattr(self, "closed", 0) + 1
        super()._close_segment(next_cell, terminated, env_index)


def learned(algo_class: type, callback: Any, env_id: str = "OmniRobotGoToBall-v0") -> tuple:
    """One learn() of 600 steps (three 200-step episodes at most); everything it leaves behind, by value."""
    model = algo_class(gym.make(env_id), seed=4)
    model.learn(600, callback=callback, log_interval=1)
    return (
        model.q_table.tobytes(),
        model.policy.visits.tobytes(),
        model._rng.bit_generator.state,
        model._last_obs.tobytes(),
        model._last_episode_starts.tolist(),
        [(episode["r"], episode["l"]) for episode in model.ep_info_buffer],
        model.exploration_rate,
        model.num_timesteps,
        model._episode_num,
        model.collector.held,
        {k: v for k, v in model.logger.name_to_value.items() if k != "time/fps"},
    )


def keep_going(_locals: dict, _globals: dict) -> bool:
    return True  # a callback: learn() takes the VecEnv's step_wait, with its copies


@pytest.mark.parametrize("algo_class", [QLearning, PWCQLB, RecordingClose])
def test_the_lent_loop_learns_what_the_callback_loop_learns(algo_class: type) -> None:
    assert learned(algo_class, None) == learned(algo_class, keep_going)


def test_the_lent_loop_calls_a_replaced_link_of_the_update_chain() -> None:
    model = RecordingClose(gym.make("OmniRobotGoToBall-v0"), seed=4)
    model.learn(50)
    assert model.closed == 50
