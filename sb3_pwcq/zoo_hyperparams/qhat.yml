# rl-zoo3 hyperparameters of sb3-pwcq's QHat, in rl-zoo3's format (one entry per env id, "default" for
# any other env): the default --conf-file of `python -m sb3_pwcq.zoo train --algo qhat --env ENV`.
# Keys are rl-zoo3's (policy, n_timesteps, env_wrapper, monitor_kwargs, ...) or QHat's constructor
# arguments, plus sb3_pwcq.zoo's own demo_episodes / demo_controller / demo_reset_options / demo_seed: a
# supervised phase (that many episodes of a controller, replayed before the first on-line step).

# The robot: no hyperparameter here: the constructor fills them from the preset (sb3_pwcq/presets/
# omni_robot.toml, the one source the CLI and Python read too; tests/test_zoo.py checks), after the
# paper's supervised phase: 60 episodes of the preset's demonstrator (SuboptimalController, ball within
# 400 cm). 150 learning episodes of at most 200 steps.
OmniRobotKickoff-v0: &robot
  policy: TabularPolicy
  n_timesteps: 30000
  demo_episodes: 60
  monitor_kwargs: "dict(info_keywords=('is_success',))"
OmniRobotKickoffNonStationary-v0: *robot
OmniRobotGoToBall-v0: *robot
OmniRobotGoToBallNonStationary-v0: *robot

# Classic discrete envs (gymnasium's toy text); Taxi-v3 / CliffWalking-v0 are the ids before gymnasium 1.2.
# Heger's minimax rule assumes deterministic transitions: it does not learn the slippery FrozenLake-v1.
FrozenLake-v1:
  policy: TabularPolicy
  n_timesteps: 100000
  q_init: 1.0  # optimistic: no return exceeds the goal's reward 1
  exploration_fraction: 0.5
Taxi-v4: &taxi
  policy: TabularPolicy
  n_timesteps: 100000
  q_init: 20.0  # optimistic: the drop-off's reward
  exploration_fraction: 0.5
Taxi-v3: *taxi
# CliffWalking has no time limit: a greedy policy walking into the edge would never end an evaluation.
CliffWalking-v1: &cliff
  policy: TabularPolicy
  n_timesteps: 50000
  q_init: 0.0  # optimistic: every reward is negative
  exploration_fraction: 0.5
  env_wrapper:
    - gymnasium.wrappers.TimeLimit:
        max_episode_steps: 200
CliffWalking-v0: *cliff
