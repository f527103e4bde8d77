# rl-zoo3 hyperparameters of PPO on the robot's kick-off task (OmniRobotKickoffContinuous-v0), tuned by
# benchmarks/tune_baselines.py: Optuna study 'baselines-ppo', 20 trials (20 complete, 0 pruned), seeds 100;
# best: trial 4, value 195.2 = mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860) (lower is better).
# benchmarks/baselines.py reads `tuning:` below; rl-zoo3 reads the env id's entry:
#   python -m sb3_pwcq.zoo train --algo ppo --env OmniRobotKickoffContinuous-v0 -conf sb3_pwcq/zoo_hyperparams/baselines_ppo.yml
# The search space is sb3_pwcq.learners.LEARNERS[...].space (docs/results/baselines-search.md).
OmniRobotKickoffContinuous-v0: {policy: MlpPolicy, n_timesteps: 27860, env_wrapper: sb3_pwcq.wrappers.PolarFeatures,
  learning_rate: 0.0003941711058289452, n_steps: 2048, batch_size: 64, n_epochs: 20, gamma: 0.98, gae_lambda: 0.98,
  clip_range: 0.2, ent_coef: 7.750618804013821e-07, policy_kwargs: 'dict(net_arch=[128, 128], log_std_init=-0.6841022048484249)'}
tuning:
  OmniRobotKickoffContinuous-v0:
    hyperparameters:
      learning_rate: 0.0003941711058289452
      n_steps: 2048
      batch_size: 64
      n_epochs: 20
      gamma: 0.98
      gae_lambda: 0.98
      clip_range: 0.2
      ent_coef: 7.750618804013821e-07
      log_std_init: -0.6841022048484249
      net_arch: [128, 128]
    budget: 27860
    study: baselines-ppo
    storage: docs/results/data/baselines/tune-studies.jsonl
    trials: 20
    complete: 20
    pruned: 0
    failed: 0
    seeds: [100]
    best_trial: 4
    best_value: 195.2
    best_seed_last_means: {'100': 195.2}
    best_late_timeouts: {'100': 12 / 13}
    sampler: TPESampler
    pruner: MedianPruner(n_startup_trials=5, n_warmup_steps=10 exploitation trials)
    objective: mean over seeds of the mean steps of the last 10 greedy trials at the 1x budget (27860)
