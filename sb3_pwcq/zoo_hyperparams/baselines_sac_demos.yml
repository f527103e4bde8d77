# rl-zoo3 hyperparameters of SAC + recording (RLPD's recipe) on OmniRobotKickoffContinuous-v0, tuned by sb3-pwcq tune: Optuna study
# 'baselines-sac_demos', 20 trials (10 complete, 10 pruned), seeds 100;
# best: trial 17, value 39.9 = mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860) (lower is better).
# sb3-pwcq train and the fair fight read `tuning:` below; rl-zoo3 reads the env id's entry:
#   python -m sb3_pwcq.zoo train --algo sac_demos --env OmniRobotKickoffContinuous-v0 -conf sb3_pwcq/zoo_hyperparams/baselines_sac_demos.yml
# The search space is sb3_pwcq.learners.LEARNERS[...].space (docs/results/baselines-search.md).
OmniRobotKickoffContinuous-v0: {policy: MlpPolicy, n_timesteps: 27860, env_wrapper: sb3_pwcq.wrappers.PolarFeatures,
  demo_fraction: 0.5, learning_rate: 0.001725131449772024, batch_size: 128, learning_starts: 0, gamma: 0.995,
  tau: 0.05, gradient_steps: 2, policy_kwargs: 'dict(net_arch=[32, 32])'}
tuning:
  OmniRobotKickoffContinuous-v0:
    hyperparameters:
      learning_rate: 0.001725131449772024
      batch_size: 128
      learning_starts: 0
      gamma: 0.995
      tau: 0.05
      gradient_steps: 2
      net_arch: [32, 32]
    budget: 27860
    study: baselines-sac_demos
    storage: docs/results/data/baselines/tune-studies.jsonl
    trials: 20
    complete: 10
    pruned: 10
    failed: 2
    rerun_in_full: 0
    seeds: [100]
    best_trial: 17
    best_value: 39.9
    best_seed_last_means: {'100': 39.9}
    best_late_timeouts: {'100': 0 / 43}
    sampler: TPESampler
    pruner: MedianPruner(n_startup_trials=5, n_min_trials=5) at each tenth of a run's budget, from the
      5th on
    objective: mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860)
