"""The wrappers that let SB3's deep baselines run on the robot, and a smoke run of the first baseline harness,
``benchmarks/legacy_baselines.py`` (PWC-DQN's robot benchmark runs through it; ``tests/test_baselines.py`` tests the
harness the docs report)."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import sb3_pwcq_envs
from sb3_pwcq.protocol import ExploitationTrial
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, scale_observation

NVEC = sb3_pwcq_envs.actions.ACTION_NVEC  # (6, 24, 9)
BASELINES = Path(__file__).resolve().parents[1] / "benchmarks" / "legacy_baselines.py"


class RecordingEnv(gym.Env):
    """A one-step env with the robot's action space that records exactly what it was given."""

    def __init__(self, action_space: spaces.Space | None = None) -> None:
        self.action_space = action_space if action_space is not None else spaces.MultiDiscrete(list(NVEC))
        self.observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.received: list[Any] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.received.append(action)
        return np.zeros(1, np.float32), 0.0, False, False, {}


def test_flattening_round_trips_all_1296_actions() -> None:
    inner = RecordingEnv()
    env = FlattenMultiDiscreteAction(inner)
    assert env.action_space == spaces.Discrete(1296)
    env.reset(seed=0)
    for index in range(env.action_space.n):
        multi = env.to_multi(index)
        assert inner.action_space.contains(multi)
        assert env.to_flat(multi) == index
        # C order, as numpy ravels
        assert index == np.ravel_multi_index(tuple(multi), NVEC)
        env.step(np.int64(index))  # SB3's DQN passes numpy integers
        assert np.array_equal(inner.received[-1], multi)
        assert inner.received[-1].dtype == inner.action_space.dtype
    # every multi action reached the env exactly once
    assert len({tuple(a) for a in inner.received}) == 1296


def test_flattening_last_index_varies_fastest() -> None:
    env = FlattenMultiDiscreteAction(RecordingEnv())
    assert env.to_multi(0).tolist() == [0, 0, 0]
    assert env.to_multi(1).tolist() == [0, 0, 1]
    assert env.to_multi(9).tolist() == [0, 1, 0]
    assert env.to_multi(1295).tolist() == [5, 23, 8]


@pytest.mark.parametrize("bad", [-1, 1296, 10_000])
def test_flattening_rejects_out_of_range_indices(bad: int) -> None:
    env = FlattenMultiDiscreteAction(RecordingEnv())
    with pytest.raises(ValueError, match=rf"action index {bad} is outside Discrete\(1296\)"):
        env.to_multi(bad)
    with pytest.raises(ValueError, match="invalid entry in coordinates array"):  # numpy's ravel_multi_index
        env.to_flat([6, 0, 0])


@pytest.mark.parametrize("space", [spaces.Discrete(4), spaces.Box(-1.0, 1.0, (3,)), spaces.MultiBinary(3)])
def test_flattening_rejects_other_spaces_with_a_type_error(space: spaces.Space) -> None:
    with pytest.raises(TypeError, match="MultiDiscrete"):
        FlattenMultiDiscreteAction(RecordingEnv(space))


@pytest.mark.parametrize("space", [spaces.MultiDiscrete([[2, 3], [4, 5]]), spaces.MultiDiscrete([3, 4], start=[1, 0])])
def test_flattening_rejects_unsupported_multidiscrete(space: spaces.Space) -> None:
    with pytest.raises(ValueError, match=r"Only a one-dimensional nvec|non-zero start"):
        FlattenMultiDiscreteAction(RecordingEnv(space))


def test_scale_observation_only_rescales_to_unit_box() -> None:
    env = scale_observation(gym.make("OmniRobotGoToBall-v0"))
    try:
        assert env.observation_space == spaces.Box(-1.0, 1.0, (2,), np.float32)
        raw = env.unwrapped.observation_space
        # the map is affine: the bounds go to -1 and 1, the middle to 0
        np.testing.assert_allclose(env.observation(raw.low), [-1.0, -1.0], atol=1e-6)
        np.testing.assert_allclose(env.observation(raw.high), [1.0, 1.0], atol=1e-6)
        np.testing.assert_allclose(env.observation((raw.low + raw.high) / 2), [0.0, 0.0], atol=1e-6)
        unbounded = RecordingEnv()
        unbounded.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        with pytest.raises(TypeError, match="bounded Box"):
            scale_observation(unbounded)
    finally:
        env.close()


def test_wrapped_robot_env_passes_gymnasium_env_checker() -> None:
    env = FlattenMultiDiscreteAction(scale_observation(gym.make("OmniRobotGoToBall-v0")))
    try:
        with pytest.warns(UserWarning, match="different from the unwrapped"):  # the checker's note on wrappers
            check_env(env, skip_render_check=True)
        assert env.action_space == spaces.Discrete(1296)
    finally:
        env.close()


def load_baselines() -> Any:
    """``benchmarks/`` is not a package: import the script from its folder, which also goes on ``sys.path`` so
    the process pool's spawned workers can import it by the same name."""
    if str(BASELINES.parent) not in sys.path:
        sys.path.insert(0, str(BASELINES.parent))
    return importlib.import_module("legacy_baselines")


def assert_trial_rows(rows: list[dict[str, str]]) -> None:
    """Rows of trials as the protocol writes them: numbered 1.., one every 5 learning episodes, each a robot
    episode of at most 200 steps whose return is −1 a step and +10 on success."""
    assert [int(r["index"]) for r in rows] == list(range(1, len(rows) + 1))
    assert [int(r["learning_episodes"]) for r in rows] == [5 * (i + 1) for i in range(len(rows))]
    timesteps = [int(r["learning_timesteps"]) for r in rows]
    assert timesteps == sorted(timesteps) and all(t >= 5 * (i + 1) for i, t in enumerate(timesteps))
    for r in rows:
        steps, success = int(r["steps"]), r["success"] == "True"
        assert 1 <= steps <= 200 and r["success"] in ("True", "False")
        assert float(r["episode_return"]) == (11.0 - steps if success else -float(steps))
        assert success or steps == 200  # a trial that does not reach the ball runs into the time limit


def test_baselines_smoke_writes_csvs(tmp_path: Path) -> None:
    """A tiny budget, one seed, DQN + PPO + A2C through the pool: per-run CSVs, aggregate, table and plot."""
    import json

    baselines = load_baselines()
    fields = list(ExploitationTrial.__dataclass_fields__)
    # called alone (no pool): 400 steps are at most 2 learning episodes of 200 (a random start seldom ends
    # sooner), so no trial yet: the first comes after 5 learning episodes
    trials, demo_steps = baselines.run_baseline("a2c", "OmniRobotGoToBall-v0", 0, 400, tmp_path / "alone", "tiny")
    assert (trials, demo_steps) == ([], 0)
    assert (tmp_path / "alone" / "a2c-tiny-s0.csv").read_text().splitlines() == [",".join(fields)]

    out = tmp_path / "grid"
    tiny = ["--budget", "600", "--which", "1x", "--seeds", "0", "--workers", "2", "--demo-episodes", "2"]
    baselines.main([*tiny, "--out", str(out)])
    runs = json.loads((out / "runs.json").read_text())
    assert sorted(runs) == [f"{m}-1x-s0" for m in ("a2c", "dqn", "dqn-demos", "ppo")]
    per_run = {}
    for method in ("dqn", "ppo", "a2c", "dqn-demos"):
        with (out / f"{method}-1x-s0.csv").open(newline="") as handle:
            reader = csv.DictReader(handle)
            rows = list(reader)
            assert reader.fieldnames == fields
        assert_trial_rows(rows)
        meta = runs[f"{method}-1x-s0"]
        assert (meta["method"], meta["budget"], meta["budget_name"], meta["seed"]) == (method, 600, "1x", 0)
        assert meta["trials"] == len(rows) and meta["trial_steps"] == sum(int(r["steps"]) for r in rows)
        assert meta["wall_seconds"] > 0 and (method == "dqn-demos" or meta["demo_steps"] == 0)
        # 600 steps are at least 3 learning episodes of at most 200 steps; PPO's rollout is 1024 steps
        assert all(int(r["learning_timesteps"]) <= 1024 for r in rows)
        per_run[method] = rows
    assert runs["dqn-demos-1x-s0"]["demo_steps"] > 0  # 2 recorded episodes, inside the budget
    assert len(per_run["ppo"]) >= 1  # PPO's first rollout (1024 steps) holds 5 learning episodes, so a trial
    with (out / "baselines.csv").open(newline="") as handle:
        merged = list(csv.DictReader(handle))
    assert merged, "baselines.csv has no trial"
    # every trial of every run, with its run's metadata, in (method, budget, seed) order
    expected = [(m, str(i)) for m in sorted(per_run) for i in range(1, len(per_run[m]) + 1)]
    assert [(r["method"], r["index"]) for r in merged] == expected
    for r in merged:
        (trial,) = [t for t in per_run[r["method"]] if t["index"] == r["index"]]
        assert {k: r[k] for k in fields} == trial and (r["budget_name"], r["budget"], r["seed"]) == ("1x", "600", "0")
    lines = [line for line in (out / "baselines.md").read_text().splitlines() if line.startswith("| ")]
    header, *body = [[cell.strip() for cell in line.strip("|").split("|")] for line in lines]
    table = {row[0]: dict(zip(header, row, strict=True)) for row in body}
    assert sorted(table) == ["A2C", "DQN", "DQN-DEMOS", "PPO"]
    for method, row in table.items():
        trials = per_run[method.lower()]
        steps = np.array([int(r["steps"]) for r in trials[-10:]], dtype=float)
        assert (row["budget"], row["seeds"], row["trials/run"]) == ("1x (600)", "1", str(len(trials)))
        assert row["200-step trials"] == f"{sum(int(r['steps']) >= 200 for r in trials)} / {len(trials)}"
        assert row["last-10 steps"] == (f"{steps.mean():.1f} ± {steps.std():.1f}" if len(trials) else "–")
    assert (out / "baselines.png").stat().st_size > 0


def test_demonstrations_enter_dqn_replay_buffer_as_dqn_sees_them() -> None:
    """Each recorded step lands in the buffer once: observation rescaled, action flattened, ends kept."""
    from stable_baselines3 import DQN

    from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations

    baselines = load_baselines()
    demos = record_demonstrations(TwoPhaseConfig(env_id="OmniRobotGoToBall-v0", seed=1, demo_episodes=2))
    env = baselines.make_env("dqn-demos", "OmniRobotGoToBall-v0")
    model = DQN("MlpPolicy", env, buffer_size=1000, learning_starts=0, seed=0, device="cpu")
    baselines.seed_replay_buffer(model, env, demos)
    buffer, n = model.replay_buffer, len(demos)
    assert buffer.pos == n
    low, high = env.unwrapped.observation_space.low, env.unwrapped.observation_space.high
    expected = 2 * (demos.observations - low) / (high - low) - 1
    np.testing.assert_allclose(buffer.observations[:n, 0], expected, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(buffer.next_observations[:n, 0]) <= 1 + 1e-6)
    flat = buffer.actions[:n, 0, 0].astype(int)
    np.testing.assert_array_equal(np.stack(np.unravel_index(flat, NVEC), axis=1), demos.actions)
    np.testing.assert_array_equal(buffer.rewards[:n, 0], demos.rewards)
    np.testing.assert_array_equal(buffer.dones[:n, 0].astype(bool), demos.terminated | demos.truncated)
    np.testing.assert_array_equal(buffer.timeouts[:n, 0].astype(bool), demos.truncated & ~demos.terminated)
    env.close()
