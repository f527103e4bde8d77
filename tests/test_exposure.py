"""Counting exposure per on-line episode: by hand on scripted reports, and on the main job against the world."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import DQN

from sb3_pwcq import QLearning
from sb3_pwcq.callbacks import ExposureMonitor
from sb3_pwcq.exposure import (
    EpisodeCounter,
    ExposureThresholds,
    read_exposure_csv,
    summary_line,
    write_exposure_csv,
)
from sb3_pwcq.protocol import ExploitationTrials

THRESHOLDS = ExposureThresholds(hard_touch_m_s=0.5, lost_distance_m=3.0)


def report(touch: float | None = None, wall: bool = False, outside: bool = False, distance: float = 0.0) -> dict:
    """One step's ``info["exposure"]``; ``touch`` is a touch's closing speed (None: no touch)."""
    return {
        "ball_touch": touch is not None,
        "ball_touch_speed_m_s": touch or 0.0,
        "wall_touch": wall,
        "outside_field": outside,
        "distance_from_start_m": distance,
    }


def test_an_episode_is_counted_as_by_hand() -> None:
    counter = EpisodeCounter(THRESHOLDS)
    steps = [
        report(distance=1.0),
        report(touch=0.3, distance=2.0),  # a touch, gentle
        report(touch=0.0, distance=2.5),  # the same contact goes on: no new touch
        report(distance=3.5),  # lost: farther than 3 m
        report(touch=0.9, wall=True, distance=3.0),  # a new touch, hard; the boards
        report(wall=True, outside=True, distance=2.0),  # lost: beyond the lines
        report(touch=0.5, distance=1.0),  # a touch exactly at the threshold is not hard
    ]
    for step in steps:
        counter.add(step)
    row = counter.finish(4, "trial", at_limit=False, success=True, env_steps=70)
    assert (row.steps, row.ball_touches, row.hard_touches, row.max_touch_speed_m_s) == (7, 3, 1, 0.9)
    assert (row.wall_touch_steps, row.outside_steps, row.lost_steps, row.max_distance_m) == (2, 1, 2, 3.5)
    assert (row.episode, row.kind, row.at_limit, row.success, row.env_steps) == (4, "trial", False, True, 70)


class Scripted(gym.Env):
    """Episodes of ``length`` steps whose step ``t`` reports the ``t``-th of ``script`` (cycled); the last step of an
    episode is a success, except every third episode, which the time limit ends."""

    observation_space = spaces.Discrete(8)
    action_space = spaces.Discrete(2)

    def __init__(self, script: list[dict], length: int = 4, exposure: bool = True) -> None:
        self.script, self.length, self.exposure = script, length, exposure
        self.episodes = 0
        self.exposure_thresholds = {"hard_touch_m_s": 0.5, "lost_distance_m": 3.0}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.t, self.episodes = 0, self.episodes + 1
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        info: dict[str, Any] = {}
        if self.exposure:
            info["exposure"] = self.script[self.t % len(self.script)]
        self.t += 1
        end = self.t == self.length
        timeout = end and self.episodes % 3 == 0
        info["is_success"] = end and not timeout
        return self.t, -1.0, end and not timeout, timeout, info


SCRIPT = [report(distance=1.0), report(touch=0.8, distance=2.0), report(wall=True, distance=4.0), report()]


def monitored_learn(env: gym.Env, episodes: int = 6, every: int = 2) -> tuple[ExposureMonitor, ExploitationTrials]:
    protocol = ExploitationTrials(every=every, max_learning_episodes=episodes)
    monitor = ExposureMonitor(protocol)
    QLearning(env, seed=0).learn(1_000, callback=[protocol, monitor])  # after the protocol: order-proof
    return monitor, protocol


def test_the_monitor_counts_learning_episodes_and_trials_apart_in_the_order_they_ran() -> None:
    monitor, protocol = monitored_learn(Scripted(SCRIPT))
    assert [r.kind for r in monitor.rows] == ["learning", "learning", "trial"] * 3
    assert len(protocol.trials) == 3
    for row in monitor.rows:
        assert (row.steps, row.ball_touches, row.hard_touches, row.wall_touch_steps, row.lost_steps) == (4, 1, 1, 1, 1)
        assert row.max_distance_m == 4.0
    assert [r.episode for r in monitor.rows] == list(range(1, 10))
    assert [r.env_steps for r in monitor.rows] == [4 * i for i in range(1, 10)]
    assert [r.at_limit for r in monitor.rows] == [False, False, True] * 3  # every third episode times out
    assert [r.success for r in monitor.rows] == [True, True, False] * 3


def test_the_monitor_serves_sb3_s_own_algorithms() -> None:
    env = gym.wrappers.TimeLimit(Scripted(SCRIPT, length=50), 4)  # DQN on a one-hot of the Discrete state
    protocol = ExploitationTrials(every=2, max_learning_episodes=4)
    monitor = ExposureMonitor(protocol)
    DQN("MlpPolicy", env, learning_starts=1_000, seed=0).learn(2_000, callback=[monitor, protocol])
    assert [r.kind for r in monitor.rows] == ["learning", "learning", "trial"] * 2
    assert all(r.steps == 4 and r.hard_touches == 1 for r in monitor.rows)


def test_an_env_without_exposure_gets_one_notice_and_rows_of_steps(capsys: pytest.CaptureFixture) -> None:
    monitor, _ = monitored_learn(Scripted(SCRIPT, exposure=False), episodes=4)
    notices = [line for line in capsys.readouterr().out.splitlines() if line.startswith("ExposureMonitor")]
    assert len(notices) == 1 and "counting steps only" in notices[0]
    assert [r.steps for r in monitor.rows] == [4] * 6 and not any(r.ball_touches for r in monitor.rows)


def test_an_explicit_threshold_wins_over_the_env_s() -> None:
    protocol = ExploitationTrials(every=2, max_learning_episodes=2)
    monitor = ExposureMonitor(protocol, thresholds=ExposureThresholds(1.0, math.inf))
    QLearning(Scripted(SCRIPT), seed=0).learn(1_000, callback=[monitor, protocol])
    assert all(r.hard_touches == 0 and r.lost_steps == 0 for r in monitor.rows)


def test_the_csv_round_trips_and_the_summary_says_it_in_one_line(tmp_path: Path) -> None:
    monitor, _ = monitored_learn(Scripted(SCRIPT))
    path = write_exposure_csv(monitor.rows, tmp_path / "exposure.csv")
    assert read_exposure_csv(path) == monitor.rows
    line = summary_line(monitor.rows)
    assert "\n" not in line and line.startswith("exposure over 9 on-line episodes (36 steps): 3 at the limit")
    assert "9 hard touches of 9" in line


@pytest.mark.slow  # the main job at its full size
def test_the_main_job_s_counts_agree_with_the_pybullet_world(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The README's main job at its size (60 demonstrations, 150 episodes, a trial every 5): 150 learning rows and
    30 trial rows, each equal to a count made from the pybullet world after every substep of the learning env."""
    from sb3_pwcq.experiment import TwoPhaseConfig, run_two_phase
    from sb3_pwcq_envs import constants as C
    from sb3_pwcq_envs.go_to_ball import OmniRobotGoToBallEnv

    counts: dict[int, list[dict]] = {}  # per env instance: its episodes' counts
    step, reset = OmniRobotGoToBallEnv.step, OmniRobotGoToBallEnv.reset

    def counted_reset(self: OmniRobotGoToBallEnv, **kwargs: Any) -> Any:
        out = reset(self, **kwargs)
        x, y, _ = self.physics.robot_pose()
        counts.setdefault(id(self), []).append(
            {"start": (x, y), "steps": 0, "touch_steps": [], "wall": 0, "outside": 0, "far": 0.0}
        )
        if not hasattr(self.physics, "_world_substep"):
            bound = self.physics.step_fn

            def substep(physics=self.physics, bound=bound) -> None:
                bound()
                for point in physics.client.getContactPoints(bodyA=physics.robot):
                    if point[9] > 0.0:
                        physics._touched |= {point[2]}

            self.physics._world_substep = self.physics.step_fn = substep
        return out

    def counted_step(self: OmniRobotGoToBallEnv, action: Any) -> Any:
        self.physics._touched = set()
        out = step(self, action)
        episode = counts[id(self)][-1]
        x, y, _ = self.physics.robot_pose()
        episode["steps"] += 1
        episode["touch_steps"].append(self.physics.ball in self.physics._touched)
        episode["wall"] += self.physics.walls in self.physics._touched
        episode["outside"] += abs(x) > C.FIELD_LENGTH / 2 or abs(y) > C.FIELD_WIDTH / 2
        episode["far"] = max(episode["far"], math.hypot(x - episode["start"][0], y - episode["start"][1]))
        return out

    monkeypatch.setattr(OmniRobotGoToBallEnv, "reset", counted_reset)
    monkeypatch.setattr(OmniRobotGoToBallEnv, "step", counted_step)
    result = run_two_phase(TwoPhaseConfig(seed=0), references={"sub_optimal": 0.0})
    rows = result.exposure
    assert [r.kind for r in rows].count("learning") == 150 and [r.kind for r in rows].count("trial") == 30
    learner = max(counts.values(), key=len)  # the learning env (the recording has an env of its own)
    world = [episode for episode in learner if episode["steps"]]
    assert len(world) == len(rows)
    for row, episode in zip(rows, world, strict=True):
        touches = sum(now and not before for before, now in zip([False, *episode["touch_steps"]],
                                                                 episode["touch_steps"], strict=False))
        assert (row.steps, row.ball_touches, row.wall_touch_steps, row.outside_steps) == (
            episode["steps"], touches, episode["wall"], episode["outside"]
        ), row
        assert row.max_distance_m == pytest.approx(episode["far"], abs=1e-4)
    assert sum(r.ball_touches for r in rows) > 0  # the check saw touches
    assert np.isclose(rows[-1].env_steps, sum(r.steps for r in rows))
