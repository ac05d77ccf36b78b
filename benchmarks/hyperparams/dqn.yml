# DeepSea presets for the comparison harness (python -m sb3_bdqn.zoo.benchmark --conf-dir benchmarks/hyperparams).
# DQN (SB3) with the zoo's usual epsilon-greedy schedule (rl_zoo3 DQN defaults: 1.0 -> 0.05 over the first 10%).
# Torso, optimiser, replay and target settings are shared with bdqn.yml / ddqn.yml; only the exploration differs.
# The size N comes from the command line: --env-kwargs size:N; the budget from -n (N * episodes steps).
DeepSea-v0:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  monitor_kwargs: "dict(info_keywords=('bad_episode', 'treasure', 'diagonal_depth'))"
  policy_kwargs: "dict(net_arch=[64, 64])"
  learning_rate: !!float 1e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_fraction: 0.1
