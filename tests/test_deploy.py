"""An exported policy (:mod:`sb3_pwcq.deploy`) is the model's greedy policy, run with numpy alone: the same actions,
dtypes, shapes and errors as ``model.predict(obs, deterministic=True)``, on the robot, on FrozenLake, on untrained
tables (every action tied) and on tie rules that read visits and demonstrations; loaded where torch and SB3 cannot
be imported; written by ``sb3-pwcq export``; a file that is not one is refused with a clear error."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import PWCQ, PWCQLB, QLB, Demonstrations, QHat, QLearning, TabularAlgorithm
from sb3_pwcq.cli import main
from sb3_pwcq.deploy import FIELDS, GreedyPolicy, PolicyFormatError, load

ROBOT = "OmniRobotKickoff-v0"
N_OBSERVATIONS = 10_000


class AnySpaces(gym.Env):
    """An env of the given spaces that shows random observations (the tests never learn on it)."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, False, False, {}


def observations(model: TabularAlgorithm, n: int, seed: int = 0) -> np.ndarray:
    """``n`` observations of the model's space: for a Box, uniform over its grid and 10 % beyond, with every
    grid edge, the floats either side of it and the outer values mixed in; else the space's own samples."""
    space, rng = model.observation_space, np.random.default_rng(seed)
    if not isinstance(space, spaces.Box):
        space.seed(seed)
        return np.stack([space.sample() for _ in range(n)])
    edges = model.policy.grid.edges
    low, high = np.array([e[0] for e in edges]), np.array([e[-1] for e in edges])
    margin = 0.1 * (high - low)
    obs = rng.uniform(low - margin, high + margin, size=(n, len(edges)))
    for d, edge in enumerate(edges):
        special = np.concatenate([edge, np.nextafter(edge, -np.inf), np.nextafter(edge, np.inf), [-1e9, 1e9]])
        rows = rng.choice(n, size=min(n // 4, 4 * len(special)), replace=False)
        obs[rows, d] = np.resize(special, len(rows))
    return obs.astype(space.dtype)


def exported(model: TabularAlgorithm, tmp_path: Path) -> GreedyPolicy:
    return load(model.export_policy(tmp_path / "policy.npz"))


def assert_same_predictions(model: TabularAlgorithm, policy: GreedyPolicy, obs: np.ndarray) -> None:
    """Batched (the numpy path), in batches of five (the grid's list path) and one by one: equal actions, dtypes
    and shapes."""
    ours, theirs = model.predict(obs, deterministic=True)[0], policy.predict(obs)[0]
    assert ours.dtype == theirs.dtype and ours.shape == theirs.shape
    np.testing.assert_array_equal(theirs, ours)
    for start in range(0, 500, 5):
        np.testing.assert_array_equal(policy.predict(obs[start : start + 5])[0], ours[start : start + 5])
    for single, expected in zip(obs[:1000], ours[:1000], strict=True):
        action, state = policy.predict(single)
        assert state is None and action.dtype == expected.dtype and action.shape == expected.shape
        np.testing.assert_array_equal(action, expected)


@pytest.fixture(scope="module")
def robot() -> PWCQLB:
    return PWCQLB(gym.make(ROBOT), seed=0).learn(2000)


@pytest.fixture(scope="module")
def lake() -> QLearning:
    return QLearning(gym.make("FrozenLake-v1"), seed=0).learn(3000)


# ----------------------------------------------------------------------------- the same actions as the model
def test_robot_policy_equals_the_model_on_10000_observations(robot: PWCQLB, tmp_path: Path) -> None:
    assert robot.policy.tie_break == "most_visited"  # the robot's preset: a tie rule that reads the visits
    policy = exported(robot, tmp_path)
    assert_same_predictions(robot, policy, observations(robot, N_OBSERVATIONS))
    assert policy.meta["algorithm"] == "PWCQLB" and policy.meta["env_id"] == ROBOT


def test_frozenlake_policy_equals_the_model(lake: QLearning, tmp_path: Path) -> None:
    policy = exported(lake, tmp_path)
    assert_same_predictions(lake, policy, observations(lake, N_OBSERVATIONS))
    np.testing.assert_array_equal(policy.q_table, lake.q_table)


@pytest.mark.parametrize("algorithm", [QLearning, QHat, QLB, PWCQ, PWCQLB])
def test_untrained_tables_all_ties_equal_the_model(algorithm: type[TabularAlgorithm], tmp_path: Path) -> None:
    model = algorithm(gym.make(ROBOT), seed=0)
    assert (model.q_table == model.q_table.flat[0]).all()  # every action of every cell tied
    policy = exported(model, tmp_path)
    assert_same_predictions(model, policy, observations(model, 2000, seed=1))
    assert policy.meta["algorithm"] == algorithm.__name__


RULES = {  # spaces of every kind the table holds, each with a tie rule that reads more than the Q-values
    "discrete-offsets": (
        spaces.Discrete(7, start=3),
        spaces.Discrete(4, start=2),
        {"tie_break": "most_visited"},
    ),
    "multidiscrete-multibinary": (
        spaces.MultiDiscrete([3, 4], start=[1, -2]),
        spaces.MultiBinary(3),
        {"tie_break": "most_visited", "tie_tolerance": 1.0},
    ),
    "multibinary-2d": (
        spaces.MultiBinary([2, 2]),
        spaces.MultiDiscrete([2, 3], start=[0, 5]),
        {"uninformed_action": "demonstrated", "uninformed_min_updates": 2},
    ),
    "box-long-rows": (
        spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32),
        spaces.Discrete(40),  # more than SMALL_ROW actions: the row cache's ordered ties
        {"bins": [3, [-1.0, -0.5, 0.0, 0.5, 1.0], 2], "greedy_pessimism": 0.5},
    ),
    "box-unbounded": (
        spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64),
        spaces.Discrete(3),
        {"bins": [[-1.0, 0.0, 2.0]], "tie_break": "most_visited", "uninformed_action": "demonstrated"},
    ),
}


def model_with_ties(observation_space: spaces.Space, action_space: spaces.Space, policy_kwargs: dict) -> QLearning:
    """A model whose table is full of ties (values in {−2, −1, 0}, 0 the start value), with random visit counts and
    demonstrated actions: what the tie rules read."""
    model = QLearning(AnySpaces(observation_space, action_space), policy_kwargs=policy_kwargs, seed=0)
    rng = np.random.default_rng(0)
    model.q_table = rng.integers(-2, 1, size=model.q_table.shape).astype(np.float64)
    model.policy.visits[...] = rng.integers(0, 4, size=model.q_table.shape)
    n_states, n_actions = model.q_table.shape
    shown = rng.choice(n_states, size=n_states // 2, replace=False)
    model.policy.count_demonstrated(shown, rng.integers(n_actions, size=len(shown)))
    return model


@pytest.mark.parametrize("name", list(RULES))
def test_tie_rules_on_every_kind_of_space(name: str, tmp_path: Path) -> None:
    model = model_with_ties(*RULES[name])
    policy = exported(model, tmp_path)
    assert_same_predictions(model, policy, observations(model, 3000))
    if isinstance(model.observation_space, spaces.Box):
        every_cell = model.policy.grid.cells(observations(model, 3000))
        assert len(set(every_cell.tolist())) == model.policy.grid.n_states  # every cell was reached


# ----------------------------------------------------------------------------- shapes, dtypes, errors
@pytest.mark.parametrize("name", list(RULES))
def test_single_and_batch_shapes_and_dtypes(name: str, tmp_path: Path) -> None:
    model = model_with_ties(*RULES[name])
    policy, obs = exported(model, tmp_path), observations(model, 7)
    for given in (obs[0], obs[:1], obs, obs[:0], obs.tolist(), obs[0].tolist()):
        ours, theirs = model.predict(given, deterministic=True)[0], policy.predict(given)[0]
        assert (theirs.shape, theirs.dtype) == (ours.shape, ours.dtype), given
        np.testing.assert_array_equal(policy(given), ours)


def test_discrete_shapes_and_python_ints(lake: QLearning, tmp_path: Path) -> None:
    policy = exported(lake, tmp_path)
    for given in (3, np.int64(3), np.array(3), [3], np.array([3, 5, 15]), np.arange(16)):
        ours, theirs = lake.predict(given, deterministic=True)[0], policy.predict(given)[0]
        assert (theirs.shape, theirs.dtype) == (ours.shape, ours.dtype), given
        np.testing.assert_array_equal(theirs, ours)
    assert policy.predict(3)[0].shape == ()  # 0-d, as SB3's policies give a Discrete action


def same_error(model: TabularAlgorithm, policy: GreedyPolicy, observation: Any) -> str:
    """The model and the exported policy raise the same type of error on ``observation``; the policy's message."""
    with pytest.raises(Exception) as ours:
        model.predict(observation, deterministic=True)
    with pytest.raises(type(ours.value)) as theirs:
        policy.predict(observation)
    return str(theirs.value)


def test_the_same_errors_as_the_model(robot: PWCQLB, lake: QLearning, tmp_path: Path) -> None:
    robot_policy = load(robot.export_policy(tmp_path / "robot.npz"))
    lake_policy = load(lake.export_policy(tmp_path / "lake.npz"))
    for bad in (np.nan, np.inf, -np.inf):
        assert "NaN or infinity" in same_error(robot, robot_policy, np.array([100.0, bad]))
        assert "NaN or infinity" in same_error(robot, robot_policy, np.array([[1.0, 2.0]] * 20 + [[bad, 0.0]]))
    for wrong_shape in (np.zeros(3), np.zeros((2, 3)), np.zeros((1, 1, 2)), np.zeros(())):
        assert "Unexpected observation shape" in same_error(robot, robot_policy, wrong_shape)
    assert "Unexpected observation shape" in same_error(lake, lake_policy, np.zeros((2, 2), dtype=int))
    assert "tuple" in same_error(lake, lake_policy, (3, {}))
    same_error(lake, lake_policy, 16)  # beyond the table: IndexError from both
    same_error(lake, lake_policy, np.array([1, 2, 40]))
    grid_model = model_with_ties(*RULES["multidiscrete-multibinary"])
    same_error(grid_model, exported(grid_model, tmp_path), np.array([4, 0]))  # outside nvec: ValueError from both


def test_the_policy_is_greedy_only(lake: QLearning, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="greedy one only"):
        exported(lake, tmp_path).predict(3, deterministic=False)


# ----------------------------------------------------------------------------- the file
def test_the_file_is_plain_arrays_read_without_pickle(robot: PWCQLB, tmp_path: Path) -> None:
    path = robot.export_policy(tmp_path / "policy")  # .npz appended, as np.savez does
    assert path == tmp_path / "policy.npz" and path.is_file()
    with np.load(path, allow_pickle=False) as archive:
        assert sorted(archive.files) == sorted(FIELDS)
        arrays = {name: archive[name] for name in archive.files}
    assert all(array.dtype.kind in "iufU" for array in arrays.values())
    meta = json.loads(str(arrays["meta"]))
    assert meta["format"] == "sb3-pwcq-policy" and meta["version"] == 1 and meta["cell_kind"] == "box"
    assert meta["observation_space"]["type"] == "Box" and meta["action_space"]["nvec"] == [6, 24, 9]
    assert meta["greedy_rule"]["tie_break"] == "most_visited"
    np.testing.assert_array_equal(arrays["grid_shape"], robot.policy.grid.shape)
    np.testing.assert_array_equal(arrays["grid_edges"], np.concatenate(robot.policy.grid.edges))
    np.testing.assert_array_equal(arrays["q_table"], robot.q_table)
    every_cell = np.arange(robot.policy.grid.n_states)
    np.testing.assert_array_equal(arrays["greedy_index"], robot.policy.greedy_indices(every_cell))


def rewrite(source: Path, target: Path, **changes: Any) -> Path:
    """``source``'s fields with ``changes`` (None: the field dropped), written to ``target``."""
    with np.load(source, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    for name, value in changes.items():
        if value is None:
            del arrays[name]
        else:
            arrays[name] = value
    np.savez(target, **arrays)
    return target


def test_files_that_are_not_a_policy_are_refused(lake: QLearning, tmp_path: Path) -> None:
    good = lake.export_policy(tmp_path / "good.npz")
    meta = json.loads(str(np.load(good)["meta"]))
    (tmp_path / "junk.npz").write_bytes(b"\x00" * 10)
    np.save(tmp_path / "single.npy", np.zeros(3))
    demos = Demonstrations(
        observations=np.zeros(1, dtype=np.int64),
        actions=np.zeros(1, dtype=np.int64),
        rewards=np.zeros(1),
        next_observations=np.ones(1, dtype=np.int64),
        terminated=np.array([True]),
        truncated=np.array([False]),
        observation_space=lake.observation_space,
        action_space=lake.action_space,
    ).save(tmp_path / "demos.npz")
    cases = {
        tmp_path / "missing.npz": "not a readable .npz file",
        tmp_path / "junk.npz": "not a readable .npz file",
        tmp_path / "single.npy": "single array",
        demos: "lacks the field(s)",
        rewrite(good, tmp_path / "no-q.npz", q_table=None): "lacks the field(s) ['q_table']",
        rewrite(good, tmp_path / "format.npz", meta=np.array(json.dumps({**meta, "format": "x"}))): "not an exported",
        rewrite(good, tmp_path / "v2.npz", meta=np.array(json.dumps({**meta, "version": 2}))): "format version 2",
        rewrite(good, tmp_path / "text.npz", meta=np.array("{not json")): "not JSON",
        rewrite(good, tmp_path / "index.npz", greedy_index=np.full(16, 9)): "outside the 4 actions",
        rewrite(good, tmp_path / "short.npz", greedy_index=np.zeros(3, dtype=np.int64)): "3 entries",
        rewrite(good, tmp_path / "float.npz", grid_shape=np.array([16.0])): "expected integers",
        rewrite(good, tmp_path / "q.npz", q_table=np.zeros((16, 3))): "q_table has shape",
        rewrite(good, tmp_path / "edges.npz", grid_edges=np.array([0.0, 1.0])): "no grid_edges",
    }
    pickled = tmp_path / "pickled.npz"
    with np.load(good) as archive:
        arrays = {name: archive[name] for name in archive.files}
    np.savez(pickled, **{**arrays, "q_table": np.array([{"a": 1}], dtype=object)})
    cases[pickled] = "without pickle"
    for path, message in cases.items():
        with pytest.raises(PolicyFormatError, match=None) as error:
            load(path)
        assert message in str(error.value), (path.name, str(error.value))
        assert isinstance(error.value, ValueError)


def test_a_damaged_box_grid_is_refused(robot: PWCQLB, tmp_path: Path) -> None:
    good = robot.export_policy(tmp_path / "good.npz")
    edges = np.concatenate(robot.policy.grid.edges)
    unsorted = rewrite(good, tmp_path / "unsorted.npz", grid_edges=edges[::-1].copy())
    with pytest.raises(PolicyFormatError, match="strictly increasing"):
        load(unsorted)
    with pytest.raises(PolicyFormatError, match="edges for cells"):
        load(rewrite(good, tmp_path / "few.npz", grid_edges=edges[:-1]))


# ----------------------------------------------------------------------------- without torch, SB3 or gymnasium
def run_python(code: str, cwd: Path) -> str:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


#: a finder first on ``sys.meta_path`` that makes ``import torch``, ``stable_baselines3`` and ``gymnasium`` fail:
#: a robot's Python with numpy alone
BLOCK_TORCH_AND_SB3 = """
import sys

class Unavailable:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in ("torch", "stable_baselines3", "gymnasium"):
            raise ImportError(f"{name} is not installed on this robot")
        return None

sys.meta_path.insert(0, Unavailable())
"""


def test_loads_and_predicts_where_torch_and_sb3_cannot_be_imported(robot: PWCQLB, tmp_path: Path) -> None:
    robot.export_policy(tmp_path / "policy.npz")
    obs = observations(robot, 2000, seed=3)
    np.save(tmp_path / "obs.npy", obs)
    out = run_python(
        BLOCK_TORCH_AND_SB3
        + textwrap.dedent(
            """
        for name in ("torch", "stable_baselines3", "gymnasium"):
            try:
                __import__(name)
            except ImportError:
                pass
            else:
                raise SystemExit(f"{name} could be imported")
        import json
        import numpy as np
        from sb3_pwcq.deploy import load

        policy = load("policy.npz")
        obs = np.load("obs.npy", allow_pickle=False)
        single, _ = policy.predict(obs[0])
        heavy = sorted(m for m in sys.modules if m.partition(".")[0] in ("torch", "stable_baselines3", "gymnasium"))
        print(json.dumps({"batch": policy.predict(obs)[0].tolist(), "single": single.tolist(), "heavy": heavy}))
        """
        ),
        tmp_path,
    )
    result = json.loads(out)
    assert result["heavy"] == []
    expected = robot.predict(obs, deterministic=True)[0]
    assert result["batch"] == expected.tolist()
    assert result["single"] == robot.predict(obs[0], deterministic=True)[0].tolist()


def test_the_package_stays_lazy_and_still_registers_the_robot(tmp_path: Path) -> None:
    out = run_python(
        """
        import sys
        import sb3_pwcq
        import sb3_pwcq.deploy
        print(sorted(m for m in ("torch", "stable_baselines3", "pybullet") if m in sys.modules))
        import gymnasium  # `import sb3_pwcq` registered the robot's ids, as it always did
        print("OmniRobotKickoff-v0" in gymnasium.registry)
        from sb3_pwcq import PWCQLB  # the first public name: the algorithms
        print(set(sb3_pwcq.__all__) <= set(dir(sb3_pwcq)), "torch" in sys.modules)
        """,
        tmp_path,
    )
    assert out.split("\n")[:3] == ["[]", "True", "True True"]


# ----------------------------------------------------------------------------- sb3-pwcq export
def test_cli_export_writes_the_policy(lake: QLearning, tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    (tmp_path / "run").mkdir()
    lake.save(tmp_path / "run" / "model.zip")
    main(["export", str(tmp_path / "run" / "model.zip")])
    assert "policy.npz" in capfd.readouterr().out
    obs = np.arange(16)
    np.testing.assert_array_equal(load(tmp_path / "run" / "policy.npz")(obs), lake.predict(obs, deterministic=True)[0])
    main(["export", str(tmp_path / "run" / "model"), "--out", str(tmp_path / "elsewhere" / "lake")])
    assert (tmp_path / "elsewhere" / "lake.npz").is_file()
    main(["export", str(tmp_path / "run" / "model.zip"), "--out", str(tmp_path / "elsewhere")])  # a folder
    assert (tmp_path / "elsewhere" / "policy.npz").is_file()


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["export", "{tmp}/missing.zip"], "does not exist"),
        (["export", "{tmp}/missing.zip", "--out", "{tmp}/x.npz"], "does not exist"),
        (["export", "{model}", "--out", "{a_file}/policy.npz"], "cannot be written"),
    ],
)
def test_cli_export_mistakes_are_one_line(
    argv: list[str], named: str, lake: QLearning, tmp_path: Path, capfd: pytest.CaptureFixture
) -> None:
    lake.save(tmp_path / "model.zip")
    (tmp_path / "a_file").write_text("not a folder")
    argv = [a.format(tmp=tmp_path, model=tmp_path / "model.zip", a_file=tmp_path / "a_file") for a in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capfd.readouterr().err
    assert exit_info.value.code == 2
    assert len(err.splitlines()) == 1 and err.startswith("sb3-pwcq export: error: ") and named in err, err
    assert not list(tmp_path.glob("**/policy.npz"))
