"""Pictures of a learned table: valid PNGs, tensorboard images, a rollout GIF and the ``show`` command's body."""

from __future__ import annotations

import functools
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_pwcq import PWCQLB, QLearning, pictures
from sb3_pwcq.pictures import log_pictures, policy_map, q_value_heatmap, record_rollout, save_pictures, show
from sb3_pwcq_envs.actions import command_to_action

ROBOT = "OmniRobotGoToBall-v0"


@pytest.fixture(scope="module")
def robot_model() -> PWCQLB:
    return PWCQLB(gym.make(ROBOT), seed=0).learn(total_timesteps=3000)


@pytest.fixture(scope="module")
def lake_model() -> QLearning:
    return QLearning(gym.make("FrozenLake-v1", is_slippery=False), seed=0).learn(total_timesteps=2000)


def assert_valid_png(path: Path, min_width: int = 400, min_height: int = 300) -> None:
    assert path.is_file() and path.stat().st_size > 0
    with Image.open(path) as image:
        image.verify()  # raises on a truncated or corrupt file
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.width >= min_width and image.height >= min_height


def test_robot_model_gets_a_policy_map_and_a_heat_map(robot_model: PWCQLB, tmp_path: Path) -> None:
    paths = save_pictures(robot_model, tmp_path)
    assert [p.name for p in paths] == ["policy_map.png", "q_values.png"]
    for path in paths:
        assert_valid_png(path)


def test_lake_model_gets_only_a_heat_map(lake_model: QLearning, tmp_path: Path) -> None:
    paths = save_pictures(lake_model, tmp_path / "lake")
    assert [p.name for p in paths] == ["q_values.png"]
    assert_valid_png(paths[0])
    with pytest.raises(ValueError, match="2-D distance × angle grid"):
        policy_map(lake_model)


def test_policy_map_needs_the_robot_actuators(tmp_path: Path) -> None:
    # a 2-D Box grid, but Discrete(3) actions: no speed/direction/rotation to draw
    model = QLearning(gym.make("MountainCar-v0"), policy_kwargs=dict(bins=[4, 3]), seed=0)
    with pytest.raises(ValueError, match="3 actuators"):
        policy_map(model)
    q_value_heatmap(model).savefig(tmp_path / "q_values.png")  # the heat map still works (2-D, with edges)
    assert_valid_png(tmp_path / "q_values.png")


def test_policy_map_draws_directions_in_the_robot_frame() -> None:
    # every cell's greedy action: 60 % speed, straight left (90°), +10 % rotation; every cell visited
    model = PWCQLB(gym.make(ROBOT), seed=0)
    table = np.zeros(model.q_table.shape)
    left = model.policy.codec.to_index(command_to_action([60, 90, 10])[None])[0]
    table[:, left] = 1.0
    model.q_table = table
    model.policy.visits[:, left] = 1
    figure = policy_map(model)
    (arrows,) = [c for c in figure.axes[0].collections if hasattr(c, "U")]
    assert len(arrows.U) == model.policy.grid.n_states
    # left in the robot frame (ahead = up, counter-clockwise) is screen left
    np.testing.assert_allclose(arrows.U, -1.0, atol=1e-9)
    np.testing.assert_allclose(arrows.V, 0.0, atol=1e-9)
    labels = {t.get_text() for t in figure.axes[0].texts}
    assert labels == {"+10"}


def test_log_pictures_writes_tensorboard_images(tmp_path: Path) -> None:
    model = PWCQLB(gym.make(ROBOT), seed=0, tensorboard_log=str(tmp_path)).learn(total_timesteps=50)
    log_pictures(model, step=7)
    (events,) = tmp_path.rglob("events.out.tfevents.*")
    accumulator = EventAccumulator(str(events.parent), size_guidance={"images": 0})
    accumulator.Reload()
    assert set(accumulator.Tags()["images"]) == {"pictures/policy_map", "pictures/q_values"}
    (image,) = accumulator.Images("pictures/policy_map")
    assert image.step == 7 and image.width > 300


def test_log_pictures_without_tensorboard_does_not_fail(lake_model: QLearning, tmp_path: Path) -> None:
    """Without a tensorboard output the pictures are recorded for tensorboard only: the other outputs show
    nothing of them, nothing fails, and every figure is closed."""
    import io

    import matplotlib.pyplot as plt
    from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, JSONOutputFormat, KVWriter, Logger

    class Recorder(KVWriter):
        def __init__(self) -> None:
            self.dumps: list[tuple[dict, dict, int]] = []

        def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
            self.dumps.append((dict(key_values), dict(key_excluded), step))

    text, recorder = io.StringIO(), Recorder()
    outputs = [
        HumanOutputFormat(text),
        CSVOutputFormat(str(tmp_path / "p.csv")),
        JSONOutputFormat(str(tmp_path / "p.json")),
    ]
    saved_logger = lake_model.logger
    lake_model.set_logger(Logger(folder=None, output_formats=[*outputs, recorder]))
    open_figures = plt.get_fignums()
    try:
        lake_model.logger.record("train/marker", 1.0)
        log_pictures(lake_model)  # the logger has no tensorboard output
    finally:
        lake_model.set_logger(saved_logger)
        for output in outputs:
            output.close()
    ((values, excluded, step),) = recorder.dumps  # one dump, at the model's step
    assert step == lake_model.num_timesteps == 2000
    assert set(values) == {"train/marker", "pictures/q_values"}  # FrozenLake: no policy map
    assert set(excluded["pictures/q_values"]) == {"stdout", "log", "json", "csv"}
    assert "marker" in text.getvalue() and "pictures" not in text.getvalue()
    assert "pictures" not in (tmp_path / "p.csv").read_text() and "pictures" not in (tmp_path / "p.json").read_text()
    assert plt.get_fignums() == open_figures  # the figure was closed after the dump


def test_record_rollout_writes_an_animated_gif(robot_model: PWCQLB, tmp_path: Path) -> None:
    env = gym.make(ROBOT, render_mode="rgb_array")
    path = record_rollout(robot_model, env, tmp_path / "rollout.gif", max_steps=10)
    env.close()
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert 1 < gif.n_frames <= 11


def test_record_rollout_needs_rgb_frames(robot_model: PWCQLB, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="rgb_array"):
        record_rollout(robot_model, gym.make(ROBOT), tmp_path / "rollout.gif")


def test_show_writes_the_pictures_next_to_the_model(robot_model: PWCQLB, tmp_path: Path) -> None:
    robot_model.save(tmp_path / "robot.zip")
    paths = show(str(tmp_path / "robot.zip"))
    assert paths == [tmp_path / "policy_map.png", tmp_path / "q_values.png"]
    for path in paths:
        assert_valid_png(path)


def test_show_with_algo_out_dir_and_video(robot_model: PWCQLB, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    robot_model.save(tmp_path / "robot.zip")
    # a short episode keeps the test fast; show's own wiring is what is tested
    monkeypatch.setattr(pictures, "record_rollout", functools.partial(record_rollout, max_steps=3))
    out = tmp_path / "out"
    paths = show(str(tmp_path / "robot.zip"), out_dir=str(out), video=True)
    assert paths == [out / "policy_map.png", out / "q_values.png", out / "rollout.gif"]
    with Image.open(out / "rollout.gif") as gif:
        assert gif.n_frames > 1


def test_show_loads_with_the_saving_class(lake_model: QLearning, tmp_path: Path) -> None:
    lake_model.save(tmp_path / "lake.zip")
    assert show(str(tmp_path / "lake.zip")) == [tmp_path / "q_values.png"]
    with pytest.raises(ValueError, match="was not saved by sb3-pwcq"):
        from stable_baselines3 import PPO

        PPO("MlpPolicy", "CartPole-v1", n_steps=64, device="cpu").save(tmp_path / "ppo.zip")
        show(str(tmp_path / "ppo.zip"))
