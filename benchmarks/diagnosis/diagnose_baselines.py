"""Why do demonstrations in DQN's replay buffer not help it, when they carry the tabular learners?

Hypothesis: the recording shows only a few of the 1296 actions in each state. DQN's outputs for the others
keep whatever the network says, and nothing pushes them below the recorded ones, so the greedy action (an
argmax over 1296 outputs) is one nobody tried, and acting on it is a random walk away from the ball. The
tabular preset starts every entry at q_init = -100 = -1 / (1 - gamma), the value of never reaching the ball,
so an untried entry never rises above a tried one: after pretraining the greedy action is a recorded one.

Measured on the recorded states of one 60-episode recording (the Figure 2 runs' recording for the seed):
- DQN (the first harness's hyperparameters: rl-zoo3's LunarLander DQN with ``net_arch=[64, 64]``, kept here
  since that harness was retired) trained on the recording alone, one gradient step per recorded step (the
  zoo's replay ratio), the target network copied every 250 steps as in learning; the observation rescaled to
  [-1, 1] and the 1296 actions flattened, the recording put in through the same wrappers
  (:func:`sb3_pwcq.deep.add_demonstrations`);
- PWC-Q_LB from the robot preset after ``pretrain`` on the same recording.
For each: the share of recorded states whose greedy action is the one recorded there, the share whose
greedy action was recorded anywhere in the recording, and the mean of ``max_a Q(s, a) - Q(s, a_recorded)``.

    python benchmarks/diagnosis/diagnose_baselines.py [--seed 0]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import polyak_update

from sb3_pwcq.deep import add_demonstrations, convert_demonstrations
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations
from sb3_pwcq.learners import learner_class
from sb3_pwcq.presets import load_preset
from sb3_pwcq.wrappers import FlattenMultiDiscreteAction, scale_observation

ENV = "OmniRobotGoToBall-v0"
#: rl-zoo3 hyperparams/dqn.yml, LunarLander-v2 ("Tuned"), with SB3's default net (the first harness's DQN)
DQN_HYPERPARAMETERS = {
    "learning_rate": 6.3e-4,
    "batch_size": 128,
    "buffer_size": 50_000,
    "learning_starts": 0,
    "gamma": 0.99,
    "target_update_interval": 250,
    "train_freq": 4,
    "gradient_steps": -1,
    "exploration_fraction": 0.12,
    "exploration_final_eps": 0.1,
    "policy_kwargs": {"net_arch": [64, 64]},
}
TARGET_UPDATE = DQN_HYPERPARAMETERS["target_update_interval"]

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()
torch.set_num_threads(1)

demos = record_demonstrations(TwoPhaseConfig(env_id=ENV, seed=args.seed, demo_episodes=60))
print(f"recording: {len(demos)} steps, {demos.n_episodes} episodes, seed {args.seed}")

# DQN on the recording alone
env = FlattenMultiDiscreteAction(scale_observation(gym.make(ENV)))
dqn = DQN("MlpPolicy", env, seed=args.seed, device="cpu", **DQN_HYPERPARAMETERS)
dqn.set_logger(configure(folder=None, format_strings=[]))
seen = convert_demonstrations(demos, env)  # observations rescaled, actions flattened, as DQN sees them
add_demonstrations(dqn, seen)
for _ in range(len(demos) // TARGET_UPDATE):
    dqn.train(gradient_steps=TARGET_UPDATE, batch_size=DQN_HYPERPARAMETERS["batch_size"])
    polyak_update(dqn.q_net.parameters(), dqn.q_net_target.parameters(), 1.0)
observations, recorded = seen.observations.astype(np.float32), np.asarray(seen.actions).reshape(-1).astype(int)
with torch.no_grad():
    dqn_q = dqn.q_net(torch.as_tensor(observations)).numpy()

# PWC-Q_LB after its pretraining on the same recording
preset = load_preset(ENV).hyperparameters_for("pwcqlb")
pwcqlb = learner_class("pwcqlb")(gym.make(ENV), seed=args.seed, **preset).pretrain(demos)
cells = pwcqlb.policy.grid.cells(demos.observations)
tabular_q = pwcqlb.q_table[cells]
recorded_tabular = pwcqlb.policy.codec.to_index(demos.actions)


def describe(name: str, q: np.ndarray, actions: np.ndarray) -> None:
    greedy = q.argmax(axis=1)
    rows = np.arange(len(q))
    print(
        f"| {name} | {np.mean(greedy == actions):.0%} | {np.mean(np.isin(greedy, actions)):.0%} "
        f"| {np.mean(q.max(axis=1) - q[rows, actions]):.1f} | {np.mean(q[rows, actions]):.1f} |"
    )


print(
    "\n| learner, after the recording only | greedy = recorded action | greedy action recorded anywhere "
    "| mean max Q − Q(recorded) | mean Q(recorded) |"
)
print("|---|---:|---:|---:|---:|")
describe("DQN (replay buffer = recording)", dqn_q, recorded)
describe("PWC-Q_LB (pretrain, q_init −100)", tabular_q, recorded_tabular)
env.close()
