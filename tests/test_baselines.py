"""The deep baselines of issue 26: RLPD's SAC (its two buffers, LayerNorm critics, update-to-data ratio, save/load),
the budget read from the Figure 2 grid, the harness's runs and their resume, the tuning and the table. Tiny
budgets only: nothing here learns anything."""

from __future__ import annotations

import argparse
import csv
import importlib
import re
import statistics
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_pwcq import builder, fair_fight, learners, stats, tuned
from sb3_pwcq.deep import DemoReplayBuffer, DemoSAC, DemoTD3, LayerNormContinuousCritic
from sb3_pwcq.demonstrations import Demonstrations
from sb3_pwcq.protocol import trial_x

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "data"
MARK = 1000.0  # the reward of every recorded transition here: no on-line step earns it
SMALL = {"net_arch": [32, 32], "batch_size": 64}


def harness(name: str = "headline.baselines") -> Any:
    """A script of ``benchmarks/`` (its folder on ``sys.path``, as the spawned workers need it)."""
    if str(ROOT / "benchmarks") not in sys.path:
        sys.path.insert(0, str(ROOT / "benchmarks"))
    return importlib.import_module(name)


def marked_recording(env: gym.Env, n: int = 300) -> Demonstrations:
    """``n`` recorded steps in ``env``'s spaces, each with reward :data:`MARK`, an episode end every 100."""
    obs = np.zeros((n, *env.observation_space.shape), np.float32)
    return Demonstrations(
        observation_space=env.observation_space,
        action_space=env.action_space,
        observations=obs,
        actions=np.full((n, *env.action_space.shape), 0.5, np.float32),
        rewards=np.full(n, MARK),
        next_observations=obs,
        terminated=np.zeros(n, bool),
        truncated=np.arange(n) % 100 == 99,
    )


def small_sac(env: gym.Env, demos: Demonstrations | None = None, **kwargs: Any) -> DemoSAC:
    options = {"learning_starts": 20, "batch_size": 64, "policy_kwargs": {"net_arch": [16, 16]}, "seed": 0}
    return DemoSAC("MlpPolicy", env, demonstrations=demos, device="cpu", **{**options, **kwargs})


# ----------------------------------------------------------------------------------------------- RLPD's SAC
@pytest.mark.parametrize(("batch", "fraction", "recorded"), [(64, 0.5, 32), (65, 0.5, 32), (10, 0.25, 2), (8, 1.0, 8)])
def test_a_sample_is_half_recorded(batch: int, fraction: float, recorded: int) -> None:
    """Counted by the mark: exactly ``round(batch × demo_fraction)`` rows from the recording, the rest on-line."""
    env = gym.make("Pendulum-v1")
    buffer = DemoReplayBuffer(1000, env.observation_space, env.action_space, "cpu", demo_fraction=fraction)
    assert buffer.set_demonstrations(marked_recording(env)) == 300 and buffer.demo_size == 300
    for _ in range(50):
        buffer.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1)), np.array([-1.0]), np.array([0.0]), [{}])
    for _ in range(5):
        rewards = buffer.sample(batch).rewards.numpy().ravel()
        assert (rewards == MARK).sum() == recorded and (rewards == -1.0).sum() == batch - recorded
        assert np.all(rewards[batch - recorded :] == MARK)  # on-line rows first, then the recorded ones
    assert buffer.size() == 50  # the recording is not in the on-line part


def test_the_recorded_part_fills_a_batch_until_there_is_on_line_data_and_is_none_without_a_recording() -> None:
    env = gym.make("Pendulum-v1")
    buffer = DemoReplayBuffer(100, env.observation_space, env.action_space, "cpu")
    buffer.set_demonstrations(marked_recording(env))
    assert np.all(buffer.sample(16).rewards.numpy() == MARK)
    plain = DemoReplayBuffer(100, env.observation_space, env.action_space, "cpu")
    plain.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1)), np.array([-1.0]), np.array([0.0]), [{}])
    assert plain.demo_rows(16) == 0 and np.all(plain.sample(16).rewards.numpy() == -1.0)
    with pytest.raises(ValueError, match="demo_fraction"):
        DemoReplayBuffer(100, env.observation_space, env.action_space, "cpu", demo_fraction=1.5)


def test_the_recording_goes_in_with_sb3s_scaled_actions_and_its_ends() -> None:
    """Pendulum's torque is in [-2, 2]: a recorded 0.5 is stored as SAC stores it, 0.25; a time-limit end is a
    timeout (it bootstraps)."""
    env = gym.make("Pendulum-v1")
    model = small_sac(env, marked_recording(env))
    demos = model.replay_buffer.demos
    np.testing.assert_allclose(demos.actions[:, 0, 0], 0.25)
    assert demos.dones[:, 0].sum() == 3 and demos.timeouts[:, 0].sum() == 3
    assert model.demonstrations is None  # the buffer holds it, not the model (nor its saved file)


def test_the_critics_have_layer_norm_after_every_hidden_layer_and_the_actor_none() -> None:
    env = gym.make("Pendulum-v1")
    for model in (small_sac(env), DemoTD3("MlpPolicy", env, policy_kwargs={"net_arch": [16, 8]}, device="cpu")):
        for critic in (model.critic, model.critic_target):
            assert isinstance(critic, LayerNormContinuousCritic) and len(critic.q_networks) == 2
            for q_net in critic.q_networks:
                kinds = [type(layer).__name__ for layer in q_net]
                assert kinds[:-1] == ["Linear", "LayerNorm", "ReLU"] * (len(kinds) // 3) and kinds[-1] == "Linear"
                widths = [m.normalized_shape for m in q_net if isinstance(m, th.nn.LayerNorm)]
                assert widths in ([(16,)] * 2, [(16,), (8,)])
        assert not any(isinstance(m, th.nn.LayerNorm) for m in model.actor.modules())


@pytest.mark.parametrize("gradient_steps", [1, 3])
def test_the_update_to_data_ratio_is_gradient_steps_per_env_step(gradient_steps: int) -> None:
    env = gym.make("Pendulum-v1")
    model = small_sac(env, marked_recording(env), gradient_steps=gradient_steps, learning_starts=50)
    model.learn(150)
    assert model.num_timesteps == 150
    assert model._n_updates == (150 - 50) * gradient_steps  # one rollout of one step, then that many updates


def test_a_recording_sac_saves_and_loads_with_its_two_buffers(tmp_path: Path) -> None:
    env = gym.make("Pendulum-v1")
    model = small_sac(env, marked_recording(env), gradient_steps=2)
    model.learn(100)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = DemoSAC.load(tmp_path / "model.zip", env=env, device="cpu")
    assert isinstance(loaded.critic, LayerNormContinuousCritic) and loaded.demo_fraction == 0.5
    assert loaded.gradient_steps == 2 and loaded.replay_buffer.demo_size == 0  # SB3's: the buffer is apart
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    assert loaded.replay_buffer.demo_size == 300 and loaded.replay_buffer.size() == 100
    observations = np.random.default_rng(0).uniform(-1, 1, (8, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
    assert (loaded.replay_buffer.sample(64).rewards == MARK).sum() == 32
    loaded.learn(50, reset_num_timesteps=False)  # and learns on


# ----------------------------------------------------------------------------------------------- the budget
def test_the_budget_is_the_reported_pwcqlb_runs_mean_env_steps() -> None:
    """From the committed grid: each run's ``total_env_steps`` is its recording + learning + trials (the trials
    file says the same), and 1× is their mean over seeds 0-19 of PWC-Q_LB on the kick-off id."""
    with (DATA / fair_fight.GRID_DATA / "runs.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["name"] == "pwcqlb" and r["env"] == learners.KICKOFF]
    assert sorted(int(r["seed"]) for r in rows) == list(range(20))
    with (DATA / fair_fight.GRID_DATA / "trials.csv").open(newline="") as handle:
        trials = [t for t in csv.DictReader(handle) if t["name"] == "pwcqlb" and t["env"] == learners.KICKOFF]
    for row in rows:
        mine = [t for t in trials if t["seed"] == row["seed"]]
        counted = int(row["demo_steps"]) + int(mine[-1]["learning_timesteps"]) + sum(int(t["steps"]) for t in mine)
        assert counted == int(row["total_env_steps"])
    mean = statistics.mean(int(r["total_env_steps"]) for r in rows)
    assert fair_fight.budget_steps(DATA) == round(mean) == 27_860
    assert fair_fight.budget_steps(DATA, "10x") == round(10 * mean)


@pytest.mark.slow  # the reference controllers' 40 episodes on the robot
def test_the_recording_and_the_references_are_the_grids() -> None:
    """``sac_demos`` learns from the tabular run's recording of its seed (the grid's demo steps), the bars come
    from ``reference_steps`` of the kick-off id (the grid's ``references.json``)."""
    from sb3_pwcq.experiment import reference_steps

    grid = {(r["seed"]): r["demo_steps"] for r in fair_fight.pwcqlb_runs(DATA)}
    assert len(fair_fight.recording(3)) == grid[3]
    assert reference_steps(learners.KICKOFF) == fair_fight.grid_references(DATA)


def test_the_recording_enters_sac_demos_as_it_sees_the_robot() -> None:
    """Observations through PolarFeatures, each discrete action as its box command, rewards and ends kept."""
    from sb3_pwcq_envs.actions import action_to_box

    method = learners.LEARNERS["sac_demos"]
    env = builder.make_env(method)
    demos = fair_fight.recording(0, 2)
    model = builder.build_model(
        method, env, 0, builder.model_kwargs(method, SMALL, 100), builder.as_box_commands(demos, env)
    )
    buffer, n = model.replay_buffer.demos, len(demos)
    assert buffer.size() == n
    polar = env.get_wrapper_attr("observation")
    np.testing.assert_allclose(buffer.observations[:, 0], [polar(o) for o in demos.observations], atol=1e-6)
    np.testing.assert_allclose(buffer.actions[:, 0], action_to_box(demos.actions), atol=1e-6)
    np.testing.assert_array_equal(buffer.rewards[:, 0], demos.rewards)
    env.close()


# ----------------------------------------------------------------------------------------------- runs
def run_args(tmp_path: Path, **overrides: Any) -> argparse.Namespace:
    args = harness().build_parser().parse_args(["run", "--out", str(tmp_path / "out")])
    args.data, args.no_progress = tmp_path / "data", True
    for key, value in overrides.items():
        setattr(args, key, value)
    return args


TINY = {
    "ppo": {"net_arch": [16, 16], "n_steps": 256, "batch_size": 64},
    "sac": SMALL,
    "td3": SMALL,
    "dqn": {"net_arch": [16, 16]},
    "pwc_dqn": {"net_arch": [16, 16]},
    "sac_demos": {**SMALL, "gradient_steps": 2},
}


@pytest.mark.slow  # a learning run of each deep learner, in worker processes
def test_a_tiny_run_of_each_method_writes_its_runs_csv_row_and_trials(tmp_path: Path) -> None:
    baselines = harness()
    # 1,600 steps: at least one trial (after 5 learning episodes of at most 200), a 2-episode recording included
    specs = [fair_fight.RunSpec(m, 0, "1x", 1600, hp, "tiny", demo_episodes=2) for m, hp in TINY.items()]
    results = baselines.run_all(specs, run_args(tmp_path, workers=2, checkpoint_every=0))
    assert not [r for r in results if not isinstance(r, dict)]
    rows = {r["algorithm"]: r for r in baselines.read_runs(tmp_path / "data")}
    assert sorted(rows) == sorted(TINY)
    required = ["algorithm", "env_id", "budget", "seed", "last10_mean", "late_timeouts", "env_steps"]
    required += ["steps_to_beat_demonstrator", "steps_to_expert_level", "wall_seconds"]
    for method, row in rows.items():
        assert all(key in row for key in required)
        assert (row["env_id"], row["budget"], row["seed"]) == (learners.LEARNERS[method].env_id, "1x", "0")
        trials = baselines.read_run_trials(tmp_path / "data", row)
        assert len(trials) == int(row["trials"]) >= 1
        assert 1600 <= int(row["env_steps"]) < 1600 + 200  # the budget, and at most the trial under way
        assert float(row["last10_mean"]) == pytest.approx(np.mean([t["steps"] for t in trials][-10:]))
        demo = int(row["demo_steps"])
        assert (demo > 0) == (method == "sac_demos")
        assert [t["env_steps"] for t in trials] == trial_x(trials, demo)
        assert trials[0]["env_steps"] == demo + trials[0]["learning_timesteps"]
    # finished runs are read back, not rerun
    again = baselines.run_all(specs[:1], run_args(tmp_path, workers=1, checkpoint_every=0))
    (first,) = [r for r in results if r["summary"]["method"] == specs[0].method]
    assert again[0]["summary"]["wall_seconds"] == first["summary"]["wall_seconds"]


@pytest.mark.slow  # three SAC learning runs
def test_an_interrupted_run_resumes_from_its_checkpoint_bit_identical(tmp_path: Path) -> None:
    """Stopped right after its first checkpoint past the start (what a kill leaves on disk), rerun: the same
    trials and the same final network as a run that was never stopped, and the harness says it resumed."""
    from sb3_pwcq.checkpoints import RUN_FILE, latest_name
    from sb3_pwcq.stopping import OperatorStop

    spec = fair_fight.RunSpec("sac", 5, "1x", 1100, {**SMALL, "net_arch": [16, 16]}, "tiny")
    uninterrupted = fair_fight.run(spec)
    work = tmp_path / "out" / "work" / spec.key
    stop = OperatorStop(e_stop=lambda: (latest_name(work) or "episode-00000") > "episode-00000")
    with pytest.raises(fair_fight.Interrupted):
        fair_fight.run(spec, work, checkpoint_every=400, stop=stop)
    assert (work / RUN_FILE).exists() and latest_name(work) > "episode-00000"
    baselines = harness()
    (result,) = baselines.run_all([spec], run_args(tmp_path, workers=1, checkpoint_every=400))
    assert result["summary"]["resumed"] == 1 and not work.exists()
    assert result["summary"]["policy_sha256"] == uninterrupted.policy_sha256
    assert result["trials"] == [t.as_row() for t in uninterrupted.trials]
    assert result["summary"]["learning_steps"] == uninterrupted.learning_steps
    (row,) = baselines.read_runs(tmp_path / "data")
    assert row["resumed"] == "1"


@pytest.mark.slow  # a DQN learning run, rerun twice by check
def test_check_reruns_a_committed_runs_first_trials_and_names_the_trial_where_they_part(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    baselines = harness()
    chosen = ["--methods", "dqn", "--seeds", "0", "--untuned", "--budget-steps", "1600", "--workers", "1"]
    chosen += ["--data", str(tmp_path / "data"), "--no-progress"]
    baselines.main(["run", *chosen, "--out", str(tmp_path / "out"), "--checkpoint-every", "0"])
    assert baselines.main(["check", *chosen, "--trials", "3"]) == 0
    assert re.search(
        r"dqn-1x-s0: reproduces its first \d+ trials \(\d+ of them below the limit\)", capsys.readouterr().out
    )
    trials = tmp_path / "data" / "trials" / "dqn-1x-s0.csv"
    rows = list(csv.DictReader(trials.open()))
    rows[0]["learning_timesteps"] = str(int(rows[0]["learning_timesteps"]) + 1)
    with trials.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    with pytest.raises(SystemExit, match="1 run"):
        baselines.main(["check", *chosen, "--trials", "3"])
    assert "dqn-1x-s0: parts at trial 1" in capsys.readouterr().out


def test_a_run_without_tuned_values_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tuned, "HYPERPARAMS_DIR", tmp_path)
    with pytest.raises(SystemExit, match="no tuned hyperparameters"):
        harness().hyperparameters_for("sac", untuned=False)
    assert harness().hyperparameters_for("sac", untuned=True) == ({}, "untuned: SB3's defaults")


@pytest.mark.slow  # an rl-zoo3 SAC training run in a subprocess
def test_rl_zoo3_trains_from_a_tuned_yaml(tmp_path: Path) -> None:
    """The YAML's env-id entry is rl-zoo3's format: SAC + recording (registered as ``sac_demos``) from it, with the
    PolarFeatures wrapper and the ``policy_kwargs`` string, through ``python -m sb3_pwcq.zoo``."""
    import subprocess

    record = {"hyperparameters": {**SMALL, "gradient_steps": 2, "learning_starts": 50}, "budget": 300, "study": "s"}
    path = tuned.write_tuned("sac_demos", {**record, "trials": 1}, "a test", tmp_path / "baselines_sac_demos.yml")
    command = [sys.executable, "-m", "sb3_pwcq.zoo", "train", "--algo", "sac_demos", "--env", learners.CONTINUOUS]
    command += ["-conf", str(path), "-f", "logs", "--seed", "0", "--eval-freq", "-1"]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    model = DemoSAC.load(
        next(tmp_path.glob(f"logs/sac_demos/{learners.CONTINUOUS}_1/{learners.CONTINUOUS}.zip")), device="cpu"
    )
    assert model.num_timesteps == 300 and model.gradient_steps == 2
    assert model.observation_space.shape == (3,) and isinstance(model.critic, LayerNormContinuousCritic)


def test_every_search_space_has_the_network_sizes_and_names_constructor_arguments() -> None:
    import inspect

    for name, method in ((n, learners.LEARNERS[n]) for n in learners.DEEP):
        assert method.space["net_arch"]["choices"] == learners.NET_ARCHS
        accepted = {"net_arch", "log_std_init", "action_noise_sigma"}  # policy_kwargs and the action noise
        for cls in method.algorithm_class().__mro__:
            if "__init__" in vars(cls):
                accepted |= set(inspect.signature(cls.__init__).parameters)
        assert set(method.space) | set(method.fixed) <= accepted, name


# ----------------------------------------------------------------------------------------------- the table
def fake_data(tmp_path: Path) -> Path:
    """The committed grid's folder, and a runs.csv of two SAC runs at 1× and one PPO run at 10×."""
    data = tmp_path / "data"
    (data / "baselines" / "trials").mkdir(parents=True)
    (data / fair_fight.GRID_DATA).symlink_to(DATA / fair_fight.GRID_DATA)
    baselines = harness()
    curves = {("sac", 0): [200] * 20 + [130] * 10, ("sac", 1): [200] * 30, ("ppo", 0): [200] * 5 + [55] * 25}
    results = []
    for (method, seed), steps in curves.items():
        budget = "10x" if method == "ppo" else "1x"
        trials = [
            {
                "index": i + 1,
                "learning_episodes": 5 * (i + 1),
                "steps": s,
                "episode_return": -s,
                "success": s < 200,
                "learning_timesteps": 1000 * (i + 1),
            }
            for i, s in enumerate(steps)
        ]
        summary = {
            "method": method,
            "env_id": learners.LEARNERS[method].env_id,
            "seed": seed,
            "budget_name": budget,
            "budget": 27_860,
            "demo_steps": 0,
            "env_steps": 27_860,
            "wall_seconds": 1.0,
            "env_steps_per_second": 100.0,
            "source": "fake",
        }
        results.append({"summary": summary, "trials": trials})
    baselines.publish(results, data / "baselines")
    return data


@pytest.mark.slow  # bootstrap intervals over the committed grid's runs
def test_the_table_renders_partial_data_with_its_intervals(tmp_path: Path) -> None:
    baselines = harness()
    data = fake_data(tmp_path)
    text = baselines.baselines_table(data)
    cells = [line.split(" | ") for line in text.splitlines() if line.startswith("| ") and "---" not in line]
    rows = {f"{row[0].strip('| ')} {row[1]}": row for row in cells[1:]}
    sac = rows["SAC 1x"]
    assert sac[2] == "2 of 10 seeds"
    scores = stats.RunScores.from_curves([[200] * 20 + [130] * 10, [200] * 30])
    assert sac[3] == stats.interval(scores.last_steps, stats.metrics.aggregate_iqm).format()
    assert sac[5] == "30 / 40"  # late trials (after learning episode 50) at the limit: 10 and 20 of 20
    assert sac[8].startswith("≥ ") and "(1/2 runs)" in sac[8]  # one of two got below the demonstrator
    assert sac[10] == "130.0 – 200.0"  # the best and the worst run's last 10
    ppo = rows["PPO 10x"]
    # its 6th trial is the first at 55 steps: 6 × 1,000 learning steps and 5 trials of 200 before it
    assert ppo[2] == "1 of 5 seeds" and ppo[8] == ppo[9] == "7,000 · 5 min (1/1 runs)"
    assert rows["PPO 1x"][2] == "0 of 20 seeds" and rows["PPO 1x"][3] == "—"
    p = float(sac[6].split(" ")[0])
    assert 0.5 < p <= 1.0  # PWC-Q_LB's ~87 steps against 165 and 200


def test_a_run_counts_in_the_curve_until_its_end_not_its_last_trial() -> None:
    baselines = harness()
    timeouts = {"trials": [{"steps": 200, "learning_timesteps": 1000}], "demo_steps": 0, "env_steps": 3000}
    learner = {"trials": [{"steps": 60, "learning_timesteps": 2500}], "demo_steps": 0, "env_steps": 3000}
    values = baselines.curve([timeouts, learner], np.array([1500.0, 2800.0, 3200.0, 5000.0]))
    # the first run's one trial began at 1,000 env steps: it counts with 200 up to the first point past its end
    np.testing.assert_array_equal(values[0], [200.0, 200.0, 200.0, np.nan])
    np.testing.assert_array_equal(values[1], [np.nan, 60.0, 60.0, np.nan])


@pytest.mark.slow  # bootstrap bands over the committed grid's runs
def test_the_sample_efficiency_figure_draws_from_the_data(tmp_path: Path) -> None:
    baselines = harness()
    path = baselines.plot_sample_efficiency(fake_data(tmp_path), tmp_path / "figure.png")
    assert path.stat().st_size > 10_000


def test_time_to_counts_runs_that_never_got_there() -> None:
    time_to = harness().time_to
    assert time_to([None, None]) == "never (0/2 runs)"
    assert time_to([1000, None]) == "≥ 1,000 (1/2 runs)"
    assert time_to([1500, 3000, None]) == "3,000 · 2 min (2/3 runs)"
    assert time_to([1500, 3000]) == "2,250 · 2 min (2/2 runs)"
