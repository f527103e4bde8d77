"""Demonstrations, the supervised phase, the exploitation protocol, presets and the CLI."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.logger import Logger

import sb3_pwcq_envs
from sb3_pwcq import (
    PWCQ,
    PWCQLB,
    DemonstrationFormatError,
    Demonstrations,
    ExploitationTrials,
    QLearning,
    collect_demonstrations,
)
from sb3_pwcq.cli import main
from sb3_pwcq.experiment import read_trials_csv
from sb3_pwcq_envs import SuboptimalController
from tests.test_sb3_citizenship import Recorder
from tests.toy_envs import Chain, Corridor

ROBOT = "OmniRobotKickoff-v0"


@pytest.fixture(scope="module")
def robot_demos() -> Demonstrations:
    env = gym.make(ROBOT)
    return collect_demonstrations(env, SuboptimalController(env), 60, seed=0, reset_options={"ball_within_cm": 400})


def hand_recording() -> Demonstrations:
    """s0 –a0→ s0 (−1), s0 –a1→ s1 (−1): the demonstrator switched inside s0; s1 –a1→ s2 (+10, terminal)."""
    return Demonstrations(
        observation_space=spaces.Discrete(3),
        action_space=spaces.Discrete(2),
        observations=np.array([0, 0, 1]),
        actions=np.array([0, 1, 1]),
        rewards=np.array([-1.0, -1.0, 10.0]),
        next_observations=np.array([0, 1, 2]),
        terminated=np.array([False, False, True]),
        truncated=np.array([False, False, False]),
    )


def test_import_does_not_load_pybullet() -> None:
    code = "import sb3_pwcq, sys; assert 'pybullet' not in sys.modules, 'pybullet imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.slow  # robot_demos: a 60-episode robot recording
def test_record_save_load_round_trip(robot_demos: Demonstrations, tmp_path) -> None:
    assert robot_demos.n_episodes == 60 and robot_demos.env_id == ROBOT
    path = robot_demos.save(tmp_path / "demos.npz")
    loaded = Demonstrations.load(path)
    for name in ("observations", "actions", "rewards", "next_observations", "terminated", "truncated"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(robot_demos, name))
    assert loaded.observation_space == robot_demos.observation_space
    assert loaded.action_space == robot_demos.action_space and loaded.env_id == ROBOT


def corrupt(tmp_path, **changes) -> str:
    demos = hand_recording()
    arrays = {n: getattr(demos, n) for n in ("observations", "actions", "rewards", "next_observations")}
    arrays |= {"terminated": demos.terminated, "truncated": demos.truncated}
    demos.save(tmp_path / "good.npz")
    with np.load(tmp_path / "good.npz") as archive:
        arrays["meta"] = archive["meta"]
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    np.savez(tmp_path / "bad.npz", **arrays)
    return str(tmp_path / "bad.npz")


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        (dict(rewards=None), "lacks the field"),
        (dict(meta=np.array('{"format": "something-else"}')), "not an sb3-pwcq recording"),
        (dict(meta=np.array("not json")), "not JSON"),
        (dict(rewards=np.zeros(5)), "shape"),
        (dict(actions=np.zeros((3, 2))), "shape"),
        (dict(terminated=np.zeros(3, dtype=np.int64)), "dtype"),
        (dict(rewards=np.array(["a", "b", "c"])), "dtype"),
    ],
)
def test_bad_files_are_named(changes: dict, match: str, tmp_path) -> None:
    with pytest.raises(DemonstrationFormatError, match=match):
        Demonstrations.load(corrupt(tmp_path, **changes))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        (dict(observations=np.array([0, -1, 1])), "outside the space"),
        (dict(observations=np.array([0.0, 0.5, 1.0])), "non-integral"),
        (dict(actions=np.array([0, 1, 2])), "outside the space"),
        (dict(rewards=np.array([-1.0, np.nan, 10.0])), "NaN"),
        (dict(rewards=np.array(1.0)), "shape"),
        (dict(meta=np.array('{"format": "sb3-pwcq-demonstrations", "version": 1}')), "space description"),
        (
            dict(
                meta=np.array(
                    '{"format": "sb3-pwcq-demonstrations", "version": 1, "observation_space": '
                    '{"type": "Discrete"}, "action_space": {"type": "Discrete", "n": 2, "start": 0}}'
                )
            ),
            "Damaged space description",
        ),
    ],
)
def test_values_and_spaces_are_checked(changes: dict, match: str, tmp_path) -> None:
    with pytest.raises(DemonstrationFormatError, match=match):
        Demonstrations.load(corrupt(tmp_path, **changes))


def test_a_single_npy_array_is_refused(tmp_path) -> None:
    np.save(tmp_path / "x.npy", np.arange(3))
    with pytest.raises(DemonstrationFormatError, match="single array"):
        Demonstrations.load(tmp_path / "x.npy")


def test_pretrain_then_learn_share_one_tensorboard_run(tmp_path) -> None:
    model = QLearning(Chain(), tensorboard_log=str(tmp_path), seed=0)
    model.pretrain(hand_recording())
    model.learn(200, tb_log_name="online")
    model.learn(200, tb_log_name="second")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["QLearning_1", "second_1"]


def test_not_an_npz_and_pickled_content(tmp_path) -> None:
    (tmp_path / "notes.npz").write_text("hello")
    with pytest.raises(DemonstrationFormatError, match="not a readable"):
        Demonstrations.load(tmp_path / "notes.npz")
    with pytest.raises(DemonstrationFormatError, match="field 'actions' cannot be read without pickle"):
        Demonstrations.load(corrupt(tmp_path, actions=np.array([{}, {}, {}], dtype=object)))


@pytest.mark.slow  # robot_demos: a 60-episode robot recording
def test_pretrain_refuses_other_spaces_before_touching_the_table(robot_demos: Demonstrations) -> None:
    model = QLearning(Chain())
    before = model.q_table.copy()
    with pytest.raises(ValueError, match="observation space"):
        model.pretrain(robot_demos)
    np.testing.assert_array_equal(model.q_table, before)


HAND = dict(learning_rate=0.5, gamma=0.5, visit_decay=0.0)
START = np.array([[6.0, 4.0], [0.0, 0.0], [0.0, 0.0]])


def test_pwc_replay_switch_inside_a_cell_by_hand() -> None:
    # Segment (s0, a0) ends when the demonstrator switches to a1 in s0: U = −1 + .5·Q(s0, a1) = −1 + 2 = 1
    #   → Q(0,0) = 6 + .5(1 − 6) = 3.5   (bootstrapping from Q(s0, a0) itself would give U = 2, Q = 4)
    # Segment (s0, a1) ends on the cell change: U = −1 + .5·max Q(s1,·) = −1 → Q(0,1) = 4 + .5(−1 − 4) = 1.5
    # Segment (s1, a1) ends on termination: U = 10 → Q(1,1) = 5
    model = PWCQ(Chain(), seed=0, **HAND)
    model.q_table = START
    model.pretrain(hand_recording())
    np.testing.assert_array_equal(model.q_table, [[3.5, 1.5], [0.0, 5.0], [0.0, 0.0]])
    assert model.num_timesteps == 0


def test_a_switch_inside_a_cell_bootstraps_from_the_action_switched_to() -> None:
    """README: the target bootstraps from ``Q(s, a_next)``, never from ``Q(s, a)``. Three actions, so that
    ``Q(s, a_next)`` (2) differs from ``Q(s, a)`` (6), from ``max Q(s, ·)`` (8) and from no bootstrap."""
    recording = Demonstrations(
        observation_space=spaces.Discrete(3),
        action_space=spaces.Discrete(3),
        observations=np.array([0, 0, 1]),
        actions=np.array([0, 2, 2]),  # a0 in s0, then a2 in s0 (the switch), then a2 in s1
        rewards=np.array([-1.0, -1.0, 10.0]),
        next_observations=np.array([0, 1, 2]),
        terminated=np.array([False, False, True]),
        truncated=np.array([False, False, False]),
    )
    start = np.array([[6.0, 8.0, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    model = PWCQ(Corridor(3), seed=0, **HAND)
    # the segments: (cell, action, return, discount, steps, next cell, terminated, action switched to)
    assert model._demonstration_segments(recording) == [
        (0, 0, -1.0, 0.5, 1, 0, False, 2),
        (0, 2, -1.0, 0.5, 1, 1, False, -1),
        (1, 2, 10.0, 0.5, 1, 2, True, -1),
    ]
    model.q_table = start
    model.pretrain(recording)
    # (s0, a0): U = −1 + .5·Q(s0, a2) = 0 → Q(0,0) = 6 + .5(0 − 6) = 3   [Q(s0, a0): 4 ; max: 4.5 ; none: 2.5]
    # (s0, a2) → s1: U = −1 + .5·max Q(s1,·) = −1 → Q(0,2) = 2 + .5(−1 − 2) = .5 ; (s1, a2) terminal: Q(1,2) = 5
    np.testing.assert_array_equal(model.q_table, [[3.0, 8.0, 0.5], [0.0, 0.0, 5.0], [0.0, 0.0, 0.0]])
    lower = PWCQLB(Corridor(3), seed=0, **HAND)
    lower.q_table = start
    lower.pretrain(recording)
    # the lower bound takes U < Q at once: Q(0,0) = U = 0 (from Q(s0, a0) it would be 2), Q(0,2) = −1
    np.testing.assert_array_equal(lower.q_table, [[0.0, 8.0, -1.0], [0.0, 0.0, 5.0], [0.0, 0.0, 0.0]])
    per_step = QLearning(Corridor(3), seed=0, **HAND)  # per step: no segment spans a switch
    assert [segment[-1] for segment in per_step._demonstration_segments(recording)] == [-1, -1, -1]


def test_per_step_replay_by_hand() -> None:
    # t0: U = −1 + .5·max(6, 4) = 2 → Q(0,0) = 4 ; t1: U = −1 → Q(0,1) = 1.5 ; t2: U = 10 → Q(1,1) = 5
    model = QLearning(Chain(), seed=0, **HAND)
    model.q_table = START
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    model.pretrain(hand_recording(), n_epochs=1)
    np.testing.assert_array_equal(model.q_table, [[4.0, 1.5], [0.0, 5.0], [0.0, 0.0]])
    assert recorder.dumps[-1]["pretrain/transitions"] == 3 and "pretrain/td_error" in recorder.dumps[-1]


def test_reverse_replay_by_hand() -> None:
    # Latest segment first: (s1, a1) terminal: U = 10 → Q(1,1) = 5
    # (s0, a1) → s1: U = −1 + .5·max Q(s1,·) = 1.5 → Q(0,1) = 4 + .5(1.5 − 4) = 2.75   (chronological: 1.5)
    # (s0, a0), switched to a1 inside s0: U = −1 + .5·Q(s0, a1) = 0.375 → Q(0,0) = 6 + .5(0.375 − 6) = 3.1875
    model = PWCQ(Chain(), seed=0, demo_replay_order="reverse", **HAND)
    model.q_table = START
    model.pretrain(hand_recording())
    np.testing.assert_array_equal(model.q_table, [[3.1875, 2.75], [0.0, 5.0], [0.0, 0.0]])


def test_demo_epochs_is_the_default_number_of_passes() -> None:
    # Pass 1 as in test_per_step_replay_by_hand: [[4, 1.5], [0, 5]]. Pass 2: t0 (s0 → s0): U = −1 + .5·4 = 1
    #   → Q(0,0) = 2.5 ; t1: U = −1 + .5·5 = 1.5 → Q(0,1) = 1.5 ; t2: U = 10 → Q(1,1) = 7.5
    model = QLearning(Chain(), seed=0, demo_epochs=2, **HAND)
    model.q_table = START
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    model.pretrain(hand_recording())
    np.testing.assert_array_equal(model.q_table, [[2.5, 1.5], [0.0, 7.5], [0.0, 0.0]])
    assert recorder.dumps[-1]["pretrain/transitions"] == 6
    model.q_table = START
    model.pretrain(hand_recording(), n_epochs=1)  # an explicit argument wins
    np.testing.assert_array_equal(model.q_table, [[4.0, 1.5], [0.0, 5.0], [0.0, 0.0]])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        (dict(demo_epochs=0), "demo_epochs=0 must be an int ≥ 1"),
        (dict(demo_epochs=1.5), "demo_epochs=1.5 must be an int ≥ 1"),
        (dict(demo_replay_order="backwards"), "demo_replay_order='backwards': choose one of"),
        (dict(exploration_actuators="some"), "exploration_actuators='some'"),
    ],
)
def test_bad_learning_options_are_refused_at_construction(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PWCQLB(Chain(), **options)


@pytest.mark.parametrize("algo_class", [QLearning, PWCQLB])
@pytest.mark.slow  # robot_demos: a 60-episode robot recording
def test_pretraining_alone_reaches_the_ball(algo_class: type, robot_demos: Demonstrations) -> None:
    # No hyperparameter argument: the robot's preset. The floor of 12/20 leaves room for the sensor noise
    # of other seeds while still failing a policy that does not follow the demonstrator.
    env = gym.make(ROBOT)
    model = algo_class(env, seed=0).pretrain(robot_demos)
    successes = 0
    for episode in range(20):
        observation, _ = env.reset(seed=100 + episode)
        done = terminated = False
        while not done:
            observation, _, terminated, truncated, _ = env.step(model.predict(observation, deterministic=True)[0])
            done = terminated or truncated
        successes += terminated
    assert successes >= 12


def test_protocol_thirty_trials_that_do_not_update_the_table() -> None:
    model = QLearning(Chain(), seed=0)
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    protocol = ExploitationTrials(every=5, max_learning_episodes=150)
    model.learn(total_timesteps=10_000, callback=protocol)
    assert len(protocol.trials) == 30 and protocol.learning_episodes == 150
    assert [t.learning_episodes for t in protocol.trials] == list(range(5, 151, 5))
    assert model.num_timesteps == 300  # 150 learning episodes of 2 steps; the trials' steps are not counted
    assert model.policy.visits.sum() == 300  # ... and did not update the table
    # Chain gives no info["is_success"]: its success is unknown (None), not its termination, and unlogged
    assert all(t.steps == 2 and t.success is None and t.episode_return == 9.0 for t in protocol.trials)
    exploit = [d for d in recorder.dumps if "exploit/ep_len" in d]
    assert len(exploit) == 30 and all("exploit/success" not in d for d in exploit)


def test_protocol_needs_one_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    with pytest.raises(ValueError, match="n_envs=1"):
        QLearning(make_vec_env(Chain, n_envs=2)).learn(100, callback=ExploitationTrials())


TINY = ["--env", ROBOT, "--demo-episodes", "2", "--episodes", "4", "--exploit-every", "2", "--no-progress"]


@pytest.mark.slow  # two CLI training runs, then evaluate and show
def test_cli_train_writes_every_file_and_is_deterministic(tmp_path) -> None:
    for name in ("a", "b"):
        main(["train", "--algo", "pwcqlb", "--seed", "3", "--out", str(tmp_path / name), *TINY])
    out = tmp_path / "a"
    for name in ("model.zip", "demonstrations.npz", "exploit.csv", "learning_curve.png", "policy_map.png"):
        assert (out / name).stat().st_size > 0, name
    assert list((out / "tensorboard").rglob("events.out.tfevents.*"))
    assert len(read_trials_csv(out / "exploit.csv")) == 2
    assert (out / "exploit.csv").read_bytes() == (tmp_path / "b" / "exploit.csv").read_bytes()
    np.testing.assert_array_equal(
        Demonstrations.load(out / "demonstrations.npz").actions,
        Demonstrations.load(tmp_path / "b" / "demonstrations.npz").actions,
    )
    main(["evaluate", str(out / "model.zip"), "--episodes", "2"])
    main(["show", str(out / "model.zip")])
    assert (out / "policy_map.png").exists()


@pytest.mark.slow  # a CLI training run; robot_demos
def test_cli_overrides_and_reused_demos(tmp_path, robot_demos: Demonstrations) -> None:
    robot_demos.save(tmp_path / "demos.npz")
    args = ["train", "--algo", "qhat", "--demos", str(tmp_path / "demos.npz"), "--out", str(tmp_path / "run")]
    main([*args, *TINY, "--set", "exploration_delta=[0, 1, 0]", "--set", "q_init=50"])
    from sb3_pwcq import load_model

    model = load_model(tmp_path / "run" / "model.zip")
    assert model.exploration_delta == [0, 1, 0] and model.q_init == 50 and model.algorithm_name == "QHat"
    with pytest.raises(SystemExit, match=r"^2$"):  # argparse: invalid choice
        main(["train", "--algo", "a2c", "--out", str(tmp_path / "x")])


def test_module_entry_point() -> None:
    result = subprocess.run([sys.executable, "-m", "sb3_pwcq", "--help"], capture_output=True, text=True, check=True)
    assert "train" in result.stdout and "evaluate" in result.stdout


@pytest.mark.slow  # robot_demos: a 60-episode robot recording
def test_minari_round_trip(robot_demos: Demonstrations, tmp_path, monkeypatch) -> None:
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    small = Demonstrations.load(robot_demos.save(tmp_path / "d.npz"))
    dataset = small.to_minari("sb3pwcq/robot/demo-v0")
    back = Demonstrations.from_minari(dataset)
    for name in ("observations", "actions", "rewards", "next_observations", "terminated", "truncated"):
        np.testing.assert_array_equal(getattr(back, name), getattr(small, name))
    assert back.n_episodes == 60
    model = PWCQLB(gym.make(ROBOT), q_init=-100.0)
    model.pretrain(back)  # a Minari recording bootstraps a model
    assert model.policy.visits.sum() > 0


def test_an_env_table_names_only_the_files_ids(tmp_path, monkeypatch) -> None:
    from sb3_pwcq import presets

    (tmp_path / "robot.toml").write_text(
        'env_ids = ["A-v0"]\n[hyperparameters]\ngamma = 0.9\n[env_hyperparameters."B-v0"]\ngamma = 0.5\n'
    )
    monkeypatch.setattr(presets, "PRESET_DIR", tmp_path)
    with pytest.raises(ValueError, match=r"\[env_hyperparameters\] names \['B-v0'\]"):
        presets.load_preset("A-v0")


def test_the_robot_preset_is_the_recommended_configuration_with_its_departures_named() -> None:
    from sb3_pwcq.learners import TABULAR, learner_class
    from sb3_pwcq.presets import load_preset

    preset = load_preset("OmniRobotGoToBall-v0")  # the any-bearing task's
    pwcqlb = preset.hyperparameters_for("pwcqlb")
    assert "policy_kwargs" not in preset.per_algorithm  # a keyword table, not an algorithm's section
    assert pwcqlb["policy_kwargs"] == {"tie_break": "most_visited"}
    assert "demo_replay_order" not in pwcqlb and "demo_epochs" not in pwcqlb  # the paper's: chronological, once
    for kickoff_id in sb3_pwcq_envs.KICKOFF_IDS:  # the paper's task: the same values but its reverse replay
        for algo in TABULAR:
            theirs = load_preset(kickoff_id).hyperparameters_for(algo)
            assert theirs == {**preset.hyperparameters_for(algo), "demo_replay_order": "reverse", "demo_epochs": 10}
    assert (pwcqlb["learning_rate"], pwcqlb["visit_decay"], pwcqlb["exploration_delta"]) == (0.05, 0.0, [2, 1, 2])
    eps = (pwcqlb["exploration_initial_eps"], pwcqlb["exploration_final_eps"], pwcqlb["exploration_fraction"])
    assert eps == (0.45, 0.3, 0.9)
    assert preset.hyperparameters_for("qhat")["q_init"] == 1000.0
    model = learner_class("pwcqlb")(gym.make(ROBOT), **pwcqlb)  # the bins still come from the env's hook
    assert model.policy.tie_break == "most_visited" and model.policy.grid.n_states == 120


@pytest.mark.slow  # two two-phase runs: the README's and the CLI's
def test_the_readme_two_phase_snippet_is_the_cli_main_job(tmp_path, monkeypatch) -> None:
    """The README's Python snippet and ``sb3-pwcq train`` (both with the preset) give the same trials and
    table bit for bit; run here with 3 demonstrations and 10 learning episodes instead of 60 and 150."""
    from pathlib import Path

    from sb3_pwcq import PWCQLB

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    block = readme.split("<!-- two-phase snippet:", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    block = block.replace("n_episodes=60", "n_episodes=3").replace("150", "10")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)  # the README's own code
    argv = ["train", "--demo-episodes", "3", "--episodes", "10", "--seed", "0", "--out", "cli", "--no-progress"]
    main(argv)
    cli_trials = read_trials_csv(tmp_path / "cli" / "exploit.csv")
    assert [t.as_row() for t in scope["protocol"].trials] == [t.as_row() for t in cli_trials]
    cli_model = PWCQLB.load(tmp_path / "cli" / "model.zip")
    np.testing.assert_array_equal(scope["model"].q_table, cli_model.q_table)
    assert scope["model"].learning_rate == 0.05  # the preset reached the Python constructor


def imitation_style(demos: Demonstrations) -> list[dict]:
    """The recording as ``imitation``-style trajectories: obs with T + 1 rows, acts, rews, terminal."""
    trajectories = []
    for episode in demos.episodes():
        observations = np.concatenate([demos.observations[episode], demos.next_observations[episode][-1:]])
        terminal = bool(demos.terminated[episode][-1])
        trajectories.append(
            {"obs": observations, "acts": demos.actions[episode], "rews": demos.rewards[episode], "terminal": terminal}
        )
    return trajectories


@pytest.mark.parametrize("form", ["Demonstrations", "npz path", "trajectories"])
def test_demonstrations_in_the_constructor_are_replayed_by_the_first_learn(form: str, tmp_path) -> None:
    demos = hand_recording()
    source = {
        "Demonstrations": demos,
        "npz path": str(demos.save(tmp_path / "demos.npz")),
        "trajectories": imitation_style(demos),
    }[form]
    model = PWCQ(Chain(), seed=0, demonstrations=source, **HAND)
    model.q_table = START
    recorder = Recorder()
    model.set_logger(Logger(folder=None, output_formats=[recorder]))
    model.learn(total_timesteps=0)  # replays, takes no step
    np.testing.assert_array_equal(model.q_table, [[3.5, 1.5], [0.0, 5.0], [0.0, 0.0]])  # as pretrain() by hand
    assert recorder.dumps[0]["pretrain/transitions"] == 3
    model.learn(total_timesteps=0, reset_num_timesteps=False)  # not twice
    np.testing.assert_array_equal(model.q_table, [[3.5, 1.5], [0.0, 5.0], [0.0, 0.0]])


def test_trajectories_of_the_wrong_shape_or_source_are_named() -> None:
    bad = [{"obs": np.array([0, 1]), "acts": np.array([0, 1]), "rews": np.array([-1.0, 1.0]), "terminal": True}]
    with pytest.raises(DemonstrationFormatError, match="2 observations for 2 actions"):
        PWCQ(Chain(), demonstrations=bad)
    with pytest.raises(DemonstrationFormatError, match="has no 'rews'"):
        PWCQ(Chain(), demonstrations=[{"obs": np.array([0, 1]), "acts": np.array([0]), "terminal": True}])
    with pytest.raises(TypeError, match="demonstrations=int: pass a Demonstrations"):
        PWCQ(Chain(), demonstrations=3)
    with pytest.raises(ValueError, match="observation space"):
        PWCQ(gym.make(ROBOT), demonstrations=hand_recording())  # other spaces: refused at construction


def test_a_start_above_every_demonstrated_return_warns_with_the_fix() -> None:
    # hand_recording's only episode returns −1 − .5 + .25·10 = 1 at γ = .5: a table at 2 ignores it
    with pytest.warns(UserWarning, match=r"starts at 2, above every discounted return .* \(best 1.0\).*q_init"):
        PWCQ(Chain(), q_init=2.0, **HAND).pretrain(hand_recording())
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        PWCQ(Chain(), q_init=0.0, **HAND).pretrain(hand_recording())  # below the best return: no warning


def test_demo_rule_standard_averages_the_demonstrations_then_learns_with_the_lower_bound() -> None:
    # The lower bound (the paper) on hand_recording from START: (s0, a0): U = −1 + .5·Q(s0, a1) = 1 < 6 → 1;
    # (s0, a1): U = −1 + .5·max Q(s1,·) = −1 < 4 → −1 ; (s1, a1): U = 10 ≥ 0 → 5
    paper = PWCQLB(Chain(), seed=0, **HAND)
    paper.q_table = START
    paper.pretrain(hand_recording())
    np.testing.assert_array_equal(paper.q_table, [[1.0, -1.0], [0.0, 5.0], [0.0, 0.0]])
    # demo_rule="standard": Watkins' rule in the supervised phase, as PWCQ's by hand above
    averaged = PWCQLB(Chain(), seed=0, demo_rule="standard", **HAND)
    averaged.q_table = START
    averaged.pretrain(hand_recording())
    np.testing.assert_array_equal(averaged.q_table, [[3.5, 1.5], [0.0, 5.0], [0.0, 0.0]])
    assert type(averaged.rule).__name__ == "LowerBoundRule"  # the on-line phase keeps the algorithm's rule
    with pytest.raises(ValueError, match="demo_rule='minimax'"):
        PWCQLB(Chain(), demo_rule="minimax")
