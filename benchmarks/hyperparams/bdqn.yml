# DeepSea presets for the comparison harness (python -m sb3_bdqn.zoo.benchmark --conf-dir benchmarks/hyperparams).
# Same torso (MLP [64, 64], ReLU), optimiser (Adam 1e-3), replay, batch and target settings as dqn.yml / ddqn.yml;
# Thompson sampling on the BLR head replaces epsilon-greedy. Choices for DeepSea (see docs/misc/experiments.md):
DeepSea-v0:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  monitor_kwargs: "dict(info_keywords=('bad_episode', 'treasure', 'diagonal_depth'))"
  policy_kwargs: "dict(net_arch=[64, 64], optimizer_class=th.optim.Adam)"
  learning_rate: !!float 1e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  # One Thompson draw per episode (posterior sampling): resample at every episode end; the periodic T_sample
  # resampling is pushed out of the way (an episode lasts N <= 30 steps; T_sample < N would dither within episodes).
  sample_interval: 1000000000
  resample_on_episode_end: True
  # Posterior refresh every 100 steps (10 episodes at N=10, ~3 at N=30) from 10k replay transitions.
  posterior_update_interval: 100
  posterior_batch_size: 10000
  # The ReLU features have norm ~0.2 here: with the paper's s^2 = 0.001 a draw moves Q by ~0.006 only;
  # s^2 = 1 gives draws of ~0.2, well above the move cost (0.01 / N per step).
  prior_variance: 1.0
  noise_variance: 1.0
  covariance_scale: 1.0
  # "sample" (paper) trains the torso against a fresh random W every episode, which drives phi -> 0 (collapsed
  # features: Q = 0 for both actions in most cells, ties -> action 0, one single trajectory); "mean" (authors' code)
  # keeps the features alive.
  loss_weights: mean
  loss: huber
