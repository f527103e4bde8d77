"""Port of SB3's ``tests/test_deterministic.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release
line) to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder."""

import pytest

from tests.sb3_suite.common import ALGOS, table_kwargs

N_STEPS_TRAINING = 500
SEED = 0


@pytest.mark.parametrize("algo", ALGOS)
def test_deterministic_training_common(algo):
    results = [[], []]
    rewards = [[], []]
    # SB3: a smaller network; action noise, learning_starts, target_update_interval, n_steps per algorithm.
    # Here: DQN's env, CartPole-v1 (discrete actions), gridded.
    env_id = "CartPole-v1"
    kwargs = table_kwargs(algo, env_id)

    for i in range(2):
        model = algo("TabularPolicy", env_id, seed=SEED, **kwargs)
        model.learn(N_STEPS_TRAINING)
        env = model.get_env()
        obs = env.reset()
        for _ in range(100):
            action, _ = model.predict(obs, deterministic=False)
            obs, reward, _, _ = env.step(action)
            results[i].append(action)
            rewards[i].append(reward)
    assert sum(results[0]) == sum(results[1]), results
    assert sum(rewards[0]) == sum(rewards[1]), rewards
