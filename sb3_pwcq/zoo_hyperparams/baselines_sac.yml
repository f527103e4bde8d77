# rl-zoo3 hyperparameters of SAC on OmniRobotKickoffContinuous-v0, tuned by sb3-pwcq tune: Optuna study
# 'baselines-sac', 20 trials (17 complete, 3 pruned), seeds 100;
# best: trial 17, value 43.3 = mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860) (lower is better).
# sb3-pwcq train and the fair fight read `tuning:` below; rl-zoo3 reads the env id's entry:
#   python -m sb3_pwcq.zoo train --algo sac --env OmniRobotKickoffContinuous-v0 -conf sb3_pwcq/zoo_hyperparams/baselines_sac.yml
# The search space is sb3_pwcq.learners.LEARNERS[...].space (docs/results/baselines-search.md).
OmniRobotKickoffContinuous-v0: {policy: MlpPolicy, n_timesteps: 27860, env_wrapper: sb3_pwcq.wrappers.PolarFeatures,
  learning_rate: 0.001269475281341442, batch_size: 128, learning_starts: 1000, gamma: 0.99, tau: 0.005,
  gradient_steps: 2, policy_kwargs: 'dict(net_arch=[256, 256])'}
tuning:
  OmniRobotKickoffContinuous-v0:
    hyperparameters:
      learning_rate: 0.001269475281341442
      batch_size: 128
      learning_starts: 1000
      gamma: 0.99
      tau: 0.005
      gradient_steps: 2
      net_arch: [256, 256]
    budget: 27860
    study: baselines-sac
    storage: docs/results/data/baselines/tune-studies.jsonl
    trials: 20
    complete: 17
    pruned: 3
    failed: 4
    rerun_in_full: 1
    seeds: [100]
    best_trial: 17
    best_value: 43.3
    best_seed_last_means: {'100': 43.3}
    best_late_timeouts: {'100': 0 / 58}
    sampler: TPESampler
    pruner: MedianPruner(n_startup_trials=5, n_min_trials=5) at each tenth of a run's budget, from the
      5th on
    objective: mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860)
