# rl-zoo3 hyperparameters of DQN on OmniRobotKickoff-v0, tuned by sb3-pwcq tune: Optuna study
# 'baselines-dqn', 20 trials (20 complete, 0 pruned), seeds 100;
# best: trial 4, value 188.2 = mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860) (lower is better).
# sb3-pwcq train and the fair fight read `tuning:` below; rl-zoo3 reads the env id's entry:
#   python -m sb3_pwcq.zoo train --algo dqn --env OmniRobotKickoff-v0 -conf sb3_pwcq/zoo_hyperparams/baselines_dqn.yml
# The search space is sb3_pwcq.learners.LEARNERS[...].space (docs/results/baselines-search.md).
OmniRobotKickoff-v0:
  policy: MlpPolicy
  n_timesteps: 27860
  env_wrapper: [sb3_pwcq.wrappers.PolarFeatures, sb3_pwcq.wrappers.FlattenMultiDiscreteAction]
  learning_rate: 0.0003214226870890535
  batch_size: 32
  buffer_size: 10000
  learning_starts: 1000
  gamma: 0.995
  target_update_interval: 5000
  train_freq: 8
  exploration_fraction: 0.23432166368056712
  exploration_final_eps: 0.1718900004589724
  policy_kwargs: dict(net_arch=[128, 128])
tuning:
  OmniRobotKickoff-v0:
    hyperparameters:
      learning_rate: 0.0003214226870890535
      batch_size: 32
      buffer_size: 10000
      learning_starts: 1000
      gamma: 0.995
      target_update_interval: 5000
      train_freq: 8
      exploration_fraction: 0.23432166368056712
      exploration_final_eps: 0.1718900004589724
      net_arch: [128, 128]
    budget: 27860
    study: baselines-dqn
    storage: docs/results/data/baselines/tune-studies.jsonl
    trials: 20
    complete: 20
    pruned: 0
    failed: 0
    rerun_in_full: 12
    seeds: [100]
    best_trial: 4
    best_value: 188.2
    best_seed_last_means: {'100': 188.2}
    best_late_timeouts: {'100': 12 / 13}
    sampler: TPESampler
    pruner: MedianPruner(n_startup_trials=5, n_min_trials=5) at each tenth of a run's budget, from the
      5th on
    objective: mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860)
