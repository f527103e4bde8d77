"""A robot of your own: a preset given for any id, ``module:Id`` and ``module:Class``, the teacher as the
reference, recordings from a loop of your own (the whole page runs in ``tests/test_own_robot_page.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sb3_pwcq_envs
from sb3_pwcq import Recorder, collect_demonstrations
from sb3_pwcq.builder import as_box_commands, make_controller, registered_id, time_limit
from sb3_pwcq.cli import main
from sb3_pwcq.compare import demonstrator_key
from sb3_pwcq.exposure import read_exposure_csv
from sb3_pwcq.presets import GIVEN, load_preset, read_preset_file, register_preset
from sb3_pwcq.tabular import TabularAlgorithm

SHIPPED = Path(sb3_pwcq_envs.__file__).resolve().parents[1] / "sb3_pwcq" / "presets" / "omni_robot.toml"
MY_PRESET = """
[demonstrations]
controller = "my_teacher:Teacher"

[references]
demonstrator = 123.0

[hyperparameters]
q_init = -100.0
learning_rate = 0.05

[tune.space]
learning_rate = { low = 0.05, high = 0.3, log = true }
"""


@pytest.fixture
def own_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder with a teacher module and a preset, as the working folder; what it registers is undone."""
    (tmp_path / "my_teacher.py").write_text(
        "from sb3_pwcq_envs import SuboptimalController\n\nclass Teacher(SuboptimalController):\n    pass\n"
    )
    (tmp_path / "my_robot.toml").write_text(MY_PRESET)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    before = dict(GIVEN)
    yield tmp_path
    GIVEN.clear()
    GIVEN.update(before)
    sys.modules.pop("my_teacher", None)


def test_a_given_preset_comes_before_the_shipped_one_and_names_its_file(own_folder: Path) -> None:
    assert load_preset("FrozenLake-v1").source is None
    register_preset("some.module:FrozenLake-v1", read_preset_file(own_folder / "my_robot.toml"), "my_robot.toml")
    preset = load_preset("FrozenLake-v1")  # the id's, wherever its module is named
    assert preset.given and preset.source == Path("my_robot.toml")
    assert preset.hyperparameters_for("pwcqlb") == {"q_init": -100.0, "learning_rate": 0.05}
    assert preset.demonstration_controller == "my_teacher:Teacher" and preset.references == {"demonstrator": 123.0}
    assert preset.tune_space == {"learning_rate": {"low": 0.05, "high": 0.3, "log": True}}
    assert not load_preset("OmniRobotKickoff-v0").given  # the shipped ones are untouched


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[hyperparameter]\nq_init = 1\n", r"\['hyperparameter'\] is not a preset table"),
        ("[references]\ndemonstrator = 'fast'\n", "mean steps as a number"),
        ("q_init = = 1\n", "not a readable TOML file"),
    ],
)
def test_a_preset_file_that_is_not_one_is_refused(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        register_preset("FrozenLake-v1", read_preset_file(path), str(path))
    assert "FrozenLake-v1" not in GIVEN


def test_module_colon_names_import_from_the_working_folder(own_folder: Path) -> None:
    env = gym.make("OmniRobotKickoff-v0")
    teacher = make_controller("my_teacher:Teacher", env)
    assert type(teacher).__name__ == "Teacher" and teacher.predict(np.array([300.0, 10.0], np.float32))[0].shape == (3,)
    assert type(make_controller("ExpertController", env)).__name__ == "ExpertController"
    with pytest.raises(ValueError, match="no 'Nope' in my_teacher"):
        make_controller("my_teacher:Nope", env)
    with pytest.raises(ValueError, match="cannot import 'not_here'"):
        make_controller("not_here:Teacher", env)
    assert registered_id("sb3_pwcq_envs:OmniRobotKickoff-v0") == "OmniRobotKickoff-v0"
    assert time_limit("sb3_pwcq_envs:OmniRobotKickoff-v0") == 200


def test_a_preset_without_reference_controllers_measures_its_teacher(own_folder: Path) -> None:
    from sb3_pwcq.experiment import reference_steps

    data = read_preset_file(own_folder / "my_robot.toml")
    register_preset("OmniRobotKickoff-v0", data, "my_robot.toml")
    assert reference_steps("OmniRobotKickoff-v0", n_episodes=2) == {"demonstrator": 123.0}  # given: not measured
    del data["references"]
    register_preset("OmniRobotKickoff-v0", data, "my_robot.toml")
    measured = reference_steps("OmniRobotKickoff-v0", n_episodes=2)
    shipped = {"sub_optimal": "SuboptimalController"}
    GIVEN.pop("OmniRobotKickoff-v0")
    env = gym.make("OmniRobotKickoff-v0")
    from sb3_pwcq.protocol import run_episode

    teacher = make_controller(shipped["sub_optimal"], env)
    lengths = [run_episode(teacher, env, 10_000 if episode == 0 else None)[0] for episode in range(2)]
    assert measured == {"demonstrator": float(np.mean(lengths))}  # the teacher subclasses the slow controller
    assert demonstrator_key("OmniRobotKickoff-v0", measured) == "demonstrator"


def test_train_refuses_a_new_id_without_a_preset_in_one_line(
    own_folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A table on an id without a preset would start above every return of the recording: refused early."""
    env = gym.make("FrozenLake-v1")
    rng = np.random.default_rng(0)

    class Walker:
        def predict(self, observation, deterministic=True):
            return rng.integers(4), None

    collect_demonstrations(env, Walker(), 5, seed=0).save("walks.npz")
    train = ["train", "--algo", "pwcqlb", "--env", "FrozenLake-v1", "--episodes", "2", "--exploit-every", "1"]
    for command in (["--demo-episodes", "3"], ["--demos", "walks.npz", "--set", "q_init=1.0"]):
        with pytest.raises(SystemExit) as stop:
            main([*train, "--out", "out", *command])
        error = capsys.readouterr().err.strip()
        assert stop.value.code == 2 and "--preset" in error and len(error.splitlines()) == 1, error
    assert not (own_folder / "out").exists()


def test_a_recorder_gives_what_collect_demonstrations_gives() -> None:
    env = gym.make("OmniRobotKickoff-v0")
    teacher = sb3_pwcq_envs.SuboptimalController(env)
    expected = collect_demonstrations(env, teacher, 2, seed=3)
    recorder = Recorder(env)
    observation, _ = env.reset(seed=3)
    while recorder.n_episodes < 2:
        action, _ = teacher.predict(observation)
        next_observation, reward, terminated, truncated, _ = env.step(action)
        recorder.step(observation, action, reward, next_observation, terminated, truncated)
        observation = env.reset()[0] if terminated or truncated else next_observation
    recorder.step(observation, [1, 0, 4], -1.0, observation, False, False)  # an unfinished episode: left out
    got = recorder.demonstrations()
    for name in ("observations", "actions", "rewards", "next_observations", "terminated", "truncated"):
        assert np.array_equal(getattr(got, name), getattr(expected, name)), name
    assert got.env_id == "OmniRobotKickoff-v0" and len(recorder.demonstrations(complete_only=False)) == len(got) + 1
    with pytest.raises(ValueError, match="not in the action space"):
        recorder.step(observation, [6, 0, 0], -1.0, observation, False, False)


def test_ctrl_c_while_recording_keeps_the_episodes_and_stops_the_robot() -> None:
    from sb3_pwcq.demonstrations import RecordingInterrupted

    class Robot(gym.Wrapper):
        steps = stops = 0

        def step(self, action):
            Robot.steps += 1
            if Robot.steps == 150:
                raise KeyboardInterrupt
            return super().step(action)

        def stop_motion(self) -> None:
            Robot.stops += 1

    env = Robot(gym.make("OmniRobotKickoff-v0"))
    with pytest.raises(RecordingInterrupted) as interrupted:
        collect_demonstrations(env, sb3_pwcq_envs.SuboptimalController(env), 10, seed=0)
    kept = interrupted.value.demonstrations
    assert Robot.stops == 1 and 1 <= kept.n_episodes < 10 and len(kept) < 150
    assert kept.terminated[-1] or kept.truncated[-1]  # complete episodes only


def test_the_twin_conversion_is_the_env_s_own() -> None:
    env = gym.make("OmniRobotKickoff-v0")
    recording = collect_demonstrations(env, sb3_pwcq_envs.SuboptimalController(env), 1, seed=0)
    converted = as_box_commands(recording, gym.make("OmniRobotKickoffContinuous-v0"))
    assert np.array_equal(converted.actions, sb3_pwcq_envs.action_to_box(recording.actions).astype(np.float32))
    with pytest.raises(ValueError, match="has no action_to_box"):
        as_box_commands(recording, gym.make("Pendulum-v1"))


def test_exposure_files_without_the_stopped_column_still_load(tmp_path: Path) -> None:
    old = tmp_path / "exposure.csv"
    old.write_text(
        "episode,kind,steps,at_limit,success,ball_touches,hard_touches,max_touch_speed_m_s,wall_touch_steps,"
        "outside_steps,lost_steps,max_distance_m,env_steps\n1,learning,12,False,True,0,0,0.0,0,0,0,1.5,12\n"
    )
    (row,) = read_exposure_csv(old)
    assert row.stopped is False and row.steps == 12


def test_a_preset_s_values_reach_the_table(own_folder: Path) -> None:
    register_preset("FrozenLake-v1", read_preset_file(own_folder / "my_robot.toml"), "my_robot.toml")
    from sb3_pwcq import PWCQLB

    model = PWCQLB(gym.make("FrozenLake-v1"))
    assert isinstance(model, TabularAlgorithm) and model.q_init == -100.0 and model.learning_rate == 0.05
